"""The double-pendulum rig's benchmark, as its users define it, on the batch engine.

The nominal run (:func:`nominal_run`): model C.1/1.1, from hanging down, 10 s at dt = 2 ms with
RK4, the controller's torque held over each step, the torque limits of the rig (acrobot (0, 6),
pendubot (6, 0) N m); its performance criteria and RealAI score are those of
:mod:`pendulum.studies.benchmark_scores`.

The robustness runs (:func:`robustness`): the six sets of :func:`benchmark_scores.robustness_runs`,
one :meth:`pendulum.Mechanism.simulate_batch` per set, the controller unchanged (it keeps its
nominal model), each run's success the final state within (0.35, 0.35, 1.0, 1.0) of the goal; a
diverged run is a failure. The disturbances mean what the makers' simulator does
(``Simulator`` of dfki-ric-underactuated-lab/double_pendulum, src/python/double_pendulum/
simulation/simulation.py at d9084c654a30 and analysis/benchmark.py at 03b4df758bd1):

- velocity noise: Gaussian on both measured velocities, a fresh draw per step;
- torque noise: Gaussian on the applied torque of the driven joint, before the clip;
- torque step response: the first-order response u_k = u_(k-1) + r (c_k - u_(k-1)) of the
  previous applied torque (:class:`~pendulum.core._saturation_noise.MotorResponse`), not a scale;
- time delay: positions and velocities int(delay / dt) steps old (their truncation, x_0 before
  the start);
- perturbations: the Gaussian pulses sampled at each step's start and held over it
  (:class:`~pendulum.core._saturation_noise.HeldPulses`), on either joint, not clipped;
- model: the plants of the model set as the makers integrate them: negative friction included,
  and the stiff friction at rest of cf2 near 0.2 (beyond RK4's region at 2 ms; the velocity
  chatters near zero) not refused (``Mechanism._benchmark_plants``; the public rules and check
  unchanged).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pendulum.core._saturation_noise import HeldPulses, MotorResponse
from pendulum.core.mechanism import Mechanism, mechanism
from pendulum.core.results import Trajectory
from pendulum.core.state_feedback import SwitchedController
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.swing_up import PFLEnergyLaw, SwingUpController, joint_torques, swingup_controller

Array = NDArray[np.float64]
#: the rigs of the benchmark, the models of the same names
MODELS = ("acrobot", "pendubot")
DT = 0.002  # s
T_FINAL = 10.0  # s
#: the six robustness criteria, in the order of the leaderboard
CRITERIA = bs.CRITERIA
#: the default controller's trajectory: short, velocity and torque steps penalised (the settings
#: under which swingup_controller scored 0.687 / 0.691 on the nominal run)
DEFAULT_TRAJECTORY: Mapping[str, Mapping[str, Any]] = {
    "acrobot": {"duration": 2.5, "velocity": 0.3, "smoothness": 10.0},
    "pendubot": {"duration": 2.0, "velocity": 0.3, "smoothness": 10.0},
}
#: the friction parameters the model set takes negative
SIGNED = ("b1", "b2", "cf1", "cf2")

Progress = Callable[[str, int, int], None]


def _mechanism(model: str | Mechanism) -> Mechanism:
    mech = model if isinstance(model, Mechanism) else mechanism(model)
    if mech.name not in MODELS:
        raise ValueError(f"model must be one of {list(MODELS)}, got {mech.name!r}")
    return mech


def nominal_plant(model: str | Mechanism) -> dict[str, float]:
    """The benchmark's plant: the model's defaults (C.1/1.0, the rig's torque limits) with
    :data:`benchmark_scores.MODEL_1_1` (Ir, b, cf = 0).

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.

    Returns
    -------
    dict
        Parameter name -> value.
    """
    mech = _mechanism(model)
    return {**{k: float(v) for k, v in mech.defaults.items()}, **bs.MODEL_1_1}


def default_controller(model: str | Mechanism) -> SwingUpController:
    """The default swing-up: :data:`DEFAULT_TRAJECTORY` optimised on the nominal plant, its TVLQR
    and the LQR at the top with :func:`pendulum.swingup_controller`'s defaults (needs casadi),
    the energy-based recovery included (:data:`pendulum.studies.swing_up.RECOVERY_DEFAULTS`:
    the robustness score on seed 0 0.625 -> 0.77 on the acrobot, 0.772 -> 0.94 on the pendubot;
    over seeds 0-4, 0.614 -> 0.727 and 0.775 -> 0.922 on average).

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.

    Returns
    -------
    SwingUpController
    """
    from pendulum.studies.trajopt import SwingUpCost, optimise_swingup

    mech = _mechanism(model)
    settings = dict(DEFAULT_TRAJECTORY[mech.name])
    duration = settings.pop("duration")
    cost = SwingUpCost(torque=1.0, **settings)
    trajectory = optimise_swingup(mech, duration=duration, cost=cost, params=bs.MODEL_1_1)
    return swingup_controller(mech, trajectory=trajectory, params=bs.MODEL_1_1)


def _law(controller: SwingUpController | SwitchedController, mech: Mechanism) -> tuple[Any, Array]:
    """The driver's law and the torque limit it is clipped to."""
    if isinstance(controller, SwingUpController):
        return controller.as_state_feedback(), np.asarray(controller.torque_limit, dtype=np.float64)
    if isinstance(controller, SwitchedController):
        limits = mech.torque_limits(nominal_plant(mech))
        assert limits is not None
        return controller, np.asarray(limits, dtype=np.float64)
    raise ValueError(
        f"controller must be a SwingUpController or a SwitchedController, got {type(controller).__name__}"
    )


def nominal_run(model: str | Mechanism, controller: SwingUpController | SwitchedController) -> Trajectory:
    """The benchmark's nominal run on the C driver, every step recorded.

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.
    controller : SwingUpController or SwitchedController
        The law (a SwitchedController is clipped to the rig's torque limits).

    Returns
    -------
    Trajectory
        t_k = k dt, k = 0 .. 5000; ``tau`` the applied inputs.
    """
    mech = _mechanism(model)
    law, limit = _law(controller, mech)
    return mech.simulate(
        np.zeros(2 * mech.dof),
        control=law,
        plant=nominal_plant(mech),
        t_final=T_FINAL,
        dt=DT,
        control_period=DT,
        tau_max=limit,
        record_every=1,
    )


def performance_of(model: str | Mechanism, run: Trajectory) -> bs.Performance:
    """The performance criteria and RealAI score of a run of the rig ``model``.

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.
    run : Trajectory
        Sampled at the controller's steps.

    Returns
    -------
    Performance
    """
    mech = _mechanism(model)
    plant = nominal_plant(mech)
    x = np.concatenate([run.q, run.dq], axis=1)
    return bs.performance(run.t, x, joint_torques(mech, run.tau), plant["l1"], plant["l2"])


@dataclass(frozen=True)
class RobustnessResult:
    """The six robustness sets of one controller, their successes and the score.

    Attributes
    ----------
    fractions : dict
        Criterion -> its success fraction (the noise sets: of their levels).
    score : float
        The mean of the six fractions.
    runs : dict
        Criterion -> its runs (:class:`benchmark_scores.RobustnessRun`).
    successes : dict
        Criterion -> bool array, one verdict per run.
    final_states : dict
        Criterion -> (runs, 4) final states, NaN where diverged.
    diverged : dict
        Criterion -> how many of its runs diverged (failures).
    seconds : float
        The wall time of the batch runs [s].
    """

    fractions: dict[str, float]
    score: float
    runs: dict[str, list[bs.RobustnessRun]]
    successes: dict[str, NDArray[np.bool_]]
    final_states: dict[str, Array]
    diverged: dict[str, int]
    seconds: float

    def as_dict(self) -> dict[str, float]:
        """The fractions and the score, the keys of ``benchmark.json``'s ``robustness``."""
        return {**{k: float(self.fractions[k]) for k in CRITERIA}, "score": float(self.score)}


def delay_steps(delay: float, dt: float = DT) -> int:
    """The makers' delay in steps: int(delay / dt), truncated (their ``get_measurement``), where the
    driver's ``delay`` rounds; on the benchmark's 21 delays the two agree.

    Parameters
    ----------
    delay : float
        [s].
    dt : float, optional
        The step [s].

    Returns
    -------
    int
    """
    return int(delay / dt)


def set_settings(
    mech: Mechanism, criterion: str, runs: Sequence[bs.RobustnessRun]
) -> tuple[Mechanism, dict[str, Any]]:
    """The mechanism and the ``simulate_batch`` settings that run a robustness set in one batch.

    Parameters
    ----------
    mech : Mechanism
        The rig.
    criterion : str
        The set's name (:data:`CRITERIA`).
    runs : sequence of RobustnessRun
        Its runs, in order: trajectory i of the batch is run i.

    Returns
    -------
    (Mechanism, dict)
        The mechanism to run it on (the model set: friction of any sign) and the settings
        (``plant`` per trajectory, and the set's disturbance).
    """
    count = len(runs)
    names = mech.parameter_names
    plant = {p: np.array([float(r.plant[p]) for r in runs]) for p in names if p in runs[0].plant}
    settings: dict[str, Any] = {"plant": plant, "x0": np.zeros((count, 2 * mech.dof))}
    if criterion == "model":
        return mech._benchmark_plants(SIGNED), settings
    if criterion == "velocity_noise":
        std = np.zeros((count, mech.dof, 2))
        std[:, :, 1] = np.array([r.velocity_noise for r in runs])[:, None]
        settings["noise_std"] = std
    elif criterion == "torque_noise":
        settings["torque_noise_std"] = np.array([[r.torque_noise] * len(mech.input_names) for r in runs])
    elif criterion == "torque_step_response":
        factors = np.array([[r.torque_response] * len(mech.input_names) for r in runs])
        settings["torque_factor"] = MotorResponse(factors)
    elif criterion == "time_delay":
        settings["delay"] = np.array([delay_steps(r.delay) * DT for r in runs])
    elif criterion == "perturbations":
        rows = np.array([[(p.centre, p.width, p.amplitude, p.joint) for p in r.pulses] for r in runs])
        settings["pulses"] = HeldPulses(rows)
    else:
        raise ValueError(f"criterion must be one of {list(CRITERIA)}, got {criterion!r}")
    return mech, settings


def robustness(
    model: str | Mechanism,
    controller: SwingUpController | SwitchedController,
    *,
    seed: int = 0,
    criteria: Sequence[str] = CRITERIA,
    progress: Progress | None = None,
    threads: int | None = None,
) -> RobustnessResult:
    """The robustness benchmark of one controller: each set one batch on the C driver.

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"`` or ``"pendubot"``.
    controller : SwingUpController or SwitchedController
        The law, unchanged in every run (a SwitchedController is clipped to the rig's limits).
    seed : int, optional
        Fixes the sets (the noise and pulse draws) and the driver's noise: the same call gives
        the same result on any number of threads.
    criteria : sequence of str, optional
        The sets to run (default all six; the score needs all six, else NaN).
    progress : callable, optional
        ``progress(criterion, done, total)`` in trajectory-steps of that set.
    threads : int, optional
        Worker threads (default all cores).

    Returns
    -------
    RobustnessResult

    Raises
    ------
    ValueError
        An unknown model or criterion, an invalid controller or seed.
    """
    mech = _mechanism(model)
    unknown = sorted(set(criteria) - set(CRITERIA))
    if unknown or not criteria:
        raise ValueError(f"criteria must be some of {list(CRITERIA)}, got {list(criteria)}")
    law, limit = _law(controller, mech)
    sets = bs.robustness_runs(nominal_plant(mech), seed=seed, duration=T_FINAL)
    fractions: dict[str, float] = {}
    successes: dict[str, NDArray[np.bool_]] = {}
    finals: dict[str, Array] = {}
    diverged: dict[str, int] = {}
    began = time.perf_counter()
    for criterion in criteria:
        runs = sets[criterion]
        runner, settings = set_settings(mech, criterion, runs)
        report = None if progress is None else functools.partial(progress, criterion)
        batch = runner.simulate_batch(
            control=law,
            t_final=T_FINAL,
            dt=DT,
            control_period=DT,
            tau_max=limit,
            seed=seed,
            progress=report,
            threads=threads,
            **settings,
        )
        ok = np.array(
            [not bad and bs.robust_success(x) for x, bad in zip(batch.final_state, batch.diverged)],
            dtype=bool,
        )
        successes[criterion] = ok
        finals[criterion] = batch.final_state
        diverged[criterion] = int(np.count_nonzero(batch.diverged))
        fractions[criterion] = bs.robustness_fraction(runs, ok.tolist())
    seconds = time.perf_counter() - began
    score = bs.robustness_score(fractions) if set(CRITERIA) <= set(fractions) else math.nan
    return RobustnessResult(
        fractions, score, {c: sets[c] for c in criteria}, successes, finals, diverged, seconds
    )


@dataclass(frozen=True)
class BenchmarkResult:
    """The benchmark of one controller on one rig.

    Attributes
    ----------
    model : str
        ``"acrobot"`` or ``"pendubot"``.
    performance : Performance
        The nominal run's criteria and RealAI score.
    robustness : RobustnessResult or None
        The six sets (None when not run).
    nominal : Trajectory
        The nominal run, every step.
    controller : SwingUpController or SwitchedController
        The law benchmarked.
    seed : int
        The robustness sets' seed.
    settings : dict
        What was run (dt, t_final, the plant, the controller's settings), JSON-ready.
    """

    model: str
    performance: bs.Performance
    robustness: RobustnessResult | None
    nominal: Trajectory
    controller: SwingUpController | SwitchedController
    seed: int
    settings: dict[str, Any] = field(default_factory=dict)


def controller_settings(controller: SwingUpController | SwitchedController) -> dict[str, Any]:
    """The controller's scalar settings and table sizes, JSON-ready.

    Parameters
    ----------
    controller : SwingUpController or SwitchedController
        The law.

    Returns
    -------
    dict
    """
    if isinstance(controller, SwingUpController):
        return {
            "type": "SwingUpController",
            "rho": controller.rho,
            "rho_exit": None if math.isinf(controller.rho_exit) else controller.rho_exit,
            "torque_limit": np.asarray(controller.torque_limit).tolist(),
            "knots": int(len(controller.t)),
            "duration": float(controller.t[-1] - controller.t[0]),
            "K_eq": np.asarray(controller.K_eq).tolist(),
            "recover": None if controller.recover is None else _recovery_settings(controller.recover),
        }
    return {"type": type(controller).__name__, "rho": float(controller.rho)}


def _recovery_settings(law: PFLEnergyLaw) -> dict[str, Any]:
    """The recovery's energy law, JSON-ready."""
    return {
        "kp": law.kp,
        "kd": law.kd,
        "ke": law.ke,
        "pump_rate": law.pump_rate,
        "pump_limit": law.pump_limit,
        "wrap": law.wrap,
        "rho": law.rho,
    }


def run_benchmark(
    model: str = "acrobot",
    *,
    controller: SwingUpController | SwitchedController | None = None,
    seed: int = 0,
    robustness: bool = True,
    progress: Progress | None = None,
    threads: int | None = None,
) -> BenchmarkResult:
    """The rig's benchmark of a swing-up controller: the nominal run and the six robustness sets.

    Parameters
    ----------
    model : str, optional
        ``"acrobot"`` or ``"pendubot"``.
    controller : SwingUpController or SwitchedController, optional
        Default :func:`default_controller` (a trajectory optimisation, a few seconds; casadi).
    seed : int, optional
        The robustness sets' seed.
    robustness : bool, optional
        Run the robustness sets (about 720 runs of 10 s; about 20 s on two cores).
    progress : callable, optional
        ``progress(stage, done, total)``: stage ``"nominal"`` or a robustness criterion.
    threads : int, optional
        Worker threads of the batch runs.

    Returns
    -------
    BenchmarkResult

    Raises
    ------
    ValueError
        An unknown model, an invalid controller or seed.
    """
    mech = _mechanism(model)
    law = default_controller(mech) if controller is None else controller
    if progress is not None:
        progress("nominal", 0, 1)
    run = nominal_run(mech, law)
    if progress is not None:
        progress("nominal", 1, 1)
    score = performance_of(mech, run)
    result = _robustness(mech, law, seed=seed, progress=progress, threads=threads) if robustness else None
    settings = {
        "dt": DT,
        "t_final": T_FINAL,
        "x0": [0.0] * (2 * mech.dof),
        "integrator": "RK4, the torque held over each step",
        "plant": nominal_plant(mech),
        "controller": controller_settings(law),
        "default_controller": controller is None,
    }
    return BenchmarkResult(mech.name, score, result, run, law, seed, settings)


_robustness = robustness  # run_benchmark's flag shadows the function's name
