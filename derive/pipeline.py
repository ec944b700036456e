"""Run every stage on a model and build the functions that ``generated/`` prints.

One pipeline for every model: the generic dynamics stage (:mod:`derive.dynamics`: the plant,
its linearisation, units derived from the model's) always, then each controller design the
model declares (:mod:`derive.designs`; today the paper's computed-torque LQ of section III, for
a model whose input map is invertible). How ``M qdd = B u - h`` is solved, in closed form for
one coordinate or by one shared LDL^T factorisation of M, is decided once, in
:func:`derive.dynamics.solver`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from derive import analysis, control
from derive.analysis import DerivationError
from derive.codegen import Function, hoisted
from derive.control import joint_symbols
from derive.designs import ControllerDesign, InnerLoop, Layout, design, layout
from derive.designs.computed_torque import COMPUTED_TORQUE, ComputedTorqueStage
from derive.dynamics import dynamics_functions, signals, solver
from derive.euler_lagrange import Dynamics, euler_lagrange
from derive.mismatch import Mismatch
from derive.model import LagrangianModel
from derive.reference import SinusoidReference

__all__ = ["Derivation", "build", "build_functions", "derive_all"]


@dataclass(frozen=True)
class Derivation:
    """Every symbolic result for one model; its labelled table is :func:`derive.sections.sections`."""

    model: LagrangianModel
    dynamics: Dynamics
    family: analysis.EquilibriumFamily
    linear: analysis.Linearisation | None  # closed form, one coordinate only
    configurations: tuple[analysis.Configuration, ...]  # the 2^n rest configurations, several coordinates
    # the results of each controller design the model declares, by design name
    stages: dict[str, Any] = field(default_factory=dict)

    @property
    def dof(self) -> int:
        return self.dynamics.dof

    @property
    def designs(self) -> tuple[ControllerDesign, ...]:
        return tuple(design(name) for name in self.stages)

    # The paper's computed-torque stage (section III), None without it (an underactuated model)
    @property
    def _paper(self) -> ComputedTorqueStage | None:
        stage = self.stages.get(COMPUTED_TORQUE.name)
        return stage if isinstance(stage, ComputedTorqueStage) else None

    @property
    def computed_torque(self) -> control.ComputedTorque | None:
        return self._paper.computed_torque if self._paper else None

    @property
    def controllability(self) -> sp.Matrix | None:
        return self._paper.controllability if self._paper else None

    @property
    def lq(self) -> control.LQDesign | None:
        return self._paper.lq if self._paper else None

    @property
    def tracking(self) -> control.Tracking | None:
        return self._paper.tracking if self._paper else None

    @property
    def references(self) -> tuple[SinusoidReference, ...]:
        return self._paper.references if self._paper else ()

    @property
    def controller_parameters(self) -> tuple[sp.Symbol, ...]:
        return self._paper.controller_parameters if self._paper else ()

    @property
    def mismatch(self) -> Mismatch | None:
        return self._paper.mismatch if self._paper else None


def _is_zero(expr: sp.Basic) -> bool:
    if isinstance(expr, sp.MatrixBase):
        return all(_is_zero(e) for e in expr)
    return sp.simplify(expr) == 0


def derive_all(model: LagrangianModel) -> Derivation:
    """Run every stage on ``model``; a step whose algebra fails raises DerivationError."""
    chosen = [design(name) for name in model.controller_designs]
    for each in chosen:  # a design that does not apply is refused before anything is derived
        each.check(model)
    dyn = euler_lagrange(model)
    n = dyn.dof

    linear: analysis.Linearisation | None = None
    configurations: tuple[analysis.Configuration, ...] = ()
    if dyn.drift is not None:
        family = analysis.equilibria(dyn, sp.Symbol("k", integer=True))
        if not _is_zero(dyn.drift.subs(dict(zip(dyn.state, family.state)))):
            raise DerivationError("eq. (8): f does not vanish on the equilibrium family")
        linear = analysis.linearise(dyn, family)
    else:
        family, found = analysis.lattice_equilibria(dyn, joint_symbols("k", n, integer=True))
        configurations = tuple(found)

    stages: dict[str, Any] = {each.name: each.derive(dyn) for each in chosen}
    return Derivation(model, dyn, family, linear, configurations, stages)


#: The plant's function a simulation evaluates at every RK4 stage, and its inputs fixed over a run.
PLANT_LOOP: InnerLoop = (("xdot", ("p",)),)


def inner_loop(designs: tuple[ControllerDesign, ...]) -> InnerLoop:
    """What the simulation loop evaluates at every stage: the designs' loops, the plant, then the
    designs' reference generators (the order of the ``_prepare``/``_prepared`` functions)."""
    return (
        *(entry for d in designs for entry in d.inner_loop),
        *PLANT_LOOP,
        *(entry for d in designs for entry in d.reference_loop),
    )


#: The paper's pendulum's inner loop (the computed-torque design on the plant).
INNER_LOOP = dict(inner_loop((COMPUTED_TORQUE,)))


@dataclass(frozen=True)
class Built:
    """The generated functions of a model, and the runtime layout of each of its designs."""

    functions: list[Function]
    layouts: tuple[Layout, ...]


def build(d: Derivation) -> Built:
    """The generated functions, each with named vector arguments and units: the dynamics and their
    linearisation for every model, then those of each design the model declares, then the
    ``_prepare``/``_prepared`` pairs of what a simulation evaluates at every stage."""
    s, solve = signals(d.model), solver(d.dynamics)
    functions = dynamics_functions(d, s, solve)
    layouts = []
    for chosen in d.designs:
        own = chosen.functions(d, d.stages[chosen.name], s, solve)
        layouts.append(layout(chosen, own))
        functions += own
    by_name = {fn.name: fn for fn in functions}
    variants = [
        part
        for name, fixed in inner_loop(d.designs)
        if name in by_name
        for part in hoisted(by_name[name], fixed)
    ]
    return Built(functions + variants, tuple(layouts))


def build_functions(d: Derivation) -> list[Function]:
    """The generated functions of :func:`build`."""
    return build(d).functions
