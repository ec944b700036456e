"""``--model`` on every command, refused with the reason where a command is one model's, and one
``simulate --json`` shape for every model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pendulum import cli
from pendulum.cli import main
from pendulum.core.mechanism import mechanisms

Captured = pytest.CaptureFixture[str]


def user_error(capsys: Captured, argv: list[str]) -> str:
    """The one stderr line of a command line refused with exit 2 (nothing on stdout)."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("pendulum: error: ")
    return err


def test_every_command_takes_model() -> None:
    parser = cli.build_parser()
    for command in cli.COMMANDS:
        name = command.__name__.rpartition(".")[2].replace("_", "-")
        args = {
            "identify": ["f.csv", "--out", "o"],
            "excite": ["--out", "e.csv"],
            "derive": ["m.py", "--out", "o"],
            "export-c": ["dir"],
            "animate": ["--out", "a.gif"],
            "phase-portrait": ["--out", "p.png"],
            "tune": ["--torque-weight", "1"],
            "montecarlo": ["--n", "1"],
            "benchmark": ["--out", "o"],
        }.get(name, [])
        assert parser.parse_args([name, *args, "--model", "pendulum"]).model in ("pendulum", ["pendulum"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["phase-portrait", "--model", "arm2", "--out", "x.png"],
            "phase-portrait: the phase portrait is of one-coordinate models; arm2 has 2\n",
        ),
        (
            ["robustness", "--model", "double_pendulum", "--n", "2", "2"],
            "robustness: the map is of the pendulum's parameter ratios (m, L, g, b)",
        ),
        (["reproduce", "--model", "arm3"], "reproduce: section IV is the paper's pendulum; arm3 has"),
    ],
)
def test_a_model_a_command_does_not_apply_to_is_refused_with_the_reason(
    capsys: Captured, tmp_path: Path, argv: list[str], message: str
) -> None:
    assert message in user_error(capsys, argv)
    assert list(tmp_path.iterdir()) == []


def test_phase_portrait_of_the_pendulum_by_name(capsys: Captured, tmp_path: Path) -> None:
    target = tmp_path / "fig2.svg"
    assert main(["phase-portrait", "--model", "pendulum", "--out", str(target)]) == 0
    assert capsys.readouterr().out == f"wrote {target}\n" and target.stat().st_size > 0


def test_an_unknown_model_is_one_line_listing_the_known_ones(capsys: Captured) -> None:
    err = user_error(capsys, ["simulate", "--model", "nope"])
    assert "invalid choice: 'nope'" in err
    assert all(f"'{name}'" in err for name in mechanisms())


def test_a_keyerror_for_an_unknown_name_is_one_line_and_exit_2(
    capsys: Captured, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The library raises KeyError for an unknown name (its message listing the known ones): the CLI
    prints that message, not the quoted repr str(KeyError) gives, and exits 2."""

    def unknown(*args: object, **kwargs: object) -> None:
        raise KeyError("unknown model 'nope'; known: arm2, pendulum")

    monkeypatch.setattr(cli.identify, "identify", unknown)
    csv = tmp_path / "run.csv"
    csv.write_text("t\n0\n", encoding="utf-8")
    err = user_error(capsys, ["identify", str(csv), "--model", "nope", "--out", str(tmp_path / "o")])
    assert err == "pendulum: error: unknown model 'nope'; known: arm2, pendulum\n"


COMMON_KEYS = {"model", "plant", "controller_model", "gains", "metrics", "settings", "trajectory"}


@pytest.mark.parametrize("model", ["pendulum", "arm2", "double_pendulum"])
def test_simulate_json_has_one_shape_for_every_model(capsys: Captured, model: str) -> None:
    argv = ["simulate", "--model", model, "--t-final", "0.2", "--dt", "0.01", "--record-every", "2"]
    assert main([*argv, "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= COMMON_KEYS
    m = cli.simulate.mechanism(model)
    n = m.dof
    trajectory = data["trajectory"]
    # the model's own names: the pendulum's theta, dtheta, tau; arm2's q1, q2, dq1, dq2, tau1, tau2
    assert list(trajectory) == cli.simulate.trajectory_names(m)
    assert list(trajectory)[1 : 1 + 2 * n] == list(m.state_names)
    assert {len(column) for column in trajectory.values()} == {11}  # 0 .. 0.2 s, every 2nd of 20 steps
    assert trajectory["t"][-1] == pytest.approx(0.2)
    assert set(data["metrics"]) == {
        "rms_error",
        "max_abs_error_after",
        "max_abs_torque",
        "metric_after",
        "final_state",
        "final_error",
    }
    assert len(data["metrics"]["final_state"]) == 2 * n and len(data["metrics"]["final_error"]) == n
    last = [trajectory[name][-1] for name in m.state_names]
    assert data["metrics"]["final_state"] == last
    assert data["settings"]["x0"] == [0.0] * (2 * n)
    assert data["settings"]["record_every"] == 2 and data["settings"]["dt"] == 0.01
    assert data["settings"]["reference"]["amplitude"] == 0.1
    assert [len(row) for row in data["gains"]["K"]] == [2] * n
    assert len(data["gains"]["closed_loop_eigenvalues"]) == n
    assert set(data["plant"]) == set(m.parameter_names) == set(data["controller_model"])


def test_the_pendulum_json_keeps_its_theta_keys(capsys: Captured) -> None:
    assert main(["simulate", "--t-final", "0.1", "--dt", "0.01", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["theta"] == data["trajectory"]["theta"] and data["t"] == data["trajectory"]["t"]
    assert data["K"] == data["gains"]["K"][0]
    assert data["closed_loop_eigenvalues"] == data["gains"]["closed_loop_eigenvalues"][0]
    assert data["final_error"] == data["metrics"]["final_error"][0]
    assert data["rms_error"] == data["metrics"]["rms_error"]


def test_every_key_another_model_writes_the_pendulum_writes_too(capsys: Captured) -> None:
    keys = {}
    for model in ("pendulum", "arm2"):
        argv = ["simulate", "--model", model, "--t-final", "0.1", "--dt", "0.01", "--tau-max", "5"]
        assert main([*argv, "--json", "-"]) == 0
        keys[model] = json.loads(capsys.readouterr().out)
    # before, the pendulum had no final_state, tau_max, noise_std or seed at the top
    assert set(keys["arm2"]) <= set(keys["pendulum"])
    assert keys["pendulum"]["final_state"] == keys["pendulum"]["metrics"]["final_state"]
    assert keys["pendulum"]["tau_max"] == keys["arm2"]["tau_max"] == 5.0


@pytest.mark.parametrize("model", ["pendulum", "arm2", "double_pendulum"])
def test_analyze_json_has_one_shape_for_every_model(capsys: Captured, model: str) -> None:
    assert main(["analyze", "--model", model, "--Q1", "20", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    n = cli.simulate.mechanism(model).dof
    assert {"model", "params", "equilibria", "gains", "closed_loop"} <= set(data) and data["model"] == model
    for entry in data["equilibria"]:
        assert {"q", "eigenvalues", "class"} <= set(entry) and len(entry["q"]) == n
    assert [len(row) for row in data["gains"]["K"]] == [2] * n
    assert len(data["gains"]["closed_loop_eigenvalues"]) == n
