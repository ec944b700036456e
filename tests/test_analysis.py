"""Analysis against exact values: equilibria only where theta is one (issue 7.7), the closed-loop
eigenvalues to the last digit (7.11), and the linearisation of a mismatched loop (7.10)."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

import pendulum
from pendulum.paper.analysis import MAX_EQUILIBRIUM_INDEX, mismatched_loop

mpmath.mp.dps = 50
P = pendulum.PendulumParams()
G_OVER_L = P.g / P.L


# ----------------------------------------------------------------------------- equilibria (eq. (8)-(11))


@pytest.mark.parametrize("k", [10**15, 10**16 + 1, -(2**53), MAX_EQUILIBRIUM_INDEX + 1])
def test_equilibria_refuse_k_whose_theta_is_not_an_equilibrium(k):
    """At k = 10^15 the double k pi is 0.4 rad from an equilibrium, and 10^16 + 1 was called a
    stable spiral (it is a saddle): refused rather than answered wrongly."""
    with pytest.raises(ValueError, match=rf"^ks must be integers with \|k\| <= {MAX_EQUILIBRIUM_INDEX}, got"):
        pendulum.equilibria(ks=[0, k])


def test_equilibria_up_to_the_bound_are_equilibria_of_the_right_class():
    """|f(theta, 0)| <= 4e-10 g/L for |k| <= 10^6 (the bound stated at MAX_EQUILIBRIUM_INDEX); D is
    (-1)^k g/L to 1e-15 and the class alternates: odd k a saddle, even k the paper's stable spiral."""
    rng = np.random.default_rng(7)
    edge = [MAX_EQUILIBRIUM_INDEX - 1, MAX_EQUILIBRIUM_INDEX]
    ks = np.concatenate(
        [edge, np.negative(edge), rng.integers(-MAX_EQUILIBRIUM_INDEX, MAX_EQUILIBRIUM_INDEX, 200)]
    )
    eqs = pendulum.equilibria(P, ks)
    x = np.array([[e.theta, e.dtheta] for e in eqs])
    assert np.max(np.abs(pendulum.model().f(x, P))) <= 4e-10 * G_OVER_L
    for e in eqs:
        assert e.determinant == pytest.approx((-1) ** e.k * G_OVER_L, rel=1e-15)
        assert e.kind == ("saddle" if e.k % 2 else "stable spiral")


# ----------------------------------------------------------------------------- eq. (19) to the last digit


def _exact_roots(a1: mpmath.mpf, a0: mpmath.mpf) -> list[mpmath.mpc]:
    """The roots of s^2 + a1 s + a0 at 50 digits (the quadratic formula cancels at most ~25 here)."""
    root = mpmath.sqrt(mpmath.mpc(a1**2 / 4 - a0))
    return [-a1 / 2 + root, -a1 / 2 - root]


def _relative_errors(got: np.ndarray, exact: list[mpmath.mpc]) -> list[float]:
    """Each computed root against the nearest exact one, relative to the root's modulus."""
    return [
        float(min(abs(mpmath.mpc(g.real, g.imag) - e) for e in exact) / abs(e)) for g, e in zip(got, exact)
    ]


def test_closed_loop_eigenvalues_to_the_last_digit():
    """closed_loop_eigenvalues(K) within 1e-14 (relative, per root) of 50-digit roots of
    s^2 + K2 s + K1 for log-uniform K over 1e-6 .. 1e6, real and complex pairs. The quadratic
    formula -K2/2 + sqrt(K2^2/4 - K1) gave the slow pole of K = [0.317, 1.04e5] to only 1e-6."""
    rng = np.random.default_rng(19)
    K = np.exp(rng.uniform(math.log(1e-6), math.log(1e6), (400, 2)))
    K = np.vstack([[[0.317, 1.04e5]], K])
    worst, kinds = 0.0, set()
    for k1, k2 in K:
        got = pendulum.closed_loop_eigenvalues([k1, k2])
        worst = max(worst, *_relative_errors(got, _exact_roots(mpmath.mpf(k2), mpmath.mpf(k1))))
        kinds.add(pendulum.eigen_class(got))
    assert worst <= 1e-14
    assert {"real distinct", "complex"} <= kinds  # both cases drawn
    slow = pendulum.closed_loop_eigenvalues([0.317, 1.04e5])[0]
    # -K1/K2 (1 + K1/K2^2 + ...): the series of the small root
    assert slow.real == pytest.approx(-0.317 / 1.04e5 * (1 + 0.317 / 1.04e5**2), rel=1e-15) and slow.imag == 0


# ----------------------------------------------------------------------------- the mismatched loop at rest


def _hand_coefficients(
    K: np.ndarray, plant: np.ndarray, ctrl: np.ndarray
) -> tuple[mpmath.mpf, mpmath.mpf, float]:
    """a1, a0 of s^2 + a1 s + a0 from m L^2 th'' + b th' + m g L sin th = m^ L^^2 (K1 e + K2 e') + b^ th' +
    m^ g^ L^ sin th with e = -th, linearised, at 50 digits; and the scale of a0's terms."""
    k1, k2 = (mpmath.mpf(v) for v in K)
    m, L, g, b = (mpmath.mpf(v) for v in plant)
    mh, Lh, gh, bh = (mpmath.mpf(v) for v in ctrl)
    inertia = m * L**2
    a1 = (mh * Lh**2 * k2 + b - bh) / inertia
    a0 = (mh * Lh**2 * k1 + m * g * L - mh * gh * Lh) / inertia
    scale = float((mh * Lh**2 * k1 + m * g * L + mh * gh * Lh) / inertia)
    return a1, a0, scale


def test_mismatched_loop_is_the_hand_linearisation():
    """Jacobian, eigenvalues and stability of the loop at rest against the hand formula (docstring
    of the brief, issue 7.10), for seeded plants and controllers up to a factor 2 apart. The Jacobian
    to 1e-13 of the scale of a0's terms (its entries are sums that may cancel); the eigenvalues to
    1e-12 relative where a0 keeps at least 1e-3 of that scale (so its rounding stays below 1e-13)."""
    rng = np.random.default_rng(10)
    kinds, compared = set(), 0
    for _ in range(200):
        plant = np.exp(rng.uniform(math.log(0.2), math.log(5.0), 4)) * [0.1, 0.15, 9.81, 5e-3]
        ctrl = plant * np.exp(rng.uniform(math.log(0.5), math.log(2.0), 4))
        K = np.exp(rng.uniform(math.log(0.1), math.log(100.0), 2))
        loop = mismatched_loop(K, plant, ctrl)
        a1, a0, scale = _hand_coefficients(K, plant, ctrl)
        expected = np.array([[0.0, 1.0], [-float(a0), -float(a1)]])
        assert np.max(np.abs(loop.jacobian - expected)) <= 1e-13 * max(scale, float(abs(a1)))
        assert loop.stable == (a0 > 0 and a1 > 0)
        kinds.add(loop.stable)
        if abs(a0) >= 1e-3 * scale:
            compared += 1
            assert max(_relative_errors(np.array(loop.eigenvalues), _exact_roots(a1, a0))) <= 1e-12
    assert kinds == {True, False} and compared >= 150  # both verdicts drawn, most draws compared


def test_mismatched_loop_of_an_exact_model_is_eq19():
    """With the controller's model right, the loop at rest is the error dynamics of eq. (18)."""
    K = pendulum.lq_gains(20, 20, 1)
    loop = mismatched_loop(K, P, P)
    assert loop.jacobian.ravel() == pytest.approx([0.0, 1.0, -K[0], -K[1]], rel=1e-14)
    assert np.array(loop.eigenvalues) == pytest.approx(pendulum.closed_loop_eigenvalues(K), rel=1e-14)
    assert loop.stable and loop.kind == "stable node"


def test_mismatched_loop_of_the_issue():
    """--K 4.47 5.38 --ctrl-m 0.12: the controller over-compensates gravity, a saddle."""
    loop = mismatched_loop([4.47, 5.38], P, pendulum.PendulumParams(m=0.12))
    a0 = (0.12 * 0.15**2 * 4.47 + 0.1 * 9.81 * 0.15 - 0.12 * 9.81 * 0.15) / (0.1 * 0.15**2)
    assert loop.determinant == pytest.approx(a0, rel=1e-12) and a0 < 0
    assert not loop.stable and loop.kind == "saddle"


def test_mismatched_loop_inputs_are_validated():
    with pytest.raises(ValueError, match="K1 and K2 must be > 0"):
        mismatched_loop([0.0, 1.0])
    with pytest.raises(ValueError, match="^controller: m must be > 0"):
        mismatched_loop([1.0, 1.0], P, [0.0, 0.15, 9.81, 0.0])
    with pytest.raises(ValueError, match="must each be a single set"):
        mismatched_loop([[1.0, 1.0], [2.0, 2.0]])
