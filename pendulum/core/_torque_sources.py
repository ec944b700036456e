"""Open-loop torque: samples on the step grid, a SampledTorque on its own grid, or a callable
t -> tau, validated and tabulated on the step grid (one row per step k = 0 .. n_steps)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, strictly_increasing
from pendulum.core._limits import MAX_USER_STEPS
from pendulum.core._time_grid import TimeGrid

Array = NDArray[np.float64]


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
    """Torque samples on their own time grid, applied by zero-order hold (an open-loop ``torque=``).

    At step time t_k = k dt the torque is ``tau[i]`` of the last sample with t[i] <= t_k (to
    1e-9 dt, so that samples on the step grid land on their step), held over the step; the last
    sample is held to t_final.

    Parameters
    ----------
    t : array_like (S,)
        The sample times [s], strictly increasing, ``t[0] <= 0``.
    tau : array_like (S,) or (S, m)
        The torques [N m]: (S,) for the pendulum, (S, m) for an arm.

    Raises
    ------
    ValueError
        Samples that are not finite, times not 1-D or not strictly increasing, ``tau`` without a
        row per time.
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
