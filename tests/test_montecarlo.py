"""Monte Carlo over plant parameters: the draws, the metrics against the batch engine run directly,
the loss of tracking, the JSON, and ``pendulum montecarlo`` end to end. Small N: a sample of the
5 s scenario is 5000 RK4 steps, ~0.1 ms."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

import pendulum
from images import png_size
from pendulum.cli import main
from pendulum.paper import figures
from pendulum.studies import montecarlo
from pendulum.studies.montecarlo import Normal, Uniform, monte_carlo, parse_distribution, sample_parameters

Captured = pytest.CaptureFixture[str]
K_SET1 = pendulum.lq_gains(20.0, 20.0, 1.0)
SPREAD = {"m": "uniform:0.08:0.12", "b": "normal:5e-3:1e-3"}
N_DRAWS = 20_000
#: Sample means and variances must be within this many of their standard errors of the truth:
#: a false alarm has probability ~6e-7 a check.
SIGMAS = 5.0
SETTINGS = settings(max_examples=150, derandomize=True, deadline=None, database=None)


def _bytes(result: montecarlo.MonteCarloResult) -> list[bytes]:
    arrays = [
        result.rms_error,
        result.max_abs_torque,
        result.max_abs_error_after,
        result.lost,
        result.diverged,
    ]
    return [a.tobytes() for a in arrays] + [v.tobytes() for v in result.samples.values()]


def _nominal_batch(**kwargs: Any) -> pendulum.BatchResult:
    """The paper's scenario of the Monte Carlo (x0 = 0, 5 s, metric_after 2.5 s) on the batch engine."""
    return pendulum.simulate_batch(K=K_SET1, t_final=5.0, dt=1e-3, metric_after=2.5, **kwargs)


# ----------------------------------------------------------------------------- reproducibility


def test_the_same_seed_gives_bitwise_the_same_samples_and_results() -> None:
    first = monte_carlo(300, SPREAD, seed=7)
    again = monte_carlo(300, SPREAD, seed=7, threads=1)  # and the thread count does not matter
    assert _bytes(first) == _bytes(again)
    other = monte_carlo(300, SPREAD, seed=8)
    assert not np.array_equal(first.samples["m"], other.samples["m"])
    assert not np.array_equal(first.rms_error, other.rms_error)


def test_each_parameter_has_its_own_stream() -> None:
    """Varying b too leaves the samples of m as they were (one stream per parameter)."""
    alone = sample_parameters(1000, {"m": SPREAD["m"]}, seed=3)
    both = sample_parameters(1000, SPREAD, seed=3)
    assert alone["m"].tobytes() == both["m"].tobytes()
    assert not np.array_equal(both["m"], both["b"])


# ----------------------------------------------------------------------------- the draws


def _within(samples: np.ndarray, mean: float, std: float) -> None:
    """Sample mean and variance within SIGMAS standard errors of the distribution's."""
    n = samples.size
    assert abs(samples.mean() - mean) <= SIGMAS * std / math.sqrt(n)
    # Var(s^2) = sigma^4 (kurtosis - 1) / n; every distribution here has kurtosis <= 3.1
    assert abs(samples.var(ddof=1) - std**2) <= SIGMAS * std**2 * math.sqrt(2.1 / n)


def test_uniform_draws_stay_in_their_range_with_its_moments() -> None:
    m = sample_parameters(N_DRAWS, {"m": "uniform:0.08:0.12"}, seed=11)["m"]
    assert m.shape == (N_DRAWS,) and m.min() >= 0.08 and m.max() <= 0.12
    _within(m, 0.10, 0.04 / math.sqrt(12.0))  # uniform: (lo + hi) / 2, (hi - lo) / sqrt(12)


def test_normal_draws_have_their_moments() -> None:
    b = sample_parameters(N_DRAWS, {"b": "normal:5e-3:1e-3"}, seed=12)["b"]
    assert b.min() >= 0  # 5 std above the bound: truncation changes the moments by < 1e-6
    _within(b, 5e-3, 1e-3)


def test_a_normal_is_truncated_by_rejection_not_clipped() -> None:
    """normal(0.1, 0.1) for m > 0 is the normal truncated at 0: by hand, mean + std phi(a) / (1 - Phi(a))
    with a = -1, and SciPy's truncnorm; clipping would put ~16 % of the samples on one value."""
    m = sample_parameters(N_DRAWS, {"m": "normal:0.1:0.1"}, seed=13)["m"]
    assert m.min() > 0 and np.unique(m).size == N_DRAWS
    phi = math.exp(-0.5) / math.sqrt(2 * math.pi)  # phi(-1)
    tail = 0.5 * (1 + math.erf(1 / math.sqrt(2)))  # 1 - Phi(-1)
    mean = 0.1 + 0.1 * phi / tail
    std = 0.1 * math.sqrt(1 - phi / tail - (phi / tail) ** 2)  # a phi(a) = -phi(-1)
    reference = stats.truncnorm(-1.0, math.inf, loc=0.1, scale=0.1)
    assert mean == pytest.approx(reference.mean(), rel=1e-12)
    assert std == pytest.approx(reference.std(), rel=1e-12)
    _within(m, mean, std)


def test_a_half_normal_friction() -> None:
    """b ~ normal(0, s) for b >= 0 keeps the half normal: mean s sqrt(2 / pi)."""
    s = 1e-3
    b = sample_parameters(N_DRAWS, {"b": Normal(0.0, s)}, seed=14)["b"]
    assert b.min() >= 0
    _within(b, s * math.sqrt(2 / math.pi), s * math.sqrt(1 - 2 / math.pi))


# ----------------------------------------------------------------------------- against the engine


@pytest.mark.parametrize(
    "spread", [None, {"m": "uniform:0.1:0.1"}, {"m": "normal:0.1:0", "b": Uniform(5e-3, 5e-3)}]
)
def test_a_degenerate_distribution_gives_the_nominal_metrics_exactly(spread: dict[str, Any] | None) -> None:
    result = monte_carlo(17, spread)
    for name, values in result.samples.items():
        assert np.all(values == result.nominal[name])
    nominal = _nominal_batch()
    assert np.array_equal(result.K, K_SET1[np.newaxis])
    assert np.all(result.rms_error == nominal.rms_error[0])
    assert np.all(result.max_abs_torque == nominal.max_abs_torque[0])
    assert np.all(result.max_abs_error_after == nominal.max_abs_error_after[0])
    assert not result.lost.any() and result.fraction_lost == 0.0
    # what the metrics are: set 1 at 2.5 s is e ~ 0.131 e^{-1.03 t} (eq. (18)), 0.010 rad
    assert nominal.max_abs_error_after[0] == pytest.approx(0.0100, abs=2e-4)


def test_every_sample_is_the_batch_engine_run_on_its_plant() -> None:
    result = monte_carlo(64, SPREAD, seed=5)
    plant = np.tile(pendulum.PendulumParams().as_array(), (64, 1))
    plant[:, 0], plant[:, 3] = result.samples["m"], result.samples["b"]
    direct = _nominal_batch(plant=plant)
    for name in montecarlo.METRICS:
        assert result.metric(name).tobytes() == getattr(direct, name).tobytes()
    # and one of them through simulate, the one-trajectory path
    i = int(np.argmax(result.rms_error))
    one = pendulum.simulate(
        pendulum.Controller.lq(20, 20, 1),
        plant=pendulum.PendulumParams(m=float(result.samples["m"][i]), b=float(result.samples["b"][i])),
        t_final=5.0,
        metric_after=2.5,
    )
    assert one.rms_error == result.rms_error[i] and one.max_abs_error_after == result.max_abs_error_after[i]


def test_an_arm_runs_on_its_mechanism() -> None:
    arm = pendulum.mechanism("arm2")
    result = monte_carlo(12, {"m2": "uniform:0.09:0.11"}, model="arm2", t_final=1.0, seed=2)
    assert result.K.shape == (2, 2) and np.array_equal(result.K, arm.lq_gains(20, 20, 1))
    direct = arm.simulate_batch(K=result.K, plant={"m2": result.samples["m2"]}, t_final=1.0, metric_after=0.5)
    assert result.rms_error.tobytes() == direct.rms_error.tobytes()
    assert result.max_abs_error_after.tobytes() == direct.max_abs_error_after.tobytes()


def test_the_controller_model_and_gains_are_fixed_as_given() -> None:
    """A controller that believes m = 0.12 against the exact plant: the issue's unstable loop."""
    believed = monte_carlo(3, controller={"m": 0.12}, K=[4.47, 5.38])
    direct = pendulum.simulate_batch(
        K=[4.47, 5.38], controller=pendulum.PendulumParams(m=0.12), t_final=5.0, metric_after=2.5
    )
    assert np.all(believed.max_abs_error_after == direct.max_abs_error_after[0])
    assert believed.lost.all() and believed.max_abs_error_after[0] > 1.0  # ~2 rad off, as the issue says
    assert believed.weights is None and believed.controller["m"] == 0.12


# ----------------------------------------------------------------------------- lost tracking


def test_a_plant_far_heavier_than_the_controller_believes_loses_tracking() -> None:
    """m 3-4 x the controller's 0.1 kg: gravity is under-compensated and the gains act 3-4 x weaker."""
    result = monte_carlo(50, {"m": "uniform:0.3:0.4"})
    assert result.lost.all() and not result.diverged.any() and result.fraction_lost == 1.0
    assert np.all(result.max_abs_error_after > montecarlo.TOLERANCE)


def test_lost_is_diverged_or_a_large_error_after_metric_after() -> None:
    """Masses down to 1e-4 kg: below ~2.2e-4 kg, dt = 1 ms is outside RK4's stability region for the
    loop (its fast pole is ~ -(m_hat / m) K2, and dt |pole| above 90 % of RK4's 2.785); those
    samples are flagged, never given metrics."""
    result = monte_carlo(100, {"m": "uniform:1e-4:1e-3"}, seed=1)
    unstable = result.unstable_step
    assert 0 < unstable.sum() < 100 and np.array_equal(result.diverged, unstable)
    assert result.samples["m"][unstable].max() < result.samples["m"][~unstable].min()
    assert np.isnan(result.rms_error[unstable]).all() and np.isfinite(result.rms_error[~unstable]).all()
    expected = result.diverged | (np.nan_to_num(result.max_abs_error_after) > result.tolerance)
    assert np.array_equal(result.lost, expected)
    data = result.to_dict()
    assert data["counts"]["diverged"] == data["counts"]["unstable_step"] == int(unstable.sum())
    assert data["metrics"]["rms_error"]["count"] == 100 - int(unstable.sum())
    # the tolerance decides: raised above every error, only the diverged are lost
    lenient = monte_carlo(100, {"m": "uniform:1e-4:1e-3"}, seed=1, tolerance=10.0)
    assert np.array_equal(lenient.lost, unstable)


def test_metric_after_defaults_to_half_the_horizon() -> None:
    result = monte_carlo(2, t_final=2.0)
    assert result.metric_after == 1.0 and result.tolerance == 0.05
    direct = pendulum.simulate_batch(K=K_SET1, t_final=2.0, metric_after=1.0)
    assert result.max_abs_error_after[0] == direct.max_abs_error_after[0]


# ----------------------------------------------------------------------------- JSON and npz


def test_the_json_summary(tmp_path: Path) -> None:
    result = monte_carlo(200, SPREAD, seed=4)
    data = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert data["schema"] == montecarlo.SCHEMA and data["model"] == "pendulum"
    assert data["n"] == 200 and data["seed"] == 4
    assert data["distributions"] == {
        "m": {"kind": "uniform", "lo": 0.08, "hi": 0.12, "text": "uniform:0.08:0.12"},
        "b": {"kind": "normal", "mean": 5e-3, "std": 1e-3, "text": "normal:0.005:0.001"},
    }
    assert data["nominal"] == {"m": 0.1, "L": 0.15, "g": 9.81, "b": 5e-3}
    assert data["controller"] == {
        "K": K_SET1[np.newaxis].tolist(),
        "weights": {"Q1": 20.0, "Q2": 20.0, "R": 1.0},
        "model": data["nominal"],
    }
    assert data["scenario"]["x0"] == [0.0, 0.0] and data["scenario"]["t_final"] == 5.0
    assert data["lost_tracking"]["metric_after"] == 2.5 and data["lost_tracking"]["tolerance"] == 0.05
    assert data["fraction_lost"] == result.lost.mean() == data["counts"]["lost"] / 200
    for name in montecarlo.METRICS:
        entry = data["metrics"][name]
        values = result.metric(name)
        assert entry["count"] == 200 and entry["mean"] == pytest.approx(values.mean(), rel=1e-12)
        assert entry["std"] == pytest.approx(values.std(ddof=1), rel=1e-12)
        assert list(entry["percentiles"]) == ["5", "50", "95", "99"]
        points = [entry["percentiles"][p] for p in ("5", "50", "95", "99")]
        assert points == sorted(points) and entry["min"] <= points[0] and points[-1] <= entry["max"]
        assert entry["percentiles"]["50"] == float(np.median(values))
    assert data["parameter_samples"]["m"]["min"] >= 0.08 and set(data["parameter_samples"]) == {"m", "b"}
    path = result.save_npz(tmp_path / "samples.npz")
    with np.load(path) as saved:
        assert saved["param_m"].tobytes() == result.samples["m"].tobytes()
        assert saved["lost"].tobytes() == result.lost.tobytes() and int(saved["seed"]) == 4


def _refuse_constant(name: str) -> None:
    raise AssertionError(f"{name} in the JSON")


def test_statistics_near_the_largest_float_are_finite_and_exact() -> None:
    """Values up to 1.7e308: the sums of the textbook formulas overflow to inf (and warn); the
    scaled ones match exact rational arithmetic."""
    values = np.array([1.7e308, 1.6e308, 0.0, 1e-300, 9e307, 1.75e308])
    with np.errstate(over="raise", invalid="raise"):
        summary = montecarlo.statistics(values)
    exact = [Fraction(v) for v in values.tolist()]
    mean = sum(exact) / len(exact)
    variance = sum((v - mean) ** 2 for v in exact) / (len(exact) - 1)
    std = math.sqrt(variance / Fraction(2) ** 2046) * 2.0**1023  # variance ~ 1e616 is no float
    assert summary["mean"] == pytest.approx(float(mean), rel=1e-15)
    assert summary["std"] == pytest.approx(std, rel=1e-15)
    assert (summary["min"], summary["max"]) == (0.0, 1.75e308)
    points = np.percentile(values, montecarlo.PERCENTILES)  # no sum: finite unscaled
    assert list(summary["percentiles"].values()) == points.tolist()


def test_statistics_of_ordinary_values_are_the_plain_formulas_bit_for_bit() -> None:
    values = np.random.default_rng(3).lognormal(-3.0, 2.0, 1001)
    summary = montecarlo.statistics(values)
    assert summary["mean"] == float(np.mean(values)) and summary["std"] == float(np.std(values, ddof=1))
    assert list(summary["percentiles"].values()) == np.percentile(values, montecarlo.PERCENTILES).tolist()


def test_huge_uniform_bounds_give_a_finite_summary(tmp_path: Path, capsys: Captured) -> None:
    """m ~ uniform(1e-300, 1e308): the draws are finite, so must their statistics be, without a
    warning (the command used to fail after the run on an inf in the JSON)."""
    out = tmp_path / "mc"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["montecarlo", "--n", "10", "--param", "m=uniform:1e-300:1e308", "--out", str(out)])
    assert code == 0 and capsys.readouterr().err == ""
    data = json.loads((out / "montecarlo.json").read_text(), parse_constant=_refuse_constant)
    m = sample_parameters(10, {"m": "uniform:1e-300:1e308"})["m"]
    assert data["parameter_samples"]["m"]["mean"] == pytest.approx(
        float(sum(Fraction(v) for v in m.tolist()) / 10), rel=1e-15
    )


def test_a_normal_whose_draws_could_overflow_is_refused() -> None:
    """10 std from the mean must be a float: beyond, a draw could be inf (the command refuses it
    before the run, test_the_command_refuses_bad_input_in_one_line)."""
    assert Normal(1e307, 1.6e307).std == 1.6e307  # |mean| + 10 std = 1.7e308
    with pytest.raises(ValueError, match=r"normal: \|mean\| \+ 10 std must be finite"):
        Normal(1e307, 1.7e307)  # 1.8e308


def test_the_rules_are_the_mechanisms() -> None:
    """Mechanism.rules, which the draws obey, from the generated metadata; a copy."""
    rules = pendulum.mechanism("arm2").rules
    assert rules == {
        "m1": "positive", "m2": "positive", "L1": "positive", "L2": "positive",
        "b1": "nonnegative", "b2": "nonnegative", "g": "positive",
    }  # fmt: skip
    rules["b1"] = "positive"
    assert pendulum.mechanism("arm2").rules["b1"] == "nonnegative"
    assert sample_parameters(200, {"b1": "normal:0:1e-3"}, model="arm2")["b1"].min() >= 0
    with pytest.raises(ValueError, match=r"lo must be > 0 \(L2 is positive\)"):
        sample_parameters(2, {"L2": "uniform:0:1"}, model="arm2")


def test_statistics_of_no_finite_value() -> None:
    empty = montecarlo.statistics(np.array([np.nan, np.nan]))
    assert empty["count"] == 0 and empty["mean"] is None and empty["percentiles"]["99"] is None
    assert montecarlo.statistics(np.array([2.0]))["std"] is None


def test_the_figure_stacks_the_samples_that_kept_and_lost_tracking() -> None:
    run = monte_carlo(100, SPREAD, seed=1)  # some keep tracking, some lose it; say 5 diverged too
    diverged = np.arange(100) < 5
    gone = np.where(diverged, np.nan, 1.0)
    result = dataclasses.replace(
        run,
        rms_error=run.rms_error * gone,
        max_abs_torque=run.max_abs_torque * gone,
        max_abs_error_after=run.max_abs_error_after * gone,
        diverged=diverged,
        lost=run.lost | diverged,
    )
    kept = ~result.diverged
    assert result.diverged.any() and (kept & result.lost).any() and (kept & ~result.lost).any()
    fig = figures.montecarlo_figure(result)
    assert f"lost tracking {result.fraction_lost:.1%} ({result.diverged.sum()} diverged" in fig.get_suptitle()
    for ax in fig.get_axes():
        tracking, lost = (patch.get_data() for patch in ax.patches)  # type: ignore[attr-defined]
        assert tracking.values.sum() == np.count_nonzero(kept & ~result.lost)
        assert np.array_equal(lost.baseline, tracking.values)
        assert (lost.values - lost.baseline).sum() == np.count_nonzero(kept & result.lost)


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n": 0}, "n must be >= 1"),
        ({"n": montecarlo.MAX_SAMPLES + 1}, "n must be <= 10000000"),
        ({"n": True}, "n must be an integer"),
        ({"n": 2.0}, "n must be an integer"),
        ({"seed": -1}, "seed must be in [0, 2^64 - 1]"),
        ({"seed": 2**64}, "seed must be in [0, 2^64 - 1]"),
        ({"seed": True}, "seed must be an integer"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"distributions": {"mass": "uniform:1:2"}}, "pendulum has no parameter 'mass'"),
        ({"distributions": {"m": "uniform:2:1"}}, "lo <= hi"),
        ({"distributions": {"m": "normal:0.1:-1e-3"}}, "std must be >= 0"),
        ({"distributions": {"m": "normal:0.1:nan"}}, "std must be finite"),
        ({"distributions": {"m": "uniform:inf:inf"}}, "lo must be finite"),
        ({"distributions": {"m": "uniform:0:1"}}, "lo must be > 0 (m is positive)"),
        ({"distributions": {"b": "uniform:-1e-3:1e-3"}}, "lo must be >= 0 (b is nonnegative)"),
        ({"distributions": {"m": "normal:-0.1:0.1"}}, "mean must be > 0"),
        ({"distributions": {"m": "beta:1:2"}}, "must be uniform:LO:HI or normal:MEAN:STD"),
        ({"distributions": {"m": "uniform:1"}}, "must be uniform:LO:HI or normal:MEAN:STD"),
        ({"distributions": {"m": "uniform:a:2"}}, "'a' is not a number"),
        ({"distributions": {"m": 0.1}}, "must be a Uniform, a Normal or a string"),
        ({"distributions": ["m"]}, "distributions must be a mapping"),
        ({"K": [1.0, 2.0], "Q1": 1, "Q2": 1, "R": 1}, "give K or the weights Q1, Q2, R"),
        ({"Q1": 1, "R": 1}, "give all three weights Q1, Q2, R, or none; missing Q2"),
        ({"K": [[1.0, 2.0], [1.0, 2.0]]}, "K must have shape (1, 2) or (2,)"),
        ({"K": [0.0, 2.0]}, "K: every K1_i and K2_i must be > 0"),
        ({"K": [[1.0, 2.0]] * 3, "model": "arm2"}, "K must have shape (2, 2): a row [K1_i, K2_i] per joint"),
        ({"distributions": {"m": "normal:0.1:1e308"}}, "|mean| + 10 std must be finite"),
        ({"distributions": {"b": "normal:-1e308:1e307"}}, "|mean| + 10 std must be finite"),
        ({"K": [True, 2.0]}, "bool"),
        ({"Q1": 0, "Q2": 1, "R": 1}, "Q1 must be > 0"),
        ({"controller": {"m": -1.0}}, "controller: m must be > 0"),
        ({"controller": {"m": [0.1, 0.2]}}, "one fixed controller"),
        ({"x0": [0.0, 0.0, 0.0]}, "x0 must have last dimension 2"),
        ({"t_final": math.nan}, "t_final must be finite"),
        ({"dt": 0.3}, "t_final must be a whole multiple of dt"),
        ({"metric_after": 6.0}, "metric_after must be in [0, t_final = 5]"),
        ({"metric_after": math.inf}, "metric_after must be finite"),
        ({"tolerance": 0.0}, "tolerance must be > 0"),
        ({"tolerance": False}, "tolerance must be a real number"),
        ({"threads": 0}, "threads must be >= 1"),
        ({"n": 10**7, "t_final": 100.0}, "trajectory-steps"),
    ],
)
def test_bad_input_is_refused(kwargs: dict[str, Any], message: str) -> None:
    arguments = {"n": 3, **kwargs}
    with pytest.raises(ValueError) as error:
        monte_carlo(arguments.pop("n"), **arguments)
    assert message in str(error.value)


def test_distributions_as_objects_and_strings_agree() -> None:
    assert parse_distribution(" Uniform:0.08:0.12 ") == Uniform(0.08, 0.12)
    assert parse_distribution("normal:5e-3:1e-3") == Normal(5e-3, 1e-3)
    with pytest.raises(ValueError, match="lo must be a real number"):
        Uniform(True, 1.0)  # type: ignore[arg-type]


@SETTINGS
@given(
    st.text(max_size=40)
    | st.builds(
        lambda *p: ":".join(p),
        st.sampled_from(["uniform", "normal"]),
        st.text(max_size=8),
        st.text(max_size=8),
    )
)
def test_any_text_is_a_distribution_or_a_value_error(text: str) -> None:
    try:
        dist = parse_distribution(text)
    except ValueError as error:
        assert "\n" not in str(error) or "\n" in text
        return
    assert isinstance(dist, (Uniform, Normal))


@SETTINGS
@given(
    lo=st.floats(min_value=5e-324, max_value=1e300),
    span=st.floats(min_value=0.0, max_value=1e300),
    seed=st.integers(0, montecarlo.MAX_SEED),
)
def test_uniform_draws_are_physical_and_inside_their_range(lo: float, span: float, seed: int) -> None:
    hi = lo + span
    drawn = sample_parameters(50, {"m": Uniform(lo, hi)}, seed=seed)["m"]
    assert np.all((drawn >= lo) & (drawn <= hi) & (drawn > 0))


@SETTINGS
@given(mean=st.floats(min_value=0.0, max_value=1e6), std=st.floats(min_value=0.0, max_value=1e6))
def test_normal_draws_obey_the_rule(mean: float, std: float) -> None:
    drawn = sample_parameters(50, {"b": Normal(mean, std)}, seed=0)["b"]
    assert np.all(np.isfinite(drawn) & (drawn >= 0))


# ----------------------------------------------------------------------------- the command


def test_the_command_end_to_end(tmp_path: Path, capsys: Captured) -> None:
    out = tmp_path / "mc"
    argv = ["montecarlo", "--n", "1e2", "--param", "m=uniform:0.08:0.12", "--param", "b=normal:5e-3:1e-3"]
    code = main([*argv, "--seed", "9", "--out", str(out), "--npz"])
    stdout, stderr = capsys.readouterr()
    assert code == 0 and stderr == ""
    assert "100 samples of pendulum, seed 9" in stdout and "lost tracking:" in stdout
    data = json.loads((out / "montecarlo.json").read_text())
    expected = monte_carlo(100, SPREAD, seed=9).to_dict()
    assert data == json.loads(json.dumps(expected))
    width, height = png_size(out / "montecarlo.png")
    assert width > 500 and height > 500
    with np.load(out / "montecarlo.npz") as saved:
        assert saved["rms_error"].shape == (100,)
    # gains by --K, an arm, the controller's model
    assert main(["montecarlo", "--n", "5", "--K", "4", "5", "--ctrl-param", "m=0.11", "--out", str(out)]) == 0
    assert json.loads((out / "montecarlo.json").read_text())["controller"]["K"] == [[4.0, 5.0]]
    arm = ["montecarlo", "--n", "4", "--model", "arm2", "--param", "g=uniform:9.7:9.9", "--t-final", "1"]
    assert main([*arm, "--out", str(out)]) == 0
    assert json.loads((out / "montecarlo.json").read_text())["controller"]["K"] == (
        pendulum.mechanism("arm2").lq_gains(20, 20, 1).tolist()
    )


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--n", "0"], "n must be >= 1"),
        (["--n", "2.5"], "the sample count must be a whole number"),
        (["--n", "x"], "invalid sample count"),
        (["--n", "nan"], "the sample count must be a whole number"),
        (["--n", "3", "--param", "m"], "--param takes NAME=DIST"),
        (["--n", "3", "--param", "q=uniform:1:2"], "NAME one of m, L, g, b"),
        (["--n", "3", "--param", "m=uniform:1:2", "--param", "m=uniform:1:2"], "given twice"),
        (["--n", "3", "--param", "m=uniform:2:1"], "--param m: uniform needs lo <= hi"),
        (["--n", "3", "--param", "b=normal:1:-1"], "--param b: std must be >= 0"),
        (["--n", "3", "--param", "m=normal:nan:1"], "--param m: mean must be finite"),
        (["--n", "3", "--param", "m=uniform:True:2"], "'True' is not a number"),
        (["--n", "3", "--seed", "-2"], "seed must be in"),
        (["--n", "3", "--K", "1", "2", "--R", "2"], "--K: not allowed with --Q1/--Q2/--R"),
        (["--n", "3", "--metric-after", "-1"], "metric_after must be in"),
        (["--n", "3", "--param", "m=normal:0.1:1e308"], "--param m: normal: |mean| + 10 std must be finite"),
        (["--n", "3", "--ctrl-param", "m=0.1", "--ctrl-param", "m=0.2"], "--ctrl-param m is given twice"),
        (["--n", "3", "--model", "arm2", "--x0", "0", "0"], "--x0 takes 4 values"),
    ],
)
def test_the_command_refuses_bad_input_in_one_line(
    tmp_path: Path, capsys: Captured, extra: list[str], message: str
) -> None:
    code = main(["montecarlo", *extra, "--out", str(tmp_path / "never")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("pendulum: error: ")
    assert message in err and not (tmp_path / "never").exists()


def test_the_command_has_help(capsys: Captured) -> None:
    assert main(["montecarlo", "--help"]) == 0
    out = capsys.readouterr().out
    for text in (
        "--param NAME=DIST",
        "uniform:LO:HI",
        "--metric-after",
        "--tolerance",
        "--npz",
        "--K K1 K2",
    ):
        assert text in out


def test_the_command_refuses_a_file_as_its_folder(tmp_path: Path, capsys: Captured) -> None:
    target = tmp_path / "file"
    target.write_text("")
    assert main(["montecarlo", "--n", "3", "--out", str(target / "sub")]) == 2
    assert "is a file" in capsys.readouterr().err


# ----------------------------------------------------------------------------- one spelling per concept


def test_the_weights_are_Q1_Q2_R_and_weights_is_deprecated() -> None:
    short = {"t_final": 0.5, "dt": 1e-2, "distributions": {"m": "uniform:0.08:0.12"}}
    new = monte_carlo(4, Q1=5.0, Q2=5.0, R=10.0, **short)
    with pytest.warns(DeprecationWarning, match=r"pass Q1=, Q2=, R="):
        old = monte_carlo(4, weights=(5.0, 5.0, 10.0), **short)
    np.testing.assert_array_equal(new.rms_error, old.rms_error)
    np.testing.assert_array_equal(new.K, pendulum.lq_gains(5.0, 5.0, 10.0)[np.newaxis])
    assert new.weights == old.weights == {"Q1": 5.0, "Q2": 5.0, "R": 10.0}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new spelling warns of nothing
        monte_carlo(2, Q1=20, Q2=20, R=1, **short)
    with pytest.raises(ValueError, match="not both"), pytest.warns(DeprecationWarning):
        monte_carlo(2, Q1=1, Q2=1, R=1, weights=(1, 1, 1), **short)


def test_an_unknown_model_is_a_key_error_listing_the_models() -> None:
    with pytest.raises(KeyError) as error:
        monte_carlo(3, model="arm9")
    assert str(error.value) == f"model must be one of {pendulum.mechanisms()}, got 'arm9'"


def test_the_paper_model_runs_the_generic_path() -> None:
    """No branch on the paper's model: its samples are Mechanism('pendulum').simulate_batch's."""
    result = monte_carlo(5, {"b": "uniform:0:0.01"}, t_final=0.5, dt=1e-2, seed=3)
    mech = pendulum.mechanism("pendulum")
    batch = mech.simulate_batch(
        np.zeros(2), K=result.K, plant={**result.nominal, **result.samples}, t_final=0.5, dt=1e-2, n=5
    )
    np.testing.assert_array_equal(result.rms_error, batch.rms_error)


COMPUTED_TORQUE_MODELS = [m for m in pendulum.mechanisms() if not pendulum.mechanism(m).unactuated_joints]


@pytest.mark.parametrize("model", COMPUTED_TORQUE_MODELS)
def test_the_repr_is_compact_for_every_model(model: str) -> None:
    mech = pendulum.mechanism(model)
    distributions = {name: f"uniform:{v}:{v * 1.01 + 1e-3}" for name, v in mech.defaults.items()}
    result = monte_carlo(3, distributions, model=model, t_final=0.2, dt=1e-2)
    text = repr(result)
    assert len(text) <= 200, text
    assert text.startswith(f"MonteCarloResult({model!r}, n=3, seed=0, fraction_lost=")
