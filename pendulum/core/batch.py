"""Many closed-loop trajectories in one call: loops over trajectories and time run in C.

Each trajectory is computed by the same C code as :func:`pendulum.simulate`, so its result is
bitwise the same, whatever the number of threads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core import _engine
from pendulum.core._checks import finite_array, one_row, positive_int
from pendulum.core._saturation_noise import NO_EFFECTS, Effects, check_effects, check_offset
from pendulum.core.reference import PAPER_REFERENCE, Reference, sinusoid_rows
from pendulum.core.state_feedback import Feedback
from pendulum.paper.model import ParamsLike, gains_array, params_array

if TYPE_CHECKING:  # dask is optional: imported by pendulum.core.distributed when a client is given
    from distributed import Client

Array = NDArray[np.float64]
MAX_TRAJECTORIES = 10**8


@dataclass(frozen=True)
class BatchResult:
    """Summaries of N trajectories, and the trajectories themselves when recorded."""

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


def _rows(name: str, value: Array, width: int) -> Array:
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


def simulate_batch(
    x0: ArrayLike = (0.0, 0.0),
    *,
    K: ArrayLike | None = None,
    plant: ParamsLike = None,
    controller: ParamsLike = None,
    reference: Reference | ArrayLike = PAPER_REFERENCE,
    t_final: float = 10.0,
    dt: float = 1e-3,
    control_period: float | None = None,
    record_every: int | None = None,
    metric_after: float | None = None,
    threads: int | None = None,
    divergence_bound: float = 1e6,
    n: int | None = None,
    progress: _engine.Progress | None = None,
    torque: object = None,
    tau_max: ArrayLike | None = None,
    noise_std: ArrayLike | None = None,
    seed: int = 0,
    trajectory_offset: int = 0,
    client: Client | None = None,
    chunk_size: int | None = None,
) -> BatchResult:
    """Simulate N closed loops; every per-trajectory input is one row (broadcast) or N rows.

    Args:
        x0: (2,) or (N, 2) initial states.
        K: (2,) or (N, 2) gains [K1, K2], both > 0.
        plant, controller: PendulumParams, or (4,)/(N, 4) rows of m, L, g, b; default the paper's.
        reference: a Sinusoid, (4,)/(N, 4) rows of sinusoid parameters (amplitude, angular
            frequency, phase, offset), both evaluated in C; or any Reference, shared by all.
        record_every: None keeps summaries only (N = 10^6 fits in memory); k keeps every k-th step.
        threads: worker threads over trajectories (default: all cores); results do not depend on it.
        n: the number of trajectories when every input is a single row.
        progress: called as ``progress(done, total)`` in trajectory-steps from the calling thread,
            at most four times a second and once at the end with done == total.
        torque: open loop (K and controller then None), shared by every trajectory, as for
            :func:`pendulum.simulate`: samples on the step grid, a SampledTorque or a callable.
        tau_max: torque saturation |tau| <= tau_max [N m]: a scalar, or (N,) a limit per
            trajectory (inf: none); default None, no limit. Records and ``max_abs_torque`` hold
            the applied (clipped) torque.
        noise_std: measurement noise seen by the controller only: (2,) or (N, 2) std of theta
            [rad] and dtheta [rad/s]; the plant integrates, and the metrics judge, the true state.
            Continuous control draws one noise per step, held over its RK4 stages; with
            ``control_period`` one per controller sample. Default None (a zero std is no noise,
            bit for bit).
        seed: the noise's seed (0 .. 2^64 - 1). The noise of a trajectory is a function of
            (seed, trajectory_offset + its index, step) alone: the same on any number of threads
            and in any slice of the batch run with its offset.
        trajectory_offset: the global index of the first trajectory (default 0).
        client: a ``dask.distributed.Client``: the trajectories run on its cluster in chunks of
            ``chunk_size`` (default: N / (4 x the cluster's worker threads), at least 1024), each
            chunk on the same C engine, gathered in order; bitwise the local result. ``threads``
            must then be None. See :func:`pendulum.core.distributed.run_distributed`.
        Other arguments as for :func:`pendulum.simulate`.

    A diverging trajectory is flagged (``diverged``, ``diverged_time``) with NaN metrics; the
    others are unaffected. So is a trajectory whose dt is outside RK4's stability region for its
    own plant and controller (``unstable_step``): it is never returned as a result. When that is
    every trajectory, the batch is refused with a ValueError instead, naming the largest dt.

    Work is bounded: trajectories x steps <= 10^11, and everything allocated <= 8 GiB; both are
    checked before anything is allocated. Ctrl-C stops the C workers within a fraction of a
    second and raises KeyboardInterrupt once all of them have stopped.
    """
    from pendulum.core.mechanism import Mechanism  # here: pendulum.core.mechanism imports this module

    source = Mechanism._open_loop(K, controller, control_period, torque)
    grid = _engine.time_grid(t_final, dt, control_period, record_every, metric_after)
    rows = {
        "x0": _rows("x0", finite_array("x0", x0, 2), 2),
        "K": _rows("K", gains_array(np.ones(2) if K is None else K), 2),
        "plant": _rows("plant", params_array(plant, "plant"), 4),
        "controller": _rows("controller", params_array(controller, "controller"), 4),
    }
    sinusoids = sinusoid_rows(reference)
    if sinusoids is not None:
        rows["reference"] = _rows("reference", sinusoids, 4)
    tabulated = reference if sinusoids is None else None
    fx = check_effects(tau_max, noise_std, seed, dof=1, inputs=1)
    return run_batch(
        DEFAULT_MODEL,
        rows,
        tabulated,  # type: ignore[arg-type]
        grid,
        n=n,
        threads=threads,
        divergence_bound=divergence_bound,
        progress=progress,
        torque=source,
        effects=fx,
        trajectory_offset=trajectory_offset,
        client=client,
        chunk_size=chunk_size,
    )


def run_batch(
    model: str,
    rows: dict[str, Array],
    tabulated: Reference | None,
    grid: _engine.TimeGrid,
    *,
    n: int | None,
    threads: int | None,
    divergence_bound: float,
    progress: _engine.Progress | None,
    torque: _engine.TorqueSource | None,
    effects: Effects,
    trajectory_offset: int,
    client: Client | None,
    chunk_size: int | None,
    feedback: Feedback | None = None,
) -> BatchResult:
    """Validated rows of ``model`` on local threads (:func:`run_rows`), or on the cluster of
    ``client`` in chunks (:func:`pendulum.core.distributed.run_distributed`): the one choice of every
    batch front end."""
    # N from the shapes first; then the broadcast rows are read as one row, never copied out
    n = batch_count(rows, effects, n, feedback)
    rows = {name: one_row(array) for name, array in rows.items()}
    effects = effects.one_rows()
    feedback = None if feedback is None else feedback.one_rows()
    if client is not None:
        from pendulum.core.distributed import run_distributed

        if threads is not None:
            raise ValueError("threads is for the local run: with a client the cluster's worker threads run")
        return run_distributed(
            client,
            model,
            rows,
            tabulated,
            grid,
            n=n,
            divergence_bound=divergence_bound,
            progress=progress,
            torque=torque,
            effects=effects,
            trajectory_offset=trajectory_offset,
            chunk_size=chunk_size,
            feedback=feedback,
        )
    if chunk_size is not None:
        raise ValueError("chunk_size is for a run on a client (client=...)")
    return run_rows(
        model,
        rows,
        tabulated,
        grid,
        n,
        threads,
        divergence_bound,
        progress,
        torque,
        effects=effects,
        trajectory_offset=trajectory_offset,
        feedback=feedback,
    )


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
