"""Controller designs: the stages a model declares beside its dynamics.

A design (:class:`ControllerDesign`) derives its symbolic results from the model's dynamics,
adds its generated functions (with units derived from the model's), names the functions a
simulation evaluates at every RK4 stage, and declares the runtime layout it needs: the argument
that carries its gains and the one that carries its reference, whose widths the metadata
prints (``CONTROLLER_DESIGNS`` in ``generated/<model>/metadata.py``). A model names its
designs in :attr:`derive.model.LagrangianModel.designs`.

A new design is a module in this folder, its tests, and one line in :data:`REGISTRY`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from derive.codegen import Function
from derive.designs.collocated_pfl import COLLOCATED_PFL
from derive.designs.computed_torque import COMPUTED_TORQUE

if TYPE_CHECKING:
    from derive.dynamics import Signals, Solver
    from derive.euler_lagrange import Dynamics
    from derive.model import LagrangianModel
    from derive.pipeline import Derivation

#: Hoisting specs: (function, the inputs fixed over a run), as :func:`derive.codegen.hoisted` takes.
InnerLoop = tuple[tuple[str, tuple[str, ...]], ...]


class ControllerDesign(Protocol):
    """A controller design stage.

    Attributes
    ----------
    name
        Its name, as models declare it and the metadata prints it.
    gains, reference
        The input arguments of its functions that carry the gains and the reference: the
        runtime layout (their widths are read from the functions, see :func:`layout`); None:
        the design has none (a linearisation whose outer law is the runtime's).
    inner_loop
        The functions a simulation evaluates at every stage, and their inputs fixed over a
        run; ``reference_loop`` likewise, for its reference generator (printed after the plant's).
    """

    @property
    def name(self) -> str: ...
    @property
    def gains(self) -> str | None: ...
    @property
    def reference(self) -> str | None: ...
    @property
    def inner_loop(self) -> InnerLoop: ...
    @property
    def reference_loop(self) -> InnerLoop: ...

    def check(self, model: LagrangianModel) -> None:
        """Raise DerivationError, saying why, when the design does not apply to ``model``."""
        ...

    def derive(self, dyn: Dynamics) -> Any:
        """The design's symbolic results on the model's dynamics (checked as they are derived)."""
        ...

    def functions(self, d: Derivation, stage: Any, s: Signals, solve: Solver) -> list[Function]:
        """Its generated functions, from its results ``stage``, the model's signals and solver."""
        ...


#: Every controller design by name: the one place a design is registered.
REGISTRY: dict[str, ControllerDesign] = {
    COMPUTED_TORQUE.name: COMPUTED_TORQUE,
    COLLOCATED_PFL.name: COLLOCATED_PFL,
}


def design(name: str) -> ControllerDesign:
    """The registered design ``name``; an unknown name is a ValueError listing the known ones."""
    if name not in REGISTRY:
        raise ValueError(f"controller design {name!r} is not registered; designs: {', '.join(REGISTRY)}")
    return REGISTRY[name]


@dataclass(frozen=True)
class Layout:
    """What the runtime needs to run a design: its functions and the widths of its vectors."""

    name: str
    functions: tuple[str, ...]
    gains: tuple[str, int] | None  # argument name, width; None: the design has none
    reference: tuple[str, int] | None


def layout(chosen: ControllerDesign, functions: Sequence[Function]) -> Layout:
    """The layout of ``chosen`` from its generated ``functions``: the widths of its gain and
    reference arguments as the functions take them (so the two cannot disagree)."""
    named = [a for a in (chosen.gains, chosen.reference) if a is not None]
    widths: dict[str, int] = {}
    for fn in functions:
        for arg in fn.inputs:
            if arg.name in named and widths.setdefault(arg.name, arg.size) != arg.size:
                raise ValueError(f"design {chosen.name}: argument {arg.name!r} has two widths")
    missing = [a for a in named if a not in widths]
    if missing:
        raise ValueError(f"design {chosen.name}: no function of it takes {missing}")
    return Layout(
        chosen.name,
        tuple(fn.name for fn in functions),
        None if chosen.gains is None else (chosen.gains, widths[chosen.gains]),
        None if chosen.reference is None else (chosen.reference, widths[chosen.reference]),
    )
