"""Closed loops of every mechanism on the C driver compiled for it (issue 8)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import pendulum


@pytest.mark.parametrize("name", ["arm2", "arm3"])
def test_each_joint_follows_its_error_dynamics(name: str) -> None:
    """With the exact model computed torque leaves e'' = -K1 e - K2 e' per joint (eq. (18)): the
    simulated error equals expm(A_e t) e(0) to 1e-11 (RK4 at dt = 1e-3: ~1e-13 here)."""
    arm = pendulum.mechanism(name)
    n = arm.dof
    K = arm.lq_gains(np.linspace(5, 20, n), np.linspace(20, 5, n), np.linspace(1, 10, n))
    x0 = np.r_[np.linspace(-0.2, 0.3, n), np.linspace(0.5, -0.5, n)]
    run = arm.simulate(x0, K=K, t_final=10.0, dt=1e-3, record_every=100)
    e, de = run.error, run.qd_d - run.qd
    for i in range(n):
        A_e = np.array([[0.0, 1.0], [-K[i, 0], -K[i, 1]]])
        exact = np.array([scipy.linalg.expm(A_e * t) @ np.array([e[0, i], de[0, i]]) for t in run.t])
        assert np.max(np.abs(exact[:, 0] - e[:, i])) <= 1e-11
        assert np.max(np.abs(exact[:, 1] - de[:, i])) <= 1e-11
    # the paper's reference on every joint: 0.1 cos(pi t / 2)
    assert np.allclose(run.q_d, 0.1 * np.cos(np.pi / 2 * run.t)[:, np.newaxis], rtol=0, atol=1e-15)


def test_results_do_not_depend_on_threads_or_on_simulate_versus_batch() -> None:
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1)
    rng = np.random.default_rng(3)
    x0 = rng.normal(0, 0.2, (13, 4))
    plant = {"m2": rng.uniform(0.08, 0.12, 13)}
    one = arm.simulate_batch(x0, K=K, plant=plant, t_final=2.0, threads=1, record_every=50)
    two = arm.simulate_batch(x0, K=K, plant=plant, t_final=2.0, threads=2, record_every=50)
    assert np.array_equal(one.final_state, two.final_state) and np.array_equal(one.rms_error, two.rms_error)
    assert one.trajectories is not None and two.trajectories is not None
    assert np.array_equal(one.trajectories, two.trajectories)
    alone = arm.simulate(x0[5], K=K, plant={"m2": plant["m2"][5]}, t_final=2.0, record_every=50)
    assert np.array_equal(alone.q[-1], one.final_state[5, :2]) and alone.rms_error == one.rms_error[5]
    assert one.columns == (
        "q1",
        "q2",
        "dq1",
        "dq2",
        "tau1",
        "tau2",
        "q1_d",
        "q2_d",
        "dq1_d",
        "dq2_d",
        "ddq1_d",
        "ddq2_d",
    )


def test_the_pendulum_mechanism_runs_the_papers_driver_bit_for_bit() -> None:
    mech = pendulum.mechanism("pendulum")
    K = pendulum.lq_gains(5, 5, 10)
    x0 = np.array([[0.05, 0.0], [-0.1, 0.3]])
    paper = pendulum.simulate_batch(x0, K=K, t_final=3.0)
    generic = mech.simulate_batch(x0, K=K[np.newaxis], t_final=3.0)
    assert np.array_equal(paper.final_state, generic.final_state)
    assert np.array_equal(paper.rms_error, generic.rms_error)


def test_mismatch_and_steps_are_checked_like_the_pendulums() -> None:
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1)
    with pytest.raises(ValueError, match="outside RK4's stability region for the closed loop"):
        arm.simulate(K=K, dt=0.7, t_final=7.0)
    with pytest.raises(ValueError, match=r"at q1 = pi, q2 = 0"):
        arm.simulate(K=K, dt=0.2, t_final=2.0, control_period=0.2)
    # a controller that believes link 2 carries 3x the mass: the loop still tracks, with an error
    off = arm.simulate(K=K, controller={"m2": 0.3}, t_final=10.0)
    exact = arm.simulate(K=K, t_final=10.0)
    assert off.rms_error > 50 * exact.rms_error  # measured 178x
    with pytest.raises(pendulum.SimulationDiverged, match="diverged at t ="):
        arm.simulate([0.0, 0.0, 0.0, 5.0], K=K, t_final=1.0, divergence_bound=1.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K": [[1.0, 1.0]]}, r"K must have shape \(2, 2\)"),
        ({"K": [[1.0, 1.0], [1.0, -1.0]]}, "must be > 0"),
        ({"K": [[1.0, 1.0], [1.0, 1.0]], "x0": [0.0, 0.0]}, "x0 must have last dimension 4"),
        (
            {"K": [[1.0, 1.0], [1.0, 1.0]], "reference": [0.1, 1.0, 0.0, 0.0]},
            r"reference must have shape \(8,\)",
        ),
        ({"K": [[1.0, 1.0], [1.0, 1.0]], "plant": {"mass": 1.0}}, r"no parameters \['mass'\]"),
        ({"K": [[1.0, 1.0], [1.0, 1.0]], "t_final": 1e6, "n": 1000}, "trajectory-steps"),
    ],
)
def test_bad_batch_input_names_the_argument(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        pendulum.mechanism("arm2").simulate_batch(**kwargs)
