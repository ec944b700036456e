"""The double-pendulum rig's benchmark on the batch engine: the Python controller against the C
driver's, the makers' disturbance semantics against NumPy references, each robustness set's
batch against its runs one by one, and the ``pendulum benchmark`` command."""

from __future__ import annotations

import csv
import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.core._saturation_noise import HeldPulses, MotorResponse
from pendulum.studies import benchmark as bm
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.swing_up import SwingUpController, simulate_controller

Captured = pytest.CaptureFixture[str]


_DEFAULT_CONTROLLER = bm.default_controller  # the real one, also where a test patches bm's


@functools.cache
def _default(model: str) -> SwingUpController:
    return _DEFAULT_CONTROLLER(model)  # a trajectory optimisation, 5-9 s: once per model


# the pendubot's default controller is a second optimisation: slow (its CI swing-up is below)
@pytest.fixture(scope="module", params=["acrobot", pytest.param("pendubot", marks=pytest.mark.slow)])
def rig(request: pytest.FixtureRequest) -> tuple[str, SwingUpController]:
    return request.param, _default(request.param)


def test_the_pendubots_nominal_swing_up_succeeds() -> None:
    """A coarse trajectory (50 intervals, 2 RK4 sub-steps) for CI: still above the leaderboard."""
    from pendulum.studies.trajopt import SwingUpCost, optimise_swingup

    cost = SwingUpCost(torque=1.0, velocity=0.3, smoothness=10.0)
    up = optimise_swingup("pendubot", duration=2.0, intervals=50, substeps=2, params=bs.MODEL_1_1, cost=cost)
    controller = pendulum.swingup_controller("pendubot", trajectory=up, params=bs.MODEL_1_1)
    score = bm.performance_of("pendubot", bm.nominal_run("pendubot", controller))
    assert score.success and score.swingup_time < 2.0 and score.score > 0.67  # measured 0.682


def test_the_python_controller_and_the_c_driver_give_the_same_swing_up(
    rig: tuple[str, SwingUpController],
) -> None:
    """The same 10 s run, Python loop and C driver: the same trajectory to rounding."""
    model, controller = rig
    controller.reset()
    python = simulate_controller(model, controller, t_final=bm.T_FINAL, dt=bm.DT, params=bs.MODEL_1_1)
    c = bm.nominal_run(model, controller)
    assert np.array_equal(python.t, c.t)
    # the controller's arithmetic is the driver's to the last bit: on the C run's states it gives
    # the C run's torques exactly
    controller.reset()
    x = np.concatenate([c.q, c.dq], axis=1)
    assert np.array_equal(np.array([controller(t, xk) for t, xk in zip(c.t, x)]), c.tau)
    # the runs: the driver's vector sin/cos (libmvec) differ from libm's by an ulp now and then,
    # grown along the swing-up to 6e-13 (acrobot) and 7e-14 (pendubot) on the velocities
    for a, b in ((python.q, c.q), (python.dq, c.dq), (python.tau, c.tau)):
        assert np.max(np.abs(a - b)) <= 1e-12
    score = bm.performance_of(model, c)
    assert score.success and score.swingup_time < 3.0
    assert score.score == pytest.approx(bm.performance_of(model, python).score, abs=1e-12)


def _rk4_open_loop(mech: pendulum.Mechanism, applied: object, steps: int, dt: float) -> np.ndarray:
    """NumPy's RK4 of the plant under ``applied(k, x)``, the torque held over each step."""
    p = mech.params(bs.MODEL_1_1)
    x = np.zeros(2 * mech.dof)
    for k in range(steps):
        u = applied(k, x)  # type: ignore[operator]
        k1 = mech._eval("xdot", x, u, p)[0]
        k2 = mech._eval("xdot", x + 0.5 * dt * k1, u, p)[0]
        k3 = mech._eval("xdot", x + 0.5 * dt * k2, u, p)[0]
        k4 = mech._eval("xdot", x + dt * k3, u, p)[0]
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("factor", [0.3, 1.7])
def test_the_motor_response_is_the_makers_first_order_one(factor: float) -> None:
    """u_k = u_(k-1) + r (c_k - u_(k-1)), clipped, u_(-1) = 0: the C driver against NumPy."""
    mech = pendulum.mechanism("acrobot")
    steps, dt = 400, bm.DT
    command = 7.0 * np.sin(9.0 * np.arange(steps + 1) * dt)[:, None]  # beyond the 6 N m limit
    run = mech.simulate(
        torque=command, t_final=steps * dt, dt=dt, plant=bs.MODEL_1_1, torque_factor=MotorResponse(factor)
    )
    last = [0.0]

    def applied(k: int, x: np.ndarray) -> np.ndarray:
        u = float(np.clip(last[0] + factor * (command[k, 0] - last[0]), -6.0, 6.0))
        last[0] = u
        return np.array([u])

    expected = _rk4_open_loop(mech, applied, steps, dt)
    assert np.max(np.abs(np.concatenate([run.q[-1], run.dq[-1]]) - expected)) <= 1e-11
    # the plain factor is still a scale, and different
    scaled = mech.simulate(
        torque=command, t_final=steps * dt, dt=dt, plant=bs.MODEL_1_1, torque_factor=factor
    )
    assert np.max(np.abs(scaled.q[-1] - run.q[-1])) > 1e-6
    assert (
        abs(
            float(run.tau[1, 0])
            - float(np.clip(factor * command[1, 0] + (1 - factor) * run.tau[0, 0], -6, 6))
        )
        <= 1e-15
    )


def test_held_pulses_are_a_torque_held_over_each_step() -> None:
    """A pulse on the pendubot's driven joint, held: the open-loop torque of its values at t_k."""
    mech = pendulum.mechanism("pendubot")
    steps, dt = 500, bm.DT
    pulse = bs.Pulse(0, 0.4, 0.06, 2.5)
    held = mech.simulate(
        torque=np.zeros((steps + 1, 1)),
        t_final=steps * dt,
        dt=dt,
        plant=bs.MODEL_1_1,
        tau_max=100.0,
        pulses=HeldPulses([[pulse.centre, pulse.width, pulse.amplitude, 0]]),
    )
    table = pulse.torque(np.arange(steps + 1) * dt)[:, None]
    direct = mech.simulate(torque=table, t_final=steps * dt, dt=dt, plant=bs.MODEL_1_1, tau_max=100.0)
    assert np.max(np.abs(held.q - direct.q)) <= 1e-12 and np.max(np.abs(held.dq - direct.dq)) <= 1e-12
    # bare pulses act at every RK4 stage time: a (small) difference
    staged = mech.simulate(
        torque=np.zeros((steps + 1, 1)),
        t_final=steps * dt,
        dt=dt,
        plant=bs.MODEL_1_1,
        tau_max=100.0,
        pulses=[[pulse.centre, pulse.width, pulse.amplitude, 0]],
    )
    assert np.max(np.abs(staged.q - direct.q)) > 1e-9


def test_the_delay_is_truncated_to_steps_as_the_makers_do() -> None:
    assert bm.delay_steps(0.0079) == 3  # 3.95 steps: truncated, where the driver's delay rounds
    assert bm.delay_steps(0.004) == 2 and bm.delay_steps(0.0) == 0 and bm.delay_steps(0.04) == 20
    # on the benchmark's 21 delays truncation and rounding agree: every run is a whole number of steps
    delays = np.linspace(0.0, bs.DELAY_MAX, bs.LEVELS)
    assert [bm.delay_steps(d) for d in delays] == list(range(21))


def test_negative_friction_only_through_the_benchmarks_private_rules() -> None:
    mech = pendulum.mechanism("acrobot")
    stiff = {**bs.MODEL_1_1, "cf2": 0.2}  # atan(100 qd): -1835 1/s at rest, beyond RK4 at 2 ms
    law = pendulum.LQRController(K=np.zeros((1, 4)), x_eq=np.zeros(4))
    with pytest.raises(ValueError, match="outside RK4's stability region"):
        mech.simulate(np.zeros(4), control=law, plant=stiff, dt=bm.DT, t_final=0.1, control_period=bm.DT)
    chatter = mech._benchmark_plants(bm.SIGNED).simulate(
        np.array([0.1, 0.0, 0.0, 0.0]), control=law, plant=stiff, dt=bm.DT, t_final=1.0, control_period=bm.DT
    )
    assert np.all(np.isfinite(chatter.dq)) and np.max(np.abs(chatter.dq)) < 10.0
    with pytest.raises(ValueError, match="b1 must be"):
        mech.params({"b1": -0.1})
    relaxed = mech._benchmark_plants(bm.SIGNED)
    assert relaxed.params({"b1": -0.1, "cf2": -0.2})[mech.parameter_names.index("b1")] == -0.1
    with pytest.raises(ValueError, match="m1 must be"):
        relaxed.params({"m1": -1.0})
    assert mech.rules == pendulum.mechanism("acrobot").rules  # the public rules unchanged
    with pytest.raises(ValueError, match="b1 must be"):
        mech.params({"b1": -0.1})


@pytest.fixture(scope="module")
def acrobot_controller() -> SwingUpController:
    return _default("acrobot")


@pytest.mark.parametrize("criterion", bm.CRITERIA)
def test_each_set_in_one_batch_is_its_runs_one_by_one(
    criterion: str, acrobot_controller: SwingUpController
) -> None:
    """Trajectory i of a set's batch is run i built by hand and run alone (its noise keyed by
    trajectory_offset = i)."""
    mech = pendulum.mechanism("acrobot")
    runs = bs.robustness_runs(bm.nominal_plant(mech), seed=3)[criterion]
    picks = sorted({0, len(runs) // 2 + 1, len(runs) - 1})
    result = bm.robustness(mech, acrobot_controller, seed=3, criteria=[criterion])
    law = acrobot_controller.as_state_feedback()
    for i in picks:
        run = runs[i]
        settings: dict[str, object] = {}
        runner = mech._benchmark_plants(bm.SIGNED) if criterion == "model" else mech
        if run.velocity_noise:
            settings["noise_std"] = [0.0, run.velocity_noise]
        if run.torque_noise:
            settings["torque_noise_std"] = run.torque_noise
        if run.torque_response != 1.0:
            settings["torque_factor"] = MotorResponse(run.torque_response)
        if run.delay:
            settings["delay"] = int(run.delay / bm.DT) * bm.DT
        if run.pulses:
            settings["pulses"] = HeldPulses([[p.centre, p.width, p.amplitude, p.joint] for p in run.pulses])
        alone = runner.simulate(
            np.zeros(4),
            control=law,
            plant=dict(run.plant),
            t_final=bm.T_FINAL,
            dt=bm.DT,
            control_period=bm.DT,
            tau_max=6.0,
            seed=3,
            trajectory_offset=i,
            record_every=5000,
            **settings,  # type: ignore[arg-type]
        )
        final = np.concatenate([alone.q[-1], alone.dq[-1]])
        assert np.array_equal(final, result.final_states[criterion][i])
        assert bool(result.successes[criterion][i]) == bs.robust_success(final)
    assert 0.0 <= result.fractions[criterion] <= 1.0 and math.isnan(result.score)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="model must be one of"):
        bm.nominal_plant("arm2")
    with pytest.raises(ValueError, match="criteria must be some of"):
        bm.robustness("acrobot", None, criteria=["wind"])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="controller must be"):
        bm.robustness("acrobot", object())  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- the command


def _fake_robustness(*args: object, **kwargs: object) -> bm.RobustnessResult:
    fractions = {c: 0.5 for c in bm.CRITERIA}
    return bm.RobustnessResult(fractions, 0.5, {}, {}, {}, {}, 0.0)


def test_the_command_writes_the_rigs_files(
    capsys: Captured, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bm, "_robustness", _fake_robustness)  # the sets are tested above
    monkeypatch.setattr(bm, "default_controller", lambda mech: _default(mech.name))  # optimised once
    out = tmp_path / "bench"
    assert main(["benchmark", "--model", "acrobot", "--out", str(out)]) == 0
    assert "acrobot: performance" in capsys.readouterr().out
    data = json.loads((out / "benchmark.json").read_text())
    assert list(data["performance"]) == [
        "success", "swingup_time", "energy", "torque_cost", "torque_smoothness", "velocity_cost", "score"
    ]  # fmt: skip
    assert list(data["robustness"]) == [*bm.CRITERIA, "score"]
    assert bm.CRITERIA == (
        "model", "velocity_noise", "torque_noise", "torque_step_response", "time_delay", "perturbations"
    )  # fmt: skip
    assert data["performance"]["success"] is True and data["model"] == "acrobot"
    assert {"pendulum", "numpy"} <= set(data["versions"]) and data["seed"] == 0
    with open(out / "sim_swingup.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2", "tau_con1", "tau_con2"]
    assert len(rows) == 1 + 5001 and float(rows[-1][0]) == pytest.approx(10.0)
    assert all(float(r[5]) == 0.0 for r in rows[1:])  # the acrobot's shoulder has no motor
    for name in ("timeseries.png", "swingup.gif", "robustness.png"):
        assert (out / name).stat().st_size > 1000
    assert (out / "swingup.gif").stat().st_size < 3_000_000
    # the files are one set: a run without the robustness sets leaves no robustness.png of the last
    assert main(["benchmark", "--model", "acrobot", "--out", str(out), "--no-robustness"]) == 0
    assert json.loads((out / "benchmark.json").read_text())["robustness"] is None
    assert not (out / "robustness.png").exists() and (out / "timeseries.png").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--model", "arm2"], "--model must be one of acrobot, pendubot"),
        (["--model", "acrobot", "--seed", "-1"], "--seed must be an integer >= 0"),
    ],
)
def test_the_commands_user_errors(capsys: Captured, tmp_path: Path, argv: list[str], message: str) -> None:
    code = main(["benchmark", *argv, "--out", str(tmp_path / "x")])
    out, err = capsys.readouterr()
    assert code == 2 and err.startswith("pendulum: error: ") and err.count("\n") == 1 and message in err
    assert out == ""


def test_out_must_be_a_folder(capsys: Captured, tmp_path: Path) -> None:
    file = tmp_path / "taken"
    file.write_text("")
    code = main(["benchmark", "--model", "acrobot", "--out", str(file), "--no-robustness"])
    err = capsys.readouterr().err
    assert code == 2 and "--out must be a directory" in err and err.count("\n") == 1
