"""Both backends of the generated code against the paper's formulas typed by hand.

Tolerance: relative error <= 1e-12, relative to the magnitude of the formula's largest term
(where terms cancel, rounding is proportional to the terms, not to their difference).
"""

from __future__ import annotations

import numpy as np
import pytest

import paper_formulas as paper
import pendulum
from derive.pipeline import INNER_LOOP
from pendulum._generated.metadata import SIGNATURES, SLOTS
from pendulum.core.backends import evaluate

RTOL = 1e-12


def assert_rel(actual: np.ndarray, expected: np.ndarray, scale: np.ndarray | None = None) -> None:
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    denom = np.abs(expected) if scale is None else np.broadcast_to(scale, expected.shape)
    err = np.abs(actual - expected) / np.maximum(denom, 1e-300)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err[worst] <= RTOL, (
        f"relative error {err[worst]:.3g} at {worst}: {actual[worst]} vs {expected[worst]}"
    )


def test_equation_of_motion_eq5(backend, points):
    rng = np.random.default_rng(5)
    ddtheta = rng.uniform(-100, 100, points.theta.size)
    tau = backend.inverse_dynamics(points.x, ddtheta, points.p)
    expected = paper.torque_eq5(points.theta, points.dtheta, ddtheta, points.m, points.L, points.g, points.b)
    scale = (
        np.abs(points.m * points.L**2 * ddtheta)
        + np.abs(points.b * points.dtheta)
        + np.abs(points.m * points.g * points.L)
    )
    assert_rel(tau, expected, scale)


def test_drift_and_input_field_eq7(backend, points):
    f = backend.f(points.x, points.p)
    expected = paper.drift_eq7(points.theta, points.dtheta, points.m, points.L, points.g, points.b)
    scale = np.abs(points.g / points.L) + np.abs(points.b / (points.m * points.L**2) * points.dtheta)
    assert_rel(f[:, 0], expected[:, 0])
    assert_rel(f[:, 1], expected[:, 1], scale)
    g = backend.g(points.x, points.p)
    assert np.all(g[:, 0] == 0)
    assert_rel(g[:, 1], paper.input_field_eq7(points.m, points.L)[:, 1])


def test_state_derivative_is_f_plus_g_u(backend, points):
    tau = np.random.default_rng(6).uniform(-10, 10, points.theta.size)
    xdot = backend.xdot(points.x, tau, points.p)
    f = paper.drift_eq7(points.theta, points.dtheta, points.m, points.L, points.g, points.b)
    gu = paper.input_field_eq7(points.m, points.L) * tau[:, None]
    scale = np.abs(f[:, 1]) + np.abs(gu[:, 1]) + np.abs(points.g / points.L)
    assert_rel(xdot[:, 1], (f + gu)[:, 1], scale)


def test_jacobian_eq9(backend, points):
    A = backend.jacobian_x(points.x, 0.0, points.p)
    expected = paper.jacobian_eq9(points.theta, points.m, points.L, points.g, points.b)
    assert np.all(A[:, 0, 0] == 0) and np.all(A[:, 0, 1] == 1)
    assert_rel(A[:, 1, 0], expected[:, 1, 0], points.g / points.L)
    assert_rel(A[:, 1, 1], expected[:, 1, 1])
    B = backend.jacobian_u(points.x, 0.0, points.p)
    assert_rel(B[:, 1], 1 / (points.m * points.L**2))


def test_linearisation_eigenvalues_eq11(backend, points):
    td = backend.trace_det(points.x, points.p)
    T = -points.b / (points.m * points.L**2)
    D = points.g / points.L * np.cos(points.theta)
    assert_rel(td[:, 0], T)
    assert_rel(td[:, 1], D, points.g / points.L)
    eig = backend.jacobian_eigenvalues(points.x, points.p)
    expected = paper.eigenvalues_eq11(T, D)
    scale = np.abs(T)[:, None] + np.sqrt(np.abs(T**2 / 4) + np.abs(points.g / points.L))[:, None]
    assert_rel(eig, expected, scale)


def test_computed_torque_eq12(backend, points):
    v = np.random.default_rng(12).uniform(-100, 100, points.theta.size)
    u = backend.computed_torque(points.x, v, points.p)
    expected = paper.computed_torque_eq12(
        points.theta, points.dtheta, v, points.m, points.L, points.g, points.b
    )
    scale = (
        np.abs(points.m * points.g * points.L)
        + np.abs(points.b * points.dtheta)
        + np.abs(points.m * points.L**2 * v)
    )
    assert_rel(u, expected, scale)


def test_tracking_law_eq12_with_eq17(backend, points):
    rng = np.random.default_rng(17)
    n = points.theta.size
    x_ref = np.stack([rng.uniform(-3, 3, n), rng.uniform(-10, 10, n)], axis=-1)
    a_ref = rng.uniform(-30, 30, n)
    K = np.stack([rng.uniform(0.01, 100, n), rng.uniform(0.01, 100, n)], axis=-1)
    u = backend.tracking_control(points.x, x_ref, a_ref, K, points.p)
    v = paper.outer_law_eq17(points.theta, points.dtheta, x_ref[:, 0], x_ref[:, 1], a_ref, K[:, 0], K[:, 1])
    expected = paper.computed_torque_eq12(
        points.theta, points.dtheta, v, points.m, points.L, points.g, points.b
    )
    v_scale = (
        np.abs(a_ref)
        + np.abs(K[:, 0] * (x_ref[:, 0] - points.theta))
        + np.abs(K[:, 1] * (x_ref[:, 1] - points.dtheta))
    )
    v_scale += np.abs(K[:, 0] * points.theta) + np.abs(K[:, 1] * points.dtheta)
    scale = (
        np.abs(points.m * points.g * points.L)
        + np.abs(points.b * points.dtheta)
        + points.m * points.L**2 * v_scale
    )
    assert_rel(u, expected, scale)


def test_closed_loop_is_plant_driven_by_the_tracking_law(backend, points):
    rng = np.random.default_rng(61217)
    n = points.theta.size
    x_ref = np.stack([rng.uniform(-3, 3, n), rng.uniform(-10, 10, n)], axis=-1)
    a_ref = rng.uniform(-30, 30, n)
    K = np.stack([rng.uniform(0.01, 100, n), rng.uniform(0.01, 100, n)], axis=-1)
    ctrl = points.p * rng.uniform(0.5, 2.0, points.p.shape)  # a mismatched model
    xdot, tau = backend.closed_loop(points.x, x_ref, a_ref, K, points.p, ctrl)
    assert np.array_equal(tau, backend.tracking_control(points.x, x_ref, a_ref, K, ctrl))
    plant = backend.xdot(points.x, tau, points.p)
    assert np.array_equal(xdot[:, 0], points.dtheta)
    scale = np.abs(points.g / points.L) + np.abs(points.b * points.dtheta / (points.m * points.L**2))
    scale += np.abs(tau / (points.m * points.L**2))
    assert_rel(xdot[:, 1], plant[:, 1], scale)


def test_lq_gains_eq16(backend):
    rng = np.random.default_rng(16)
    weights = np.stack(
        [
            np.exp(rng.uniform(-9, 9, 2000)),
            np.exp(rng.uniform(-9, 9, 2000)),
            np.exp(rng.uniform(-9, 9, 2000)),
        ],
        axis=-1,
    )
    weights[:100, 1] = 0.0  # Q2 = 0 is allowed
    K = backend.lq_gains(weights)
    assert_rel(K, paper.gains_eq16(weights[:, 0], weights[:, 1], weights[:, 2]))


def test_error_dynamics_eq18_and_eigenvalues_eq19(backend):
    rng = np.random.default_rng(19)
    K = np.exp(rng.uniform(-7, 7, (2000, 2)))
    K[:50, 1] = np.sqrt(4 * K[:50, 0])  # the repeated-root boundary K2^2 = 4 K1
    A_e = backend.error_matrix(K)
    assert np.array_equal(A_e[:, 1, 0], -K[:, 0]) and np.array_equal(A_e[:, 1, 1], -K[:, 1])
    eig = backend.error_eigenvalues(K)
    expected = paper.error_eigenvalues_eq19(K[:, 0], K[:, 1])
    scale = (K[:, 1] / 2 + np.sqrt(np.abs(K[:, 1] ** 2 / 4) + K[:, 0]))[:, None]
    assert_rel(eig, expected, scale)
    # and they are the eigenvalues of eq. (18), by a general eigen-solver
    numeric = np.sort_complex(np.linalg.eigvals(A_e))
    assert (
        np.max(np.abs(np.sort_complex(eig) - numeric) / scale) < 1e-7
    )  # eigvals loses digits at double roots


def test_paper_reference_section_iv(backend):
    t = np.linspace(0, 40, 2001)
    x_ref, a_ref = backend.reference_sinusoid(t, [0.1, np.pi / 2, 0.0, 0.0])
    theta_d, dtheta_d, ddtheta_d = paper.paper_reference(t)
    assert_rel(x_ref[:, 0], theta_d, 0.1)
    assert_rel(x_ref[:, 1], dtheta_d, np.pi / 20)
    assert_rel(a_ref, ddtheta_d, np.pi**2 / 40)


def test_energy_eq3_eq4_and_its_balance(backend, points):
    E = backend.energy(points.x, points.p)
    kinetic = 0.5 * points.m * points.L**2 * points.dtheta**2
    potential = points.m * points.g * points.L * (1 - np.cos(points.theta))
    assert_rel(E[:, 0], kinetic)
    assert_rel(E[:, 1], potential, points.m * points.g * points.L)
    assert_rel(E[:, 2], kinetic + potential, kinetic + 2 * points.m * points.g * points.L)


@pytest.mark.parametrize("k", [-3, -2, -1, 0, 1, 2, 3])
def test_equilibria_eq8(backend, k):
    x = backend.equilibrium(float(k))
    assert x[0] == pytest.approx(k * np.pi, rel=1e-15, abs=0) and x[1] == 0
    assert np.abs(backend.f(x)).max() < 1e-12 * 9.81 / 0.15 * (abs(k) + 1)


def _worst_per_point(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| relative to the largest magnitude of the same point's outputs."""
    flat_a, flat_b = a.reshape(a.shape[0], -1), b.reshape(b.shape[0], -1)
    scale = np.maximum(np.maximum(np.abs(flat_a), np.abs(flat_b)).max(axis=1), 1e-300)
    return float((np.abs(flat_a - flat_b).max(axis=1) / scale).max())


def test_backends_agree_on_every_generated_function():
    """C and CasADi evaluate the same lowered code: every function agrees to rounding.

    Inputs are moderate (no catastrophic cancellation), so 1e-12 of each point's largest output
    bounds the rounding differences of the two evaluation orders.
    """

    c, ca = pendulum.model("c").backend, pendulum.model("casadi").backend
    rng = np.random.default_rng(11)
    n = 500
    for name, sig in SIGNATURES.items():
        inputs = []
        for arg, (rows, cols) in sig["inputs"]:
            size = rows * cols
            if arg.startswith("p"):  # parameters (or the regressor's fixed ones): positive, near the paper's
                values = dict(zip(("m", "L", "g", "b"), (0.1, 0.15, 9.81, 5e-3)))
                # p_ctrl's slots are the controller's copies, m_c, L_c, ...
                nominal = np.array([values[slot.removesuffix("_c")] for slot in SLOTS[arg]])
                value = nominal * rng.uniform(0.2, 5.0, (n, size))
            elif arg in ("K", "weights"):
                value = rng.uniform(0.1, 30.0, (n, size))
            elif arg == "index":
                value = rng.integers(-5, 6, (n, size)).astype(float)
            else:
                value = rng.uniform(-3.0, 3.0, (n, size))
            inputs.append(value)
        for out_c, out_ca, (out_name, _) in zip(
            evaluate(c, name, *inputs), evaluate(ca, name, *inputs), sig["outputs"]
        ):
            worst = _worst_per_point(out_c, out_ca)
            assert worst <= 1e-12, (
                f"{name}.{out_name}: C and CasADi differ by {worst:.3g} of a point's largest value"
            )


@pytest.mark.parametrize(("name", "fixed"), list(INNER_LOOP.items()))
def test_prepared_form_equals_the_function(name, fixed):
    """``<f>_prepared(free, <f>_prepare(fixed))`` is ``<f>(free, fixed)``, to rounding."""

    c = pendulum.model("c").backend
    rng = np.random.default_rng(len(name))
    n = 1000
    inputs = {}
    for arg, (rows, cols) in SIGNATURES[name]["inputs"]:
        low, high = (0.2, 5.0) if arg in fixed else (-3.0, 3.0)
        inputs[arg] = rng.uniform(low, high, (n, rows * cols))
    direct = evaluate(c, name, *inputs.values())
    (consts,) = evaluate(c, f"{name}_prepare", *(inputs[a] for a in fixed))
    free = [v for a, v in inputs.items() if a not in fixed]
    prepared = evaluate(c, f"{name}_prepared", *free, consts)
    for a, b in zip(direct, prepared):
        assert _worst_per_point(a, b) <= 1e-13
