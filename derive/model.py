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
class RigidBody:
    """A planar rigid body: mass, centre of mass position and absolute angle as functions of the
    coordinates, and its inertia about the centre of mass.

    Its kinetic energy is ``1/2 m |d(position)/dt|^2 + 1/2 inertia (d(angle)/dt)^2``. A rig that
    states the inertia about the joint axis instead (as the double pendulum's makers do) builds the
    body with :meth:`about_joint`, which keeps the joint inertia visible in the derivation.
    """

    name: str
    mass: sp.Expr
    position: sp.Matrix  # centre of mass, column vector in the plane
    angle: sp.Expr  # absolute angle of the body in the plane
    inertia: sp.Expr  # about the centre of mass, kg m^2

    @classmethod
    def about_joint(
        cls,
        name: str,
        mass: sp.Expr,
        position: sp.Matrix,
        angle: sp.Expr,
        joint_inertia: sp.Expr,
        com_distance: sp.Expr,
    ) -> RigidBody:
        """The body whose inertia ``joint_inertia`` is given about the axis of its joint, the
        centre of mass at ``com_distance`` from it: ``I_com = I_joint - m r^2`` (parallel axes)."""
        return cls(name, mass, position, angle, joint_inertia - mass * com_distance**2)


@dataclass(frozen=True)
class Rotor:
    """A motor rotor of inertia ``inertia`` mounted on a body of absolute angle ``mount_angle``
    (0 for the base), driving the joint ``joint`` (a coordinate) through a gear of signed ratio
    ``ratio``: its angular velocity is ``d(mount_angle)/dt + ratio * d(joint)/dt``, so its kinetic
    energy ``1/2 inertia omega^2`` follows from the kinematics. Its mass is counted in the body
    that carries it (a rotor adds no translational energy of its own here)."""

    name: str
    inertia: sp.Expr
    mount_angle: sp.Expr
    joint: sp.Symbol  # the coordinate the gear drives
    ratio: sp.Expr


def joint_friction(
    velocities: sp.Matrix, coulomb: list[sp.Expr], law: str = "atan", sharpness: sp.Expr = 100
) -> sp.Matrix:
    """The smoothed Coulomb friction force of each joint, ``cf_i s(qd_i)``.

    ``law="atan"``: ``s(qd) = atan(sharpness qd)`` (the double pendulum rig's ``atan(100 qd)``,
    not scaled by 2/pi: its magnitude tends to cf pi/2). ``law="tanh"``: ``s(qd) = tanh(qd / eps)``
    with ``eps = 1 / sharpness`` (tends to cf, the textbook Coulomb level). Viscous friction
    ``b qd`` belongs in the Rayleigh function of the model; these forces are not a gradient of one.
    """
    if law not in ("atan", "tanh"):
        raise ValueError(f"law must be 'atan' or 'tanh', got {law!r}")
    smooth = sp.atan if law == "atan" else sp.tanh
    return sp.Matrix([c * smooth(sharpness * v) for c, v in zip(coulomb, velocities)])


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
    the zero of the energy (eq. (4) puts it at the hanging rest position). Friction is the gradient
    of the Rayleigh function ``dissipation`` plus ``friction_forces`` (e.g. smoothed Coulomb terms
    of :func:`joint_friction`, which no Rayleigh function has). ``torque_limits`` name, per input,
    the parameter that bounds it (|u_j| <= limit): the runtime's default saturation.
    """

    name: str
    title: str
    coordinates: tuple[Coordinate, ...]
    bodies: tuple[PointMass | RigidBody, ...]
    gravity: sp.Matrix
    potential_offset: sp.Expr
    dissipation: sp.Expr  # Rayleigh dissipation function of the velocities
    inputs: tuple[sp.Symbol, ...]
    input_units: tuple[str, ...]
    input_map: sp.Matrix  # generalised forces = input_map * inputs
    parameters: tuple[Parameter, ...]
    claims: tuple[Claim, ...] = field(default=())
    misprints: tuple[str, ...] = field(default=())
    rotors: tuple[Rotor, ...] = field(default=())
    friction_forces: sp.Matrix | None = None  # generalised friction beyond dissipation's gradient
    torque_limits: tuple[sp.Symbol, ...] = field(default=())  # a parameter per input, or none
    # the controller designs derived for it (derive/designs), by name; None: the default for its
    # actuation (computed torque when fully actuated, none otherwise), for models written before
    designs: tuple[str, ...] | None = None

    @property
    def controller_designs(self) -> tuple[str, ...]:
        """The names of the controller designs derived for this model (see ``designs``)."""
        if self.designs is not None:
            return self.designs
        return ("computed_torque",) if self.fully_actuated else ()

    @property
    def fully_actuated(self) -> bool:
        """Whether the input map is square and invertible: one independent input per coordinate."""
        n = len(self.coordinates)
        return self.input_map.shape == (n, n) and self.input_map.rank() == n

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
