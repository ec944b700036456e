"""Tuning the LQ weights (pendulum.tuning): the CasADi J against a C simulation, a grid search on
the batch engine, the trade-off, the CLI and bad input. A short scenario keeps it fast:
T = 2 s, dt = 1e-2 (the paper's reference, x0 = 0, nominal model)."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.tuning import MAX_STEP_GAIN, scenario_cost, tune_weights

SHORT = {"t_final": 2.0, "dt": 1e-2}


@pytest.fixture(scope="module")
def tuned() -> dict[float, pendulum.TuningResult]:
    return {w: tune_weights(w, **SHORT) for w in (1.0, 10.0, 100.0)}


def test_exported() -> None:
    assert pendulum.tune_weights is tune_weights


def test_result_attributes(tuned: dict[float, pendulum.TuningResult]) -> None:
    r = tuned[10.0]
    assert r.status == "Solve_Succeeded"
    assert r.R == (1.0,) and r.torque_weight == 10.0
    assert r.Q1[0] > 0 and r.Q2[0] >= 0
    k1, k2 = r.K[0]
    assert k1 == pytest.approx(math.sqrt(r.Q1[0]), rel=1e-12)
    assert k2 == pytest.approx(math.sqrt(2 * k1 + r.Q2[0]), rel=1e-12)
    assert k2 >= math.sqrt(2 * k1)
    j_opt = r.J
    assert j_opt == pytest.approx(r.tracking_cost + 10.0 * r.torque_cost, rel=1e-15)
    assert len(r.paper) == 2
    assert r.paper[0].K[0] == pytest.approx((4.47213595499958, 5.379988095711659), rel=1e-12)
    assert all(r.J <= p.J for p in r.paper)


@pytest.mark.parametrize("w", [1.0, 10.0, 100.0])
def test_casadi_J_equals_the_C_simulation(tuned: dict[float, pendulum.TuningResult], w: float) -> None:
    r = tuned[w]
    for cost in (r, *r.paper):
        J, tracking, torque = scenario_cost(np.array(cost.K), r.scenario, w)
        assert abs(J[0] - cost.J) <= 1e-12 * cost.J
        assert abs(tracking[0] - cost.tracking_cost) <= 1e-12 * cost.tracking_cost
        assert abs(torque[0] - cost.torque_cost) <= 1e-12 * cost.torque_cost


def test_tracking_cost_is_the_engines_rms_error_squared(tuned: dict[float, pendulum.TuningResult]) -> None:
    r = tuned[10.0]
    batch = pendulum.simulate_batch(K=np.array(r.K[0]), **SHORT)
    assert batch.rms_error[0] ** 2 == pytest.approx(r.tracking_cost, rel=1e-12)


def test_optimum_no_worse_than_a_grid(tuned: dict[float, pendulum.TuningResult]) -> None:
    """Grid: 30 x 30, log10 K1 in [-1, 4] by 30 points, K2 = m sqrt(2 K1) with the margin m in
    [1, 10] by 30 log-spaced points, points with K2 dt > MAX_STEP_GAIN left out (infeasible)."""
    r = tuned[10.0]
    K1, margin = np.meshgrid(np.logspace(-1, 4, 30), np.logspace(0, 1, 30), indexing="ij")
    K2 = margin * np.sqrt(2 * K1)
    keep = K2 * SHORT["dt"] <= MAX_STEP_GAIN
    gains = np.stack([K1[keep], K2[keep]], axis=-1).reshape(-1, 1, 2)
    J, _, _ = scenario_cost(gains, r.scenario, 10.0)
    assert np.all(np.isfinite(J)) and len(J) > 500
    j_opt = r.J
    assert j_opt <= J.min() * (1 + 1e-12)


def test_larger_torque_weight_less_torque(tuned: dict[float, pendulum.TuningResult]) -> None:
    torque = [tuned[w].torque_cost for w in (1.0, 10.0, 100.0)]
    tracking = [tuned[w].tracking_cost for w in (1.0, 10.0, 100.0)]
    assert torque[0] > torque[1] > torque[2]
    assert tracking[0] < tracking[1] < tracking[2]


@pytest.mark.parametrize("w", [-1.0, 0.0, math.nan, math.inf, True, "1", None])
def test_bad_torque_weight_refused(w: object) -> None:
    with pytest.raises(ValueError, match="torque_weight"):
        tune_weights(w, **SHORT)  # type: ignore[arg-type]


def test_accepts_real_types() -> None:
    r = tune_weights(Fraction(10), **SHORT)
    assert r.torque_weight == 10.0


def test_bad_scenario_refused() -> None:
    with pytest.raises(ValueError, match="dt"):
        tune_weights(1.0, t_final=2.0, dt=-1e-2)
    with pytest.raises(ValueError, match="mechanism"):
        tune_weights(1.0, model="nope", **SHORT)
    with pytest.raises(ValueError, match="x0"):
        tune_weights(1.0, x0=[0.0], **SHORT)


def test_scenario_is_an_argument() -> None:
    r = tune_weights(10.0, x0=[0.05, 0.0], reference=[[0.2, 1.0, 0.0, 0.0]], plant={"b": 0.01}, **SHORT)
    assert r.scenario.x0 == (0.05, 0.0) and r.scenario.reference == (0.2, 1.0, 0.0, 0.0)
    J, _, _ = scenario_cost(np.array(r.K), r.scenario, 10.0)
    assert abs(J[0] - r.J) <= 1e-12 * r.J


def test_arm2_per_joint() -> None:
    r = tune_weights(10.0, model="arm2", t_final=1.0, dt=1e-2)
    assert len(r.Q1) == len(r.Q2) == len(r.K) == 2
    J, _, _ = scenario_cost(np.array(r.K), r.scenario, 10.0)
    assert abs(J[0] - r.J) <= 1e-12 * r.J
    assert all(r.J <= p.J for p in r.paper)


def test_cli_prints_the_optimum_and_the_papers_sets(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    out = tmp_path / "tune.json"
    code = main(["tune", "--torque-weight", "10", "--t-final", "2", "--dt", "0.01", "--json", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "optimum: Q1/R = [" in text and "K = [" in text and "tracking" in text and "torque" in text
    assert "paper set 1 (Q1=Q2=20, R=1)" in text and "paper set 2 (Q1=Q2=5, R=10)" in text
    assert text.count("  J = ") == 3
    data = json.loads(out.read_text())
    assert data["torque_weight"] == 10.0 and len(data["paper"]) == 2
    assert data["optimum"]["J"] <= min(p["J"] for p in data["paper"])


@pytest.mark.parametrize("w", ["-1", "0", "nan", "x"])
def test_cli_bad_weight_one_line(capsys: pytest.CaptureFixture[str], w: str) -> None:
    assert main(["tune", "--torque-weight", w, "--t-final", "2", "--dt", "0.01"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendulum: error:") and err.count("\n") == 1


def test_cli_requires_the_weight(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune"]) == 2
    assert "--torque-weight" in capsys.readouterr().err
