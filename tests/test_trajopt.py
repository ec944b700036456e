"""Swing-up by trajectory optimisation, the TVLQR along it, and the Python swing-up controller
on the rig's acrobot and pendubot (model C.1/1.1: the defaults with Ir = b = cf = 0)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pendulum
from pendulum.core.linear_design import state_difference
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.swing_up import (
    SwingUpController,
    joint_torques,
    simulate_controller,
    swingup_controller,
)
from pendulum.studies.trajopt import SwingUpCost, SwingUpTrajectory, optimise_swingup, tvlqr

MODEL_1_1 = {"Ir": 0.0, "b1": 0.0, "b2": 0.0, "cf1": 0.0, "cf2": 0.0}
GOAL = np.array([math.pi, 0.0, 0.0, 0.0])
#: the benchmark-oriented trajectories: short, and velocity and torque steps penalised
SETTINGS = {
    "acrobot": {"duration": 2.5, "cost": SwingUpCost(torque=1.0, velocity=0.3, smoothness=10.0)},
    "pendubot": {"duration": 2.0, "cost": SwingUpCost(torque=1.0, velocity=0.3, smoothness=10.0)},
}
Q, R = (10.0, 10.0, 1.0, 1.0), 100.0
#: the best published performance scores (leaderboards v2), and what this test measured
LEADERBOARD = {"acrobot": 0.655, "pendubot": 0.682}
MEASURED = {"acrobot": 0.6872, "pendubot": 0.6908}


# the pendubot's runs repeat the acrobot's on the other rig: slow (a trajectory optimisation each)
@pytest.fixture(scope="module", params=["acrobot", pytest.param("pendubot", marks=pytest.mark.slow)])
def swingup(request: pytest.FixtureRequest) -> SwingUpTrajectory:
    name = request.param
    return optimise_swingup(name, intervals=100, substeps=4, params=MODEL_1_1, **SETTINGS[name])


@pytest.fixture(scope="module")
def controller(swingup: SwingUpTrajectory) -> SwingUpController:
    return swingup_controller(swingup.model, trajectory=swingup, Q=Q, R=R, rho=1.0)


def test_open_loop_steps_take_the_models_inputs_not_one_per_joint() -> None:
    """The acrobot has one input: open_loop_step was built with u of size dof and failed on it."""
    casadi = pendulum.mechanism("acrobot").casadi
    p = pendulum.mechanism("acrobot").params(MODEL_1_1)
    x = np.array([0.1, -0.2, 0.3, 0.4])
    held = np.asarray(casadi.open_loop_step(0.01, 2)(x, 0.5, p)).ravel()
    ramp = np.asarray(casadi.open_loop_ramp_step(0.01, 2)(x, 0.5, 0.5, p)).ravel()
    assert np.max(np.abs(held - ramp)) <= 1e-15  # a ramp from u to u is the held u
    # one RK4 step by hand on the generated xdot, the ramp's stage inputs at 0, h/2, h
    xdot = casadi["xdot"]

    def f(z: np.ndarray, u: float) -> np.ndarray:
        return np.asarray(xdot(z, u, p)).ravel()

    h, u0, u1 = 0.01, -1.0, 2.0
    k1 = f(x, u0)
    k2 = f(x + h / 2 * k1, (u0 + u1) / 2)
    k3 = f(x + h / 2 * k2, (u0 + u1) / 2)
    k4 = f(x + h * k3, u1)
    by_hand = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert (
        np.max(np.abs(np.asarray(casadi.open_loop_ramp_step(h, 1)(x, u0, u1, p)).ravel() - by_hand)) <= 1e-15
    )


def test_the_optimum_is_a_bounded_swing_up_that_replays_onto_the_top(swingup: SwingUpTrajectory) -> None:
    mech = pendulum.mechanism(swingup.model)
    limit = mech.torque_limits(MODEL_1_1)
    assert swingup.x.shape == (101, 4) and swingup.u.shape == (101, 1)
    assert np.max(np.abs(swingup.x[0])) <= 1e-12 and np.max(np.abs(swingup.x[-1] - GOAL)) <= 1e-9
    assert np.all(np.abs(swingup.u) <= limit + 1e-8)
    # replayed open loop by a fine RK4 (10 steps per interval, 2.5 ms) on the generated forward
    # dynamics (the C backend's point function; the parameters checked once), the torque linear
    # between nodes: the nodes to 1e-5 over the first half, the top at the end up to the
    # transcription's RK4 error grown by the unstable open loop (measured 0.04 acrobot rad/s)
    fine = 10
    h = swingup.t[1] / fine
    x = swingup.x[0].copy()
    p = mech.params(MODEL_1_1)

    def f(z: np.ndarray, t: float) -> np.ndarray:
        return mech._eval("xdot", z, swingup.input_at(t), p)[0]

    gaps = []
    for k in range(fine * (len(swingup.t) - 1)):
        t = k * h
        k1 = f(x, t)
        k2 = f(x + h / 2 * k1, t + h / 2)
        k3 = f(x + h / 2 * k2, t + h / 2)
        k4 = f(x + h * k3, t + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % fine == 0:
            gaps.append(np.max(np.abs(x - swingup.x[(k + 1) // fine])))
    assert max(gaps[:50]) <= 1e-5
    assert np.max(np.abs(x[:2] - GOAL[:2])) <= 0.02 and np.max(np.abs(x[2:])) <= 0.1


def test_the_riccati_solution_is_symmetric_psd_and_ends_at_the_lqr(swingup: SwingUpTrajectory) -> None:
    gains = tvlqr(swingup, Q, R)
    mech = pendulum.mechanism(swingup.model)
    K_eq, S_eq, _ = mech.lqr(Q, R, x_eq=GOAL, params=MODEL_1_1)
    assert np.max(np.abs(gains.S - np.swapaxes(gains.S, 1, 2))) == 0.0
    scale = np.max(np.abs(gains.S))
    assert np.min(np.linalg.eigvalsh(gains.S)) >= -1e-9 * scale
    assert np.max(np.abs(gains.S[-1] - S_eq)) <= 1e-9 * np.max(np.abs(S_eq))
    assert np.max(np.abs(gains.K[-1] - K_eq)) <= 1e-6 * np.max(np.abs(K_eq))
    # the differential equation itself, at an interior node by central differences of S(t)
    # (mid-interval: A(t) has a kink at the nodes, where x_ref(t) does)
    mid = float(swingup.t[40] + swingup.t[1] / 2)
    fine = tvlqr(swingup, Q, R, t=[mid - 1e-4, mid, mid + 1e-4], rtol=1e-10, atol=1e-10)
    dS = (fine.S[2] - fine.S[0]) / 2e-4
    A, B = mech.linearise(swingup.state_at(mid), swingup.input_at(mid), params=MODEL_1_1)
    S = fine.S[1]
    residual = -dS - (A.T @ S + S @ A - S @ B @ B.T @ S / R + np.diag(Q))
    # measured 2e-6 (acrobot), 3e-7 (pendubot): the difference quotient's own error
    assert np.max(np.abs(residual)) <= 1e-4 * np.max(np.abs(A.T @ S))


def test_the_controller_swings_up_and_balances(
    swingup: SwingUpTrajectory, controller: SwingUpController
) -> None:
    """The benchmark's loop: RK4 at 2 ms, the torque held, 10 s from hanging down."""
    controller.reset()
    run = simulate_controller(swingup.model, controller, t_final=10.0, dt=0.002, params=MODEL_1_1)
    x = np.concatenate([run.q, run.dq], axis=1)
    score = bs.performance(run.t, x, joint_torques(swingup.model, run.tau), 0.2, 0.3)
    assert score.success and score.swingup_time < 2.5
    assert controller.mode == "lqr" and controller.switched_at is not None
    assert np.max(np.abs(state_difference(x[-1], GOAL, 2))) <= 1e-6
    assert np.all(np.abs(run.tau) <= 6.0)
    # above the best published entries in this simulation of the nominal model (their TVLQR
    # entries: 0.504, 0.536); the swing-up time is the trajectory's, the smoothness the switch's
    assert score.score == pytest.approx(MEASURED[swingup.model], abs=1e-3)
    assert score.score > LEADERBOARD[swingup.model]


def test_the_controllers_arithmetic(swingup: SwingUpTrajectory, controller: SwingUpController) -> None:
    gains = tvlqr(swingup, Q, R, S_final=controller.S_eq)
    assert np.max(np.abs(controller.K - gains.K)) == 0.0  # the controller's table is the TVLQR's
    controller = swingup_controller(
        swingup.model, trajectory=swingup, Q=Q, R=R, rho=0.5, rho_exit=2.0, recover=False
    )
    mech = pendulum.mechanism(swingup.model)
    K_eq, S_eq, _ = mech.lqr(Q, R, x_eq=GOAL, params=MODEL_1_1)
    t = 0.537
    i = int(t / swingup.t[1])
    w = (t - swingup.t[i]) / (swingup.t[i + 1] - swingup.t[i])
    K = (1 - w) * gains.K[i] + w * gains.K[i + 1]
    x_ref = (1 - w) * swingup.x[i] + w * swingup.x[i + 1]
    u_ref = (1 - w) * swingup.u[i] + w * swingup.u[i + 1]
    deviation = np.array([0.01, -0.02, 0.05, 0.03])
    x = x_ref + deviation + np.array([0.0, 2 * math.pi, 0.0, 0.0])  # q2 a turn away: wrapped
    expected = u_ref - K @ deviation
    assert np.all(np.abs(expected) < 6.0)  # not saturated: the arithmetic is seen
    assert np.max(np.abs(controller(t, x) - expected)) <= 1e-12 * max(1.0, float(np.max(np.abs(expected))))
    assert controller.mode == "tvlqr"
    # far off: saturated at the limit
    assert abs(float(controller(t, x_ref + 1000 * deviation)[0])) == 6.0
    # inside the ellipsoid: the LQR, latched until the level exceeds rho_exit
    near = GOAL + np.array([0.002, -0.002, 0.004, 0.0])
    assert float(state_difference(near, GOAL, 2) @ S_eq @ state_difference(near, GOAL, 2)) < 0.5
    assert np.max(np.abs(controller(0.0, near) - np.clip(-K_eq @ (near - GOAL), -6, 6))) <= 1e-12
    assert controller.mode == "lqr" and controller.switched_at == 0.0
    assert controller.level(near * 1.0005) < 2.0
    controller(0.1, near * 1.0005)
    assert controller.mode == "lqr"
    controller(0.2, np.zeros(4))  # far: back to the TVLQR
    assert controller.mode == "tvlqr" and controller.switched_at == 0.0
    controller.reset()
    assert controller.mode == "tvlqr" and controller.switched_at is None


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="duration must be > 0"):
        optimise_swingup("acrobot", duration=0.0)
    with pytest.raises(ValueError, match="at least one cost weight"):
        SwingUpCost(torque=0.0)
    with pytest.raises(ValueError, match="velocity must be >= 0"):
        SwingUpCost(velocity=-1.0)
    with pytest.raises(ValueError, match="torque_limit is required"):
        optimise_swingup("arm2")


def test_every_cost_term_is_the_formula_on_the_nodes() -> None:
    """Each term IPOPT minimised, recomputed from the optimum's nodes (a coarse problem)."""
    weights = SwingUpCost(torque=1.0, velocity=0.1, height=5.0, energy=1.0, smoothness=10.0)
    up = optimise_swingup("pendubot", duration=2.0, intervals=40, substeps=1, params=MODEL_1_1, cost=weights)
    h, q, qd, u = up.t[1], up.x[:, :2], up.x[:, 2:], up.u
    y = -0.2 * np.cos(q[:, 0]) - 0.3 * np.cos(q[:, 0] + q[:, 1])
    work = np.diff(q[:, 0]) * u[:-1, 0]  # the pendubot's input drives joint 1
    expected = {
        "torque": h * np.sum(u[:-1] ** 2),
        "velocity": h * np.sum(qd[:-1] ** 2),
        "height": h * np.sum(0.5 * (1 - y[:-1] / 0.5)),
        "energy": np.sum(np.sqrt(work**2 + 1e-6) - 1e-3),
        "smoothness": np.sum(np.diff(u[:, 0]) ** 2),
    }
    assert set(up.extras) == set(expected)
    for name, value in expected.items():
        assert up.extras[name] == pytest.approx(value, rel=1e-9), name
    total = sum(getattr(weights, name) * value for name, value in expected.items())
    assert up.cost == pytest.approx(total, rel=1e-9)
