"""The open-source dual-purpose double pendulum rig, fully actuated and as acrobot and pendubot.

The rig's own convention (its makers' hand-written model, rigs/double_pendulum/README.md):
q1 is the shoulder angle from hanging straight down, q2 the elbow angle relative to link 1;
gravity g acts along -y. Link i (length l_i, mass m_i) has its centre of mass at r_i from its
joint and the inertia I_i **about its joint axis**, so each link is a rigid body of inertia
I_i - m_i r_i^2 about its centre of mass (:meth:`derive.model.RigidBody.about_joint`). Each motor
has a rotor of inertia Ir behind a gear of ratio gr: rotor 1 sits on the base and turns at
gr q1', rotor 2 sits on link 1 and turns at q1' - gr q2'; their kinetic energy gives the
(gr^2 + 1) Ir, -gr Ir, gr^2 Ir of the makers' mass matrix (claimed below, derived, not typed).
Friction at joint i: b_i qi' + cf_i atan(100 qi') (not scaled by 2/pi). The makers write the
equations as M q'' + C q' - G + F = B tau: their G is minus the gradient of the potential, which
is what the engine calls G, so the claim of eq. 5.G below carries their sign flipped.

Three models share the dynamics and differ in the input map B: ``double_pendulum`` (both motors,
B = I: the paper's computed-torque LQ applies), ``acrobot`` (the elbow only, B = [0, 1]^T) and
``pendubot`` (the shoulder only, B = [1, 0]^T). The torque limits tl1, tl2 are parameters, as in
the makers' parameter files; each model's inputs name theirs, and the runtime saturates at them
by default.
"""

from __future__ import annotations

import sympy as sp

from derive.model import (
    Claim,
    Coordinate,
    LagrangianModel,
    Parameter,
    RigidBody,
    Rotor,
    joint_friction,
)

q1, q2 = sp.symbols("q1 q2", real=True)
dq1, dq2 = sp.symbols("dq1 dq2", real=True)
ddq1, ddq2 = sp.symbols("ddq1 ddq2", real=True)
m1, m2, l1, l2, r1, r2, I1, I2, gr, g = sp.symbols("m1 m2 l1 l2 r1 r2 I1 I2 gr g", positive=True)
b1, b2, cf1, cf2, Ir, tl1, tl2 = sp.symbols("b1 b2 cf1 cf2 Ir tl1 tl2", nonnegative=True)
tau1, tau2 = sp.symbols("tau1 tau2", real=True)

#: C.1 / model 1.0, the identified parameters of the rig (its makers' table).
MODEL_1_0 = {
    "m1": 0.5234602302310271,
    "m2": 0.6255677234174437,
    "l1": 0.2,
    "l2": 0.3,
    "r1": 0.2,
    "r2": 0.25569305436052964,
    "I1": 0.031887199591513114,
    "I2": 0.05086984812807257,
    "b1": 0.001,
    "b2": 0.001,
    "cf1": 0.16,
    "cf2": 0.12,
    "Ir": 6.287203962819607e-05,
    "gr": 6.0,
    "g": 9.81,
}
TORQUE_LIMIT = 6.0  # N m, each motor of the rig

_PARAMETERS = (
    (m1, "kg", "mass of link 1", "positive"),
    (m2, "kg", "mass of link 2", "positive"),
    (l1, "m", "length of link 1", "positive"),
    (l2, "m", "length of link 2 (end-effector height only)", "positive"),
    (r1, "m", "distance of the centre of mass of link 1 from the shoulder", "positive"),
    (r2, "m", "distance of the centre of mass of link 2 from the elbow", "positive"),
    (I1, "kg*m^2", "inertia of link 1 about the shoulder axis (>= m1 r1^2)", "positive"),
    (I2, "kg*m^2", "inertia of link 2 about the elbow axis (>= m2 r2^2)", "positive"),
    (b1, "N*m*s/rad", "viscous friction at the shoulder", "nonnegative"),
    (b2, "N*m*s/rad", "viscous friction at the elbow", "nonnegative"),
    (cf1, "N*m", "Coulomb friction at the shoulder, cf1 atan(100 dq1)", "nonnegative"),
    (cf2, "N*m", "Coulomb friction at the elbow, cf2 atan(100 dq2)", "nonnegative"),
    (Ir, "kg*m^2", "rotor inertia of each motor", "nonnegative"),
    (gr, "1", "gear ratio of each motor", "positive"),
    (g, "m/s^2", "gravitational acceleration", "positive"),
)

# The makers' hand-written model, typed from their README: the claims the derivation must meet.
_c2, _s2, _s12 = sp.cos(q2), sp.sin(q2), sp.sin(q1 + q2)
_M = sp.Matrix(
    [
        [I1 + I2 + m2 * l1**2 + 2 * m2 * l1 * r2 * _c2 + gr**2 * Ir + Ir, I2 + m2 * l1 * r2 * _c2 - gr * Ir],
        [I2 + m2 * l1 * r2 * _c2 - gr * Ir, I2 + gr**2 * Ir],
    ]
)
_C_QD = sp.Matrix(
    [-2 * m2 * l1 * r2 * _s2 * dq1 * dq2 - m2 * l1 * r2 * _s2 * dq2**2, m2 * l1 * r2 * _s2 * dq1**2]
)
_G_THEIRS = sp.Matrix(
    [-m1 * g * r1 * sp.sin(q1) - m2 * g * (l1 * sp.sin(q1) + r2 * _s12), -m2 * g * r2 * _s12]
)
_F = sp.Matrix([b1 * dq1 + cf1 * sp.atan(100 * dq1), b2 * dq2 + cf2 * sp.atan(100 * dq2)])
_ROTOR_M = sp.Matrix([[(gr**2 + 1) * Ir, -gr * Ir], [-gr * Ir, gr**2 * Ir]])


def rig_model(name: str, actuated: tuple[int, ...]) -> LagrangianModel:
    """The rig with motors driving the joints ``actuated`` (1-based), the others free."""
    defaults = {
        **MODEL_1_0,
        "tl1": TORQUE_LIMIT if 1 in actuated else 0.0,
        "tl2": TORQUE_LIMIT if 2 in actuated else 0.0,
    }
    parameters = tuple(
        Parameter(symbol, unit, defaults[symbol.name], description, rule)
        for symbol, unit, description, rule in (
            *_PARAMETERS,
            (tl1, "N*m", "torque limit of the shoulder motor (0: off)", "nonnegative"),
            (tl2, "N*m", "torque limit of the elbow motor (0: off)", "nonnegative"),
        )
    )
    elbow = sp.Matrix([l1 * sp.sin(q1), -l1 * sp.cos(q1)])
    links = (
        RigidBody.about_joint("link 1", m1, sp.Matrix([r1 * sp.sin(q1), -r1 * sp.cos(q1)]), q1, I1, r1),
        RigidBody.about_joint(
            "link 2",
            m2,
            elbow + sp.Matrix([r2 * sp.sin(q1 + q2), -r2 * sp.cos(q1 + q2)]),
            q1 + q2,
            I2,
            r2,
        ),
    )
    rotors = (
        Rotor("rotor of motor 1 (on the base)", Ir, sp.S.Zero, q1, gr),
        Rotor("rotor of motor 2 (on link 1)", Ir, q1, q2, -gr),
    )
    taus, limits = (tau1, tau2), (tl1, tl2)
    input_map = sp.eye(2)[:, [j - 1 for j in actuated]]
    return LagrangianModel(
        name=name,
        title={
            "double_pendulum": "Double pendulum rig, both motors (fully actuated)",
            "acrobot": "Double pendulum rig as acrobot (elbow motor only)",
            "pendubot": "Double pendulum rig as pendubot (shoulder motor only)",
        }[name],
        coordinates=(
            Coordinate(q1, dq1, ddq1, "rad", "rad/s", "shoulder angle from the downward vertical"),
            Coordinate(q2, dq2, ddq2, "rad", "rad/s", "elbow angle relative to link 1"),
        ),
        bodies=links,
        gravity=sp.Matrix([0, -g]),
        potential_offset=g * (m1 * r1 + m2 * (l1 + r2)),  # P = 0 hanging straight down
        dissipation=sp.Rational(1, 2) * (b1 * dq1**2 + b2 * dq2**2),
        friction_forces=joint_friction(sp.Matrix([dq1, dq2]), [cf1, cf2], law="atan", sharpness=100),
        inputs=tuple(taus[j - 1] for j in actuated),
        input_units=("N*m",) * len(actuated),
        input_map=input_map,
        # the paper's computed torque needs both motors; with one, its collocated counterpart
        designs=("computed_torque",) if len(actuated) == 2 else ("collocated_pfl",),
        parameters=parameters,
        rotors=rotors,
        torque_limits=tuple(limits[j - 1] for j in actuated),
        claims=(
            Claim("5.M", "mass matrix (the makers' hand formula)", _M),
            Claim("5.M.rotors", "rotor terms of M: (gr^2 + 1) Ir, -gr Ir, gr^2 Ir", _ROTOR_M),
            Claim("5.C", "Coriolis and centrifugal terms C qd", _C_QD),
            Claim("5.G", "gravity: dP/dq, minus the makers' G", -_G_THEIRS),
            Claim("5.F", "friction b qd + cf atan(100 qd)", _F),
        ),
    )


MODELS = (
    rig_model("double_pendulum", (1, 2)),
    rig_model("acrobot", (2,)),
    rig_model("pendubot", (1,)),
)
