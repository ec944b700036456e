"""Linear designs on a linearisation: Riccati solutions, zero-order hold, sampled-data stability.

Everything here is matrix arithmetic on (A, B) pairs that :class:`pendulum.Mechanism` gets from the
generated Jacobians (:meth:`~pendulum.Mechanism.linearise`); nothing here knows a model. The
conventions are python-control's:

- :func:`lqr`: u = -K x minimises the integral of x'Qx + u'Ru; (K, S, E) with S the stabilising
  solution of A'S + SA - S B R^-1 B'S + Q = 0 and E the eigenvalues of A - B K;
- :func:`dlqr`: u_k = -K x_k minimises the sum of x_k'Q x_k + u_k'R u_k; S solves
  A'SA - S - A'SB (R + B'SB)^-1 B'SA + Q = 0, K = (R + B'SB)^-1 B'SA, E = eig(A - B K);
- :func:`zoh`: the exact zero-order-hold discretisation, control.c2d(..., 'zoh').

SciPy (``solve_continuous_are``, ``solve_discrete_are``, ``expm``) is imported when a function
that needs it is first called.

The computed-torque design's linear system (eq. (13), n decoupled double integrators) has closed
forms for both the hold and the stability of its sampled-data loop: :func:`double_integrator_zoh`
and :func:`largest_stable_period`. derive does not print them (they involve no model), so they are
written once here, from their definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar

Array = NDArray[np.float64]
#: |z| of a discrete eigenvalue or Re(lambda) of a continuous one within this of the stability
#: boundary (relative to the largest eigenvalue) counts as on it: not stabilisable/detectable there.
BOUNDARY_TOLERANCE = 1e-10
#: a weight matrix is symmetric when |W - W'| <= this times max |W|.
SYMMETRY_TOLERANCE = 1e-12


# ----------------------------------------------------------------------------- the double integrator


def double_integrator(n: int) -> tuple[Array, Array]:
    """(A, B) of n decoupled double integrators, eq. (13), for x = [q, qd]: A = [[0, I], [0, 0]],
    B = [[0], [I]] with n x n blocks (the computed-torque design's linear system)."""
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    B = np.vstack([np.zeros((n, n)), np.eye(n)])
    return A, B


def double_integrator_zoh(h: float, n: int) -> tuple[Array, Array]:
    """The exact zero-order hold of :func:`double_integrator` over a period h [s], in closed form.

    A held v over [0, h] moves a joint by q(h) = q + h qd + h^2/2 v and qd(h) = qd + h v: per
    joint Ad = [[1, h], [0, 1]], Bd = [h^2/2, h], here in the [q, qd] layout:
    Ad = [[I, hI], [0, I]], Bd = [[h^2/2 I], [h I]] (it is expm of [[A, B], [0, 0]] h, whose
    series stops after the h^2 term since A^2 = 0).
    """
    h = _period(h)
    eye = np.eye(n)
    Ad = np.block([[eye, h * eye], [np.zeros((n, n)), eye]])
    Bd = np.vstack([0.5 * h * h * eye, h * eye])
    return Ad, Bd


def largest_stable_period(K: ArrayLike) -> Array:
    """The supremum h* of the control periods for which computed torque with per-joint gains
    K = [K1, K2] (eq. (17)), sampled and held, is stable: h* = min(2 / K2, 2 K2 / K1) per joint.

    Sampled, the error of a joint follows e_{k+1} = (Ad - Bd [K1, K2]) e_k with Ad, Bd of
    :func:`double_integrator_zoh`: characteristic polynomial z^2 - T z + D with
    T = 2 - K1 h^2/2 - K2 h and D = 1 - K2 h + K1 h^2/2. Jury's conditions for both roots inside
    the unit circle: 1 - T + D = K1 h^2 > 0 (always), 1 + T + D = 4 - 2 K2 h > 0 (h < 2 / K2),
    and |D| < 1: D < 1 is h < 2 K2 / K1, and D > -1 holds whenever h < 2 / K2 (then
    1 + D = 2 - K2 h + K1 h^2/2 > 0). So the stable periods are exactly 0 < h < h*.

    Parameters
    ----------
    K : array_like (..., 2)
        Gains [K1, K2], both > 0.

    Returns
    -------
    ndarray (...,)
        h* [s].
    """
    gains = np.asarray(K, dtype=np.float64)
    K1, K2 = gains[..., 0], gains[..., 1]
    return np.minimum(2.0 / K2, 2.0 * K2 / K1)


def sampled_error_eigenvalues(K: ArrayLike, h: float) -> NDArray[np.complex128]:
    """(..., 2) eigenvalues of Ad - Bd [K1, K2] (:func:`double_integrator_zoh`): the sampled-data
    error dynamics of each joint under computed torque held over a period h, sorted by |z|
    (largest last)."""
    gains = np.asarray(K, dtype=np.float64)
    Ad, Bd = double_integrator_zoh(h, 1)
    closed = Ad - Bd.reshape(2, 1) * gains[..., np.newaxis, :]  # (..., 2, 2)
    z = np.linalg.eigvals(closed).astype(np.complex128)
    return np.take_along_axis(z, np.argsort(np.abs(z), axis=-1), axis=-1)


@dataclass(frozen=True)
class PeriodCheck:
    """The sampled-data loop of computed torque at one control period, row by row of gains."""

    period: float
    unstable: NDArray[np.bool_]  # (R,): one row of gains (all shared) or one per trajectory
    row: int  # the row with the smallest largest-stable period
    joint: int  # its joint (0-based) that sets it
    gains: tuple[float, float]
    eigenvalue: complex  # the largest |z| of that joint at ``period``
    period_max: float  # h* of that joint: the largest stable period of every row

    def message(self) -> str:
        z = self.eigenvalue
        real = abs(z.imag) <= 1e-9 * max(abs(z), 1.0)
        text = f"{z.real:.6g}" if real else f"{z.real:.6g}{z.imag:+.6g}i"
        which = f" (trajectory {self.row})" if len(self.unstable) > 1 else ""
        K1, K2 = self.gains
        return (
            f"control_period = {self.period:g} s makes the sampled-data loop unstable{which}: the error "
            f"of joint {self.joint + 1} (K1 = {K1:.6g}, K2 = {K2:.6g}) under the torque's zero-order "
            f"hold has the discrete eigenvalue z = {text}, |z| = {abs(z):.6g} >= 1; the loop is stable "
            f"for control_period < {self.period_max:.6g} s = min(2/K2, 2 K2/K1); take a smaller one"
        )


def check_control_period(period: float, K: Array, dof: int) -> PeriodCheck:
    """The computed-torque loop sampled every ``period`` s, for gain rows K (R, 2 dof) of
    [K1_i, K2_i] per joint (the driver's layout), from the closed-loop discrete eigenvalues of
    the design's error dynamics (:func:`sampled_error_eigenvalues`; the controller's model taken
    as exact, no saturation or noise). A row is unstable when the period is not below its
    :func:`largest_stable_period`."""
    gains = np.asarray(K, dtype=np.float64).reshape(len(K), dof, 2)
    limits = largest_stable_period(gains)  # (R, dof)
    unstable = np.asarray(~(period < limits).all(axis=1), dtype=np.bool_)
    flat = int(np.argmin(limits))
    row, joint = divmod(flat, dof)
    z = sampled_error_eigenvalues(gains[row, joint], period)[-1]
    K1, K2 = (float(v) for v in gains[row, joint])
    return PeriodCheck(period, unstable, row, joint, (K1, K2), complex(z), float(limits[row, joint]))


# ----------------------------------------------------------------------------- checks


def _period(h: object) -> float:
    value = finite_scalar("h", h)
    if value <= 0:
        raise ValueError(f"h must be > 0 (the sample period [s]), got {value:g}")
    return value


def weight_matrix(name: str, value: ArrayLike, size: int, definite: bool) -> Array:
    """A symmetric weight (size, size) from a scalar (times I), a diagonal of ``size`` values or a
    matrix; positive definite (``definite``) or semidefinite, else a ValueError naming ``name``."""
    array = finite_array(name, value)
    if array.ndim == 0:
        array = array * np.eye(size)
    elif array.ndim == 1 and array.shape == (size,):
        array = np.diag(array)
    elif array.shape != (size, size):
        raise ValueError(
            f"{name} must be a scalar, {size} diagonal weights or a ({size}, {size}) matrix, "
            f"got shape {array.shape}"
        )
    scale = float(np.max(np.abs(array), initial=0.0))
    if np.max(np.abs(array - array.T), initial=0.0) > SYMMETRY_TOLERANCE * scale:
        raise ValueError(f"{name} must be symmetric")
    array = 0.5 * (array + array.T)
    smallest = float(np.linalg.eigvalsh(array)[0]) if size else 0.0
    # semidefinite up to the rounding of an eigensolver on a matrix of this size
    floor = 0.0 if definite else -1e-13 * max(scale, 1e-300)
    if definite and not smallest > 0 or smallest < floor:
        kind = "positive definite" if definite else "positive semidefinite"
        raise ValueError(f"{name} must be {kind}: its smallest eigenvalue is {smallest:.3g}")
    return array


def _uncontrollable_modes(A: Array, B: Array, discrete: bool) -> list[complex]:
    """The eigenvalues of A on or outside the stability boundary that B cannot move (PBH test:
    rank [A - lambda I, B] < n)."""
    n = len(A)
    scale = max(float(np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)), 1.0)
    bad = []
    for lam in np.linalg.eigvals(A):
        margin = abs(lam) - 1.0 if discrete else lam.real
        if margin < -BOUNDARY_TOLERANCE * scale:
            continue  # a stable mode needs no control
        pencil = np.hstack([A - lam * np.eye(n), B])
        s = np.linalg.svd(pencil, compute_uv=False)
        if s[-1] <= 1e-10 * max(s[0], 1e-300):
            bad.append(complex(lam))
    return bad


def _check_riccati_data(A: Array, B: Array, Q: Array, discrete: bool) -> None:
    """Stabilisable (A, B) and detectable (Q^1/2, A), each refused with the modes that fail."""
    word = "on or outside the unit circle" if discrete else "in the closed right half-plane"
    lost = _uncontrollable_modes(A, B, discrete)
    if lost:
        raise ValueError(
            f"(A, B) is not stabilisable: the eigenvalue(s) {_values(lost)} of A {word} cannot be "
            "moved by the inputs (the Riccati equation has no stabilising solution)"
        )
    # detectability of (Q^1/2, A) is stabilisability of the dual (A', Q^1/2)
    w, V = np.linalg.eigh(Q)
    root = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    unseen = _uncontrollable_modes(A.T, root, discrete)
    if unseen:
        raise ValueError(
            f"(Q, A) is not detectable: the eigenvalue(s) {_values(unseen)} of A {word} are not "
            "weighted by Q (give Q a weight on those states)"
        )


def _values(values: list[complex]) -> str:
    return ", ".join(
        f"{v.real:.6g}" if abs(v.imag) < 1e-12 else f"{v.real:.6g}{v.imag:+.6g}i" for v in values
    )


def _system(A: ArrayLike, B: ArrayLike) -> tuple[Array, Array]:
    A_ = finite_array("A", A)
    B_ = finite_array("B", B)
    if A_.ndim != 2 or A_.shape[0] != A_.shape[1] or B_.ndim != 2 or B_.shape[0] != A_.shape[0]:
        raise ValueError(f"A must be (n, n) and B (n, m), got {A_.shape} and {B_.shape}")
    return A_, B_


# ----------------------------------------------------------------------------- designs


def lqr(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> tuple[Array, Array, NDArray[np.complex128]]:
    """Continuous-time LQR (K, S, E) in control.lqr's convention, by scipy's ``solve_continuous_are``.

    Parameters
    ----------
    A, B : array_like (n, n), (n, m)
        The linear system x' = A x + B u.
    Q : array_like (n, n)
        State weight, symmetric positive semidefinite (a scalar or a diagonal allowed).
    R : array_like (m, m)
        Input weight, symmetric positive definite (a scalar or a diagonal allowed).

    Returns
    -------
    K : ndarray (m, n)
        u = -K x.
    S : ndarray (n, n)
        The stabilising Riccati solution.
    E : ndarray of complex (n,)
        eig(A - B K).

    Raises
    ------
    ValueError
        Bad shapes or weights; (A, B) not stabilisable or (Q, A) not detectable.
    """
    from scipy.linalg import solve_continuous_are

    A_, B_ = _system(A, B)
    Q_ = weight_matrix("Q", Q, len(A_), definite=False)
    R_ = weight_matrix("R", R, B_.shape[1], definite=True)
    _check_riccati_data(A_, B_, Q_, discrete=False)
    S = _solved(lambda: solve_continuous_are(A_, B_, Q_, R_))
    K = np.asarray(np.linalg.solve(R_, B_.T @ S), dtype=np.float64)
    return K, S, np.linalg.eigvals(A_ - B_ @ K).astype(np.complex128)


def dlqr(
    Ad: ArrayLike, Bd: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> tuple[Array, Array, NDArray[np.complex128]]:
    """Discrete-time LQR (K, S, E) in control.dlqr's convention, by scipy's ``solve_discrete_are``.

    Parameters
    ----------
    Ad, Bd : array_like (n, n), (n, m)
        The system x_{k+1} = Ad x_k + Bd u_k.
    Q, R : array_like
        Weights as for :func:`lqr`.

    Returns
    -------
    K : ndarray (m, n)
        u_k = -K x_k, K = (R + Bd'S Bd)^-1 Bd'S Ad.
    S : ndarray (n, n)
        The stabilising solution.
    E : ndarray of complex (n,)
        eig(Ad - Bd K).

    Raises
    ------
    ValueError
        As for :func:`lqr`, with the unit circle as the stability boundary.
    """
    from scipy.linalg import solve_discrete_are

    A_, B_ = _system(Ad, Bd)
    Q_ = weight_matrix("Q", Q, len(A_), definite=False)
    R_ = weight_matrix("R", R, B_.shape[1], definite=True)
    _check_riccati_data(A_, B_, Q_, discrete=True)
    S = _solved(lambda: solve_discrete_are(A_, B_, Q_, R_))
    K = np.asarray(np.linalg.solve(R_ + B_.T @ S @ B_, B_.T @ S @ A_), dtype=np.float64)
    return K, S, np.linalg.eigvals(A_ - B_ @ K).astype(np.complex128)


def _solved(solve: object) -> Array:
    """A SciPy Riccati solution, its failure (a Hamiltonian pencil with eigenvalues on the
    boundary, which the checks above leave only in near-degenerate cases) as a ValueError."""
    try:
        S = solve()  # type: ignore[operator]
    except (np.linalg.LinAlgError, ValueError) as error:
        raise ValueError(f"the Riccati equation has no stabilising solution: {error}") from None
    if not np.all(np.isfinite(S)):
        raise ValueError("the Riccati equation has no finite stabilising solution")
    return np.asarray(0.5 * (S + S.T), dtype=np.float64)


def zoh(A: ArrayLike, B: ArrayLike, h: float) -> tuple[Array, Array]:
    """The exact zero-order hold of x' = A x + B u over a period h [s]: (Ad, Bd) =
    (e^{A h}, int_0^h e^{A s} ds B), as the blocks of expm([[A, B], [0, 0]] h) (scipy.linalg.expm;
    control.c2d(sys, h, 'zoh'))."""
    from scipy.linalg import expm

    A_, B_ = _system(A, B)
    h = _period(h)
    n, m = B_.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A_
    augmented[:n, n:] = B_
    held = expm(augmented * h)
    return held[:n, :n], held[:n, n:]


def state_difference(x: ArrayLike, x_eq: ArrayLike, dof: int) -> Array:
    """x ⊖ x_eq: the state error with each coordinate's difference wrapped to (-pi, pi] (every
    coordinate of derive's models is an angle), the velocities subtracted; (..., 2 dof).

    The C driver's formula, ``d - 2 pi ceil((d - pi) / (2 pi))``, so that a Python controller and
    the driver's state feedback agree to the last bit; a difference already in (-pi, pi] is left
    exactly as it is (``mod(d + pi, 2 pi) - pi`` would round it)."""
    d = np.asarray(x, dtype=np.float64) - np.asarray(x_eq, dtype=np.float64)
    d = np.array(d, dtype=np.float64, copy=True)
    angles = d[..., :dof]
    d[..., :dof] = angles - 2 * math.pi * np.ceil((angles - math.pi) / (2 * math.pi))
    return d
