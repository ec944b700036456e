"""One trajectory under a Python controller: the steps looped in Python over the plant's generated
C xdot, with the C driver's RK4 operations and metrics."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from pendulum.core._layout import Layout, has_computed_torque, layout
from pendulum.core._limits import MAX_USER_STEPS, check_size
from pendulum.core._run_spec import RunOutput, RunSpec
from pendulum.core._stability import check_steps
from pendulum.core._threads import PROGRESS_SECONDS, Progress
from pendulum.core._time_grid import TimeGrid
from pendulum.core._torque_sources import torque_value
from pendulum.core.backends import evaluate, get_backend, metadata, native
from pendulum.core.reference import Reference

Array = NDArray[np.float64]
UserController = Callable[[float, Array, Array, Array], object]


def _step_references(
    shape: Layout, sinusoids: Array | None, reference: Reference | None, t: Array
) -> tuple[Array, Array]:
    """x_ref (S, 2 NQ) and a_ref (S, NQ) at the step times t (zero for a model without computed
    torque: it has no reference)."""
    if not has_computed_torque(shape.model):
        return np.zeros((len(t), 2 * shape.dof)), np.zeros((len(t), shape.dof))
    if sinusoids is not None:
        x_ref, a_ref = evaluate(
            get_backend("c", shape.model), "reference_sinusoid", t[:, np.newaxis], sinusoids[0]
        )
        return np.ascontiguousarray(x_ref.reshape(len(t), -1)), np.ascontiguousarray(
            a_ref.reshape(len(t), -1)
        )
    assert reference is not None
    q, dq, ddq = (np.asarray(v, dtype=np.float64) for v in reference.sample(t))
    return np.stack([q, dq], axis=1), ddq.reshape(len(t), 1)


def run_user_controller(
    control: UserController,
    spec: RunSpec,
    grid: TimeGrid,
    bound: float,
    progress: Progress | None,
) -> RunOutput:
    """One trajectory under a Python controller ``control(t, x, x_ref, a_ref) -> tau``.

    The controller is sampled once per step, at t_k = k dt with the state x_k, and its torque is
    held over the step (sampled-data control with control_period = dt); RK4 integrates the
    plant's generated C ``xdot`` with that torque, called once per stage through cffi, the steps
    looped in Python with the driver's RK4 operations in its order. The metrics are the C driver's
    (simulate.h). Measured on the pendulum (10^4 steps): ~10 us a step of loop overhead plus the
    controller's own time (an LQ law through ``evaluate`` adds ~15 us), against ~0.15 us a step
    for the C driver's sampled-data loop: 60x slower with a free controller, ~150x with that one.
    """
    shape = layout(spec.model)
    if grid.n_steps > MAX_USER_STEPS:
        raise ValueError(
            f"a Python controller runs at most {MAX_USER_STEPS:.0e} steps (~10 us each), got {grid.n_steps}: "
            "a larger dt or a shorter t_final"
        )
    check_size(1, grid, tabulated=True, shape=shape)
    steps = check_steps(grid, spec.K, spec.p_plant, spec.p_ctrl, shape, open_loop=True)
    if steps.unstable.all():
        raise ValueError(steps.message(grid.dt))
    n, h, nq, nu = grid.n_steps, grid.dt, shape.dof, shape.inputs
    nx = 2 * nq
    times = np.arange(n + 1, dtype=np.float64) * h
    x_ref, a_ref = _step_references(shape, spec.sinusoids, spec.reference, times)
    x_ref.flags.writeable = False  # rows handed to the controller as they are
    a_ref.flags.writeable = False
    ffi, lib = native(spec.model)
    xdot = getattr(lib, f"{metadata(spec.model).C_PREFIX}_xdot")
    states = np.empty((n + 1, nx))
    torques = np.empty((n + 1, nu))
    # the state and the stages in cffi arrays, stepped with Python floats: for these few entries
    # faster than NumPy's per-call overhead, and the same IEEE operations as simulate.c's RK4
    x = ffi.new("double[]", [float(v) for v in spec.x0[0]])
    p = ffi.new("double[]", [float(v) for v in spec.p_plant[0]])
    u = ffi.new("double[]", nu)
    xs, k1, k2, k3, k4 = (ffi.new("double[]", nx) for _ in range(5))
    x_view = np.frombuffer(ffi.buffer(x), dtype=np.float64)
    u_view = np.frombuffer(ffi.buffer(u), dtype=np.float64)
    entries = range(nx)
    half, sixth = 0.5 * h, h / 6.0
    scalar = nu == 1
    died = math.nan
    reported = time.monotonic()
    for k in range(n + 1):
        t = k * h
        if progress is not None and k % 1024 == 0 and time.monotonic() - reported >= PROGRESS_SECONDS:
            progress(k, n)
            reported = time.monotonic()
        states[k] = x_view
        value = control(t, x_view.copy(), x_ref[k], a_ref[k])
        if scalar and type(value) is float and math.isfinite(value):
            u[0] = value  # the common case, checked without NumPy
        else:
            u_view[:] = torque_value("controller", value, nu, t)
        torques[k] = u_view
        if k == n:
            break
        # simulate.c's RK4, the same operations in the same order
        xdot(x, u, p, k1)
        for i in entries:
            xs[i] = x[i] + half * k1[i]
        xdot(xs, u, p, k2)
        for i in entries:
            xs[i] = x[i] + half * k2[i]
        xdot(xs, u, p, k3)
        for i in entries:
            xs[i] = x[i] + h * k3[i]
        xdot(xs, u, p, k4)
        for i in entries:
            x[i] += sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if not all(abs(x[i]) <= bound for i in entries):  # NaN too
            died = (k + 1) * h
            break
    summaries = np.full((1, len(shape.summary_columns)), np.nan)
    if math.isnan(died):
        e = x_ref[:, :nq] - states[:, :nq]
        e2 = np.einsum("ij,ij->i", e, e)
        e2[0] *= 0.5
        e2[-1] *= 0.5
        total = float(np.sum(e2))
        if math.isfinite(total):
            summaries[0, :nx] = states[n]
            summaries[0, nx] = math.sqrt(total / n)
            summaries[0, nx + 1] = float(np.max(np.abs(e[grid.metric_from_step :]), initial=0.0))
            summaries[0, nx + 2] = float(np.max(np.abs(torques)))
            summaries[0, nx + 3] = 0.0
            tau2 = np.einsum("ij,ij->i", torques, torques)
            summaries[0, nx + 5] = math.sqrt((float(np.sum(tau2)) - 0.5 * (tau2[0] + tau2[-1])) / n)
        else:  # e^2 overflowed within the bound: divergence, as in the C driver
            died = float(np.argmax(~np.isfinite(np.cumsum(e2)))) * h
    if not math.isnan(died):
        summaries[0, nx + 3] = 1.0
        summaries[0, nx + 4] = died
    records = None
    if grid.samples:
        index = np.minimum(np.arange(grid.samples) * grid.record_stride, n)
        records = np.concatenate([states[index], torques[index], x_ref[index], a_ref[index]], axis=1)
        if not math.isnan(died):
            records[:] = np.nan
        records = records[np.newaxis]
    if progress is not None:
        progress(n, n)  # the last report has done == total, as _run's, diverged or not
    return RunOutput(summaries, records, grid.record_times(), np.zeros(1, dtype=bool))
