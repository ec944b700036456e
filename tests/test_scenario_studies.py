"""The studies and the CLI pass one pendulum.Scenario on: every field of it is either honoured by
each study or refused with the reason, the study keywords override it, and the CLI builds it in one
place (cli/_shared.scenario_from_args)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import pendulum
from pendulum.cli import build_parser
from pendulum.cli._shared import scenario_from_args
from pendulum.core.scenario import Scenario
from pendulum.studies import montecarlo, robustness, tuning

SHORT = {"t_final": 0.2, "dt": 1e-3}
#: A value other than the default for every field (a test below checks none is missing).
VALUES: dict[str, Any] = {
    "t_final": 0.4,
    "dt": 2e-3,
    "x0": [0.05, 0.0],
    "reference": pendulum.Sinusoid(0.2, 1.0, 0.0, 0.0),
    "control_period": 4e-3,
    "record_every": 10,
    "metric_after": 0.1,
    "divergence_bound": 1e3,
    "tau_max": 2.0,
    "noise_std": [1e-3, 1e-3],
    "seed": 7,
    "torque": lambda t: [0.0],
    "torque_noise_std": 0.1,
    "torque_factor": 1.1,
    "delay": 2e-3,
    "pulses": [[0.1, 0.01, 1.0, 0.0]],
    "progress": lambda done, total: None,
    "threads": 1,
    "client": object(),  # not a cluster: an honoured client fails in the cluster runner, not here
    "chunk_size": 8,  # only with a client: the batch's own rule, not the study's refusal
    "trajectory_offset": 3,
}
#: What the batch (not the study) says of the sentinel client and of a chunk_size without a client.
PASSED_TO_THE_CLUSTER = {
    "client": "^client must be a connected dask.distributed Client",
    "chunk_size": "^chunk_size is for a run on a client",
}
FIELDS = [f.name for f in dataclasses.fields(Scenario)]


def _monte_carlo(s: Scenario) -> object:
    return montecarlo.monte_carlo(4, {"m": "uniform:0.09:0.11"}, scenario=s)


def _robustness(s: Scenario) -> object:
    return robustness.robustness_map([20.0, 10.0], x_ratios=[0.9, 1.1], y_ratios=[0.5, 1.5], scenario=s)


def _tuning(s: Scenario) -> object:
    return tuning.scenario(scenario=s)  # every setting of tune_weights and pareto_front goes here


STUDIES: dict[str, tuple[Callable[[Scenario], object], dict[str, str]]] = {
    "monte_carlo": (_monte_carlo, montecarlo.REFUSED),
    "robustness_map": (_robustness, robustness.REFUSED),
    "tuning": (_tuning, tuning.REFUSED),
}


def test_every_field_has_a_test_value_and_every_refusal_names_a_field() -> None:
    assert sorted(VALUES) == sorted(FIELDS)
    for _, refused in STUDIES.values():
        assert set(refused) <= set(FIELDS) and all(refused.values())


@pytest.mark.parametrize("study", list(STUDIES))
@pytest.mark.parametrize("field", FIELDS)
def test_every_scenario_field_is_honoured_or_refused_with_a_reason(study: str, field: str) -> None:
    run, refused = STUDIES[study]
    base = Scenario(**SHORT) if field not in ("t_final", "metric_after") else Scenario(dt=1e-3, t_final=0.4)
    s = base.with_(**{field: VALUES[field]})
    if field in refused:
        with pytest.raises(ValueError, match=f"^{field}: {study} cannot honour it: "):
            run(s)
    elif field in PASSED_TO_THE_CLUSTER:  # honoured: it reaches the batch, which wants a real cluster
        with pytest.raises(ValueError, match=PASSED_TO_THE_CLUSTER[field]):
            run(s)
    else:
        assert run(s) is not None


def test_the_monte_carlo_keywords_are_the_scenario_and_override_it() -> None:
    by_keywords = montecarlo.monte_carlo(8, {"m": "uniform:0.08:0.12"}, seed=3, x0=[0.1, 0.0], **SHORT)
    s = Scenario(seed=3, x0=[0.1, 0.0], **SHORT)
    by_scenario = montecarlo.monte_carlo(8, {"m": "uniform:0.08:0.12"}, scenario=s)
    assert np.array_equal(by_keywords.rms_error, by_scenario.rms_error)
    assert by_keywords.to_dict() == by_scenario.to_dict()
    over = montecarlo.monte_carlo(8, {"m": "uniform:0.08:0.12"}, scenario=s, t_final=0.4)
    assert over.scenario["t_final"] == 0.4 and s.t_final == 0.2
    # the study's default horizon without a scenario, the Scenario's with one
    assert montecarlo.monte_carlo(1).scenario["t_final"] == montecarlo.T_FINAL
    saturated = montecarlo.monte_carlo(8, {"m": "uniform:0.08:0.12"}, scenario=s.with_(tau_max=0.05))
    assert saturated.scenario["tau_max"] == 0.05 and np.all(saturated.max_abs_torque <= 0.05)
    assert "tau_max" not in by_scenario.scenario  # a default run's record is unchanged


def test_the_robustness_keywords_are_the_scenario_and_override_it() -> None:
    axes = {"x_ratios": [0.9, 1.1], "y_ratios": [0.5, 1.5]}
    by_keywords = robustness.robustness_map([20.0, 10.0], x0=[0.1, 0.0], **axes, **SHORT)
    s = Scenario(x0=[0.1, 0.0], **SHORT)
    by_scenario = robustness.robustness_map([20.0, 10.0], **axes, scenario=s)
    assert by_keywords.to_dict() == by_scenario.to_dict()
    over = robustness.robustness_map([20.0, 10.0], **axes, scenario=s, dt=2e-3)
    assert over.scenario["dt"] == 2e-3


def test_the_tuning_keywords_are_the_scenario_and_override_it() -> None:
    s = Scenario(x0=[0.1, 0.0], t_final=2.0)
    assert tuning.scenario(scenario=s) == tuning.scenario(x0=[0.1, 0.0], t_final=2.0)
    assert tuning.scenario(scenario=s, t_final=3.0).t_final == 3.0
    with pytest.raises(ValueError, match="^control_period: tuning cannot honour it: the CasADi cost"):
        tuning.tune_weights(1.0, scenario=Scenario(control_period=0.01))
    with pytest.raises(TypeError, match="scenario must be a pendulum.Scenario"):
        tuning.tune_weights(1.0, scenario={"t_final": 1.0})  # type: ignore[arg-type]


def _args(*argv: str) -> Any:
    return build_parser().parse_args(list(argv))


def test_the_cli_builds_one_scenario_from_the_run_options() -> None:
    args = _args(
        "simulate", "--t-final", "2", "--dt", "0.002", "--x0", "0.1", "0", "--tau-max", "3",
        "--noise-std", "0.01", "0.02", "--seed", "5", "--ref-amplitude", "0.2", "--record-every", "4",
    )  # fmt: skip
    s = scenario_from_args(args)
    assert (s.t_final, s.dt, s.x0, s.tau_max, s.noise_std, s.seed, s.record_every) == (
        2.0, 0.002, (0.1, 0.0), 3.0, [0.01, 0.02], 5, 4,
    )  # fmt: skip
    assert s.reference == pendulum.Sinusoid(0.2, math.pi / 2, 0.0, 0.0)
    mc = scenario_from_args(
        _args("montecarlo", "--n", "10", "--model", "arm2", "--x0", "0.1", "0", "0", "0"), 2
    )
    assert mc.x0 == (0.1, 0.0, 0.0, 0.0) and mc.t_final == montecarlo.T_FINAL and mc.reference is None
