"""Robustness maps: the closed loop simulated over a grid of two model-error ratios.

Each point of the map is one trajectory of :func:`pendulum.simulate_batch` whose controller
believes p^_x = r_x p_x and p^_y = r_y p_y (every other parameter exact) while the plant is p,
over the paper's scenario by default (x0 = 0, T = 10 s, dt = 1 ms, theta_d = 0.1 cos(pi t / 2)).
Beside the simulated metrics each point carries the derived a1 and a0 of the loop linearised at
rest (``equations.md``, M.a1, M.a0), so the map shows the derived stability boundary
(a1 = 0 and a0 = 0) over what the simulation did.

Criteria, per point:
- diverged: the engine flagged the run (the state left the divergence bound, a metric overflowed,
  or dt is outside RK4's stability region for that loop); its metrics are NaN, never a result;
- lost tracking: not diverged, but max |e| from ``metric_after`` on exceeds ``tolerance``,
  by default the reference's amplitude (0.1 rad for the paper's): the loop then tracks no better
  than a pendulum left hanging at the reference's offset would. A tighter band is a choice: with
  5e-3 rad (5 % of the amplitude) almost every mismatch of a few percent loses tracking, since
  the error the mismatch drives grows with |1 - r| long before the loop goes unstable.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core import _engine
from pendulum.core._checks import finite_array, gains_rows, low_high, positive_int, scalar_with_rule
from pendulum.core._outputs import atomic_write, write_text
from pendulum.core._repr import compact_repr
from pendulum.core.backends import evaluate, get_backend, metadata
from pendulum.core.mechanism import mechanism
from pendulum.core.reference import PAPER_REFERENCE, Sinusoid
from pendulum.core.scenario import Scenario
from pendulum.studies._parameters import parameter_values
from pendulum.studies._settings import recorded, study_scenario

if TYPE_CHECKING:  # dask is imported by a run on a cluster
    from distributed import Client

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: The map is of the package's default model (one coordinate: its derived a1, a0 at rest).
MODEL = DEFAULT_MODEL
NAMES: tuple[str, ...] = tuple(row[0] for row in metadata(MODEL).PARAMETERS)
_RULES = {row[0]: row[3] for row in metadata(MODEL).PARAMETERS}
#: Default axes: ratios p^/p of each parameter (the friction axis may start at 0: b^ = 0 ignores it).
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "m": (0.5, 1.5),
    "L": (0.5, 1.5),
    "g": (0.5, 1.5),
    "b": (0.0, 5.0),
}
DEFAULT_SIZE = (256, 256)
#: At most this many points along an axis (2048^2 = 4.2e6 trajectories, ~0.5 GiB of rows and results).
MAX_AXIS = 2048
#: The top of the colour scale [rad]: one revolution.
COLOUR_CAP = 2 * np.pi
_DISTURBANCE = (
    "the benchmark's disturbances act with a state-feedback law or an open-loop torque, not with the "
    "computed-torque loop the map is of"
)
#: The Scenario settings robustness_map cannot honour, and why (every other one is passed on).
REFUSED = {
    "record_every": "a map keeps summaries only (4.2e6 recorded trajectories would not fit in memory)",
    "torque": "it maps the closed loop of K: an open-loop torque has no controller to mismatch",
    "torque_noise_std": _DISTURBANCE,
    "torque_factor": _DISTURBANCE,
    "delay": _DISTURBANCE,
    "pulses": _DISTURBANCE,
    "trajectory_offset": "its points are numbered from 0 (point i is keyed as i)",
}
#: The settings written in the map's scenario record when given (a default map's is unchanged).
RECORDED = ("control_period", "tau_max", "noise_std", "seed", "divergence_bound")
#: The fine grid of the derived boundary curves, per axis.
BOUNDARY_POINTS = 512


@dataclass(frozen=True)
class RobustnessMap:
    """A simulated map over (x ratio, y ratio); every 2-D array is (len(y_ratios), len(x_ratios)).

    Attributes
    ----------
    x_parameter, y_parameter : str
        The parameters on the axes; the controller's value is ratio x the plant's.
    x_ratios, y_ratios : ndarray
        The ratios controller / plant on each axis.
    K : ndarray (2,)
        The gains [K1, K2].
    plant : dict of str to float
        The plant's parameters.
    rms_error, max_abs_error_after : ndarray
        sqrt((1/T) int e^2 dt) and max |e| after metric_after [rad]; NaN where diverged.
    diverged, lost_tracking : ndarray of bool
        Diverged; not diverged but max |e| after metric_after above the tolerance.
    a1, a0 : ndarray
        The derived coefficients of the loop linearised at rest: stable iff a1 > 0 and a0 > 0.
    scenario : dict
        x0, reference, t_final, dt, metric_after, tolerance.
    """

    x_parameter: str
    y_parameter: str
    x_ratios: Array
    y_ratios: Array
    K: Array  # (2,)
    plant: dict[str, float]
    rms_error: Array  # sqrt((1/T) int e^2 dt) [rad]; NaN where diverged
    max_abs_error_after: Array  # [rad]; NaN where diverged
    diverged: BoolArray
    lost_tracking: BoolArray  # not diverged, max |e| after metric_after > tolerance
    a1: Array  # derived, the loop linearised at rest: stable iff a1 > 0 and a0 > 0
    a0: Array
    scenario: dict[str, Any]  # x0, reference, t_final, dt, metric_after, tolerance

    def __repr__(self) -> str:
        """The axes, the grid's size, the gains and the counts of diverged and lost points, in <= 200
        characters (every array is in :meth:`to_dict`)."""
        parts = [
            f"x={self.x_parameter!r}",
            f"y={self.y_parameter!r}",
            f"grid={len(self.y_ratios)}x{len(self.x_ratios)}",
            f"K=[{', '.join(f'{k:.4g}' for k in self.K)}]",
            f"diverged={int(np.count_nonzero(self.diverged))}",
            f"lost_tracking={int(np.count_nonzero(self.lost_tracking))}",
        ]
        return compact_repr(type(self).__name__, parts)

    @property
    def derived_stable(self) -> BoolArray:
        """Routh–Hurwitz on the derived coefficients: the loop at rest is asymptotically stable."""
        return (self.a1 > 0) & (self.a0 > 0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; NaN metrics of diverged points become null."""

        def grid(values: Array) -> list[list[float | None]]:
            return [[None if not np.isfinite(v) else float(v) for v in row] for row in values]

        return {
            "x_parameter": self.x_parameter,
            "y_parameter": self.y_parameter,
            "x_ratios": self.x_ratios.tolist(),
            "y_ratios": self.y_ratios.tolist(),
            "K": self.K.tolist(),
            "plant": self.plant,
            "scenario": self.scenario,
            "criteria": {
                "diverged": "the engine flagged the run (state beyond the divergence bound, a metric "
                "overflowed, or dt outside RK4's stability region); metrics null",
                "lost_tracking": "not diverged and max |e| from metric_after on > tolerance",
                "derived_stable": "a1 > 0 and a0 > 0 (the loop linearised at rest, Routh-Hurwitz)",
            },
            "rms_error": grid(self.rms_error),
            "max_abs_error_after": grid(self.max_abs_error_after),
            "diverged": self.diverged.tolist(),
            "lost_tracking": self.lost_tracking.tolist(),
            "derived_stable": self.derived_stable.tolist(),
            "a1": self.a1.tolist(),
            "a0": self.a0.tolist(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the data as .json or .npz (chosen by the extension), replacing ``path`` only once the
        whole file is written (a full disk leaves the old file, or none, and an OSError naming it)."""
        target = Path(path)
        suffix = target.suffix.lower()
        if suffix == ".json":
            write_text(target, json.dumps(self.to_dict(), allow_nan=False) + "\n")
        elif suffix == ".npz":
            with atomic_write(target, "wb") as handle:
                np.savez_compressed(
                    handle,
                    x_ratios=self.x_ratios,
                    y_ratios=self.y_ratios,
                    K=self.K,
                    rms_error=self.rms_error,
                    max_abs_error_after=self.max_abs_error_after,
                    diverged=self.diverged,
                    lost_tracking=self.lost_tracking,
                    derived_stable=self.derived_stable,
                    a1=self.a1,
                    a0=self.a0,
                    meta=np.array(
                        json.dumps(
                            {
                                "x_parameter": self.x_parameter,
                                "y_parameter": self.y_parameter,
                                "plant": self.plant,
                                "scenario": self.scenario,
                            }
                        )
                    ),
                )
        else:
            raise ValueError(
                f"unknown data extension {suffix or '(none)'!r} in {str(path)!r}: use .json or .npz"
            )
        return target


def data_format(path: str | Path) -> str:
    """ "json" or "npz" for ``path``; ValueError for any other extension (checked before a run)."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".json", ".npz"):
        raise ValueError(f"unknown data extension {suffix or '(none)'!r} in {str(path)!r}: use .json or .npz")
    return suffix[1:]


def parameter_name(name: object, what: str) -> str:
    if not isinstance(name, str) or name not in NAMES:
        raise ValueError(f"{what} must be one of the parameters {list(NAMES)}, got {name!r}")
    return name


def ratio_axis(
    name: str, bounds: ArrayLike | None = None, n: int = DEFAULT_SIZE[0], what: str = "ratios"
) -> Array:
    """``n`` evenly spaced ratios p^/p over ``bounds`` = (low, high), low < high (default
    DEFAULT_RANGES[name]); one point (n = 1) needs low == high, and is ratio 1 (the exact model)
    by default. Each ratio must be > 0, or >= 0 for a parameter that may be 0 (b)."""
    count = positive_int(f"{what}: n", n, MAX_AXIS)
    if bounds is None:
        lo, hi = (1.0, 1.0) if count == 1 else DEFAULT_RANGES[name]
    elif count == 1:
        lo, hi = low_high(what, bounds, equal=True)
        if lo != hi:
            raise ValueError(f"{what}: one point needs low == high (the ratio itself), got ({lo:g}, {hi:g})")
    else:  # low == high would give n copies of one point
        lo, hi = low_high(what, bounds)
    axis = np.linspace(lo, hi, count)
    return _check_ratios(name, axis, what)


def _check_ratios(name: str, ratios: ArrayLike, what: str) -> Array:
    axis = finite_array(what, ratios)
    if axis.ndim != 1 or axis.size == 0 or axis.size > MAX_AXIS:
        raise ValueError(f"{what} must be a 1-D sequence of 1 .. {MAX_AXIS} ratios, got shape {axis.shape}")
    if not np.all(np.diff(axis) > 0):  # a repeated point is a wasted run; the figure needs order
        raise ValueError(f"{what} must be strictly increasing, got {axis.tolist()[:6]}")
    rule = _RULES[name]
    if not np.all(axis > 0 if rule == "positive" else axis >= 0):
        raise ValueError(
            f"{what}: the ratios {name}^/{name} must be {'> 0' if rule == 'positive' else '>= 0'}"
        )
    return np.array(axis, dtype=np.float64)


def robustness_map(
    K: ArrayLike,
    *,
    x: str = "m",
    y: str = "b",
    x_ratios: ArrayLike | None = None,
    y_ratios: ArrayLike | None = None,
    plant: object = None,
    tolerance: float | None = None,
    scenario: Scenario | None = None,
    x0: ArrayLike | None = None,
    reference: Sinusoid | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    metric_after: float | None = None,
    threads: int | None = None,
    progress: _engine.Progress | None = None,
    client: Client | None = None,
) -> RobustnessMap:
    """Simulate the loop with gains ``K`` = [K1, K2] at every (x ratio, y ratio) of the grid.

    The map is of the package's default model (``MODEL``, one coordinate: the derived a1, a0 of
    its loop at rest are drawn over the simulation).

    Parameters
    ----------
    K : array_like
        The gains [K1, K2], > 0.
    x, y : str
        The two parameters (distinct, of ``NAMES``) whose controller's values are scaled.
    x_ratios, y_ratios : array_like, optional
        The ratios p^/p of each axis (default: ``DEFAULT_RANGES`` with 256 points).
    plant : mapping, object with ``as_dict()``, array_like or None
        The plant: a mapping of parameter names to values (missing: the defaults), a parameter set
        with ``as_dict()`` (``pendulum.PendulumParams``), or the values in ``NAMES`` order; default
        the model's defaults. The controller's model is the plant scaled.
    tolerance : float, optional
        Lost tracking above this max |e| after metric_after [rad], > 0; default the reference's
        amplitude (which must then be nonzero).
    scenario : Scenario, optional
        The run settings, documented in :class:`pendulum.Scenario` (default the paper's: x0 = 0,
        10 s, 1 ms, its reference). ``x0`` is one state for every point, ``reference`` a
        :class:`pendulum.Sinusoid`; ``control_period``, ``tau_max``, ``noise_std``, ``seed``,
        ``divergence_bound``, ``progress``, ``threads``, ``client`` (bit for bit the local map)
        and ``chunk_size`` are passed on to the batch (the derived a1, a0 stay those of the
        continuous, unsaturated, noiseless loop). Refused (ValueError naming the setting and
        the reason): ``record_every`` (summaries only), an open-loop ``torque``, the
        benchmark's disturbances and ``trajectory_offset`` (see ``REFUSED``).
    x0, reference, t_final, dt, metric_after, threads, progress, client : optional
        Settings of :class:`pendulum.Scenario` given as keywords: each one given (not None)
        overrides ``scenario``'s.

    Returns
    -------
    RobustnessMap
        The simulated metrics and the derived coefficients at every point; drawn by
        :func:`pendulum.figures.robustness_figure`.

    Raises
    ------
    ValueError
        An argument that breaks its rule (named in the message), or a setting the map refuses.
    """
    s = study_scenario(
        "robustness_map",
        scenario,
        {
            "x0": x0,
            "reference": reference,
            "t_final": t_final,
            "dt": dt,
            "metric_after": metric_after,
            "threads": threads,
            "progress": progress,
            "client": client,
        },
        REFUSED,
    )
    start = (0.0, 0.0) if s.x0 is None else s.x0
    ref = PAPER_REFERENCE if s.reference is None else s.reference
    x_name, y_name = parameter_name(x, "x"), parameter_name(y, "y")
    if x_name == y_name:
        raise ValueError(f"x and y must be two different parameters, got {x_name!r} twice")
    xs = (
        ratio_axis(x_name, what="x_ratios")
        if x_ratios is None
        else _check_ratios(x_name, x_ratios, "x_ratios")
    )
    ys = (
        ratio_axis(y_name, what="y_ratios")
        if y_ratios is None
        else _check_ratios(y_name, y_ratios, "y_ratios")
    )
    gains = gains_rows(K, 1)[0]
    p = parameter_values(mechanism(MODEL), plant, "plant")
    if p.shape != (len(NAMES),):
        raise ValueError(f"plant must be one parameter set, got shape {p.shape}")
    for axis, name in (("x", x_name), ("y", y_name)):
        if p[NAMES.index(name)] == 0:  # p^ = r * 0 = 0 for every r: the axis would show one model
            raise ValueError(
                f"{axis}: the plant's {name} is 0, so the ratio {name}^/{name} has no meaning; "
                f"choose another parameter for {axis} or a plant {name} > 0"
            )
    if not isinstance(ref, Sinusoid):
        raise ValueError(f"reference must be a Sinusoid, got {type(ref).__name__}")
    if tolerance is None and ref.amplitude == 0:
        raise ValueError("tolerance: give one for a reference of amplitude 0 (the default is the amplitude)")
    tol = scalar_with_rule("tolerance", abs(ref.amplitude) if tolerance is None else tolerance, "positive")
    grid = _engine.time_grid(s.t_final, s.dt, s.control_period, None, s.metric_after)
    _engine.check_size(xs.size * ys.size, grid, False)  # the batch's bounds, before any allocation
    after = grid.metric_from_step * grid.dt

    rx, ry = np.meshgrid(xs, ys)  # (ny, nx): row iy, column ix
    controller = np.tile(p, (rx.size, 1))
    controller[:, NAMES.index(x_name)] *= rx.ravel()
    controller[:, NAMES.index(y_name)] *= ry.ravel()
    (coefficients,) = evaluate(get_backend("c", MODEL), "mismatch_coefficients", gains, p, controller)
    batch = mechanism(MODEL).simulate_batch(
        s.with_(x0=start, reference=ref.as_array().reshape(1, 4)),
        K=np.reshape(gains, (1, 2)),
        plant=dict(zip(NAMES, p)),
        controller={name: controller[:, i] for i, name in enumerate(NAMES)},
    )
    shape = rx.shape
    diverged = batch.diverged.reshape(shape)
    after_max = batch.max_abs_error_after.reshape(shape)
    start = finite_array("x0", start, 2)
    return RobustnessMap(
        x_name,
        y_name,
        xs,
        ys,
        np.array(gains, dtype=np.float64),
        {name: float(v) for name, v in zip(NAMES, p)},
        np.where(diverged, np.nan, batch.rms_error.reshape(shape)),
        np.where(diverged, np.nan, after_max),
        diverged,
        ~diverged & (after_max > tol),
        coefficients[:, 0].reshape(shape),
        coefficients[:, 1].reshape(shape),
        {
            "x0": [float(v) for v in start],
            "reference": dict(
                zip(("amplitude", "angular_frequency", "phase", "offset"), ref.as_array().tolist())
            ),
            "t_final": float(s.t_final),
            "dt": float(s.dt),
            "metric_after": float(after),
            "tolerance": tol,
            **recorded(s, RECORDED),
        },
    )


def boundary_coefficients(
    result: RobustnessMap,
    points: int = BOUNDARY_POINTS,
    span: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> tuple[Array, Array, Array, Array]:
    """(x ratios, y ratios, a1, a0) on a fine grid over the map's span (or ``span`` = ((x low,
    x high), (y low, y high))): the derived curves a1 = 0 and a0 = 0 are their zero contours."""
    (x_lo, x_hi), (y_lo, y_hi) = span or (
        (result.x_ratios.min(), result.x_ratios.max()),
        (result.y_ratios.min(), result.y_ratios.max()),
    )
    xs = np.linspace(x_lo, x_hi, points)
    ys = np.linspace(y_lo, y_hi, points)
    rx, ry = np.meshgrid(xs, ys)
    p = np.array([result.plant[name] for name in NAMES])
    controller = np.tile(p, (rx.size, 1))
    controller[:, NAMES.index(result.x_parameter)] *= rx.ravel()
    controller[:, NAMES.index(result.y_parameter)] *= ry.ravel()
    (coefficients,) = evaluate(get_backend("c", MODEL), "mismatch_coefficients", result.K, p, controller)
    return xs, ys, coefficients[:, 0].reshape(rx.shape), coefficients[:, 1].reshape(rx.shape)
