"""The one path from Python into the C driver (``pendulum/_csrc/simulate.c``).

``simulate`` and ``simulate_batch`` both build a :class:`RunSpec` and call :func:`execute`, so a
trajectory is computed by the same code, bit for bit, whichever of them asked for it. Before
anything is allocated a run is sized (:func:`check_size`) and its step checked against RK4's
stability region (:func:`check_steps`); then the C workers run in threads that the calling thread
watches: it reports progress, and on Ctrl-C stops them and waits for them before raising.

The engine's concerns each have a module, and this one assembles them (its names re-exported
here, where the runtime has always imported them from):

- ``_layout``: a model's sizes and the driver's columns;
- ``_time_grid``: the step grid of a run;
- ``_torque_sources``: open-loop torque, tabulated on the step grid;
- ``_limits``: the work and memory bounds, checked before anything is allocated;
- ``_stability``: dt against RK4's stability region, the control period of a hold;
- ``_run_spec``: what a run is given and what it returns;
- ``_threads``: the worker threads, progress and Ctrl-C;
- ``_user_loop``: the loop of a Python controller.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._checks import finite_scalar
from pendulum.core._layout import RECORD_COLUMNS, SUMMARY_COLUMNS, Layout, has_computed_torque, layout
from pendulum.core._limits import MAX_BYTES, MAX_TRAJECTORY_STEPS, MAX_USER_STEPS, check_size, delay_ring
from pendulum.core._run_spec import RunOutput, RunSpec
from pendulum.core._saturation_noise import Effects
from pendulum.core._stability import (
    CHECK_ROWS,
    RK4_GROWTH_LIMIT,
    RK4_STABLE_FRACTION,
    StepCheck,
    check_period,
    check_steps,
    rest_configurations,
    rk4_step_limit,
)
from pendulum.core._threads import (
    INLINE_BLOCK_STEPS,
    POLL_SECONDS,
    PROGRESS_SECONDS,
    Progress,
    default_threads,
    progress_callback,
    run_calls,
)
from pendulum.core._time_grid import MAX_STEPS, METRIC_AFTER, TimeGrid, time_grid
from pendulum.core._torque_sources import SampledTorque, TorqueSource, torque_source, torque_value
from pendulum.core._user_loop import UserController, run_user_controller
from pendulum.core.backends import native
from pendulum.core.reference import half_step_table
from pendulum.core.state_feedback import Feedback

__all__ = [
    "CHECK_ROWS",
    "INLINE_BLOCK_STEPS",
    "MAX_BYTES",
    "MAX_STEPS",
    "MAX_TRAJECTORY_STEPS",
    "MAX_USER_STEPS",
    "METRIC_AFTER",
    "POLL_SECONDS",
    "PROGRESS_SECONDS",
    "RECORD_COLUMNS",
    "RK4_GROWTH_LIMIT",
    "RK4_STABLE_FRACTION",
    "SUMMARY_COLUMNS",
    "Layout",
    "Progress",
    "RunOutput",
    "RunSpec",
    "SampledTorque",
    "StepCheck",
    "TimeGrid",
    "TorqueSource",
    "UserController",
    "build_info",
    "check_period",
    "check_size",
    "check_steps",
    "default_threads",
    "delay_ring",
    "divergence_bound",
    "execute",
    "has_computed_torque",
    "layout",
    "native",
    "progress_callback",
    "rest_configurations",
    "rk4_step_limit",
    "run_user_controller",
    "time_grid",
    "torque_source",
    "torque_value",
]

Array = NDArray[np.float64]


def divergence_bound(value: float) -> float:
    bound = finite_scalar("divergence_bound", value)
    if bound <= 0:
        raise ValueError(f"divergence_bound must be > 0, got {bound:g}")
    return bound


def check_energy_law(model: str, params: Array, shape: Layout) -> None:
    """Refuse the state feedback's energy law where the driver has none (the model generated no
    collocated PFL), or with parameter rows not of the model's width, before any C runs."""
    if not native(model)[1].sim_has_energy_swingup():
        raise ValueError(
            f"SwitchedController.recover: the energy law needs the generated pfl_torque, energy and "
            f"goal_energy (the collocated PFL of an acrobot or a pendubot); {model} has not them"
        )
    if params.shape[1] != shape.width["p"]:
        raise ValueError(
            f"SwitchedController.recover.params must have {shape.width['p']} entries (the parameters of "
            f"{model}, in order), got {params.shape[1]}"
        )


def execute(
    spec: RunSpec,
    grid: TimeGrid,
    bound: float,
    threads: int,
    progress: Progress | None,
    refuse_unstable: bool = True,
) -> RunOutput:
    """Size, check, allocate and run; trajectories whose step RK4 cannot take are reported diverged.

    Raises ValueError when the run is too large or, with ``refuse_unstable``, when dt is outside
    RK4's stability region for every trajectory (a slice of a checked batch passes False: its
    trajectories are flagged as in the batch); KeyboardInterrupt (once every worker has stopped)
    on Ctrl-C.
    """
    if spec.sinusoids is not None and spec.reference is not None:
        raise ValueError("give at most one of a sinusoid reference or a tabulated reference")
    if spec.feedback is None and spec.torque is None and spec.sinusoids is None and spec.reference is None:
        raise ValueError("computed torque needs a reference: a sinusoid or a tabulated one")
    shape = layout(spec.model)
    if spec.feedback is not None and spec.feedback.energy is not None:
        check_energy_law(spec.model, spec.feedback.energy.p, shape)
    if spec.reference is not None and shape.dof != 1:
        raise ValueError("a tabulated reference is for one coordinate; give sinusoid rows of each joint")
    check_size(
        spec.count,
        grid,
        tabulated=spec.reference is not None,
        shape=shape,
        torque_tables=0 if spec.torque is None else 1,
        ring=delay_ring(spec.effects, threads, shape),
    )
    # full-state feedback: RK4 integrates the plant under a torque of the state, checked as the
    # open loop (the plant at every rest configuration)
    steps = check_steps(
        grid,
        spec.K,
        spec.p_plant,
        spec.p_ctrl,
        shape,
        open_loop=spec.torque is not None or spec.feedback is not None,
    )
    # the benchmark's model set integrates what the check refuses, as its makers do
    checked = not spec.effects.rk4_unchecked
    if checked and refuse_unstable and steps.unstable.all():
        raise ValueError(steps.message(grid.dt))
    held = check_period(grid, spec.K, shape, open_loop=spec.torque is not None)
    if checked and refuse_unstable and held is not None and (held.unstable | steps.unstable).all():
        raise ValueError(held.message())
    torque = None if spec.torque is None else spec.torque.table(grid, shape.inputs)
    table = None if spec.reference is None else half_step_table(spec.reference, grid.dt, grid.n_steps)
    samples = grid.samples
    records = np.full((spec.count, samples, len(shape.record_columns)), np.nan) if samples else None
    summaries = _run(spec, table, grid, bound, threads, records, progress, torque)
    unstable = np.broadcast_to(steps.unstable, (spec.count,)).copy()
    if held is not None:
        unstable |= np.broadcast_to(held.unstable, (spec.count,))
    if not checked:
        unstable[:] = False
    if unstable.any():
        # never a result: NaN metrics and trajectory; diverged_time says if it also left the bound
        diverged = shape.summary_columns.index("diverged")
        summaries[unstable, :diverged] = np.nan
        summaries[unstable, diverged] = 1.0
        summaries[unstable, shape.summary_columns.index("rms_torque")] = np.nan
        if records is not None:
            records[unstable] = np.nan
    return RunOutput(summaries, records, grid.record_times(), unstable)


def build_info() -> dict[str, int]:
    """How the extension was compiled: SIMD sin/cos (libmvec), the build machine's instruction set."""
    _, lib = native(DEFAULT_MODEL)
    features = lib.sim_build_features()
    return {
        "vector_math": bool(features & lib.SIM_FEATURE_VECTOR_MATH),
        "native_isa": bool(features & lib.SIM_FEATURE_NATIVE_ISA),
        "lanes": int(lib.sim_lanes()),
    }


def _run(
    spec: RunSpec,
    table: Array | None,
    grid: TimeGrid,
    bound: float,
    threads: int,
    records: Array | None,
    progress: Progress | None,
    torque: Array | None = None,
) -> Array:
    """Run every trajectory in C worker threads; returns summaries, fills ``records``.

    ``torque``: None (closed loop) or the open-loop table (n_steps + 1, NU) shared by all.
    """
    shape = layout(spec.model)
    ffi, lib = native(spec.model)
    if (lib.sim_dof(), lib.sim_record_size(), lib.sim_summary_size()) != (
        shape.dof,
        len(shape.record_columns),
        len(shape.summary_columns),
    ):
        raise RuntimeError(f"the {spec.model} driver was compiled for other sizes than its metadata's")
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
    if lib.sim_record_count(cfg) != (0 if records is None else records.shape[1]):
        raise RuntimeError("records are not sized as the C driver writes them")
    # Everything the workers read or write. cffi pointers do not keep their buffers alive, so the
    # arrays themselves are held here, by every worker, until all of them have returned.
    buffers: list[object] = [cfg]

    def column(array: Array | None, width: int) -> tuple[object, int]:
        if array is None:
            return ffi.NULL, 0
        contiguous = np.ascontiguousarray(array, dtype=np.float64)
        buffers.append(contiguous)
        stride = 0 if contiguous.shape[0] == 1 else width
        return ffi.cast("double *", ffi.from_buffer(contiguous)), stride

    widths = shape.width
    inputs = ffi.new("sim_inputs *")
    inputs.x0, inputs.x0_stride = column(spec.x0, widths["x0"])
    inputs.p_plant, inputs.p_plant_stride = column(spec.p_plant, widths["p"])
    inputs.p_ctrl, inputs.p_ctrl_stride = column(spec.p_ctrl, widths["p"])
    inputs.K, inputs.K_stride = column(spec.K, widths["K"])
    inputs.ref, inputs.ref_stride = column(spec.sinusoids, widths["ref"])
    inputs.table = column(table, 3 * shape.dof)[0]
    if torque is not None:
        if torque.shape != (grid.n_steps + 1, shape.inputs):
            raise RuntimeError("the torque table is not sized as the C driver reads it")
        inputs.torque = column(torque.reshape(1, -1), 0)[0]  # one table, shared: stride 0
        inputs.torque_stride = 0
    effects = spec.effects
    for name, rows, row_width in (
        ("tau_max", effects.tau_max, shape.inputs),
        ("noise_std", effects.noise_std, 2 * shape.dof),
    ):
        if rows is not None and (rows.shape[1:] != (row_width,) or len(rows) not in (1, spec.count)):
            raise RuntimeError(f"the {name} rows are not sized as the C driver reads them")
    if (effects.noise_std is not None or effects.delay_steps is not None) and torque is not None:
        raise RuntimeError("measurement noise and delay need a controller: the open loop has none")
    inputs.tau_max, inputs.tau_max_stride = column(effects.tau_max, shape.inputs)
    inputs.noise_std, inputs.noise_std_stride = column(effects.noise_std, 2 * shape.dof)
    inputs.seed = effects.seed
    inputs.trajectory_offset = spec.trajectory_offset
    if spec.feedback is not None:
        inputs.feedback = _feedback_struct(ffi, spec.feedback, spec.count, shape, buffers, column)
    if effects.disturbed:
        inputs.disturb = _disturbance_struct(ffi, effects, spec.count, shape, buffers, column)
    max_delay = 0 if effects.delay_steps is None else int(effects.delay_steps.max())
    work_size = int(lib.sim_work_size(max_delay))
    summaries = np.empty((spec.count, len(shape.summary_columns)))
    summary_ptr = ffi.cast("double *", ffi.from_buffer(summaries))
    record_ptr = ffi.NULL if records is None else ffi.cast("double *", ffi.from_buffer(records))
    width = grid.samples * len(shape.record_columns)

    threads = max(1, min(threads, spec.count))
    edges = np.linspace(0, spec.count, threads + 1).round().astype(int)
    ranges = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    cancel = ffi.new("int *")
    done = ffi.new("long long[]", len(ranges))
    calls = []
    for i, (first, stop) in enumerate(ranges):
        control = ffi.new("sim_control *", {"cancel": cancel, "done": done + i})
        if work_size:  # this call's ring buffer, written only by its thread
            ring_buffer = ffi.new("double[]", work_size)
            buffers.append(ring_buffer)
            control.work = ring_buffer
        rec = ffi.NULL if records is None else record_ptr + first * width
        summ = summary_ptr + first * len(shape.summary_columns)
        calls.append((cfg, inputs, first, stop - first, rec, summ, control))
    buffers += [inputs, summaries, records, cancel, done, calls]

    total = spec.count * grid.n_steps
    lanes = int(lib.sim_lanes())
    block_steps = sum(-(-(stop - first) // lanes) for first, stop in ranges) * grid.n_steps
    run_calls(lib.sim_run_batch, calls, block_steps, cancel, done, total, progress, buffers)
    return summaries


def _feedback_struct(
    ffi: Any,
    fb: Feedback,
    count: int,
    shape: Layout,
    buffers: list[object],
    column: Callable[..., tuple[object, int]],
) -> Any:
    """The sim_feedback of validated rows, every array held in ``buffers``."""
    nx, nu = 2 * shape.dof, shape.inputs
    widths = {
        "lqr": nx + nu + nu * nx,
        "table": fb.knots * (1 + nx + nu + nu * nx),
        "S": nx * nx,
        "energy_p": shape.width["p"],
    }
    for name, rows in fb.arrays().items():
        if rows.shape[1:] != (widths[name],) or len(rows) not in (1, count):
            raise RuntimeError(f"the feedback's {name} rows are not sized as the C driver reads them")
    struct = ffi.new("sim_feedback *")
    struct.lqr, struct.lqr_stride = column(fb.lqr, widths["lqr"])
    struct.table, struct.table_stride = column(fb.table, widths["table"])
    struct.knots = fb.knots
    struct.S, struct.S_stride = column(fb.S, widths["S"])
    struct.rho, struct.rho_out = fb.rho, fb.rho_out
    struct.lqr_after_table = int(fb.lqr_after_table)
    energy = fb.energy
    struct.energy = int(energy is not None)
    if energy is not None:
        struct.energy_p, struct.energy_p_stride = column(energy.p, widths["energy_p"])
        struct.kp, struct.kd, struct.ke = energy.kp, energy.kd, energy.ke
        struct.pump_limit = energy.pump_limit
        struct.driven, struct.pump_rate = energy.driven, energy.pump_rate
        struct.rho_energy = energy.rho
        struct.energy_wrap = int(energy.wrap)
    else:
        struct.energy_p, struct.energy_p_stride = ffi.NULL, 0
    wrap = np.ascontiguousarray(fb.wrap, dtype=np.int64)
    if wrap.shape != (shape.dof,):
        raise RuntimeError("the feedback's wrap mask is not one entry per coordinate")
    buffers += [struct, wrap]
    struct.wrap = ffi.cast("long *", ffi.from_buffer(wrap))
    return struct


def _disturbance_struct(
    ffi: Any,
    fx: Effects,
    count: int,
    shape: Layout,
    buffers: list[object],
    column: Callable[..., tuple[object, int]],
) -> Any:
    """The sim_disturbances of validated effects, every array held in ``buffers``."""
    nu = shape.inputs
    struct = ffi.new("sim_disturbances *")
    pulses = 0 if fx.pulses is None else fx.pulses.shape[1] // 4
    for name, rows, width in (
        ("torque_noise_std", fx.torque_noise_std, nu),
        ("torque_factor", fx.torque_factor, nu),
        ("delay_steps", fx.delay_steps, 1),
        ("pulses", fx.pulses, 4 * pulses),
    ):
        if rows is not None and (rows.shape[1:] != (width,) or len(rows) not in (1, count)):
            raise RuntimeError(f"the {name} rows are not sized as the C driver reads them")
    struct.torque_noise_std, struct.torque_noise_std_stride = column(fx.torque_noise_std, nu)
    struct.torque_factor, struct.torque_factor_stride = column(fx.torque_factor, nu)
    struct.pulses, struct.pulses_stride = column(fx.pulses, 4 * pulses)
    struct.n_pulses = pulses
    struct.first_order = int(fx.first_order)
    struct.pulses_held = int(fx.pulses_held)
    if fx.delay_steps is not None:
        delay = np.ascontiguousarray(fx.delay_steps, dtype=np.int64)
        buffers.append(delay)
        struct.delay = ffi.cast("long *", ffi.from_buffer(delay))
        struct.delay_stride = 0 if len(delay) == 1 else 1
        struct.max_delay = int(delay.max())
    buffers.append(struct)
    return struct
