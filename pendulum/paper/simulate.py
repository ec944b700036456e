"""Closed-loop simulation of one trajectory: fixed-step RK4 on the generated C."""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TextIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core import _engine
from pendulum.core._checks import finite_array, positive_int
from pendulum.core._outputs import atomic_write
from pendulum.core._saturation_noise import check_effects
from pendulum.core.reference import PAPER_REFERENCE, Reference, Sinusoid, sinusoid_rows
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller
from pendulum.paper.params import PendulumParams

SampledTorque = _engine.SampledTorque  # torque samples on their own time grid (zero-order hold)

Array = NDArray[np.float64]


class SimulationDiverged(RuntimeError):
    """The state became non-finite or left the divergence bound; ``time`` says when."""

    def __init__(self, time: float, bound: float) -> None:
        super().__init__(
            f"simulation diverged at t = {time:.6g} s: "
            f"a state entry exceeded {bound:g} in magnitude, or the state or a metric became non-finite"
        )
        self.time = time


@dataclass(frozen=True)
class SimulationResult:
    """A simulated trajectory, sampled every ``record_every`` steps, with its metrics.

    The columns are named as in the model and the C driver's records: state
    ``theta``, ``dtheta``; input ``tau``; reference ``theta_d``, ``dtheta_d``, ``ddtheta_d``.
    """

    t: Array
    theta: Array
    dtheta: Array
    tau: Array
    theta_d: Array
    dtheta_d: Array
    ddtheta_d: Array
    rms_error: float  # sqrt((1/T) int e^2 dt), trapezoid rule over every step, not only the recorded
    max_abs_error_after: float  # over t >= metric_after
    max_abs_torque: float
    metric_after: float
    info: dict[str, object] = field(default_factory=dict)

    @property
    def error(self) -> Array:
        """e = theta_d - theta [rad] (section III)."""
        return self.theta_d - self.theta

    @property
    def error_rate(self) -> Array:
        """de/dt = dtheta_d - dtheta [rad/s]."""
        return self.dtheta_d - self.dtheta

    @property
    def omega(self) -> Array:
        """Alias of ``dtheta``, kept for compatibility."""
        return self.dtheta

    @property
    def omega_d(self) -> Array:
        """Alias of ``dtheta_d``, kept for compatibility."""
        return self.dtheta_d

    @property
    def alpha_d(self) -> Array:
        """Alias of ``ddtheta_d``, kept for compatibility."""
        return self.ddtheta_d

    def overshoot(self) -> float:
        """Largest excursion of e past zero, opposite to e(0), in percent of |e(0)|; 0 if e(0) = 0.

        Zero when e never crosses zero.
        """
        e = self.error
        if e[0] == 0:
            return 0.0
        past = -np.sign(e[0]) * e
        return float(max(0.0, past.max()) / abs(e[0]) * 100.0)

    def columns(self) -> dict[str, Array]:
        return {
            "t": self.t,
            "theta": self.theta,
            "dtheta": self.dtheta,
            "tau": self.tau,
            "theta_d": self.theta_d,
            "dtheta_d": self.dtheta_d,
            "ddtheta_d": self.ddtheta_d,
            "error": self.error,
            "error_rate": self.error_rate,
        }

    def to_dict(self) -> dict[str, object]:
        return {
            **{name: values.tolist() for name, values in self.columns().items()},
            "rms_error": self.rms_error,
            "max_abs_error_after": self.max_abs_error_after,
            "max_abs_torque": self.max_abs_torque,
            "metric_after": self.metric_after,
            "info": self.info,
        }

    def to_csv(self, target: str | Path | TextIO) -> None:
        """Write the columns as CSV to a path, or to an open text stream (sys.stdout, say).

        A path is replaced only once the whole file is written (:func:`pendulum.core._outputs.atomic_write`):
        a full disk leaves the old file, or none, and an OSError naming the path.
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


def simulate(
    controller: Controller | _engine.UserController | None = None,
    reference: Reference = PAPER_REFERENCE,
    *,
    plant: PendulumParams | None = None,
    x0: ArrayLike = (0.0, 0.0),
    t_final: float = 10.0,
    dt: float = 1e-3,
    control_period: float | None = None,
    record_every: int = 1,
    metric_after: float | None = None,
    divergence_bound: float = 1e6,
    progress: _engine.Progress | None = None,
    torque: ArrayLike | SampledTorque | Callable[[float], ArrayLike] | None = None,
    tau_max: float | None = None,
    noise_std: ArrayLike | None = None,
    seed: int = 0,
) -> SimulationResult:
    """Simulate the LQ computed-torque loop with fixed-step RK4 (or the plant under a given torque).

    Args:
        controller: gains and the controller's model; default ``Controller.lq(20, 20, 1)``.
            Or a user controller, a callable ``controller(t, x, x_ref, a_ref) -> tau`` of
            floats and (2,), (2,), (1,) arrays, returning a scalar torque: it is called once per
            step at t = k dt and its torque held over the step (sampled-data control with
            control_period = dt; control_period must then be None or dt). x_ref and a_ref are
            read-only; x is the controller's own copy. It runs in Python: ~10 us a step plus the
            controller's own time, against ~0.15 us a step for the C loop (60x slower with a free
            controller; an LQ law through ``backends.evaluate`` adds ~15 us), at most 10^7 steps.
            Must be None with ``torque``.
        reference: the desired trajectory; default the paper's (section IV).
        plant: the plant's parameters (default the paper's); may differ from the controller's.
        x0: initial state [theta, dtheta] (the paper does not state one; default rest).
        t_final, dt: duration and step [s]; t_final must be a whole number of steps, at most
            10^9 of them. dt must be inside RK4's stability region for the loop integrated (see
            Raises).
        control_period: None evaluates the controller at every RK4 stage (the paper's continuous
            loop); a multiple of dt holds the torque over each period, as a digital controller.
        record_every: keep every k-th step (the last step always).
        metric_after: the time from which ``max_abs_error_after`` counts [s]; default 5 s, or
            t_final when shorter.
        divergence_bound: |theta| or |dtheta| above it (or a non-finite state or metric) stops the
            run with SimulationDiverged.
        progress: called as ``progress(done, total)`` in trajectory-steps from this thread, at most
            four times a second and once at the end with done == total.
        torque: open loop, no controller: the torque applied to the plant, held over each step
            (zero-order hold) and recorded: an array of the torque at the steps t = k dt, either
            n_steps samples (k = 0 .. n_steps - 1; the last is held at t_final) or n_steps + 1
            (k = 0 .. n_steps; the last one is only recorded); a :class:`SampledTorque` on its
            own time grid, resampled by zero-order hold; or a callable ``t -> tau`` called at
            every step time. The recorded ``tau`` of a sampled-data run (control_period = dt)
            replays it exactly. The metrics are against ``reference`` as usual.
        tau_max: torque saturation |tau| <= tau_max [N m] (> 0; None or inf: no limit); ``tau``
            and ``max_abs_torque`` are the applied, clipped torque. Also limits a given ``torque``.
        noise_std: ``[std of theta, std of dtheta]`` in rad and rad/s of Gaussian measurement noise
            that the LQ controller sees (the plant and the metrics use the true state): one draw
            per step held over its RK4 stages, or one per sample with ``control_period``. Zero
            is no noise, bit for bit. Not with ``torque`` (no controller to measure).
        seed: the noise's seed, 0 .. 2^64 - 1; the run is trajectory 0 of
            :func:`pendulum.simulate_batch` with the same seed, bit for bit.
            ``pendulum.measurement_noise(steps, 0, seed)`` gives the standard normal draws.

    The metrics are over every step: ``rms_error`` is the time-integral RMS
    sqrt((1/T) int_0^T e^2 dt) by the trapezoid rule on the step grid (both ends weighted 1/2),
    ``max_abs_error_after`` the largest |e| from ``metric_after``, ``max_abs_torque`` the largest |tau|.

    Raises:
        ValueError: an invalid argument; a run larger than the engine's bounds (steps, memory);
            a dt outside RK4's stability region for the closed loop (continuous control) or for
            the open-loop plant at theta = 0 and pi (sampled-data control), with the largest dt
            allowed; a control_period at which the sampled-data loop is unstable (the discrete
            eigenvalue of the design's error dynamics,
            :func:`pendulum.core.linear_design.check_control_period`),
            with the largest stable period.
        SimulationDiverged: the state left ``divergence_bound`` or a metric overflowed.
        KeyboardInterrupt: Ctrl-C, within a fraction of a second, once the C worker has stopped.
    """
    source = None
    if torque is not None:
        if controller is not None:
            raise ValueError(
                "give either a controller or an open-loop torque, not both (controller must be None)"
            )
        if control_period is not None:
            raise ValueError("control_period is for a controller: an open-loop torque is held over each step")
        source = _engine.torque_source(torque)
    user = None
    if controller is not None and not isinstance(controller, Controller):
        if not callable(controller):
            raise ValueError(
                "controller must be a pendulum.Controller or a callable controller(t, x, x_ref, a_ref) -> tau"
            )
        user = controller
    fx = check_effects(tau_max, noise_std, seed, dof=1, inputs=1)
    if user is not None and not fx.none:
        raise ValueError(
            "tau_max and noise_std act on the C engine's LQ controller: a Python controller "
            "applies its own limits and measurements"
        )
    if source is not None and fx.noise_std is not None:
        raise ValueError("noise_std is measurement noise seen by a controller: an open-loop torque has none")
    # with torque= or a user controller the driver still reads (and ignores) gains and a model
    controller = Controller.lq(*DEFAULT_WEIGHTS) if not isinstance(controller, Controller) else controller
    plant = PendulumParams() if plant is None else plant
    if not isinstance(plant, PendulumParams):
        raise ValueError("plant must be a PendulumParams")
    start = finite_array("x0", x0)
    if start.shape != (2,):
        raise ValueError(f"x0 must be [theta, dtheta], got shape {start.shape}")
    bound = _engine.divergence_bound(divergence_bound)
    report = _engine.progress_callback(progress)
    stride = positive_int("record_every", record_every)  # simulate always keeps its trajectory
    grid = _engine.time_grid(t_final, dt, control_period, stride, metric_after)
    if user is not None and grid.hold_steps not in (0, 1):
        raise ValueError("a user controller is sampled at every step: control_period must be None or dt")
    if not isinstance(reference, (Sinusoid, Reference)):
        raise ValueError("reference must be a Sinusoid, CallableReference or SampledReference")
    sinusoids = sinusoid_rows(reference)
    spec = _engine.RunSpec(
        x0=start[np.newaxis],
        p_plant=plant.as_array()[np.newaxis],
        p_ctrl=controller.params.as_array()[np.newaxis],
        K=controller.gains[np.newaxis],
        sinusoids=sinusoids,
        reference=reference if sinusoids is None else None,
        count=1,
        torque=source,
        effects=fx,
    )
    # one trajectory: an unstable step is refused (ValueError), never flagged
    if user is not None:
        run = _engine.run_user_controller(user, spec, grid, bound, report)
    else:
        run = _engine.execute(spec, grid, bound, threads=1, progress=report)
    summary = run.summaries[0]
    if summary[5]:
        raise SimulationDiverged(float(summary[6]), bound)
    assert run.records is not None  # record_every >= 1
    t, rec = run.t, run.records[0]
    lq = source is None and user is None
    return SimulationResult(
        t=t,
        theta=rec[:, 0],
        dtheta=rec[:, 1],
        tau=rec[:, 2],
        theta_d=rec[:, 3],
        dtheta_d=rec[:, 4],
        ddtheta_d=rec[:, 5],
        rms_error=float(summary[2]),
        max_abs_error_after=float(summary[3]),
        max_abs_torque=float(summary[4]),
        metric_after=grid.metric_from_step * grid.dt,
        info={
            "K": list(controller.K) if lq else None,
            "controller_params": controller.params.as_dict() if lq else None,
            "plant_params": plant.as_dict(),
            "x0": start.tolist(),
            "dt": grid.dt,
            "t_final": grid.t_final,
            "control_period": None if grid.hold_steps == 0 else grid.hold_steps * grid.dt,
            "control": "open-loop torque" if source is not None else "user" if user is not None else "lq",
            "tau_max": None if fx.tau_max is None else float(fx.tau_max[0, 0]),
            "noise_std": None if fx.noise_std is None else fx.noise_std[0].tolist(),
            "seed": fx.seed if fx.noise_std is not None else None,
        },
    )
