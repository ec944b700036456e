"""The run settings of every simulation, in one place: :class:`Scenario`.

:meth:`pendulum.Mechanism.simulate`, :meth:`pendulum.Mechanism.simulate_batch`,
:func:`pendulum.simulate` and :func:`pendulum.simulate_batch` take a Scenario and the same
settings as keywords (which override the scenario's); the batch runner and the cluster runner
take the Scenario itself. A new setting is added here, and read where it acts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from pendulum.core._engine import Progress
from pendulum.core._repr import compact_repr, shape_text

if TYPE_CHECKING:  # dask is optional
    from distributed import Client


@dataclass(frozen=True)
class Scenario:
    """How a run is made: horizon, grid, start, reference, limits, noise, disturbances, execution.

    What is controlled (the gains ``K``, the ``plant`` and ``controller`` parameters, a ``control``
    law) is given to the simulate functions beside it; everything else is here. Every field is
    checked where the run is prepared (ValueError naming it), not when the Scenario is made.

    Parameters
    ----------
    t_final : float
        Duration [s]; a whole number of steps, at most 10^9 of them. Default 10.
    dt : float
        RK4 step [s], inside RK4's stability region for the loop integrated. Default 1e-3.
    x0 : array_like, optional
        Initial state [q, dq], (2n,) or (N, 2n) for a batch; default rest.
    reference : optional
        The desired trajectory: per-joint sinusoid rows (n, 4) or (N, n, 4) (or rows of 4n) of
        amplitude, angular frequency [rad/s], phase, offset, or a :class:`pendulum.Sinusoid`
        (every joint), all evaluated in C; or, for a one-coordinate model, any
        :class:`pendulum.core.reference.Reference` (``CallableReference``, ``SampledReference``),
        tabulated on the half-step grid. Default the paper's 0.1 cos(pi t / 2) on every joint.
    control_period : float, optional
        None evaluates the controller at every RK4 stage (continuous); a multiple of dt holds
        the torque over each period (a digital controller).
    record_every : int, optional
        Keep every k-th step (the last always). A batch keeps summaries only when None (N = 10^6
        fits in memory); a single run records every step when None.
    metric_after : float, optional
        The time from which ``max_abs_error_after`` counts [s]; default 5 s, or t_final when shorter.
    divergence_bound : float
        |q_i| or |dq_i| above it (or a non-finite state or metric) ends the run as diverged:
        :class:`pendulum.SimulationDiverged` for one run, a flag in a batch. Default 1e6.
    tau_max : array_like, optional
        Torque saturation |tau_j| <= tau_max_j [N m]: a scalar, (m,) per input or (N, m) per
        trajectory (> 0, inf: none). Default: the plant's torque-limit parameters for a model that
        has them, else none. Records and ``max_abs_torque`` hold the applied, clipped torque.
    noise_std : array_like, optional
        Gaussian measurement noise the controller sees (the plant and the metrics use the true
        state): (2,) [std of q, std of dq] of every joint, (n, 2) per joint or (N, n, 2) [rad,
        rad/s]; one draw per step (held over its RK4 stages) or per controller sample. Zero is no
        noise, bit for bit.
    seed : int
        The noise's seed, 0 .. 2^64 - 1: the noise of a trajectory is a function of (seed,
        trajectory_offset + its index, step) alone, on any number of threads or cluster chunks.
    torque : optional
        Open loop instead of a controller: the inputs applied, held over each step and recorded:
        (n_steps, m) or (n_steps + 1, m) samples on the step grid, a
        :class:`pendulum.SampledTorque` on its own grid, or a callable ``t -> tau``.
    torque_noise_std, torque_factor, delay, pulses : array_like, optional
        The benchmark's disturbances (with a state-feedback law or an open-loop torque): Gaussian
        noise [N m] on the applied torque, applied = factor x commanded, measurements ``delay``
        [s] late (round(delay / dt) steps), and Gaussian torque pulses, (P, 4) or (N, P, 4) rows
        of (t_center, sigma, amplitude, joint index). The double-pendulum benchmark's meanings:
        ``torque_factor=MotorResponse(r)`` (a first-order motor response) and
        ``pulses=HeldPulses(rows)`` (pulses held over each step), of ``pendulum.core._saturation_noise``.
    progress : callable, optional
        Called as ``progress(done, total)`` in trajectory-steps from the calling thread, at most
        four times a second and once at the end with done == total.
    threads : int, optional
        Worker threads over a batch's trajectories (default all cores); results do not depend on it.
    client : dask.distributed.Client, optional
        Run a batch on this cluster in chunks of ``chunk_size`` (default N / (4 x its worker
        threads), at least 1024), gathered in order: bitwise the local result. ``threads`` must
        then be None.
    chunk_size : int, optional
        Trajectories per cluster chunk; only with ``client``.
    trajectory_offset : int
        The global index of the first trajectory (keys the noise). Default 0.
    """

    t_final: float = 10.0
    dt: float = 1e-3
    x0: ArrayLike | None = None
    reference: Any = None
    control_period: float | None = None
    record_every: int | None = None
    metric_after: float | None = None
    divergence_bound: float = 1e6
    tau_max: ArrayLike | None = None
    noise_std: ArrayLike | None = None
    seed: int = 0
    torque: Any = None
    torque_noise_std: ArrayLike | None = None
    torque_factor: ArrayLike | None = None
    delay: ArrayLike | None = None
    pulses: ArrayLike | None = None
    progress: Progress | None = None
    threads: int | None = None
    client: Client | None = None
    chunk_size: int | None = None
    trajectory_offset: int = 0

    def with_(self, **settings: Any) -> Scenario:
        """This scenario with ``settings`` replaced.

        Parameters
        ----------
        **settings
            Fields of the Scenario and their new values.

        Returns
        -------
        Scenario
            A new scenario (this one when ``settings`` is empty).

        Raises
        ------
        TypeError
            An unknown name (the message lists the settings).

        Examples
        --------
        >>> import pendulum
        >>> pendulum.Scenario(t_final=2.0).with_(dt=5e-4).dt
        0.0005
        """
        unknown = sorted(set(settings) - _FIELDS)
        if unknown:
            raise TypeError(
                f"unexpected keyword argument{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(repr(u) for u in unknown)}: the run settings are {sorted(_FIELDS)}"
            )
        return dataclasses.replace(self, **settings) if settings else self

    def __repr__(self) -> str:
        # compact: the settings that differ from the defaults, an array by its shape
        changed = [
            f"{f.name}={_setting_text(getattr(self, f.name))}"
            for f in dataclasses.fields(self)
            if not _same(getattr(self, f.name), f.default)
        ]
        return compact_repr("Scenario", changed)

    @property
    def disturbed(self) -> bool:
        """Whether any of the benchmark's disturbances (torque noise, factor, delay, pulses) is given."""
        return any(
            v is not None for v in (self.torque_noise_std, self.torque_factor, self.delay, self.pulses)
        )


_FIELDS = frozenset(f.name for f in dataclasses.fields(Scenario))


def _same(value: Any, default: Any) -> bool:
    return value is default or (np.ndim(value) == 0 and type(value) is type(default) and value == default)


def _setting_text(value: object) -> str:
    """A setting as the repr shows it: a number or name as it is, an array by its shape."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return repr(value)
    if callable(value):
        return getattr(value, "__name__", type(value).__name__)
    if isinstance(value, (list, tuple, np.ndarray)):
        return repr(np.asarray(value).tolist()) if np.size(value) <= 4 else f"array{shape_text(value)}"
    return type(value).__name__


def positional_start(
    first: object, scenario: Scenario | None, settings: dict[str, Any]
) -> tuple[Scenario | None, dict[str, Any]]:
    """A run's first positional argument, which may be its x0 or its Scenario, beside ``scenario=``.

    ``simulate(x0, scenario=s)``, ``simulate(s)`` and ``simulate(scenario=s, x0=x0)`` all mean
    the same; an x0 or a Scenario given twice is a TypeError, as Python's own would be.
    """
    if isinstance(first, Scenario):
        if scenario is not None:
            raise TypeError("scenario given twice: positionally and as scenario=")
        return first, settings
    if first is None:
        return scenario, settings
    if "x0" in settings:
        raise TypeError("x0 given twice: positionally and as a keyword")
    return scenario, {**settings, "x0": first}


def scenario_of(scenario: Scenario | None, settings: dict[str, Any], **defaults: Any) -> Scenario:
    """``scenario`` (default: a Scenario of ``defaults``) with the keyword ``settings`` over it."""
    if scenario is not None and not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a pendulum.Scenario, got {type(scenario).__name__}")
    base = Scenario(**defaults) if scenario is None else scenario
    return base.with_(**settings)
