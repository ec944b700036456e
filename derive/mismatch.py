"""Model mismatch: the closed loop when the controller's parameters p^ differ from the plant's p.

The paper's eq. (18)-(19) hold only for an exact model. With the tracking law of eq. (12), (17)
computed on p^ and the plant on p, the loop at rest with zero reference (q = qd = 0, q_d = qd_d =
qdd_d = 0) is still an equilibrium (gravity and friction vanish there for both models), and its
linearisation is the second-order system

    M(0) dq'' + D dq' + S dq = 0,  S = d(h - B u^)/dq,  D = d(h - B u^)/dqd  at rest,

with M the plant's mass matrix, h its bias forces and u^ the controller's torque. For one
coordinate that is s^2 + a1 s + a0 with a1 = D / M, a0 = S / M, and Routh–Hurwitz (Hurwitz
determinants a1 > 0 and a1 a0 > 0) makes it asymptotically stable iff a1 > 0 and a0 > 0. With one
parameter wrong alone, p^_j = r p_j, a1 and a0 are polynomials in the ratio r: their coefficients
are what the runtime solves the stability intervals of r from, exactly. For several coordinates
the runtime finds the eigenvalues of [[0, I], [-M^-1 S, -M^-1 D]] numerically.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from derive import units
from derive.analysis import DerivationError
from derive.codegen import Argument, Function, matrix_argument, vector_argument
from derive.control import Tracking
from derive.euler_lagrange import Dynamics

if TYPE_CHECKING:
    from derive.dynamics import Signals

#: The highest power of the ratio p^_j / p_j in a1 and a0 (L^ enters as L^^2).
RATIO_DEGREE = 2


@dataclass(frozen=True)
class Mismatch:
    """The mismatched loop linearised at rest with zero reference."""

    inertia: sp.Matrix  # M(0) of the plant
    stiffness: sp.Matrix  # S = d(h - B u^)/dq at rest
    damping: sp.Matrix  # D = d(h - B u^)/dqd at rest
    # one coordinate only (None otherwise): the state matrix, s^2 + a1 s + a0, the Hurwitz
    # determinants, and per parameter the coefficients of r^0..r^2 in a1 and in a0
    state_matrix: sp.Matrix | None
    characteristic: sp.Expr | None
    coefficients: sp.Matrix | None  # [a1, a0]
    hurwitz: sp.Matrix | None  # [Delta_1, Delta_2]
    ratio_polynomials: sp.Matrix | None  # (P, 2 (RATIO_DEGREE + 1)): a1 coefficients, then a0's
    ratio: sp.Symbol  # r = p^_j / p_j
    laplace: sp.Symbol  # s


def _zero(expr: sp.Matrix) -> bool:
    return all(sp.simplify(e) == 0 for e in expr)


def mismatch(dyn: Dynamics, track: Tracking, controller_parameters: tuple[sp.Symbol, ...]) -> Mismatch:
    """Linearise the loop of eq. (12), (17) on the controller's parameters at rest (zero reference)."""
    model, n = dyn.model, dyn.dof
    to_ctrl = dict(zip(model.parameter_symbols, controller_parameters))
    torque = track.law.xreplace(to_ctrl)
    rest = {s: 0 for s in (*dyn.state, *track.reference, *track.reference_acceleration)}
    # M qdd = B u^ - h: the residual r(x) = h - B u^ gives M(0) dqdd = -dr/dx dx at rest, the
    # dM/dq qdd term vanishing with qdd = 0 there
    residual = dyn.bias - dyn.input_map * torque
    if not _zero(residual.xreplace(rest)):
        raise DerivationError(
            "mismatch: rest with zero reference is not an equilibrium of the mismatched loop"
        )
    q, qd = dyn.state[:n, :], dyn.state[n:, :]
    stiffness = residual.jacobian(q).xreplace(rest).applyfunc(sp.simplify)
    damping = residual.jacobian(qd).xreplace(rest).applyfunc(sp.simplify)
    inertia = dyn.mass_matrix.xreplace(rest).applyfunc(sp.simplify)
    _check_structure(dyn, track, to_ctrl, inertia, stiffness, damping)

    ratio, s = sp.Symbol("r", positive=True), sp.Symbol("s")
    if n != 1:
        return Mismatch(inertia, stiffness, damping, None, None, None, None, None, ratio, s)

    a1 = sp.simplify(damping[0] / inertia[0])
    a0 = sp.simplify(stiffness[0] / inertia[0])
    state_matrix = sp.Matrix([[0, 1], [-a0, -a1]])
    closed = _closed_loop_rest_jacobian(dyn, torque, rest)
    if not _zero(closed - state_matrix):
        raise DerivationError("mismatch: the Jacobian of the closed loop at rest is not [[0, 1], [-a0, -a1]]")
    characteristic = sp.expand((s * sp.eye(2) - state_matrix).det())
    if sp.simplify(characteristic - (s**2 + a1 * s + a0)) != 0:
        raise DerivationError("mismatch: det(s I - A) is not s^2 + a1 s + a0")
    hurwitz = _hurwitz_determinants([sp.S.One, a1, a0])
    return Mismatch(
        inertia,
        stiffness,
        damping,
        state_matrix,
        s**2 + a1 * s + a0,
        sp.Matrix([a1, a0]),
        hurwitz,
        _ratio_polynomials(model.parameter_symbols, controller_parameters, a1, a0, ratio),
        ratio,
        s,
    )


def _check_structure(
    dyn: Dynamics,
    track: Tracking,
    to_ctrl: dict[sp.Symbol, sp.Symbol],
    inertia: sp.Matrix,
    stiffness: sp.Matrix,
    damping: sp.Matrix,
) -> None:
    """S = M^(0) K1 + G_q - G^_q and D = M^(0) K2 + F_qd - F^_qd (B = I), the form a person
    expects, from the plant's and the controller's gravity and friction separately."""
    n = dyn.dof
    if dyn.input_map != sp.eye(n):
        return  # the form below is written for B = I; the derived S, D stand on their own
    q, qd = dyn.state[:n, :], dyn.state[n:, :]
    rest = {s: 0 for s in dyn.state}
    k1 = sp.diag(*track.gains[:, 0])
    k2 = sp.diag(*track.gains[:, 1])
    inertia_ctrl = inertia.xreplace(to_ctrl)
    gravity_q = dyn.gravity.jacobian(q).xreplace(rest)
    friction_qd = dyn.friction.jacobian(qd).xreplace(rest)
    expected_s = inertia_ctrl * k1 + gravity_q - gravity_q.xreplace(to_ctrl)
    expected_d = inertia_ctrl * k2 + friction_qd - friction_qd.xreplace(to_ctrl)
    if not _zero(stiffness - expected_s) or not _zero(damping - expected_d):
        raise DerivationError("mismatch: S or D differs from M^(0) K + (plant - controller) gradients")


def _closed_loop_rest_jacobian(dyn: Dynamics, torque: sp.Matrix, rest: dict[sp.Symbol, int]) -> sp.Matrix:
    """The second route, one coordinate: d/dx of the closed-form f(x) + g(x) u^ at rest."""
    closed = dyn.xdot.xreplace(dict(zip(dyn.inputs, torque)))
    return closed.jacobian(dyn.state).xreplace(rest).applyfunc(sp.simplify)


def _hurwitz_determinants(coefficients: list[sp.Expr]) -> sp.Matrix:
    """The leading principal minors of the Hurwitz matrix of c0 s^n + c1 s^(n-1) + ... + cn."""
    degree = len(coefficients) - 1

    def c(k: int) -> sp.Expr:
        return coefficients[k] if 0 <= k <= degree else sp.S.Zero

    hurwitz = sp.Matrix(degree, degree, lambda i, j: c(2 * j - i + 1))
    return sp.Matrix([sp.factor(hurwitz[:k, :k].det()) for k in range(1, degree + 1)])


def _ratio_polynomials(
    plant: list[sp.Symbol], controller: tuple[sp.Symbol, ...], a1: sp.Expr, a0: sp.Expr, ratio: sp.Symbol
) -> sp.Matrix:
    """Row j: the coefficients of r^0..r^2 of a1, then of a0, with p^_j = r p_j and every other
    p^ = p; refused when either is not a polynomial of degree <= RATIO_DEGREE in r."""
    exact = dict(zip(controller, plant))
    rows = []
    for p, pc in zip(plant, controller):
        scaled = {**exact, pc: ratio * p}
        row: list[sp.Expr] = []
        for expr in (a1, a0):
            try:
                poly = sp.Poly(sp.expand(expr.xreplace(scaled)), ratio)
            except sp.PolynomialError:
                poly = None
            if poly is None or poly.degree() > RATIO_DEGREE:
                raise DerivationError(f"mismatch: a1 or a0 is not a polynomial of degree <= 2 in {pc}/{p}")
            row += [sp.simplify(poly.coeff_monomial(ratio**k)) for k in range(RATIO_DEGREE + 1)]
        rows.append(row)
    return sp.Matrix(rows)


def functions(
    mis: Mismatch, K: Argument, p: Argument, p_plant: Argument, p_ctrl: Argument, s: Signals
) -> list[Function]:
    """The generated functions of the mismatched loop at rest: M(0), S, D for every model; for
    one coordinate also [a1, a0] and the ratio polynomials. Units from the model's ``s``."""
    stiffness = units.summary([f / q for f in s.force for q in s.coordinate])
    damping = units.summary([f / r for f in s.force for r in s.rate])
    beyond = "beyond the paper: eq. (12), (17) on p^ != p, at rest"
    found = [
        Function(
            "mismatch_rest",
            "the loop whose controller believes p_ctrl, linearised at rest with zero reference: "
            "M0 dq'' + D dq' + S dq = 0",
            beyond,
            (K, p_plant, p_ctrl),
            (
                matrix_argument("M0", "the plant's mass matrix at rest", mis.inertia, s.inertia()),
                matrix_argument("S", "stiffness d(h - u^)/dq at rest", mis.stiffness, stiffness),
                matrix_argument("D", "damping d(h - u^)/dqd at rest", mis.damping, damping),
            ),
        )
    ]
    if mis.coefficients is None or mis.ratio_polynomials is None:
        return found
    # s^2 + a1 s + a0: a1 is a damping per inertia, a0 a stiffness per inertia
    force, coordinate, rate, acceleration = s.force[0], s.coordinate[0], s.rate[0], s.acceleration[0]
    a1 = (force / rate / (force / acceleration)).base().text
    a0 = (force / coordinate / (force / acceleration)).base().text
    columns = ", ".join(f"{which}_r{k}" for which in ("a1", "a0") for k in range(RATIO_DEGREE + 1))
    return [
        *found,
        Function(
            "mismatch_coefficients",
            "a1, a0 of the characteristic polynomial s^2 + a1 s + a0 of the mismatched loop at rest; "
            "asymptotically stable iff a1 > 0 and a0 > 0 (Routh-Hurwitz)",
            beyond,
            (K, p_plant, p_ctrl),
            (
                vector_argument(
                    "a",
                    "[a1, a0]",
                    [("a1", mis.coefficients[0], a1), ("a0", mis.coefficients[1], a0)],
                ),
            ),
        ),
        Function(
            "mismatch_ratio_polynomials",
            "a1 and a0 as polynomials in r = p^_j / p_j when parameter j alone is wrong (a row per "
            f"parameter of p, columns {columns})",
            beyond,
            (K, p),
            (
                matrix_argument(
                    "coefficients",
                    f"row j: a1 = sum a1_rk r^k [{a1}], a0 = sum a0_rk r^k [{a0}]",
                    mis.ratio_polynomials,
                    f"{a1} (a1), {a0} (a0)",
                ),
            ),
        ),
    ]
