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
        args = {"identify": ["f.csv", "--out", "o"], "derive": ["m.py", "--out", "o"]}.get(name, [])
        args += {"export-c": ["dir"], "animate": ["--out", "a.gif"], "phase-portrait": ["--out", "p.png"]}.get(
            name, []
        )
        args += ["--torque-weight", "1"] if name == "tune" else ["--n", "1"] if name == "montecarlo" else []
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
        (["reproduce", "--model", "arm3"], "reproduce: section IV is the paper's pendulum; arm3 has no paper"),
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
