"""The paper's controller (section III): per-joint computed-torque LQ tracking.

On a fully actuated model: computed torque (eq. (12)) leaves n double integrators (eq. (13)),
controllable (eq. (14)); per-joint LQ gains [K1, K2] from the Riccati equation (eq. (15)-(16));
the tracking law of a sinusoidal reference (eq. (17), section IV) and its error dynamics
(eq. (18)-(19)); and the loop on the controller's own copy of the parameters at rest
(:mod:`derive.mismatch`). Units follow from the model's: a gain K1 is an acceleration per
coordinate, K2 per rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from derive import control, mismatch, units
from derive.analysis import DerivationError
from derive.codegen import Function, matrix_argument, vector_argument
from derive.control import joint_symbols
from derive.dynamics import (
    Signals,
    Solver,
    check_parts,
    eigenvalue_parts,
    equal_expressions,
    out_vector,
    parameter_argument,
    torque_out,
)
from derive.euler_lagrange import Dynamics
from derive.mismatch import Mismatch
from derive.model import LagrangianModel
from derive.reference import SinusoidReference, sinusoid_reference

if TYPE_CHECKING:
    from derive.pipeline import Derivation


@dataclass(frozen=True)
class ComputedTorqueStage:
    """The symbolic results of the design on one model."""

    computed_torque: control.ComputedTorque
    controllability: sp.Matrix
    lq: control.LQDesign
    tracking: control.Tracking
    references: tuple[SinusoidReference, ...]  # one per joint
    controller_parameters: tuple[sp.Symbol, ...]  # the controller's own copy of the model parameters
    mismatch: Mismatch  # the loop on the controller's parameters, linearised at rest


def _is_zero(expr: sp.Expr) -> bool:
    return sp.simplify(expr) == 0


def _paper_reference_check(ref: SinusoidReference) -> None:
    """Section IV: theta_d = cos(pi t/2)/10 has theta_d' = -pi/20 sin(pi t/2), theta_d'' = -pi^2/4 theta_d."""
    amplitude, angular_frequency, phase, offset = ref.parameters
    paper = {amplitude: sp.Rational(1, 10), angular_frequency: sp.pi / 2, phase: 0, offset: 0}
    t = ref.time
    if not _is_zero(ref.velocity.subs(paper) + sp.pi / 20 * sp.sin(sp.pi * t / 2)) or not _is_zero(
        ref.acceleration.subs(paper) + sp.pi**2 / 4 * ref.position.subs(paper)
    ):
        raise DerivationError("section IV: the derivatives of the paper's reference do not match")


def _stable_riccati(lq: control.LQDesign, n: int) -> sp.Matrix:
    """P with each joint's block written R [[K1 K2, K1], [K1, K2]] in eq. (16)'s gains: products
    and roots of positive terms (the solver's form has R^(3/2), which overflows long before P
    does), checked equal to the Riccati solution derived."""
    stable = sp.zeros(2 * n, 2 * n)
    for i in range(n):
        k1, k2 = lq.gains[i, 0], lq.gains[i, 1]
        r = lq.input_weights[i]
        for (row, col), value in {(i, i): r * k1 * k2, (i, n + i): r * k1, (n + i, n + i): r * k2}.items():
            stable[row, col] = stable[col, row] = value
    if not all(equal_expressions(a, b) for a, b in zip(stable, lq.riccati)):
        raise DerivationError("eq. (16): R [[K1 K2, K1], [K1, K2]] differs from the Riccati solution")
    return stable


@dataclass(frozen=True)
class ComputedTorqueDesign:
    """Section III as a :class:`derive.designs.ControllerDesign`."""

    name: str = "computed_torque"
    gains: str = "K"
    reference: str = "ref"
    # what the simulation loop evaluates at every RK4 stage, and which inputs stay fixed over a run
    inner_loop: tuple[tuple[str, tuple[str, ...]], ...] = (
        ("closed_loop", ("K", "p_plant", "p_ctrl")),
        ("tracking_control", ("K", "p")),
    )
    reference_loop: tuple[tuple[str, tuple[str, ...]], ...] = (("reference_sinusoid", ("ref",)),)

    def check(self, model: LagrangianModel) -> None:
        if not model.fully_actuated:
            n = len(model.coordinates)
            raise DerivationError(
                f"{model.name}: the computed-torque design needs one independent input per coordinate; "
                f"its input map is {model.input_map.shape[0]}x{model.input_map.shape[1]} of rank "
                f"{model.input_map.rank()} for {n} coordinates"
            )

    def derive(self, dyn: Dynamics) -> ComputedTorqueStage:
        """Computed torque, controllability, LQ, tracking, the reference and the loop on the
        controller's parameters."""
        model, n = dyn.model, dyn.dof
        v = sp.Matrix(joint_symbols("v", n, real=True))
        ct = control.computed_torque(dyn, v)
        ctrb = control.controllability_matrix(ct.A, ct.B)
        if ctrb.rank() != ct.A.shape[0]:
            raise DerivationError(f"eq. (14): controllability matrix {ctrb} is rank deficient")
        lq = control.lq_design(
            ct,
            joint_symbols("Q1", n, positive=True),
            joint_symbols("Q2", n, nonnegative=True),
            joint_symbols("R", n, positive=True),
        )
        references = tuple(sinusoid_reference(control.joint_suffix(i, n)) for i in range(n))
        names = [c.q.name for c in model.coordinates]
        x_ref = sp.Matrix(
            [sp.Symbol(f"{q}_d", real=True) for q in names] + [sp.Symbol(f"d{q}_d", real=True) for q in names]
        )
        a_ref = sp.Matrix([sp.Symbol(f"dd{q}_d", real=True) for q in names])
        k1, k2 = joint_symbols("K1", n, positive=True), joint_symbols("K2", n, positive=True)
        gains = sp.Matrix([[k1[i], k2[i]] for i in range(n)])
        track = control.tracking(dyn, ct, x_ref, a_ref, gains)
        controller_parameters = tuple(
            sp.Symbol(f"{p.name}_c", **p.symbol.assumptions0) for p in model.parameters
        )
        loop = mismatch.mismatch(dyn, track, controller_parameters)
        return ComputedTorqueStage(ct, ctrb, lq, track, references, controller_parameters, loop)

    def functions(
        self, d: Derivation, stage: ComputedTorqueStage, s: Signals, solve: Solver
    ) -> list[Function]:
        """Computed torque, the tracking law, the closed loop on the controller's parameters, LQ
        gains, Riccati solution, error dynamics, the reference, and the mismatched loop at rest."""
        model, dyn, track, ct, lq = d.model, d.dynamics, stage.tracking, stage.computed_torque, stage.lq
        n = d.dof
        coords = model.coordinates
        x, p = s.x, s.p
        p_plant = parameter_argument(model, "p_plant", "plant parameters", model.parameter_symbols)
        p_ctrl = parameter_argument(
            model, "p_ctrl", "controller's model parameters", list(stage.controller_parameters)
        )
        acceleration, state = s.texts(s.acceleration), s.texts(s.state)
        v = vector_argument(
            "v_cmd",
            "outer-loop input v (commanded acceleration)",
            [(sym.name, sym, unit) for sym, unit in zip(ct.outer_input, acceleration)],
        )
        x_ref = vector_argument(
            "x_ref", "reference state", [(sym.name, sym, unit) for sym, unit in zip(track.reference, state)]
        )
        a_ref = vector_argument(
            "a_ref",
            "reference acceleration",
            [(sym.name, sym, unit) for sym, unit in zip(track.reference_acceleration, acceleration)],
        )
        # K1 is an acceleration per coordinate, K2 per rate (eq. (17))
        gain_units = [
            (a / unit).text for a, q, r in zip(s.acceleration, s.coordinate, s.rate) for unit in (q, r)
        ]
        gain_slots = [(g.name, g, unit) for g, unit in zip(track.gains.reshape(1, 2 * n), gain_units)]
        K = vector_argument(self.gains, "feedback gains [K1, K2] of each joint", gain_slots)

        roots = track.error_eigenvalues.reshape(n, 2)
        joint_eigenvalues = []
        for i in range(n):
            k1, k2 = track.gains[i, 0], track.gains[i, 1]
            parts = eigenvalue_parts(-k2 / 2, k2**2 / 4 - k1, k1)
            check_parts("19", parts, roots[i, :].T, [k1, k2])
            joint_eigenvalues.append(parts)
        eigenvalue = (units.SECOND**-1).text

        law_ctrl = track.law.xreplace(dict(zip(model.parameter_symbols, stage.controller_parameters)))
        closed_definitions, closed_qdd, closed_tau = solve.driven(law_ctrl)
        closed_xdot = sp.Matrix.vstack(model.qd, closed_qdd)
        jacobian_closed = solve.state_jacobian(dyn.input_map * law_ctrl)

        for ref in stage.references:
            _paper_reference_check(ref)
        # amplitude and offset in the coordinate's unit, the frequency and phase in radians
        angle = units.parse("rad")
        ref_units = [(c.unit, (angle / units.SECOND).text, angle.text, c.unit) for c in coords]
        ref_args = vector_argument(
            self.reference,
            "sinusoid of each joint: offset + amplitude cos(angular_frequency t + phase)",
            [
                (sym.name, sym, unit)
                for ref, joint_units in zip(stage.references, ref_units)
                for sym, unit in zip(ref.parameters, joint_units)
            ],
        )
        t_arg = vector_argument("time", "time", [("t", stage.references[0].time, units.SECOND.text)])
        # the paper's weights are plain numbers, and so P of the normalised Brunovsky form
        weights = vector_argument(
            "weights",
            "LQ weights of eq. (15): Q1 of each joint, then Q2 of each joint, then R of each joint",
            [(sym.name, sym, units.ONE.text) for sym in (*lq.state_weights, *lq.input_weights)],
        )
        riccati = _stable_riccati(lq, n)
        functions = [
            Function(
                "computed_torque",
                "computed torque alpha(x) + beta(x) v",
                "eq. (12)",
                (x, v, p),
                (torque_out(model, ct.law),),
            ),
            Function(
                "tracking_control",
                "LQ computed-torque tracking law",
                "eq. (12), (17)",
                (x, x_ref, a_ref, K, p),
                (torque_out(model, track.law),),
            ),
            Function(
                "closed_loop",
                "plant driven by the tracking law of the controller's model",
                "eq. (6), (12), (17)",
                (x, x_ref, a_ref, K, p_plant, p_ctrl),
                (out_vector("xdot", "dx/dt", closed_xdot, s.texts(s.xdot)), torque_out(model, closed_tau)),
                definitions=tuple(closed_definitions),
            ),
            Function(
                "closed_loop_jacobian",
                "Jacobian in x of the plant driven by the tracking law of the controller's model",
                "eq. (6), (12), (17)",
                (x, x_ref, a_ref, K, p_plant, p_ctrl),
                (matrix_argument("A", "d xdot / d x", jacobian_closed[1], s.state_jacobian()),),
                definitions=tuple(jacobian_closed[0]),
            ),
            Function(
                "lq_gains",
                "LQ gains of the Brunovsky form for Q = diag(Q1, Q2), R of each joint",
                "eq. (16)",
                (weights,),
                (
                    out_vector(
                        "K", "[K1, K2] of each joint", sp.Matrix(lq.gains.reshape(1, 2 * n)).T, gain_units
                    ),
                ),
            ),
            Function(
                "riccati_solution",
                "Riccati solution P of the Brunovsky form for Q = diag(Q1, Q2), R of each joint",
                "eq. (15)-(16)",
                (weights,),
                (
                    matrix_argument(
                        "P", "P, symmetric positive definite, state order [q, dq/dt]", riccati, units.ONE.text
                    ),
                ),
            ),
            Function(
                "error_matrix",
                "closed-loop error dynamics matrix",
                "eq. (18)",
                (K,),
                (
                    matrix_argument(
                        "A_e", "d[e, de]/dt = A_e [e, de]", track.error_matrix, s.state_jacobian()
                    ),
                ),
            ),
            Function(
                "error_eigenvalues",
                "closed-loop error eigenvalues, rows [re, im], two per joint",
                "eq. (19)",
                (K,),
                (matrix_argument("eig", "eigenvalues", sp.Matrix.vstack(*joint_eigenvalues), eigenvalue),),
            ),
            Function(
                "reference_sinusoid",
                "sinusoidal reference of each joint and its exact derivatives",
                "section IV",
                (t_arg, ref_args),
                (
                    out_vector(
                        "x_ref",
                        "[q_d, dq_d/dt]",
                        sp.Matrix(
                            [r.position for r in stage.references] + [r.velocity for r in stage.references]
                        ),
                        state,
                    ),
                    out_vector(
                        "a_ref",
                        "[d2q_d/dt2]",
                        sp.Matrix([r.acceleration for r in stage.references]),
                        acceleration,
                    ),
                ),
            ),
        ]
        return functions + mismatch.functions(stage.mismatch, K, p, p_plant, p_ctrl, s)


COMPUTED_TORQUE = ComputedTorqueDesign()
