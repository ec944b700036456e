"""Open-loop torque (torque=) and Python user controllers against the C driver's runs."""

from __future__ import annotations

import numpy as np
import pytest

import pendulum
from pendulum.core import _engine
from pendulum.core.backends import evaluate, get_backend
from pendulum.paper.control import Controller
from pendulum.paper.params import PendulumParams
from pendulum.paper.simulate import SampledTorque, simulate

T, DT = 2.0, 1e-3
N = round(T / DT)
X0 = (0.3, -0.2)
#: the replay runs the same RK4 on the same held torque; what is left is the generated xdot
#: through the point API against its _prepared_lanes form (user controller): a few ulps a step
TOL = 1e-12


def _sampled(**kw: object) -> pendulum.SimulationResult:
    return simulate(Controller.lq(20, 20, 1), x0=X0, t_final=T, dt=DT, control_period=DT, **kw)  # type: ignore[arg-type]


def _close(a: pendulum.SimulationResult, b: pendulum.SimulationResult, tol: float) -> None:
    for name in ("theta", "dtheta", "tau", "theta_d", "dtheta_d", "ddtheta_d"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=tol, err_msg=name)
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=0)
    for name in ("rms_error", "max_abs_error_after", "max_abs_torque"):
        assert abs(getattr(a, name) - getattr(b, name)) <= tol, name


def test_replay_reproduces_sampled_data_run_bitwise() -> None:
    run = _sampled()
    replay = simulate(torque=run.tau, x0=X0, t_final=T, dt=DT)  # n_steps + 1 samples
    _close(replay, run, 0.0)
    assert replay.info["control"] == "open-loop torque" and replay.info["K"] is None
    # n_steps samples: the same steps; the last torque is held at t_final, so recorded as tau[-2]
    short = simulate(torque=run.tau[:-1], x0=X0, t_final=T, dt=DT)
    np.testing.assert_array_equal(short.theta, run.theta)
    np.testing.assert_array_equal(short.dtheta, run.dtheta)
    np.testing.assert_array_equal(short.tau, np.r_[run.tau[:-1], run.tau[-2]])
    assert short.rms_error == run.rms_error


def test_replay_as_callable_and_sampled_torque() -> None:
    run = _sampled()
    table = run.tau.copy()
    by_call = simulate(torque=lambda t: table[round(t / DT)], x0=X0, t_final=T, dt=DT)
    np.testing.assert_array_equal(by_call.theta, run.theta)
    # the same samples on a coarser grid of their own: held, they equal the step table's rows
    coarse = SampledTorque(run.t[::10], run.tau[::10])
    held = simulate(torque=coarse, x0=X0, t_final=T, dt=DT)
    np.testing.assert_array_equal(held.tau, np.repeat(run.tau[::10], 10)[: N + 1])


def test_open_loop_metrics_and_record_every() -> None:
    run = _sampled(record_every=7)
    full = _sampled()
    replay = simulate(torque=full.tau, x0=X0, t_final=T, dt=DT, record_every=7)
    _close(replay, run, 0.0)


def _lq_law(controller: Controller):  # type: ignore[no-untyped-def]
    backend = get_backend("c", "pendulum")
    K = np.asarray(controller.gains, dtype=np.float64)
    p = controller.params.as_array()

    def law(t: float, x: np.ndarray, x_ref: np.ndarray, a_ref: np.ndarray) -> float:
        (u,) = evaluate(backend, "tracking_control", x, x_ref, a_ref, K, p)
        return float(u[0])

    return law


def test_user_controller_matches_sampled_data_c_run() -> None:
    controller = Controller.lq(20, 20, 1)
    run = _sampled()
    user = simulate(control=_lq_law(controller), x0=X0, t_final=T, dt=DT)
    _close(user, run, TOL)
    assert user.info["control"] == "user"
    # a mismatched plant, a tabulated reference, record_every
    plant = PendulumParams(m=1.2)
    ref = pendulum.CallableReference(lambda t: (0.1 * np.sin(t), 0.1 * np.cos(t), -0.1 * np.sin(t)))
    kw = dict(plant=plant, x0=X0, t_final=T, dt=DT, record_every=3)
    c_run = simulate(controller, ref, control_period=DT, **kw)  # type: ignore[arg-type]
    _close(simulate(reference=ref, control=_lq_law(controller), **kw), c_run, TOL)  # type: ignore[arg-type]


def test_user_controller_divergence() -> None:
    with pytest.raises(pendulum.SimulationDiverged):
        simulate(control=lambda t, x, r, a: 50.0, x0=X0, t_final=T, dt=DT, divergence_bound=10.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"torque": np.zeros(N - 1)}, "n_steps = 2000 rows"),
        ({"torque": np.zeros(N + 2)}, "n_steps = 2000 rows"),
        ({"torque": np.zeros((N + 1, 2))}, "torque must have shape"),
        ({"torque": np.r_[np.zeros(N), np.nan]}, "finite"),
        ({"torque": "zero"}, "torque must be"),
        ({"torque": 1.0}, "torque must be"),
        ({"torque": np.zeros(N + 1), "controller": Controller.lq(20, 20, 1)}, "not both"),
        ({"torque": np.zeros(N + 1), "control_period": 2 * DT}, "control_period"),
        ({"torque": lambda t: [1.0, 2.0]}, r"shape \(2,\) at t = 0 s"),
        ({"torque": lambda t: np.nan if t > 1 else 0.0}, "non-finite torque .* at t = 1.001 s"),
        ({"torque": SampledTorque([0.5, 1.0], [1.0, 2.0])}, "start at t <= 0"),
        ({"control": lambda t, x, r, a: np.ones(3)}, r"controller must return .* at t = 0 s"),
        (
            {"control": lambda t, x, r, a: np.inf if t > 0.5 else 0.0},
            "non-finite torque .* at t = 0.501 s",
        ),
        ({"control": lambda t, x, r, a: "x"}, "controller returned 'x' at t = 0 s"),
        (
            {"control": lambda t, x, r, a: 0.0, "control_period": 2 * DT},
            "control_period must be None or dt",
        ),
        ({"controller": 3}, "controller must be"),
    ],
)
def test_bad_inputs(kwargs: dict[str, object], match: str) -> None:
    kwargs = {"x0": X0, "t_final": T, "dt": DT, **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("t", "tau", "match"),
    [
        ([0.0, 0.0], [1.0, 2.0], "strictly increasing"),
        ([0.0, 1.0], [1.0], "a row per time"),
        ([[0.0]], [1.0], "1-D"),
        ([0.0, np.nan], [1.0, 2.0], "finite"),
    ],
)
def test_bad_sampled_torque(t: object, tau: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SampledTorque(t, tau)  # type: ignore[arg-type]


def test_torque_table_is_sized_before_allocating() -> None:
    grid = _engine.time_grid(1e4, 1e-5, record_every=None)  # 10^9 steps: an 8 GB table
    _engine.check_size(1, grid, tabulated=False, torque_tables=1)
    with pytest.raises(ValueError, match="torque table 14.9 GiB"):
        _engine.check_size(1, grid, tabulated=False, torque_tables=2)


def test_paper_batch_replays_a_torque() -> None:
    """pendulum.simulate_batch(torque=...): the paper's batch API in open loop, each trajectory
    bitwise its simulate(torque=...) run alone, the same table shared by all, whatever the threads."""
    run = _sampled()
    x0 = np.array([X0, (0.0, 0.0), (-0.1, 0.4)] * 3)
    batch = pendulum.simulate_batch(x0, torque=run.tau, t_final=T, dt=DT, record_every=1, threads=2)
    assert batch.trajectories is not None and len(batch) == 9
    np.testing.assert_array_equal(batch.trajectories[0][:, :2], np.c_[run.theta, run.dtheta])
    alone = simulate(torque=run.tau, x0=x0[2], t_final=T, dt=DT)
    np.testing.assert_array_equal(batch.trajectories[8][:, :3], np.c_[alone.theta, alone.dtheta, alone.tau])
    assert batch.rms_error[8] == alone.rms_error and batch.max_abs_torque[8] == alone.max_abs_torque
    # a mismatched plant changes the response to the same torque (the plant rows are used)
    heavy = pendulum.simulate_batch(X0, torque=run.tau, plant=PendulumParams(m=0.2), t_final=T, dt=DT)
    assert abs(heavy.final_state[0, 0] - run.theta[-1]) > 1e-3
    mech = pendulum.mechanism("pendulum").simulate_batch(np.array(X0), torque=run.tau, t_final=T, dt=DT)
    np.testing.assert_array_equal(mech.final_state, batch.final_state[:1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "K is required"),
        ({"torque": np.zeros(N), "K": (1.0, 1.0)}, "not both"),
        ({"torque": np.zeros(N), "controller": PendulumParams()}, "not both"),
        ({"torque": np.zeros(N), "control_period": 2 * DT}, "control_period"),
        ({"torque": 1.0}, "torque must be"),
        ({"torque": [np.nan] * N}, "torque"),
    ],
)
def test_paper_batch_bad_torque(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pendulum.simulate_batch(X0, t_final=T, dt=DT, **kwargs)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- arms

ARM = "arm2"


def _arm_sampled(**kw: object):  # type: ignore[no-untyped-def]
    arm = pendulum.mechanism(ARM)
    K = arm.lq_gains(20, 20, 1)
    return arm, K, arm.simulate([0.2, -0.1, 0.0, 0.3], K=K, t_final=T, dt=DT, control_period=DT, **kw)


def test_arm_replay_and_batch() -> None:
    arm, _, run = _arm_sampled()
    assert run.tau.shape == (N + 1, 2)
    replay = arm.simulate([0.2, -0.1, 0.0, 0.3], torque=run.tau, t_final=T, dt=DT)
    for name in ("q", "qd", "tau", "q_d", "qd_d", "qdd_d"):
        np.testing.assert_array_equal(getattr(replay, name), getattr(run, name), err_msg=name)
    for name in ("rms_error", "max_abs_error_after", "max_abs_torque"):
        assert getattr(replay, name) == getattr(run, name), name
    # one torque table shared by a batch: each trajectory as if run alone, whatever the threads
    x0 = np.array([[0.2, -0.1, 0.0, 0.3], [0.0, 0.0, 0.0, 0.0], [0.1, 0.1, -0.2, 0.0]] * 3)
    batch = arm.simulate_batch(x0, torque=run.tau, t_final=T, dt=DT, record_every=1, threads=2)
    assert batch.trajectories is not None
    np.testing.assert_array_equal(batch.trajectories[0][:, :4], np.c_[run.q, run.qd])
    alone = arm.simulate(x0[2], torque=run.tau, t_final=T, dt=DT)
    np.testing.assert_array_equal(batch.trajectories[8][:, :4], np.c_[alone.q, alone.qd])


def test_arm_user_controller_matches_sampled_data_c_run() -> None:
    arm, K, run = _arm_sampled()
    backend = get_backend("c", ARM)
    gains, p = K.ravel(), arm.params()

    def law(t: float, x: np.ndarray, x_ref: np.ndarray, a_ref: np.ndarray) -> np.ndarray:
        (u,) = evaluate(backend, "tracking_control", x, x_ref, a_ref, gains, p)
        return u

    user = arm.simulate([0.2, -0.1, 0.0, 0.3], control=law, t_final=T, dt=DT)
    for name in ("q", "qd", "tau", "q_d", "qd_d", "qdd_d"):
        np.testing.assert_allclose(getattr(user, name), getattr(run, name), rtol=0, atol=TOL, err_msg=name)
    for name in ("rms_error", "max_abs_error_after", "max_abs_torque"):
        assert abs(getattr(user, name) - getattr(run, name)) <= TOL, name


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"torque": np.zeros(N + 1)}, r"torque must have shape \(R, 2\)"),
        ({"torque": np.zeros((N + 1, 3))}, r"torque must have shape \(R, 2\)"),
        ({"torque": np.zeros((N + 1, 2)), "K": np.ones((2, 2))}, "not both"),
        ({"torque": np.zeros((N + 1, 2)), "controller": {}}, "not both"),
        ({}, "K is required"),
        ({"control": lambda t, x, r, a: 0.0}, r"shape \(2,\), got shape \(\) at t = 0 s"),
        ({"control": lambda t, x, r, a: np.zeros(2), "K": np.ones((2, 2))}, "give none of them"),
        ({"control": "lq"}, "control must be a callable"),
    ],
)
def test_arm_bad_inputs(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pendulum.mechanism(ARM).simulate(t_final=T, dt=DT, **kwargs)  # type: ignore[arg-type]
