"""Measured runs of a rig: read from CSV, checked, filtered zero-phase and differentiated.

Two CSV layouts are read (a header row names the columns; other columns are ignored):

- **the double-pendulum rig's**: ``time``, ``pos_meas<i>``, ``vel_meas<i>``, ``tau_meas<i>`` for
  each joint i = 1..n (its files also carry ``pos_filt``, ``vel_filt``, ``tau_con``, ... which are
  not used);
- **generic**: ``time``, ``q<i>``, ``dq<i>``, ``tau<i>`` for each joint i = 1..n, in rad, rad/s and
  N m (the model's units), ``tau<i>`` the generalised force at joint i (0 at a joint no motor drives).

Time is in seconds, strictly increasing. A run sampled unevenly is interpolated onto a uniform
grid at its median step before filtering (filtering assumes one step; the interpolation is
reported). Filtering (:func:`prepare`): positions, velocities and torques are low-passed by a
Butterworth filter run forwards and backwards (``scipy.signal.sosfiltfilt``: zero phase, the
order doubled); the acceleration is the Savitzky–Golay derivative of the filtered velocity; the
filter's start-up transients are cut off by trimming ``trim`` seconds at each end.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: The layouts: name -> column name patterns of position, velocity and torque of joint {i}.
LAYOUTS = {
    "rig": ("pos_meas{i}", "vel_meas{i}", "tau_meas{i}"),
    "generic": ("q{i}", "dq{i}", "tau{i}"),
}
#: A run must have at least this many samples left after trimming to be filtered and fitted.
MIN_SAMPLES = 16
#: Steps that differ from the median step by more than this fraction make a run uneven.
UNEVEN = 0.01


@dataclass(frozen=True)
class MeasuredRun:
    """One run: time (N,), positions, velocities and torques (N, n), as read."""

    name: str
    time: Array
    q: Array
    dq: Array
    tau: Array
    layout: str = "generic"
    resampled: bool = field(default=False)

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    @property
    def step(self) -> float:
        return float(np.median(np.diff(self.time)))


@dataclass(frozen=True)
class Filtering:
    """How runs are filtered: Butterworth ``cutoff`` [Hz] of ``order`` (run twice, zero phase; None:
    no low-pass), Savitzky–Golay ``window`` [s] of polynomial ``polyorder`` for the acceleration,
    ``trim`` [s] cut at each end."""

    cutoff: float | None = 8.0
    order: int = 4
    window: float = 0.05
    polyorder: int = 3
    trim: float = 0.2

    def __post_init__(self) -> None:
        if self.cutoff is not None and not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError(f"cutoff must be a positive frequency in Hz or None, got {self.cutoff!r}")
        if not isinstance(self.order, int) or not 1 <= self.order <= 12:
            raise ValueError(f"order must be an integer in 1..12, got {self.order!r}")
        if not (math.isfinite(self.window) and self.window > 0):
            raise ValueError(f"window must be a positive time in s, got {self.window!r}")
        if not isinstance(self.polyorder, int) or not 2 <= self.polyorder <= 6:
            raise ValueError(f"polyorder must be an integer in 2..6, got {self.polyorder!r}")
        if not (math.isfinite(self.trim) and self.trim >= 0):
            raise ValueError(f"trim must be a time >= 0 in s, got {self.trim!r}")

    def as_dict(self, step: float) -> dict[str, object]:
        return {
            "lowpass": "none"
            if self.cutoff is None
            else f"Butterworth order {self.order}, zero phase (sosfiltfilt)",
            "cutoff_hz": self.cutoff,
            "order": self.order,
            "savgol_window_s": self.window,
            "savgol_window_samples": self.window_samples(step),
            "savgol_polyorder": self.polyorder,
            "trim_s": self.trim,
        }

    def window_samples(self, step: float) -> int:
        """The Savitzky–Golay window in samples: odd, and more than the polynomial order."""
        samples = max(self.polyorder + 2, int(round(self.window / step)))
        return samples + 1 - samples % 2


@dataclass(frozen=True)
class PreparedRun:
    """A run filtered and trimmed: what the fit and the validation use."""

    name: str
    time: Array
    q: Array
    dq: Array
    ddq: Array
    tau: Array

    @property
    def state(self) -> Array:
        return np.concatenate([self.q, self.dq], axis=1)


def _columns(header: list[str], path: str, dof: int) -> tuple[str, list[int]]:
    """The layout of a header and the indices of time, then q, dq, tau of each joint."""
    names = [h.strip() for h in header]
    if "time" not in names:
        raise ValueError(f"files: {path} has no 'time' column (its columns: {', '.join(names)})")
    for layout, patterns in LAYOUTS.items():
        if patterns[0].format(i=1) in names:
            wanted = [p.format(i=i + 1) for p in patterns for i in range(dof)]
            missing = [w for w in wanted if w not in names]
            if missing:
                raise ValueError(
                    f"files: {path} ({layout} layout) lacks the columns {', '.join(missing)} of a "
                    f"{dof}-joint model"
                )
            extra = patterns[0].format(i=dof + 1)
            if extra in names:
                raise ValueError(
                    f"files: {path} has a column {extra!r}: it is a run of a rig with more joints than "
                    f"the model's {dof}"
                )
            return layout, [names.index("time")] + [names.index(w) for w in wanted]
    raise ValueError(
        f"files: {path} is in neither layout: it needs time and pos_meas1.. (the rig's) or q1.. "
        f"(generic) columns; its columns: {', '.join(names)}"
    )


def read_run(path: str | os.PathLike[str], dof: int) -> MeasuredRun:
    """Read and check one CSV run of a ``dof``-joint rig (the module docstring's layouts).

    Raises
    ------
    ValueError
        A missing file or column, a value that is not a number, a NaN or infinite value (the row
        is named), time not strictly increasing, fewer than two samples.
    """
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"files: {file} is not a file")
    with file.open(newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise ValueError(f"files: {file} is empty")
        layout, indices = _columns(header, str(file), dof)
    try:
        data = np.loadtxt(file, delimiter=",", skiprows=1, usecols=indices, ndmin=2)
    except ValueError as error:
        raise ValueError(f"files: {file} holds a value that is not a number ({error})") from None
    return checked_run(
        str(file),
        data[:, 0],
        data[:, 1 : 1 + dof],
        data[:, 1 + dof : 1 + 2 * dof],
        data[:, 1 + 2 * dof :],
        layout,
    )


def checked_run(
    name: str, time: Array, q: Array, dq: Array, tau: Array, layout: str = "generic"
) -> MeasuredRun:
    """A :class:`MeasuredRun` from arrays, checked (finite, time strictly increasing, >= 2
    samples) and put on a uniform time grid when sampled unevenly."""
    time = np.asarray(time, dtype=np.float64)
    arrays = [np.asarray(a, dtype=np.float64) for a in (q, dq, tau)]
    n = time.shape[0]
    if time.ndim != 1 or any(a.ndim != 2 or a.shape[0] != n for a in arrays):
        raise ValueError(f"files: {name}: time must be (N,) and q, dq, tau (N, joints)")
    if n < 2:
        raise ValueError(
            f"files: {name} has {n} sample{'s' * (n != 1)}: a run needs at least 2 (and more to filter)"
        )
    values = np.column_stack([time, *arrays])
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ValueError(f"files: {name}: data row {row + 1} holds a NaN or infinite value")
    steps = np.diff(time)
    if not (steps > 0).all():
        row = int(np.argmax(steps <= 0))
        raise ValueError(
            f"files: {name}: time must increase strictly, but data row {row + 2} (t = {time[row + 1]!r}) "
            f"follows t = {time[row]!r}"
        )
    step = float(np.median(steps))
    if np.max(np.abs(steps - step)) <= UNEVEN * step:
        return MeasuredRun(name, time, arrays[0], arrays[1], arrays[2], layout=layout)
    grid = time[0] + step * np.arange(int(math.floor((time[-1] - time[0]) / step)) + 1)
    resampled = [np.column_stack([np.interp(grid, time, a[:, j]) for j in range(a.shape[1])]) for a in arrays]
    q_, dq_, tau_ = resampled
    return MeasuredRun(name, grid, q_, dq_, tau_, layout=layout, resampled=True)


def check_same_rig(runs: list[MeasuredRun]) -> None:
    """Runs fitted together must come from one rig: the same joints and the same sampling step."""
    first = runs[0]
    for run in runs[1:]:
        if run.dof != first.dof:
            raise ValueError(
                f"files: {run.name} has {run.dof} joints, {first.name} {first.dof}: different rigs"
            )
        if abs(run.step - first.step) > 0.05 * first.step:
            raise ValueError(
                f"files: {run.name} is sampled every {run.step:.6g} s, {first.name} every "
                f"{first.step:.6g} s: runs of different rigs (or recorders) are not fitted together"
            )


def _sos(step: float, filtering: Filtering) -> Array:
    """The Butterworth low-pass of ``filtering`` at sampling step ``step``, in second-order sections."""
    from scipy.signal import butter

    nyquist = 0.5 / step
    if filtering.cutoff is None or filtering.cutoff >= nyquist:
        raise ValueError(
            f"cutoff must be below the Nyquist frequency {nyquist:.6g} Hz, got {filtering.cutoff}"
        )
    return np.asarray(butter(filtering.order, filtering.cutoff / nyquist, output="sos"))


def lowpass_rows(rows: Array, step: float, filtering: Filtering) -> Array:
    """Zero-phase Butterworth low-pass of each row of ``rows`` (K, N), along the rows: the layout
    scipy's filter loops run fastest on (unchanged when ``cutoff`` is None)."""
    from scipy.signal import sosfiltfilt

    if filtering.cutoff is None:
        return rows
    sos = _sos(step, filtering)
    padlen = min(rows.shape[-1] - 1, 3 * (2 * len(sos) + 1))
    # sosfiltfilt returns a reversed view (negative strides), which BLAS cannot take: one copy
    return np.ascontiguousarray(sosfiltfilt(sos, rows, axis=-1, padlen=padlen))


def prepare(run: MeasuredRun, filtering: Filtering, *, trim: bool = True) -> PreparedRun:
    """Filter ``run`` (the module docstring), differentiate the velocity, trim both ends (unless
    ``trim`` is False: then :func:`trimmed` cuts them later)."""
    from scipy.signal import savgol_filter

    step = run.step
    window = filtering.window_samples(step)
    cut = int(round(filtering.trim / step))
    if run.time.shape[0] - 2 * cut < MIN_SAMPLES or run.time.shape[0] < window:
        raise ValueError(
            f"files: {run.name} has {run.time.shape[0]} samples: too few for a Savitzky-Golay window of "
            f"{window} and {cut} trimmed at each end (at least {MIN_SAMPLES} must remain)"
        )
    n = run.dof
    # one filter call on the signals as rows (q, dq, tau of each joint), then back to columns
    together = lowpass_rows(np.vstack([run.q.T, run.dq.T, run.tau.T]), step, filtering)
    dq_rows = together[n : 2 * n]
    ddq_rows = savgol_filter(dq_rows, window, filtering.polyorder, deriv=1, delta=step, axis=-1)
    q, dq, tau, ddq = (
        np.ascontiguousarray(a.T) for a in (together[:n], dq_rows, together[2 * n :], ddq_rows)
    )
    whole = PreparedRun(run.name, run.time, q, dq, ddq, tau)
    return trimmed(whole, cut) if trim else whole


def trim_samples(run: MeasuredRun | PreparedRun, filtering: Filtering) -> int:
    """The samples ``filtering.trim`` cuts at each end of ``run``."""
    return int(round(filtering.trim / float(np.median(np.diff(run.time)))))


def trimmed(run: PreparedRun, cut: int) -> PreparedRun:
    """``run`` without ``cut`` samples at each end."""
    keep = slice(cut, run.time.shape[0] - cut)
    return PreparedRun(
        run.name, run.time[keep], *(np.ascontiguousarray(a[keep]) for a in (run.q, run.dq, run.ddq, run.tau))
    )
