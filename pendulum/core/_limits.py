"""The bounds of a run, checked before anything is allocated: its work (trajectories x steps), its
memory (records, times, tables, ring buffers) and the steps a Python callable may be called for."""

from __future__ import annotations

import math

from pendulum.core._layout import Layout, layout
from pendulum.core._saturation_noise import Effects
from pendulum.core._time_grid import TimeGrid
from pendulum.core.backends import native

MAX_BYTES = 8 * 2**30  # refuse runs that would allocate more than 8 GiB (records, times, tables)
#: trajectories x steps. At the bench's 36 ns per trajectory-step on one core (19 ns on two) this is
#: an hour (half an hour on 2 cores): 10x the largest documented use (10^6 trajectories of 10 s at
#: dt = 1e-3), and 10^12, a t_final typed in ms, is refused instead of running for five hours.
MAX_TRAJECTORY_STEPS = 10**11
#: A user controller runs a Python call and four C xdot calls a step (~10 us + the controller's
#: time, see run_user_controller): 10^7 steps are minutes, and every step is kept in memory.
MAX_USER_STEPS = 10**7


def _trajectories(count: int) -> str:
    return f"{count} trajector{'y' if count == 1 else 'ies'}"


def _gib(size: int) -> str:
    return f"{size / 2**30:.1f} GiB"


def delay_ring(effects: Effects, threads: int, shape: Layout) -> int:
    """Bytes of the ring buffers of delayed measurements: one per worker thread (sim_work_size)."""
    if effects.delay_steps is None:
        return 0
    lanes = int(native(shape.model)[1].sim_lanes())
    return 8 * threads * lanes * (int(effects.delay_steps.max()) + 1) * 2 * shape.dof


def check_size(
    count: int,
    grid: TimeGrid,
    tabulated: bool,
    shape: Layout | None = None,
    torque_tables: int = 0,
    ring: int = 0,
) -> None:
    """Refuse a run whose work or memory is out of bounds, before anything is allocated.

    Work is trajectories x steps (<= MAX_TRAJECTORY_STEPS); memory is everything the run allocates
    in proportion to its size (<= MAX_BYTES): the records and their times, the summaries and flags,
    and the half-step table of a reference that is not a sinusoid (``tabulated``), and
    ``torque_tables`` open-loop torque tables of (n_steps + 1) rows of the inputs.
    """
    shape = shape or layout()
    work = count * grid.n_steps
    if work > MAX_TRAJECTORY_STEPS:
        raise ValueError(
            f"{_trajectories(count)} x {grid.n_steps} steps = {work:.3g} trajectory-steps, more than "
            f"{MAX_TRAJECTORY_STEPS:.0e} (an hour at ~36 ns per trajectory-step): fewer trajectories "
            "(n), a shorter t_final or a larger dt"
        )
    record_width = len(shape.record_columns)
    per_sample = 8 * (1 + count * record_width)  # a time and a record row per trajectory
    parts = {
        "records": 8 * count * grid.samples * record_width,
        "time": 8 * grid.samples,
        "summaries": 8 * count * (len(shape.summary_columns) + 1),  # + the flags a result derives
        "half-step reference table": 8 * 3 * shape.dof * (2 * grid.n_steps + 1) if tabulated else 0,
        "torque table": 8 * torque_tables * shape.inputs * (grid.n_steps + 1),
        "delay ring buffers": ring,
    }
    total = sum(parts.values())
    if total <= MAX_BYTES:
        return
    hints = []
    fixed = total - per_sample * grid.samples
    if grid.samples and fixed + 2 * per_sample < MAX_BYTES:
        # the smallest stride whose samples (n / stride + 2 at most) fit beside the rest
        fits = (MAX_BYTES - fixed) // per_sample - 2
        hints.append(f"record_every >= {max(grid.record_stride + 1, math.ceil(grid.n_steps / fits))}")
    if grid.samples:
        hints.append("summaries only (simulate_batch with record_every=None)")
    if tabulated:
        hints.append("a Sinusoid reference (evaluated in C, no table)")
    hints.append("fewer trajectories, a shorter t_final or a larger dt")
    sizes = ", ".join(f"{name} {_gib(size)}" for name, size in parts.items() if size)
    raise ValueError(
        f"{_trajectories(count)} of {grid.n_steps} steps need {_gib(total)} ({sizes}; limit "
        f"{MAX_BYTES / 2**30:.0f} GiB): {'; or '.join(hints)}"
    )
