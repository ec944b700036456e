"""Collocated partial feedback linearisation: the underactuated counterpart of eq. (12)-(13).

For a model with one motor driving joint a and one free joint u, ``M qdd + h = B tau`` reads

    M_aa qdd_a + M_au qdd_u + h_a = tau,        M_ua qdd_a + M_uu qdd_u + h_u = 0.

The second row gives ``qdd_u = -(M_ua qdd_a + h_u) / M_uu`` (M_uu > 0); substituted in the first,

    tau = (M_aa - M_au M_ua / M_uu) v + h_a - M_au h_u / M_uu

makes ``qdd_a = v`` exactly (Spong's collocated linearisation): the actuated joint becomes a double
integrator driven by v, the free joint follows ``qdd_u = -(M_ua v + h_u) / M_uu``. Both are checked
symbolically against the model's own ``M qdd + h - B tau`` as they are derived, as the computed
torque's identity is. The energy laws that swing such a rig up need its total energy E(x) (the
dynamics stage's ``energy``) and the energy of the upright goal, derived here as the rest
configuration of the highest potential (proved, not assumed).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from derive import units
from derive.analysis import DerivationError
from derive.codegen import Function, vector_argument
from derive.document import Entry, Section
from derive.dynamics import Signals, Solver, out_vector, torque_out
from derive.euler_lagrange import Dynamics
from derive.model import LagrangianModel, RigidBody

if TYPE_CHECKING:
    from derive.pipeline import Derivation


@dataclass(frozen=True)
class CollocatedPFLStage:
    """The symbolic results of the design on one model."""

    actuated: int  # index of the joint the motor drives (0-based)
    unactuated: int  # index of the free joint
    outer_input: sp.Symbol  # v, the commanded acceleration of the actuated joint
    inertia: sp.Expr  # M_aa - M_au M_ua / M_uu, the reduced inertia the motor sees
    bias: sp.Expr  # h_a - M_au h_u / M_uu
    torque: sp.Expr  # inertia v + bias
    accelerations: sp.Matrix  # qdd under the torque: v at a, -(M_ua v + h_u)/M_uu at u
    goal: tuple[sp.Expr, ...]  # the upright rest configuration q
    goal_energy: sp.Expr  # E at (goal, qd = 0)


def _is_zero(expr: sp.Expr) -> bool:
    return sp.simplify(expr) == 0


def _positive_inertia(dyn: Dynamics, u: int) -> bool:
    """M_uu > 0 for every q: sympy proves it outright, or M_uu is the kinetic energy's quadratic form
    on the free joint's unit rate, ``sum m |d p / d q_u|^2 + I (d angle / d q_u)^2 + rotors``, checked
    equal to M_uu, every term >= 0 (masses and inertias are those of physical bodies: a central
    inertia I_joint - m r^2 >= 0) and one of them provably > 0 (a mass moved by the joint)."""
    model, entry = dyn.model, sp.simplify(dyn.mass_matrix[u, u])
    if entry.is_positive:
        return True
    qu = model.q[u]
    terms, strict = [], False
    for body in model.bodies:
        lever = sp.simplify(sum(c**2 for c in body.position.diff(qu)))
        terms.append(body.mass * lever)
        if isinstance(body, RigidBody):  # a point mass has no rotational term
            terms.append(body.inertia * sp.diff(body.angle, qu) ** 2)
        strict = strict or bool(body.mass.is_positive and lever.is_positive)
    for rotor in model.rotors:
        rate = sp.diff(rotor.mount_angle, qu) + (rotor.ratio if rotor.joint == qu else 0)
        terms.append(rotor.inertia * rate**2)
    return strict and _is_zero(sum(terms) - entry)


def _upright(dyn: Dynamics) -> tuple[tuple[sp.Expr, ...], sp.Expr]:
    """The rest configuration in {0, pi}^n whose potential exceeds every other's for every positive
    parameter (each difference proved positive), and that potential."""
    model = dyn.model
    candidates = [
        (angles, sp.simplify(dyn.potential.subs(dict(zip(model.q, angles)))))
        for angles in itertools.product((sp.S.Zero, sp.pi), repeat=dyn.dof)
    ]
    for angles, top in candidates:
        others = [sp.simplify(top - p) for a, p in candidates if a != angles]
        if all(diff.is_positive for diff in others):
            return angles, top
    raise DerivationError(f"{model.name}: no rest configuration is provably the highest (the upright goal)")


@dataclass(frozen=True)
class CollocatedPFLDesign:
    """Collocated PFL as a :class:`derive.designs.ControllerDesign`: no gains and no reference of
    its own (its outer law, an energy-pumping swing-up, is the runtime's)."""

    name: str = "collocated_pfl"
    gains: str | None = None
    reference: str | None = None
    inner_loop: tuple[tuple[str, tuple[str, ...]], ...] = ()
    reference_loop: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def check(self, model: LagrangianModel) -> None:
        n, (rows, cols) = len(model.coordinates), model.input_map.shape
        driven = [i for i in range(rows) if any(model.input_map[i, j] != 0 for j in range(cols))]
        if n != 2 or cols != 1 or len(driven) != 1 or model.input_map[driven[0], 0] != 1:
            raise DerivationError(
                f"{model.name}: collocated PFL needs two coordinates, one motor and one free joint "
                f"(input map a unit column); its input map is {rows}x{cols}, driving "
                f"{[str(model.coordinates[i].q) for i in driven]}"
            )

    def derive(self, dyn: Dynamics) -> CollocatedPFLStage:
        """The PFL torque and the accelerations it leaves, each checked against the model."""
        model = dyn.model
        a = next(i for i in range(dyn.dof) if dyn.input_map[i, 0] != 0)
        u = 1 - a
        if not _positive_inertia(dyn, u):
            raise DerivationError(
                f"{model.name}: M_uu of the free joint {model.q[u]} is not provably positive, so its "
                "row cannot be solved for its acceleration"
            )
        M, h = dyn.mass_matrix, dyn.bias
        v = sp.Symbol(f"v_{model.q[a].name}", real=True)
        inertia = M[a, a] - M[a, u] * M[u, a] / M[u, u]
        bias = h[a] - M[a, u] * h[u] / M[u, u]
        torque = inertia * v + bias
        accelerations = sp.zeros(dyn.dof, 1)
        accelerations[a] = v
        accelerations[u] = -(M[u, a] * v + h[u]) / M[u, u]
        # the identity: with qdd as stated and tau as derived, M qdd + h - B tau vanishes; M is
        # invertible, so these are the forward dynamics' accelerations under tau
        gap = (M * accelerations + h - dyn.input_map * sp.Matrix([torque])).applyfunc(sp.simplify)
        if gap != sp.zeros(dyn.dof, 1):
            raise DerivationError(f"{model.name}: the PFL torque does not leave qdd_a = v: residual {gap.T}")
        goal, top = _upright(dyn)
        return CollocatedPFLStage(a, u, v, inertia, bias, torque, accelerations, goal, top)

    def functions(
        self, d: Derivation, stage: CollocatedPFLStage, s: Signals, solve: Solver
    ) -> list[Function]:
        """The PFL torque, the accelerations it leaves, and the upright goal's energy."""
        model = d.model
        a = stage.actuated
        v = vector_argument(
            "v_pfl",
            f"commanded acceleration of the actuated joint {model.q[a]}",
            [(stage.outer_input.name, stage.outer_input, s.acceleration[a].text)],
        )
        return [
            Function(
                "pfl_torque",
                f"collocated PFL torque: makes d2{model.q[a]}/dt2 = v exactly",
                "eq. (12)-(13), collocated",
                (s.x, v, s.p),
                (torque_out(model, sp.Matrix([stage.torque])),),
            ),
            Function(
                "pfl_acceleration",
                "accelerations under the collocated PFL torque: v at the actuated joint, "
                "-(M_ua v + h_u) / M_uu at the free one",
                "eq. (13), collocated",
                (s.x, v, s.p),
                (out_vector("qdd", "d2q/dt2", stage.accelerations, s.texts(s.acceleration)),),
            ),
            Function(
                "goal_energy",
                "total energy at the upright goal q = ("
                + ", ".join(sp.sstr(angle) for angle in stage.goal)
                + "), at rest",
                "eq. (3)-(4)",
                (s.p,),
                (out_vector("E_goal", "E at the goal", sp.Matrix([stage.goal_energy]), [units.JOULE.text]),),
            ),
        ]


def section(d: Derivation, stage: CollocatedPFLStage) -> Section:
    """The design's entries of ``equations.md``."""
    model = d.model
    qa, qu = model.q[stage.actuated], model.q[stage.unactuated]
    return Section(
        "Collocated partial feedback linearisation",
        f"The motor drives {qa}, {qu} is free. Eliminating d2{qu}/dt2 from M qdd + h = B tau gives the "
        f"torque that makes d2{qa}/dt2 = v exactly; {qu} then follows the second row. Checked "
        "symbolically against M qdd + h - B tau = 0. The goal is the rest configuration of the highest "
        "potential; the energy-based swing-up drives E(x) - E_goal to zero through v.",
        (
            Entry("PFL.1", "reduced inertia the motor sees", r"\bar{M}", "M_bar", stage.inertia),
            Entry("PFL.2", "reduced bias force", r"\bar{h}", "h_bar", stage.bias),
            Entry("PFL.3", "collocated PFL torque", r"\tau", "tau", stage.torque),
            Entry("PFL.4", "accelerations under the PFL torque", r"\ddot{q}", "qdd", stage.accelerations),
            Entry("PFL.5", "energy at the upright goal", r"E_{goal}", "E_goal", stage.goal_energy),
        ),
    )


COLLOCATED_PFL = CollocatedPFLDesign()
