"""Desired trajectories theta_d(t) with their first two derivatives (section IV).

A :class:`Sinusoid` is evaluated in C by the generated ``reference_sinusoid``, exactly; any
other reference is sampled in Python on the half-step grid the RK4 stages need.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._checks import finite_array, finite_scalar, strictly_increasing
from pendulum.core.backends import evaluate, get_backend

Array = NDArray[np.float64]


@runtime_checkable
class Reference(Protocol):
    """What a run's ``reference=`` takes: an object whose ``sample(t)`` gives the desired motion."""

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """The reference at the times ``t``.

        Parameters
        ----------
        t : ndarray
            The times [s].

        Returns
        -------
        q_d, dq_d, ddq_d : ndarray
            The desired coordinate [rad], its rate [rad/s] and acceleration [rad/s^2], of the shape of ``t``.
        """
        ...


@dataclass(frozen=True)
class Sinusoid:
    """The reference ``offset + amplitude cos(angular_frequency t + phase)`` [rad].

    Parameters
    ----------
    amplitude : float
        [rad].
    angular_frequency : float
        [rad/s].
    phase : float, optional
        [rad], default 0.
    offset : float, optional
        [rad], default 0.

    Raises
    ------
    ValueError
        A value that is not a finite real number.

    Examples
    --------
    >>> import pendulum
    >>> pendulum.PAPER_REFERENCE == pendulum.Sinusoid(amplitude=0.1, angular_frequency=3.141592653589793 / 2)
    True
    """

    amplitude: float
    angular_frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "angular_frequency", "phase", "offset"):
            object.__setattr__(self, name, finite_scalar(name, getattr(self, name)))

    def as_array(self) -> Array:
        """The ``ref`` vector of the generated ``reference_sinusoid``."""
        return np.array([self.amplitude, self.angular_frequency, self.phase, self.offset])

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """(q_d, dq_d, ddq_d) at the times ``t``, by the generated ``reference_sinusoid`` in C.

        Parameters
        ----------
        t : array_like
            The times [s].

        Returns
        -------
        q_d, dq_d, ddq_d : ndarray
            Of the shape of ``t`` [rad, rad/s, rad/s^2].
        """
        times = finite_array("t", t)
        # the default (one-coordinate) model's generated sinusoid: every derived model prints the
        # same one per joint, and a Sinusoid is one joint's
        x_ref, a_ref = evaluate(
            get_backend("c", DEFAULT_MODEL), "reference_sinusoid", times[..., np.newaxis], self.as_array()
        )
        return x_ref[..., 0], x_ref[..., 1], a_ref[..., 0]


#: The paper's reference (section IV): theta_d = cos(pi t / 2) / 10.
PAPER_REFERENCE = Sinusoid(amplitude=0.1, angular_frequency=math.pi / 2)


@dataclass(frozen=True)
class CallableReference:
    """A user function ``t -> (q_d, dq_d, ddq_d)``, called once per sample time.

    Parameters
    ----------
    function : callable
        ``function(t: float) -> (q_d, dq_d, ddq_d)``, three finite numbers [rad, rad/s, rad/s^2].

    Raises
    ------
    ValueError
        When sampled: the function raised TypeError or ValueError, or returned other than three
        finite numbers (the message gives the time).
    """

    function: Callable[[float], tuple[float, float, float]]

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """The function at each of the times ``t``.

        Parameters
        ----------
        t : ndarray
            The times [s].

        Returns
        -------
        q_d, dq_d, ddq_d : ndarray (t.size,)
        """
        rows = np.empty((t.size, 3))
        for i, ti in enumerate(t.ravel()):
            try:
                value = np.asarray(self.function(float(ti)), dtype=np.float64)
            except (TypeError, ValueError) as error:
                raise ValueError(f"reference at t = {ti:g}: {error}") from None
            if value.shape != (3,):
                raise ValueError(f"reference at t = {ti:g} must return 3 numbers, got shape {value.shape}")
            rows[i] = value
        if not np.all(np.isfinite(rows)):
            bad = t.ravel()[~np.all(np.isfinite(rows), axis=1)][0]
            raise ValueError(f"reference at t = {bad:g} is not finite")
        return rows[:, 0], rows[:, 1], rows[:, 2]


@dataclass(frozen=True)
class SampledReference:
    """A reference given as samples; linearly interpolated, held constant outside the samples.

    The samples are checked when the reference is made.

    Parameters
    ----------
    t : array_like (T,)
        The sample times [s]: 1-D, at least 2, strictly increasing.
    theta : array_like (T,)
        The desired coordinate [rad] at each sample time.
    dtheta, ddtheta : array_like (T,), optional
        Its rate [rad/s] and acceleration [rad/s^2]; without them, the finite differences of the
        samples.

    Raises
    ------
    ValueError
        A column that is not finite or not of the shape of ``t``; ``t`` not 1-D, shorter than 2
        or not strictly increasing.
    """

    t: ArrayLike
    theta: ArrayLike
    dtheta: ArrayLike | None = None
    ddtheta: ArrayLike | None = None
    _columns: tuple[Array, Array, Array, Array] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = finite_array("SampledReference: t", self.t)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"SampledReference: t must be 1-D with at least 2 samples, got shape {t.shape}")
        if not strictly_increasing(t):
            raise ValueError("SampledReference: t must be strictly increasing")
        t = t.copy()  # kept: not a view of the caller's
        columns = [t]
        for name in ("theta", "dtheta", "ddtheta"):
            value = getattr(self, name)
            # a missing derivative is the finite difference of the column before it
            column = (
                np.gradient(columns[-1], t)
                if value is None
                else finite_array(f"SampledReference: {name}", value)
            )
            if column.shape != t.shape:
                raise ValueError(
                    f"SampledReference: {name} must have the shape of t {t.shape}, got {column.shape}"
                )
            columns.append(column.copy())
        object.__setattr__(self, "_columns", tuple(columns))

    def sample(self, t: Array) -> tuple[Array, Array, Array]:
        """The samples interpolated linearly at the times ``t``.

        Parameters
        ----------
        t : ndarray
            The times [s].

        Returns
        -------
        q_d, dq_d, ddq_d : ndarray
            Of the shape of ``t``.
        """
        ts, theta, dtheta, ddtheta = self._columns
        return np.interp(t, ts, theta), np.interp(t, ts, dtheta), np.interp(t, ts, ddtheta)


TABLE_CHUNK = 1 << 16  # rows sampled at a time: the table's peak memory is the table itself


def half_step_table(reference: Reference, dt: float, n_steps: int) -> Array:
    """The reference at t = j dt / 2, j = 0 .. 2 n_steps: the rows the C driver reads.

    Sampled a chunk of times at a time (each sample depends on its own time only), so that a long
    table costs its own size, not seven arrays of its length. Size it first (_engine.check_size).
    """
    rows = 2 * n_steps + 1
    table = np.empty((rows, 3))
    for start in range(0, rows, TABLE_CHUNK):
        stop = min(start + TABLE_CHUNK, rows)
        t = 0.5 * dt * np.arange(start, stop, dtype=np.float64)
        for column, values in enumerate(reference.sample(t)):
            table[start:stop, column] = values
    return table


def sinusoid_rows(reference: object) -> Array | None:
    """What the C driver evaluates itself: sinusoid rows (1, 4) or (N, 4); None for a Reference.

    A Sinusoid, or rows (4,) / (N, 4) of sinusoid parameters, is evaluated in C exactly; any other
    Reference is tabulated on the half-step grid (half_step_table) once the run is sized.
    """
    if isinstance(reference, Sinusoid):
        return reference.as_array()[np.newaxis]
    if isinstance(reference, Reference):
        return None
    if isinstance(reference, (str, bytes)) or np.ndim(reference) == 0:  # type: ignore[arg-type]
        raise ValueError("reference must be a Sinusoid, CallableReference, SampledReference or sinusoid rows")
    rows = finite_array("reference", reference, 4)  # type: ignore[arg-type]
    return rows[np.newaxis] if rows.ndim == 1 else rows
