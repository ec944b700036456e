"""The rig's benchmark criteria against hand computations, and the robustness sets as data."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pendulum
from pendulum.studies import benchmark_scores as bs

L1, L2 = 0.2, 0.3


def _synthetic() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Four samples, uneven steps; the end-effector down, down, up, up."""
    t = np.array([0.0, 0.5, 1.0, 2.0])
    x = np.array(
        [
            [0.0, 0.0, 1.0, -1.0],
            [1.0, 0.5, 2.0, 0.0],
            [3.0, 0.1, 0.5, 0.5],
            [math.pi, 0.0, 0.0, 0.0],
        ]
    )
    u = np.array([[0.0, 2.0], [0.0, -1.0], [0.0, 3.0], [0.0, 0.0]])
    return t, x, u


def test_each_criterion_against_a_hand_computation() -> None:
    t, x, u = _synthetic()
    # energy: |dq2 u2| per step: |0.5*2| + |(-0.4)*(-1)| + |(-0.1)*3| (u1 = 0)
    assert bs.energy(x, u) == pytest.approx(1.0 + 0.4 + 0.3, rel=1e-14)
    # torque cost: dt_k u_k'u_k over k = 0, 1, 2: 0.5*4 + 0.5*1 + 1.0*9
    assert bs.torque_cost(t, u) == pytest.approx(2.0 + 0.5 + 9.0, rel=1e-14)
    # velocity cost: 0.5*(1 + 1) + 0.5*(4 + 0) + 1.0*(0.25 + 0.25)
    assert bs.velocity_cost(t, x) == pytest.approx(1.0 + 2.0 + 0.5, rel=1e-14)
    # smoothness: the steps of u2 are -3, 4, -3: mean -2/3, population std
    steps = np.array([-3.0, 4.0, -3.0])
    expected = math.sqrt(np.mean((steps - steps.mean()) ** 2))
    assert bs.torque_smoothness(u) == pytest.approx(expected, rel=1e-14)
    # heights: y_ee = -0.2 cos q1 - 0.3 cos(q1 + q2); up above 0.45 from sample 2 on
    y = -L1 * np.cos(x[:, 0]) - L2 * np.cos(x[:, 0] + x[:, 1])
    assert list(y > 0.45) == [False, False, True, True]
    assert bs.swingup_time(t, x, L1, L2) == 1.0
    result = bs.performance(t, x, u, L1, L2)
    assert result.success and result.swingup_time == 1.0
    assert result.score == pytest.approx(bs.realai_score(True, result.as_dict()), rel=1e-15)


def test_swingup_time_needs_the_end_effector_up_to_the_end() -> None:
    t, x, _ = _synthetic()
    dropped = x.copy()
    dropped[-1] = 0.0  # down at the last sample: no swing-up, t_s = T, a failure
    assert bs.swingup_time(t, dropped, L1, L2) == 2.0
    late = x.copy()
    late[2] = 0.0  # up only at the last sample: t_s = T, still a failure
    assert bs.swingup_time(t, late, L1, L2) == 2.0
    assert not bs.performance(t, late, np.zeros((4, 2)), L1, L2).success
    assert bs.performance(t, late, np.zeros((4, 2)), L1, L2).score == 0.0
    up = np.tile([math.pi, 0.0, 0.0, 0.0], (4, 1))
    assert bs.swingup_time(t, up, L1, L2) == 0.0


def test_the_readmes_worked_example_scores_0_655() -> None:
    """The leaderboard prints the criteria rounded (smoothness to 3 decimals: 0.01 is 0.0095 to
    0.0105, and the score moves by 0.006 over that range): the published 0.655 is the score of a
    smoothness of 0.0096, which it prints as 0.01; the printed values themselves score 0.6528."""
    criteria = {
        "swingup_time": 1.0,
        "energy": 8.08,
        "torque_cost": 1.8,
        "torque_smoothness": 0.0096,
        "velocity_cost": 88.5,
    }
    assert round(bs.realai_score(True, criteria), 3) == 0.655
    # by hand: 1 - (tanh(pi/20) + tanh(8.08 pi/60) + tanh(1.8 pi/20) + tanh(0.096 pi) + tanh(88.5 pi/400))/5
    by_hand = 1 - sum(math.tanh(v) for v in (0.15708, 0.42307, 0.28274, 0.30159, 0.69508)) / 5
    assert bs.realai_score(True, criteria) == pytest.approx(by_hand, abs=2e-5)
    printed = {**criteria, "torque_smoothness": 0.01}
    assert round(bs.realai_score(True, printed), 4) == 0.6528
    assert bs.realai_score(False, criteria) == 0.0
    with pytest.raises(ValueError, match="missing"):
        bs.realai_score(True, {"energy": 1.0})


def test_robust_success_wraps_the_angles() -> None:
    assert bs.robust_success([math.pi + 0.3, -0.3, 0.9, -0.9])
    assert bs.robust_success([-math.pi + 0.1, 2 * math.pi + 0.1, 0.0, 0.0])  # pi - 2 pi + ...
    assert not bs.robust_success([math.pi, 0.36, 0.0, 0.0])
    assert not bs.robust_success([math.pi, 0.0, 1.01, 0.0])


NOMINAL = {
    "m1": 0.5234602302310271,
    "m2": 0.6255677234174437,
    "r1": 0.2,
    "r2": 0.25569305436052964,
    "I1": 0.031887199591513114,
    "I2": 0.05086984812807257,
    "Ir": 0.0,
    "b1": 0.0,
    "b2": 0.0,
    "cf1": 0.0,
    "cf2": 0.0,
}


def test_the_six_robustness_sets() -> None:
    rig = pendulum.mechanism("acrobot")
    assert {k: v for k, v in {**rig.defaults, **bs.MODEL_1_1}.items() if k in NOMINAL} == NOMINAL
    sets = bs.robustness_runs(NOMINAL, seed=3)
    assert {k: len(v) for k, v in sets.items()} == {
        "model": 210,
        "velocity_noise": 210,
        "torque_noise": 210,
        "torque_step_response": 21,
        "time_delay": 21,
        "perturbations": 50,
    }
    model = sets["model"]
    m1r1 = [r for r in model if r.label == "m1r1"]
    # m1 r1 over x0.75 .. x1.25 through r1, m1 kept
    assert m1r1[0].plant["r1"] == pytest.approx(0.75 * 0.2) and m1r1[0].plant["m1"] == NOMINAL["m1"]
    assert m1r1[10].plant == pytest.approx(NOMINAL)
    cf2 = [r.plant["cf2"] for r in model if r.label == "cf2"]
    assert cf2[0] == -0.2 and cf2[-1] == 0.2 and cf2[10] == pytest.approx(0.0)
    assert [r.plant["Ir"] for r in model if r.label == "Ir"][-1] == 1e-4
    noise = sets["velocity_noise"]
    assert noise[-1].velocity_noise == 0.5 and noise[-1].torque_noise == 0.0
    assert len({r.seed for r in noise + sets["torque_noise"]}) == 420  # every run its own noise
    assert sets["torque_noise"][-1].torque_noise == pytest.approx(1.1)
    assert sets["torque_step_response"][0].torque_response == pytest.approx(0.1)
    assert sets["time_delay"][-1].delay == pytest.approx(0.04)
    for run in sets["perturbations"]:
        pulses = sorted(run.pulses, key=lambda p: p.centre)
        assert sorted(p.joint for p in pulses) == [0, 0, 0, 1, 1, 1]
        centres = np.array([p.centre for p in pulses])
        assert centres[0] >= 1.0 and np.all(np.diff(centres) >= 1.0) and centres[-1] <= 9.0
        assert all(0.05 <= p.width <= 0.1 and 0.5 <= abs(p.amplitude) <= 5.0 for p in pulses)
    assert bs.robustness_runs(NOMINAL, seed=3) == sets  # seeded
    assert bs.robustness_runs(NOMINAL, seed=4)["perturbations"] != sets["perturbations"]


def test_a_pulse_is_a_gaussian() -> None:
    pulse = bs.Pulse(joint=1, centre=2.0, width=0.1, amplitude=-3.0)
    assert pulse.torque(2.0) == -3.0
    assert pulse.torque(2.1) == pytest.approx(-3.0 * math.exp(-0.5), rel=1e-14)


def test_fractions_and_the_more_than_half_rule() -> None:
    sets = bs.robustness_runs(NOMINAL)
    noise = sets["torque_noise"]
    # every level: 6 of 10 succeed (> half) except the last level: 5 of 10 (not > half)
    verdicts = [r.repeat < (5 if r.value == noise[-1].value else 6) for r in noise]
    assert bs.robustness_fraction(noise, verdicts) == pytest.approx(20 / 21)
    delay = sets["time_delay"]
    assert bs.robustness_fraction(delay, [i < 7 for i in range(21)]) == pytest.approx(7 / 21)
    names = list(sets)
    assert bs.robustness_score({k: i / 10 for i, k in enumerate(names)}) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="one verdict per run"):
        bs.robustness_fraction(delay, [True])
