"""A Lagrangian model as data: coordinates, bodies, energies, dissipation, inputs, parameters.

A new mechanism is a new file in ``derive/models`` that builds a :class:`LagrangianModel`; the
engine, analysis, control design and emitters work on any such model without change.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass(frozen=True)
class Parameter:
    """A physical parameter: its symbol, unit, default value and the rule it must satisfy."""

    symbol: sp.Symbol
    unit: str
    default: float
    description: str
    rule: str  # "positive" or "nonnegative": the runtime validates against it

    @property
    def name(self) -> str:
        return self.symbol.name


@dataclass(frozen=True)
class PointMass:
    """A point mass ``mass`` whose position is a function of the coordinates."""

    name: str
    mass: sp.Expr
    position: sp.Matrix  # column vector in the plane, eq. (1) for the pendulum


@dataclass(frozen=True)
class Coordinate:
    """A generalised coordinate with the symbols of its velocity and acceleration."""

    q: sp.Symbol
    qd: sp.Symbol
    qdd: sp.Symbol
    unit: str
    rate_unit: str
    description: str


@dataclass(frozen=True)
class Claim:
    """An expression the paper prints, typed by hand, to hold the derivation against."""

    equation: str  # the paper's equation number, e.g. "5"
    what: str
    expected: sp.Basic


@dataclass(frozen=True)
class LagrangianModel:
    """Everything the Euler–Lagrange engine needs, and nothing it derives.

    The potential energy is ``sum(-m * gravity . r) + potential_offset``; the offset only fixes
    the zero of the energy (eq. (4) puts it at the hanging rest position).
    """

    name: str
    title: str
    coordinates: tuple[Coordinate, ...]
    bodies: tuple[PointMass, ...]
    gravity: sp.Matrix
    potential_offset: sp.Expr
    dissipation: sp.Expr  # Rayleigh dissipation function of the velocities
    inputs: tuple[sp.Symbol, ...]
    input_units: tuple[str, ...]
    input_map: sp.Matrix  # generalised forces = input_map * inputs
    parameters: tuple[Parameter, ...]
    claims: tuple[Claim, ...] = field(default=())
    misprints: tuple[str, ...] = field(default=())

    @property
    def q(self) -> sp.Matrix:
        return sp.Matrix([c.q for c in self.coordinates])

    @property
    def qd(self) -> sp.Matrix:
        return sp.Matrix([c.qd for c in self.coordinates])

    @property
    def qdd(self) -> sp.Matrix:
        return sp.Matrix([c.qdd for c in self.coordinates])

    @property
    def parameter_symbols(self) -> list[sp.Symbol]:
        return [p.symbol for p in self.parameters]

    @property
    def defaults(self) -> dict[sp.Symbol, float]:
        return {p.symbol: p.default for p in self.parameters}

    def claim(self, equation: str) -> sp.Basic | None:
        """The paper's printed form of ``equation``, or None when the model states none."""
        for c in self.claims:
            if c.equation == equation:
                return c.expected
        return None
