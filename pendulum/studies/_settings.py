"""The run settings of a study: one :class:`pendulum.Scenario`, the study's keywords over it, and
the settings the study cannot honour refused with the reason.

A study (``monte_carlo``, ``robustness_map``, ``tune_weights``) takes ``scenario=`` and its
historical keywords (``t_final=``, ``dt=``, ...) as overrides of it; without a scenario the
study's own defaults apply (e.g. 5 s for a Monte Carlo). Each study names, in one mapping, the
fields it refuses and why; every other field is passed on to ``simulate_batch``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from pendulum.core.scenario import Scenario, scenario_of

#: Each field's default, as a Scenario() has it: a field differing from it is "given".
DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(Scenario)}


def given(s: Scenario, name: str) -> bool:
    """Whether field ``name`` of ``s`` differs from a default Scenario's."""
    value, default = getattr(s, name), DEFAULTS[name]
    if default is None or value is None:
        return value is not default
    # a scalar default (seed 0, divergence_bound 1e6, trajectory_offset 0): given when it differs
    return bool(np.ndim(value) != 0 or value != default)


def study_scenario(
    study: str,
    scenario: Scenario | None,
    overrides: Mapping[str, Any],
    refused: Mapping[str, str],
    **defaults: Any,
) -> Scenario:
    """``scenario`` (default: a Scenario of the study's ``defaults``) with the keyword
    ``overrides`` that were given (not None) over it.

    Raises
    ------
    TypeError
        ``scenario`` is not a Scenario.
    ValueError
        A field of ``refused`` is given (naming it, the study and the reason).
    """
    s = scenario_of(scenario, {k: v for k, v in overrides.items() if v is not None}, **defaults)
    for name, reason in refused.items():
        if given(s, name):
            raise ValueError(f"{name}: {study} cannot honour it: {reason}")
    return s


def recorded(s: Scenario, names: tuple[str, ...]) -> dict[str, Any]:
    """The fields ``names`` of ``s`` that are given, JSON-ready, for a study's ``scenario`` record
    (settings left at their defaults are not written, so a default run's record is unchanged)."""
    out: dict[str, Any] = {}
    for name in names:
        if given(s, name):
            value = getattr(s, name)
            out[name] = np.asarray(value, dtype=np.float64).tolist() if np.ndim(value) else value
    return out
