"""The ``pendulum`` command: exit codes, output and one-line errors, in process and once as installed."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from images import png_size
from pendulum import cli
from pendulum.cli import main

Captured = pytest.CaptureFixture[str]


def run(capsys: Captured, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_user_error(capsys: Captured, argv: list[str], message: str) -> str:
    """Exit 2 with exactly one stderr line 'pendulum: error: ...' containing ``message``."""
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("pendulum: error: ") and err.endswith("\n") and err.count("\n") == 1, err
    assert message in err
    assert "Traceback" not in err and out == ""
    return err


# ----------------------------------------------------------------------------- help and usage


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        ([], ["reproduce", "simulate", "analyze", "phase-portrait", "tune", "robustness", "montecarlo"]),
        (["reproduce"], ["--out DIR", "--x0 THETA DTHETA", "--t-final", "--dt"]),
        (["simulate"], ["--ctrl-m", "--K K1 K2", "--Q1", "ANGULAR frequency [rad/s], not Hz", "--plot FILE"]),
        (["analyze"], ["--k-min", "--k-max", "--Q1", "--json"]),
        (["phase-portrait"], ["--out FILE", "--theta-range"]),
    ],
)
def test_help(capsys: Captured, argv: list[str], expected: list[str]) -> None:
    code, out, err = run(capsys, *argv, "--help")
    assert code == 0 and err == ""
    for text in expected:
        assert text in out


def test_no_command_is_a_usage_error(capsys: Captured) -> None:
    err = assert_user_error(capsys, [], "the following arguments are required: COMMAND")
    assert err.endswith("(see 'pendulum --help')\n")


def test_unknown_command(capsys: Captured) -> None:
    assert_user_error(capsys, ["fly"], "invalid choice: 'fly'")


def test_the_docstrings_name_every_command() -> None:
    parser = cli.build_parser()
    (commands,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert len(commands.choices) == 13
    for name in commands.choices:
        assert f"``{name}``" in (cli.__doc__ or "") and f"``{name}``" in (cli.build_parser.__doc__ or "")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        # --m is no option of montecarlo: it used to be read as --model
        (["montecarlo", "--n", "10", "--m", "0.2"], "unrecognized arguments: --m 0.2"),
        (["simulate", "--t-fin", "2"], "unrecognized arguments: --t-fin 2"),
        (["robustness", "--tol", "0.2"], "unrecognized arguments: --tol 0.2"),
    ],
)
def test_options_are_not_abbreviated(capsys: Captured, argv: list[str], message: str) -> None:
    assert_user_error(capsys, argv, message)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--model", "arm2", "--param", "m1=0.2", "--param", "m1=0.3"],
        ["simulate", "--model", "arm2", "--ctrl-param", "m1=0.2", "--ctrl-param", "m1=0.2"],
        ["analyze", "--model", "arm2", "--param", "m1=0.2", "--param", "m1=0.3"],
        ["tune", "--torque-weight", "1", "--plant", "m=0.1,m=0.2"],
        ["montecarlo", "--n", "2", "--param", "m=uniform:1:2", "--param", "m=normal:1:0"],
    ],
)
def test_a_name_given_twice_is_refused(capsys: Captured, argv: list[str]) -> None:
    """Every NAME=VALUE option: the last of two values would silently win."""
    assert_user_error(capsys, argv, "m1 is given twice" if "arm2" in argv else "m is given twice")


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate"],
        ["simulate", "--model", "arm2"],
        ["analyze"],
        ["analyze", "--model", "arm2"],
        ["robustness"],
        ["montecarlo", "--n", "2"],
    ],
)
def test_k_with_a_weight_is_refused_by_every_command(capsys: Captured, argv: list[str]) -> None:
    assert_user_error(
        capsys, [*argv, "--K", "1", "2", "--Q2", "3"], "argument --K: not allowed with --Q1/--Q2/--R"
    )


def test_importing_the_cli_does_not_load_matplotlib() -> None:
    """matplotlib loads in main (in its try) when a figure is drawn, so that a Ctrl-C while it
    loads is 'interrupted', exit 130, not a traceback: an import of matplotlib interrupted here."""
    code = (
        "import sys\n"
        "class Interrupt:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'matplotlib':\n"
        "            raise KeyboardInterrupt\n"
        "sys.meta_path.insert(0, Interrupt())\n"
        "from pendulum.cli import main\n"
        "assert 'matplotlib' not in sys.modules\n"
        "sys.exit(main(['phase-portrait', '--out', 'never.png']))\n"
    )
    run_ = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (run_.returncode, run_.stdout, run_.stderr) == (130, "", "pendulum: interrupted\n")


# ----------------------------------------------------------------------------- simulate


def test_simulate_default_prints_the_summary(capsys: Captured) -> None:
    code, out, err = run(capsys, "simulate")
    assert code == 0 and err == ""
    assert out.count("\n") == 1
    for text in (
        "Q1=20, Q2=20, R=1: K = [4.4721, 5.3800]",
        "-1.0275, -4.3525 (real distinct)",
        "rms error 0.02635 rad",
        "max |e| after 5 s 0.0007688 rad",
        "max |tau| 0.01675 N*m",
    ):
        assert text in out


def test_simulate_json_file(capsys: Captured, tmp_path: Path) -> None:
    target = tmp_path / "run.json"
    code, out, _ = run(capsys, "simulate", "--Q1", "5", "--Q2", "5", "--R", "10", "--json", str(target))
    assert code == 0 and f"wrote {target}" in out and "K = [0.7071, 1.3836]" in out
    data = json.loads(target.read_text(encoding="utf-8"))
    assert data["K"] == pytest.approx([math.sqrt(0.5), math.sqrt(2 * math.sqrt(0.5) + 0.5)], rel=1e-14)
    assert data["weights"] == {"Q1": 5, "Q2": 5, "R": 10}
    assert data["eigen_class"] == "complex"
    assert data["overshoot"] == pytest.approx(1.061, abs=5e-4)
    assert len(data["t"]) == len(data["theta"]) == 10001 and data["t"][-1] == pytest.approx(10.0)


def test_simulate_csv_to_stdout_has_no_summary(capsys: Captured) -> None:
    code, out, err = run(capsys, "simulate", "--K", "2", "3", "--t-final", "1", "--dt", "0.01", "--csv", "-")
    assert code == 0 and err == ""
    rows = list(csv.reader(io.StringIO(out)))
    header = ["t", "theta", "dtheta", "tau", "theta_d", "dtheta_d", "ddtheta_d", "error", "error_rate"]
    assert rows[0] == header
    assert len(rows) == 1 + 101
    assert float(rows[-1][0]) == pytest.approx(1.0) and float(rows[1][4]) == pytest.approx(0.1)


def test_simulate_json_to_stdout_with_a_custom_reference(capsys: Captured) -> None:
    code, out, _ = run(
        capsys,
        "simulate",
        "--t-final",
        "2",
        "--dt",
        "0.01",
        "--ref-amplitude",
        "0.2",
        "--ref-frequency",
        "3",
        "--ref-phase",
        "0.5",
        "--ref-offset",
        "0.05",
        "--json",
        "-",
    )
    assert code == 0
    data = json.loads(out)  # nothing but the JSON on stdout
    t = data["t"][37]
    assert data["theta_d"][37] == pytest.approx(0.05 + 0.2 * math.cos(3 * t + 0.5), rel=1e-12)
    assert data["dtheta_d"][37] == pytest.approx(-0.6 * math.sin(3 * t + 0.5), rel=1e-12)
    assert data["metric_after"] == 2.0  # min(5 s, t_final)


def test_simulate_plant_mismatch_and_plot(capsys: Captured, tmp_path: Path) -> None:
    plot = tmp_path / "run.png"
    code, out, _ = run(
        capsys, "simulate", "--ctrl-m", "0.11", "--control-period", "0.01", "--plot", str(plot)
    )
    assert code == 0 and f"wrote {plot}" in out
    assert png_size(plot)[0] > 1000
    # a 10 % heavier model over-compensates gravity: tracking is worse than with the exact model
    code, exact, _ = run(capsys, "simulate", "--control-period", "0.01")
    rms = [float(text.split("rms error ")[1].split()[0]) for text in (out, exact)]
    assert rms[0] > rms[1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--R", "0"], "pendulum: error: R must be > 0, got 0.0\n"),
        (["--Q1", "-1"], "Q1 must be > 0, got -1.0"),
        (["--K", "1", "-2"], "K1 and K2 must be > 0"),
        (["--m", "0"], "plant: m must be > 0, got 0.0"),
        (["--ctrl-b", "-1"], "controller model: b must be >= 0, got -1.0"),
        (["--dt", "nan"], "dt must be finite"),
        (["--dt", "0.003"], "t_final must be a whole multiple of dt"),
        (["--ref-amplitude", "inf"], "amplitude must be finite"),
        (["--x0", "0", "inf"], "x0 must be finite"),
        (["--plot", "run.jpg"], "unknown figure extension '.jpg'"),
        (["--csv", "/nonexistent-dir/run.csv"], "cannot write '/nonexistent-dir/run.csv': No such file"),
        (["--ctrl-b", "100"], "is too large for RK4 on the closed loop"),
        (["--metric-after", "11"], "metric_after must be in [0, t_final]"),
    ],
)
def test_simulate_bad_input(capsys: Captured, argv: list[str], message: str) -> None:
    err = assert_user_error(capsys, ["simulate", *argv], message.removeprefix("pendulum: error: ").strip())
    if message.startswith("pendulum: error: "):
        assert err == message


def test_simulate_bad_plot_extension_is_refused_before_writing(capsys: Captured, tmp_path: Path) -> None:
    csv_path = tmp_path / "run.csv"
    assert_user_error(capsys, ["simulate", "--csv", str(csv_path), "--plot", "run.pdf"], "'.pdf'")
    assert not csv_path.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--K", "1", "2", "--Q1", "3"], "argument --K: not allowed with --Q1/--Q2/--R"),
        (["--csv", "-", "--json", "-"], "argument --json: only one of --csv and --json can be '-' (stdout)"),
        (["--m", "abc"], "argument --m: invalid float value: 'abc'"),
    ],
)
def test_simulate_usage_errors(capsys: Captured, argv: list[str], message: str) -> None:
    """One line, as the README promises, not argparse's usage block; the hint names the subcommand."""
    err = assert_user_error(capsys, ["simulate", *argv], message)
    assert err == f"pendulum: error: {message} (see 'pendulum simulate --help')\n"


# ----------------------------------------------------------------------------- issue 7: negative numbers


def test_negative_numbers_are_values(capsys: Captured) -> None:
    """argparse read '-1e-3' as an option ('expected 2 arguments'): exponents, '-.5' and '-inf' too."""
    code, out, _ = run(
        capsys,
        "simulate",
        "--x0",
        "-1e-3",
        "-.5",
        "--ref-offset",
        "-2E-2",
        "--t-final",
        "0.1",
        "--dt",
        "0.01",
        "--json",
        "-",
    )
    assert code == 0
    data = json.loads(out)
    assert data["info"]["x0"] == [-1e-3, -0.5] and data["theta_d"][0] == pytest.approx(0.1 - 2e-2, rel=1e-15)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--b", "-1e-3"], "pendulum: error: plant: b must be >= 0, got -0.001\n"),
        (
            ["simulate", "--ctrl-L", "-1.5e+2"],
            "pendulum: error: controller model: L must be > 0, got -150.0\n",
        ),
        (
            ["simulate", "--K", "-1", "2"],
            "pendulum: error: K: K1 and K2 must be > 0 (eq. (19): otherwise not asymptotically stable)\n",
        ),
        (["simulate", "--x0", "-inf", "0"], "pendulum: error: x0 must be finite, got non-finite entries\n"),
        (
            ["simulate", "--x0", "-1e-3"],
            "pendulum: error: --x0 takes 2 values (q and dq/dt of each joint), got 1\n",
        ),
        # '=' attaches one value: argparse cannot take two that way
        (
            ["simulate", "--x0=-1e-3", "0"],
            "pendulum: error: unrecognized arguments: 0 (see 'pendulum --help')\n",
        ),
        (
            ["simulate", "--x0", "-1e-3", "-x"],
            "pendulum: error: unrecognized arguments: -x (see 'pendulum --help')\n",
        ),
    ],
)
def test_negative_numbers_meet_the_rule(capsys: Captured, argv: list[str], message: str) -> None:
    assert assert_user_error(capsys, argv, message.removeprefix("pendulum: error: ").strip()) == message


def test_negative_ranges_of_the_phase_portrait(capsys: Captured, tmp_path: Path) -> None:
    target = tmp_path / "fig2.svg"
    code, out, _ = run(
        capsys,
        "phase-portrait",
        "--out",
        str(target),
        "--theta-range",
        "-3",
        "3e0",
        "--dtheta-range",
        "-2e1",
        "20",
    )
    assert code == 0 and out == f"wrote {target}\n"
    assert_user_error(
        capsys,
        ["phase-portrait", "--out", str(target), "--dtheta-range", "-1e-3", "-2e-3"],
        "dtheta_range must be (low, high) with low < high, got (-0.001, -0.002)",
    )


# ----------------------------------------------------------------------------- issue 7: a mismatched model


def _hand_roots(K: tuple[float, float], plant: tuple[float, ...], ctrl: tuple[float, ...]) -> list[complex]:
    """s^2 + a1 s + a0 of the loop at rest, by hand (tests/test_analysis.py derives it)."""
    (m, L, g, b), (mh, Lh, gh, bh) = plant, ctrl
    a1 = (mh * Lh**2 * K[1] + b - bh) / (m * L**2)
    a0 = (mh * Lh**2 * K[0] + m * g * L - mh * gh * Lh) / (m * L**2)
    root = complex(a1**2 / 4 - a0) ** 0.5
    return sorted([-a1 / 2 + root, -a1 / 2 - root], key=lambda z: (z.real, z.imag))


def test_simulate_mismatch_summary_says_what_ran(capsys: Captured) -> None:
    """Issue 7.10: the run ends 2 rad off, yet the summary gave the nominal eigenvalues and
    'overshoot 0 %'; the loop that ran is a saddle."""
    code, out, _ = run(capsys, "simulate", "--K", "4.47", "5.38", "--ctrl-m", "0.12")
    assert code == 0
    low, high = _hand_roots((4.47, 5.38), (0.1, 0.15, 9.81, 5e-3), (0.12, 0.15, 9.81, 5e-3))
    assert low.real < 0 < high.real  # a saddle
    assert (
        "the controller's model differs from the plant (m 0.12 vs 0.1), so eq. (19) does not hold; "
        f"linearised at rest the loop has eigenvalues {high.real:.4f}, {low.real:.4f} (saddle): UNSTABLE"
        in out
    )
    assert "eq. (19)) -1.0268" not in out and "overshoot 0 %" not in out
    assert "final error 2.065 rad" in out and "max |e| after 5 s 2.152 rad" in out
    assert (
        "did not track: max |e| after 5 s is more than 5% of |e(0)| = 0.1 rad, so no overshoot figure" in out
    )


def test_simulate_mismatch_json(capsys: Captured) -> None:
    code, out, _ = run(
        capsys, "simulate", "--ctrl-m", "0.09", "--ctrl-b", "0", "--t-final", "2", "--json", "-"
    )
    assert code == 0
    data = json.loads(out)
    expected = _hand_roots(tuple(data["K"]), (0.1, 0.15, 9.81, 5e-3), (0.09, 0.15, 9.81, 0.0))
    got = sorted(
        (complex(*pair) for pair in data["mismatched_loop_eigenvalues"]), key=lambda z: (z.real, z.imag)
    )
    assert got == pytest.approx(expected, rel=1e-12)
    assert data["model_mismatch"] is True and data["mismatched_loop_stable"] is True
    assert data["mismatched_loop_class"] == "stable node"
    assert data["settled"] is False and data["overshoot"] is None
    assert data["final_error"] == pytest.approx(data["error"][-1], rel=1e-15)


def test_simulate_exact_model_json_has_no_mismatched_loop(capsys: Captured) -> None:
    code, out, _ = run(capsys, "simulate", "--t-final", "6", "--json", "-")
    data = json.loads(out)
    assert data["model_mismatch"] is False and "mismatched_loop_eigenvalues" not in data
    assert data["settled"] is True and data["overshoot"] == 0.0


def test_simulate_on_the_reference_has_no_overshoot_figure(capsys: Captured) -> None:
    code, out, _ = run(capsys, "simulate", "--x0", "0.1", "0", "--t-final", "1")
    assert code == 0 and "no overshoot figure (e(0) = 0)" in out


# ----------------------------------------------------------------------------- issue 7: Ctrl-C and progress


def test_ctrl_c_is_one_line_and_exit_130(capsys: Captured, monkeypatch: pytest.MonkeyPatch) -> None:
    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli.simulate, "simulate", interrupted)
    code, out, err = run(capsys, "simulate")
    assert (code, out, err) == (130, "", "pendulum: interrupted\n")


class FakeStream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def test_progress_rewrites_one_line_on_a_terminal() -> None:
    stream = FakeStream(tty=True)
    progress = cli.Progress(stream, "simulating", min_total=1000)
    for done in (0, 250, 1000):
        progress(done, 1000)
    line = "simulating:   0 % of 1,000 steps"
    assert stream.getvalue() == f"\r{line}\r{line.replace('  0 %', ' 25 %')}\r{' ' * len(line)}\r"


@pytest.mark.parametrize(("tty", "total"), [(False, 10**9), (True, 999)])
def test_progress_is_silent_in_a_log_and_for_short_work(tty: bool, total: int) -> None:
    stream = FakeStream(tty)
    progress = cli.Progress(stream, "simulating", min_total=1000)
    progress(0, total)
    progress(total, total)
    assert stream.getvalue() == ""


def test_simulate_reports_progress(capsys: Captured, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, object] = {}
    real = cli.simulate.simulate

    def spy(*args: object, **kwargs: object) -> object:
        seen.update(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(cli.simulate, "simulate", spy)
    assert run(capsys, "simulate", "--t-final", "1")[0] == 0
    assert isinstance(seen["progress"], cli.Progress)


# ----------------------------------------------------------------------------- analyze


def test_analyze_text(capsys: Captured) -> None:
    code, out, err = run(capsys, "analyze")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == "m = 0.1, L = 0.15, g = 9.81, b = 0.005"
    assert len(lines) == 2 + 4
    assert lines[3].split()[0] == "0"
    assert lines[3].endswith("-1.1111 + 8.0103j, -1.1111 - 8.0103j -> stable spiral")
    assert lines[2].endswith("7.0519, -9.2741 -> saddle")


def test_analyze_json_with_closed_loop(capsys: Captured) -> None:
    code, out, _ = run(
        capsys, "analyze", "--k-min", "0", "--k-max", "1", "--Q1", "20", "--Q2", "20", "--R", "1", "--json"
    )
    assert code == 0
    data = json.loads(out)
    assert [e["class"] for e in data["equilibria"]] == ["stable spiral", "saddle"]
    assert data["closed_loop"]["K"] == pytest.approx([math.sqrt(20), math.sqrt(2 * math.sqrt(20) + 20)])
    assert data["closed_loop"]["eigen_class"] == "real distinct"


def test_analyze_single_equilibrium_and_other_params(capsys: Captured, tmp_path: Path) -> None:
    target = tmp_path / "eq.json"
    code, out, _ = run(capsys, "analyze", "--k-min", "0", "--k-max", "0", "--b", "0", "--json", str(target))
    assert code == 0 and "center" in out
    (eq,) = json.loads(target.read_text(encoding="utf-8"))["equilibria"]
    assert eq["class"] == "center"
    assert [abs(v) for v in eq["eigenvalues"][0]] == pytest.approx([0, math.sqrt(9.81 / 0.15)], abs=1e-12)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--k-min", "3", "--k-max", "1"], "--k-max must be >= --k-min"),
        (["--m", "0"], "params: m must be > 0, got 0.0"),
        (["--R", "0"], "R must be > 0, got 0.0"),
        (["--k-min", "0", "--k-max", "100000"], "at most 10000 equilibria"),
        (["--b", "1e308"], "trace_det: the result is not finite"),
    ],
)
def test_analyze_bad_input(capsys: Captured, argv: list[str], message: str) -> None:
    assert_user_error(capsys, ["analyze", *argv], message)


def test_analyze_usage_error(capsys: Captured) -> None:
    assert_user_error(capsys, ["analyze", "--k-min", "0.5"], "argument --k-min: invalid int value: '0.5'")


# ----------------------------------------------------------------------------- phase-portrait


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_phase_portrait(capsys: Captured, tmp_path: Path, suffix: str) -> None:
    target = tmp_path / f"fig2{suffix}"
    code, out, _ = run(capsys, "phase-portrait", "--out", str(target), "--theta-range", "-4", "4")
    assert code == 0 and out == f"wrote {target}\n"
    if suffix == ".png":
        assert png_size(target) == (1125, 720)  # 7.5 x 4.8 in at 150 dpi
    else:
        assert "<svg" in target.read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", "fig.pdf"], "unknown figure extension '.pdf'"),
        (["--out", "fig"], "unknown figure extension '(none)'"),
        (
            ["--out", "fig.png", "--theta-range", "1", "1"],
            "theta_range must be (low, high) with low < high",
        ),
        (["--out", "fig.png", "--L", "-1"], "params: L must be > 0, got -1.0"),
        (["--out", "fig.png", "--theta-range", "0", "1e308"], "theta_range may span at most 40 pi"),
        (["--out", "fig.png", "--theta-range", "-1e7", "-9999999"], "theta_range must lie within +-1e+06 pi"),
        (["--out", "/nonexistent-dir/fig.png"], "cannot write '/nonexistent-dir/fig.png'"),
    ],
)
def test_phase_portrait_bad_input(capsys: Captured, argv: list[str], message: str) -> None:
    assert_user_error(capsys, ["phase-portrait", *argv], message)


def test_phase_portrait_needs_out(capsys: Captured) -> None:
    assert_user_error(capsys, ["phase-portrait"], "the following arguments are required: --out")


# ----------------------------------------------------------------------------- reproduce


def test_reproduce(capsys: Captured, tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "reproduce", "--out", str(out_dir), "--t-final", "6", "--formats", "png")
    assert code == 0 and out == ""
    assert "simulating set 1" in err and f"report: {out_dir / 'report.md'}" in err
    report = json.loads((out_dir / "report.json").read_text(encoding="utf-8"))
    assert report["t_final"] == 6
    # the five figures of the paper and pareto_front.png
    assert sorted(p.suffix for p in out_dir.iterdir()) == [".json", ".md"] + [".png"] * 6


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--dt", "0"], "dt must be > 0, got 0"),
        (["--x0", "nan", "0"], "x0 must be finite"),
    ],
)
def test_reproduce_bad_input(capsys: Captured, tmp_path: Path, argv: list[str], message: str) -> None:
    assert_user_error(capsys, ["reproduce", "--out", str(tmp_path / "out"), *argv], message)


def test_reproduce_unwritable_out(capsys: Captured, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder", encoding="utf-8")
    code, _, err = run(capsys, "reproduce", "--out", str(blocker / "out"))
    assert code == 2 and "Traceback" not in err
    assert err.splitlines()[-1].startswith(f"pendulum: error: cannot write '{blocker}")


# ----------------------------------------------------------------------------- the installed script


def test_installed_console_script() -> None:
    script = Path(sys.executable).with_name("pendulum")
    if not script.exists():
        found = shutil.which("pendulum")
        if found is None:
            pytest.skip("the pendulum console script is not installed")
        script = Path(found)
    shown = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "reproduce" in shown.stdout
    bad = subprocess.run([str(script), "simulate", "--R", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr == "pendulum: error: R must be > 0, got 0.0\n"


# ----------------------------------------------------------------------------- --model


def test_simulate_another_model(capsys: Captured, tmp_path: Path) -> None:
    """--model arm2: per-joint gains of eq. (16), the paper's reference on every joint, 2n values of x0."""
    out_json = tmp_path / "run.json"
    code, out, err = run(
        capsys, "simulate", "--model", "arm2", "--x0", "0.1", "-0.1", "0", "0", "--param", "m2=0.2",
        "--t-final", "2", "--json", str(out_json), "--csv", str(tmp_path / "run.csv"),
    )  # fmt: skip
    assert code == 0 and err == "", err
    assert out.startswith("arm2: K = [[4.4721, 5.38], [4.4721, 5.38]]")
    data = json.loads(out_json.read_text())
    assert data["plant"]["m2"] == 0.2 and len(data["final_state"]) == 4
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == ["t", "q1", "q2", "dq1", "dq2", "tau1", "tau2"] and len(header) == 13


def test_analyze_another_model(capsys: Captured) -> None:
    code, out, err = run(capsys, "analyze", "--model", "arm2", "--Q1", "20")
    assert code == 0 and err == ""
    assert "q = (pi, 0):" in out and "unstable (2 unstable directions)" in out
    assert "closed loop, joint 2: K = [4.4721, 5.3800]" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--model", "arm2", "--m", "0.2"], "--m is the pendulum's; arm2 has m1, m2"),
        (["simulate", "--model", "arm2", "--param", "m3=1"], "--param takes NAME=VALUE with NAME one of m1"),
        (["simulate", "--model", "arm2", "--param", "m1=heavy"], "--param m1: 'heavy' is not a number"),
        (["simulate", "--model", "arm2", "--param", "m1=-1"], "m1 must be > 0"),
        (["simulate", "--model", "arm2", "--x0", "1", "2", "3"], "--x0 takes 4 values"),
        (["simulate", "--x0", "1", "2", "3"], "--x0 takes 2 values"),
        (["simulate", "--model", "arm9"], "invalid choice: 'arm9'"),
        (["simulate", "--param", "m=1"], "--param and --ctrl-param are for --model other than pendulum"),
        (["analyze", "--model", "arm2", "--k-max", "5"], "--k-min/--k-max are the pendulum's"),
    ],
)
def test_model_option_errors(capsys: Captured, argv: list[str], message: str) -> None:
    assert_user_error(capsys, argv, message)
