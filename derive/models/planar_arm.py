"""Planar n-link arms: the robot manipulators the paper's pendulum stands for.

Convention: relative joint angles q_i, all zero when the arm hangs straight down; joint i turns
link i relative to link i-1 (joint 1 relative to the downward vertical); link i is massless, of
length L_i, with a point mass m_i at its end; gravity g acts along -y; viscous friction b_i qd_i
acts at joint i, and the torque tau_i drives joint i. The state is x = [q_1..q_n, qd_1..qd_n].

The absolute angle of link i is phi_i = q_1 + ... + q_i, so the potential energy is
P = -g sum_i L_i (m_i + ... + m_n) cos(phi_i) up to a constant, whose gradient in phi vanishes
exactly when every sin(phi_i) = 0: the equilibria are q in pi Z^n, each link straight down or up,
2^n configurations and their 2 pi copies. planar_arm(1) is the paper's pendulum.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from derive.model import Coordinate, LagrangianModel, Parameter, PointMass, RigidBody

#: Paper-like defaults for every link (section II.B): 0.1 kg, 0.15 m, 5e-3 N m s/rad.
MASS, LENGTH, FRICTION, GRAVITY = 0.1, 0.15, 5e-3, 9.81


def planar_arm(
    n: int,
    inertias: Sequence[float] | None = None,
    centres_of_mass: Sequence[float] | None = None,
    name: str | None = None,
) -> LagrangianModel:
    """The planar arm of ``n`` links in the convention of this module's docstring.

    Parameters
    ----------
    n
        Number of links.
    inertias
        Default inertia of each link about its centre of mass [kg m^2]: the links become rigid
        bodies with parameters ``I1 .. In`` (rule nonnegative). None: point masses, as above.
    centres_of_mass
        Default distance of each link's centre of mass from its joint [m]: parameters
        ``c1 .. cn`` (rule positive) place the mass there instead of at the link's end.
    name
        The model's name; default ``arm<n>`` (give another when a variant is registered next
        to the plain arm).

    With neither option the model, and every generated file, is the point-mass arm of before.
    """
    if n < 1:
        raise ValueError(f"a planar arm needs at least one link, got {n}")
    for label, given in (("inertias", inertias), ("centres_of_mass", centres_of_mass)):
        if given is not None and len(given) != n:
            raise ValueError(f"{label} must give one value per link ({n}), got {len(given)}")
    joints = range(1, n + 1)
    q = [sp.Symbol(f"q{i}", real=True) for i in joints]
    qd = [sp.Symbol(f"dq{i}", real=True) for i in joints]
    qdd = [sp.Symbol(f"ddq{i}", real=True) for i in joints]
    m = [sp.Symbol(f"m{i}", positive=True) for i in joints]
    L = [sp.Symbol(f"L{i}", positive=True) for i in joints]
    b = [sp.Symbol(f"b{i}", nonnegative=True) for i in joints]
    g = sp.Symbol("g", positive=True)
    tau = [sp.Symbol(f"tau{i}", real=True) for i in joints]

    inertia = [sp.Symbol(f"I{i}", nonnegative=True) for i in joints] if inertias is not None else None
    com = [sp.Symbol(f"c{i}", positive=True) for i in joints] if centres_of_mass is not None else None
    reach = com if com is not None else L  # where each link's mass sits, from its joint

    bodies: list[PointMass | RigidBody] = []
    x, y, phi = sp.S.Zero, sp.S.Zero, sp.S.Zero
    for i in range(n):
        phi += q[i]
        centre = sp.Matrix([x + reach[i] * sp.sin(phi), y - reach[i] * sp.cos(phi)])
        x, y = x + L[i] * sp.sin(phi), y - L[i] * sp.cos(phi)
        if inertia is not None:
            bodies.append(RigidBody(f"link {i + 1}", m[i], centre, phi, inertia[i]))
        else:
            bodies.append(PointMass(f"mass {i + 1}", m[i], centre))
    # P = 0 with every link hanging straight down, as eq. (4) puts it for the pendulum
    offset = g * sum(m[i] * (sum(L[:i]) + reach[i]) for i in range(n))
    extra = []
    if inertia is not None and inertias is not None:
        extra += [
            Parameter(
                inertia[i],
                "kg*m^2",
                float(inertias[i]),
                f"inertia of link {i + 1} about its centre of mass",
                "nonnegative",
            )
            for i in range(n)
        ]
    if com is not None and centres_of_mass is not None:
        extra += [
            Parameter(
                com[i],
                "m",
                float(centres_of_mass[i]),
                f"centre of mass of link {i + 1} from its joint",
                "positive",
            )
            for i in range(n)
        ]
    return LagrangianModel(
        name=name or f"arm{n}",
        title=f"Planar {n}-link arm with viscous joint friction",
        coordinates=tuple(
            Coordinate(
                q[i],
                qd[i],
                qdd[i],
                "rad",
                "rad/s",
                f"angle of link {i + 1} relative to " + ("the downward vertical" if i == 0 else f"link {i}"),
            )
            for i in range(n)
        ),
        bodies=tuple(bodies),
        gravity=sp.Matrix([0, -g]),
        potential_offset=offset,
        dissipation=sp.Rational(1, 2) * sum(b[i] * qd[i] ** 2 for i in range(n)),
        inputs=tuple(tau),
        input_units=("N*m",) * n,
        input_map=sp.eye(n),
        designs=("computed_torque",),
        parameters=(
            *(
                Parameter(
                    m[i],
                    "kg",
                    MASS,
                    f"point mass at the end of link {i + 1}" if com is None else f"mass of link {i + 1}",
                    "positive",
                )
                for i in range(n)
            ),
            *(Parameter(L[i], "m", LENGTH, f"length of link {i + 1}", "positive") for i in range(n)),
            *(
                Parameter(b[i], "N*m*s/rad", FRICTION, f"viscous friction at joint {i + 1}", "nonnegative")
                for i in range(n)
            ),
            Parameter(g, "m/s^2", GRAVITY, "gravitational acceleration", "positive"),
            *extra,
        ),
    )


MODELS = (planar_arm(2), planar_arm(3))
