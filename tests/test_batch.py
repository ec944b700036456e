"""simulate_batch(): each trajectory equals simulate() for it, whatever the threads."""

from __future__ import annotations

import numpy as np
import pytest

import pendulum
from pendulum import Controller, PendulumParams


@pytest.fixture(scope="module")
def varied():
    """Trajectories that differ in every per-trajectory input."""
    rng = np.random.default_rng(4)
    n = 24
    return {
        "x0": rng.uniform(-1, 1, (n, 2)),
        "K": np.stack([rng.uniform(0.5, 10, n), rng.uniform(0.5, 10, n)], axis=-1),
        "plant": PendulumParams().as_array() * rng.uniform(0.8, 1.2, (n, 4)),
        "controller": PendulumParams().as_array() * rng.uniform(0.8, 1.2, (n, 4)),
        "reference": np.stack(
            [
                rng.uniform(0, 0.5, n),
                rng.uniform(0.5, 3, n),
                rng.uniform(-1, 1, n),
                rng.uniform(-0.2, 0.2, n),
            ],
            axis=-1,
        ),
    }


def test_each_trajectory_equals_simulate_bitwise(varied):
    batch = pendulum.simulate_batch(**varied, t_final=2.0, dt=1e-3, record_every=1, threads=2)
    for i in range(len(batch)):
        controller = Controller(tuple(varied["K"][i]), PendulumParams(*varied["controller"][i]))
        single = pendulum.simulate(
            controller,
            pendulum.Sinusoid(*varied["reference"][i]),
            plant=PendulumParams(*varied["plant"][i]),
            x0=varied["x0"][i],
            t_final=2.0,
            dt=1e-3,
        )
        traj = batch.trajectories[i]
        assert np.array_equal(traj[:, 0], single.theta) and np.array_equal(traj[:, 2], single.tau)
        assert batch.rms_error[i] == single.rms_error
        assert batch.max_abs_error_after[i] == single.max_abs_error_after
        assert batch.max_abs_torque[i] == single.max_abs_torque
        assert np.array_equal(batch.final_state[i], [single.theta[-1], single.dtheta[-1]])
    assert np.array_equal(batch.t, single.t)


def test_results_do_not_depend_on_the_thread_count(varied):
    runs = [
        pendulum.simulate_batch(**varied, t_final=1.0, dt=1e-3, record_every=10, threads=t)
        for t in (1, 2, 3, 7)
    ]
    for other in runs[1:]:
        assert np.array_equal(runs[0].trajectories, other.trajectories)
        assert np.array_equal(runs[0].rms_error, other.rms_error)


def test_one_row_broadcasts_to_all():
    K = pendulum.lq_gains(20, 20, 1)
    x0 = np.array([[0.0, 0.0], [0.2, 0.0], [-0.3, 1.0]])
    batch = pendulum.simulate_batch(x0, K=K, t_final=1.0)
    expected = [pendulum.simulate(x0=row, t_final=1.0).theta[-1] for row in x0]
    assert batch.final_state[:, 0].tolist() == expected
    same = pendulum.simulate_batch(K=K, n=5, t_final=1.0, reference=pendulum.PAPER_REFERENCE)
    assert np.all(same.final_state == same.final_state[0])
    assert same.trajectories is None and same.t.size == 0


def test_sampled_data_and_general_references_in_batch():
    K = pendulum.lq_gains(5, 5, 10)
    ref = pendulum.CallableReference(lambda t: (0.1 * np.sin(t), 0.1 * np.cos(t), -0.1 * np.sin(t)))
    batch = pendulum.simulate_batch(
        [[0.0, 0.0], [0.1, 0.1]], K=K, reference=ref, t_final=1.0, control_period=0.01
    )
    single = pendulum.simulate(Controller(tuple(K)), ref, x0=(0.1, 0.1), t_final=1.0, control_period=0.01)
    assert batch.final_state[1].tolist() == [single.theta[-1], single.dtheta[-1]]


def test_a_diverging_trajectory_is_flagged_and_spares_the_others():
    controllers = np.array(
        [PendulumParams().as_array(), PendulumParams(m=100.0).as_array(), PendulumParams().as_array()]
    )
    batch = pendulum.simulate_batch(K=pendulum.lq_gains(20, 20, 1), controller=controllers, t_final=10.0)
    assert batch.diverged.tolist() == [False, True, False]
    assert 0 < batch.diverged_time[1] < 10 and np.isnan(batch.diverged_time[[0, 2]]).all()
    assert np.isnan(batch.rms_error[1]) and np.isnan(batch.final_state[1]).all()
    good = pendulum.simulate(t_final=10.0)
    assert batch.rms_error[0] == batch.rms_error[2] == good.rms_error


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"x0": np.zeros((3, 3))}, "x0 must have last dimension 2"),
        ({"x0": np.zeros((2, 2, 2))}, r"x0 must have shape \(2,\) or \(N, 2\)"),
        ({"x0": np.zeros((3, 2)), "plant": np.ones((4, 4))}, "per-trajectory inputs disagree on N"),
        ({"K": [[1.0, -1.0]]}, "K1 and K2 must be > 0"),
        ({"plant": [[0.1, 0.15, 9.81, -1.0]]}, "plant: b must be >= 0"),
        ({"controller": [[0.0, 0.15, 9.81, 0.005]]}, "controller: m must be > 0"),
        ({"reference": np.zeros((2, 3))}, "reference must have last dimension 4"),
        ({"threads": 0}, "threads must be >= 1"),
        ({"n": 0}, "n must be >= 1"),
        ({"x0": np.zeros((3, 2)), "n": 5}, "n = 5 disagrees with the inputs' N = 3"),
        ({"n": 10**9}, "n must be <="),
        ({"n": 10**6, "record_every": 1}, "need .* GiB"),
        ({"x0": np.array([[0.0, np.inf]])}, "x0 must be finite"),
        ({"x0": np.empty((0, 2))}, "x0 must have at least one row"),
    ],
)
def test_simulate_batch_validates_shapes_and_sizes(kwargs, message):
    kwargs.setdefault("K", pendulum.lq_gains(20, 20, 1))
    with pytest.raises(ValueError, match=message):
        pendulum.simulate_batch(**kwargs)


def test_non_contiguous_and_integer_inputs_are_copied_correctly():
    x0 = np.zeros((4, 4))[:, ::2]  # a strided view
    x0[:, 0] = [0, 1, 0, 1]
    batch = pendulum.simulate_batch(x0, K=np.array([[4, 5]] * 4), t_final=0.5)
    assert np.array_equal(batch.final_state[0], batch.final_state[2])
    assert not np.array_equal(batch.final_state[0], batch.final_state[1])


@pytest.mark.parametrize("model", ["pendulum", "arm2"])
def test_rms_torque_is_the_trapezoid_rule_over_the_recorded_torque(model: str) -> None:
    """rms_torque = sqrt((1/T) int |tau|^2 dt) by the trapezoid rule on the step grid: the torque
    cost of the tuning issue from summaries alone, checked against the recorded steps."""
    mech = pendulum.mechanism(model)
    n = mech.dof
    rng = np.random.default_rng(5)
    x0 = rng.normal(0.0, 0.2, (3, 2 * n))
    batch = mech.simulate_batch(
        x0, K=np.tile(pendulum.lq_gains(20.0, 20.0, 1.0), (n, 1)), t_final=2.0, record_every=1
    )
    assert batch.trajectories is not None
    u = [i for i, c in enumerate(batch.columns) if c.startswith("tau")]
    tau2 = np.sum(batch.trajectories[:, :, u] ** 2, axis=2)
    by_hand = np.sqrt(np.trapezoid(tau2, batch.t, axis=1) / batch.t[-1])
    assert np.all(by_hand > 1e-3)
    np.testing.assert_allclose(batch.rms_torque, by_hand, rtol=1e-13, atol=0)
    # and max |tau| bounds it, as it must
    assert np.all(batch.rms_torque <= batch.max_abs_torque * np.sqrt(n))


def test_rms_torque_is_nan_where_the_run_is_not_a_result() -> None:
    batch = pendulum.simulate_batch(K=[[4.47, 5.38], [1e9, 1e9]], t_final=0.5, dt=1e-3)
    assert batch.unstable_step.tolist() == [False, True]
    assert np.isfinite(batch.rms_torque[0]) and np.isnan(batch.rms_torque[1])
