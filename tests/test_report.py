"""`pendulum.paper.report.reproduce`: the paper's section IV reproduced, checked against closed forms.

With the controller's model equal to the plant, computed torque (eq. (12)) cancels the
nonlinearity exactly, so the error obeys the linear eq. (18) from e(0) = 0.1 rad, de/dt(0) = 0
(x0 = (0, 0), dtheta_d(0) = 0): the simulated metrics can be held against its closed-form solution.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from images import png_size
from pendulum.paper import section4 as paper
from pendulum.paper.analysis import closed_loop_eigenvalues
from pendulum.paper.report import build_report, reproduce
from pendulum.paper.simulate import simulate
from pendulum.studies.tuning import FRONT_WEIGHTS, scenario, scenario_cost

FIGURES = (
    "fig2_phase_portrait",
    "fig4_position_tracking",
    "fig5_velocity_tracking",
    "torque",
    "tracking_error",
    "pareto_front",
)
E0 = 0.1  # e(0) = theta_d(0) - theta(0) with x0 = (0, 0)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], list[str]]:
    out = tmp_path_factory.mktemp("reproduce") / "out"  # not yet existing: reproduce creates it
    lines: list[str] = []
    report = reproduce(out, log=lines.append)
    return out, report, lines


@pytest.fixture(scope="module")
def report(reproduced: tuple[Path, dict[str, Any], list[str]]) -> dict[str, Any]:
    out = reproduced[0]
    return json.loads((out / "report.json").read_text(encoding="utf-8"))


def error_closed_form(K: list[float], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """e, de/dt, d2e/dt2 of eq. (18) from e(0) = E0, de/dt(0) = 0, for distinct eigenvalues."""
    root = np.sqrt(complex(K[1] ** 2 / 4 - K[0]))
    lam1, lam2 = -K[1] / 2 + root, -K[1] / 2 - root  # eq. (19)
    c1, c2 = E0 * lam2 / (lam2 - lam1), -E0 * lam1 / (lam2 - lam1)
    terms = [c1 * lam1**n * np.exp(lam1 * t) + c2 * lam2**n * np.exp(lam2 * t) for n in range(3)]
    return terms[0].real, terms[1].real, terms[2].real


def test_report_json_has_the_schema(report: dict[str, Any]) -> None:
    assert set(report) >= {"params", "x0", "t_final", "dt", "equilibria", "gain_sets", "discrepancies"}
    assert report["params"] == {"m": 0.1, "L": 0.15, "g": 9.81, "b": 0.005}
    assert report["x0"] == [0, 0] and report["t_final"] == 10 and report["dt"] == 1e-3
    for eq in report["equilibria"]:
        assert set(eq) >= {"theta", "omega", "eigenvalues", "class"}  # the schema's keys
        assert eq["omega"] == eq["dtheta"] == 0 and all(len(pair) == 2 for pair in eq["eigenvalues"])
    required = {
        "Q1",
        "Q2",
        "R",
        "K",
        "paper_K",
        "closed_loop_eigenvalues",
        "eigen_class",
        "rms_error",
        "max_abs_error_after_5s",
        "overshoot",
        "max_abs_torque",
        "theta_final",
    }
    assert len(report["gain_sets"]) == 2
    for row in report["gain_sets"]:
        assert set(row) >= required
        assert len(row["K"]) == 2 and len(row["closed_loop_eigenvalues"]) == 2
    assert all(isinstance(d, str) and d for d in report["discrepancies"])


def test_returned_dict_is_the_written_json(
    reproduced: tuple[Path, dict[str, Any], list[str]], report: dict[str, Any]
) -> None:
    assert reproduced[1] == report


def test_gain_sets_are_the_papers_weights_with_eq16_gains(report: dict[str, Any]) -> None:
    first, second = report["gain_sets"]
    assert (first["Q1"], first["Q2"], first["R"], first["paper_K"]) == (20, 20, 1, [4.72, 5.38])
    assert (second["Q1"], second["Q2"], second["R"], second["paper_K"]) == (5, 5, 10, [0.71, 1.38])
    assert [round(k, 4) for k in first["K"]] == [4.4721, 5.3800]
    assert [round(k, 4) for k in second["K"]] == [0.7071, 1.3836]
    # eq. (16) in closed form
    assert first["K"][0] == pytest.approx(math.sqrt(20), rel=1e-14)
    assert first["K"][1] == pytest.approx(math.sqrt(2 * math.sqrt(20) + 20), rel=1e-14)


def test_closed_loop_eigenvalues_and_classes(report: dict[str, Any]) -> None:
    first, second = report["gain_sets"]
    assert (first["eigen_class"], second["eigen_class"]) == ("real distinct", "complex")
    for row in (first, second):
        expected = closed_loop_eigenvalues(row["K"])
        got = [complex(re, im) for re, im in row["closed_loop_eigenvalues"]]
        assert got == pytest.approx(list(expected), abs=1e-12)
    assert sorted(round(re, 4) for re, _ in first["closed_loop_eigenvalues"]) == [-4.3525, -1.0275]
    assert [round(v, 4) for v in second["closed_loop_eigenvalues"][0]] == [-0.6918, 0.4781]


def test_equilibria_classes_and_eigenvalues(report: dict[str, Any]) -> None:
    eqs = report["equilibria"]
    assert [e["theta"] for e in eqs] == pytest.approx([-math.pi, 0, math.pi, 2 * math.pi], abs=1e-15)
    assert [e["class"] for e in eqs] == ["saddle", "stable spiral", "saddle", "stable spiral"]
    spiral, saddle = eqs[1]["eigenvalues"], eqs[0]["eigenvalues"]
    assert sorted((round(re, 3), round(im, 3)) for re, im in spiral) == [(-1.111, -8.010), (-1.111, 8.010)]
    assert sorted(round(re, 3) for re, _ in saddle) == [-9.274, 7.052]
    assert all(im == 0 for _, im in saddle)


def test_overshoot_set1_none_set2_closed_form(report: dict[str, Any]) -> None:
    first, second = report["gain_sets"]
    assert first["overshoot"] == 0
    assert second["overshoot"] > 0
    # an underdamped second-order system from rest overshoots by exp(-zeta pi / sqrt(1 - zeta^2))
    K1, K2 = second["K"]
    zeta = K2 / (2 * math.sqrt(K1))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert second["overshoot"] == pytest.approx(expected, rel=1e-4)
    assert second["overshoot"] == pytest.approx(1.061, abs=5e-4)
    # its peak comes at pi / omega_d = 6.6 s, after 5 s: it is also the largest |e| after 5 s
    assert second["max_abs_error_after_5s"] == pytest.approx(second["overshoot"] / 100 * E0, rel=1e-12)


@pytest.mark.parametrize("index", [0, 1])
def test_metrics_match_the_error_dynamics_closed_form(report: dict[str, Any], index: int) -> None:
    """RK4 at dt = 1e-3 on a linear error system: the metrics agree with the closed form.

    RK4's global error here is ~1e-14 rad, about 2e-11 of the smallest metric: rel=1e-10."""
    row = report["gain_sets"][index]
    t = np.arange(0, 10001) * 1e-3
    e, de, dde = error_closed_form(row["K"], t)
    assert row["max_abs_error_after_5s"] == pytest.approx(np.abs(e[5000:]).max(), rel=1e-10)
    # the time-integral rms, trapezoid rule on the step grid
    assert row["rms_error"] == pytest.approx(float(np.sqrt(np.trapezoid(e**2, t) / 10.0)), rel=1e-10)
    w = math.pi / 2
    theta = 0.1 * np.cos(w * t) - e
    assert row["theta_final"] == pytest.approx(theta[-1], abs=1e-12)
    # the torque of eq. (5) along theta = theta_d - e
    p = report["params"]
    dtheta = -0.1 * w * np.sin(w * t) - de
    ddtheta = -0.1 * w**2 * np.cos(w * t) - dde
    tau = p["m"] * p["L"] ** 2 * ddtheta + p["b"] * dtheta + p["m"] * p["g"] * p["L"] * np.sin(theta)
    assert row["max_abs_torque"] == pytest.approx(float(np.abs(tau).max()), rel=1e-10)


def test_discrepancies_found_by_computation(report: dict[str, Any]) -> None:
    found = report["discrepancies"]
    assert len(found) == 2  # eq. (4) and K1 of set 1; every other printed value agrees
    k1 = [d for d in found if "4.72" in d]
    assert len(k1) == 1 and "4.4721" in k1[0]
    eq4 = [d for d in found if "eq. (4)" in d]
    assert len(eq4) == 1 and "mg(L - y)" in eq4[0] and "1 + cos(theta)" in eq4[0]
    for printed in ("5.38", "0.71", "1.38"):
        assert not any(printed in d for d in found)
    assert report["gain_sets"][0]["K_agrees_with_paper"] == [False, True]
    assert report["gain_sets"][1]["K_agrees_with_paper"] == [True, True]


def test_notes_say_the_paper_gives_no_x0(report: dict[str, Any]) -> None:
    notes = report["notes"]
    assert any("does not state the initial state x0" in n and "(0 rad, 0 rad/s)" in n for n in notes)


def test_gain_check_uses_the_printed_precision() -> None:
    def disagreeing(printed_k1: float) -> bool:
        gain_set = paper.GainSet(20, 20, 1, (printed_k1, 5.38), "real distinct", False)
        return not paper.gain_checks(gain_set)[0].agrees

    # sqrt(20) = 4.47214: within 0.005 agrees, beyond it does not
    assert not disagreeing(4.47) and not disagreeing(4.477)
    assert disagreeing(4.478) and disagreeing(4.72)


def test_claims_are_checked_against_the_simulation() -> None:
    """From x0 = (0.1, 0), e(0) = 0: no overshoot at all, so set 2's "small overshoot" fails."""
    x0 = (0.1, 0.0)
    runs = [(s, simulate(s.controller(), paper.REFERENCE, x0=x0)) for s in paper.GAIN_SETS]
    report, checks = build_report(runs, x0, 10.0, 1e-3)
    overshoot = [d for d in report["discrepancies"] if "overshoot" in d]
    assert len(overshoot) == 1
    assert "Q1=Q2=5, R=10" in overshoot[0] and "x0 = (0.1, 0)" in overshoot[0]
    assert sum(not c.agrees for c in checks) == 3


def test_bad_input_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "never"
    for kwargs, message in (
        ({"dt": 0.0}, "dt must be > 0"),
        ({"x0": (0.0, 0.0, 0.0)}, "x0 must be"),
        ({"formats": ("pdf",)}, "unknown figure extension"),
        ({"t_final": 10.0, "dt": 3e-3}, "whole multiple"),
    ):
        with pytest.raises(ValueError, match=message):
            reproduce(target, log=None, **kwargs)
    assert not target.exists()


def test_progress_lines(reproduced: tuple[Path, dict[str, Any], list[str]]) -> None:
    out, _, lines = reproduced
    assert lines[0].startswith("simulating set 1") and lines[1].startswith("simulating set 2")
    assert any(line.startswith("writing figures") for line in lines)
    assert lines[2].startswith("tuning: Pareto front of tracking against torque, 17 log-spaced w")
    assert [line.split(" w = ")[0] for line in lines[3:20]] == [f"  {k}/17" for k in range(1, 18)]
    assert lines[-2].startswith("figures: ") and str(out / "fig4_position_tracking.png") in lines[-2]
    assert lines[-1] == f"report: {out / 'report.md'} and {out / 'report.json'}"


@pytest.mark.parametrize("name", FIGURES)
def test_figures_written(reproduced: tuple[Path, dict[str, Any], list[str]], name: str) -> None:
    out, report, _ = reproduced
    assert report["files"]["figures"][name] == [f"{name}.png", f"{name}.svg"]
    width, height = png_size(out / f"{name}.png")
    assert 1000 <= width <= 2000 and 500 <= height <= 1500  # 7.5 in wide at 150 dpi
    assert (out / f"{name}.png").stat().st_size > 20_000  # a blank canvas is a few kB
    svg = (out / f"{name}.svg").read_text(encoding="utf-8")
    assert svg.startswith("<?xml") and "<svg" in svg and svg.rstrip().endswith("</svg>")


def test_report_md_tables(reproduced: tuple[Path, dict[str, Any], list[str]]) -> None:
    text = (reproduced[0] / "report.md").read_text(encoding="utf-8")
    for expected in (
        "| m | 0.1 | kg | point mass |",
        "| 0 | 0 | 0 | -2.2222 | 65.4000 | -1.1111 + 8.0103j, -1.1111 - 8.0103j | stable spiral |",
        "7.0519, -9.2741 | saddle |",
        "| 20 | 20 | 1 | [4.4721, 5.3800] | [4.72, 5.38] | **no**, yes |",
        "| 5 | 5 | 10 | [0.7071, 1.3836] | [0.71, 1.38] | yes, yes |",
        "## Discrepancies",
        "does not state the initial state x0",
        "![Fig. 4: position tracking](fig4_position_tracking.png)",
    ):
        assert expected in text
    # every table row has as many cells as its header: no bare "|" inside a cell
    for block in text.split("\n\n"):
        rows = [line for line in block.splitlines() if line.startswith("|")]
        if rows:
            counts = {line.replace("\\|", "").count("|") for line in rows}
            assert len(counts) == 1, block


def test_robustness_section_schema_and_values(report: dict[str, Any]) -> None:
    """One row per gain set: {"m": [lo, hi], "L": [[lo, hi], ..], "b": [lo, hi]} of p^/p, null for an
    unbounded end; the ends by hand: m^/m < (g/L)/(g/L - K1), b^/b < 1 + K2 m L^2/b, L^/L below the
    smaller root of K1 r^2 - (g/L) r + g/L and again above its larger root (a second piece), every
    lower end of a margin 0 (b's included: b^ = 0 is stable)."""
    rows = report["robustness"]
    assert len(rows) == len(report["gain_sets"]) == 2
    m, L, g, b = 0.1, 0.15, 9.81, 5e-3
    w = g / L
    for row, gains in zip(rows, report["gain_sets"]):
        assert row["K"] == gains["K"] and (row["Q1"], row["Q2"], row["R"]) == (
            gains["Q1"],
            gains["Q2"],
            gains["R"],
        )
        K1, K2 = row["K"]
        assert len(row["m"]) == 2 and len(row["b"]) == 2 and len(row["L"]) == 2
        assert all(len(piece) == 2 for piece in row["L"])
        assert row["m"][0] == row["L"][0][0] == row["b"][0] == 0
        assert row["m"][1] == pytest.approx(w / (w - K1), rel=1e-13)
        assert row["b"][1] == pytest.approx(1 + K2 * m * L**2 / b, rel=1e-13)
        root = math.sqrt(w * w - 4 * K1 * w)
        assert row["L"][0][1] == pytest.approx((w - root) / (2 * K1), rel=1e-12)
        assert row["L"][1][0] == pytest.approx((w + root) / (2 * K1), rel=1e-12) and row["L"][1][1] is None
        assert row["open"]["m"] == [True, True] and row["open"]["b"] == [False, True]
        assert row["open"]["L"] == [[True, True], [True, True]]
    # the example: set 1 with m^ = 1.2 m is outside
    assert rows[0]["m"][1] < 1.2 and rows[1]["m"][1] < rows[0]["m"][1]


def test_report_md_says_what_the_margins_mean(reproduced: tuple[Path, dict[str, Any], list[str]]) -> None:
    text = (reproduced[0] / "report.md").read_text(encoding="utf-8")
    assert "## Robustness to model error (linearised at rest)" in text
    assert "| Q1=Q2=20, R=1, K=[4.472, 5.380] | (0, 1.0734) |" in text
    assert "m^ any amount too small and less than 7.34 % too large" in text
    assert "by 7.34 % or more with set 1, by 1.09 % or more with set 2" in text
    assert "m^ = 1.2 m with set 1, lies outside" in text
    # the second piece of L^/L: above the larger root of K1 r^2 - (g/L) r + g/L (13.544 for set 1)
    assert "It is stable again, at rest, for L^/L > 13.54: a piece cut off from the exact model" in text
    assert "| (0, 1.07972) ∪ (13.5442, inf) |" in text


# ----------------------------------------------------------------------------- tuning section


def test_tuning_section_schema(report: dict[str, Any]) -> None:
    tuning = report["tuning"]
    assert set(tuning) >= {"J", "R", "sweep", "scenario", "front", "paper_sets", "seconds"}
    assert tuning["R"] == 1.0 and "17 log-spaced w in [0.1, 1000]" in tuning["sweep"]
    assert tuning["scenario"]["t_final"] == report["t_final"] and tuning["scenario"]["dt"] == report["dt"]
    assert tuning["scenario"]["x0"] == report["x0"]
    assert [p["w"] for p in tuning["front"]] == pytest.approx(FRONT_WEIGHTS, rel=1e-15)
    for p in tuning["front"]:
        assert set(p) >= {"w", "Q1/R", "Q2/R", "K", "J", "tracking_cost", "torque_cost", "paper_J"}
        assert p["status"] == "Solve_Succeeded"
    for s, g in zip(tuning["paper_sets"], paper.GAIN_SETS):
        assert s["weights"] == [g.Q1, g.Q2, g.R]
        assert s["Q1/R"] == [g.Q1 / g.R] and s["Q2/R"] == [g.Q2 / g.R]
        assert s["K"][0] == pytest.approx(list(g.gains()), rel=1e-12)


def test_tuning_front_values_consistent(report: dict[str, Any]) -> None:
    front, sets = report["tuning"]["front"], report["tuning"]["paper_sets"]
    for p in front:
        w = p["w"]
        assert p["J"] == pytest.approx(p["tracking_cost"] + w * p["torque_cost"], rel=1e-14)
        k1, k2 = p["K"][0]
        assert k1 == pytest.approx(math.sqrt(p["Q1/R"][0]), rel=1e-12)
        assert k2 == pytest.approx(math.sqrt(2 * k1 + p["Q2/R"][0]), rel=1e-12)
        assert p["paper_J"] == pytest.approx(
            [s["tracking_cost"] + w * s["torque_cost"] for s in sets], rel=1e-14
        )
        # optimal at its w among every point of the sweep and both paper sets
        others = [q["tracking_cost"] + w * q["torque_cost"] for q in front]
        assert p["J"] <= min(others) * (1 + 1e-9) and p["J"] < min(p["paper_J"])
    # the trade-off: as w grows the tracking cost rises and the torque cost falls
    tracking = [p["tracking_cost"] for p in front]
    torque = [p["torque_cost"] for p in front]
    assert all(a < b for a, b in zip(tracking, tracking[1:]))
    assert all(a > b for a, b in zip(torque, torque[1:]))
    # the paper's sets lie above the front: none dominates a tuned point
    for s in sets:
        for p in front:
            assert not (s["tracking_cost"] <= p["tracking_cost"] and s["torque_cost"] <= p["torque_cost"])


def test_tuning_terms_from_the_C_engine(report: dict[str, Any]) -> None:
    """The paper's sets' terms and the w = 10 optimum's, re-computed from C simulations."""
    s = scenario(x0=report["x0"], t_final=report["t_final"], dt=report["dt"])
    tuning = report["tuning"]
    (point,) = [p for p in tuning["front"] if p["w"] == 10.0]
    rows = [*tuning["paper_sets"], point]
    J, tracking, torque = scenario_cost(np.array([r["K"] for r in rows]), s, 10.0)
    for row, tr, tq in zip(rows, tracking, torque):
        assert abs(tr - row["tracking_cost"]) <= 1e-12 * tr and abs(tq - row["torque_cost"]) <= 1e-12 * tq
    assert abs(J[-1] - point["J"]) <= 1e-12 * point["J"]


def test_report_md_tuning_table(reproduced: tuple[Path, dict[str, Any], list[str]]) -> None:
    text = (reproduced[0] / "report.md").read_text(encoding="utf-8")
    assert "## Tuning the weights: the Pareto front" in text
    header = (
        "| w | Q1/R | Q2/R | K | tracking | torque | J | J, paper set 1 | J, paper set 2 | bound active |"
    )
    block = text.split(header)[1].split("\n\n")[0]
    rows = [line for line in block.splitlines() if line.startswith("| ") and not line.startswith("|---")]
    assert len(rows) == 17 and rows[8].startswith("| 10 | ")
    assert "| Q1=Q2=20, R=1, K=[4.472, 5.380] | [4.472, 5.38] |" in text
    assert "![Pareto front: tracking against torque" in text
