"""Torque saturation and measurement noise: the inputs checked and shaped as the C driver's rows.

The driver (``pendulum/_csrc/simulate.h``) clips each torque to |u_i| <= tau_max_i and lets the
controller measure x + n, n ~ N(0, std^2) per state entry, while the plant integrates the true x.
The noise is counter-based, a function of (seed, global trajectory index, step) alone, so a
trajectory's noise is the same on any number of threads and in any slice of a batch run with its
``trajectory_offset``. :func:`measurement_noise` gives the draws the controller saw.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._checks import _holds_a_bool, check_rule, distinct, finite_array, one_row, shown
from pendulum.core.backends import metadata, native

Array = NDArray[np.float64]
SEED_MAX = 2**64 - 1  # the driver's seed is an unsigned 64-bit word
OFFSET_MAX = 2**63 - 1  # the global trajectory index is a signed 64-bit word
#: measurement_noise draws in a Python loop (~1 us a step): 10^7 steps are ~10 s and 160 MB for
#: the pendulum, as many as a Python controller may run (_engine.MAX_USER_STEPS)
MAX_NOISE_STEPS = 10**7


@dataclass(frozen=True)
class Effects:
    """Validated saturation and noise of a run: driver rows (N or 1, width), or None for none."""

    tau_max: Array | None = None  # (R, NU) limits > 0, inf where none
    noise_std: Array | None = None  # (R, 2 NQ) std of each state entry, state order
    seed: int = 0
    # the benchmark's disturbances (sim_disturbances of simulate.h); None: off
    torque_noise_std: Array | None = None  # (R, NU) std of the noise on the applied torque
    torque_factor: Array | None = None  # (R, NU) applied = factor x commanded
    delay_steps: NDArray[np.int64] | None = None  # (R, 1) measurement delay in steps
    pulses: Array | None = None  # (R, 4 P) pulses (t_center, width, amplitude, joint index)
    first_order: bool = False  # torque_factor is a MotorResponse: the first-order response
    pulses_held: bool = False  # pulses are HeldPulses: evaluated at each step's start
    #: run the trajectories RK4's check at rest would refuse (Mechanism._benchmark_plants only)
    rk4_unchecked: bool = False

    @property
    def none(self) -> bool:
        return self.tau_max is None and self.noise_std is None and not self.disturbed

    @property
    def disturbed(self) -> bool:
        """Whether any of the benchmark's disturbances is on."""
        return any(
            a is not None for a in (self.torque_noise_std, self.torque_factor, self.delay_steps, self.pulses)
        )

    def per_trajectory(self) -> dict[str, NDArray[np.generic]]:
        """Every row array of these effects, by name (for the batch size N)."""
        names = ("tau_max", "noise_std", "torque_noise_std", "torque_factor", "delay_steps", "pulses")
        return {name: getattr(self, name) for name in names if getattr(self, name) is not None}

    def rows(self, piece: slice) -> Effects:
        """The effects of trajectories ``piece`` (a broadcast row stays one row)."""

        def cut(array: Any) -> Any:
            return array if array is None or len(array) == 1 else array[piece]

        return replace(
            self,
            tau_max=cut(self.tau_max),
            noise_std=cut(self.noise_std),
            torque_noise_std=cut(self.torque_noise_std),
            torque_factor=cut(self.torque_factor),
            delay_steps=cut(self.delay_steps),
            pulses=cut(self.pulses),
        )

    def one_rows(self) -> Effects:
        """The same effects with rows that are one row broadcast (stride 0) as that row."""

        def first(array: Any) -> Any:
            return None if array is None else one_row(array)

        return replace(
            self,
            tau_max=first(self.tau_max),
            noise_std=first(self.noise_std),
            torque_noise_std=first(self.torque_noise_std),
            torque_factor=first(self.torque_factor),
            delay_steps=first(self.delay_steps),
            pulses=first(self.pulses),
        )


NO_EFFECTS = Effects()  # no saturation, no noise: the plain loop


@dataclass(frozen=True)
class MotorResponse:
    """``torque_factor=MotorResponse(r)``: the double-pendulum benchmark's motor response.

    The makers' simulator (``Simulator.get_real_applied_u`` of dfki-ric-underactuated-lab/
    double_pendulum) applies u_k = u_(k-1) + r (c_k - u_(k-1)) + noise, clipped, with c_k the
    commanded torque and u_(k-1) the previous step's applied torque (0 before the first): a
    first-order response, not the plain scale r c_k a bare ``torque_factor`` is. r as
    ``torque_factor`` (> 0, a scalar, per input or per trajectory); r = 1 is off.
    """

    factor: ArrayLike


@dataclass(frozen=True)
class HeldPulses:
    """``pulses=HeldPulses(rows)``: torque pulses evaluated at each step's start and held over it.

    The benchmark's simulator samples its Gaussian perturbations at t_k = k dt and adds them to the
    torque of step k; bare ``pulses`` are evaluated at every RK4 stage time. ``rows`` as ``pulses``.
    """

    rows: ArrayLike


def _limits_array(value: object) -> Array:
    """``tau_max`` as a float array: finite entries, or +inf (no limit) in a float input. A
    broadcast stays one (its stored values are checked, once each)."""
    name = "tau_max"
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a real number or an array of them, got {shown(value)}")
    try:
        raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        raw = None
    if (
        raw is not None
        and raw.dtype.kind == "f"
        and bool(np.isposinf(distinct(raw)).any())
        and (isinstance(value, np.ndarray) or not _holds_a_bool(value))  # type: ignore[arg-type]
    ):
        held = distinct(raw)
        unlimited = np.isposinf(held)
        # the other entries checked as usual
        checked = finite_array(name, np.where(unlimited, 1.0, held))
        check_rule(name, checked, "positive")
        return np.broadcast_to(np.where(unlimited, np.inf, checked), raw.shape)
    array = finite_array(name, value)  # type: ignore[arg-type]
    check_rule(name, array, "positive")
    return array


def torque_limits(value: object, inputs: int) -> Array | None:
    """``tau_max`` as (R, NU) rows, or None for no limit.

    A scalar limits every input of every trajectory; with one input (the pendulum) an (N,) array
    gives a limit per trajectory; with NU inputs an (NU,) array a limit per input and (N, NU) one
    per trajectory and input. Each limit is > 0; +inf (or None) is no limit.
    """
    if value is None:
        return None
    limits = _limits_array(value)
    if limits.ndim == 0:
        rows = np.full((1, inputs), float(limits))
    elif inputs == 1 and limits.ndim == 1:
        rows = limits.reshape(-1, 1)
    elif limits.ndim == 1 and limits.shape[0] == inputs:
        rows = limits.reshape(1, inputs)
    elif limits.ndim == 2 and limits.shape[1] == inputs:
        rows = limits
    else:
        want = "a scalar or (N,)" if inputs == 1 else f"a scalar, ({inputs},) or (N, {inputs})"
        raise ValueError(f"tau_max must be {want}: a limit per input, got shape {limits.shape}")
    if rows.shape[0] == 0:
        raise ValueError("tau_max must have at least one row, got an empty array")
    if bool(np.isposinf(distinct(rows)).all()):
        return None  # no limit anywhere: the plain loop
    return rows  # made C-contiguous for the driver once the run is sized


def noise_rows(value: ArrayLike | None, dof: int) -> Array | None:
    """``noise_std`` as (R, 2 NQ) rows in state order (every q_i, then every dq_i), or None.

    (2,) is [std of q, std of dq/dt] of every joint (the pendulum's [theta, dtheta]); an arm also
    takes (n, 2), a row per joint, and (N, n, 2) per trajectory; the pendulum takes (N, 2). Each
    std is finite and >= 0 [rad, rad/s]. All zero is no noise: the plain loop, bit for bit.
    """
    if value is None:
        return None
    std = finite_array("noise_std", value)
    check_rule("noise_std", std, "nonnegative")
    if std.shape == (2,):
        per_joint = np.broadcast_to(std, (1, dof, 2))
    elif dof > 1 and std.shape == (dof, 2):
        per_joint = std[np.newaxis]
    elif std.ndim == 2 and dof == 1 and std.shape[1] == 2:
        per_joint = std[:, np.newaxis, :]
    elif std.ndim == 3 and std.shape[1:] == (dof, 2):
        per_joint = std
    else:
        want = "(2,) or (N, 2)" if dof == 1 else f"(2,), ({dof}, 2) or (N, {dof}, 2)"
        raise ValueError(
            f"noise_std must be {want}: [std of q, std of dq/dt] per joint, got shape {std.shape}"
        )
    if per_joint.shape[0] == 0:
        raise ValueError("noise_std must have at least one row, got an empty array")
    if not bool(np.any(distinct(per_joint))):
        return None
    # state order: q_1 .. q_n, then dq_1 .. dq_n; of a broadcast row only that row (N is checked
    # from the shape before anything is copied per trajectory)
    held = one_row(per_joint)
    rows = np.concatenate([held[..., 0], held[..., 1]], axis=1)
    return rows if held is per_joint else np.broadcast_to(rows, (len(per_joint), rows.shape[1]))


def seed_value(value: object) -> int:
    """The noise seed: an integer in 0 .. 2^64 - 1."""
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"seed must be an integer in 0 .. 2^64 - 1, got {shown(value)}")
    seed = int(value)
    if not 0 <= seed <= SEED_MAX:
        raise ValueError(f"seed must be in 0 .. 2^64 - 1, got {shown(seed)}")
    return seed


def check_offset(value: object, count: int) -> int:
    """The global index of a run's first trajectory: an integer >= 0, offset + N within int64."""
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"trajectory_offset must be an integer >= 0, got {shown(value)}")
    offset = int(value)
    if offset < 0:
        raise ValueError(f"trajectory_offset must be >= 0, got {shown(offset)}")
    if offset > OFFSET_MAX - count:
        raise ValueError(f"trajectory_offset + N must be <= 2^63 - 1, got {shown(offset)} + {count}")
    return offset


def check_effects(
    tau_max: object, noise_std: ArrayLike | None, seed: object, dof: int, inputs: int
) -> Effects:
    """Check ``tau_max``, ``noise_std`` and ``seed`` of a simulate function (see the functions above)."""
    return Effects(torque_limits(tau_max, inputs), noise_rows(noise_std, dof), seed_value(seed))


def measurement_noise(
    steps: ArrayLike,
    trajectory: int = 0,
    seed: int = 0,
    model: str = DEFAULT_MODEL,
) -> Array:
    """The standard normal draws z of the measurement noise at step indices ``steps``.

    The controller of global trajectory ``trajectory`` measures x_i + std_i z_i at step k (held
    over the step's RK4 stages; with ``control_period`` drawn at each sample's step): these are
    the same draws the C driver makes, from the same C function.

    Parameters
    ----------
    steps : array_like of int (S,)
        The step indices, >= 0; at most 10^7 per call (``MAX_NOISE_STEPS``), checked from the shape
        first.
    trajectory : int, optional
        The global index of the trajectory in its batch (with a chunked batch, counted over all chunks).
    seed : int, optional
        The run's ``seed``.
    model : str, optional
        The model, which sets the width 2 NQ.

    Returns
    -------
    ndarray (S, 2 NQ)
        z, one row per step.

    Raises
    ------
    ValueError
        ``steps`` not a 1-D array of integers, negative, or too many; an invalid trajectory index
        or seed.
    KeyError
        An unknown model.
    """
    index = np.asarray(steps)
    if index.dtype.kind not in "iu" or index.ndim != 1:
        raise ValueError(f"steps must be a 1-D array of integer step indices, got {shown(steps)}")
    width = 2 * int(metadata(model).DOF)
    # sized from the shape before anything is read or allocated (a broadcast may be of any length)
    if index.size > MAX_NOISE_STEPS:
        raise ValueError(
            f"steps must be at most {MAX_NOISE_STEPS:.0e} step indices per call (each drawn in a Python "
            f"loop, ~1 us, into {width} columns of 8 bytes), got {index.size}: ask for fewer steps per call"
        )
    held = distinct(index)
    if held.size and (int(held.min()) < 0 or int(held.max()) > OFFSET_MAX):
        raise ValueError("steps must be >= 0")
    global_index = check_offset(trajectory, 1)
    key = seed_value(seed)
    ffi, lib = native(model)
    out = np.empty((index.size, width))
    row = ffi.new("double[]", width)
    for i, k in enumerate(index.tolist()):
        lib.sim_noise(key, global_index, k, row)
        out[i] = np.frombuffer(ffi.buffer(row), dtype=np.float64)
    return out


def _input_rows(name: str, value: ArrayLike, inputs: int, rule: str) -> Array:
    """A scalar for every input, (NU,) per input or (N, NU) per trajectory (with one input also (N,))."""
    array = finite_array(name, value)
    check_rule(name, array, rule)
    if array.ndim == 0:
        return np.full((1, inputs), float(array))
    if inputs == 1 and array.ndim == 1:
        return array.reshape(-1, 1)
    if array.ndim == 1 and array.shape[0] == inputs:
        return array.reshape(1, inputs)
    if array.ndim == 2 and array.shape[1] == inputs and len(array):
        return array
    raise ValueError(
        f"{name} must be a scalar, ({inputs},) or (N, {inputs}): a value per input, got {array.shape}"
    )


def check_disturbances(
    effects: Effects,
    dt: float,
    dof: int,
    inputs: int,
    torque_noise_std: ArrayLike | None = None,
    torque_factor: ArrayLike | None = None,
    delay: ArrayLike | None = None,
    pulses: ArrayLike | None = None,
) -> Effects:
    """``effects`` with the benchmark's disturbances, checked (each None, zero std, factor 1, zero
    delay or no pulses: off, the run bitwise the one without it).

    torque_noise_std [N m] >= 0 and torque_factor > 0 as :func:`_input_rows`; delay [s] >= 0, a
    scalar or (N,), in steps round(delay / dt) (at most 10^6); pulses (P, 4) shared or (N, P, 4)
    per trajectory, rows (t_center [s], width sigma [s] > 0, amplitude [N m], joint 0 .. NQ-1).
    """
    first_order = isinstance(torque_factor, MotorResponse)
    if isinstance(torque_factor, MotorResponse):
        torque_factor = torque_factor.factor
    pulses_held = isinstance(pulses, HeldPulses)
    if isinstance(pulses, HeldPulses):
        pulses = pulses.rows
    noise = (
        None
        if torque_noise_std is None
        else _input_rows("torque_noise_std", torque_noise_std, inputs, "nonnegative")
    )
    if noise is not None and not np.any(noise):
        noise = None
    factor = (
        None if torque_factor is None else _input_rows("torque_factor", torque_factor, inputs, "positive")
    )
    if factor is not None and bool(np.all(factor == 1.0)):
        factor = None
    steps = None
    if delay is not None:
        seconds = finite_array("delay", delay)
        check_rule("delay", seconds, "nonnegative")
        if seconds.ndim > 1 or seconds.size == 0:
            raise ValueError(f"delay must be a scalar or (N,) delays [s], got shape {seconds.shape}")
        counted = np.rint(seconds.reshape(-1) / dt)
        if not bool(np.all(counted <= 10**6)):
            raise ValueError(f"delay / dt must be <= 10^6 steps, got {float(counted.max()):.3g}")
        steps = counted.astype(np.int64).reshape(-1, 1)
        if not np.any(steps):
            steps = None
    rows = None
    if pulses is not None:
        table = finite_array("pulses", pulses)
        if table.ndim == 2:
            table = table[np.newaxis]
        if table.ndim != 3 or table.shape[2] != 4 or len(table) == 0:
            raise ValueError(
                "pulses must be (P, 4) or (N, P, 4) rows (t_center, width, amplitude, joint), "
                f"got {table.shape}"
            )
        if table.shape[1]:
            if not bool(np.all(table[..., 1] > 0)):
                raise ValueError("pulses: every width sigma must be > 0")
            joints = table[..., 3]
            if not bool(np.all((joints == np.round(joints)) & (joints >= 0) & (joints < dof))):
                raise ValueError(f"pulses: every joint must be an index 0 .. {dof - 1}")
            rows = np.ascontiguousarray(table.reshape(len(table), -1))
    return replace(
        effects,
        torque_noise_std=noise,
        torque_factor=factor,
        delay_steps=steps,
        pulses=rows,
        first_order=first_order and factor is not None,
        pulses_held=pulses_held and rows is not None,
    )
