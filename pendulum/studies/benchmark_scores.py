"""The double-pendulum rig's benchmark criteria, as its users define them, on a sampled run.

A run is sampled at the controller's steps: times t_k (S,), states x_k = [q1, q2, qd1, qd2] (S, 4),
joint torques u_k (S, 2) (one column per joint, zero where no motor is). Sums over k pair sample k
with the step to k + 1 (k = 0 .. S - 2), as the rig's scoring code does.

Performance (one nominal run): :func:`swingup_time`, :func:`energy`, :func:`torque_cost`,
:func:`torque_smoothness`, :func:`velocity_cost`, and the RealAI score :func:`realai_score`,
S = success (1 - (1/5) sum_i tanh(pi c_i / n_i)); :func:`performance` computes them all.

Robustness: :func:`robust_success` (the final state within (0.35, 0.35, 1.0, 1.0) of the goal,
angles wrapped) and :func:`robustness_runs`, the six sets of runs as data a runner iterates,
with :func:`robustness_fraction` and :func:`robustness_score` to fold their successes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar
from pendulum.core.linear_design import state_difference

Array = NDArray[np.float64]

GOAL = (math.pi, 0.0, 0.0, 0.0)
#: the end-effector counts as up above this fraction of l1 + l2
HEIGHT_FRACTION = 0.9
#: the normalisation n_i of the five criteria in the RealAI score
NORMALISATION: Mapping[str, float] = {
    "swingup_time": 20.0,
    "energy": 60.0,
    "torque_cost": 20.0,
    "torque_smoothness": 0.1,
    "velocity_cost": 400.0,
}
#: |x_final ⊖ goal| below these (angles wrapped) is a robustness success
ROBUST_TOLERANCE = (0.35, 0.35, 1.0, 1.0)
#: the leaderboards' simulation model 1.1 (and the robustness sets' nominal plant): the identified
#: model 1.0 with these parameters set to zero
MODEL_1_1: Mapping[str, float] = {"Ir": 0.0, "b1": 0.0, "b2": 0.0, "cf1": 0.0, "cf2": 0.0}
#: the runs per noise level of the two noise sets, and the per-set count of the perturbation set
NOISE_REPEATS = 10
PERTURBATION_RUNS = 50


def _run(t: ArrayLike, x: ArrayLike, u: ArrayLike | None = None) -> tuple[Array, Array, Array | None]:
    times = finite_array("t", t)
    states = finite_array("x", x, 4)
    if times.ndim != 1 or len(times) < 2 or not np.all(np.diff(times) > 0):
        raise ValueError("t must be increasing, at least 2 samples")
    if states.shape != (len(times), 4):
        raise ValueError(f"x must be ({len(times)}, 4), got {states.shape}")
    if u is None:
        return times, states, None
    torques = finite_array("u", u, 2)
    if torques.shape != (len(times), 2):
        raise ValueError(f"u must be ({len(times)}, 2) joint torques, got {torques.shape}")
    return times, states, torques


def end_effector_height(q: ArrayLike, l1: float, l2: float) -> Array:
    """y_ee = -l1 cos q1 - l2 cos(q1 + q2) [m], (...,), the shoulder at the origin."""
    angles = finite_array("q", q, 2)
    return -l1 * np.cos(angles[..., 0]) - l2 * np.cos(angles[..., 0] + angles[..., 1])


def swingup_time(t: ArrayLike, x: ArrayLike, l1: float, l2: float) -> float:
    """t_s: the first sample time from which y_ee > 0.9 (l1 + l2) holds at every later sample [s].

    The last sample time t[-1] when the end-effector is not up there at the end, or gets up only
    at the last sample: the run then failed (success is t_s < t[-1]).
    """
    times, states, _ = _run(t, x)
    up = end_effector_height(states[:, :2], l1, l2) > HEIGHT_FRACTION * (l1 + l2)
    if not up[-1]:
        return float(times[-1])
    down = np.flatnonzero(~up)
    first = int(down[-1]) + 1 if len(down) else 0
    return float(times[first])


def energy(x: ArrayLike, u: ArrayLike) -> float:
    """sum_k sum_j |(q_j,k+1 - q_j,k) u_j,k| [J]: the mechanical work the motors put in or take out."""
    states = finite_array("x", x, 4)
    torques = finite_array("u", u, 2)
    return float(np.sum(np.abs(np.diff(states[:, :2], axis=0) * torques[:-1])))


def torque_cost(t: ArrayLike, u: ArrayLike) -> float:
    """sum_k (t_k+1 - t_k) u_k'u_k [N^2 m^2 s]."""
    times = finite_array("t", t)
    torques = finite_array("u", u, 2)
    return float(np.sum(np.diff(times) * np.sum(torques[:-1] ** 2, axis=1)))


def velocity_cost(t: ArrayLike, x: ArrayLike) -> float:
    """sum_k (t_k+1 - t_k) qd_k'qd_k [rad^2/s]."""
    times = finite_array("t", t)
    states = finite_array("x", x, 4)
    return float(np.sum(np.diff(times) * np.sum(states[:-1, 2:] ** 2, axis=1)))


def torque_smoothness(u: ArrayLike) -> float:
    """sum_j std_k(u_j,k+1 - u_j,k) [N m], the population standard deviation of the torque steps."""
    torques = finite_array("u", u, 2)
    return float(np.sum(np.std(np.diff(torques, axis=0), axis=0)))


def realai_score(success: bool, criteria: Mapping[str, float]) -> float:
    """S = success (1 - (1/5) sum_i tanh(pi c_i / n_i)) over the five criteria of
    :data:`NORMALISATION` (``criteria`` maps their names to the values c_i)."""
    missing = sorted(set(NORMALISATION) - set(criteria))
    if missing:
        raise ValueError(f"criteria: missing {missing}")
    total = sum(math.tanh(math.pi * finite_scalar(k, criteria[k]) / n) for k, n in NORMALISATION.items())
    return float(bool(success)) * (1.0 - total / len(NORMALISATION))


@dataclass(frozen=True)
class Performance:
    """The performance criteria of one run and its RealAI score (the keys of ``benchmark.json``)."""

    success: bool
    swingup_time: float
    energy: float
    torque_cost: float
    torque_smoothness: float
    velocity_cost: float
    score: float

    def as_dict(self) -> dict[str, float | bool]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def performance(t: ArrayLike, x: ArrayLike, u: ArrayLike, l1: float, l2: float) -> Performance:
    """Every performance criterion of the run (t, x, u) of a two-link rig with link lengths l1, l2."""
    times, states, torques = _run(t, x, u)
    assert torques is not None
    t_s = swingup_time(times, states, l1, l2)
    values = {
        "swingup_time": t_s,
        "energy": energy(states, torques),
        "torque_cost": torque_cost(times, torques),
        "torque_smoothness": torque_smoothness(torques),
        "velocity_cost": velocity_cost(times, states),
    }
    success = t_s < times[-1]
    return Performance(success=bool(success), **values, score=realai_score(success, values))


# ----------------------------------------------------------------------------- robustness


def robust_success(x_final: ArrayLike, goal: ArrayLike = GOAL) -> bool:
    """The robustness criteria's success: |x_final ⊖ goal| < (0.35, 0.35, 1.0, 1.0), angles wrapped."""
    error = state_difference(finite_array("x_final", x_final, 4), finite_array("goal", goal, 4), 2)
    return bool(np.all(np.abs(error) < np.asarray(ROBUST_TOLERANCE)))


@dataclass(frozen=True)
class Pulse:
    """A Gaussian-shaped torque pulse on a joint: amplitude exp(-(t - centre)^2 / (2 width^2))."""

    joint: int  # 0-based
    centre: float  # [s]
    width: float  # sigma [s]
    amplitude: float  # [N m], either sign

    def torque(self, t: ArrayLike) -> Array:
        times = np.asarray(t, dtype=np.float64)
        return self.amplitude * np.exp(-((times - self.centre) ** 2) / (2.0 * self.width**2))


@dataclass(frozen=True)
class RobustnessRun:
    """One run of a robustness set: what differs from the nominal run. The controller keeps its
    nominal model; ``plant`` is the plant's full parameter mapping."""

    criterion: str  # "model", "velocity_noise", "torque_noise", "torque_step_response", ...
    label: str  # the varied quantity: a parameter name, "sigma", "factor", "delay", "draw"
    value: float  # its value in this run (the draw index for perturbations)
    plant: Mapping[str, float]
    velocity_noise: float = 0.0  # sigma of Gaussian noise on both measured velocities [rad/s]
    torque_noise: float = 0.0  # sigma of Gaussian noise on the applied torque [N m]
    torque_response: float = 1.0  # the applied torque is this times the commanded one
    delay: float = 0.0  # positions and velocities reach the controller this late [s]
    pulses: tuple[Pulse, ...] = ()
    seed: int = 0  # for the run's noise
    repeat: int = 0  # the run's index among the runs of one noise level
    extra: Mapping[str, float] = field(default_factory=dict)


#: the varied model parameters and their 21 values: a factor on the nominal, or absolute values
MODEL_VARIATIONS: Mapping[str, tuple[str, float, float]] = {
    "Ir": ("absolute", 0.0, 1e-4),
    "m1r1": ("factor", 0.75, 1.25),
    "I1": ("factor", 0.75, 1.25),
    "b1": ("absolute", -0.1, 0.1),
    "cf1": ("absolute", -0.2, 0.2),
    "m2r2": ("factor", 0.75, 1.25),
    "m2": ("factor", 0.75, 1.25),
    "I2": ("factor", 0.75, 1.25),
    "b2": ("absolute", -0.1, 0.1),
    "cf2": ("absolute", -0.2, 0.2),
}
LEVELS = 21
VELOCITY_NOISE_MAX = 0.5  # rad/s
TORQUE_NOISE_MAX = 1.1  # N m
RESPONSE_RANGE = (0.1, 2.0)
DELAY_MAX = 0.04  # s
PULSES_PER_JOINT = 3
PULSE_SPACING = 1.0  # s, at least, between any two pulses
PULSE_WIDTH = (0.05, 0.1)  # s
PULSE_AMPLITUDE = (0.5, 5.0)  # N m


def _varied(nominal: Mapping[str, float], name: str, value: float) -> dict[str, float]:
    """The plant with one quantity changed; m1r1 and m2r2 through r (the mass stays)."""
    plant = dict(nominal)
    if name in ("m1r1", "m2r2"):
        link = name[1]
        plant[f"r{link}"] = value / plant[f"m{link}"]
    else:
        plant[name] = value
    return plant


def perturbation_pulses(rng: np.random.Generator, duration: float) -> tuple[Pulse, ...]:
    """3 pulses per joint at random times at least 1 s apart (from 0 and from each other, and
    before ``duration``), width 0.05-0.1 s, magnitude 0.5-5 N m of random sign, joints shuffled."""
    count = 2 * PULSES_PER_JOINT
    slack = (duration - (count + 1) * PULSE_SPACING) / count
    if slack < 0:
        raise ValueError(f"duration must hold {count} pulses {PULSE_SPACING} s apart, got {duration}")
    centres = np.cumsum(PULSE_SPACING + rng.random(count) * slack)
    joints = rng.permutation(np.repeat([0, 1], PULSES_PER_JOINT))
    widths = PULSE_WIDTH[0] + rng.random(count) * (PULSE_WIDTH[1] - PULSE_WIDTH[0])
    sizes = PULSE_AMPLITUDE[0] + rng.random(count) * (PULSE_AMPLITUDE[1] - PULSE_AMPLITUDE[0])
    signs = np.where(rng.random(count) < 0.5, -1.0, 1.0)
    return tuple(
        Pulse(int(j), float(c), float(w), float(s * a))
        for j, c, w, s, a in zip(joints, centres, widths, signs, sizes)
    )


def robustness_runs(
    nominal: Mapping[str, float], *, seed: int = 0, duration: float = 10.0
) -> dict[str, list[RobustnessRun]]:
    """The six robustness sets, criterion -> its runs, from the ``nominal`` plant parameters (the
    model C.1/1.0 with Ir, b, cf = 0 and the rig's torque limits: e.g. the model's defaults
    updated with :data:`MODEL_1_1`).

    The model set varies b over -0.1 .. 0.1 and cf over -0.2 .. 0.2 as the rig's benchmark does:
    negative friction, which the models' parameter rules (>= 0) refuse; a runner has to decide
    how to run those plants.

    - ``model``: each of :data:`MODEL_VARIATIONS` alone over 21 values (210 runs);
    - ``velocity_noise``: sigma 0 .. 0.5 rad/s (21 values) x 10 runs;
    - ``torque_noise``: sigma 0 .. 1.1 N m (21 values) x 10 runs;
    - ``torque_step_response``: factor 0.1 .. 2.0 (21 values);
    - ``time_delay``: 0 .. 0.04 s (21 values);
    - ``perturbations``: 50 draws of :func:`perturbation_pulses`.

    Seeds are distinct per run and fixed by ``seed``: the same call gives the same runs.
    """
    base = {k: float(v) for k, v in nominal.items()}
    missing = sorted({"m1", "m2", "r1", "r2", "I1", "I2", "Ir", "b1", "b2", "cf1", "cf2"} - set(base))
    if missing:
        raise ValueError(f"nominal: missing parameters {missing}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    root = np.random.SeedSequence(seed)
    seeds = iter(int(s.generate_state(1)[0]) for s in root.spawn(2 * LEVELS * NOISE_REPEATS + 1))
    sets: dict[str, list[RobustnessRun]] = {}
    runs = []
    for name, (kind, low, high) in MODEL_VARIATIONS.items():
        reference = base[name] if name not in ("m1r1", "m2r2") else base[f"m{name[1]}"] * base[f"r{name[1]}"]
        for level in np.linspace(low, high, LEVELS):
            value = float(level * reference) if kind == "factor" else float(level)
            runs.append(RobustnessRun("model", name, value, _varied(base, name, value)))
    sets["model"] = runs
    for criterion, top in (("velocity_noise", VELOCITY_NOISE_MAX), ("torque_noise", TORQUE_NOISE_MAX)):
        sets[criterion] = [
            RobustnessRun(
                criterion,
                "sigma",
                float(sigma),
                base,
                velocity_noise=float(sigma) if criterion == "velocity_noise" else 0.0,
                torque_noise=float(sigma) if criterion == "torque_noise" else 0.0,
                seed=next(seeds),
                repeat=r,
            )
            for sigma in np.linspace(0.0, top, LEVELS)
            for r in range(NOISE_REPEATS)
        ]
    sets["torque_step_response"] = [
        RobustnessRun("torque_step_response", "factor", float(f), base, torque_response=float(f))
        for f in np.linspace(*RESPONSE_RANGE, LEVELS)
    ]
    sets["time_delay"] = [
        RobustnessRun("time_delay", "delay", float(d), base, delay=float(d))
        for d in np.linspace(0.0, DELAY_MAX, LEVELS)
    ]
    rng = np.random.default_rng(next(seeds))
    sets["perturbations"] = [
        RobustnessRun("perturbations", "draw", float(i), base, pulses=perturbation_pulses(rng, duration))
        for i in range(PERTURBATION_RUNS)
    ]
    return sets


def robustness_fraction(runs: Sequence[RobustnessRun], successes: Sequence[bool]) -> float:
    """The success fraction of one set: of its runs, or for the noise sets of its noise levels, a
    level passing when more than half of its runs succeed."""
    if len(runs) != len(successes) or not runs:
        raise ValueError(f"successes must give one verdict per run ({len(runs)}), got {len(successes)}")
    criteria = {run.criterion for run in runs}
    if len(criteria) != 1:
        raise ValueError(f"runs must be of one criterion, got {sorted(criteria)}")
    if criteria <= {"velocity_noise", "torque_noise"}:
        levels: dict[float, list[bool]] = {}
        for run, ok in zip(runs, successes):
            levels.setdefault(run.value, []).append(bool(ok))
        return sum(sum(v) > len(v) / 2 for v in levels.values()) / len(levels)
    return sum(bool(s) for s in successes) / len(runs)


#: the six robustness sets, in the leaderboard's order
CRITERIA = ("model", "velocity_noise", "torque_noise", "torque_step_response", "time_delay", "perturbations")


def robustness_score(fractions: Mapping[str, float]) -> float:
    """The mean of the six sets' success fractions."""
    missing = sorted(set(CRITERIA) - set(fractions))
    if missing:
        raise ValueError(f"fractions: missing {missing}")
    return float(np.mean([finite_scalar(k, fractions[k]) for k in CRITERIA]))
