"""Tuning the swing-up controller for the rig's benchmark scores, derivative-free, on the batch engine.

The knobs are data: a *space* maps each knob's name to a :class:`Knob` (its bounds, log or linear,
its start). A knob's name says what it sets (:func:`controller_arguments`):

- ``trajectory.duration`` and ``trajectory.<w>`` for a field ``w`` of
  :class:`~pendulum.studies.trajopt.SwingUpCost` (``velocity``, ``smoothness``, ``height``, ...):
  the optimised swing-up's horizon and cost weights, the outer, costlier level (a trajectory
  optimisation, a few seconds; each distinct trajectory is optimised once per tuning and cached);
- ``Q_angles``, ``Q_velocities``: the TVLQR's diagonal Q on the angles and on the velocities;
- ``Q_eq_scale``, ``R_eq_scale``: the goal LQR's Q_eq = s Q and R_eq = s R;
- ``rho_exit_ratio``: rho_exit = ratio x rho, at or above :data:`NEVER_EXIT` never (inf: the switch
  latches, :func:`pendulum.swingup_controller`'s default);
- any other name: a scalar keyword of :func:`pendulum.swingup_controller` given as is (``R``,
  ``rho``, and whatever keyword it gains, such as a recovery mode's gains).

:func:`default_space` is the default, started from the default controller
(:func:`pendulum.studies.benchmark.default_controller`).

The objective (:func:`tune_benchmark`), each evaluation one nominal run and one batch call of the
robustness sets (:func:`pendulum.studies.benchmark.robustness`):

- ``"robustness"``: the robustness score (the mean success fraction of the sets run), subject to
  the nominal run succeeding with a performance score >= ``performance_floor`` (default the
  leaderboard's best, :data:`LEADERBOARD_PERFORMANCE`); a point below it scores
  robustness - 1 - (floor - performance), below every feasible point;
- ``"performance"``: the RealAI performance score of the nominal run;
- a number w in [0, 1]: w x performance + (1 - w) x robustness.

The search, seeded (the scores are step functions of the knobs, so no derivatives), in the
normalised space u in [0, 1]^d (log knobs by their logarithm): the start; a Latin hypercube over
the controller knobs (the start's trajectory: no optimisation); a Latin hypercube over the
trajectory knobs around the best controller knobs; then a compass (pattern) search from the best
point on every knob, the controller knobs polled first, the step halved when no poll improves,
until the budget or the smallest step. The choice is then evaluated on a second, held-out seed of
the robustness sets (their noise and pulse draws), the start too, so that an overfit to the tuning
seed's draws shows.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pendulum._version import __version__
from pendulum.core._outputs import atomic_write
from pendulum.core._repr import compact_repr
from pendulum.core.mechanism import Mechanism
from pendulum.studies import benchmark as bm
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.swing_up import (
    DEFAULT_Q,
    DEFAULT_R,
    RECOVERY_DEFAULTS,
    SwingUpController,
    swingup_controller,
)

#: the saved file's kind and version (:meth:`BenchmarkTuning.save`)
FORMAT = "pendulum.benchmark_tuning"
VERSION = 1
#: rho_exit_ratio at or above this: never back to the TVLQR (rho_exit = inf)
NEVER_EXIT = 1e4
#: the leaderboards' best published performance scores (the default floor of "robustness")
LEADERBOARD_PERFORMANCE: Mapping[str, float] = {"acrobot": 0.655, "pendubot": 0.682}
#: the trajectory's settings no knob sets by default: the torque weight and the transcription
TRAJECTORY_FIXED: Mapping[str, float] = {"torque": 1.0, "intervals": 100, "substeps": 4}
#: the compass search stops when its step (in the normalised space) is below this
MIN_STEP = 1.0 / 64
TRAJECTORY = "trajectory."
_DERIVED = ("Q_angles", "Q_velocities", "Q_eq_scale", "R_eq_scale", "rho_exit_ratio")
# keywords of swingup_controller a knob cannot be: the model, the arrays the derived knobs set,
# and what the tuning fixes (the benchmark's model 1.1, the rig's limits)
_NOT_KNOBS = ("model", "trajectory", "Q", "Q_eq", "R_eq", "rho_exit", "params", "cost", "torque_limit")
_COST_FIELDS = ("torque", "velocity", "height", "energy", "smoothness", "energy_smoothing")

Progress = Callable[[int, int, float], None]


@dataclass(frozen=True)
class Knob:
    """One tunable setting: its bounds, its scale and its start.

    Parameters
    ----------
    low, high : float
        The bounds, low < high (both > 0 on a log scale).
    log : bool, optional
        Searched by its logarithm (weights, thresholds) or linearly (a duration).
    start : float, optional
        The start value within the bounds; default the middle (geometric on a log scale).
    """

    low: float
    high: float
    log: bool = True
    start: float | None = None

    def __post_init__(self) -> None:
        low, high = float(self.low), float(self.high)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"a knob's bounds must be finite with low < high, got ({self.low}, {self.high})")
        if self.log and not low > 0:
            raise ValueError(f"a log knob's bounds must be > 0, got ({self.low}, {self.high})")
        if self.start is not None and not low <= float(self.start) <= high:
            raise ValueError(f"a knob's start must be within ({low:g}, {high:g}), got {self.start}")

    @property
    def initial(self) -> float:
        """The start value."""
        if self.start is not None:
            return float(self.start)
        return math.sqrt(self.low * self.high) if self.log else 0.5 * (self.low + self.high)

    def unit(self, value: float) -> float:
        """The value in [0, 1] (its logarithm's position for a log knob)."""
        if self.log:
            return (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (value - self.low) / (self.high - self.low)

    def value(self, unit: float) -> float:
        """The value at ``unit`` in [0, 1] (clipped)."""
        u = min(max(float(unit), 0.0), 1.0)
        if u == 1.0:
            return float(self.high)  # exactly the bound (exp(log(high)) may round away from it)
        if self.log:
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))

    def as_dict(self) -> dict[str, Any]:
        return {
            "low": float(self.low),
            "high": float(self.high),
            "log": bool(self.log),
            "start": self.initial,
        }


def default_space(model: str) -> dict[str, Knob]:
    """The default space of a rig: the default controller's settings as the start.

    Parameters
    ----------
    model : str
        ``"acrobot"`` or ``"pendubot"``.

    Returns
    -------
    dict
        Knob name -> Knob.
    """
    name = bm._mechanism(model).name
    settings = bm.DEFAULT_TRAJECTORY[name]
    duration = float(settings["duration"])
    space = {
        "Q_angles": Knob(1.0, 100.0, start=DEFAULT_Q[0]),
        "Q_velocities": Knob(0.1, 10.0, start=DEFAULT_Q[2]),
        "R": Knob(10.0, 1000.0, start=DEFAULT_R),
        "Q_eq_scale": Knob(0.1, 10.0, start=1.0),
        "R_eq_scale": Knob(0.1, 10.0, start=1.0),
        "rho": Knob(0.05, 50.0, start=1.0),
        "trajectory.duration": Knob(duration - 0.5, duration + 1.0, log=False, start=duration),
        "trajectory.velocity": Knob(0.03, 3.0, start=float(settings["velocity"])),
        "trajectory.smoothness": Knob(1.0, 100.0, start=float(settings["smoothness"])),
    }
    recovery = RECOVERY_DEFAULTS.get(name)
    if recovery is None:
        space["rho_exit_ratio"] = Knob(1.5, NEVER_EXIT, start=NEVER_EXIT)
        return space
    # the default controller recovers: start at its gains and exit level, each within a factor 3
    # (the pumping gain keeps its sign: the pendubot's pumps with a negative one); the return level
    # energy_rho follows as min(its default, rho_exit), so no point breaks energy_rho <= rho_exit
    for knob in ("energy_kp", "energy_kd", "energy_ke", "energy_pump_limit"):
        start = float(recovery[knob])
        low, high = sorted((start / 3.0, start * 3.0))
        space[knob] = Knob(low, high, log=start > 0, start=start)
    ratio = float(recovery["rho_exit"]) / space["rho"].initial
    space["rho_exit_ratio"] = Knob(ratio / 3.0, ratio * 3.0, start=ratio)
    return space


def _controller_keywords() -> frozenset[str]:
    return _keywords_of(swingup_controller)


@functools.cache
def _keywords_of(function: Callable[..., Any]) -> frozenset[str]:
    # read once per function (inspect.signature costs ~60 us, and every evaluation checks its knobs)
    return frozenset(
        name
        for name, p in inspect.signature(function).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in _NOT_KNOBS
    )


def check_knob_name(name: object) -> str:
    """``name`` if a knob can have it (see the module), else ValueError naming the known ones.

    Parameters
    ----------
    name : object
        A knob's name.

    Returns
    -------
    str
    """
    known = sorted({*_DERIVED, *_controller_keywords()})
    if isinstance(name, str):
        if name.startswith(TRAJECTORY) and name[len(TRAJECTORY) :] in ("duration", *_COST_FIELDS):
            return name
        if name in known:
            return name
    raise ValueError(
        f"unknown knob {name!r}: a knob is trajectory.duration, trajectory.<SwingUpCost field> "
        f"({', '.join(_COST_FIELDS)}) or one of {known}"
    )


def _space(space: Mapping[str, Any] | None, model: str) -> dict[str, Knob]:
    if space is None:
        return default_space(model)
    if not isinstance(space, Mapping) or not space:
        raise ValueError("space must be a non-empty mapping of knob name -> Knob (or (low, high[, 'log']))")
    out: dict[str, Knob] = {}
    for name, spec in space.items():
        check_knob_name(name)
        if isinstance(spec, Knob):
            out[name] = spec
        elif isinstance(spec, Sequence) and 2 <= len(spec) <= 3 and not isinstance(spec, str):
            scale = spec[2] if len(spec) == 3 else "log"
            if scale not in ("log", "linear"):
                raise ValueError(f"space[{name!r}]: the scale must be 'log' or 'linear', got {scale!r}")
            try:
                out[name] = Knob(float(spec[0]), float(spec[1]), log=scale == "log")
            except (TypeError, ValueError) as error:
                raise ValueError(f"space[{name!r}]: {error}") from None
        else:
            raise ValueError(
                f"space[{name!r}] must be a Knob or (low, high[, 'log' | 'linear']), got {spec!r}"
            )
    # the starts explicit: a saved space says where the search began
    return {k: Knob(v.low, v.high, log=v.log, start=v.initial) for k, v in out.items()}


def check_fixed(fixed: Mapping[str, Any] | None, knobs: Sequence[str] = ()) -> dict[str, Any]:
    """``fixed`` as a dict if each name is a keyword of :func:`pendulum.swingup_controller` (one
    a knob may be, not one of the knobs) with a JSON scalar value, else ValueError.

    Parameters
    ----------
    fixed : mapping or None
        Keyword -> value, held fixed in every evaluation (e.g. a recovery mode switched off).
    knobs : sequence of str, optional
        The tuned knobs' names.

    Returns
    -------
    dict
    """
    out: dict[str, Any] = {}
    keywords = _controller_keywords()
    for name, value in (fixed or {}).items():
        if name not in keywords:
            raise ValueError(f"fixed: {name!r} is not a keyword of swingup_controller a tuning may set")
        if name in knobs:
            raise ValueError(f"fixed: {name!r} is a knob of the space too")
        if value is not None and not isinstance(value, (bool, int, float, str)):
            raise ValueError(f"fixed: {name!r} must be a number, a string, a boolean or None, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"fixed: {name!r} must be finite, got {value!r}")
        out[str(name)] = value
    return out


def _trajectory_settings(model: str, trajectory: Mapping[str, float] | None) -> dict[str, float]:
    """The trajectory's settings no knob overrides: the default's, TRAJECTORY_FIXED, ``trajectory``."""
    settings = {**{k: float(v) for k, v in bm.DEFAULT_TRAJECTORY[model].items()}, **TRAJECTORY_FIXED}
    for name, value in (trajectory or {}).items():
        if name not in ("duration", "intervals", "substeps", *_COST_FIELDS):
            raise ValueError(
                f"trajectory: unknown setting {name!r} (duration, intervals, substeps or a SwingUpCost field)"
            )
        settings[name] = float(value)
    return {k: float(v) for k, v in settings.items()}


def controller_arguments(
    knobs: Mapping[str, float], fixed: Mapping[str, Any] | None = None
) -> tuple[dict[str, float], dict[str, Any]]:
    """The trajectory's settings and :func:`pendulum.swingup_controller`'s keywords that knobs set.

    Parameters
    ----------
    knobs : mapping
        Knob name -> value (see the module for the names).
    fixed : mapping, optional
        Keywords held fixed (``R`` and ``rho`` among them scale ``R_eq_scale`` and ``rho_exit_ratio``).

    Returns
    -------
    (dict, dict)
        The trajectory settings the knobs override (``duration`` and SwingUpCost fields) and the
        controller's keyword arguments.
    """
    trajectory: dict[str, float] = {}
    Q = [float(v) for v in DEFAULT_Q]
    kwargs: dict[str, Any] = dict(fixed or {})
    for name, value in knobs.items():
        check_knob_name(name)
        v = float(value)
        if name.startswith(TRAJECTORY):
            trajectory[name[len(TRAJECTORY) :]] = v
        elif name == "Q_angles":
            Q[0] = Q[1] = v
        elif name == "Q_velocities":
            Q[2] = Q[3] = v
        elif name not in _DERIVED:
            kwargs[name] = v
    kwargs["Q"] = tuple(Q)
    R = float(kwargs.get("R", DEFAULT_R))
    if "Q_eq_scale" in knobs:
        kwargs["Q_eq"] = tuple(float(knobs["Q_eq_scale"]) * q for q in Q)
    if "R_eq_scale" in knobs:
        kwargs["R_eq"] = float(knobs["R_eq_scale"]) * R
    if "rho_exit_ratio" in knobs:
        ratio = float(knobs["rho_exit_ratio"])
        kwargs["rho_exit"] = math.inf if ratio >= NEVER_EXIT else ratio * float(kwargs.get("rho", 1.0))
    return trajectory, kwargs


def _optimised(model: str, settings: Mapping[str, float]) -> Any:
    from pendulum.studies.trajopt import SwingUpCost, optimise_swingup

    cost = SwingUpCost(**{k: v for k, v in settings.items() if k in _COST_FIELDS})
    return optimise_swingup(
        model,
        duration=settings["duration"],
        intervals=int(settings["intervals"]),
        substeps=int(settings["substeps"]),
        cost=cost,
        params=bs.MODEL_1_1,
    )


def build_controller(
    model: str,
    knobs: Mapping[str, float],
    trajectory: Mapping[str, float],
    cache: dict[Any, Any] | None = None,
    fixed: Mapping[str, Any] | None = None,
) -> SwingUpController:
    """The controller of ``knobs``: the trajectory of ``trajectory`` with the knobs' overrides
    (optimised on model 1.1, or taken from ``cache``), then :func:`pendulum.swingup_controller`.

    Parameters
    ----------
    model : str
        ``"acrobot"`` or ``"pendubot"``.
    knobs : mapping
        Knob name -> value.
    trajectory : mapping
        The trajectory's settings (duration, intervals, substeps, SwingUpCost fields).
    cache : dict, optional
        Trajectories by their settings, filled here.
    fixed : mapping, optional
        Further keywords of :func:`pendulum.swingup_controller`, held fixed.

    Returns
    -------
    SwingUpController
    """
    overrides, kwargs = controller_arguments(knobs, fixed)
    settings = {**trajectory, **overrides}
    key = tuple(sorted(settings.items()))
    if cache is not None and key in cache:
        up = cache[key]
    else:
        up = _optimised(model, settings)
        if cache is not None:
            cache[key] = up
    return swingup_controller(model, trajectory=up, params=bs.MODEL_1_1, **kwargs)


@dataclass(frozen=True)
class Scores:
    """The benchmark scores of one controller.

    Attributes
    ----------
    performance : float
        The nominal run's RealAI score (0 when it fails; NaN when no controller was built).
    success : bool
        The nominal run swung up.
    robustness : float
        The mean success fraction of the robustness sets run (the robustness score with all six).
    fractions : dict
        Criterion -> success fraction.
    objective : float
        The tuning's objective (-inf when no controller was built).
    seed : int
        The robustness sets' seed.
    """

    performance: float
    success: bool
    robustness: float
    fractions: dict[str, float]
    objective: float
    seed: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "performance": _number(self.performance),
            "success": self.success,
            "robustness": _number(self.robustness),
            "fractions": {k: _number(v) for k, v in self.fractions.items()},
            "objective": _number(self.objective),
            "seed": self.seed,
        }


def _number(value: float) -> float | str | None:
    """JSON-ready: NaN as null, infinities as strings (json's Infinity is not JSON)."""
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return float(value)


@dataclass(frozen=True)
class BenchmarkTuning:
    """The outcome of :func:`tune_benchmark`: the chosen knobs, their scores, the history.

    Attributes
    ----------
    model : str
        ``"acrobot"`` or ``"pendubot"``.
    knobs : dict
        The chosen knobs, name -> value.
    space : dict
        Name -> :class:`Knob`: the space searched (its starts are the start).
    trajectory : dict
        The trajectory's settings no knob set (duration, intervals, substeps, SwingUpCost fields);
        with the knobs they rebuild the controller (:meth:`controller`).
    fixed : dict
        The other keywords of :func:`pendulum.swingup_controller` the tuning held fixed.
    objective : str
        ``"robustness"``, ``"performance"`` or ``"mix"``.
    weight : float or None
        The mix's w (w x performance + (1 - w) x robustness).
    performance_floor : float or None
        The floor of ``"robustness"``.
    criteria : tuple of str
        The robustness sets run.
    seed, held_out_seed : int
        The robustness sets' tuning seed and the second seed the choice is checked on.
    scores, start_scores : dict
        ``"tuning"`` and ``"held_out"`` -> :class:`Scores` of the choice and of the start (the
        held-out ones absent when the tuning was interrupted).
    history : tuple of dict
        Per evaluation: ``stage``, ``knobs``, ``scores`` (a :class:`Scores` on the tuning seed),
        ``seconds``, ``error`` (why no controller was built, or None).
    budget : int
        The evaluations allowed.
    interrupted : bool
        Ctrl-C stopped the search: the choice is the best so far.
    seconds : float
        The wall time of the tuning [s].
    versions : dict
        The versions of the package (``package``), numpy and casadi it ran with.
    """

    model: str
    knobs: dict[str, float]
    space: dict[str, Knob]
    trajectory: dict[str, float]
    fixed: dict[str, Any]
    objective: str
    weight: float | None
    performance_floor: float | None
    criteria: tuple[str, ...]
    seed: int
    held_out_seed: int
    scores: dict[str, Scores]
    start_scores: dict[str, Scores]
    history: tuple[dict[str, Any], ...]
    budget: int
    interrupted: bool
    seconds: float
    versions: dict[str, str] = field(default_factory=dict)

    def __repr__(self) -> str:
        """The model, objective, scores before and after, evaluations, in <= 200 characters."""
        after, before = self.scores["tuning"], self.start_scores["tuning"]
        parts = [
            repr(self.model),
            f"objective={self.objective!r}",
            f"performance={before.performance:.3f}->{after.performance:.3f}",
            f"robustness={before.robustness:.3f}->{after.robustness:.3f}",
            f"evaluations={len(self.history)}/{self.budget}",
            f"interrupted={self.interrupted}",
        ]
        return compact_repr(type(self).__name__, parts)

    def controller(self) -> SwingUpController:
        """The chosen controller, rebuilt: its trajectory re-optimised (deterministic, a few
        seconds, casadi) from the stored settings and knobs, then its gains.

        Returns
        -------
        SwingUpController
        """
        return build_controller(self.model, self.knobs, self.trajectory, fixed=self.fixed)

    def as_dict(self) -> dict[str, Any]:
        """The JSON content of :meth:`save`."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": self.model,
            "knobs": dict(self.knobs),
            "space": {k: v.as_dict() for k, v in self.space.items()},
            "trajectory": dict(self.trajectory),
            "fixed": dict(self.fixed),
            "params": dict(bs.MODEL_1_1),
            "objective": self.objective,
            "weight": self.weight,
            "performance_floor": self.performance_floor,
            "criteria": list(self.criteria),
            "seed": self.seed,
            "held_out_seed": self.held_out_seed,
            "scores": {k: v.as_dict() for k, v in self.scores.items()},
            "start_scores": {k: v.as_dict() for k, v in self.start_scores.items()},
            "history": [
                {**h, "knobs": dict(h["knobs"]), "scores": h["scores"].as_dict()} for h in self.history
            ],
            "budget": self.budget,
            "interrupted": self.interrupted,
            "seconds": self.seconds,
            "versions": dict(self.versions),
        }

    def save(self, path: str | Path) -> Path:
        """Write the tuning as JSON (versioned), whole or not at all.

        Parameters
        ----------
        path : str or Path
            The file.

        Returns
        -------
        Path
        """
        target = Path(path)
        with atomic_write(target) as handle:
            json.dump(self.as_dict(), handle, indent=1, allow_nan=False)
            handle.write("\n")
        return target


# ----------------------------------------------------------------------------- loading


def _fail(path: str | Path, rule: str) -> ValueError:
    return ValueError(f"{str(path)!r} is not a benchmark tuning: {rule}")


def _read_number(value: Any, where: str, path: str | Path) -> float:
    if value is None:
        return math.nan
    if value in ("inf", "-inf"):
        return math.inf if value == "inf" else -math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(path, f"{where} must be a number, got {value!r}")
    return float(value)


def _finite(value: Any, where: str, path: str | Path) -> float:
    number = _read_number(value, where, path)
    if not math.isfinite(number):
        raise _fail(path, f"{where} must be a finite number, got {value!r}")
    return number


def _read_scores(data: Any, where: str, path: str | Path) -> Scores:
    if not isinstance(data, dict):
        raise _fail(path, f"{where} must be an object")
    try:
        fractions = data["fractions"]
        if not isinstance(fractions, dict) or set(fractions) - set(bm.CRITERIA):
            raise _fail(path, f"{where}.fractions must map robustness criteria to numbers")
        seed = data["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or not isinstance(data["success"], bool):
            raise _fail(path, f"{where}: seed must be an integer and success a boolean")
        return Scores(
            performance=_read_number(data["performance"], f"{where}.performance", path),
            success=data["success"],
            robustness=_read_number(data["robustness"], f"{where}.robustness", path),
            fractions={k: _read_number(v, f"{where}.fractions.{k}", path) for k, v in fractions.items()},
            objective=_read_number(data["objective"], f"{where}.objective", path),
            seed=seed,
        )
    except KeyError as missing:
        raise _fail(path, f"{where} has no {missing}") from None


def load_benchmark_tuning(path: str | Path) -> BenchmarkTuning:
    """A tuning saved by :meth:`BenchmarkTuning.save`, validated.

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    BenchmarkTuning
        Equal to the saved one (the numbers bit for bit).

    Raises
    ------
    ValueError
        Not a tuning file, another version, an unknown model or knob, a knob out of its bounds or
        a value that is not a number (the message names the file and the rule).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ValueError(f"cannot read the benchmark tuning {str(path)!r}: {error.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise _fail(path, f"not JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise _fail(path, f"its format must be {FORMAT!r}")
    if data.get("version") != VERSION:
        raise _fail(path, f"version {data.get('version')!r}, this pendulum reads version {VERSION}")
    try:
        model = data["model"]
        if model not in bm.MODELS:
            raise _fail(path, f"model must be one of {list(bm.MODELS)}, got {model!r}")
        if data["params"] != dict(bs.MODEL_1_1):
            raise _fail(path, f"params must be the benchmark's model 1.1 {dict(bs.MODEL_1_1)}")
        space: dict[str, Knob] = {}
        if not isinstance(data["space"], dict) or not data["space"]:
            raise _fail(path, "space must be a non-empty object")
        for name, spec in data["space"].items():
            try:
                check_knob_name(name)
                if not isinstance(spec, dict) or not isinstance(spec.get("log"), bool):
                    raise ValueError(f"space.{name} needs low, high, log (a boolean), start")
                space[name] = Knob(
                    _finite(spec["low"], f"space.{name}.low", path),
                    _finite(spec["high"], f"space.{name}.high", path),
                    log=spec["log"],
                    start=_finite(spec["start"], f"space.{name}.start", path),
                )
            except (KeyError, ValueError) as error:
                raise _fail(path, f"space.{name}: {error}") from None
        knobs = data["knobs"]
        if not isinstance(knobs, dict) or set(knobs) != set(space):
            raise _fail(path, "knobs must set exactly the knobs of space")
        chosen = {k: _finite(v, f"knobs.{k}", path) for k, v in knobs.items()}
        for name, value in chosen.items():
            if not space[name].low <= value <= space[name].high:
                raise _fail(path, f"knobs.{name} = {value!r} is outside its bounds")
        trajectory_data = data["trajectory"]
        if not isinstance(trajectory_data, dict):
            raise _fail(path, "trajectory must be an object")
        trajectory = {k: _finite(v, f"trajectory.{k}", path) for k, v in trajectory_data.items()}
        try:
            if set(trajectory) != set(_trajectory_settings(model, trajectory)):
                raise ValueError(
                    "trajectory must hold every setting (duration, intervals, substeps, weights)"
                )
        except ValueError as error:
            raise _fail(path, str(error)) from None
        if not isinstance(data["fixed"], dict):
            raise _fail(path, "fixed must be an object")
        try:
            held = check_fixed(data["fixed"], list(space))
        except ValueError as error:
            raise _fail(path, str(error)) from None
        objective = data["objective"]
        if objective not in ("robustness", "performance", "mix"):
            raise _fail(path, f"objective must be robustness, performance or mix, got {objective!r}")
        weight = None if data["weight"] is None else _finite(data["weight"], "weight", path)
        floor = (
            None if data["performance_floor"] is None else _finite(data["performance_floor"], "floor", path)
        )
        criteria = tuple(data["criteria"])
        if not criteria or set(criteria) - set(bm.CRITERIA):
            raise _fail(path, f"criteria must be some of {list(bm.CRITERIA)}")
        seeds = (data["seed"], data["held_out_seed"], data["budget"])
        if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
            raise _fail(path, "seed, held_out_seed and budget must be integers >= 0")
        scores = {k: _read_scores(v, f"scores.{k}", path) for k, v in data["scores"].items()}
        start = {k: _read_scores(v, f"start_scores.{k}", path) for k, v in data["start_scores"].items()}
        if "tuning" not in scores or "tuning" not in start:
            raise _fail(path, "scores and start_scores need their 'tuning' entries")
        history = []
        for i, entry in enumerate(data["history"]):
            if not isinstance(entry, dict) or not isinstance(entry.get("knobs"), dict):
                raise _fail(path, f"history[{i}] must be an object with knobs")
            history.append(
                {
                    "stage": str(entry["stage"]),
                    "knobs": {
                        k: _finite(v, f"history[{i}].knobs.{k}", path) for k, v in entry["knobs"].items()
                    },
                    "scores": _read_scores(entry["scores"], f"history[{i}].scores", path),
                    "seconds": _finite(entry["seconds"], f"history[{i}].seconds", path),
                    "error": None if entry["error"] is None else str(entry["error"]),
                }
            )
        interrupted = data["interrupted"]
        if not isinstance(interrupted, bool):
            raise _fail(path, "interrupted must be a boolean")
        versions = data.get("versions", {})
        return BenchmarkTuning(
            model=model,
            knobs=chosen,
            space=space,
            trajectory=trajectory,
            fixed=held,
            objective=objective,
            weight=weight,
            performance_floor=floor,
            criteria=criteria,
            seed=seeds[0],
            held_out_seed=seeds[1],
            scores=scores,
            start_scores=start,
            history=tuple(history),
            budget=seeds[2],
            interrupted=interrupted,
            seconds=_finite(data["seconds"], "seconds", path),
            versions={str(k): str(v) for k, v in versions.items()} if isinstance(versions, dict) else {},
        )
    except KeyError as missing:
        raise _fail(path, f"it has no {missing}") from None
    except TypeError as error:
        raise _fail(path, f"a value of the wrong type ({error})") from None


# ----------------------------------------------------------------------------- the search


class _Evaluator:
    """The objective of a point, each point evaluated once (cached by its knobs)."""

    def __init__(
        self,
        model: str,
        space: dict[str, Knob],
        trajectory: dict[str, float],
        objective: tuple[str, float | None, float | None],
        criteria: tuple[str, ...],
        seed: int,
        threads: int | None,
        fixed: dict[str, Any],
    ) -> None:
        self.model, self.space, self.trajectory, self.fixed = model, space, trajectory, fixed
        self.objective, self.criteria, self.seed, self.threads = objective, criteria, seed, threads
        self.names = list(space)
        self.trajectories: dict[Any, Any] = {}
        self.history: list[dict[str, Any]] = []
        self.seen: dict[tuple[float, ...], Scores] = {}

    def knobs(self, unit: Sequence[float] | np.ndarray) -> dict[str, float]:
        """The knobs at ``unit``; a coordinate at the start's is the start's value itself, not
        value(unit(start)), which may differ in the last bit: a sample of the controller knobs
        then keeps the start's trajectory (cached) instead of re-optimising a copy of it."""
        out = {}
        for name, u in zip(self.names, unit):
            knob = self.space[name]
            out[name] = knob.initial if u == knob.unit(knob.initial) else knob.value(u)
        return out

    def value(self, performance: float, success: bool, robustness: float) -> float:
        kind, weight, floor = self.objective
        if kind == "performance":
            return performance
        if kind == "mix":
            assert weight is not None
            return weight * performance + (1.0 - weight) * robustness
        assert floor is not None
        if success and performance >= floor:
            return robustness
        return robustness - 1.0 - max(floor - performance, 0.0)

    def scores(self, controller: SwingUpController, seed: int) -> Scores:
        perf = bm.performance_of(self.model, bm.nominal_run(self.model, controller))
        performance = float(perf.score)
        rob = bm.robustness(self.model, controller, seed=seed, criteria=self.criteria, threads=self.threads)
        fractions = {c: float(rob.fractions[c]) for c in self.criteria}
        robustness = float(np.mean(list(fractions.values())))
        value = self.value(performance, perf.success, robustness)
        return Scores(performance, bool(perf.success), robustness, fractions, value, seed)

    def __call__(self, knobs: dict[str, float], stage: str) -> Scores:
        """The knobs' scores on the tuning seed, recorded in the history (KeyboardInterrupt passes)."""
        key = tuple(knobs[n] for n in self.names)
        if key in self.seen:
            return self.seen[key]
        began = time.perf_counter()
        error = None
        try:
            controller = build_controller(self.model, knobs, self.trajectory, self.trajectories, self.fixed)
            scores = self.scores(controller, self.seed)
        except KeyboardInterrupt:
            raise
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as failure:
            # a trajectory IPOPT cannot find, weights without a Riccati solution, a diverged
            # nominal run: the point is the worst, and the search goes on
            error = f"{type(failure).__name__}: {failure}"
            scores = Scores(math.nan, False, math.nan, {}, -math.inf, self.seed)
        self.seen[key] = scores
        self.history.append(
            {
                "stage": stage,
                "knobs": dict(knobs),
                "scores": scores,
                "seconds": time.perf_counter() - began,
                "error": error,
            }
        )
        return scores


def _latin_hypercube(rng: np.random.Generator, count: int, dims: int) -> np.ndarray:
    """``count`` points in [0, 1]^dims, one in each of the count strata of every coordinate."""
    strata = np.stack([rng.permutation(count) for _ in range(dims)], axis=1)
    return (strata + rng.random((count, dims))) / count


def _objective(
    objective: str | float, floor: float | None, model: str
) -> tuple[str, float | None, float | None]:
    if isinstance(objective, str):
        if objective == "performance":
            return "performance", None, None
        if objective == "robustness":
            level = LEADERBOARD_PERFORMANCE[model] if floor is None else float(floor)
            if not math.isfinite(level):
                raise ValueError(f"performance_floor must be finite, got {floor}")
            return "robustness", None, level
        raise ValueError(
            f"objective must be 'robustness', 'performance' or a weight in [0, 1], got {objective!r}"
        )
    if isinstance(objective, bool) or not isinstance(objective, (int, float)) or not 0 <= objective <= 1:
        raise ValueError(
            f"objective must be 'robustness', 'performance' or a weight in [0, 1], got {objective!r}"
        )
    return "mix", float(objective), None


class _Stop(Exception):
    """The budget is spent."""


def tune_benchmark(
    model: str | Mechanism,
    *,
    objective: str | float = "robustness",
    performance_floor: float | None = None,
    space: Mapping[str, Any] | None = None,
    budget: int = 60,
    seed: int = 0,
    held_out_seed: int | None = None,
    criteria: Sequence[str] = bm.CRITERIA,
    trajectory: Mapping[str, float] | None = None,
    fixed: Mapping[str, Any] | None = None,
    start: Mapping[str, float] | None = None,
    progress: Progress | None = None,
    threads: int | None = None,
) -> BenchmarkTuning:
    """Tune the swing-up controller's knobs for the rig's benchmark scores (see the module).

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.
    objective : str or float, optional
        ``"robustness"`` (subject to the performance floor), ``"performance"``, or a weight w in
        [0, 1] of w x performance + (1 - w) x robustness.
    performance_floor : float, optional
        The floor of ``"robustness"``; default the leaderboard's best performance score.
    space : mapping, optional
        Knob name -> :class:`Knob` or (low, high[, "log" | "linear"]); default
        :func:`default_space` of the model.
    budget : int, optional
        The evaluations (one nominal run and one robustness batch each, ~1.5 s; a new trajectory
        a few seconds more), the start included.
    seed : int, optional
        The robustness sets' seed of the tuning, and the search's.
    held_out_seed : int, optional
        The second seed the choice and the start are scored on; default seed + 1.
    criteria : sequence of str, optional
        The robustness sets run (default all six).
    trajectory : mapping, optional
        The trajectory's settings no knob sets (``duration``, ``intervals``, ``substeps``,
        SwingUpCost fields); default the benchmark's default controller's.
    fixed : mapping, optional
        Other keywords of :func:`pendulum.swingup_controller`, held fixed (not knobs), e.g. a
        mode switched off; stored, so that :meth:`BenchmarkTuning.controller` rebuilds the same.
    start : mapping, optional
        Knob name -> start value, overriding the space's starts.
    progress : callable, optional
        ``progress(evaluation, budget, best)`` after each evaluation, best the best objective so far.
    threads : int, optional
        Worker threads of the batch runs.

    Returns
    -------
    BenchmarkTuning
        The best point evaluated (the start if none beats it). After Ctrl-C, the best so far with
        ``interrupted`` True and no held-out scores (the search stops at the evaluation under way).

    Raises
    ------
    ValueError
        An unknown model, knob, objective or criterion; bounds, starts, budget or seeds invalid.
    """
    mech = bm._mechanism(model)
    name = mech.name
    kind = _objective(objective, performance_floor, name)
    knobs_space = _space(space, name)
    if start is not None:
        for knob, value in start.items():
            if knob not in knobs_space:
                raise ValueError(f"start: {knob!r} is not a knob of the space {list(knobs_space)}")
            spec = knobs_space[knob]
            try:
                knobs_space[knob] = Knob(spec.low, spec.high, log=spec.log, start=float(value))
            except ValueError as error:
                raise ValueError(f"start[{knob!r}]: {error}") from None
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget must be an integer >= 1, got {budget!r}")
    for what, given in (("seed", seed), ("held_out_seed", held_out_seed)):
        if given is not None and (isinstance(given, bool) or not isinstance(given, int) or given < 0):
            raise ValueError(f"{what} must be an integer >= 0, got {given!r}")
    other = seed + 1 if held_out_seed is None else held_out_seed
    if other == seed:
        raise ValueError(f"held_out_seed must differ from seed, got {other}")
    sets = tuple(criteria)
    if not sets or set(sets) - set(bm.CRITERIA) or len(set(sets)) != len(sets):
        raise ValueError(f"criteria must be some of {list(bm.CRITERIA)}, each once, got {list(criteria)}")
    settings = _trajectory_settings(name, trajectory)
    held = check_fixed(fixed, list(knobs_space))
    evaluate = _Evaluator(name, knobs_space, settings, kind, sets, seed, threads, held)
    began = time.perf_counter()
    names = evaluate.names
    x0 = np.array([knobs_space[n].unit(knobs_space[n].initial) for n in names])
    start_knobs = {n: knobs_space[n].initial for n in names}
    best: dict[str, Any] = {"unit": x0, "knobs": start_knobs, "scores": None}
    rng = np.random.default_rng(seed)

    def trial(unit: np.ndarray, stage: str, knobs: dict[str, float] | None = None) -> bool:
        """Evaluate a point; True when it beats the best (ties keep the earlier)."""
        if len(evaluate.history) >= budget:
            raise _Stop
        point = evaluate.knobs(unit) if knobs is None else knobs
        evaluated = len(evaluate.history)
        scores = evaluate(point, stage)
        improved = best["scores"] is None or scores.objective > best["scores"].objective
        if improved:
            best.update(unit=np.array(unit, dtype=np.float64), knobs=point, scores=scores)
        if progress is not None and len(evaluate.history) > evaluated:
            progress(len(evaluate.history), budget, float(best["scores"].objective))
        return improved

    outer = [i for i, n in enumerate(names) if n.startswith(TRAJECTORY)]
    inner = [i for i in range(len(names)) if i not in outer]
    interrupted = False
    try:
        trial(x0, "start", start_knobs)
        # global stages: the controller knobs on the start's trajectory (cheap), then the
        # trajectory's around the best controller knobs (an optimisation each)
        for level, share, stage in ((inner, 0.3, "controller sample"), (outer, 0.15, "trajectory sample")):
            count = int(share * budget) if level else 0
            if count:
                centre = best["unit"].copy()
                for row in _latin_hypercube(rng, count, len(level)):
                    point = centre.copy()
                    point[level] = row
                    trial(point, stage)
        # the compass search from the best point
        step = 0.25
        while step >= MIN_STEP:
            improved = False
            for i in [*inner, *outer]:
                for sign in (1.0, -1.0):
                    point = best["unit"].copy()
                    point[i] = min(max(point[i] + sign * step, 0.0), 1.0)
                    if point[i] != best["unit"][i] and trial(point, f"pattern {step:g}"):
                        improved = True
                        break
            if not improved:
                step /= 2
    except _Stop:
        pass
    except KeyboardInterrupt:
        interrupted = True
        if best["scores"] is None:
            raise  # not even the start was scored: nothing to return
    scores = {"tuning": best["scores"]}
    before = {"tuning": evaluate.history[0]["scores"]}
    if not interrupted:
        try:
            # the choice and the start on the held-out draws (their trajectories are cached)
            for knobs, into in ((best["knobs"], scores), (start_knobs, before)):
                controller = build_controller(name, knobs, settings, evaluate.trajectories, held)
                into["held_out"] = evaluate.scores(controller, other)
        except KeyboardInterrupt:
            interrupted = True
            scores.pop("held_out", None)
            before.pop("held_out", None)
    import importlib.metadata

    return BenchmarkTuning(
        model=name,
        knobs=dict(best["knobs"]),
        space=knobs_space,
        trajectory=settings,
        fixed=held,
        objective=kind[0],
        weight=kind[1],
        performance_floor=kind[2],
        criteria=sets,
        seed=seed,
        held_out_seed=other,
        scores=scores,
        start_scores=before,
        history=tuple(evaluate.history),
        budget=budget,
        interrupted=interrupted,
        seconds=time.perf_counter() - began,
        versions={
            "package": __version__,
            "numpy": np.__version__,
            "casadi": importlib.metadata.version("casadi"),
        },
    )
