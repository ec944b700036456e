"""Many closed-loop trajectories in one call: loops over trajectories and time run in C.

Each trajectory is computed by the same C code as :func:`pendulum.simulate`, so its result is
bitwise the same, whatever the number of threads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pendulum.core import _engine
from pendulum.core._checks import positive_int
from pendulum.core._saturation_noise import NO_EFFECTS, Effects, check_offset
from pendulum.core.reference import Reference
from pendulum.core.state_feedback import Feedback

Array = NDArray[np.float64]
MAX_TRAJECTORIES = 10**8


@dataclass(frozen=True, repr=False)
class BatchResult:
    """Summaries of N trajectories, and the trajectories themselves when recorded.

    ``len(result)`` is N. A diverging trajectory is flagged with NaN metrics, the others are
    unaffected.

    Attributes
    ----------
    final_state : ndarray (N, 2n)
        The state at t_final; NaN where diverged.
    rms_error : ndarray (N,)
        sqrt((1/T) int |e|^2 dt), e = q_d - q over all joints, trapezoid rule on the step grid.
    max_abs_error_after : ndarray (N,)
        The largest |e_i| from ``metric_after`` on.
    max_abs_torque : ndarray (N,)
        The largest applied |tau_j|.
    rms_torque : ndarray (N,)
        sqrt((1/T) int |tau|^2 dt), trapezoid rule on the step grid.
    diverged : ndarray of bool (N,)
        The trajectory left the bound, a metric overflowed, or ``unstable_step``.
    diverged_time : ndarray (N,)
        When the state left the bound or a metric overflowed; else NaN.
    t : ndarray (S,)
        The recorded times; empty when only summaries were kept.
    trajectories : ndarray (N, S, columns) or None
        The records, columns named by ``columns``; None when only summaries were kept.
    unstable_step : ndarray of bool (N,)
        dt outside RK4's stability region for this trajectory.
    columns : tuple of str
        The names of the record columns: x, u, x_ref, a_ref.
    """

    final_state: Array  # (N, 2 NQ); NaN where diverged
    rms_error: Array  # (N,) sqrt((1/T) int e^2 dt), trapezoid rule on the step grid
    max_abs_error_after: Array  # (N,)
    max_abs_torque: Array  # (N,)
    rms_torque: Array  # (N,) sqrt((1/T) int |tau|^2 dt), trapezoid rule on the step grid
    diverged: NDArray[np.bool_]  # (N,) left the bound, a metric overflowed, or unstable_step
    diverged_time: Array  # (N,) when the state left the bound or a metric overflowed; else NaN
    t: Array  # (S,) recorded times, empty when summary only
    trajectories: Array | None  # (N, S, columns): the pendulum's theta, dtheta, tau, theta_d, ...
    unstable_step: NDArray[np.bool_]  # (N,) dt outside RK4's stability region for this trajectory
    columns: tuple[str, ...] = _engine.RECORD_COLUMNS  # of ``trajectories``: x, u, x_ref, a_ref

    def __len__(self) -> int:
        return int(self.final_state.shape[0])

    def __repr__(self) -> str:
        # compact: counts and ranges, never the arrays
        count, finite = len(self), self.rms_error[np.isfinite(self.rms_error)]
        rms = f"{finite.min():.3g}..{finite.max():.3g}" if finite.size else "nan"
        records = "none" if self.trajectories is None else f"{self.t.size} samples"
        return (
            f"BatchResult(trajectories={count}, diverged={int(self.diverged.sum())}, "
            f"unstable_step={int(self.unstable_step.sum())}, rms_error={rms}, records={records})"
        )

    def to_dict(self, records: bool = False) -> dict[str, object]:
        """The summaries as lists (NaN as None), JSON-ready.

        Parameters
        ----------
        records : bool, optional
            Also the recorded times ``t`` and ``trajectories`` (N, S, columns), under ``columns``'
            names (when they were recorded).

        Returns
        -------
        dict
        """

        def listed(values: NDArray[Any]) -> list[Any]:
            return [None if isinstance(v, float) and not np.isfinite(v) else v for v in values.tolist()]

        out: dict[str, object] = {
            "final_state": [listed(row) for row in self.final_state],
            **{
                name: listed(getattr(self, name))
                for name in (
                    "rms_error",
                    "max_abs_error_after",
                    "max_abs_torque",
                    "rms_torque",
                    "diverged_time",
                )
            },
            "diverged": self.diverged.tolist(),
            "unstable_step": self.unstable_step.tolist(),
            "columns": list(self.columns),
        }
        if records and self.trajectories is not None:
            out["t"] = self.t.tolist()
            out["trajectories"] = self.trajectories.tolist()
        return out


def as_rows(name: str, value: Array, width: int) -> Array:
    """(N, width) or (1, width): one row is broadcast by the C driver with a stride of 0."""
    array = value.reshape(1, -1) if value.ndim == 1 else value
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {value.shape}")
    if array.shape[0] == 0:
        raise ValueError(f"{name} must have at least one row, got shape {value.shape}")
    return array


def _count(arrays: Mapping[str, NDArray[Any]]) -> int:
    sizes = {name: a.shape[0] for name, a in arrays.items() if a.shape[0] != 1}
    if len(set(sizes.values())) > 1:
        raise ValueError(f"per-trajectory inputs disagree on N: {sizes}")
    return next(iter(sizes.values()), 1)


_rows = as_rows


@dataclass(frozen=True)
class Plan:
    """A batch validated and ready to run: what :func:`pendulum.core.distributed.run_batch` takes
    beside the :class:`~pendulum.core.scenario.Scenario` (whose execution settings they read)."""

    model: str
    rows: dict[str, Array]  # x0, K, plant, controller and, unless tabulated, reference
    tabulated: Reference | None  # a one-coordinate reference tabulated on the half-step grid
    grid: _engine.TimeGrid
    effects: Effects = NO_EFFECTS
    torque: _engine.TorqueSource | None = None  # open loop: one torque table for every trajectory
    feedback: Feedback | None = None  # a state-feedback law instead of computed torque


def batch_count(rows: dict[str, Array], fx: Effects, n: int | None, feedback: Feedback | None = None) -> int:
    """N of a batch: the rows' (one row broadcasts), or ``n`` when every input is one row."""
    per_trajectory = {**rows, **fx.per_trajectory()}
    if feedback is not None:
        per_trajectory.update({f"controller {name}": a for name, a in feedback.arrays().items()})
    count = _count(per_trajectory)
    if n is not None:
        n = positive_int("n", n, MAX_TRAJECTORIES)
        if count not in (1, n):
            raise ValueError(f"n = {n} disagrees with the inputs' N = {count}")
        count = n
    check_trajectories(count)
    return count


def check_open_loop_effects(effects: Effects, torque: _engine.TorqueSource | None) -> None:
    """Measurement noise and delay act on what a controller measures: an open loop has none."""
    if torque is None:
        return
    if effects.noise_std is not None:
        raise ValueError("noise_std is measurement noise seen by a controller: an open-loop torque has none")
    if effects.delay_steps is not None:
        raise ValueError("delay delays what a controller measures: an open-loop torque has none")


def check_trajectories(count: int) -> None:
    """N within MAX_TRAJECTORIES: checked from the inputs' shapes, before any row is copied."""
    if count > MAX_TRAJECTORIES:
        raise ValueError(f"N must be <= {MAX_TRAJECTORIES}, got {count}")


def run_rows(
    model: str,
    rows: dict[str, Array],
    tabulated: Reference | None,
    grid: _engine.TimeGrid,
    n: int | None,
    threads: int | None,
    divergence_bound: float,
    progress: _engine.Progress | None,
    torque: _engine.TorqueSource | None = None,
    effects: Effects = NO_EFFECTS,
    trajectory_offset: int = 0,
    refuse_unstable: bool = True,
    feedback: Feedback | None = None,
) -> BatchResult:
    """Run validated input rows (x0, K, plant, controller, and reference unless ``tabulated``)
    of ``model``: the one path of every batch, the paper's and the mechanisms'. ``torque``: open
    loop, one torque table applied to every trajectory (K and controller then unused).
    ``effects``: validated saturation and noise rows; ``trajectory_offset``: the global index of
    the first row (keys the noise); ``refuse_unstable``: False for a slice of a checked batch."""
    count = batch_count(rows, effects, n, feedback)
    offset = check_offset(trajectory_offset, count)
    check_open_loop_effects(effects, torque)
    threads = _engine.default_threads() if threads is None else positive_int("threads", threads, 256)
    bound = _engine.divergence_bound(divergence_bound)
    report = _engine.progress_callback(progress)
    spec = _engine.RunSpec(
        x0=rows["x0"],
        p_plant=rows["plant"],
        p_ctrl=rows["controller"],
        K=rows["K"],
        sinusoids=rows.get("reference"),
        reference=tabulated,
        count=count,
        model=model,
        torque=torque,
        effects=effects,
        trajectory_offset=offset,
        feedback=feedback,
    )
    run = _engine.execute(spec, grid, bound, threads, report, refuse_unstable)
    summary = run.summaries
    nx = 2 * _engine.layout(model).dof
    return BatchResult(
        final_state=summary[:, 0:nx],
        rms_error=summary[:, nx],
        max_abs_error_after=summary[:, nx + 1],
        max_abs_torque=summary[:, nx + 2],
        rms_torque=summary[:, nx + 5],
        diverged=summary[:, nx + 3] != 0,
        diverged_time=summary[:, nx + 4],
        t=run.t,
        trajectories=run.records,
        unstable_step=run.unstable_step,
        columns=_engine.layout(model).record_columns,
    )
