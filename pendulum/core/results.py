"""What a run returns, the same for every model: one :class:`Trajectory`, and its errors.

:class:`Trajectory` names the columns of a recorded run after the generalised coordinates q of
any model (q, dq, tau, q_d, dq_d, ddq_d); the paper's pendulum subclasses it
(:class:`pendulum.SimulationResult`) only to add its own names (theta, dtheta, ...) as aliases.
The batch's summaries are :class:`pendulum.core.batch.BatchResult`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TextIO

import numpy as np
from numpy.typing import NDArray

from pendulum.core._outputs import atomic_write

Array = NDArray[np.float64]


class SimulationDiverged(RuntimeError):
    """The state became non-finite or left the divergence bound; ``time`` says when.

    Parameters
    ----------
    time : float
        When the run diverged [s] (kept as the attribute ``time``).
    bound : float
        The divergence bound the state left.
    """

    def __init__(self, time: float, bound: float) -> None:
        super().__init__(
            f"simulation diverged at t = {time:.6g} s: "
            f"a state entry exceeded {bound:g} in magnitude, or the state or a metric became non-finite"
        )
        self.time = time


#: The record's signals in column order: name, and whether it is per coordinate (else per input).
_SIGNALS = (("q", True), ("dq", True), ("tau", False), ("q_d", True), ("dq_d", True), ("ddq_d", True))


@dataclass(frozen=True, repr=False)
class Trajectory:
    """One simulated run of a mechanism, sampled every ``record_every`` steps, with its metrics.

    Attributes
    ----------
    t : ndarray (S,)
        The recorded times [s].
    q, dq : ndarray (S, n)
        The coordinates and their rates [rad, rad/s] (``qd`` is an alias of ``dq``).
    tau : ndarray (S, m)
        The applied (saturated) inputs [N m], held over each step.
    q_d, dq_d, ddq_d : ndarray (S, n)
        The reference and its two derivatives (``qd_d``, ``qdd_d`` are aliases).
    rms_error : float
        sqrt((1/T) int |e|^2 dt), e = q_d - q over all joints, trapezoid rule over every step.
    max_abs_error_after : float
        The largest |e_i| from ``metric_after`` on.
    max_abs_torque : float
        The largest |tau_j|.
    metric_after : float
        The time from which ``max_abs_error_after`` counts [s].
    model : str
        The mechanism's name.
    info : dict
        The run's settings (gains, parameters, x0, dt, ...), JSON-ready.
    """

    t: Array
    q: Array
    dq: Array
    tau: Array
    q_d: Array
    dq_d: Array
    ddq_d: Array
    rms_error: float
    max_abs_error_after: float
    max_abs_torque: float
    metric_after: float = math.nan
    model: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def qd(self) -> Array:
        """Alias of ``dq``."""
        return self.dq

    @property
    def qd_d(self) -> Array:
        """Alias of ``dq_d``."""
        return self.dq_d

    @property
    def qdd_d(self) -> Array:
        """Alias of ``ddq_d``."""
        return self.ddq_d

    @property
    def x(self) -> Array:
        """The state [q, dq] at each sample, (S, 2n): what a state-feedback law reads."""
        return np.hstack((self.q, self.dq))

    @property
    def error(self) -> Array:
        """e = q_d - q [rad]."""
        return self.q_d - self.q

    @property
    def error_rate(self) -> Array:
        """de/dt = dq_d - dq [rad/s]."""
        return self.dq_d - self.dq

    @property
    def metrics(self) -> dict[str, float]:
        """The run's metrics by name: rms_error, max_abs_error_after, max_abs_torque."""
        return {
            "rms_error": self.rms_error,
            "max_abs_error_after": self.max_abs_error_after,
            "max_abs_torque": self.max_abs_torque,
        }

    @property
    def diverged(self) -> bool:
        """Always False: a diverging run raises :class:`SimulationDiverged` instead."""
        return False

    def __repr__(self) -> str:
        # compact: the arrays are summarised, never printed
        span = f"{self.t[0]:g}..{self.t[-1]:g} s" if self.t.size else "empty"
        return (
            f"{type(self).__name__}(model={self.model!r}, samples={self.t.size}, t={span}, "
            f"rms_error={self.rms_error:.3g}, max_abs_torque={self.max_abs_torque:.3g}, "
            f"diverged={self.diverged})"
        )

    @classmethod
    def from_record(
        cls,
        t: Array,
        record: Array,
        n: int,
        metrics: Any,
        inputs: int | None = None,
        **extra: Any,
    ) -> Trajectory:
        """A Trajectory from the C driver's record columns x, u, x_ref, a_ref and the run's metrics.

        Parameters
        ----------
        t : ndarray (S,)
            The recorded times [s].
        record : ndarray (S, columns)
            The records: x (2n), u (``inputs``), x_ref (2n), a_ref (n).
        n : int
            The number of coordinates.
        metrics : sequence of 3 floats
            (rms error, max |e| after ``metric_after``, max |tau|).
        inputs : int, optional
            The number of inputs m; default n.
        **extra
            The other fields: ``metric_after``, ``model``, ``info``.

        Returns
        -------
        Trajectory
        """
        rms, after, torque = (float(v) for v in metrics)
        nu = n if inputs is None else inputs
        edges = np.cumsum((0, *(n if per_q else nu for _, per_q in _SIGNALS)))
        q, dq, tau, q_d, dq_d, ddq_d = (record[:, edges[i] : edges[i + 1]] for i in range(len(_SIGNALS)))
        return cls(t, q, dq, tau, q_d, dq_d, ddq_d, rms, after, torque, **extra)

    def columns(self) -> dict[str, Array]:
        """The recorded signals as 1-D columns.

        Returns
        -------
        dict of str to ndarray (S,)
            ``t``, then per joint ``q_1``, ``q_2``, ... (``dq_j``, the inputs ``tau_j``, the reference
            ``q_d_j``, ``dq_d_j``, ``ddq_d_j``), and the error ``e_j`` and its rate ``de_j``.
        """
        out: dict[str, Array] = {"t": self.t}
        signals = [(name, getattr(self, name)) for name, _ in _SIGNALS]
        for name, values in [*signals, ("e", self.error), ("de", self.error_rate)]:
            values = values.reshape(values.shape[0], -1)
            for j in range(values.shape[1]):
                out[f"{name}_{j + 1}"] = values[:, j]
        return out

    def to_dict(self) -> dict[str, object]:
        """The columns (as lists), the metrics, ``metric_after``, ``model`` and ``info``, JSON-ready.

        Returns
        -------
        dict
        """
        return {
            **{name: values.tolist() for name, values in self.columns().items()},
            **self.metrics,
            "metric_after": self.metric_after,
            "model": self.model,
            "info": self.info,
        }

    def to_csv(self, target: str | Path | TextIO) -> None:
        """Write :meth:`columns` as CSV (a header row, then one row per sample).

        A path is replaced only once the whole file is written: a full disk leaves the old file, or
        none, and an OSError naming the path.

        Parameters
        ----------
        target : str, Path or text stream
            A file path, or an open text stream (``sys.stdout``, say).

        Raises
        ------
        OSError
            The file cannot be written.
        """
        if not isinstance(target, (str, Path)):
            self._write_csv(target)
            return
        with atomic_write(target, "w", newline="") as handle:
            self._write_csv(handle)

    def _write_csv(self, handle: IO[str]) -> None:
        columns = self.columns()
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(zip(*(c.tolist() for c in columns.values())))
