"""Monte Carlo over plant parameters on the batch engine: the controller fixed, the plant drawn.

``monte_carlo(n, {"m": "uniform:0.08:0.12", "b": "normal:5e-3:1e-3"})`` draws n plant parameter
sets, simulates each under one controller (its gains and its model of the plant fixed at the
nominal values unless given) and returns the distributions of the rms tracking error, of max |tau|
and which samples lost tracking. Summaries only: a run of 10^6 samples peaks at ~170 MiB
(``bench/run.py --only montecarlo``).

Sampling (reproducible bit for bit for a seed, on one NumPy version): each parameter has its own
stream, ``Generator(PCG64(SeedSequence(seed, spawn_key=(i,))))`` with i its index in the model's
parameter list, so varying a second parameter leaves the first one's samples unchanged.

- ``uniform:LO:HI``: LO + (HI - LO) U, U uniform on [0, 1), kept in [LO, HI]; LO itself must obey
  the parameter's rule (> 0, or >= 0 for a friction), so every sample does.
- ``normal:MEAN:STD``: MEAN + STD Z, Z standard normal, truncated to the physical range by
  rejection: a draw that breaks the parameter's rule is drawn again (no clipping, so no mass piles
  up at the bound). MEAN must obey the rule, so at least half the draws are kept.

Lost tracking, in the words of the batch engine and of :func:`pendulum.robustness_map`: a sample
loses tracking when it diverged (left the engine's bound, a metric overflowed, or its dt is outside
RK4's stability region for its plant: no result is returned for it) or when max |e| over
t >= metric_after exceeds tolerance. The defaults differ from the robustness map's (min(5 s, T) and
the reference's amplitude, 0.1 rad), for this scenario: metric_after = T / 2 (2.5 s of the 5 s
horizon; min(5 s, T) would leave only the last step), tolerance = 0.05 rad, half the amplitude of
the paper's reference: an error that large is no longer tracking it. With the exact model, the
max |e| after 2.5 s is 0.010 rad with gain set 1 and 0.030 rad with set 2.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core import _engine
from pendulum.core._checks import (
    RULES,
    finite_array,
    finite_scalar,
    gains_rows,
    positive_int,
    scalar_with_rule,
    shown,
)
from pendulum.core._outputs import atomic_write
from pendulum.core._repr import compact_repr, shape_text
from pendulum.core.backends import check_model
from pendulum.core.mechanism import mechanism
from pendulum.core.reference import PAPER_REFERENCE
from pendulum.core.scenario import Scenario
from pendulum.studies._parameters import SECTION_IV_WEIGHTS
from pendulum.studies._settings import recorded, study_scenario

if TYPE_CHECKING:
    from distributed import Client

Array = NDArray[np.float64]
#: Summaries of 10^7 samples are ~1 GiB with their inputs and take ~20 min on 2 cores (T = 5 s).
MAX_SAMPLES = 10**7
MAX_SEED = 2**64 - 1
#: The issue's horizon; x0 = 0, the paper's reference and dt = 1 ms are the paper's scenario.
T_FINAL = 5.0
DT = 1e-3
TOLERANCE = 0.05  # rad: half the amplitude of the paper's reference
PERCENTILES = (5, 50, 95, 99)
#: A normal's mean obeys the rule, so a draw is kept with probability >= 1/2: 10^7 samples need
#: ~25 rounds, and 200 are reached with probability below 10^7 / 2^200.
MAX_REJECTION_ROUNDS = 200
#: A normal's draws are refused unless mean +- this many std is finite: a standard normal beyond
#: it has probability 1.5e-23, so no draw overflows (rejection would silently truncate there).
NORMAL_REACH = 10.0
SCHEMA = "pendulum.montecarlo/1"
_DISTURBANCE = (
    "the benchmark's disturbances act with a state-feedback law or an open-loop torque, not with the "
    "computed-torque law monte_carlo runs"
)
#: The Scenario settings monte_carlo cannot honour, and why (every other one is passed on).
REFUSED = {
    "reference": "its tolerance (0.05 rad) is set for the paper's reference, tracked on every joint",
    "record_every": "a Monte Carlo keeps summaries only (10^6 recorded samples would not fit in memory)",
    "torque": "it runs one fixed controller K: an open-loop torque has none",
    "torque_noise_std": _DISTURBANCE,
    "torque_factor": _DISTURBANCE,
    "delay": _DISTURBANCE,
    "pulses": _DISTURBANCE,
    "trajectory_offset": "its samples are numbered from 0 (sample i is drawn and keyed as i)",
}
#: The settings written in the result's scenario record when given (a default run's is unchanged).
RECORDED = ("control_period", "tau_max", "noise_std", "divergence_bound")
#: The metrics summarised and drawn, with their units.
METRICS = {"rms_error": "rad", "max_abs_torque": "N*m", "max_abs_error_after": "rad"}


def _physical(values: Array, rule: str) -> NDArray[np.bool_]:
    """Where ``values`` obey a parameter's rule ("positive", "nonnegative"); finite in any case."""
    finite = np.isfinite(values)  # a normal's draw may overflow to inf
    if rule == "positive":
        return finite & (values > 0)
    if rule == "nonnegative":
        return finite & (values >= 0)
    return finite  # pragma: no cover - every generated parameter has one of the rules


@dataclass(frozen=True)
class Uniform:
    """Uniform on [lo, hi]; lo == hi draws that value every time."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo, hi = finite_scalar("lo", self.lo), finite_scalar("hi", self.hi)
        if lo > hi:
            raise ValueError(f"uniform needs lo <= hi, got lo = {lo:g} > hi = {hi:g}")
        if not math.isfinite(hi - lo):
            raise ValueError(f"uniform: hi - lo must be finite, got [{lo:g}, {hi:g}]")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def check(self, name: str, rule: str) -> None:
        if not _physical(np.array(self.lo), rule):
            raise ValueError(f"{name} ~ {self.text()}: lo must be {RULES[rule]} ({name} is {rule})")

    def draw(self, rng: np.random.Generator, n: int, rule: str) -> Array:
        values = self.lo + (self.hi - self.lo) * rng.random(n)
        return np.minimum(values, self.hi, out=values)  # the product may round up past hi

    def text(self) -> str:
        return f"uniform:{self.lo!r}:{self.hi!r}"

    def as_dict(self) -> dict[str, object]:
        return {"kind": "uniform", "lo": self.lo, "hi": self.hi, "text": self.text()}


@dataclass(frozen=True)
class Normal:
    """Normal(mean, std) truncated to the parameter's physical range by rejection; std = 0 draws the mean."""

    mean: float
    std: float

    def __post_init__(self) -> None:
        mean, std = finite_scalar("mean", self.mean), scalar_with_rule("std", self.std, "nonnegative")
        if not math.isfinite(abs(mean) + NORMAL_REACH * std):
            raise ValueError(
                f"normal: |mean| + {NORMAL_REACH:g} std must be finite (<= 1.8e308) so that no draw "
                f"overflows, got mean = {mean:g}, std = {std:g}"
            )
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "std", std)

    def check(self, name: str, rule: str) -> None:
        if not _physical(np.array(self.mean), rule):
            raise ValueError(
                f"{name} ~ {self.text()}: mean must be {RULES[rule]} ({name} is {rule}; draws are "
                "truncated there by rejection)"
            )

    def draw(self, rng: np.random.Generator, n: int, rule: str) -> Array:
        values = self.mean + self.std * rng.standard_normal(n)
        for _ in range(MAX_REJECTION_ROUNDS):
            redo = np.flatnonzero(~_physical(values, rule))
            if redo.size == 0:
                return values
            values[redo] = self.mean + self.std * rng.standard_normal(redo.size)
        raise RuntimeError(f"normal({self.mean:g}, {self.std:g}): rejection did not end")  # pragma: no cover

    def text(self) -> str:
        return f"normal:{self.mean!r}:{self.std!r}"

    def as_dict(self) -> dict[str, object]:
        return {"kind": "normal", "mean": self.mean, "std": self.std, "text": self.text()}


Distribution = Uniform | Normal
DistributionLike = Distribution | str
_KINDS: dict[str, tuple[type[Uniform] | type[Normal], str]] = {
    "uniform": (Uniform, "LO:HI"),
    "normal": (Normal, "MEAN:STD"),
}


def parse_distribution(text: str, name: str = "distribution") -> Distribution:
    """``uniform:LO:HI`` or ``normal:MEAN:STD`` (numbers as Python floats read them, finite)."""
    if not isinstance(text, str):
        raise ValueError(f"{name} must be a Uniform, a Normal or a string, got {shown(text)}")
    kind, *numbers_ = text.strip().split(":")
    forms = " or ".join(f"{k}:{f}" for k, (_, f) in _KINDS.items())
    if kind.lower() not in _KINDS or len(numbers_) != 2:
        raise ValueError(f"{name} must be {forms}, got {text!r}")
    cls, _ = _KINDS[kind.lower()]
    values = []
    for part in numbers_:
        try:
            values.append(float(part))
        except ValueError:
            raise ValueError(f"{name}: {part!r} is not a number in {text!r}") from None
    try:
        return cls(*values)
    except ValueError as error:
        raise ValueError(f"{name}: {error} in {text!r}") from None


def _seed(value: Any) -> int:
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"seed must be an integer, got {shown(value)}")
    if not 0 <= int(value) <= MAX_SEED:
        raise ValueError(f"seed must be in [0, 2^64 - 1], got {shown(value)}")
    return int(value)


def _distributions(model: str, value: Mapping[str, DistributionLike] | None) -> dict[str, Distribution]:
    """The varied parameters in the model's order, each distribution parsed and checked against its rule."""
    if value is None:
        return {}
    rules = mechanism(model).rules
    if not isinstance(value, Mapping):
        raise ValueError(f"distributions must be a mapping of parameter names {list(rules)} to distributions")
    unknown = [k for k in value if k not in rules]
    if unknown:
        raise ValueError(f"distributions: {model} has no parameter {shown(unknown[0])}; it has {list(rules)}")
    result: dict[str, Distribution] = {}
    for name in rules:
        if name not in value:
            continue
        given = value[name]
        dist = given if isinstance(given, (Uniform, Normal)) else parse_distribution(given, name)
        dist.check(name, rules[name])
        result[name] = dist
    return result


def sample_parameters(
    n: int,
    distributions: Mapping[str, DistributionLike] | None,
    *,
    seed: int = 0,
    model: str = DEFAULT_MODEL,
) -> dict[str, Array]:
    """n draws of each varied parameter, (n,) each, by the rules of the module docstring."""
    name = _model_name(model)
    count = positive_int("n", n, MAX_SAMPLES)
    root = _seed(seed)
    dists = _distributions(name, distributions)
    return _draw(name, count, root, dists)


def _draw(model: str, n: int, seed: int, dists: Mapping[str, Distribution]) -> dict[str, Array]:
    rules = mechanism(model).rules
    index = {name: i for i, name in enumerate(rules)}
    samples = {}
    for name, dist in dists.items():
        stream = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index[name],))))
        samples[name] = dist.draw(stream, n, rules[name])
    return samples


def _model_name(model: object) -> str:
    return check_model(model)  # a KeyError (UnknownName) listing the models


def statistics(values: Array) -> dict[str, Any]:
    """count, mean, std (ddof 1; None below 2), min, max and percentiles of the finite values.

    The mean and std are computed on the values scaled by a power of two near their largest
    magnitude, so that a sum of values up to 1.8e308 does not overflow; the scaling is exact, so
    for ordinary values they are bit for bit those of the unscaled formulas (values below 2^-1074
    times the largest, which it flushes to 0, change neither by a rounding). Each is finite: the
    std of values of one sign is below the largest of them. The percentiles interpolate between
    two values, which for values of one sign cannot overflow.
    """
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {"count": 0, "mean": None, "std": None, "min": None, "max": None,
                "percentiles": {str(p): None for p in PERCENTILES}}  # fmt: skip
    largest = float(np.max(np.abs(finite)))
    scale = math.ldexp(1.0, math.frexp(largest)[1] - 1) if largest > 0 else 1.0  # <= largest
    with np.errstate(under="ignore"):
        scaled = finite / scale  # in [-2, 2]
    points = np.percentile(finite, PERCENTILES)
    return {
        "count": int(finite.size),
        "mean": float(np.mean(scaled)) * scale,
        "std": float(np.std(scaled, ddof=1)) * scale if finite.size > 1 else None,
        "min": float(finite.min()),
        "max": float(finite.max()),
        "percentiles": {str(p): float(v) for p, v in zip(PERCENTILES, points)},
    }


@dataclass(frozen=True)
class MonteCarloResult:
    """N samples of the plant under one controller: what was drawn, and each sample's summaries.

    Attributes
    ----------
    model : str
        The model simulated.
    seed : int
        The seed of the draws (and of any measurement noise).
    distributions : dict of str to Distribution
        The varied parameters' distributions; the others are nominal.
    nominal, controller : dict of str to float
        The plant's nominal parameters and the controller's model of the plant.
    K : ndarray (n, 2)
        The gains, a row [K1_i, K2_i] per joint.
    weights : dict or None
        Q1, Q2, R when K came from eq. (16).
    samples : dict of str to ndarray (N,)
        The drawn values of each varied parameter.
    rms_error, max_abs_torque, max_abs_error_after : ndarray (N,)
        Each sample's summaries [rad, N m, rad]; NaN where it diverged.
    diverged, unstable_step, lost : ndarray of bool (N,)
        Diverged (including unstable_step), dt outside RK4's region, and diverged or
        max_abs_error_after above ``tolerance``.
    scenario : dict
        The run settings (x0, reference, t_final, dt, and any other given).
    metric_after : float
        The time [s] from which max_abs_error_after counts.
    tolerance : float
        The tracking tolerance [rad] of ``lost``.
    """

    model: str
    seed: int
    distributions: dict[str, Distribution]  # the varied parameters; the others are nominal
    nominal: dict[str, float]  # the plant's nominal parameters (the model's defaults unless plant= says)
    controller: dict[str, float]  # the controller's model of the plant
    K: Array  # (n_joints, 2) rows [K1_i, K2_i]
    weights: dict[str, object] | None  # Q1, Q2, R when K came from eq. (16)
    samples: dict[str, Array]  # (N,) of each varied parameter
    rms_error: Array  # (N,) rad; NaN where diverged
    max_abs_torque: Array  # (N,) N*m; NaN where diverged
    max_abs_error_after: Array  # (N,) rad, max |e| over t >= metric_after; NaN where diverged
    diverged: NDArray[np.bool_]  # (N,) includes unstable_step
    unstable_step: NDArray[np.bool_]  # (N,) dt outside RK4's stability region for this sample
    lost: NDArray[np.bool_]  # (N,) diverged, or max_abs_error_after > tolerance
    scenario: dict[str, object]  # x0, reference, t_final, dt
    metric_after: float  # s: max_abs_error_after counts from the first step at or after it
    tolerance: float  # rad

    def __len__(self) -> int:
        return int(self.lost.size)

    def __repr__(self) -> str:
        """The model, the number of samples, the fraction lost, the gains' shape and the varied
        parameters, in <= 200 characters (everything is in :meth:`to_dict`)."""
        parts = [
            repr(self.model),
            f"n={len(self)}",
            f"seed={self.seed}",
            f"fraction_lost={self.fraction_lost:.4g}",
            f"K={shape_text(self.K)}",
            *(f"{name}~{dist.text()}" for name, dist in self.distributions.items()),
        ]
        return compact_repr(type(self).__name__, parts)

    @property
    def fraction_lost(self) -> float:
        return float(np.count_nonzero(self.lost)) / len(self)

    def metric(self, name: str) -> Array:
        """One of METRICS by name, (N,)."""
        if name not in METRICS:
            raise ValueError(f"metric must be one of {list(METRICS)}, got {shown(name)}")
        values: Array = getattr(self, name)
        return values

    def to_dict(self) -> dict[str, Any]:
        """The JSON summary: what was run, the counts, and statistics of every metric and sample."""
        n = len(self)
        diverged = int(np.count_nonzero(self.diverged))
        return {
            "schema": SCHEMA,
            "model": self.model,
            "n": n,
            "seed": self.seed,
            "sampling": (
                "numpy PCG64, one stream per parameter: SeedSequence(seed, spawn_key=(i,)), i its index "
                "in parameter order; uniform: lo + (hi - lo) U in [lo, hi]; normal: mean + std Z, "
                "truncated to the parameter's rule (> 0, or >= 0) by rejection"
            ),
            "numpy": np.__version__,
            "distributions": {name: d.as_dict() for name, d in self.distributions.items()},
            "nominal": self.nominal,
            "controller": {"K": self.K.tolist(), "weights": self.weights, "model": self.controller},
            "scenario": self.scenario,
            "lost_tracking": {
                "definition": "diverged (left the bound, a metric overflowed, or dt outside RK4's "
                "stability region), or max |e| over t >= metric_after above tolerance",
                "metric_after": self.metric_after,
                "tolerance": self.tolerance,
            },
            "counts": {
                "samples": n,
                "lost": int(np.count_nonzero(self.lost)),
                "diverged": diverged,
                "unstable_step": int(np.count_nonzero(self.unstable_step)),
            },
            "fraction_lost": self.fraction_lost,
            "fraction_diverged": diverged / n,
            "metrics": {
                name: {"unit": unit, "over": "samples that did not diverge", **statistics(self.metric(name))}
                for name, unit in METRICS.items()
            },
            "parameter_samples": {name: statistics(values) for name, values in self.samples.items()},
        }

    def save_npz(self, path: str | Path) -> Path:
        """Every sample: the varied parameters (``param_<name>``), the metrics and the flags.

        ``path`` is replaced only once the whole file is written: a full disk leaves the old
        file, or none, and an OSError naming the path.
        """
        target = Path(path)
        arrays: dict[str, Any] = {
            "seed": np.uint64(self.seed),
            **{f"param_{name}": values for name, values in self.samples.items()},
            **{name: self.metric(name) for name in METRICS},
            "diverged": self.diverged,
            "unstable_step": self.unstable_step,
            "lost": self.lost,
        }
        with atomic_write(target, "wb") as handle:  # a path without .npz stays as given
            np.savez_compressed(handle, **arrays)
        return target


def _gains(
    model: str, dof: int, K: ArrayLike | None, weights: tuple[Any, Any, Any] | None
) -> tuple[Array, dict[str, object] | None]:
    """K (dof, 2): given, or eq. (16) of the weights (Q1, Q2, R; default section IV's first set) on
    every joint."""
    if K is not None:
        if weights is not None:
            raise ValueError("give K or the weights Q1, Q2, R, not both")
        return gains_rows(K, dof), None
    chosen = SECTION_IV_WEIGHTS[0] if weights is None else weights
    gains = mechanism(model).lq_gains(*chosen)
    shown_weights = {key: finite_array(key, value).tolist() for key, value in zip(("Q1", "Q2", "R"), chosen)}
    return gains, shown_weights


def _weights(
    Q1: Any,
    Q2: Any,
    R: Any,
    weights: Any,  # noqa: N803 - the paper's symbols
) -> tuple[Any, Any, Any] | None:
    """(Q1, Q2, R) from the keywords, or from the deprecated ``weights=(Q1, Q2, R)``; None: none given."""
    given = {name: value for name, value in (("Q1", Q1), ("Q2", Q2), ("R", R)) if value is not None}
    if weights is not None:
        warnings.warn(
            "monte_carlo(weights=(Q1, Q2, R)) is deprecated: pass Q1=, Q2=, R=",
            DeprecationWarning,
            stacklevel=3,
        )
        if given:
            raise ValueError(f"give the weights as Q1, Q2, R or as weights=, not both (got {sorted(given)})")
        if not isinstance(weights, (tuple, list)) or len(weights) != 3:
            raise ValueError(f"weights must be (Q1, Q2, R), got {shown(weights)}")
        return tuple(weights)  # type: ignore[return-value]
    if not given:
        return None
    missing = [name for name in ("Q1", "Q2", "R") if name not in given]
    if missing:
        raise ValueError(f"give all three weights Q1, Q2, R, or none; missing {', '.join(missing)}")
    return Q1, Q2, R


def monte_carlo(
    n: int,
    distributions: Mapping[str, DistributionLike] | None = None,
    *,
    K: ArrayLike | None = None,
    Q1: ArrayLike | None = None,  # noqa: N803 - the paper's symbols
    Q2: ArrayLike | None = None,  # noqa: N803
    R: ArrayLike | None = None,  # noqa: N803
    weights: tuple[Any, Any, Any] | None = None,
    model: str = DEFAULT_MODEL,
    controller: Mapping[str, float] | None = None,
    plant: Mapping[str, float] | None = None,
    tolerance: float = TOLERANCE,
    scenario: Scenario | None = None,
    seed: int | None = None,
    x0: ArrayLike | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    metric_after: float | None = None,
    threads: int | None = None,
    progress: _engine.Progress | None = None,
    client: Client | None = None,
) -> MonteCarloResult:
    """Simulate n plant parameter sets drawn from ``distributions`` under one fixed controller.

    Every argument is checked before anything is drawn or allocated (``tau_max``, ``noise_std``
    and ``divergence_bound`` by the batch, after the draw and before any run); Ctrl-C stops the run.

    Parameters
    ----------
    n : int
        The number of samples, 1 .. 10^7.
    distributions : mapping of str to Uniform, Normal or str, optional
        Parameter name -> ``Uniform(lo, hi)``, ``Normal(mean, std)`` or the strings
        ``"uniform:LO:HI"``, ``"normal:MEAN:STD"`` (see the module docstring for how they are
        drawn). Parameters not named stay at their nominal value (``plant``).
    K : array_like, optional
        The gains, (n_joints, 2) (or (2,) for one joint). Or give the weights instead:
    Q1, Q2, R : array_like, optional
        The weights of eq. (16) on every joint (scalars, or one per joint); all three or none.
        Without K and weights: section IV's first set, Q1 = Q2 = 20, R = 1.
    weights : (Q1, Q2, R), optional
        Deprecated spelling of ``Q1=, Q2=, R=`` (a DeprecationWarning).
    model : str
        Any of :func:`pendulum.mechanisms` (run by ``mechanism(model).simulate_batch``); default
        the package's default model.
    controller : mapping of str to float, optional
        The controller's model of the plant; missing names take the model's defaults (not
        ``plant``'s).
    plant : mapping of str to float, optional
        The plant's nominal parameters (missing names: the model's defaults), which the
        parameters not drawn keep; e.g. ``pendulum.load_parameters(file)``.
    tolerance : float
        A sample lost tracking when it diverged or its max |e| over t >= metric_after is above
        tolerance [rad] (default 0.05 rad).
    scenario : Scenario, optional
        The run settings, documented in :class:`pendulum.Scenario`; without one: x0 = rest,
        t_final = 5 s, dt = 1 ms, seed 0. ``seed`` seeds the draws (and the measurement noise,
        if any); ``metric_after`` None is t_final / 2 here; ``x0`` is one state for every
        sample; ``control_period``, ``tau_max``, ``noise_std``, ``divergence_bound``,
        ``progress`` (in trajectory-steps), ``threads``, ``client`` (bit for bit the local
        result) and ``chunk_size`` are passed on to the batch. Refused (ValueError naming the
        setting and the reason): ``reference`` (the tolerance is set for the paper's reference,
        tracked on every joint), ``record_every`` (summaries only), an open-loop ``torque``,
        the benchmark's disturbances and ``trajectory_offset`` (see ``REFUSED``).
    seed, x0, t_final, dt, metric_after, threads, progress, client : optional
        Settings of :class:`pendulum.Scenario` given as keywords: each one given (not None)
        overrides ``scenario``'s.

    Returns
    -------
    MonteCarloResult
        What was drawn and each sample's summaries.

    Raises
    ------
    UnknownName
        A KeyError listing the models, for a model that does not exist.
    ValueError
        An argument that breaks its rule (named in the message).
    """
    s = study_scenario(
        "monte_carlo",
        scenario,
        {
            "seed": seed,
            "x0": x0,
            "t_final": t_final,
            "dt": dt,
            "metric_after": metric_after,
            "threads": threads,
            "progress": progress,
            "client": client,
        },
        REFUSED,
        t_final=T_FINAL,
        dt=DT,
    )
    name = _model_name(model)
    count = positive_int("n", n, MAX_SAMPLES)
    root = _seed(s.seed)
    dists = _distributions(name, distributions)
    mech = mechanism(name)
    gains, shown_weights = _gains(name, mech.dof, K, _weights(Q1, Q2, R, weights))
    ctrl = mech.params(controller, "controller")
    if ctrl.ndim != 1:
        raise ValueError("controller: one fixed controller: give one value per parameter")
    nominal_row = mech.params(plant, "plant")
    if nominal_row.ndim != 1:
        raise ValueError("plant: one nominal plant: give one value per parameter")
    nx = 2 * mech.dof
    start = np.zeros(nx) if s.x0 is None else finite_array("x0", s.x0, nx).copy()
    if start.ndim != 1:
        raise ValueError(f"x0 must have shape ({nx},): every sample starts from one state, got {start.shape}")
    horizon = finite_scalar("t_final", s.t_final)
    after = horizon / 2 if s.metric_after is None else finite_scalar("metric_after", s.metric_after)
    if not 0 <= after <= horizon:
        raise ValueError(f"metric_after must be in [0, t_final = {horizon:g}], got {after:g}")
    threshold = scalar_with_rule("tolerance", tolerance, "positive")
    grid = _engine.time_grid(horizon, s.dt, s.control_period, None, after)
    _engine.check_size(count, grid, tabulated=False, shape=_engine.layout(name))

    samples = _draw(name, count, root, dists)
    nominal = dict(zip(mech.parameter_names, nominal_row.tolist()))
    batch = mech.simulate_batch(
        s.with_(x0=start, t_final=horizon, metric_after=after, seed=root),
        K=gains,
        plant={**nominal, **samples},
        controller=dict(zip(mech.parameter_names, ctrl.tolist())),
        n=count,
    )
    lost = batch.diverged | (batch.max_abs_error_after > threshold)
    return MonteCarloResult(
        model=name,
        seed=root,
        distributions=dists,
        nominal=nominal,
        controller=dict(zip(mech.parameter_names, ctrl.tolist())),
        K=gains,
        weights=shown_weights,
        samples=samples,
        rms_error=batch.rms_error,
        max_abs_torque=batch.max_abs_torque,
        max_abs_error_after=batch.max_abs_error_after,
        diverged=batch.diverged,
        unstable_step=batch.unstable_step,
        lost=lost,
        scenario={
            "x0": start.tolist(),
            "reference": {
                "joints": "every joint",
                "amplitude": PAPER_REFERENCE.amplitude,
                "angular_frequency": PAPER_REFERENCE.angular_frequency,
                "phase": PAPER_REFERENCE.phase,
                "offset": PAPER_REFERENCE.offset,
            },
            "t_final": grid.t_final,
            "dt": grid.dt,
            **recorded(s, RECORDED),
        },
        metric_after=grid.metric_from_step * grid.dt,
        tolerance=threshold,
    )
