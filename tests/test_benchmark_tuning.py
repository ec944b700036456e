"""Tuning the swing-up controller for the rig's benchmark: the search keeps or beats its start, is
fixed by its seed, stops at Ctrl-C with the best so far; the saved tuning round-trips bit for bit
and rebuilds its controller; bad files and arguments are refused; the command's --tune and --tuned.

Cheap by construction: a coarse trajectory (50 intervals, 2 RK4 sub-steps), two controller knobs,
one or two robustness sets, a budget of a few evaluations."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.studies import benchmark as bm
from pendulum.studies import benchmark_tuning as bt

COARSE = {"intervals": 50, "substeps": 2}
SPACE = {"R": (30.0, 300.0), "rho": (0.2, 5.0)}
CRITERIA = ("torque_step_response", "time_delay")
SETTINGS: dict[str, Any] = {"space": SPACE, "trajectory": COARSE, "criteria": CRITERIA, "budget": 5}


@functools.cache
def _tuning(seed: int = 0) -> bt.BenchmarkTuning:
    return bt.tune_benchmark("acrobot", seed=seed, **SETTINGS)


def test_the_tuner_keeps_or_beats_its_start() -> None:
    tuning = _tuning()
    first = tuning.history[0]
    assert first["stage"] == "start" and first["knobs"] == {
        "R": math.sqrt(30 * 300),
        "rho": math.sqrt(0.2 * 5),
    }
    assert tuning.start_scores["tuning"] == first["scores"]
    assert tuning.scores["tuning"].objective >= first["scores"].objective
    assert tuning.scores["tuning"].objective == max(h["scores"].objective for h in tuning.history)
    assert len(tuning.history) == 5 and not tuning.interrupted
    # the held-out seed: the choice and the start scored on the sets' other draws
    assert tuning.held_out_seed == 1 and tuning.scores["held_out"].seed == 1
    assert set(tuning.scores["held_out"].fractions) == set(CRITERIA)
    assert tuning.start_scores["held_out"].seed == 1
    assert len(repr(tuning)) <= 200 and repr(tuning).startswith("BenchmarkTuning('acrobot'")


def test_the_objective_is_the_robustness_above_the_performance_floor() -> None:
    tuning = _tuning()
    for h in tuning.history:
        s = h["scores"]
        fractions = [s.fractions[c] for c in CRITERIA]
        assert s.robustness == np.mean(fractions)
        if s.success and s.performance >= bt.LEADERBOARD_PERFORMANCE["acrobot"]:
            assert s.objective == s.robustness
        else:
            assert s.objective < s.robustness - 1


def test_the_tuning_is_fixed_by_its_seed() -> None:
    again = bt.tune_benchmark("acrobot", seed=0, **SETTINGS)
    assert [h["knobs"] for h in again.history] == [h["knobs"] for h in _tuning().history]
    assert again.scores == _tuning().scores
    other = bt.tune_benchmark("acrobot", seed=7, **{**SETTINGS, "budget": 2})
    assert other.history[1]["knobs"] != _tuning().history[1]["knobs"]  # another Latin hypercube
    assert other.held_out_seed == 8


def test_save_and_load_round_trip_bit_for_bit(tmp_path: Path) -> None:
    tuning = _tuning()
    path = tuning.save(tmp_path / "tuning.json")
    loaded = bt.load_benchmark_tuning(path)
    assert loaded == tuning  # every field, floats bit for bit (no NaN in this one)
    assert json.dumps(loaded.as_dict()) == json.dumps(tuning.as_dict())
    data = json.loads(path.read_text())
    assert data["format"] == bt.FORMAT and data["version"] == bt.VERSION and data["model"] == "acrobot"


def test_the_controller_is_rebuilt_from_the_file(tmp_path: Path) -> None:
    tuning = bt.load_benchmark_tuning(_tuning().save(tmp_path / "t.json"))
    controller = tuning.controller()
    assert controller.rho == tuning.knobs["rho"]
    score = bm.performance_of("acrobot", bm.nominal_run("acrobot", controller))
    assert score.score == tuning.scores["tuning"].performance  # the same trajectory, the same gains
    result = bm.robustness("acrobot", controller, seed=tuning.held_out_seed, criteria=CRITERIA)
    assert result.fractions == tuning.scores["held_out"].fractions


def _edited(tmp_path: Path, edit: Any) -> Path:
    data = _tuning().as_dict()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="other"), "its format must be"),
        (lambda d: d.update(version=99), "version 99"),
        (lambda d: d.update(model="arm2"), "model must be one of"),
        (lambda d: d["knobs"].update(wind=1.0), "knobs must set exactly the knobs of space"),
        (lambda d: d["space"].update(wind=d["space"]["R"]), "unknown knob 'wind'"),
        (lambda d: d["knobs"].update(R=1e4), "knobs.R = 10000.0 is outside its bounds"),
        (lambda d: d["knobs"].update(rho="big"), "knobs.rho must be a number"),
        (lambda d: d["space"]["R"].update(low=-1.0), "space.R"),
        (lambda d: d["trajectory"].pop("intervals"), "trajectory must hold every setting"),
        (
            lambda d: d["scores"]["tuning"].update(performance=[1]),
            "scores.tuning.performance must be a number",
        ),
        (lambda d: d.pop("history"), "it has no 'history'"),
        (lambda d: d.update(params={"Ir": 1.0}), "params must be the benchmark's model 1.1"),
        (lambda d: d.update(fixed={"wind": 1.0}), "fixed: 'wind' is not a keyword of swingup_controller"),
        (lambda d: d.update(fixed={"rho": 1.0}), "fixed: 'rho' is a knob of the space too"),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, edit: Any, message: str) -> None:
    with pytest.raises(ValueError, match="is not a benchmark tuning") as error:
        bt.load_benchmark_tuning(_edited(tmp_path, edit))
    assert message in str(error.value)


def test_not_json_and_missing_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    path.write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        bt.load_benchmark_tuning(path)
    with pytest.raises(ValueError, match="cannot read the benchmark tuning"):
        bt.load_benchmark_tuning(tmp_path / "none.json")


def test_ctrl_c_returns_the_best_so_far(monkeypatch: pytest.MonkeyPatch) -> None:
    """KeyboardInterrupt in the third evaluation: the two before it, the best of them, no held-out."""
    calls = []
    real = bm.robustness

    def robustness(*args: Any, **kwargs: Any) -> bm.RobustnessResult:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(bm, "robustness", robustness)
    tuning = bt.tune_benchmark("acrobot", **SETTINGS)
    assert tuning.interrupted and len(tuning.history) == 2 and "held_out" not in tuning.scores
    assert tuning.scores["tuning"].objective == max(h["scores"].objective for h in tuning.history)
    # what the history holds is what an uninterrupted tuning evaluated first
    assert [h["knobs"] for h in tuning.history] == [h["knobs"] for h in _tuning().history[:2]]


def test_ctrl_c_before_any_score_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    def robustness(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(bm, "robustness", robustness)
    with pytest.raises(KeyboardInterrupt):
        bt.tune_benchmark("acrobot", **SETTINGS)


def test_a_point_without_a_controller_is_the_worst_and_the_search_goes_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = bt.build_controller

    def build(model: str, knobs: Any, *args: Any) -> Any:
        if knobs["R"] > 100:
            raise ValueError("no Riccati solution")
        return real(model, knobs, *args)

    monkeypatch.setattr(bt, "build_controller", build)
    tuning = bt.tune_benchmark("acrobot", **{**SETTINGS, "budget": 3, "start": {"R": 90.0}})
    failed = [h for h in tuning.history if h["error"] is not None]
    assert failed and all(h["scores"].objective == -math.inf for h in failed)
    assert "ValueError: no Riccati solution" in failed[0]["error"]
    assert tuning.knobs["R"] <= 100


def test_the_knobs_set_the_controllers_arguments() -> None:
    trajectory, kwargs = bt.controller_arguments(
        {
            "Q_angles": 5.0,
            "Q_velocities": 0.5,
            "R": 50.0,
            "Q_eq_scale": 2.0,
            "R_eq_scale": 3.0,
            "rho": 2.0,
            "rho_exit_ratio": 4.0,
            "trajectory.velocity": 1.0,
            "trajectory.duration": 2.0,
        }
    )
    assert trajectory == {"velocity": 1.0, "duration": 2.0}
    assert kwargs == {
        "Q": (5.0, 5.0, 0.5, 0.5), "R": 50.0, "Q_eq": (10.0, 10.0, 1.0, 1.0), "R_eq": 150.0, "rho": 2.0,
        "rho_exit": 8.0,
    }  # fmt: skip
    assert bt.controller_arguments({"rho_exit_ratio": bt.NEVER_EXIT})[1]["rho_exit"] == math.inf


def test_fixed_keywords_are_held_stored_and_rebuilt(tmp_path: Path) -> None:
    """A keyword held fixed (here the TVLQR tables' spacing) in every evaluation and in the rebuild."""
    tuning = bt.tune_benchmark("acrobot", fixed={"table_dt": 0.1}, **{**SETTINGS, "budget": 1})
    assert tuning.fixed == {"table_dt": 0.1}
    loaded = bt.load_benchmark_tuning(tuning.save(tmp_path / "t.json"))
    assert loaded.fixed == {"table_dt": 0.1}
    controller = loaded.controller()
    assert len(controller.t) == 26  # 2.5 s by 0.1 s, not the coarse trajectory's 51 nodes
    score = bm.performance_of("acrobot", bm.nominal_run("acrobot", controller))
    assert score.score == tuning.scores["tuning"].performance


def test_fixed_keywords_are_checked() -> None:
    _, kwargs = bt.controller_arguments({"rho_exit_ratio": 4.0, "R_eq_scale": 2.0}, {"rho": 2.0, "R": 30.0})
    assert kwargs["rho_exit"] == 8.0 and kwargs["R_eq"] == 60.0  # scaled by the fixed rho and R
    with pytest.raises(ValueError, match="fixed: 'wind' is not a keyword of swingup_controller"):
        bt.check_fixed({"wind": 1})
    with pytest.raises(ValueError, match="fixed: 'params' is not a keyword"):
        bt.check_fixed({"params": None})  # the tuning fixes the benchmark's model 1.1 itself
    with pytest.raises(ValueError, match="fixed: 'R' is a knob of the space too"):
        bt.check_fixed({"R": 1.0}, ["R"])
    with pytest.raises(ValueError, match="must be a number, a string, a boolean or None"):
        bt.check_fixed({"rho": [1.0]})
    with pytest.raises(ValueError, match="fixed: 'rho' is a knob of the space too"):
        bt.tune_benchmark("acrobot", fixed={"rho": 1.0}, **SETTINGS)


def test_a_new_keyword_of_the_controller_is_a_knob(monkeypatch: pytest.MonkeyPatch) -> None:
    """The knobs are data: a keyword swingup_controller gains (a recovery mode's) is tunable as is."""

    def swingup_controller(
        model: Any, *, trajectory: Any = None, rho: float = 1.0, recovery_gain: float = 1.0
    ) -> None:
        return None

    monkeypatch.setattr(bt, "swingup_controller", swingup_controller)
    assert bt.check_knob_name("recovery_gain") == "recovery_gain"
    assert bt.check_fixed({"recovery_gain": 0.5}) == {"recovery_gain": 0.5}
    assert bt.controller_arguments({"recovery_gain": 2.5})[1]["recovery_gain"] == 2.5
    with pytest.raises(ValueError, match="unknown knob 'R'"):
        bt.check_knob_name("R")  # not a keyword of this controller


def test_the_default_space_starts_at_the_default_controller() -> None:
    space = bt.default_space("pendubot")
    start = {k: v.initial for k, v in space.items()}
    trajectory, kwargs = bt.controller_arguments(start)
    assert trajectory == {"duration": 2.0, "velocity": 0.3, "smoothness": 10.0}
    assert kwargs["Q"] == pendulum.studies.swing_up.DEFAULT_Q and kwargs["R"] == 100.0
    assert kwargs["Q_eq"] == kwargs["Q"] and kwargs["R_eq"] == kwargs["R"]
    # the default controller recovers: the start is its recovery, gains and exit level
    recovery = pendulum.studies.swing_up.RECOVERY_DEFAULTS["pendubot"]
    assert kwargs["rho"] == 1.0 and kwargs["rho_exit"] == pytest.approx(recovery["rho_exit"], rel=1e-12)
    for name in ("energy_kp", "energy_kd", "energy_ke", "energy_pump_limit"):
        assert kwargs[name] == pytest.approx(recovery[name], rel=1e-12)
    for knob in space.values():
        assert knob.value(knob.unit(knob.initial)) == pytest.approx(knob.initial, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"objective": "speed"}, "objective must be"),
        ({"objective": 1.5}, "objective must be"),
        ({"budget": 0}, "budget must be an integer >= 1"),
        ({"held_out_seed": 0}, "held_out_seed must differ from seed"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"criteria": ("wind",)}, "criteria must be some of"),
        ({"space": {"wind": (1, 2)}}, "unknown knob 'wind'"),
        ({"space": {"R": (3, 1)}}, "space['R']: a knob's bounds"),
        ({"space": {"R": (-1, 1)}}, "a log knob's bounds must be > 0"),
        ({"start": {"R": 1e6}}, "start['R']: a knob's start must be within"),
        ({"start": {"rho_exit_ratio": 2.0}}, "start: 'rho_exit_ratio' is not a knob"),
        ({"trajectory": {"steps": 3}}, "trajectory: unknown setting 'steps'"),
    ],
)
def test_bad_arguments(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError) as error:
        bt.tune_benchmark("acrobot", **{**SETTINGS, **kwargs})
    assert message in str(error.value)


def test_mix_and_performance_objectives() -> None:
    tuning = bt.tune_benchmark("acrobot", objective=0.25, **{**SETTINGS, "budget": 1})
    s = tuning.scores["tuning"]
    assert tuning.objective == "mix" and tuning.weight == 0.25
    assert s.objective == 0.25 * s.performance + 0.75 * s.robustness
    tuning = bt.tune_benchmark("acrobot", objective="performance", **{**SETTINGS, "budget": 1})
    assert tuning.scores["tuning"].objective == tuning.scores["tuning"].performance


# ----------------------------------------------------------------------------- the command


def _fake_robustness(*args: object, **kwargs: object) -> bm.RobustnessResult:
    return bm.RobustnessResult({c: 0.5 for c in bm.CRITERIA}, 0.5, {}, {}, {}, {}, 0.0)


def _no_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """The figures and the animation are tested with the benchmark: here only what they get."""
    from pendulum.paper import benchmark_figures

    def figure(*args: Any) -> Path:
        Path(args[-1]).write_text("figure")
        return Path(args[-1])

    for name in ("swingup_figure", "robustness_figure", "swingup_animation"):
        monkeypatch.setattr(benchmark_figures, name, figure)


def test_the_command_tunes_and_benchmarks_a_saved_tuning(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, Any] = {}
    _no_figures(monkeypatch)
    tuning = _tuning()  # before the tuner is faked

    def tune(model: str, **kwargs: Any) -> bt.BenchmarkTuning:
        seen.update(kwargs, model=model)
        return tuning

    monkeypatch.setattr(bt, "tune_benchmark", tune)  # the tuner is tested above
    monkeypatch.setattr(bm, "_robustness", _fake_robustness)
    out = tmp_path / "tuned"
    argv = ["benchmark", "--model", "acrobot", "--tune", "--budget", "7", "--objective", "0.5"]
    assert main([*argv, "--out", str(out)]) == 0
    assert seen["budget"] == 7 and seen["objective"] == 0.5 and seen["seed"] == 0
    assert "[tuned: robustness, 5 evaluations]" in capsys.readouterr().out
    assert bt.load_benchmark_tuning(out / "tuning.json") == _tuning()
    data = json.loads((out / "benchmark.json").read_text())
    assert data["settings"]["tuning"]["knobs"] == _tuning().knobs
    assert data["performance"]["score"] == _tuning().scores["tuning"].performance
    again = tmp_path / "again"
    argv = ["benchmark", "--model", "acrobot", "--tuned", str(out / "tuning.json"), "--no-robustness"]
    assert main([*argv, "--out", str(again)]) == 0
    data = json.loads((again / "benchmark.json").read_text())
    assert data["performance"]["score"] == _tuning().scores["tuning"].performance


def test_the_command_writes_the_best_so_far_on_ctrl_c(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dataclasses import replace

    stopped = replace(_tuning(), interrupted=True)
    monkeypatch.setattr(bt, "tune_benchmark", lambda model, **kwargs: stopped)
    out = tmp_path / "t"
    assert main(["benchmark", "--model", "acrobot", "--tune", "--out", str(out)]) == 130
    assert bt.load_benchmark_tuning(out / "tuning.json").interrupted
    assert not (out / "benchmark.json").exists()
    assert "wrote the best so far" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--tune", "--tuned", "x.json"], "--tune and --tuned exclude each other"),
        (["--budget", "3"], "--budget, --objective and --performance-floor need --tune"),
        (["--tune", "--objective", "fast"], "--objective must be robustness, performance or a weight"),
        (["--tune", "--budget", "0"], "--budget must be an integer >= 1"),
        (["--tuned", "missing.json"], "cannot read the benchmark tuning"),
    ],
)
def test_the_commands_user_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    code = main(["benchmark", "--model", "acrobot", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("pendulum: error: ") and err.count("\n") == 1 and message in err


def test_a_tuning_of_the_other_rig_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _tuning().save(tmp_path / "acrobot.json")
    code = main(["benchmark", "--model", "pendubot", "--tuned", str(path), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and "is a tuning of acrobot, not of pendubot" in err and err.count("\n") == 1


def test_the_controller_samples_keep_the_starts_trajectory(monkeypatch: pytest.MonkeyPatch) -> None:
    """The start's units map back to its exact values (0.3 by its logarithm is 0.30000000000000004):
    one trajectory optimisation for the start and the controller knobs' samples, not two."""
    optimised = []
    real = bt._optimised

    def counting(model: str, settings: Any) -> Any:
        optimised.append(dict(settings))
        return real(model, settings)

    monkeypatch.setattr(bt, "_optimised", counting)
    velocity = bt.Knob(0.03, 3.0, start=0.3)
    assert velocity.value(velocity.unit(0.3)) != 0.3
    space = {**SPACE, "trajectory.velocity": velocity}
    tuning = bt.tune_benchmark("acrobot", **{**SETTINGS, "space": space, "budget": 4})
    assert [h["stage"] for h in tuning.history] == [
        "start",
        "controller sample",
        "pattern 0.25",
        "pattern 0.25",
    ]
    assert all(h["knobs"]["trajectory.velocity"] == 0.3 for h in tuning.history[:3])
    assert len(optimised) == 1 + (tuning.history[3]["knobs"]["trajectory.velocity"] != 0.3)
