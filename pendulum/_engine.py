"""The one path from Python into the C driver (``pendulum/_csrc/simulate.c``).

``simulate`` and ``simulate_batch`` both build a :class:`RunSpec` and call :func:`run`, so a
trajectory is computed by the same code, bit for bit, whichever of them asked for it.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pendulum._checks import finite_scalar, positive_int
from pendulum.backends import native

Array = NDArray[np.float64]

RECORD_COLUMNS = ("theta", "dtheta", "tau", "theta_d", "dtheta_d", "ddtheta_d")
SUMMARY_COLUMNS = (
    "theta_final",
    "dtheta_final",
    "rms_error",
    "max_abs_error_after",
    "max_abs_torque",
    "diverged",
    "diverged_time",
)
MAX_STEPS = 10**9
METRIC_AFTER = 5.0  # s: the default start of max |e| (section IV reads the error after the transient)
MAX_OUTPUT_BYTES = 8 * 2**30  # refuse to allocate more than 8 GiB of results


@dataclass(frozen=True)
class TimeGrid:
    """Validated fixed-step timing: ``n_steps`` steps of ``dt`` to ``t_final``."""

    dt: float
    n_steps: int
    hold_steps: int  # 0: continuous control; else the torque is held this many steps
    record_stride: int  # 0: no trajectory recorded
    metric_from_step: int

    @property
    def t_final(self) -> float:
        return self.n_steps * self.dt

    def record_times(self) -> Array:
        if self.record_stride == 0:
            return np.empty(0)
        steps = np.arange(0, self.n_steps + 1, self.record_stride)
        if steps[-1] != self.n_steps:
            steps = np.append(steps, self.n_steps)
        return steps.astype(np.float64) * self.dt


def _whole_multiple(name: str, value: float, of: str, dt: float) -> int:
    ratio = value / dt
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"{name} must be a whole multiple of {of} = {dt:g}, got {value:g}")
    return count


def time_grid(
    t_final: float,
    dt: float,
    control_period: float | None = None,
    record_every: int | None = 1,
    metric_after: float | None = None,
) -> TimeGrid:
    """Check the timing arguments and turn them into whole step counts."""
    dt = finite_scalar("dt", dt)
    t_final = finite_scalar("t_final", t_final)
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt:g}")
    if t_final <= 0:
        raise ValueError(f"t_final must be > 0, got {t_final:g}")
    if dt > t_final:
        raise ValueError(f"dt must be <= t_final, got dt = {dt:g} > t_final = {t_final:g}")
    n_steps = _whole_multiple("t_final", t_final, "dt", dt)
    if n_steps > MAX_STEPS:
        raise ValueError(f"t_final / dt must be <= {MAX_STEPS}, got {n_steps}")
    hold = 0
    if control_period is not None:
        period = finite_scalar("control_period", control_period)
        if period <= 0:
            raise ValueError(f"control_period must be > 0, got {period:g}")
        if period > t_final:
            raise ValueError(f"control_period must be <= t_final = {t_final:g}, got {period:g}")
        hold = _whole_multiple("control_period", period, "dt", dt)
    stride = 0 if record_every is None else positive_int("record_every", record_every)
    # the paper judges tracking after the transient: from 5 s, or the whole run when shorter
    after = (
        min(METRIC_AFTER, t_final) if metric_after is None else finite_scalar("metric_after", metric_after)
    )
    if not 0 <= after <= t_final:
        raise ValueError(f"metric_after must be in [0, t_final], got {after:g}")
    return TimeGrid(dt, n_steps, hold, stride, math.ceil(after / dt - 1e-9))


@dataclass(frozen=True)
class RunSpec:
    """Per-trajectory input rows (one row broadcasts to all) and the shared reference."""

    x0: Array  # (n or 1, 2)
    p_plant: Array  # (n or 1, 4)
    p_ctrl: Array  # (n or 1, 4)
    K: Array  # (n or 1, 2)
    ref: Array | None  # (n or 1, 4) sinusoid rows, or None with table
    table: Array | None  # (2 n_steps + 1, 3)
    count: int


def divergence_bound(value: float) -> float:
    bound = finite_scalar("divergence_bound", value)
    if bound <= 0:
        raise ValueError(f"divergence_bound must be > 0, got {bound:g}")
    return bound


def allocate_outputs(count: int, grid: TimeGrid) -> Array | None:
    """The NaN-filled (count, samples, 6) records, or None for summaries only; sizes bounded."""
    samples = grid.record_times().size
    size = count * (samples * len(RECORD_COLUMNS) + len(SUMMARY_COLUMNS)) * 8
    if size > MAX_OUTPUT_BYTES:
        raise ValueError(
            f"{count} trajectories of {samples} recorded samples need {size / 2**30:.1f} GiB "
            f"(limit {MAX_OUTPUT_BYTES / 2**30:.0f} GiB): record fewer samples (record_every), fewer "
            "trajectories, or summaries only"
        )
    return np.full((count, samples, len(RECORD_COLUMNS)), np.nan) if samples else None


def build_info() -> dict[str, int]:
    """How the extension was compiled: SIMD sin/cos (libmvec), the build machine's instruction set."""
    _, lib = native()
    features = lib.sim_build_features()
    return {
        "vector_math": bool(features & lib.SIM_FEATURE_VECTOR_MATH),
        "native_isa": bool(features & lib.SIM_FEATURE_NATIVE_ISA),
        "lanes": int(lib.sim_lanes()),
    }


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 64))


def run(spec: RunSpec, grid: TimeGrid, bound: float, threads: int, records: Array | None) -> Array:
    """Run every trajectory of ``spec``; returns summaries (count, 7); fills ``records`` if given."""
    ffi, lib = native()

    if (spec.ref is None) == (spec.table is None):
        raise ValueError("give exactly one of a sinusoid reference or a reference table")
    cfg = ffi.new(
        "sim_config *",
        {
            "dt": grid.dt,
            "n_steps": grid.n_steps,
            "hold_steps": grid.hold_steps,
            "record_stride": grid.record_stride,
            "metric_from_step": grid.metric_from_step,
            "bound": bound,
        },
    )
    keep = []  # the buffers must outlive the C calls

    def column(array: Array | None, width: int) -> tuple[object, int]:
        if array is None:
            return ffi.NULL, 0
        contiguous = np.ascontiguousarray(array, dtype=np.float64)
        keep.append(contiguous)
        stride = 0 if contiguous.shape[0] == 1 else width
        return ffi.cast("double *", ffi.from_buffer(contiguous)), stride

    inputs = ffi.new("sim_inputs *")
    inputs.x0, inputs.x0_stride = column(spec.x0, 2)
    inputs.p_plant, inputs.p_plant_stride = column(spec.p_plant, 4)
    inputs.p_ctrl, inputs.p_ctrl_stride = column(spec.p_ctrl, 4)
    inputs.K, inputs.K_stride = column(spec.K, 2)
    inputs.ref, inputs.ref_stride = column(spec.ref, 4)
    inputs.table = column(spec.table, 3)[0]

    summaries = np.empty((spec.count, len(SUMMARY_COLUMNS)))
    samples = lib.sim_record_count(cfg)
    width = samples * len(RECORD_COLUMNS)
    summary_ptr = ffi.cast("double *", ffi.from_buffer(summaries))
    record_ptr = ffi.NULL if records is None else ffi.cast("double *", ffi.from_buffer(records))

    def chunk(bounds: tuple[int, int]) -> None:
        first, stop = bounds
        rec = ffi.NULL if records is None else record_ptr + first * width
        # cffi releases the GIL for the call: the chunks run in parallel
        lib.sim_run_batch(cfg, inputs, first, stop - first, rec, summary_ptr + first * len(SUMMARY_COLUMNS))

    threads = max(1, min(threads, spec.count))
    edges = np.linspace(0, spec.count, threads + 1).round().astype(int)
    ranges = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    if len(ranges) == 1:
        chunk(ranges[0])
    else:
        with ThreadPoolExecutor(max_workers=len(ranges)) as pool:
            list(pool.map(chunk, ranges))
    return summaries
