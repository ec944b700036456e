"""The one path from Python into the C driver (``pendulum/_csrc/simulate.c``).

``simulate`` and ``simulate_batch`` both build a :class:`RunSpec` and call :func:`execute`, so a
trajectory is computed by the same code, bit for bit, whichever of them asked for it. Before
anything is allocated a run is sized (:func:`check_size`) and its step checked against RK4's
stability region (:func:`check_steps`); then the C workers run in threads that the calling thread
watches: it reports progress, and on Ctrl-C stops them and waits for them before raising.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core import linear_design
from pendulum.core._checks import finite_array, finite_scalar, positive_int, strictly_increasing
from pendulum.core._saturation_noise import NO_EFFECTS, Effects
from pendulum.core.backends import evaluate, get_backend, metadata, native
from pendulum.core.reference import Reference, half_step_table
from pendulum.core.state_feedback import Feedback

Array = NDArray[np.float64]
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Layout:
    """A model's sizes and the driver's columns, from its generated metadata (simulate.h)."""

    model: str
    dof: int  # coordinates NQ; the state has 2 NQ entries
    inputs: int
    parameters: int
    state_names: tuple[str, ...]
    record_columns: tuple[str, ...]  # x, u, x_ref, a_ref
    summary_columns: tuple[str, ...]

    @property
    def width(self) -> dict[str, int]:
        """Row widths of the driver's per-trajectory inputs."""
        return {"x0": 2 * self.dof, "p": self.parameters, "K": 2 * self.dof, "ref": 4 * self.dof}


@cache
def layout(model: str = DEFAULT_MODEL) -> Layout:
    meta = metadata(model)
    slots = meta.SLOTS
    x = tuple(slots["x"])
    return Layout(
        model=model,
        dof=int(meta.DOF),
        inputs=len(slots["u"]),
        parameters=len(slots["p"]),
        state_names=x,
        # a model without computed torque (underactuated) has no reference slots: its records name
        # the state feedback's reference (simulate_general.h) as the others' are named
        record_columns=(
            *x,
            *slots["u"],
            *slots.get("x_ref", tuple(f"{name}_d" for name in x)),
            *slots.get("a_ref", tuple(f"dd{name}_d" for name in x[: int(meta.DOF)])),
        ),
        summary_columns=(
            *(f"{name}_final" for name in x),
            "rms_error",
            "max_abs_error_after",
            "max_abs_torque",
            "diverged",
            "diverged_time",
            "rms_torque",
        ),
    )


RECORD_COLUMNS = layout().record_columns  # the paper's pendulum: theta, dtheta, tau, theta_d, ...
SUMMARY_COLUMNS = layout().summary_columns
MAX_STEPS = 10**9  # per trajectory
METRIC_AFTER = 5.0  # s: the default start of max |e| (section IV reads the error after the transient)
MAX_BYTES = 8 * 2**30  # refuse runs that would allocate more than 8 GiB (records, times, tables)
#: trajectories x steps. At the bench's 36 ns per trajectory-step on one core (19 ns on two) this is
#: an hour (half an hour on 2 cores): 10x the largest documented use (10^6 trajectories of 10 s at
#: dt = 1e-3), and 10^12, a t_final typed in ms, is refused instead of running for five hours.
MAX_TRAJECTORY_STEPS = 10**11
POLL_SECONDS = 0.05  # how often the calling thread looks at the workers
#: Runs of at most this many block-steps (a block is the build's lanes of trajectories, ~170 ns a
#: step in the baseline build, ~20 ms in all) are run in the calling thread: they end before a
#: Ctrl-C would be noticed anyway, and handing them to a thread costs 10-30% of a 10 s simulate().
INLINE_BLOCK_STEPS = 1 << 17
PROGRESS_SECONDS = 0.25  # at most four progress reports a second
#: A decaying mode lambda needs |R(dt lambda)| <= 1; dt is kept to 90% of the step where |R| = 1
#: along lambda's ray. The linearisation is at rest with zero reference, and with a mismatched
#: controller model the Jacobian changes along the run (its gravity terms go with cos(theta)); at
#: 90% a mode on the real axis is still damped by |R(-2.51)| = 0.65 a step, while at the edge
#: itself an error would never decay and a small change of the Jacobian makes it grow.
RK4_STABLE_FRACTION = 0.9
#: A growing mode (the inverted pendulum's saddle) has no stability to keep: |dt lambda| <= 1 keeps
#: RK4's growth factor R(z) within 0.83% of the exact e^z (max of |R(z) e^-z - 1| over Re z >= 0,
#: |z| <= 1; 0.37% on the real axis), so the mode grows at the rate of the continuous system.
RK4_GROWTH_LIMIT = 1.0


# ----------------------------------------------------------------------------- timing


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


def divergence_bound(value: float) -> float:
    bound = finite_scalar("divergence_bound", value)
    if bound <= 0:
        raise ValueError(f"divergence_bound must be > 0, got {bound:g}")
    return bound


def progress_callback(value: object) -> Progress | None:
    if value is not None and not callable(value):
        raise ValueError(f"progress must be callable as progress(done, total) or None, got {value!r}")
    return value  # type: ignore[return-value]


# ----------------------------------------------------------------------------- open-loop torque


def _torque_rows(name: str, values: Array, inputs: int, where: str) -> Array:
    """Rows (R, NU) of torque: (R,) or (R, 1) when NU = 1, (R, NU) otherwise."""
    if inputs == 1 and values.ndim == 1:
        return values.reshape(-1, 1)
    if values.ndim == 2 and values.shape[1] == inputs:
        return values
    want = "(R,) or (R, 1)" if inputs == 1 else f"(R, {inputs})"
    raise ValueError(
        f"{name} must have shape {want}, a row of {inputs} input(s) per {where}, got {values.shape}"
    )


@dataclass(frozen=True)
class SampledTorque:
    """Torque samples on their own time grid, applied by zero-order hold.

    ``t`` (S,) strictly increasing, ``t[0] <= 0``; ``tau`` (S,) for the pendulum, (S, NU) for an
    arm. At step time t_k = k dt the torque is ``tau[i]`` of the last sample with t[i] <= t_k
    (to 1e-9 dt, so that samples on the step grid land on their step), held over the step; the
    last sample is held to t_final.
    """

    t: ArrayLike
    tau: ArrayLike

    def __post_init__(self) -> None:
        t = finite_array("SampledTorque: t", self.t)
        tau = finite_array("SampledTorque: tau", self.tau)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"SampledTorque: t must be a non-empty 1-D array of times, got shape {t.shape}")
        if not strictly_increasing(t):
            raise ValueError("SampledTorque: t must be strictly increasing")
        if tau.ndim not in (1, 2) or tau.shape[0] != t.size:
            raise ValueError(
                f"SampledTorque: tau must have shape ({t.size},) or ({t.size}, NU), a row per time, "
                f"got {tau.shape}"
            )
        # copies: finite_array may hand back a view of the caller's array, which could change later
        object.__setattr__(self, "t", t.copy())
        object.__setattr__(self, "tau", tau.copy())

    def table(self, grid: TimeGrid, inputs: int) -> Array:
        t, tau = np.asarray(self.t), np.asarray(self.tau)
        rows = _torque_rows("SampledTorque: tau", tau, inputs, "time")
        slack = 1e-9 * grid.dt
        if t[0] > slack:
            raise ValueError(f"SampledTorque: t must start at t <= 0 (the first step), got t[0] = {t[0]:g}")
        steps = np.arange(grid.n_steps + 1, dtype=np.float64) * grid.dt
        index = np.searchsorted(t, steps + slack, side="right") - 1
        return np.ascontiguousarray(rows[index])


@dataclass(frozen=True)
class TorqueSource:
    """A validated open-loop torque: step samples, a SampledTorque, or a callable t -> tau."""

    samples: Array | None = None
    sampled: SampledTorque | None = None
    function: Callable[[float], object] | None = None

    def table(self, grid: TimeGrid, inputs: int) -> Array:
        """(n_steps + 1, NU): the torque of each step k = 0 .. n_steps (sized by check_size first)."""
        n = grid.n_steps
        if self.sampled is not None:
            return self.sampled.table(grid, inputs)
        if self.samples is not None:
            rows = _torque_rows("torque", self.samples, inputs, "step")
            if len(rows) not in (n, n + 1):
                raise ValueError(
                    f"torque must have n_steps = {n} rows (one per step, the last held at t_final) or "
                    f"n_steps + 1 = {n + 1} (steps k = 0 .. n_steps, t = k dt), got {len(rows)}"
                )
            if len(rows) == n:
                rows = np.concatenate([rows, rows[-1:]])
            return np.ascontiguousarray(rows, dtype=np.float64)
        assert self.function is not None
        if n > MAX_USER_STEPS:
            raise ValueError(
                f"a callable torque is called at every step, at most {MAX_USER_STEPS:.0e} of them, got {n}: "
                "give samples, a larger dt or a shorter t_final"
            )
        table = np.empty((n + 1, inputs))
        for k in range(n + 1):
            t = k * grid.dt
            table[k] = torque_value("torque", self.function(t), inputs, t)
        return table


def torque_value(name: str, value: object, inputs: int, t: float) -> Array:
    """One torque (NU,) returned by a user's callable at time t, checked: shape and finite."""
    try:
        tau = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} returned {value!r} at t = {t:.9g} s, not a number or array of numbers"
        ) from None
    if tau.shape not in ((inputs,), () if inputs == 1 else (inputs,)):
        want = "a scalar or shape (1,)" if inputs == 1 else f"shape ({inputs},)"
        raise ValueError(f"{name} must return {want}, got shape {tau.shape} at t = {t:.9g} s")
    if not np.all(np.isfinite(tau)):
        raise ValueError(f"{name} returned a non-finite torque {tau.tolist()} at t = {t:.9g} s")
    return tau.reshape(inputs)


def torque_source(value: object) -> TorqueSource:
    """``torque=`` of simulate: samples on the step grid, a SampledTorque, or a callable t -> tau."""
    if isinstance(value, SampledTorque):
        return TorqueSource(sampled=value)
    if callable(value):
        return TorqueSource(function=value)
    if isinstance(value, (str, bytes)) or np.ndim(value) == 0:  # type: ignore[arg-type]
        raise ValueError(
            "torque must be samples on the step grid (an array), a SampledTorque or a callable t -> tau"
        )
    samples = finite_array("torque", value)  # type: ignore[arg-type]
    if samples.ndim not in (1, 2) or samples.shape[0] == 0:
        raise ValueError(f"torque must be (n_steps[+1],) or (n_steps[+1], NU) samples, got {samples.shape}")
    return TorqueSource(samples=samples)


# ----------------------------------------------------------------------------- sizes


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


# ----------------------------------------------------------------------------- RK4 step


def _rk4_amplification(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """RK4's stability function: one step multiplies the mode of eigenvalue lambda by R(dt lambda)."""
    return 1 + z * (1 + z * (1 / 2 + z * (1 / 6 + z / 24)))


def rk4_step_limit(eigenvalues: object) -> Array:
    """The largest dt RK4 may take for each eigenvalue (see RK4_STABLE_FRACTION, RK4_GROWTH_LIMIT).

    Decaying modes (Re lambda <= 0): the edge of RK4's region along lambda's ray, found by bisection
    (the region is star-shaped on rays of the left half-plane and lies within |z| < 2.97, so
    |R(u lambda / |lambda|)| <= 1 holds exactly for u up to the edge); inf for lambda = 0.
    """
    lam = np.asarray(eigenvalues, dtype=np.complex128)
    size = np.abs(lam)
    ray = lam / np.where(size > 0, size, 1.0)
    inside, outside = np.zeros(lam.shape), np.full(lam.shape, 3.0)
    for _ in range(42):  # 3 / 2^42 < 1e-12: the edge to 1e-12
        middle = 0.5 * (inside + outside)
        # the tolerance keeps the undamped rays: |R(iy)| is 1 - y^6/72 + ... , 1 + rounding near 0
        ok = np.abs(_rk4_amplification(middle * ray)) <= 1 + 1e-12
        inside, outside = np.where(ok, middle, inside), np.where(ok, outside, middle)
    with np.errstate(divide="ignore"):
        stable = RK4_STABLE_FRACTION * inside / size
        growing = RK4_GROWTH_LIMIT / size
    return np.where(size == 0, np.inf, np.where(lam.real > 0, growing, stable))


def _square(matrices: Array, size: int) -> Array:
    return matrices.reshape(*matrices.shape[:-1], size, size) if matrices.shape[-1] != size else matrices


def _closed_loop_jacobians(shape: Layout, K: Array, p_plant: Array, p_ctrl: Array) -> Array:
    """(R, 1, 2 NQ, 2 NQ): each row's closed loop linearised at rest, zero reference."""
    nx = 2 * shape.dof
    rest = np.zeros(nx)
    (jacobian,) = evaluate(
        get_backend("c", shape.model),
        "closed_loop_jacobian",
        rest,
        rest,
        np.zeros(shape.dof),
        K,
        p_plant,
        p_ctrl,
    )
    return _square(jacobian, nx).reshape(-1, 1, nx, nx)


def rest_configurations(shape: Layout) -> list[tuple[int, ...]]:
    """The equilibrium indices k in {0, 1}^NQ: every coordinate at 0 or pi."""
    return list(itertools.product((0, 1), repeat=shape.dof))


def _plant_jacobians(shape: Layout, p_plant: Array) -> Array:
    """(R, 2^NQ, 2 NQ, 2 NQ): the open-loop plant linearised at each rest configuration (every
    coordinate hanging down or straight up)."""
    nx = 2 * shape.dof
    backend = get_backend("c", shape.model)
    (states,) = evaluate(backend, "equilibrium", np.array(rest_configurations(shape), dtype=np.float64))
    (jacobian,) = evaluate(backend, "jacobian_x", states[:, np.newaxis, :], np.zeros(shape.inputs), p_plant)
    return _square(jacobian, nx).swapaxes(0, 1)


def _linearisations(shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array) -> Array:
    """(R, places, 2 NQ, 2 NQ): what RK4 integrates, linearised: the closed loop (continuous
    control) or the open-loop plant at every rest configuration."""
    if continuous:
        return _closed_loop_jacobians(shape, K, p_plant, p_ctrl)
    return _plant_jacobians(shape, p_plant)


def _parameter_defaults(shape: Layout) -> Array:
    return np.array([row[2] for row in metadata(shape.model).PARAMETERS], dtype=np.float64)


def _extreme_parameters(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, row: int
) -> str:
    """The parameters of ``row`` that make its linearisation non-finite ("plant L1 = 1e-200"):
    each one whose default makes it finite, in the plant or the controller alone or else in
    both; when no one parameter does, every one that differs from its default."""
    names = [entry[0] for entry in metadata(shape.model).PARAMETERS]
    defaults = _parameter_defaults(shape)
    sets = {"plant": p_plant[min(row, len(p_plant) - 1)], "controller": p_ctrl[min(row, len(p_ctrl) - 1)]}
    if not continuous:
        del sets["controller"]  # the open-loop plant alone is linearised
    gains = K[min(row, len(K) - 1)][np.newaxis]

    def finite_without(j: int, which: tuple[str, ...]) -> bool:
        """Finite once parameter j of the sets ``which`` takes its default."""
        changed = {key: values.copy() for key, values in sets.items()}
        for key in which:
            changed[key][j] = defaults[j]
        plant = changed["plant"]
        controller = changed.get("controller", plant)
        jacobians = _linearisations(shape, continuous, gains, plant[np.newaxis], controller[np.newaxis])
        return bool(np.isfinite(jacobians).all())

    def shown(which: tuple[str, ...], j: int) -> list[str]:
        return [f"{key} {names[j]} = {sets[key][j]:.4g}" for key in which]

    culprits: list[str] = []
    for j in range(len(names)):
        extreme = tuple(key for key, values in sets.items() if values[j] != defaults[j])
        alone = [key for key in extreme if finite_without(j, (key,))]
        if alone:
            culprits += shown(tuple(alone), j)
        elif len(extreme) > 1 and finite_without(j, extreme):
            culprits += shown(extreme, j)
    if culprits:
        return ", ".join(culprits)
    differing = [
        text
        for j in range(len(names))
        for key in sets
        for text in shown((key,), j)
        if sets[key][j] != defaults[j]
    ]
    return ", ".join(differing) or "the defaults"


def _finite_linearisations(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, first: int = 0
) -> Array:
    """:func:`_linearisations`, refused with the parameters that make a row's model singular or
    overflow (a mass matrix that is singular in floating point, lengths of 1e-200 or 1e200)."""
    jacobians = _linearisations(shape, continuous, K, p_plant, p_ctrl)
    finite = np.isfinite(jacobians.reshape(len(jacobians), -1)).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        which = f" (trajectory {first + row})" if len(jacobians) > 1 or first else ""
        system = "closed loop" if continuous else "open-loop plant"
        raise ValueError(
            f"the parameters{which} make the model singular or overflow: the {system} linearised "
            f"at rest is not finite (its mass matrix is singular in floating point, or a term "
            f"overflows); extreme: {_extreme_parameters(shape, continuous, K, p_plant, p_ctrl, row)}"
        )
    return jacobians


def _place(shape: Layout, index: tuple[int, ...]) -> str:
    """ "at theta = pi", "at q1 = 0, q2 = pi": where a rest configuration is."""
    return "at " + ", ".join(f"{q} = {'pi' if k else '0'}" for q, k in zip(shape.state_names, index))


@dataclass(frozen=True)
class StepCheck:
    """Which parameter rows dt is too large for, and the row with the smallest limit."""

    unstable: NDArray[np.bool_]  # (R,): R = 1 when all trajectories share K, plant and controller
    row: int
    dt_max: float
    eigenvalue: complex
    where: str  # where the linearisation is taken
    held: bool  # sampled-data control: RK4 integrates the open-loop plant

    def message(self, dt: float) -> str:
        system = "open-loop plant" if self.held else "closed loop"
        label = system + (" (the torque held between samples)" if self.held else "")
        lam = self.eigenvalue
        # a double root comes out of eigvals split by rounding (-100 +- 1e-6i): shown as real
        real = abs(lam.imag) <= 1e-6 * abs(lam)
        text = f"{lam.real:.5g}" if real else f"{lam.real:.5g}{lam.imag:+.5g}i"
        which = f" (trajectory {self.row})" if len(self.unstable) > 1 else ""
        if lam.real > 0:
            problem = f"too large for RK4 on the {label}{which}"
            where = f"{self.where}; a growing mode: the {system} itself is unstable there"
            rule = f"|dt lambda| <= {RK4_GROWTH_LIMIT:g} to follow its growth"
        else:
            problem = f"outside RK4's stability region for the {label}{which}"
            where, rule = self.where, f"{RK4_STABLE_FRACTION:.0%} of RK4's stability limit along lambda"
        return (
            f"dt = {dt:g} s is {problem}: its eigenvalue {text} ({where}) needs dt <= "
            f"{self.dt_max:.4g} s ({rule}); take a smaller dt"
        )


CHECK_ROWS = 1 << 16  # rows per evaluation of the linearisation: bounded temporaries


def _step_limits(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, first: int = 0
) -> tuple[Array, NDArray[np.complex128], NDArray[np.intp]]:
    """Per row: the smallest step limit of its eigenvalues, that eigenvalue, its place's index
    (``first``: the index of row 0 in the batch, for messages)."""
    jacobians = _finite_linearisations(shape, continuous, K, p_plant, p_ctrl, first)
    lam = np.linalg.eigvals(jacobians).astype(np.complex128)
    lam = lam.reshape(len(lam), -1)
    limits = rk4_step_limit(lam)
    which = limits.argmin(axis=1)
    rows = np.arange(len(which))
    return limits[rows, which], lam[rows, which], which // (2 * shape.dof)


@lru_cache(maxsize=1024)
def _one_row_limit(
    shape: Layout,
    continuous: bool,
    K: tuple[float, ...],
    p_plant: tuple[float, ...],
    p_ctrl: tuple[float, ...],
) -> tuple[float, complex, int]:
    """_step_limits of one parameter set, remembered: simulate() is often called with the same one."""
    limit, lam, place = _step_limits(
        shape, continuous, np.array([K]), np.array([p_plant]), np.array([p_ctrl])
    )
    return float(limit[0]), complex(lam[0]), int(place[0])


def check_steps(
    grid: TimeGrid,
    K: Array,
    p_plant: Array,
    p_ctrl: Array,
    shape: Layout | None = None,
    open_loop: bool = False,
) -> StepCheck:
    """dt against RK4's stability region for the system RK4 integrates, row by row.

    Continuous control: the closed loop of the plant and controller models run, linearised at
    rest with zero reference. Sampled-data control: within a hold RK4 integrates the plant alone,
    so the open-loop plant at every rest configuration (each coordinate at 0 or pi); so too with a
    given torque
    (``open_loop``: a torque table or a user controller, held over each step).
    """
    shape = shape or layout()
    continuous = grid.hold_steps == 0 and not open_loop
    places = (
        ("linearised at rest",) if continuous else tuple(_place(shape, k) for k in rest_configurations(shape))
    )
    rows = max(len(K), len(p_plant), len(p_ctrl)) if continuous else len(p_plant)
    if rows == 1:
        limit, eigenvalue, at = _one_row_limit(
            shape, continuous, *(tuple(a[0]) for a in (K, p_plant, p_ctrl))
        )
        return StepCheck(np.array([grid.dt > limit]), 0, limit, eigenvalue, places[at], not continuous)
    unstable = np.empty(rows, dtype=bool)
    best = (math.inf, 0, 0j, places[0])
    for start in range(0, rows, CHECK_ROWS):
        piece = slice(start, min(start + CHECK_ROWS, rows))
        gains, plant, ctrl = (a if len(a) == 1 else a[piece] for a in (K, p_plant, p_ctrl))
        smallest, lam, place = _step_limits(shape, continuous, gains, plant, ctrl, start)
        unstable[piece] = grid.dt > smallest
        i = int(smallest.argmin())
        if smallest[i] < best[0]:
            best = (float(smallest[i]), start + i, complex(lam[i]), places[place[i]])
    return StepCheck(unstable, best[1], best[0], best[2], best[3], not continuous)


def check_period(
    grid: TimeGrid, K: Array, shape: Layout, open_loop: bool = False
) -> linear_design.PeriodCheck | None:
    """Sampled-data control (a hold of the LQ computed torque): the control period against the
    closed-loop discrete eigenvalues of each gain row's error dynamics
    (:func:`pendulum.core.linear_design.check_control_period`); None when nothing is held."""
    if grid.hold_steps == 0 or open_loop:
        return None
    return linear_design.check_control_period(grid.hold_steps * grid.dt, K, shape.dof)


# ----------------------------------------------------------------------------- running


@dataclass(frozen=True)
class RunSpec:
    """Per-trajectory input rows (one row broadcasts to all) and the reference."""

    x0: Array  # (n or 1, 2 NQ)
    p_plant: Array  # (n or 1, NP)
    p_ctrl: Array  # (n or 1, NP)
    K: Array  # (n or 1, 2 NQ): K1, K2 of each joint
    sinusoids: Array | None  # (n or 1, 4 NQ) sinusoid rows evaluated in C, or None with reference
    reference: Reference | None  # tabulated on the half-step grid when sinusoids is None
    count: int
    model: str = DEFAULT_MODEL
    #: open loop: the torque, tabulated on the step grid once the run is sized (K, p_ctrl unused)
    torque: TorqueSource | None = None
    #: torque saturation and measurement noise (pendulum/core/_saturation_noise.py); none by default
    effects: Effects = NO_EFFECTS
    #: the global index of trajectory 0, which keys its noise: a slice of a batch run with its
    #: offset gives bitwise the batch's results
    trajectory_offset: int = 0
    #: full-state feedback (pendulum/core/state_feedback.py) instead of computed torque; None: not
    feedback: Feedback | None = None


@dataclass(frozen=True)
class RunOutput:
    summaries: Array  # (count, 2 NQ + 5), columns Layout.summary_columns
    records: Array | None  # (count, samples, columns), columns Layout.record_columns
    t: Array  # (samples,)
    unstable_step: NDArray[np.bool_]  # (count,): refused for its step; reported as diverged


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
    if refuse_unstable and steps.unstable.all():
        raise ValueError(steps.message(grid.dt))
    held = check_period(grid, spec.K, shape, open_loop=spec.torque is not None)
    if refuse_unstable and held is not None and (held.unstable | steps.unstable).all():
        raise ValueError(held.message())
    torque = None if spec.torque is None else spec.torque.table(grid, shape.inputs)
    table = None if spec.reference is None else half_step_table(spec.reference, grid.dt, grid.n_steps)
    samples = grid.samples
    records = np.full((spec.count, samples, len(shape.record_columns)), np.nan) if samples else None
    summaries = _run(spec, table, grid, bound, threads, records, progress, torque)
    unstable = np.broadcast_to(steps.unstable, (spec.count,)).copy()
    if held is not None:
        unstable |= np.broadcast_to(held.unstable, (spec.count,))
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


@cache
def has_computed_torque(model: str) -> bool:
    """Whether the model's driver has the computed-torque loop (a motor at every joint)."""
    return bool(native(model)[1].sim_has_computed_torque())


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 64))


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

    errors: list[BaseException] = []

    def work(args: tuple[object, ...], held: list[object]) -> None:
        # held: this thread's own reference to every buffer, for as long as it runs
        if hasattr(signal, "pthread_sigmask"):
            # Ctrl-C goes to the waiting thread, whose wait it ends at once, not to a worker
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            lib.sim_run_batch(*args)  # cffi releases the GIL: the workers run in parallel
        except BaseException as error:
            errors.append(error)  # raised in the calling thread

    total = spec.count * grid.n_steps
    lanes = int(lib.sim_lanes())
    if sum(-(-(stop - first) // lanes) for first, stop in ranges) * grid.n_steps <= INLINE_BLOCK_STEPS:
        for call in calls:  # short: Python raises a KeyboardInterrupt as soon as the call returns
            lib.sim_run_batch(*call)
    else:
        workers = [threading.Thread(target=work, args=(c, buffers), name="pendulum-simulate") for c in calls]
        _supervise(workers, cancel, lambda: sum(done[i] for i in range(len(ranges))), total, progress)
    if errors:
        raise errors[0]
    if progress is not None:
        progress(total, total)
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
    widths = {"lqr": nx + nu + nu * nx, "table": fb.knots * (1 + nx + nu + nu * nx), "S": nx * nx}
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
    if fx.delay_steps is not None:
        delay = np.ascontiguousarray(fx.delay_steps, dtype=np.int64)
        buffers.append(delay)
        struct.delay = ffi.cast("long *", ffi.from_buffer(delay))
        struct.delay_stride = 0 if len(delay) == 1 else 1
        struct.max_delay = int(delay.max())
    buffers.append(struct)
    return struct


def _supervise(
    workers: list[threading.Thread],
    cancel: Any,
    done: Callable[[], int],
    total: int,
    progress: Progress | None,
) -> None:
    """Start the workers and wait for all of them, reporting progress; stop them on Ctrl-C.

    Whatever ends the wait (Ctrl-C, an exception from ``progress``), the workers are told to stop
    and joined before it propagates: nothing they write may be freed while they run. In the main
    thread with Python's default SIGINT handler, Ctrl-C only sets the cancel flag (a second one
    cannot interrupt the joining) and KeyboardInterrupt is raised once all workers have stopped.
    """
    interrupted = False

    def on_sigint(signum: int, frame: object) -> None:
        nonlocal interrupted
        interrupted = True
        cancel[0] = 1

    own_sigint = (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    )
    previous = signal.signal(signal.SIGINT, on_sigint) if own_sigint else None
    try:
        try:
            for worker in workers:
                worker.start()
            reported = time.monotonic()
            while any(worker.is_alive() for worker in workers):
                next(worker for worker in workers if worker.is_alive()).join(POLL_SECONDS)
                if progress is not None and not cancel[0] and time.monotonic() - reported >= PROGRESS_SECONDS:
                    progress(int(done()), total)
                    reported = time.monotonic()
        except BaseException:
            cancel[0] = 1
            raise
        finally:
            _join_all(workers)
    finally:
        if own_sigint:
            signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt


def _join_all(workers: list[threading.Thread]) -> None:
    """Join every started worker; a KeyboardInterrupt meanwhile (a custom SIGINT handler's) waits too."""
    for worker in workers:
        while worker.ident is not None and worker.is_alive():
            try:
                worker.join(POLL_SECONDS)
            except KeyboardInterrupt:
                continue


# ----------------------------------------------------------------------------- user controller

#: A user controller runs a Python call and four C xdot calls a step (~10 us + the controller's
#: time, see run_user_controller): 10^7 steps are minutes, and every step is kept in memory.
MAX_USER_STEPS = 10**7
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
