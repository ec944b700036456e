"""Linearisation about any equilibrium, LQR / c2d / dlqr against python-control, sampled-data stability.

As python-control's statefbk tests do, each design is checked against a second solver
(python-control) and its own defining equation (the Riccati residual).
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import pendulum
from pendulum.core import linear_design

control = pytest.importorskip("control")

UPRIGHT = {"pendulum": [math.pi, 0.0], "arm2": [math.pi, 0.0, 0.0, 0.0]}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _spd(size: int, seed: int) -> np.ndarray:
    """A seeded symmetric positive definite weight with off-diagonal terms."""
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(size, size))
    return G @ G.T + size * np.eye(size)


# ------------------------------------------------------------------ linearise


@pytest.mark.parametrize("theta", [0.0, 0.5, math.pi, -2.0])
def test_the_pendulum_linearised_at_any_angle_is_eq_10(theta: float) -> None:
    """u_eq = m g L sin(theta) holds it; A = [[0, 1], [g/L cos(theta)... ]] with the sign of
    gravity's slope, B = [0, 1/(m L^2)]; both backends agree."""
    params = {"m": 0.2, "L": 0.3, "g": 9.0, "b": 0.01}
    m, L, g, b = params.values()
    for backend in ("c", "casadi"):
        mech = pendulum.mechanism("pendulum", backend)
        u = mech.holding_torque([theta, 0.0], params)
        assert u == pytest.approx([m * g * L * math.sin(theta)], rel=1e-14, abs=1e-16)
        A, B = mech.linearise([theta, 0.0], params=params)
        assert np.allclose(A, [[0, 1], [-g / L * math.cos(theta), -b / (m * L**2)]], rtol=1e-14, atol=1e-14)
        assert np.allclose(B, [[0], [1 / (m * L**2)]], rtol=1e-15, atol=0)


def test_arm2_holding_torque_is_the_inverse_dynamics_at_rest_and_backends_agree() -> None:
    rng = np.random.default_rng(3)
    c, cas = pendulum.mechanism("arm2"), pendulum.mechanism("arm2", "casadi")
    for q in rng.uniform(-math.pi, math.pi, (5, 2)):
        x = np.r_[q, 0.0, 0.0]
        u = c.holding_torque(x)
        assert np.allclose(u, c.inverse_dynamics(q, [0, 0], [0, 0]), rtol=1e-13, atol=1e-15)
        assert np.max(np.abs(c.forward_dynamics(q, [0, 0], u))) <= 1e-12
        for a, b in zip(c.linearise(x), cas.linearise(x)):
            assert np.allclose(a, b, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"x_eq": [0.0]}, "x_eq must have last dimension 2"),
        ({"x_eq": [[0.0, 0.0]]}, "x_eq must be one state of 2 values"),
        ({"x_eq": [math.nan, 0.0]}, "x_eq must be finite"),
        ({"x_eq": [math.pi, 1e-3]}, "x_eq must be at rest: .* dtheta != 0"),
        ({"x_eq": [0.0, 0.0], "u_eq": [1.0, 2.0]}, "u_eq must have last dimension 1"),
        ({"x_eq": [0.0, 0.0], "u_eq": [math.inf]}, "u_eq must be finite"),
        ({"x_eq": [0.0, 0.0], "params": {"m": [0.1, 0.2]}}, "one parameter set"),
        ({"x_eq": [0.0, 0.0], "params": {"m": -1.0}}, "m must be > 0"),
    ],
)
def test_linearise_validates_its_inputs(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        pendulum.mechanism("pendulum").linearise(**kwargs)


def test_a_design_refuses_a_state_and_input_that_are_not_an_equilibrium() -> None:
    mech = pendulum.mechanism("pendulum")
    mech.linearise([0.5, 0.0], u_eq=[0.0])  # any operating point linearises
    with pytest.raises(ValueError, match=r"not an equilibrium of pendulum: ddtheta/dt|not an equilibrium"):
        mech.lqr(1, 1, x_eq=[0.5, 0.0], u_eq=[0.0])


# ------------------------------------------------------------------ lqr


@pytest.mark.parametrize("name", ["pendulum", "arm2"])
@pytest.mark.parametrize("seed", range(3))
def test_lqr_upright_equals_control_lqr_and_solves_the_riccati_equation(name: str, seed: int) -> None:
    """Measured: K, S within 1e-13 relative of control.lqr; the residual 1e-13 of |S| |A|."""
    mech = pendulum.mechanism(name)
    nx, nu = 2 * mech.dof, len(mech.input_names)
    Q, R = _spd(nx, seed), _spd(nu, seed + 100) / 10
    K, S, E = mech.lqr(Q, R, x_eq=UPRIGHT[name])
    A, B = mech.linearise(UPRIGHT[name])
    K_c, S_c, E_c = control.lqr(A, B, Q, R)
    assert K.shape == (nu, nx) and S.shape == (nx, nx) and E.shape == (nx,)
    assert _rel(K, K_c) <= 1e-10 and _rel(S, S_c) <= 1e-10
    assert np.allclose(np.sort_complex(E), np.sort_complex(E_c), rtol=1e-10, atol=0)
    residual = A.T @ S + S @ A - S @ B @ np.linalg.solve(R, B.T @ S) + Q
    assert np.max(np.abs(residual)) <= 1e-10 * np.max(np.abs(S)) * np.max(np.abs(A))
    assert np.all(E.real < 0) and np.all(np.linalg.eigvalsh(S) > 0)


def test_lqr_without_x_eq_is_the_computed_torque_design() -> None:
    """x_eq None: the double integrators of eq. (13); diagonal weights give eq. (16)'s gains."""
    arm = pendulum.mechanism("arm2")
    K, S, _ = arm.lqr(np.diag([20.0, 5.0, 20.0, 1.0]), [1.0, 2.0])
    gains = arm.lq_gains([20.0, 5.0], [20.0, 1.0], [1.0, 2.0])
    assert np.allclose(K[[0, 1], [0, 1]], gains[:, 0], rtol=1e-12)
    assert np.allclose(K[[0, 1], [2, 3]], gains[:, 1], rtol=1e-12)
    assert np.allclose(S, arm.riccati_solution([20.0, 5.0], [20.0, 1.0], [1.0, 2.0]), rtol=1e-11, atol=1e-13)


def test_lqr_refuses_undetectable_unstabilisable_and_bad_weights() -> None:
    mech = pendulum.mechanism("pendulum")
    with pytest.raises(
        ValueError, match=r"\(Q, A\) is not detectable: the eigenvalue\(s\) 7\.05189 of A in the closed"
    ):
        mech.lqr(np.zeros((2, 2)), 1, x_eq=UPRIGHT["pendulum"])
    with pytest.raises(ValueError, match=r"\(A, B\) is not stabilisable: the eigenvalue\(s\) 1 "):
        linear_design.lqr(np.diag([1.0, -1.0]), [[0.0], [1.0]], np.eye(2), 1)
    with pytest.raises(ValueError, match=r"not stabilisable: the eigenvalue\(s\) 2 of A on or outside"):
        linear_design.dlqr(np.diag([2.0, 0.5]), [[0.0], [1.0]], np.eye(2), 1)
    with pytest.raises(ValueError, match="R must be positive definite"):
        mech.lqr(np.eye(2), 0.0, x_eq=[0.0, 0.0])
    with pytest.raises(ValueError, match="Q must be positive semidefinite"):
        mech.lqr(np.diag([1.0, -1.0]), 1.0, x_eq=[0.0, 0.0])
    with pytest.raises(ValueError, match="Q must be symmetric"):
        mech.lqr([[1.0, 1.0], [0.0, 1.0]], 1.0, x_eq=[0.0, 0.0])
    with pytest.raises(ValueError, match=r"Q must be a scalar, 2 diagonal weights or a \(2, 2\) matrix"):
        mech.lqr(np.eye(3), 1.0, x_eq=[0.0, 0.0])


# the rig's published hardware LQR (double pendulum rig README, pendubot A.0)
PENDUBOT = {
    "m1": 0.5476215952387185,
    "m2": 0.5978621372377623,
    "l1": 0.3,
    "l2": 0.2,
    "r1": 0.3,
    "r2": 0.1828718132050958,
    "I1": 0.053450262258304355,
    "I2": 0.024210710672023246,
    "b1": 0.0,
    "b2": 0.0,
    "cf1": 0.0,
    "cf2": 0.0,
    "Ir": 0.0,
    "gr": 6.0,
    "g": 9.81,
}


def test_the_riccati_solver_reproduces_the_pendubot_rigs_gains_from_its_published_formulas() -> None:
    """The rig's M(q), G(q) (README: M qdd + C qd + G = B u, q = 0 hanging) linearised by hand at
    (pi, 0): M at cos(q2) = 1, dG/dq = -g [[m1 r1 + m2 l1 + m2 r2, m2 r2], [m2 r2, m2 r2]]."""
    p = PENDUBOT
    m1, m2, l1, r1, r2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "r1", "r2", "I1", "I2", "g"))
    coupling = I2 + m2 * l1 * r2
    M = np.array([[I1 + I2 + m2 * l1**2 + 2 * m2 * l1 * r2, coupling], [coupling, I2]])
    dG = -g * np.array([[m1 * r1 + m2 * l1 + m2 * r2, m2 * r2], [m2 * r2, m2 * r2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, dG), np.zeros((2, 2))]])
    B = np.r_[np.zeros(2), np.linalg.solve(M, [1.0, 0.0])][:, np.newaxis]
    K, _, _ = linear_design.lqr(A, B, np.diag([0.0125, 6.5, 6.88, 9.36]), 0.024)
    assert np.allclose(K[0], [-402.04, -388.60, -94.39, -61.38], rtol=5e-4, atol=0)


@pytest.mark.skipif("pendubot" not in pendulum.mechanisms(), reason="the rig models are not generated")
def test_lqr_reproduces_the_pendubot_rigs_published_gains() -> None:
    """K = [-402.04, -388.60, -94.39, -61.38] for Q = diag(0.0125, 6.5, 6.88, 9.36), R = 0.024,
    linearised at (pi, 0, 0, 0): 4 significant digits."""
    pendubot = pendulum.mechanism("pendubot")
    K, _, E = pendubot.lqr(
        np.diag([0.0125, 6.5, 6.88, 9.36]), 0.024, x_eq=[math.pi, 0.0, 0.0, 0.0], params=PENDUBOT
    )
    assert K.shape == (1, 4) and np.all(E.real < 0)
    published = np.array([-402.04, -388.60, -94.39, -61.38])
    assert np.allclose(K[0], published, rtol=5e-4, atol=0)


@pytest.mark.skipif("pendubot" not in pendulum.mechanisms(), reason="the rig models are not generated")
def test_an_underactuated_model_refuses_a_state_it_cannot_hold() -> None:
    with pytest.raises(ValueError, match=r"not an equilibrium of pendubot: .* q2 \(unactuated\)"):
        pendulum.mechanism("pendubot").holding_torque([math.pi / 2, 0.3, 0.0, 0.0], PENDUBOT)
    with pytest.raises(ValueError, match="x_eq is required: pendubot has no computed-torque design"):
        pendulum.mechanism("pendubot").c2d(0.01)


# ------------------------------------------------------------------ c2d and dlqr


@pytest.mark.parametrize("name", ["pendulum", "arm2"])
@pytest.mark.parametrize("h", [1e-3, 0.02, 0.1])
def test_c2d_and_dlqr_equal_python_control(name: str, h: float) -> None:
    """Measured: Ad, Bd within 1e-15 and K, S within 1e-13 relative of control.c2d / control.dlqr."""
    mech = pendulum.mechanism(name)
    nx, nu = 2 * mech.dof, len(mech.input_names)
    x_eq = UPRIGHT[name]
    A, B = mech.linearise(x_eq)
    Ad, Bd = mech.c2d(h, x_eq=x_eq)
    sys_d = control.c2d(control.ss(A, B, np.eye(nx), 0), h, "zoh")
    assert _rel(Ad, sys_d.A) <= 1e-12 and _rel(Bd, sys_d.B) <= 1e-12
    Q, R = _spd(nx, 7), _spd(nu, 8)
    K, S, E = mech.dlqr(Q, R, h, x_eq=x_eq)
    K_c, S_c, E_c = control.dlqr(Ad, Bd, Q, R)
    assert _rel(K, K_c) <= 1e-12 and _rel(S, S_c) <= 1e-12
    assert np.max(np.abs(np.sort_complex(E) - np.sort_complex(E_c))) <= 1e-12 * np.max(np.abs(E))
    gain = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    residual = Ad.T @ S @ Ad - S - Ad.T @ S @ Bd @ gain + Q
    assert np.max(np.abs(residual)) <= 1e-10 * np.max(np.abs(S))
    assert np.all(np.abs(E) < 1)


@pytest.mark.parametrize("h", [1e-3, 0.05, 0.5])
def test_the_double_integrators_hold_is_its_closed_form(h: float) -> None:
    """x_eq None: [[1, h], [0, 1]], [h^2/2, h] per joint, equal to expm and to control.c2d."""
    arm = pendulum.mechanism("arm2")
    Ad, Bd = arm.c2d(h)
    A, B = linear_design.double_integrator(2)
    expm_Ad, expm_Bd = linear_design.zoh(A, B, h)
    assert np.allclose(Ad, expm_Ad, rtol=1e-14, atol=1e-16) and np.allclose(Bd, expm_Bd, rtol=1e-14, atol=0)
    assert Ad[0, 2] == h and Bd[0, 0] == 0.5 * h * h and Bd[2, 0] == h and Bd[0, 1] == 0
    K, _, E = arm.dlqr(np.eye(4), np.eye(2), h)
    K_c, _, _ = control.dlqr(Ad, Bd, np.eye(4), np.eye(2))
    assert _rel(K, K_c) <= 1e-12 and np.all(np.abs(E) < 1)
    with pytest.raises(ValueError, match=r"h must be > 0"):
        arm.c2d(0.0)


# ------------------------------------------------------------------ sampled-data stability


@pytest.mark.parametrize("gains", [(20.0**0.5, 5.38), (1.0, 0.5), (100.0, 5.0), (4.0, 4.0)])
def test_the_largest_stable_period_is_where_the_discrete_eigenvalues_leave_the_unit_circle(
    gains: tuple[float, float],
) -> None:
    """The closed form min(2/K2, 2 K2/K1) against bisection on the spectral radius of Ad - Bd K."""
    h_star = float(linear_design.largest_stable_period(gains))
    radius = lambda h: np.abs(linear_design.sampled_error_eigenvalues(gains, h)).max()  # noqa: E731
    low, high = 1e-6, 10 * h_star
    for _ in range(80):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if radius(mid) < 1 else (low, mid)
    assert low == pytest.approx(h_star, rel=1e-9)
    assert all(radius(h) < 1 for h in np.linspace(1e-4, 0.999 * h_star, 50))


def test_an_unstable_control_period_is_refused_with_its_eigenvalue_and_the_largest_stable_one() -> None:
    """The paper's gains (4.472, 5.380) are stable for periods < 2 / 5.38 = 0.3717 s."""
    pendulum.simulate(t_final=3.6, dt=0.02, control_period=0.36)
    with pytest.raises(
        ValueError,
        match=r"control_period = 0\.38 s makes the sampled-data loop unstable: the error of joint 1 "
        r"\(K1 = 4\.47214, K2 = 5\.3799\d\) .* z = -1\.05268, \|z\| = 1\.05268 >= 1; "
        r".* control_period < 0\.37174\d s",
    ):
        pendulum.simulate(t_final=3.8, dt=0.02, control_period=0.38)
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1) * [[1, 1], [10, 1]]  # joint 2: K1 = 44.7, K2 = 5.38 -> 2 K2/K1 = 0.24
    with pytest.raises(ValueError, match=r"error of joint 2 .* control_period < 0\.2406"):
        arm.simulate(K=K, t_final=2.5, dt=0.025, control_period=0.25)


def test_a_batch_flags_the_trajectories_whose_period_is_unstable() -> None:
    K = np.array([[20.0**0.5, 5.38], [1.0, 8.0]])  # the second: 2 / K2 = 0.25 s
    batch = pendulum.simulate_batch(K=K, t_final=3.0, dt=0.02, control_period=0.3)
    assert batch.diverged.tolist() == [False, True] and batch.unstable_step.tolist() == [False, True]
    assert np.isnan(batch.rms_error[1]) and np.isfinite(batch.rms_error[0])


# ------------------------------------------------------------------ python-control systems


def test_control_export_is_reachable_without_importing_python_control() -> None:
    code = (
        "import sys, pendulum\n"
        "assert 'control' not in sys.modules and 'pendulum.core.control_export' not in sys.modules\n"
        "ce = pendulum.control_export\n"
        "assert 'control' not in sys.modules\n"
        "sys_ = ce.to_statespace('arm2', [3.141592653589793, 0.0, 0.0, 0.0])\n"
        "assert 'control' in sys.modules and sys_.A.shape == (4, 4)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"
    with pytest.raises(AttributeError, match="has no attribute 'no_such_thing'"):
        pendulum.no_such_thing  # noqa: B018


def test_to_statespace_at_an_equilibrium_off_rest_uses_its_holding_torque() -> None:
    ce = pendulum.control_export
    mech = pendulum.mechanism("arm2")
    x_eq = [0.4, -1.1, 0.0, 0.0]
    sys_ = ce.to_statespace("arm2", x_eq)
    A, B = mech.linearise(x_eq)
    assert np.array_equal(sys_.A, A) and np.array_equal(sys_.B, B)
    with pytest.raises(ValueError, match="not an equilibrium"):
        ce.to_statespace("arm2", x_eq, u_eq=[0.0, 0.0])


SOLVER = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-12}


def test_to_nlsys_plant_matches_simulate_under_a_constant_torque() -> None:
    """A constant torque held over every step is the same input to both; measured 4e-11 rad."""
    arm = pendulum.mechanism("arm2")
    x0 = np.array([0.3, -0.2, 0.1, 0.0])
    tau = np.array([0.05, -0.02])
    run = arm.simulate(x0, torque=lambda t: tau, t_final=1.0, dt=1e-3)
    plant = pendulum.control_export.to_nlsys("arm2")
    assert plant.input_labels == ["tau1", "tau2"] and plant.state_labels == ["q1", "q2", "dq1", "dq2"]
    resp = control.input_output_response(
        plant, run.t, np.tile(tau, (len(run.t), 1)).T, x0, solve_ivp_kwargs=SOLVER
    )
    assert np.max(np.abs(resp.states[:2].T - run.q)) <= 1e-6
    assert np.max(np.abs(resp.states[2:].T - run.qd)) <= 1e-6


def test_to_nlsys_tracking_loop_matches_simulate() -> None:
    """The reference enters as inputs (linearly interpolated by python-control between the 1 ms
    samples: ~3e-8 rad); the state and torque agree with the RK4 run to 1e-6."""
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1)
    x0 = np.array([0.2, -0.1, 0.0, 0.3])
    plant = {"m1": 0.12}
    run = arm.simulate(x0, K=K, plant=plant, t_final=1.0, dt=1e-3)
    loop = pendulum.control_export.to_nlsys("arm2", closed_loop=True, K=K, params=plant, controller={})
    assert loop.input_labels == ["q1_d", "q2_d", "dq1_d", "dq2_d", "ddq1_d", "ddq2_d"]
    assert loop.output_labels == ["y_q1", "y_q2", "y_dq1", "y_dq2", "tau1", "tau2"]
    U = np.hstack([run.q_d, run.qd_d, run.qdd_d]).T
    resp = control.input_output_response(loop, run.t, U, x0, solve_ivp_kwargs=SOLVER)
    assert np.max(np.abs(resp.outputs[:2].T - run.q)) <= 1e-6
    assert np.max(np.abs(resp.outputs[4:].T - run.tau)) <= 1e-6 * np.max(np.abs(run.tau))


def test_to_nlsys_lqr_loop_linearises_to_a_minus_bk_and_holds_the_upright_arm() -> None:
    arm = pendulum.mechanism("arm2")
    x_eq = np.array(UPRIGHT["arm2"])
    K, _, E = arm.lqr(np.diag([100.0, 100.0, 1.0, 1.0]), np.eye(2), x_eq=x_eq)
    loop = pendulum.control_export.to_nlsys("arm2", closed_loop=True, K=K, x_eq=x_eq)
    lin = loop.linearize(x_eq, [0.0, 0.0])
    A, B = arm.linearise(x_eq)
    assert np.allclose(lin.A, A - B @ K, rtol=1e-6, atol=1e-6)
    # started a turn away (2 pi + 0.1 on joint 1): the wrapped law brings it to the same upright
    x0 = x_eq + [2 * math.pi + 0.1, -0.05, 0.0, 0.0]
    resp = control.input_output_response(loop, np.linspace(0, 3, 31), 0.0, x0)
    final = linear_design.state_difference(resp.states[:, -1], x_eq, 2)
    assert np.max(np.abs(final)) <= 1e-5
    with pytest.raises(ValueError, match=r"K must have shape \(2, 4\)"):
        pendulum.control_export.to_nlsys("arm2", closed_loop=True, K=np.eye(2), x_eq=x_eq)
    with pytest.raises(ValueError, match="K is required"):
        pendulum.control_export.to_nlsys("arm2", closed_loop=True)
