"""Tuning the LQ weights (pendulum.studies.tuning): the CasADi J against a C simulation, a grid search on
the batch engine, the trade-off, the CLI and bad input. A short scenario keeps it fast:
T = 2 s, dt = 1e-2 (the paper's reference, x0 = 0, nominal model)."""

from __future__ import annotations

import json
import math
import os
import signal
from fractions import Fraction
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.studies import tuning
from pendulum.studies.tuning import (
    _CHUNK,
    A_BOUNDS,
    MAX_STEP_GAIN,
    MAX_TUNING_STEPS,
    Scenario,
    TuningFailed,
    _build_rollouts,
    _compiler,
    _load_rollouts,
    _problem,
    pareto_front,
    scenario,
    scenario_cost,
    tune_weights,
)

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
    with pytest.raises(KeyError, match="mechanism must be one of"):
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


# ----------------------------------------------------------------------------- bounds, start


def test_active_bounds_are_reported() -> None:
    """Each bound the optimum can stop on, made to bind: w tiny pushes the gains to their caps."""
    free = tune_weights(10.0, **SHORT)
    assert free.active_bounds == () and not free.step_bound_active
    capped = tune_weights(1e-6, **SHORT)  # K2 dt = 1 at dt = 1e-2 (K2 = 100) before Q1/R = 1e8
    assert "joint 1: K2 dt <= 1" in capped.active_bounds and capped.step_bound_active
    assert capped.K[0][1] * SHORT["dt"] == pytest.approx(MAX_STEP_GAIN, rel=1e-6)
    q1 = tune_weights(1e-4, t_final=2.0, dt=1e-3)  # K2 dt = 1 would need K2 = 1000: Q1/R caps first
    assert "joint 1: Q1/R <= 1e+08" in q1.active_bounds and not q1.step_bound_active
    assert q1.Q1[0] == pytest.approx(A_BOUNDS[1], rel=1e-6)
    assert any("Q2/R >= 0" in b for b in q1.active_bounds)  # critical damping
    assert q1.K[0][1] == pytest.approx(math.sqrt(2 * q1.K[0][0]), rel=1e-5)
    data = capped.as_dict()
    assert data["active_bounds"] == list(capped.active_bounds) and data["step_bound_active"] is True


def test_an_active_bound_is_polished_onto(
    tuned: dict[float, pendulum.TuningResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    """At w = 1 the optimum is at critical damping (Q2/R >= 0 active): IPOPT, an interior-point
    method, stops a little inside (Q2/R ~ 5e-5 here); re-solved with Q2/R fixed on its bound, the
    result is exactly on it and J no higher."""
    r = tuned[1.0]
    assert r.active_bounds == ("joint 1: Q2/R >= 0 (K2 = sqrt(2 K1): critical damping)",)
    assert r.Q2 == (0.0,) and r.optimum.Q2 == (0.0,)
    k1, k2 = r.K[0]
    assert k2 == pytest.approx(math.sqrt(2 * k1), rel=1e-15)
    monkeypatch.setattr(tuning, "_polished", lambda *args: None)  # where IPOPT stopped
    inside = tune_weights(1.0, **SHORT)
    assert inside.active_bounds == r.active_bounds
    assert 0.0 < inside.Q2[0] < 1e-3
    assert r.J <= inside.J and inside.J - r.J <= 1e-8 * r.J
    assert r.iterations > inside.iterations  # the polish's are counted
    J, _, _ = scenario_cost(np.array(r.K), r.scenario, 1.0)  # the polished J is the C engine's
    assert abs(J[0] - r.J) <= 1e-12 * r.J


def test_start_does_not_change_the_optimum(tuned: dict[float, pendulum.TuningResult]) -> None:
    r = tuned[10.0]
    again = tune_weights(10.0, start=(2.0, 50.0), **SHORT)
    assert abs(again.J - r.J) <= 1e-9 * abs(r.J)
    assert again.K[0] == pytest.approx(r.K[0], rel=1e-4)
    warm = tune_weights(10.0, start=r.optimum, **SHORT)
    assert abs(warm.J - r.J) <= 1e-12 * abs(r.J)
    with pytest.raises(ValueError, match="start"):
        tune_weights(10.0, start=(0.0, 1.0), **SHORT)
    with pytest.raises(ValueError, match="start"):
        tune_weights(10.0, start=(1.0, math.nan), **SHORT)


def test_gradient_is_exact() -> None:
    """The custom Jacobian (forward sensitivities) against central differences of J(K)."""
    for model, s in (("pendulum", scenario(**SHORT)), ("arm2", scenario("arm2", t_final=1.0, dt=1e-2))):
        problem = _problem(s)
        nk = 2 * problem.n
        K = np.linspace(3.0, 9.0, nk)
        Km = ca.MX.sym("K", nk)
        jac = ca.Function("jac_J", [Km], [ca.jacobian(ca.vertcat(*problem.J(Km)), Km)])
        exact = np.asarray(jac(K))
        h = 1e-5
        fd = np.column_stack(
            [
                (
                    np.asarray(ca.vertcat(*problem.J(K + h * e)))
                    - np.asarray(ca.vertcat(*problem.J(K - h * e)))
                ).ravel()
                / (2 * h)
                for e in np.eye(nk)
            ]
        )
        np.testing.assert_allclose(exact, fd, rtol=1e-6, atol=1e-9 * np.abs(exact).max(), err_msg=model)


def test_virtual_machine_without_compiler_agrees(monkeypatch: pytest.MonkeyPatch) -> None:
    """PENDULUM_TUNING_JIT=0 (or no compiler found): the same optimum from CasADi's VM."""
    compiled = tune_weights(10.0, **SHORT)
    monkeypatch.setenv("PENDULUM_TUNING_JIT", "0")
    _compiler.cache_clear()
    try:
        plain = tune_weights(10.0, **SHORT)
        assert not _problem(plain.scenario).compiled
    finally:
        monkeypatch.delenv("PENDULUM_TUNING_JIT")
        _compiler.cache_clear()
    assert abs(plain.J - compiled.J) <= 1e-12 * abs(compiled.J)
    assert plain.K[0] == pytest.approx(compiled.K[0], rel=1e-6)


# ----------------------------------------------------------------------------- robust


PLANTS = [{"m": 0.12}, {"m": 0.09, "b": 0.008}, {"L": 0.16}]


@pytest.fixture(scope="module")
def robust() -> pendulum.TuningResult:
    return tune_weights(10.0, plants=PLANTS, **SHORT)


def test_robust_one_nominal_plant_is_the_nominal_tuning(tuned: dict[float, pendulum.TuningResult]) -> None:
    nominal = tuned[10.0]
    one = tune_weights(10.0, plants=[{}], **SHORT)
    assert one.scenario == nominal.scenario and one.J == nominal.J
    twice = tune_weights(10.0, plants=[{}, {}], **SHORT)  # the mean of the map over plants
    assert abs(twice.J - nominal.J) <= 1e-12 * abs(nominal.J)
    assert twice.K[0] == pytest.approx(nominal.K[0], rel=1e-6)
    assert twice.optimum.plant_J == pytest.approx((nominal.J, nominal.J), rel=1e-12)


def test_robust_mean_J_equals_one_C_batch(robust: pendulum.TuningResult) -> None:
    assert robust.status == "Solve_Succeeded" and len(robust.scenario.plants) == 3
    for cost in (robust.optimum, *robust.paper):
        J, tracking, torque = scenario_cost(np.array(cost.K), robust.scenario, 10.0)  # 3 runs, one call
        assert abs(J[0] - cost.J) <= 1e-9 * cost.J
        assert abs(tracking[0] - cost.tracking_cost) <= 1e-9 * cost.tracking_cost
        assert abs(torque[0] - cost.torque_cost) <= 1e-9 * cost.torque_cost
        assert abs(cost.J - np.mean(cost.plant_J)) <= 1e-12 * abs(np.mean(cost.plant_J))


def test_robust_optimum_against_each_plants_own(robust: pendulum.TuningResult) -> None:
    """Tuned on plant i alone, the gains are best on plant i (a lower bound of the robust gains
    there) and no better than the robust gains in the mean over the set."""
    for i, plant in enumerate(PLANTS):
        own = tune_weights(10.0, plant=plant, controller=None, **SHORT)
        assert robust.optimum.plant_J[i] * (1 + 1e-12) >= own.J
        J_set, _, _ = scenario_cost(np.array(own.K), robust.scenario, 10.0)
        assert J_set[0] * (1 + 1e-12) >= robust.J
    assert all(robust.J <= p.J for p in robust.paper)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"plants": []}, "1 .. 64 plants"),
        ({"plants": [{}] * 65}, "1 .. 64 plants"),
        ({"plants": {"m": 0.1}}, "sequence of mappings"),
        ({"plants": [{"m": -0.1}]}, r"plants\[0\]: m"),
        ({"plants": [{}, {"q": 1.0}]}, r"plants\[1\]"),
        ({"plants": [{"m": [0.1, 0.2]}]}, r"plants\[0\]: one value per parameter"),
        ({"plants": [{}], "plant": {"m": 0.1}}, "not both"),
    ],
)
def test_robust_bad_plants(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        tune_weights(10.0, **SHORT, **kwargs)  # type: ignore[arg-type]


def test_cli_robust_plants(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["tune", "--torque-weight", "10", "--t-final", "2", "--dt", "0.01", "--plant", "m=0.12"]
    assert main([*argv, "--plant", "m=0.09,b=0.008", "--plant", "L=0.16"]) == 0
    text = capsys.readouterr().out
    assert "the mean J over 3 plants (m=0.12; m=0.09,b=0.008; L=0.16)" in text
    assert text.count("J on each plant: [") == 3
    assert main([*argv, "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scenario"]["plants"] == [{"m": 0.12, "L": 0.15, "g": 9.81, "b": 0.005}]


@pytest.mark.parametrize(
    ("plant", "message"),
    [("q=1", "--plant takes NAME=VALUE"), ("m=x", "not a number"), ("m=-1", "m must be > 0")],
)
def test_cli_bad_plant(capsys: pytest.CaptureFixture[str], plant: str, message: str) -> None:
    assert main(["tune", "--torque-weight", "10", "--t-final", "2", "--dt", "0.01", "--plant", plant]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendulum: error:") and message in err and err.count("\n") == 1


def test_cli_reports_an_active_bound(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--torque-weight", "1e-6", "--t-final", "2", "--dt", "0.01"]) == 0
    out = capsys.readouterr().out
    assert "; bound active: joint 1: Q2/R >= 0" in out and "joint 1: K2 dt <= 1" in out


# ----------------------------------------------------------------------------- Pareto front


def test_pareto_front_warm_started_equals_cold_tunings(tuned: dict[float, pendulum.TuningResult]) -> None:
    calls: list[tuple[int, int]] = []
    front = pareto_front([1.0, 10.0, 100.0], progress=lambda d, t, _r: calls.append((d, t)), **SHORT)
    assert calls == [(1, 3), (2, 3), (3, 3)]
    for r in front:
        assert abs(r.J - tuned[r.torque_weight].J) <= 1e-9 * abs(tuned[r.torque_weight].J)
    torque = [r.torque_cost for r in front]
    tracking = [r.tracking_cost for r in front]
    assert torque[0] > torque[1] > torque[2] and tracking[0] < tracking[1] < tracking[2]


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ([], "torque_weights must be"),
        ([10.0, 1.0], "strictly increasing"),
        ([1.0, -1.0], "torque_weight"),
        ("1", "sequence"),
    ],
)
def test_pareto_front_bad_weights(weights: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pareto_front(weights, **SHORT)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- compiled rollouts


def _vm_costs(s: Scenario, K: np.ndarray) -> np.ndarray:
    vm = _build_rollouts(s.model, s.dt, s.n_steps)
    return np.concatenate(
        [np.asarray(v).ravel() for v in vm.sensitivities(K, s.x0, s.plants[0], s.controller, s.reference)]
    )


@pytest.mark.skipif(_compiler() is None, reason="no C compiler")
def test_compiled_rollouts_are_kept_and_agree_with_the_vm(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PENDULUM_CACHE_DIR", str(tmp_path / "cache"))
    s = scenario(**SHORT)
    K = np.array([6.0, 4.0])
    first = _load_rollouts(s.model, s.dt, s.n_steps, _compiler())
    assert first.compiled
    (library,) = (tmp_path / "cache").glob("pendulum_*.so")
    stamp = library.stat().st_mtime_ns
    again = _load_rollouts(s.model, s.dt, s.n_steps, _compiler())  # loaded, not compiled again
    assert again.compiled and library.stat().st_mtime_ns == stamp
    assert list((tmp_path / "cache").iterdir()) == [library]  # no build folder left behind
    args = (K, s.x0, s.plants[0], s.controller, s.reference)
    compiled = np.concatenate([np.asarray(v).ravel() for v in again.sensitivities(*args)])
    np.testing.assert_allclose(compiled, _vm_costs(s, K), rtol=1e-13, atol=0)
    # another dt is another library
    _load_rollouts(s.model, 2 * s.dt, s.n_steps // 2, _compiler())
    assert len(list((tmp_path / "cache").glob("pendulum_*.so"))) == 2


def test_unwritable_cache_falls_back_to_the_vm(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("PENDULUM_CACHE_DIR", str(blocker / "cache"))
    s = scenario(**SHORT)
    loaded = _load_rollouts(s.model, s.dt, s.n_steps, "/nonexistent/cc")
    assert not loaded.compiled
    K = np.array([6.0, 4.0])
    args = (K, s.x0, s.plants[0], s.controller, s.reference)
    np.testing.assert_array_equal(
        np.concatenate([np.asarray(v).ravel() for v in loaded.sensitivities(*args)]), _vm_costs(s, K)
    )
    monkeypatch.setenv("PENDULUM_CACHE_DIR", str(tmp_path / "cache"))
    failing = _load_rollouts(s.model, s.dt, s.n_steps, "/nonexistent/cc")  # no compiler there
    assert not failing.compiled and not list((tmp_path / "cache").glob("*.so"))


@pytest.mark.parametrize(
    ("K", "w", "match"),
    [
        ([1.0, 2.0], 10.0, r"K must have shape \(1, 2\)"),
        ([[1.0, np.nan]], 10.0, "K"),
        ([[1.0, 2.0]], 0.0, "torque_weight"),
    ],
)
def test_scenario_cost_bad_input(K: object, w: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        scenario_cost(K, scenario(**SHORT), w)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- long horizons


def test_horizon_capped_before_anything_is_built(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object) -> None:
        raise AssertionError("built before the check")

    monkeypatch.setattr(tuning, "_rollouts", refuse)
    with pytest.raises(ValueError, match=r"t_final / dt must be <= 1000000 steps for tuning, got 1000001"):
        tune_weights(10.0, t_final=1000.001, dt=1e-3)
    with pytest.raises(ValueError, match="1000000 steps"):
        pareto_front([1.0], t_final=1e4, dt=1e-3)
    assert scenario(t_final=1000.0, dt=1e-3).n_steps == MAX_TUNING_STEPS  # the cap itself is allowed


def test_cli_long_horizon_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--torque-weight", "10", "--t-final", "10000"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendulum: error: t_final / dt must be <= 1000000") and err.count("\n") == 1


def _source_size(steps: int, folder: Path) -> int:
    r = _build_rollouts("pendulum", 1e-3, steps)
    generator = ca.CodeGenerator(f"r{steps}.c")
    for function in r.functions():  # what the compiled library holds
        generator.add(function)
    generator.generate(str(folder) + "/")
    return (folder / f"r{steps}.c").stat().st_size


def test_code_size_does_not_grow_with_the_steps(tmp_path: Path) -> None:
    """No table of times, no broadcast per step: the C of 10^6 steps is within 3x of 200 steps'
    (~60 kB; a table of 10^6 times alone was ~20 MB)."""
    small, large = _source_size(200, tmp_path), _source_size(MAX_TUNING_STEPS, tmp_path)
    assert large < 3 * small


def test_chunked_rollout_equals_the_C_simulation() -> None:
    """2500 steps: two chunks of 1000 and a rest of 500 (the step index carried across them)."""
    s = scenario(t_final=2.5, dt=1e-3)
    assert s.n_steps // _CHUNK == 2 and s.n_steps % _CHUNK == 500
    problem = _problem(s)
    for K in ([6.0, 4.0], [20.0, 7.0]):
        tracking, torque = (float(v) for v in problem.J(np.array(K)))
        J, c_tracking, c_torque = scenario_cost(np.array([K]), s, 10.0)
        assert abs(tracking - c_tracking[0]) <= 1e-12 * c_tracking[0]
        assert abs(torque - c_torque[0]) <= 1e-12 * c_torque[0]


def test_disk_cache_keeps_the_newest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tuning, "MAX_CACHED_LIBRARIES", 3)
    for i in range(5):
        library = tmp_path / f"pendulum_{i}.so"
        library.write_bytes(b"")
        os.utime(library, (1000.0 + i, 1000.0 + i))
    (tmp_path / "other.txt").write_text("kept")
    tuning._trim_cache(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "other.txt",
        "pendulum_2.so",
        "pendulum_3.so",
        "pendulum_4.so",
    ]


# ----------------------------------------------------------------------------- convergence


def test_huge_torque_weight_converges() -> None:
    """J / w above w = 1e3: at w = 1e300 (J ~ 1e296) IPOPT converges, to the gains of least
    torque, those of w = 1e12 (tracking / w negligible at both)."""
    huge, large = tune_weights(1e300, **SHORT), tune_weights(1e12, **SHORT)
    assert huge.converged and large.converged and huge.as_dict()["converged"] is True
    assert huge.K[0] == pytest.approx(large.K[0], rel=1e-6)
    assert huge.torque_cost <= large.torque_cost * (1 + 1e-9)


def test_stalled_ipopt_is_retried_from_a_grid() -> None:
    """Plant m = 0.2, twice the controller's model: the loop is stable for every gain (the error
    dynamics are the nominal ones scaled by 1/2), J has a minimum, but from the paper's start
    L-BFGS stalls (300 iterations); the retry from the grid's best converges, no worse than the
    grid of test_optimum_no_worse_than_a_grid."""
    s = scenario(plant={"m": 0.2}, **SHORT)
    first, _ = tuning._tune(_problem(s), 10.0, tuning._start(None, 1), 0.0)
    assert not first.converged and first.status == "Maximum_Iterations_Exceeded"
    r = tune_weights(10.0, plant={"m": 0.2}, **SHORT)
    assert r.converged and r.iterations > 300
    K1, margin = np.meshgrid(np.logspace(-1, 4, 30), np.logspace(0, 1, 30), indexing="ij")
    K2 = margin * np.sqrt(2 * K1)
    keep = K2 * SHORT["dt"] <= MAX_STEP_GAIN
    J, _, _ = scenario_cost(np.stack([K1[keep], K2[keep]], axis=-1).reshape(-1, 1, 2), s, 10.0)
    assert J.min() * (1 + 1e-12) >= r.J


def _no_retry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tuning, "_grid_start", lambda problem, w: tuning._start(None, problem.n))


def test_no_optimum_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    _no_retry(monkeypatch)
    with pytest.raises(TuningFailed, match="did not converge: IPOPT Maximum_Iterations_Exceeded") as info:
        tune_weights(10.0, plant={"m": 0.2}, **SHORT)
    assert not info.value.result.converged and info.value.result.iterations == 600
    with pytest.raises(TuningFailed, match="w = 10 did not converge"):
        pareto_front([10.0], plant={"m": 0.2}, **SHORT)


def test_cli_no_optimum_exit_1(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    _no_retry(monkeypatch)
    assert main(["tune", "--torque-weight", "10", "--t-final", "2", "--dt", "0.01", "--plant", "m=0.2"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("pendulum: error: the tuning for w = 10 did not converge")
    assert captured.err.count("\n") == 1


# ----------------------------------------------------------------------------- Ctrl-C


def _interrupted_on_build(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C (a real SIGINT to this process) as soon as the problem is built: IPOPT then stops
    at its first iteration."""
    built = tuning._problem

    def build_then_interrupt(s: Scenario) -> tuning._Problem:
        problem = built(s)
        os.kill(os.getpid(), signal.SIGINT)
        return problem

    monkeypatch.setattr(tuning, "_problem", build_then_interrupt)


def test_ctrl_c_stops_ipopt(monkeypatch: pytest.MonkeyPatch) -> None:
    _interrupted_on_build(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        tune_weights(10.0, **SHORT)
    # stopped in its first evaluation (between two chunks), or at its first iteration
    status = _problem(scenario(**SHORT)).solver.stats()["return_status"]
    assert status in ("NonIpopt_Exception_Thrown", "User_Requested_Stop")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler restored
    with pytest.raises(KeyboardInterrupt):
        pareto_front([1.0, 10.0], **SHORT)


LONG = {"t_final": 20.0, "dt": 1e-3}  # 20 chunks of _CHUNK steps a rollout


def _interrupted_mid_rollout(monkeypatch: pytest.MonkeyPatch, after: int) -> list[int]:
    """Ctrl-C (a real SIGINT) during the ``after``-th piece of rollout run (start, chunks, rest,
    end: each a ``_Buffered`` call); the list counts the pieces run."""
    runs: list[int] = []

    class Counting(tuning._Buffered):
        def __call__(self) -> None:
            runs.append(1)
            if len(runs) == after:
                os.kill(os.getpid(), signal.SIGINT)
            super().__call__()

    monkeypatch.setattr(tuning, "_Buffered", Counting)
    return runs


def test_ctrl_c_stops_a_rollout_between_two_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """The interrupt is seen inside an evaluation, not only between IPOPT iterations: Ctrl-C
    during the 2nd chunk of the first rollout (of 20) stops it before the 3rd, IPOPT with it."""
    problem = _problem(scenario(**LONG))  # built (and compiled) before the counting starts
    runs = _interrupted_mid_rollout(monkeypatch, 0)  # never interrupted: one whole rollout
    problem.each_plant(np.array([6.0, 4.0]))
    assert len(runs) == 22  # start, 20 chunks, end
    runs = _interrupted_mid_rollout(monkeypatch, 3)  # start, chunk 1, chunk 2 (Ctrl-C inside)
    with pytest.raises(KeyboardInterrupt):
        tune_weights(10.0, **LONG)
    # not one chunk more; IPOPT may try one more evaluation, which stops after its start piece
    assert len(runs) in (3, 4)
    assert problem.solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not tuning._STOP.is_set()  # cleared for the next tuning
    assert tune_weights(10.0, **SHORT).converged  # which runs to its end
    runs.clear()  # the sweep and the grid search run through the same pieces
    with pytest.raises(KeyboardInterrupt):
        pareto_front([1.0, 10.0], **LONG)
    assert len(runs) in (3, 4)
    runs.clear()
    with pytest.raises(KeyboardInterrupt), tuning._interruptible():
        tuning._grid_start(problem, 10.0)
    assert len(runs) == 3


def test_cli_ctrl_c_exit_130(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    _interrupted_on_build(monkeypatch)
    assert main(["tune", "--torque-weight", "10", "--t-final", "2", "--dt", "0.01"]) == 130
    assert capsys.readouterr().err == "pendulum: interrupted\n"


def test_progress_counts_the_iterations() -> None:
    calls: list[int] = []
    r = tune_weights(10.0, progress=calls.append, **SHORT)
    assert calls == list(range(1, len(calls) + 1)) and len(calls) >= r.iterations


def test_the_repr_is_compact(tuned: dict[float, pendulum.TuningResult]) -> None:
    result = tuned[1.0]
    text = repr(result)
    assert len(text) <= 200, text
    assert text.startswith("TuningResult('pendulum', torque_weight=1, J=")
    assert f"status={result.status!r}" in text


def test_the_paper_sets_are_the_studies_weights() -> None:
    """Section IV's weights are typed once (the studies'), and the paper's gain sets are them."""
    from pendulum.paper.section4 import GAIN_SETS
    from pendulum.studies._parameters import SECTION_IV_WEIGHTS

    assert tuple((g.Q1, g.Q2, g.R) for g in GAIN_SETS) == SECTION_IV_WEIGHTS
