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

    state_weights: tuple[sp.Symbol, ...]  # Q1_1 .. Q1_n, Q2_1 .. Q2_n
    input_weights: tuple[sp.Symbol, ...]  # R_1 .. R_n
    riccati: sp.Matrix  # P, positive definite
    gains: sp.Matrix  # a row [K1_i, K2_i] per joint: v_i = -K1_i q_i - K2_i qd_i


@dataclass(frozen=True)
class Tracking:
    """The tracking law (eq. (17)) and the closed-loop error dynamics (eq. (18)-(19))."""

    reference: sp.Matrix  # [q_d; qd_d]
    reference_acceleration: sp.Matrix  # qdd_d
    gains: sp.Matrix  # K, a row [K1_i, K2_i] per joint
    outer_law: sp.Matrix  # v
    law: sp.Matrix  # u = alpha + beta v
    error: sp.Matrix  # [e; e_dot], e = q_d - q
    error_matrix: sp.Matrix  # eq. (18)
    error_eigenvalues: sp.Matrix  # eq. (19)


def joint_suffix(i: int, n: int) -> str:
    """The suffix that names joint ``i`` (0-based) of ``n``: none for one joint (the paper's
    names), else ``_1 .. _n``."""
    return "" if n == 1 else f"_{i + 1}"


def joint_symbols(base: str, n: int, **assumptions: bool) -> list[sp.Symbol]:
    """``base`` for one joint (the paper's names), else ``base_1 .. base_n``."""
    return [sp.Symbol(f"{base}{joint_suffix(i, n)}", **assumptions) for i in range(n)]


def brunovsky(n: int) -> tuple[sp.Matrix, sp.Matrix]:
    """``A = [[0, I], [0, 0]]``, ``B = [[0], [I]]``: n double integrators (eq. (13))."""
    A = sp.Matrix.vstack(sp.Matrix.hstack(sp.zeros(n), sp.eye(n)), sp.zeros(n, 2 * n))
    return A, sp.Matrix.vstack(sp.zeros(n), sp.eye(n))


def computed_torque(dyn: Dynamics, v: sp.Matrix) -> ComputedTorque:
    """Invert the dynamics: the torque that makes ``qdd = v`` (eq. (12)), checked symbolically.

    With ``u = B^-1 (M v + h)``, ``M qdd + h - B u = M (qdd - v)``, and M is positive definite, so
    the loop is n double integrators (eq. (13)). That needs B invertible: a model with fewer
    independent inputs than coordinates (underactuated) is refused, naming the rank of B.
    """
    n = dyn.dof
    rank = dyn.input_map.rank()
    if dyn.input_map.shape != (n, n) or rank != n:
        raise DerivationError(
            f"eq. (12): computed torque needs one independent input per coordinate, but the input map B "
            f"is {dyn.input_map.shape[0]}x{dyn.input_map.shape[1]} of rank {rank} for {n} coordinates "
            "(underactuated: qdd = v cannot be imposed)"
        )
    B_inv = dyn.input_map.inv()
    alpha = sp.simplify(B_inv * dyn.bias)
    beta = sp.simplify(B_inv * dyn.mass_matrix)
    law = alpha + beta * v
    gap = dyn.generalised_forces - dyn.input_map * law - dyn.mass_matrix * (dyn.model.qdd - v)
    if gap.applyfunc(sp.simplify) != sp.zeros(n, 1):
        raise DerivationError("eq. (13): computed torque does not leave M (qdd - v) = 0")
    A, B = brunovsky(n)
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


def lq_design(
    ct: ComputedTorque,
    position_weights: list[sp.Symbol],
    rate_weights: list[sp.Symbol],
    input_weights: list[sp.Symbol],
) -> LQDesign:
    """LQ gains of the Brunovsky form (eq. (16)) for Q = diag(Q1_i, Q2_i), R = diag(R_i).

    Diagonal weights decouple the n double integrators: the Riccati equation of one joint is
    solved symbolically, and the block-diagonal P built from it is shown to solve the whole
    2n-state equation (the stabilising solution is unique, so it is the one). Off-diagonal
    weights would couple the joints and leave no closed form per joint: they are not offered.
    """
    n = len(input_weights)
    q1, q2, r = (
        sp.Symbol("Q1", positive=True),
        sp.Symbol("Q2", nonnegative=True),
        sp.Symbol("R", positive=True),
    )
    A1, B1 = brunovsky(1)
    P1 = riccati(A1, B1, sp.diag(q1, q2), sp.Matrix([[r]]))
    P = sp.zeros(2 * n, 2 * n)
    for i in range(n):
        joint = P1.subs(
            {q1: position_weights[i], q2: rate_weights[i], r: input_weights[i]}, simultaneous=True
        )
        for a, row in enumerate((i, n + i)):
            for b, col in enumerate((i, n + i)):
                P[row, col] = joint[a, b]
    Q, R = sp.diag(*position_weights, *rate_weights), sp.diag(*input_weights)
    residual = (ct.A.T * P + P * ct.A - P * ct.B * R.inv() * ct.B.T * P + Q).applyfunc(sp.simplify)
    if residual != sp.zeros(2 * n, 2 * n):
        raise DerivationError("eq. (16): the per-joint Riccati solutions do not solve the coupled equation")
    full = (R.inv() * ct.B.T * P).applyfunc(_root_of_square)
    gains = sp.Matrix([[full[i, i], full[i, n + i]] for i in range(n)])
    others = [full[i, j] for i in range(n) for j in range(2 * n) if j not in (i, n + i)]
    if any(sp.simplify(x) != 0 for x in others):
        raise DerivationError("eq. (16): the LQ gains couple the joints")
    return LQDesign((*position_weights, *rate_weights), tuple(input_weights), P, gains)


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
    """``v_i = qdd_d,i + K1_i e_i + K2_i e_dot_i`` (eq. (17)) and the error dynamics (eq. (18)-(19)).

    For one coordinate the error dynamics are derived by substituting the law into the closed-form
    f(x) + g(x) u. For several, qdd = v is taken from :func:`computed_torque`'s symbolic check
    that the law leaves M (qdd - v) = 0 (M positive definite); then, with the state written as
    reference minus error, ``e_ddot = qdd_d - qdd`` must be linear in the error with gain
    coefficients only, and the joints must not couple.
    """
    n = dyn.dof
    e = reference - dyn.state
    outer_law = sp.Matrix(
        [reference_acceleration[i] + gains[i, 0] * e[i] + gains[i, 1] * e[n + i] for i in range(n)]
    )
    law = ct.law.subs(dict(zip(ct.outer_input, outer_law)))

    err = sp.Matrix([*joint_symbols("e", n, real=True), *joint_symbols("e_dot", n, real=True)])
    state_of_error = dict(zip(dyn.state, reference - err))
    qdd = dyn.xdot.subs(dict(zip(dyn.inputs, law)))[n:, :] if dyn.drift is not None else outer_law
    e_ddot = (reference_acceleration - qdd).subs(state_of_error).applyfunc(sp.simplify)
    error_rates = sp.Matrix.vstack(err[n:, :], e_ddot)
    error_matrix = error_rates.jacobian(err)
    if (error_rates - error_matrix * err).applyfunc(sp.simplify) != sp.zeros(2 * n, 1) or (
        error_matrix.free_symbols - set(gains)
    ):
        raise DerivationError(
            "eq. (18): the error dynamics are not linear in the error with gain coefficients"
        )

    lam = sp.Dummy("lambda")
    roots = []
    for i in range(n):
        block = error_matrix.extract([i, n + i], [i, n + i])
        k1, k2 = gains[i, 0], gains[i, 1]
        found = sp.roots((lam * sp.eye(2) - block).det(), lam, multiple=True)
        pair = [-k2 / 2 + sp.sqrt(k2**2 / 4 - k1), -k2 / 2 - sp.sqrt(k2**2 / 4 - k1)]
        if len(found) != 2 or not all(any(sp.simplify(r - o) == 0 for r in found) for o in pair):
            raise DerivationError("eq. (19): the closed-loop eigenvalues differ from the roots of eq. (18)")
        roots.append(pair)
    coupling = [error_matrix[a, b] for a in range(2 * n) for b in range(2 * n) if a % n != b % n]
    if any(c != 0 for c in coupling):
        raise DerivationError("eq. (18): the error dynamics couple the joints")
    return Tracking(
        reference=reference,
        reference_acceleration=reference_acceleration,
        gains=gains,
        outer_law=outer_law,
        law=law,
        error=err,
        error_matrix=error_matrix,
        error_eigenvalues=sp.Matrix(roots[0]) if n == 1 else sp.Matrix(roots),
    )
