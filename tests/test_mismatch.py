"""Model mismatch: the derived loop at rest and the stability margins, each against a hand-typed
formula and an independent route.

The loop: the plant m L^2 theta'' + b theta' + m g L sin(theta) = tau, driven by the tracking law
of eq. (12), (17) computed on the controller's parameters (^). At rest with zero reference it is
s^2 + a1 s + a0 with a1 = (m^ L^^2 K2 + b - b^)/(m L^2), a0 = (m^ L^^2 K1 + m g L - m^ g^ L^)/(m L^2),
stable iff a1 > 0 and a0 > 0. The independent routes: a central-difference Jacobian of the generated
closed_loop (the simulator's right-hand side) and its characteristic polynomial and eigenvalues
by numpy; for the arms, the LDL^T route of closed_loop_jacobian against M(0), S, D of mismatch_rest;
for the margins, bisection on the eigenvalues against the closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import pendulum
from pendulum.core.backends import evaluate, get_backend
from pendulum.studies.margins import RatioInterval, positive_roots, stability_margins

PAPER_P = np.array([0.1, 0.15, 9.81, 5e-3])
SET1 = (math.sqrt(20.0), math.sqrt(2 * math.sqrt(20.0) + 20.0))
SET2 = (math.sqrt(0.5), math.sqrt(2 * math.sqrt(0.5) + 0.5))
BACKENDS = ("c", "casadi")


def sample(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (n, 2), plant (n, 4), controller (n, 4): parameters over a decade around the paper's,
    the controller within a factor 2 of the plant."""
    rng = np.random.default_rng(seed)
    K = np.exp(rng.uniform(np.log(0.1), np.log(100.0), (n, 2)))
    plant = PAPER_P * np.exp(rng.uniform(np.log(0.3), np.log(3.0), (n, 4)))
    ctrl = plant * np.exp(rng.uniform(np.log(0.5), np.log(2.0), (n, 4)))
    return K, plant, ctrl


def hand_coefficients(K: np.ndarray, plant: np.ndarray, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m, L, g, b = plant.T
    mh, Lh, gh, bh = ctrl.T
    inertia = m * L**2
    return (mh * Lh**2 * K[:, 1] + b - bh) / inertia, (
        mh * Lh**2 * K[:, 0] + m * g * L - mh * gh * Lh
    ) / inertia


# ----------------------------------------------------------------------------- the derived loop


@pytest.mark.parametrize("backend", BACKENDS)
def test_coefficients_are_the_hand_typed_formula(backend: str) -> None:
    K, plant, ctrl = sample(500, 1)
    (a,) = evaluate(get_backend(backend, "pendulum"), "mismatch_coefficients", K, plant, ctrl)
    a1, a0 = hand_coefficients(K, plant, ctrl)
    scale1 = (ctrl[:, 0] * ctrl[:, 1] ** 2 * K[:, 1] + plant[:, 3] + ctrl[:, 3]) / (
        plant[:, 0] * plant[:, 1] ** 2
    )
    assert np.max(np.abs(a[:, 0] - a1) / scale1) <= 1e-14
    scale0 = np.abs(ctrl[:, 0] * ctrl[:, 1] ** 2 * K[:, 0]) + plant[:, 2] * (
        plant[:, 0] * plant[:, 1] + ctrl[:, 0] * ctrl[:, 1]
    )
    assert np.max(np.abs(a[:, 1] - a0) * plant[:, 0] * plant[:, 1] ** 2 / scale0) <= 1e-14


def test_brief_form_with_the_controller_knowing_g() -> None:
    """With g^ = g: a0 = (m^ L^^2 K1 + g (m L - m^ L^)) / (m L^2), as the issue writes it."""
    K, plant, ctrl = sample(200, 2)
    ctrl[:, 2] = plant[:, 2]
    (a,) = evaluate(get_backend("c", "pendulum"), "mismatch_coefficients", K, plant, ctrl)
    m, L, g, _ = plant.T
    mh, Lh = ctrl[:, 0], ctrl[:, 1]
    a0 = (mh * Lh**2 * K[:, 0] + g * (m * L - mh * Lh)) / (m * L**2)
    scale = (mh * Lh**2 * K[:, 0] + g * (m * L + mh * Lh)) / (m * L**2)
    assert np.max(np.abs(a[:, 1] - a0) / scale) <= 1e-14


def numeric_rest_jacobian(K: np.ndarray, plant: np.ndarray, ctrl: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d xdot / d x at x = 0 of the generated closed_loop (what the simulator integrates), zero
    reference, by central differences: (N, 2, 2)."""
    backend = get_backend("c", "pendulum")
    n = len(K)
    columns = []
    for k in range(2):
        step = np.zeros((n, 2))
        step[:, k] = h
        plus = evaluate(backend, "closed_loop", step, np.zeros(2), np.zeros(1), K, plant, ctrl)[0]
        minus = evaluate(backend, "closed_loop", -step, np.zeros(2), np.zeros(1), K, plant, ctrl)[0]
        columns.append((plus - minus) / (2 * h))
    return np.stack(columns, axis=-1)


def test_coefficients_against_the_simulated_loop_and_numpy() -> None:
    """Independent route: the characteristic polynomial (np.poly) and the eigenvalues
    (np.linalg.eigvals) of a finite-difference Jacobian of the generated closed loop at rest."""
    K, plant, ctrl = sample(300, 3)
    (a,) = evaluate(get_backend("c", "pendulum"), "mismatch_coefficients", K, plant, ctrl)
    J = numeric_rest_jacobian(K, plant, ctrl)
    poly = np.array([np.poly(j) for j in J])  # [1, a1, a0]
    scale = np.abs(J).max(axis=(1, 2))
    assert np.allclose(poly[:, 0], 1.0, rtol=0, atol=0)
    # central differences: truncation h^2 |x'''| and rounding eps |f| / h, both ~1e-10 of the scale
    assert np.max(np.abs(poly[:, 1] - a[:, 0]) / scale) <= 1e-7
    assert np.max(np.abs(poly[:, 2] - a[:, 1]) / scale**2) <= 1e-7
    for coefficients, jacobian in zip(a, J):
        roots = np.sort_complex(np.roots([1.0, *coefficients]))
        eig = np.sort_complex(np.linalg.eigvals(jacobian))
        assert np.max(np.abs(roots - eig)) <= 1e-6 * max(1.0, float(np.abs(eig).max()))


def test_mismatch_rest_is_the_second_order_form() -> None:
    """M0 = m L^2, S = m^ L^^2 K1 + m g L - m^ g^ L^, D = m^ L^^2 K2 + b - b^ (typed by hand)."""
    K, plant, ctrl = sample(200, 4)
    M0, S, D = evaluate(get_backend("c", "pendulum"), "mismatch_rest", K, plant, ctrl)
    m, L, g, b = plant.T
    mh, Lh, gh, bh = ctrl.T
    assert np.allclose(M0[:, 0], m * L**2, rtol=1e-15, atol=0)
    assert np.allclose(S[:, 0], mh * Lh**2 * K[:, 0] + m * g * L - mh * gh * Lh, rtol=1e-12, atol=1e-14)
    assert np.allclose(D[:, 0], mh * Lh**2 * K[:, 1] + b - bh, rtol=1e-12, atol=1e-15)


def hand_ratio_polynomials(K: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rows m, L, g, b: [a1 coefficients of r^0..r^2, a0 coefficients of r^0..r^2] (by hand)."""
    K1, K2 = K
    m, L, g, b = p
    w, beta = g / L, b / (m * L**2)
    return np.array(
        [
            [0, K2, 0, w, K1 - w, 0],  # m^ = r m: a1 = r K2, a0 = r K1 + (g/L)(1 - r)
            [0, 0, K2, w, -w, K1],  # L^ = r L: a1 = r^2 K2, a0 = r^2 K1 + (g/L)(1 - r)
            [K2, 0, 0, K1 + w, -w, 0],  # g^ = r g: a0 = K1 + (g/L)(1 - r)
            [K2 + beta, -beta, 0, K1, 0, 0],  # b^ = r b: a1 = K2 + b (1 - r)/(m L^2)
        ]
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_ratio_polynomials(backend: str) -> None:
    """Hand-typed, and the second route: the polynomials at a random r equal the generated
    mismatch_coefficients with that one parameter scaled."""
    K, plant, _ = sample(100, 5)
    rng = np.random.default_rng(6)
    (rows,) = evaluate(get_backend(backend, "pendulum"), "mismatch_ratio_polynomials", K, plant)
    for k, p, row in zip(K, plant, rows):
        expected = hand_ratio_polynomials(k, p)
        assert np.allclose(row, expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max())
        for j in range(4):
            r = rng.uniform(0.2, 5.0)
            ctrl = p.copy()
            ctrl[j] *= r
            (a,) = evaluate(get_backend(backend, "pendulum"), "mismatch_coefficients", k, p, ctrl)
            powers = np.array([1.0, r, r * r])
            from_poly = np.array([row[j, :3] @ powers, row[j, 3:] @ powers])
            scale = np.abs(row[j]).max() * r * r
            assert np.max(np.abs(from_poly - a)) <= 1e-13 * scale


@pytest.mark.parametrize("name", ["arm2", "arm3"])
def test_arm_rest_linearisation_two_routes(name: str) -> None:
    """closed_loop_jacobian at rest (LDL^T solve of the whole loop, differentiated) equals
    [[0, I], [-M0^-1 S, -M0^-1 D]] from mismatch_rest (the second-order form), p_plant != p_ctrl."""
    mech = pendulum.mechanism(name)
    n = mech.dof
    rng = np.random.default_rng(7)
    count = 200
    base = np.array([mech.defaults[p] for p in mech.parameter_names])
    plant = base * np.exp(rng.uniform(np.log(0.3), np.log(3.0), (count, base.size)))
    ctrl = plant * np.exp(rng.uniform(np.log(0.5), np.log(2.0), (count, base.size)))
    K = np.exp(rng.uniform(np.log(0.5), np.log(50.0), (count, 2 * n)))
    backend = get_backend("c", name)
    (A,) = evaluate(
        backend, "closed_loop_jacobian", np.zeros(2 * n), np.zeros(2 * n), np.zeros(n), K, plant, ctrl
    )
    M0, S, D = evaluate(backend, "mismatch_rest", K, plant, ctrl)
    lower = -np.linalg.solve(M0, np.concatenate([S, D], axis=-1))
    expected = np.concatenate(
        [
            np.concatenate([np.zeros((count, n, n)), np.broadcast_to(np.eye(n), (count, n, n))], axis=-1),
            lower,
        ],
        axis=-2,
    )
    scale = np.abs(expected).max(axis=(1, 2))
    cond = np.linalg.cond(M0)
    assert np.max(np.abs(A - expected).max(axis=(1, 2)) / (scale * cond)) <= 1e-13


def test_arm2_rest_matrices_by_hand() -> None:
    """arm2 at rest (both links down): M0, the gravity stiffness G_q and S, D typed by hand."""
    (M0, S, D) = evaluate(
        get_backend("c", "arm2"),
        "mismatch_rest",
        np.array([2.0, 3.0, 5.0, 7.0]),  # K1_1, K2_1, K1_2, K2_2
        np.array([0.1, 0.2, 0.15, 0.25, 0.01, 0.02, 9.81]),
        np.array([0.12, 0.18, 0.16, 0.22, 0.0, 0.03, 9.7]),
    )

    def inertia(m1: float, m2: float, L1: float, L2: float) -> np.ndarray:
        return np.array(
            [[m1 * L1**2 + m2 * (L1 + L2) ** 2, m2 * L2 * (L1 + L2)], [m2 * L2 * (L1 + L2), m2 * L2**2]]
        )

    def stiffness(m1: float, m2: float, L1: float, L2: float, g: float) -> np.ndarray:
        return g * np.array([[m1 * L1 + m2 * (L1 + L2), m2 * L2], [m2 * L2, m2 * L2]])

    Mh = inertia(0.12, 0.18, 0.16, 0.22)
    assert np.allclose(M0, inertia(0.1, 0.2, 0.15, 0.25), rtol=1e-15, atol=0)
    expected_S = (
        Mh @ np.diag([2.0, 5.0])
        + stiffness(0.1, 0.2, 0.15, 0.25, 9.81)
        - stiffness(0.12, 0.18, 0.16, 0.22, 9.7)
    )
    expected_D = Mh @ np.diag([3.0, 7.0]) + np.diag([0.01, 0.02]) - np.diag([0.0, 0.03])
    assert np.allclose(S, expected_S, rtol=1e-13, atol=1e-15)
    assert np.allclose(D, expected_D, rtol=1e-13, atol=1e-15)


# ----------------------------------------------------------------------------- margins


def test_issue_example_is_unstable() -> None:
    """K = (4.47, 5.38), m^ = 1.2 m: outside the margin, and a1 > 0 > a0 there."""
    margins = stability_margins([4.47, 5.38])
    assert 1.2 not in margins["m"]  # type: ignore[operator]
    (a,) = evaluate(
        get_backend("c", "pendulum"),
        "mismatch_coefficients",
        np.array([4.47, 5.38]),
        PAPER_P,
        PAPER_P * [1.2, 1, 1, 1],
    )
    assert a[0] > 0 > a[1]
    assert (
        pendulum.paper.analysis.mismatched_loop([4.47, 5.38], None, pendulum.PendulumParams(m=0.12)).stable
        is False
    )


def closed_form_upper(K: tuple[float, float], p: np.ndarray) -> dict[str, float | None]:
    """The upper ends by hand: m: (g/L)/(g/L - K1) when K1 < g/L; L: the smaller root of
    K1 r^2 - (g/L) r + g/L (real when g/L >= 4 K1); g: 1 + K1 L/g; b: 1 + K2 m L^2/b."""
    K1, K2 = K
    m, L, g, b = p
    w = g / L
    disc = w * w - 4 * K1 * w
    return {
        "m": w / (w - K1) if w > K1 else None,
        "L": (w - math.sqrt(disc)) / (2 * K1) if disc >= 0 else None,
        "g": 1 + K1 * L / g,
        "b": 1 + K2 * m * L**2 / b,
    }


@pytest.mark.parametrize("K", [SET1, SET2, (80.0, 3.0), (20.0, 0.5)])
def test_derived_margins_closed_form(K: tuple[float, float]) -> None:
    margins = stability_margins(K)
    assert margins.method == "derived"
    for name, upper in closed_form_upper(K, PAPER_P).items():
        interval = margins[name]
        # a1(r), a0(r) > 0 for every 0 < r <= 1 (each is K r^k plus a term in 1 - r >= 0)
        assert interval is not None and interval.lower == 0.0
        if upper is None:
            assert interval.upper is None
        else:
            assert interval.upper == pytest.approx(upper, rel=1e-13)
        # ratio 0 is a model only for friction (b^ = 0: friction ignored), and stable there
        assert interval.lower_open is (name != "b")
        assert interval.upper_open


def test_paper_sets_in_numbers() -> None:
    """Set 1 tolerates m^ up to 7.34 % too large, set 2 up to 1.09 %."""
    assert stability_margins(SET1)["m"].upper == pytest.approx(1.07340, abs=1e-5)  # type: ignore[union-attr]
    assert stability_margins(SET2)["m"].upper == pytest.approx(1.01093, abs=1e-5)  # type: ignore[union-attr]


def test_derived_against_numeric_bisection() -> None:
    """Independent route: bisection on the eigenvalues of closed_loop_jacobian, seeded K and plants."""
    rng = np.random.default_rng(8)
    for _ in range(12):
        K = np.exp(rng.uniform(np.log(0.2), np.log(200.0), 2))
        plant = PAPER_P * np.exp(rng.uniform(np.log(0.3), np.log(3.0), 4))
        derived = stability_margins(K, plant)
        numeric = stability_margins(K, plant, method="numeric")
        for name in ("m", "L", "g", "b"):
            d, n = derived[name], numeric[name]
            assert d is not None and n is not None
            if d.upper is None or d.upper > 1e3:
                assert n.upper == 1e3 and n.upper_is_search_limit
            else:
                assert n.upper == pytest.approx(d.upper, rel=1e-9) and not n.upper_is_search_limit
            if d.lower < 1e-3:
                assert n.lower == 1e-3 and n.lower_is_search_limit
            else:
                assert n.lower == pytest.approx(d.lower, rel=1e-9)


@pytest.mark.parametrize("K", [(1e300, 1e300), (1e-300, 1e-300), (1e4, 1.0), (1e-8, 1e-8), (1e8, 1e8)])
def test_numeric_margins_of_extreme_gains(K: tuple[float, float]) -> None:
    """Valid gains far from 1 are not called unstable at r = 1 by rounding in the eigenvalues
    (K = 1e300: eigenvalues -1 and -1e300; K = 1e-300: real parts -5e-301 beside |lambda| = 1e-150),
    and the numeric ends agree with the derived ones."""
    derived = stability_margins(K)
    numeric = stability_margins(K, method="numeric")
    for name in ("m", "L", "g", "b"):
        d, n = derived[name], numeric[name]
        assert d is not None and n is not None and 1.0 in n
        if d.upper is None or d.upper > 1e3:
            assert n.upper == 1e3 and n.upper_is_search_limit
        else:
            assert n.upper == pytest.approx(d.upper, rel=1e-9) and not n.upper_is_search_limit


def test_a_root_that_rounds_to_one() -> None:
    """K1 = 1e-300: the m^/m margin ends at 1 + 1.5e-302, which rounds to 1; the margin is still
    the piece below it, not the whole axis."""
    margins = stability_margins([1e-300, 1e-300])
    assert margins["m"] == RatioInterval("m", 0.0, 1.0, True, True)
    assert margins["b"] == RatioInterval("b", 0.0, 1.0, False, True)


def test_every_stable_piece_of_L() -> None:
    """a0 = K1 r^2 - (g/L) r + g/L: for set 1 (g/L > 4 K1) stable below its smaller root and again
    above its larger (13.54); checked against the eigenvalues of closed_loop_jacobian (another
    route) inside each piece, in the gap between them and just outside their ends."""
    K1, _ = SET1
    w = PAPER_P[2] / PAPER_P[1]
    root = math.sqrt(w * w - 4 * K1 * w)
    margins = stability_margins(SET1)
    low, high = margins.pieces["L"]  # type: ignore[misc]
    assert margins["L"] is low and low.lower == 0.0 and high.upper is None
    assert low.upper == pytest.approx((w - root) / (2 * K1), rel=1e-13)
    assert high.lower == pytest.approx((w + root) / (2 * K1), rel=1e-13) and high.lower == pytest.approx(
        13.544, abs=1e-3
    )
    assert margins.as_dict()["pieces"]["L"] == [[0.0, low.upper], [high.lower, None]]
    for name in ("m", "g", "b"):
        assert margins.pieces[name] == (margins[name],)

    def max_real(r: float) -> float:
        (A,) = evaluate(
            get_backend("c", "pendulum"),
            "closed_loop_jacobian",
            np.zeros(2),
            np.zeros(2),
            np.zeros(1),
            np.array(SET1),
            PAPER_P,
            PAPER_P * [1, r, 1, 1],
        )
        return float(np.linalg.eigvals(A).real.max())

    assert low.upper is not None
    for r in (0.5 * low.upper, low.upper * (1 - 1e-6), high.lower * (1 + 1e-6), 2 * high.lower, 1e3):
        assert max_real(r) < 0
    for r in (low.upper * (1 + 1e-6), 0.5 * (low.upper + high.lower), high.lower * (1 - 1e-6)):
        assert max_real(r) > 0
    # a set with g/L < 4 K1: a0 > 0 for every r, one piece
    assert len(stability_margins([20.0, 5.0]).pieces["L"]) == 1  # type: ignore[arg-type]


def test_numeric_pieces_are_the_margin_alone() -> None:
    margins = stability_margins(SET1, method="numeric")
    assert all(margins.pieces[n] == (margins[n],) for n in ("m", "L", "g", "b"))


def test_zero_friction_has_no_ratio() -> None:
    margins = stability_margins(SET1, pendulum.PendulumParams(b=0.0))
    assert margins["b"] is None and margins["m"] is not None
    assert margins.as_dict()["intervals"]["b"] is None


@pytest.mark.parametrize("name", ["arm2", "arm3"])
def test_arm_margins_bracket_the_eigenvalue_crossing(name: str) -> None:
    """At each end found, just inside is stable and just outside unstable, checked on the
    second-order form of mismatch_rest (a route the search did not use)."""
    mech = pendulum.mechanism(name)
    n = mech.dof
    K = np.tile(SET1, (n, 1))
    margins = stability_margins(K, model=name)
    assert margins.method == "numeric" and margins.ratio_range == (1e-3, 1e3)
    base = np.array([mech.defaults[p] for p in mech.parameter_names])
    backend = get_backend("c", name)

    def max_real(j: int, r: float) -> float:
        ctrl = base.copy()
        ctrl[j] *= r
        M0, S, D = evaluate(backend, "mismatch_rest", K.ravel(), base, ctrl)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M0, S), -np.linalg.solve(M0, D)]])
        return float(np.linalg.eigvals(A).real.max())

    found = 0
    for j, pname in enumerate(mech.parameter_names):
        interval = margins[pname]
        assert interval is not None and 1.0 in interval
        for end, limit, step in (
            (interval.upper, interval.upper_is_search_limit, 1e-6),
            (interval.lower, interval.lower_is_search_limit, -1e-6),
        ):
            assert end is not None
            if limit:
                assert max_real(j, end) < 0
                continue
            found += 1
            assert max_real(j, end * (1 - step)) < 0 < max_real(j, end * (1 + step))
    assert found >= 2 * n  # at least the masses and lengths have an upper end


def test_arm_zero_friction_plant() -> None:
    margins = stability_margins(np.tile(SET1, (2, 1)), {"b1": 0.0}, model="arm2")
    assert margins["b1"] is None and margins["b2"] is not None


def test_positive_roots_without_cancellation() -> None:
    # r^2 - 1e8 r + 1 = 0: roots 1e-8 and 1e8; the naive formula loses the small one entirely
    small, large = positive_roots(1.0, -1e8, 1.0)
    assert small == pytest.approx(1e-8, rel=1e-15) and large == pytest.approx(1e8, rel=1e-15)
    assert positive_roots(1.0, 2.0, 0.0) == [] and positive_roots(-2.0, 1.0, 0.0) == [2.0]
    assert positive_roots(1.0, 0.0, 1.0) == [] and positive_roots(1.0, 0.0, 0.0) == []


def test_interval_membership_and_text() -> None:
    interval = RatioInterval("b", 0.0, 3.5, False, True)
    assert 0.0 in interval and 3.4999 in interval and 3.5 not in interval and -1e-9 not in interval
    assert interval.text() == "[0, 3.5)"
    unbounded = RatioInterval("m", 0.0, None, True, True)
    assert 0.0 not in unbounded and 1e300 in unbounded and unbounded.text() == "(0, inf)"
    assert unbounded.as_list() == [0.0, None]
    # ends the numeric search did not reach are not shown as ends
    limits = RatioInterval("m", 1e-3, 1e3, False, False, True, True)
    assert limits.text() == "(≤ 0.001 (search limit), ≥ 1000 (search limit))"
    assert RatioInterval("m", 1e-3, 1.5, False, True, True, False).text() == "(≤ 0.001 (search limit), 1.5)"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K": [1.0]}, "K must have shape (1, 2) or (2,)"),
        ({"K": [1.0, -1.0]}, "every K1_i and K2_i must be > 0"),
        ({"K": [1.0, 2.0], "method": "exact"}, "method must be one of"),
        ({"K": [[1.0, 2.0], [1.0, 2.0]], "model": "arm2", "method": "derived"}, "needs one coordinate"),
        ({"K": [[1.0, 2.0]], "model": "arm2"}, "K must have shape (2, 2)"),
        ({"K": [1.0, 2.0], "method": "numeric", "ratio_range": (2.0, 10.0)}, "0 < low < 1 < high"),
        ({"K": [1.0, 2.0], "method": "numeric", "ratio_range": (2.0, 1.0)}, "with low < high"),
        ({"K": [1.0, 2.0], "method": "numeric", "ratio_range": (1.0,)}, "must be (low, high)"),
        ({"K": [1.0, 2.0], "plant": [0.1, 0.15, 9.81, -1.0]}, "plant: b must be >= 0"),
        ({"K": [1.0, 2.0], "plant": {"mass": 1.0}}, "has no parameters ['mass']"),
    ],
)
def test_margins_validation(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=None) as error:
        stability_margins(**kwargs)  # type: ignore[arg-type]
    assert message in str(error.value)


# ----------------------------------------------------------------------------- one API for every model

COMPUTED_TORQUE_MODELS = [m for m in pendulum.mechanisms() if not pendulum.mechanism(m).unactuated_joints]


@pytest.mark.parametrize("model", COMPUTED_TORQUE_MODELS)
def test_the_repr_is_compact_for_every_model(model: str) -> None:
    mech = pendulum.mechanism(model)
    K = mech.lq_gains(20.0, 20.0, 1.0)
    margins = stability_margins(K, model=model, method="numeric" if mech.dof > 1 else None)
    text = repr(margins)
    assert len(text) <= 200, text
    assert text.startswith(f"StabilityMargins({model!r}, method=")
    first = mech.parameter_names[0]
    assert f"{first}=" in text  # the intervals themselves, as many as fit


def test_a_parameter_set_with_as_dict_is_read_by_the_models_rules() -> None:
    """The paper's PendulumParams goes the generic way (as_dict), like any parameter object."""

    class Params:
        def as_dict(self) -> dict[str, float]:
            return {"m": 0.2, "b": 0.0}

    K = pendulum.lq_gains(20.0, 20.0, 1.0)
    paper = pendulum.PendulumParams(m=0.2, b=0.0)
    by_object = stability_margins(K, Params())
    assert stability_margins(K, paper).intervals == by_object.intervals
    assert stability_margins(K, {"m": 0.2, "b": 0.0}).intervals == by_object.intervals
    assert stability_margins(K, [0.2, 0.15, 9.81, 0.0]).intervals == by_object.intervals
    with pytest.raises(ValueError, match="plant must have last dimension 4"):
        stability_margins(K, [0.2, 0.15, 9.81])


def test_unknown_names_are_key_errors() -> None:
    K = pendulum.lq_gains(20.0, 20.0, 1.0)
    with pytest.raises(KeyError) as error:
        stability_margins(K, model="arm9")
    assert str(error.value) == f"mechanism must be one of {pendulum.mechanisms()}, got 'arm9'"
    with pytest.raises(KeyError) as error:
        stability_margins(K)["mass"]
    assert str(error.value) == "pendulum: parameter must be one of ['L', 'b', 'g', 'm'], got 'mass'"
