"""Control design on any fully actuated Dynamics (section III of the paper).

Computed torque (eq. (12)) cancels the nonlinear dynamics and leaves the Brunovsky form
(eq. (13)); its controllability (eq. (14)), the LQ gains from the Riccati equation (eq. (15)-(16)),
the tracking law (eq. (17)) and the closed-loop error dynamics (eq. (18)-(19)) follow.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import sympy as sp

from derive.analysis import DerivationError
from derive.euler_lagrange import Dynamics


@dataclass(frozen=True)
class ComputedTorque:
    """``u = alpha(x) + beta(x) v`` (eq. (12)) and the linear system it leaves (eq. (13))."""

    outer_input: sp.Matrix  # v
    alpha: sp.Matrix
    beta: sp.Matrix
    law: sp.Matrix  # alpha + beta v
    A: sp.Matrix
    B: sp.Matrix


@dataclass(frozen=True)
class LQDesign:
    """Riccati solution of the Brunovsky form for Q = diag(weights), R (eq. (15)-(16))."""

    state_weights: tuple[sp.Symbol, ...]
    input_weight: sp.Symbol
    riccati: sp.Matrix  # P, positive definite
    gains: sp.Matrix  # K = R^-1 B^T P, a row


@dataclass(frozen=True)
class Tracking:
    """The tracking law (eq. (17)) and the closed-loop error dynamics (eq. (18)-(19))."""

    reference: sp.Matrix  # [q_d; qd_d]
    reference_acceleration: sp.Matrix  # qdd_d
    gains: sp.Matrix  # K, a row [K1, K2] per coordinate
    outer_law: sp.Matrix  # v
    law: sp.Matrix  # u = alpha + beta v
    error: sp.Matrix  # [e; e_dot], e = q_d - q
    error_matrix: sp.Matrix  # eq. (18)
    error_eigenvalues: sp.Matrix  # eq. (19)


def computed_torque(dyn: Dynamics, v: sp.Matrix) -> ComputedTorque:
    """Invert the dynamics: the torque that makes ``qdd = v``, and check eq. (13) symbolically."""
    B_inv = dyn.input_map.inv()
    alpha = sp.simplify(B_inv * (dyn.coriolis + dyn.gravity + dyn.friction))
    beta = sp.simplify(B_inv * dyn.mass_matrix)
    law = alpha + beta * v
    closed = sp.simplify(dyn.xdot.subs(dict(zip(dyn.inputs, law))))
    A, B = closed.jacobian(dyn.state), closed.jacobian(v)
    if (closed - A * dyn.state - B * v).applyfunc(sp.simplify) != sp.zeros(*closed.shape) or (
        A.free_symbols | B.free_symbols
    ):
        raise DerivationError("eq. (13): computed torque does not leave a constant linear system")
    return ComputedTorque(v, alpha, beta, law, A, B)


def controllability_matrix(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """``[B, AB, ..., A^(n-1) B]`` (eq. (14))."""
    blocks, block = [], B
    for _ in range(A.shape[0]):
        blocks.append(block)
        block = A * block
    return sp.Matrix.hstack(*blocks)


def _is_positive_definite_at(P: sp.Matrix, point: dict[sp.Symbol, float]) -> bool:
    values = P.subs(point).evalf(30)
    if any(abs(sp.im(x)) > 1e-20 for x in values):
        return False
    return all(sp.re(values[:i, :i].det()) > 0 for i in range(1, P.shape[0] + 1))


def riccati(A: sp.Matrix, B: sp.Matrix, Q: sp.Matrix, R: sp.Matrix, seed: int = 0) -> sp.Matrix:
    """The positive-definite solution P of ``A^T P + P A - P B R^-1 B^T P + Q = 0``.

    All solutions are found symbolically; the one positive definite at seeded random positive
    weights is kept, and there must be exactly one (the stabilising solution is unique).
    """
    n = A.shape[0]
    entries = sp.symbols(f"p0:{n * (n + 1) // 2}", real=True)
    P = sp.zeros(n, n)
    it = iter(entries)
    for i in range(n):
        for j in range(i, n):
            P[i, j] = P[j, i] = next(it)
    residual = A.T * P + P * A - P * B * R.inv() * B.T * P + Q
    candidates = sp.solve([residual[i, j] for i in range(n) for j in range(i, n)], entries, dict=True)
    rng = random.Random(seed)
    weights = sorted(Q.free_symbols | R.free_symbols, key=sp.default_sort_key)
    points = [{w: rng.uniform(0.1, 50.0) for w in weights} for _ in range(5)]
    chosen = [
        P.subs(sol)
        for sol in candidates
        if all(_is_positive_definite_at(P.subs(sol), point) for point in points)
    ]
    if len(chosen) != 1:
        raise DerivationError(f"eq. (16): {len(chosen)} positive-definite Riccati solutions, expected 1")
    solution = chosen[0].applyfunc(sp.simplify)
    check = (A.T * solution + solution * A - solution * B * R.inv() * B.T * solution + Q).applyfunc(
        sp.simplify
    )
    if check != sp.zeros(n, n):
        raise DerivationError("eq. (16): the chosen P does not solve the Riccati equation")
    return solution


def lq_design(ct: ComputedTorque, state_weights: tuple[sp.Symbol, ...], input_weight: sp.Symbol) -> LQDesign:
    """LQ gains of the Brunovsky form (eq. (16)): ``K = R^-1 B^T P``."""
    Q, R = sp.diag(*state_weights), sp.Matrix([[input_weight]])
    P = riccati(ct.A, ct.B, Q, R)
    gains = (R.inv() * ct.B.T * P).applyfunc(_root_of_square)
    return LQDesign(state_weights, input_weight, P, gains)


def _root_of_square(gain: sp.Expr) -> sp.Expr:
    """A positive gain as sqrt(expand(gain^2)): the Riccati solution gives K2 as
    sqrt(Q2 R + 2 R^(3/2) sqrt(Q1)) / R, whose intermediate R^(3/2) overflows in floating point
    long before K2 does; the same value written sqrt(2 sqrt(Q1/R) + Q2/R) is eq. (16)'s form."""
    gain = sp.simplify(gain)
    if not gain.is_positive:
        return gain
    return sp.sqrt(sp.expand(gain**2))


def tracking(
    dyn: Dynamics,
    ct: ComputedTorque,
    reference: sp.Matrix,
    reference_acceleration: sp.Matrix,
    gains: sp.Matrix,
) -> Tracking:
    """``v = qdd_d + K1 e + K2 e_dot`` (eq. (17)) and the error dynamics it gives (eq. (18)-(19)).

    The error dynamics are derived, not assumed: the law is substituted into the plant with the
    state written as reference minus error, and ``e_ddot = qdd_d - qdd`` must be linear in the error.
    """
    n = len(dyn.model.coordinates)
    if n != 1:
        raise DerivationError("eq. (17): the tracking law handles one coordinate so far")
    e = reference - dyn.state
    outer_law = reference_acceleration + sp.Matrix([gains[0] * e[0] + gains[1] * e[1]])
    law = ct.law.subs(dict(zip(ct.outer_input, outer_law)))

    err = sp.Matrix(sp.symbols("e e_dot", real=True))
    state_of_error = dict(zip(dyn.state, reference - err))
    xdot = dyn.xdot.subs(dict(zip(dyn.inputs, law)))
    e_ddot = sp.simplify((reference_acceleration[0] - xdot[1]).subs(state_of_error))
    error_rates = sp.Matrix([err[1], e_ddot])
    error_matrix = error_rates.jacobian(err)
    if sp.simplify(error_rates - error_matrix * err) != sp.zeros(2, 1) or error_matrix.free_symbols - set(
        gains
    ):
        raise DerivationError(
            "eq. (18): the error dynamics are not linear in the error with gain coefficients"
        )

    lam = sp.Dummy("lambda")
    roots = sp.roots((lam * sp.eye(2) - error_matrix).det(), lam, multiple=True)
    k1, k2 = gains
    ordered = [-k2 / 2 + sp.sqrt(k2**2 / 4 - k1), -k2 / 2 - sp.sqrt(k2**2 / 4 - k1)]
    if len(roots) != 2 or not all(any(sp.simplify(r - o) == 0 for r in roots) for o in ordered):
        raise DerivationError("eq. (19): the closed-loop eigenvalues differ from the roots of eq. (18)")
    return Tracking(
        reference=reference,
        reference_acceleration=reference_acceleration,
        gains=gains,
        outer_law=outer_law,
        law=law,
        error=err,
        error_matrix=error_matrix,
        error_eigenvalues=sp.Matrix(ordered),
    )
