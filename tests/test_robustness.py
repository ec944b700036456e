"""Robustness maps: simulated points against the derived boundary, the map's wiring against
single simulations, its outputs and the ``pendulum robustness`` command."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import pendulum
from images import png_size
from pendulum.cli import main
from pendulum.paper import figures
from pendulum.paper.figures import robustness_figure
from pendulum.studies.robustness import ratio_axis, robustness_map

PAPER_P = np.array([0.1, 0.15, 9.81, 5e-3])
SET1 = pendulum.lq_gains(20.0, 20.0, 1.0)
THETA0 = 1e-3  # a small push from rest: the loop stays in its linear range
AT_REST = pendulum.Sinusoid(0.0, 1.0)  # zero reference


def settles_or_grows(x: str, y: str, ratios: list[float], t_final: float) -> pendulum.RobustnessMap:
    """From theta = THETA0 with zero reference, the map of the points ``ratios`` of ``x`` (y exact)."""
    return robustness_map(
        SET1,
        x=x,
        y=y,
        x_ratios=ratios,
        y_ratios=[1.0],
        x0=(THETA0, 0.0),
        reference=AT_REST,
        t_final=t_final,
        dt=1e-3,
        metric_after=t_final - 10.0,
        tolerance=THETA0,
    )


@pytest.mark.parametrize(
    ("x", "y", "boundary", "t_final"),
    [
        # a0 = 0: m^/m = (g/L)/(g/L - K1); 1 % off it the slow real root is -+0.11 /s
        ("m", "b", "m", 40.0),
        # a1 = 0: b^/b = 1 + K2 m L^2/b; 1 % off it the pair's real part is -+0.038 /s
        ("b", "m", "b", 150.0),
    ],
)
def test_one_percent_inside_settles_and_outside_grows(x: str, y: str, boundary: str, t_final: float) -> None:
    """The derived boundary (from stability_margins) against the simulated loop: 1 % inside, the
    push decays below a tenth of itself over the last 10 s; 1 % outside it grows past ten times
    itself (e^(+-4.5) and e^(+-5.7) of the linearisation over these horizons)."""
    edge = pendulum.stability_margins(SET1)[boundary]
    assert edge is not None and edge.upper is not None
    result = settles_or_grows(x, y, [0.99 * edge.upper, 1.01 * edge.upper], t_final)
    assert result.derived_stable.tolist() == [[True, False]]
    inside, outside = result.max_abs_error_after[0]
    assert inside < 0.1 * THETA0 and outside > 10 * THETA0
    assert result.lost_tracking.tolist() == [[False, True]] and not result.diverged.any()


def test_map_points_are_the_single_simulations() -> None:
    """Point (iy, ix) is the loop whose controller has x scaled by x_ratios[ix] and y by
    y_ratios[iy]: the same C code as simulate, so the same rms bit for bit; a1, a0 by hand."""
    xs, ys = [0.9, 1.0, 1.05], [0.5, 2.0]
    result = robustness_map(SET1, x="m", y="b", x_ratios=xs, y_ratios=ys, t_final=2.0)
    assert result.rms_error.shape == (2, 3)
    for iy, ry in enumerate(ys):
        for ix, rx in enumerate(xs):
            model = pendulum.PendulumParams(m=0.1 * rx, b=5e-3 * ry)
            single = pendulum.simulate(pendulum.Controller(tuple(SET1), model), t_final=2.0)
            assert result.rms_error[iy, ix] == single.rms_error
            m, L, g, b = PAPER_P
            a1 = (0.1 * rx * L**2 * SET1[1] + b - 5e-3 * ry) / (m * L**2)
            a0 = (0.1 * rx * L**2 * SET1[0] + m * g * L - 0.1 * rx * g * L) / (m * L**2)
            assert result.a1[iy, ix] == pytest.approx(a1, rel=1e-14)
            assert result.a0[iy, ix] == pytest.approx(a0, rel=1e-13)


def test_issue_example_loses_tracking() -> None:
    """K = (4.47, 5.38): m^ = 1.2 m is derived unstable and, over the paper's scenario, ends far
    from the reference; the exact model tracks."""
    result = robustness_map([4.47, 5.38], x_ratios=[1.0, 1.2], y_ratios=[1.0])
    assert result.derived_stable.tolist() == [[True, False]]
    assert result.lost_tracking.tolist() == [[False, True]]
    assert result.max_abs_error_after[0, 1] > 1.0 > 0.01 > result.max_abs_error_after[0, 0]
    assert result.scenario["tolerance"] == 0.1 and result.scenario["metric_after"] == 5.0


def test_divergence_is_flagged_not_returned() -> None:
    """b^ = 8 b with m^ = 0.5 m pumps energy in (a1 < 0): the run leaves the bound, NaN metrics."""
    result = robustness_map(SET1, x_ratios=[0.5], y_ratios=[8.0])
    assert result.diverged.all() and not result.lost_tracking.any()
    assert np.isnan(result.rms_error).all() and not result.derived_stable.any()


def test_outputs(tmp_path: Path) -> None:
    result = robustness_map(
        SET1, x_ratios=ratio_axis("m", (0.9, 1.2), 4), y_ratios=ratio_axis("b", (0, 5), 3), t_final=1.0
    )
    data = json.loads(result.save(tmp_path / "map.json").read_text(encoding="utf-8"))
    assert data["x_ratios"] == pytest.approx([0.9, 1.0, 1.1, 1.2]) and data["y_ratios"] == [0.0, 2.5, 5.0]
    assert (
        np.array(data["rms_error"]).shape == (3, 4)
        and data["derived_stable"] == result.derived_stable.tolist()
    )
    with np.load(result.save(tmp_path / "map.npz")) as npz:
        assert np.array_equal(npz["rms_error"], result.rms_error, equal_nan=True)
        assert json.loads(str(npz["meta"]))["x_parameter"] == "m"
    png = figures.save(robustness_figure(result), tmp_path / "map.png")
    assert png_size(png)[0] > 500
    with pytest.raises(ValueError, match="use .json or .npz"):
        result.save(tmp_path / "map.csv")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"x": "m", "y": "m"}, "two different parameters"),
        ({"x": "mass"}, "x must be one of the parameters"),
        ({"x_ratios": [0.0, 1.0]}, "x_ratios: the ratios m^/m must be > 0"),
        ({"y_ratios": [-0.1]}, "y_ratios: the ratios b^/b must be >= 0"),
        ({"x_ratios": [[1.0]]}, "1-D sequence"),
        ({"reference": pendulum.Sinusoid(0.0, 1.0)}, "give one for a reference of amplitude 0"),
        ({"tolerance": 0.0}, "tolerance must be > 0"),
        ({"dt": 0.0}, "dt must be > 0"),
        ({"x_ratios": [1.0, 1.0]}, "x_ratios must be strictly increasing"),
        ({"y_ratios": [2.0, 1.0]}, "y_ratios must be strictly increasing"),
        ({"plant": [0.1, 0.15, 9.81, 0.0]}, "y: the plant's b is 0, so the ratio b^/b has no meaning"),
        ({"x": "b", "y": "m", "plant": [0.1, 0.15, 9.81, 0.0]}, "x: the plant's b is 0"),
    ],
)
def test_map_validation(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError) as error:
        robustness_map(SET1, **{"x_ratios": [1.0], "y_ratios": [1.0], **kwargs})  # type: ignore[arg-type]
    assert message in str(error.value)


def test_ratio_axis() -> None:
    assert ratio_axis("b", None, 3).tolist() == [0.0, 2.5, 5.0]
    assert ratio_axis("m", (2.0, 2.0), 1).tolist() == [2.0]
    with pytest.raises(ValueError, match="n must be <= 2048"):
        ratio_axis("m", None, 5000)
    with pytest.raises(ValueError, match="low < high"):
        ratio_axis("m", (2.0, 1.0), 3)
    # one point: the exact model by default; a range must then be that point
    assert ratio_axis("m", None, 1).tolist() == [1.0] and ratio_axis("b", None, 1).tolist() == [1.0]
    with pytest.raises(ValueError, match=r"one point needs low == high .*\(0.5, 1.5\)"):
        ratio_axis("m", (0.5, 1.5), 1)
    with pytest.raises(ValueError, match="low <= high"):
        ratio_axis("m", (2.0, 1.0), 1)
    # several points over an empty range would be copies of one point
    with pytest.raises(ValueError, match=r"ratios must be \(low, high\) with low < high, got \(0.5, 0.5\)"):
        ratio_axis("m", (0.5, 0.5), 2)


def black_fraction(fig: object) -> float:
    """The fraction of the figure's pixels that are black (the diverged patch)."""
    canvas = fig.canvas  # type: ignore[attr-defined]
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return float(np.mean(np.all(rgba[..., :3] == 0, axis=-1)))


@pytest.mark.parametrize(("xs", "ys"), [([1.0], [1.0]), ([0.5, 1.5], [1.0]), ([0.5, 1.0, 1.5], [0.0, 2.0])])
def test_a_map_whose_points_all_diverged_is_drawn_black(xs: list[float], ys: list[float]) -> None:
    """Every point diverged (set by hand: the engine refuses a dt that would do it): the plot is a
    black patch, also for an axis of one point, where matplotlib's "nearest" cells are empty."""
    result = robustness_map(SET1, x_ratios=xs, y_ratios=ys, t_final=0.01)
    shape = result.diverged.shape
    nan = np.full(shape, np.nan)
    diverged = dataclasses.replace(
        result,
        diverged=np.ones(shape, dtype=bool),
        rms_error=nan,
        max_abs_error_after=nan,
        lost_tracking=np.zeros(shape, dtype=bool),
    )
    # the axes fill about half the figure; the legend's swatch alone is < 0.5 %
    assert black_fraction(robustness_figure(diverged)) > 0.3
    assert black_fraction(robustness_figure(result)) < 0.01


# ----------------------------------------------------------------------------- the command


def test_command_writes_the_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png, data = tmp_path / "map.png", tmp_path / "map.json"
    code = main(
        [
            "robustness",
            "--K",
            "4.47",
            "5.38",
            "--n",
            "4",
            "3",
            "--t-final",
            "1",
            "--out",
            str(png),
            "--data",
            str(data),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert "4 x 3 map of m^/m in [0.5, 1.5] and b^/b in [0, 5]" in out and f"wrote {png}, {data}" in out
    assert png_size(png)[0] > 500
    assert json.loads(data.read_text(encoding="utf-8"))["K"] == [4.47, 5.38]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", "map.pdf"], "unknown figure extension '.pdf'"),
        (["--data", "map.csv"], "unknown data extension '.csv'"),
        (["--x", "g", "--y", "g"], "two different parameters"),
        (["--n", "0", "3"], "--n NX must be >= 1, got 0"),
        (["--n", "3", "5000"], "--n NY must be <= 2048"),
        (["--n", "2048", "2048", "--t-final", "100"], "trajectory-steps, more than 1e+11"),
        (["--x-range", "0", "1"], "--x-range: the ratios m^/m must be > 0"),
        (["--K", "1", "2", "--Q1", "3"], "argument --K: not allowed with --Q1/--Q2/--R"),
        (["--x", "q"], "argument --x: invalid choice"),
        (["--m", "-1"], "plant: m must be > 0"),
        (["--b", "0"], "y: the plant's b is 0, so the ratio b^/b has no meaning"),
        (["--x-range", "0.5", "0.5", "--y-range", "8", "8"], "--x-range must be (low, high) with low < high"),
        (["--n", "1", "1", "--x-range", "0.5", "1.5"], "--x-range: one point needs low == high"),
    ],
)
def test_command_user_errors(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)  # the default --out is robustness.png here: nothing may be written
    code = main(["robustness", "--n", "2", "2", "--t-final", "0.01", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("pendulum: error: ")
    assert message in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_command_one_point_is_the_exact_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "new" / "folder" / "map.png"  # a folder that does not exist yet is made
    code = main(["robustness", "--K", "4.47", "5.38", "--n", "1", "1", "--t-final", "0.1", "--out", str(png)])
    out, err = capsys.readouterr()
    assert code == 0 and err.count("\n") <= 1  # the progress line at most
    assert "1 x 1 map of m^/m in [1, 1] and b^/b in [1, 1]" in out and png_size(png)[0] > 500


@pytest.mark.parametrize("option", ["--out", "--data"])
def test_command_checks_every_output_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str
) -> None:
    """An output under a file (not a folder) fails at once: no run, and no figure written before
    the data path fails."""
    blocker = tmp_path / "file"
    blocker.write_text("", encoding="utf-8")
    bad = str(blocker / ("x.png" if option == "--out" else "x.json"))
    outputs = {"--out": str(tmp_path / "map.png"), "--data": str(tmp_path / "map.json"), option: bad}
    argv = ["robustness", "--K", "4.47", "5.38", "--n", "2048", "2048", "--t-final", "10"]
    code = main([*argv, "--out", outputs["--out"], "--data", outputs["--data"]])  # 4e6 runs if not refused
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "must be a folder, but" in err and str(blocker) in err and option in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_command_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", "--help"]) == 0
    out = capsys.readouterr().out
    for text in ("--Q1", "--K K1 K2", "--x-range LO HI", "--n NX NY", "--data FILE", "--tolerance"):
        assert text in out


def test_the_figure_is_drawn_by_the_paper_layer_and_the_repr_is_compact() -> None:
    assert pendulum.figures.robustness_figure is robustness_figure
    import pendulum.studies.robustness as study

    assert not hasattr(study, "robustness_figure")  # studies compute; the presentation draws
    result = robustness_map(SET1, x_ratios=[0.9, 1.0, 1.1], y_ratios=[0.0, 1.0], t_final=1.0, dt=1e-2)
    text = repr(result)
    assert len(text) <= 200 and text.startswith("RobustnessMap(x='m', y='b', grid=2x3, K=[")
    # the paper's parameter set is read through the generic path (as_dict)
    same = robustness_map(
        SET1,
        x_ratios=[0.9, 1.0, 1.1],
        y_ratios=[0.0, 1.0],
        t_final=1.0,
        dt=1e-2,
        plant=pendulum.PendulumParams(),
    )
    np.testing.assert_array_equal(same.rms_error, result.rms_error)
