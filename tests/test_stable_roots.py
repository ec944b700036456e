"""The generated eigenvalue functions (eq. (11), (19)) without cancellation, and the Jacobian of the
closed loop against the hand-derived linearisation of a mismatched loop."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

import pendulum

mpmath.mp.dps = 50


def _exact_roots(center: float, discriminant: mpmath.mpf) -> list[mpmath.mpc]:
    c = mpmath.mpf(center)
    if discriminant >= 0:
        return [mpmath.mpc(c + mpmath.sqrt(discriminant)), mpmath.mpc(c - mpmath.sqrt(discriminant))]
    return [mpmath.mpc(c, mpmath.sqrt(-discriminant)), mpmath.mpc(c, -mpmath.sqrt(-discriminant))]


def _worst_relative(got: np.ndarray, exact: list[list[mpmath.mpc]]) -> float:
    return max(
        float(abs(mpmath.mpc(g.real, g.imag) - e) / abs(e))
        for row, ex in zip(got, exact)
        for g, e in zip(row, ex)
    )


def test_error_eigenvalues_to_the_last_digit(backend: pendulum.Model) -> None:
    """eq. (19) within 1e-14 of 50-digit roots for K over 1e-6 .. 1e6, real and complex pairs;
    the quadratic formula loses 6e-7 of the slow pole at K = [0.317, 1.04e5] (issue 7)."""
    rng = np.random.default_rng(19)
    K = np.exp(rng.uniform(np.log(1e-6), np.log(1e6), (1000, 2)))
    K = np.vstack([K, [[0.317, 1.04e5], [1.0, 2.0], [1e-6, 1e6], [1e6, 1e-6]]])
    exact = [_exact_roots(-k2 / 2, mpmath.mpf(k2) ** 2 / 4 - mpmath.mpf(k1)) for k1, k2 in K]
    got = backend.error_eigenvalues(K)
    assert _worst_relative(got, exact) <= 1e-14
    kinds = {bool(np.iscomplex(row[0])) for row in got}
    assert kinds == {True, False}  # both cases drawn
    slow = got[-4][0].real
    assert slow == pytest.approx(-0.317 / 1.04e5 * (1 + 0.317 / 1.04e5**2), rel=1e-14)


def test_jacobian_eigenvalues_to_the_last_digit(backend: pendulum.Model) -> None:
    """eq. (11) within 1e-14 of the 50-digit roots of the trace/determinant, including friction
    that dwarfs gravity (the case the quadratic formula gets wrong) and b = 0."""
    rng = np.random.default_rng(11)
    n = 500
    x = np.stack([rng.uniform(-20, 20, n), rng.uniform(-50, 50, n)], axis=-1)
    p = np.stack(
        [
            np.exp(rng.uniform(np.log(1e-3), np.log(1e2), n)),
            np.exp(rng.uniform(np.log(1e-2), np.log(10.0), n)),
            rng.uniform(0.1, 30.0, n),
            np.where(rng.random(n) < 0.1, 0.0, np.exp(rng.uniform(np.log(1e-5), np.log(1e3), n))),
        ],
        axis=-1,
    )
    exact = []
    for (theta, _), (m, L, g, b) in zip(x, p):
        T = -mpmath.mpf(b) / (mpmath.mpf(m) * mpmath.mpf(L) ** 2)
        D = mpmath.mpf(g) / mpmath.mpf(L) * mpmath.cos(mpmath.mpf(theta))
        exact.append(_exact_roots(T / 2, T**2 / 4 - D))
    assert _worst_relative(backend.jacobian_eigenvalues(x, p), exact) <= 1e-14


def test_closed_loop_jacobian_is_the_mismatched_linearisation(backend: pendulum.Model) -> None:
    """At rest with zero reference, m L^2 s^2 + (m^ L^2^ K2 + b - b^) s + (m^ L^2^ K1 + m g L - m^ g^ L^)
    is the characteristic polynomial of the loop whose controller believes p^ (typed by hand)."""
    rng = np.random.default_rng(6)
    n = 200
    plant = np.exp(rng.uniform(np.log(0.05), np.log(5.0), (n, 4))) * [0.1, 0.15, 9.81, 5e-3]
    ctrl = plant * np.exp(rng.uniform(np.log(0.5), np.log(2.0), (n, 4)))
    K = np.exp(rng.uniform(np.log(0.1), np.log(100.0), (n, 2)))
    A = backend.closed_loop_jacobian(np.zeros(2), np.zeros(2), 0.0, K, plant, ctrl)
    m, L, g, b = plant.T
    mh, Lh, gh, bh = ctrl.T
    inertia = m * L**2
    a1 = (mh * Lh**2 * K[:, 1] + b - bh) / inertia
    a0 = (mh * Lh**2 * K[:, 0] + m * g * L - mh * gh * Lh) / inertia
    expected = np.stack([np.zeros(n), np.ones(n), -a0, -a1], axis=-1).reshape(n, 2, 2)
    scale = np.abs(expected).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(A - expected) / scale) <= 1e-13
