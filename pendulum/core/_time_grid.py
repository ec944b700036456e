"""The fixed step grid of a run: dt, the steps to t_final, the hold of sampled-data control, the
recorded samples and the step from which max |e| counts, validated and turned into whole counts."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pendulum.core._checks import finite_scalar, positive_int

Array = NDArray[np.float64]

MAX_STEPS = 10**9  # per trajectory
METRIC_AFTER = 5.0  # s: the default start of max |e| (section IV reads the error after the transient)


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

    @property
    def samples(self) -> int:
        """Recorded samples per trajectory: every stride-th step and the last (sim_record_count)."""
        if self.record_stride == 0:
            return 0
        return self.n_steps // self.record_stride + 1 + (self.n_steps % self.record_stride != 0)

    def record_times(self) -> Array:
        steps = np.arange(self.samples, dtype=np.float64)
        steps *= self.record_stride
        np.minimum(steps, self.n_steps, out=steps)  # the last sample is the last step
        steps *= self.dt
        return steps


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
    if dt < sys.float_info.min:
        # a subnormal step has lost its precision (and t_final / dt overflows)
        raise ValueError(f"dt must be >= {sys.float_info.min:.2g} (the smallest normal float), got {dt:g}")
    if t_final <= 0:
        raise ValueError(f"t_final must be > 0, got {t_final:g}")
    if dt > t_final:
        raise ValueError(f"dt must be <= t_final, got dt = {dt:g} > t_final = {t_final:g}")
    ratio = t_final / dt  # may be inf: compared before it is rounded
    if not ratio <= MAX_STEPS + 0.5:
        raise ValueError(
            f"t_final / dt must be <= {MAX_STEPS}, got {ratio:.6g} steps: a larger dt or a shorter t_final"
        )
    n_steps = _whole_multiple("t_final", t_final, "dt", dt)
    hold = 0
    if control_period is not None:
        period = finite_scalar("control_period", control_period)
        if period <= 0:
            raise ValueError(f"control_period must be > 0, got {period:g}")
        if period > t_final:
            raise ValueError(f"control_period must be <= t_final = {t_final:g}, got {period:g}")
        hold = _whole_multiple("control_period", period, "dt", dt)
    # positive_int caps it at int64, what cffi passes as a C long
    stride = 0 if record_every is None else positive_int("record_every", record_every)
    # the paper judges tracking after the transient: from 5 s, or the whole run when shorter
    after = (
        min(METRIC_AFTER, t_final) if metric_after is None else finite_scalar("metric_after", metric_after)
    )
    if not 0 <= after <= t_final:
        raise ValueError(f"metric_after must be in [0, t_final], got {after:g}")
    return TimeGrid(dt, n_steps, hold, stride, math.ceil(after / dt - 1e-9))
