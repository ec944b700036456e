"""The paper's actuated pendulum with viscous friction (section II, Fig. 1).

A point mass m on a massless link of length L pivots about the origin by the angle theta,
driven by the torque tau against gravity m g and viscous friction b (theta = 0 hangs down).
The claims below are the paper's equations typed by hand; the pipeline asserts each of them.
"""

from __future__ import annotations

import sympy as sp

from derive.model import Claim, Coordinate, LagrangianModel, Parameter, PointMass

theta, dtheta, ddtheta = sp.symbols("theta dtheta ddtheta", real=True)
m, L, g = sp.symbols("m L g", positive=True)
b = sp.Symbol("b", nonnegative=True)
tau = sp.Symbol("tau", real=True)

# Symbols of the paper's control design, named as the control stage names them.
v, k = sp.Symbol("v", real=True), sp.Symbol("k", integer=True)
K1, K2, Q1, R = sp.symbols("K1 K2 Q1 R", positive=True)
Q2 = sp.Symbol("Q2", nonnegative=True)

# The controller's own copy of the parameters, named as the pipeline names them (mismatch claims).
m_c, L_c, g_c = sp.symbols("m_c L_c g_c", positive=True)
b_c = sp.Symbol("b_c", nonnegative=True)

_T = -b / (m * L**2)  # trace of A, eq. (10)
_D = (-1) ** k * g / L  # determinant of A, eq. (10)

MODEL = LagrangianModel(
    name="pendulum",
    title="Actuated pendulum with viscous friction",
    coordinates=(Coordinate(theta, dtheta, ddtheta, "rad", "rad/s", "angle from the downward vertical"),),
    bodies=(PointMass("the point mass", m, sp.Matrix([L * sp.sin(theta), -L * sp.cos(theta)])),),
    gravity=sp.Matrix([0, -g]),
    potential_offset=m * g * L,  # P = 0 at the hanging rest position, as eq. (4)
    dissipation=sp.Rational(1, 2) * b * dtheta**2,
    inputs=(tau,),
    input_units=("N*m",),
    input_map=sp.Matrix([[1]]),
    designs=("computed_torque",),
    parameters=(
        Parameter(m, "kg", 0.1, "point mass", "positive"),
        Parameter(L, "m", 0.15, "link length", "positive"),
        Parameter(g, "m/s^2", 9.81, "gravitational acceleration", "positive"),
        Parameter(b, "N*m*s/rad", 5e-3, "viscous friction coefficient", "nonnegative"),
    ),
    claims=(
        Claim("1", "position of the point mass", sp.Matrix([L * sp.sin(theta), -L * sp.cos(theta)])),
        Claim("2", "velocity of the point mass", sp.Matrix([L * sp.cos(theta), L * sp.sin(theta)]) * dtheta),
        Claim("3", "kinetic energy", sp.Rational(1, 2) * m * L**2 * dtheta**2),
        Claim("4", "potential energy (corrected, see misprints)", m * g * L * (1 - sp.cos(theta))),
        Claim("5", "equation of motion, tau =", m * L**2 * ddtheta + b * dtheta + m * g * L * sp.sin(theta)),
        Claim("7.f", "drift f(x)", sp.Matrix([dtheta, -g / L * sp.sin(theta) - b / (m * L**2) * dtheta])),
        Claim("7.g", "input vector g(x)", sp.Matrix([0, 1 / (m * L**2)])),
        Claim("8", "equilibria (k pi, 0)", sp.Matrix([k * sp.pi, 0])),
        Claim("9", "Jacobian of f", sp.Matrix([[0, 1], [-g / L * sp.cos(theta), -b / (m * L**2)]])),
        Claim(
            "10",
            "linearisation at (k pi, 0)",
            sp.Matrix([[0, 1], [(-1) ** (k + 1) * g / L, -b / (m * L**2)]]),
        ),
        Claim("10.T", "trace T", _T),
        Claim("10.D", "determinant D", _D),
        Claim(
            "11",
            "eigenvalues",
            sp.Matrix([_T / 2 + sp.sqrt(_T**2 / 4 - _D), _T / 2 - sp.sqrt(_T**2 / 4 - _D)]),
        ),
        Claim(
            "12", "computed torque u = alpha + beta v", m * g * L * sp.sin(theta) + b * dtheta + m * L**2 * v
        ),
        Claim("13.A", "Brunovsky A", sp.Matrix([[0, 1], [0, 0]])),
        Claim("13.B", "Brunovsky B", sp.Matrix([0, 1])),
        Claim("14", "controllability matrix [B AB]", sp.Matrix([[0, 1], [1, 0]])),
        Claim("16", "LQ gains", sp.Matrix([[sp.sqrt(Q1 / R), sp.sqrt(2 * sp.sqrt(Q1 / R) + Q2 / R)]])),
        Claim("18", "closed-loop error matrix", sp.Matrix([[0, 1], [-K1, -K2]])),
        Claim(
            "19",
            "closed-loop eigenvalues",
            sp.Matrix([-K2 / 2 + sp.sqrt(K2**2 / 4 - K1), -K2 / 2 - sp.sqrt(K2**2 / 4 - K1)]),
        ),
        # beyond the paper: the controller believes (m_c, L_c, g_c, b_c), the plant is (m, L, g, b)
        Claim(
            "M.S", "stiffness of the mismatched loop at rest", m_c * L_c**2 * K1 + m * g * L - m_c * g_c * L_c
        ),
        Claim("M.D", "damping of the mismatched loop at rest", m_c * L_c**2 * K2 + b - b_c),
        Claim("M.a1", "a1 of s^2 + a1 s + a0", (m_c * L_c**2 * K2 + b - b_c) / (m * L**2)),
        Claim(
            "M.a0", "a0 of s^2 + a1 s + a0", (m_c * L_c**2 * K1 + m * g * L - m_c * g_c * L_c) / (m * L**2)
        ),
    ),
    misprints=(
        "eq. (4) prints P = mg(L - y); with y = -L cos(theta) from eq. (1) that is "
        "mgL(1 + cos(theta)), which is largest at the hanging rest position. The physics, and the "
        "right-hand side of eq. (4) itself, is P = mg(L + y) = mgL(1 - cos(theta)); that is what "
        "is derived here.",
        "Section IV prints K = [4.72, 5.38] for Q1 = Q2 = 20, R = 1, but eq. (16) gives "
        "K1 = sqrt(20) = 4.4721 (K2 = 5.3800 agrees); 4.72 is 4.472 with a digit dropped.",
    ),
)

MODELS = (MODEL,)
