"""Excitation design: a trajectory that makes the regressor well conditioned, within the rig's limits.

:func:`design_excitation` optimises a finite Fourier series on each joint (the usual periodic
excitation of identification),

    q_j(t) = q0_j + sum_k a_jk / (k w) sin(k w t) - b_jk / (k w) cos(k w t),   k = 1 .. H,

with w = 2 pi f (the base frequency f), so that q, qd, qdd are closed-form, periodic with period 1/f
and smooth. IPOPT (through CasADi) chooses a, b, q0 on a grid of ``samples`` points over the
duration, on the generated CasADi ``regressor`` Y(q, qd, qdd) of the base parameters:

- objective: log tr(G) + log tr(G^-1) + w log tr(G^-1), G = Y'Y / rows of the stacked regressor,
  in SI units. The first two terms stand for the condition number: kappa(G) = lambda_max /
  lambda_min (kappa(Y)^2) is not smooth where the extreme eigenvalues cross; tr(G) tr(G^-1) is,
  wherever G is positive definite, and it sandwiches kappa(G) <= tr(G) tr(G^-1) <= nb^2 kappa(G)
  (nb base parameters), so it falls as the condition number does. It needs no eigenvalues, only a
  solve with G (a log-det surrogate, the ratio of the arithmetic to the geometric mean of the
  eigenvalues, bounds kappa only through its nb-th power, a much looser hold). The condition
  number is scale-free: it says nothing of how large the regressor is against the noise, and
  minimised alone (w = 0) it leaves the rig's velocities at ~1 rad/s of their 6 and standard
  errors no smaller than a random trajectory's. tr(G^-1) is the sum of the estimates' variances
  under white noise (A-optimality); ``precision_weight`` w (default 3) adds it.
- constraints on every grid point: |q_j - q_start_j| <= angle limit, |qd_j| <= velocity limit,
  |tau_j| <= torque limit, each shrunk by ``limit_margin`` (default 5 %) so that the trajectory
  between the grid points (which nobody constrained) stays within the limits themselves; the
  torque is the feed-forward Y pi of the model's parameters; and the trajectory starts at rest,
  q(0) = q_start, qd(0) = 0, qdd(0) = 0, so the rig can play it from standstill.
- starts: ``starts`` sets of seeded random coefficients (their amplitudes scaled to half the
  velocity limit); the best solution is kept.

:func:`write_excitation` writes it as a CSV in the rig's column names (``time``, ``pos_meas<i>``,
``vel_meas<i>``, ``acc<i>``, ``tau_con<i>`` the feed-forward torque to play, ``tau_meas<i>`` the
model's torque there, until a run of the rig replaces it), which
:func:`pendulum.studies.identification.identify` reads.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import threading
import time as _time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar, positive_int, shown
from pendulum.core.backends import evaluate, get_backend
from pendulum.core.mechanism import Mechanism, ParamsMapping

Array = NDArray[np.float64]

#: The most harmonics and grid samples :func:`design_excitation` takes (the NLP grows with both).
MAX_HARMONICS = 50
MAX_SAMPLES = 20000
#: Defaults of the limits: |q - q_start| [rad] and |qd| [rad/s] on every joint.
ANGLE_LIMIT = 1.5
VELOCITY_LIMIT = 6.0
#: The default weight w of the precision term of the objective (module docstring).
PRECISION_WEIGHT = 3.0


class ExcitationDesignFailed(ValueError):
    """IPOPT found no feasible excitation from any start (the message says what it returned): the
    limits admit none it could find; a ValueError, so the CLI reports it as one line, exit 2."""


@dataclass(frozen=True)
class Excitation:
    """An optimised excitation: the Fourier coefficients and the trajectory on the grid."""

    model: str
    base_frequency: float  # f [Hz]
    a: Array  # (n, H)
    b: Array  # (n, H)
    q0: Array  # (n,)
    t: Array  # (N,) [s]
    q: Array  # (N, n)
    dq: Array
    ddq: Array
    tau: Array  # (N, n) the feed-forward torque of the model's parameters
    fixed: dict[str, float]  # the regressor's fixed parameters
    base_values: Array  # (nb,) the base parameters of the model's parameters: tau = Y base_values
    condition_number: float  # of the stacked regressor Y on the grid, SI units
    start_condition_number: float  # of the best start's initial coefficients
    limits: dict[str, list[float]]
    starts: list[dict[str, Any]] = field(default_factory=list)

    def __repr__(self) -> str:
        parts = [
            repr(self.model),
            f"harmonics={self.a.shape[1]}",
            f"samples={self.t.shape[0]}",
            f"condition_number={self.condition_number:.4g}",
            f"start_condition_number={self.start_condition_number:.4g}",
        ]
        return f"{type(self).__name__}({', '.join(parts)})"  # five short fields: always compact

    def evaluate(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """q, qd, qdd (M, n) of the series at times ``t`` (M,)."""
        return fourier_trajectory(self.a, self.b, self.q0, self.base_frequency, finite_array("t", t))

    def as_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "base_frequency": self.base_frequency,
            "harmonics": int(self.a.shape[1]),
            "samples": int(self.t.shape[0]),
            "duration": float(self.t[-1] + (self.t[1] - self.t[0])),
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "q0": self.q0.tolist(),
            "fixed": self.fixed,
            "condition_number": self.condition_number,
            "start_condition_number": self.start_condition_number,
            "limits": self.limits,
            "starts": self.starts,
        }


def fourier_trajectory(
    a: Array, b: Array, q0: Array, frequency: float, t: Array
) -> tuple[Array, Array, Array]:
    """q, qd, qdd (M, n) of the finite Fourier series (module docstring) at times t (M,)."""
    w = 2.0 * math.pi * frequency
    k = np.arange(1, a.shape[1] + 1)
    phase = np.outer(t, k) * w  # (M, H)
    s, c = np.sin(phase), np.cos(phase)
    q = q0[None, :] + s @ (a / (k * w)).T - c @ (b / (k * w)).T
    dq = c @ a.T + s @ b.T
    ddq = -s @ (a * k * w).T + c @ (b * k * w).T
    return q, dq, ddq


def _symbolic_trajectory(a: Any, b: Any, q0: Any, frequency: float, t: Array) -> tuple[Any, Any, Any]:
    """The same for CasADi coefficients: (n, M) each."""
    import casadi as ca

    w = 2.0 * math.pi * frequency
    k = np.arange(1, a.shape[1] + 1)
    phase = np.outer(k, t) * w  # (H, M)
    s, c = ca.DM(np.sin(phase)), ca.DM(np.cos(phase))
    kw = ca.DM(k * w).T  # (1, H)
    ones = ca.DM.ones(1, t.shape[0])
    q = ca.mtimes(q0, ones) + ca.mtimes(a / ca.repmat(kw, a.shape[0], 1), s)
    q -= ca.mtimes(b / ca.repmat(kw, b.shape[0], 1), c)
    dq = ca.mtimes(a, c) + ca.mtimes(b, s)
    ddq = -ca.mtimes(a * ca.repmat(kw, a.shape[0], 1), s) + ca.mtimes(b * ca.repmat(kw, b.shape[0], 1), c)
    return q, dq, ddq


def _limit_vector(name: str, value: ArrayLike, n: int) -> Array:
    array = np.broadcast_to(finite_array(name, value), (n,)).astype(np.float64)
    if array.shape != (n,) or not np.all(array > 0):
        raise ValueError(f"{name} must be a value > 0 or {n} of them, got {shown(value)}")
    return array


def condition_number(Y: Array) -> float:
    """The condition number of the stacked regressor (samples * joints, base) in SI units."""
    sv = np.linalg.svd(Y.reshape(-1, Y.shape[-1]), compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def design_excitation(
    model: str = "double_pendulum",
    harmonics: int = 5,
    *,
    base_frequency: float = 0.1,
    duration: float | None = None,
    samples: int = 200,
    angle_limit: ArrayLike = ANGLE_LIMIT,
    velocity_limit: ArrayLike = VELOCITY_LIMIT,
    torque_limit: ArrayLike | None = None,
    limit_margin: float = 0.05,
    q_start: ArrayLike | None = None,
    params: ParamsMapping = None,
    seed: int = 0,
    starts: int = 3,
    max_iterations: int = 300,
    precision_weight: float = PRECISION_WEIGHT,
    progress: Callable[[int, int], None] | None = None,
) -> Excitation:
    """An excitation trajectory minimising the regressor's condition number within the limits.

    Parameters
    ----------
    model : str
        A model with a generated regressor and a motor at every joint (the rig's ``double_pendulum``).
    harmonics : int
        H, the harmonics of the Fourier series on each joint.
    base_frequency : float
        f [Hz]: the series repeats every 1/f s (default 0.1: 10 s).
    duration : float, optional
        The time the grid spans [s] (default one period, 1/f).
    samples : int
        The grid points over ``duration`` on which the regressor and the limits are evaluated.
    angle_limit, velocity_limit, torque_limit : float or (n,) array
        |q_j - q_start_j| [rad] (default 1.5), |qd_j| [rad/s] (default 6), |tau_j| [N m] (default
        the model's torque limits, e.g. tl1, tl2).
    limit_margin : float
        The limits are imposed on the grid shrunk by this fraction (0 <= margin < 0.5; default
        0.05), so that they hold between the grid points too.
    q_start : (n,) array, optional
        Where the trajectory starts, at rest (default all zeros: hanging down).
    params : mapping, optional
        The model's parameters: the fixed ones of the regressor (lengths, gear ratio, g) and those
        the feed-forward torque is computed with. Default the model's defaults.
    seed, starts : int
        The random starts: ``starts`` sets of coefficients from ``numpy.random.default_rng(seed)``.
    max_iterations : int
        IPOPT's iteration limit per start.
    precision_weight : float
        w >= 0, the weight of the variance term log tr(G^-1) beside the condition number's
        surrogate (module docstring); 0: the condition number alone.
    progress : callable, optional
        ``progress(done, total)`` after each IPOPT iteration, over all starts.

    Returns
    -------
    Excitation
        The best start's coefficients, its trajectory and feed-forward torque on the grid, its
        condition number and the one of its initial coefficients.

    Raises
    ------
    ValueError
        An argument that breaks its rule; a model without a regressor or without a motor at
        every joint.
    ExcitationDesignFailed
        IPOPT found no feasible solution from any start.
    """
    import casadi as ca

    from pendulum.studies.identification import _monomials, structure

    st = structure(model)
    mech = Mechanism(model)
    mech.require_computed_torque()
    n = st.dof
    H = positive_int("harmonics", harmonics, MAX_HARMONICS)
    f = finite_scalar("base_frequency", base_frequency)
    if not f > 0:
        raise ValueError(f"base_frequency must be > 0, got {base_frequency}")
    T = 1.0 / f if duration is None else finite_scalar("duration", duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    N = positive_int("samples", samples, MAX_SAMPLES)
    margin = finite_scalar("limit_margin", limit_margin)
    if not 0 <= margin < 0.5:
        raise ValueError(f"limit_margin must be in [0, 0.5), got {limit_margin}")
    count = positive_int("starts", starts, 100)
    weight = finite_scalar("precision_weight", precision_weight)
    if not weight >= 0:
        raise ValueError(f"precision_weight must be >= 0, got {precision_weight}")
    iterations = positive_int("max_iterations", max_iterations, 100000)
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"seed must be an integer, got {shown(seed)}")
    p = mech.params(params)
    if p.ndim != 1:
        raise ValueError("params: one parameter set (a mapping of scalars)")
    values = {name: float(v) for name, v in zip(mech.parameter_names, p)}
    angle = _limit_vector("angle_limit", angle_limit, n)
    velocity = _limit_vector("velocity_limit", velocity_limit, n)
    if torque_limit is None:
        limits = mech.torque_limits(values)
        if limits is None:
            raise ValueError(f"torque_limit is required: {model} has no torque-limit parameters")
        torque = _limit_vector("torque_limit (the model's)", limits, n)
    else:
        torque = _limit_vector("torque_limit", torque_limit, n)
    start = np.zeros(n) if q_start is None else finite_array("q_start", q_start, n)
    if start.shape != (n,):
        raise ValueError(f"q_start must be {n} angles, got shape {start.shape}")

    p_fixed = np.array([values[name] for name in st.fixed])
    coefficients = evaluate(get_backend("c", model), "base_coefficients", p_fixed)[0]
    pi = coefficients @ _monomials(st, values)
    regressor = mech.casadi["regressor"]
    t = np.arange(N, dtype=np.float64) * (T / N)
    nb = len(st.base)

    # per sample: Y'Y and Y pi, an SX function of the sample's state, mapped over the grid; the
    # surrogate an SX function of G alone (its solve a symbolic one, of a 9 x 9 matrix): the NLP
    # stays small whatever the samples
    xs, qdds = ca.SX.sym("x", 2 * n), ca.SX.sym("qdd", n)
    Ys = regressor(xs, qdds, ca.DM(p_fixed))
    per_sample = ca.Function(
        "excitation_sample", [xs, qdds], [ca.vec(ca.mtimes(Ys.T, Ys)), ca.mtimes(Ys, ca.DM(pi))]
    )
    Gs = ca.SX.sym("G", nb, nb)
    surrogate = ca.Function(
        "excitation_surrogate",
        [Gs],
        [ca.log(ca.trace(Gs)) + (1.0 + weight) * ca.log(ca.trace(ca.solve(Gs, ca.SX.eye(nb))))],
    )

    opti = ca.Opti()
    A = opti.variable(n, H)
    B = opti.variable(n, H)
    Q0 = opti.variable(n, 1)
    q, dq, ddq = _symbolic_trajectory(A, B, Q0, f, t)
    grams, tau = per_sample.map(N, "serial")(ca.vertcat(q, dq), ddq)
    G = ca.reshape(ca.sum2(grams), nb, nb) / (N * n)
    objective = surrogate(G)
    opti.minimize(objective)
    shrink = 1.0 - margin
    for j in range(n):
        opti.subject_to(opti.bounded(-shrink * angle[j], q[j, :] - start[j], shrink * angle[j]))
        opti.subject_to(opti.bounded(-shrink * velocity[j], dq[j, :], shrink * velocity[j]))
        opti.subject_to(opti.bounded(-shrink * torque[j], tau[j, :], shrink * torque[j]))
    # at rest at q_start when t = 0
    kw = 2.0 * math.pi * f * np.arange(1, H + 1, dtype=np.float64)
    opti.subject_to(Q0 - ca.mtimes(B, ca.DM(1.0 / kw)) == ca.DM(start))
    opti.subject_to(ca.sum2(A) == 0)
    opti.subject_to(ca.mtimes(B, ca.DM(kw)) == 0)

    total = count * iterations
    done = [0]

    def tick(_: int) -> None:
        done[0] += 1
        if progress is not None:
            progress(min(done[0], total - 1), total)

    def start_done(trial: int) -> None:  # a start that converged early: its iterations are done too
        done[0] = max(done[0], (trial + 1) * iterations)

    opti.callback(tick)
    opti.solver(
        "ipopt",
        {"print_time": False},
        # a quasi-Newton Hessian: the exact one of log tr(G^-1) through every sample costs more to
        # build and evaluate than the extra iterations
        {
            "print_level": 0,
            "sb": "yes",
            "max_iter": iterations,
            "tol": 1e-8,
            "hessian_approximation": "limited-memory",
        },
    )
    with _interrupts() as interrupted:
        trials, best = _solve_starts(
            opti,
            (A, B, Q0),
            interrupted,
            count,
            np.random.default_rng(int(seed)),
            (n, H, kw, velocity, start),
            lambda a, b, q0: condition_number(_regressor_on(model, a, b, q0, f, t, p_fixed)),
            start_done,
        )
    if progress is not None:
        progress(total, total)
    if best is None:
        statuses = ", ".join(sorted({row["status"] for row in trials}))
        raise ExcitationDesignFailed(f"IPOPT found no excitation of {model} within the limits: {statuses}")
    kappa, a, b, q0v, kappa0 = best
    qs, dqs, ddqs = fourier_trajectory(a, b, q0v, f, t)
    Y = _regressor_on(model, a, b, q0v, f, t, p_fixed)
    return Excitation(
        model=model,
        base_frequency=f,
        a=a,
        b=b,
        q0=q0v,
        t=t,
        q=qs,
        dq=dqs,
        ddq=ddqs,
        tau=Y @ pi,
        fixed={name: values[name] for name in st.fixed},
        base_values=pi,
        condition_number=kappa,
        start_condition_number=kappa0,
        limits={
            "angle": angle.tolist(),
            "velocity": velocity.tolist(),
            "torque": torque.tolist(),
            "margin": [margin],
            "q_start": start.tolist(),
        },
        starts=trials,
    )


@contextmanager
def _interrupts() -> Iterator[list[bool]]:
    """A flag set by Ctrl-C (or the CLI's SIGTERM, passed on as one) while IPOPT runs: CasADi
    catches the KeyboardInterrupt raised inside its callbacks and only warns, and IPOPT may then
    end with any status; the flag tells it was an interruption. Off the main thread: never set."""
    flag = [False]
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        flag[0] = True
        if callable(previous):
            previous(signum, frame)
        else:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _solve_starts(
    opti: Any,
    variables: tuple[Any, Any, Any],
    interrupted: list[bool],
    count: int,
    rng: np.random.Generator,
    shape: tuple[int, int, Array, Array, Array],
    kappa_of: Callable[[Array, Array, Array], float],
    start_done: Callable[[int], None],
) -> tuple[list[dict[str, Any]], tuple[float, Array, Array, Array, float] | None]:
    """IPOPT from each random start; the rows of every start and the best (kappa, a, b, q0, kappa0)."""
    A, B, Q0 = variables
    n, H, kw, velocity, start = shape
    trials: list[dict[str, Any]] = []
    best: tuple[float, Array, Array, Array, float] | None = None
    for trial in range(count):
        a0, b0, q00 = _random_start(rng, n, H, kw, velocity, start)
        kappa0 = kappa_of(a0, b0, q00)
        opti.set_initial(A, a0)
        opti.set_initial(B, b0)
        opti.set_initial(Q0, q00)
        started = _time.perf_counter()
        try:
            solution = opti.solve()
            status, ok = str(solution.stats()["return_status"]), True
        except RuntimeError as error:
            status, ok = str(opti.debug.stats().get("return_status", error)), False
        if interrupted[0] or status == "User_Requested_Stop":
            raise KeyboardInterrupt
        start_done(trial)
        row: dict[str, Any] = {
            "start": trial,
            "status": status,
            "seconds": _time.perf_counter() - started,
            "start_condition_number": kappa0,
        }
        if ok:
            a = np.asarray(solution.value(A), dtype=np.float64).reshape(n, H)
            b = np.asarray(solution.value(B), dtype=np.float64).reshape(n, H)
            q0 = np.asarray(solution.value(Q0), dtype=np.float64).reshape(n)
            kappa = kappa_of(a, b, q0)
            row["condition_number"] = kappa
            if best is None or kappa < best[0]:
                best = (kappa, a, b, q0, kappa0)
        trials.append(row)
    return trials, best


def _random_start(
    rng: np.random.Generator, n: int, H: int, kw: Array, velocity: Array, start: Array
) -> tuple[Array, Array, Array]:
    """Random coefficients that start at rest at ``start``, the velocity amplitudes summing to
    half the velocity limit (IPOPT then needs no large step to feasibility)."""
    a = rng.uniform(-1.0, 1.0, (n, H))
    b = rng.uniform(-1.0, 1.0, (n, H))
    a -= a.mean(axis=1, keepdims=True)  # sum_k a_jk = 0: qd(0) = 0
    b -= np.outer(b @ kw / (kw @ kw), kw)  # sum_k b_jk k w = 0: qdd(0) = 0
    size = np.abs(a).sum(axis=1) + np.abs(b).sum(axis=1)
    scale = 0.5 * velocity / np.maximum(size, 1e-12)
    a, b = a * scale[:, None], b * scale[:, None]
    q0 = start + b @ (1.0 / kw)  # q(0) = start
    return a, b, q0


def _regressor_on(model: str, a: Array, b: Array, q0: Array, f: float, t: Array, p_fixed: Array) -> Array:
    """Y (M, n, nb) of the generated C regressor along the series."""
    q, dq, ddq = fourier_trajectory(a, b, q0, f, t)
    return np.asarray(evaluate(get_backend("c", model), "regressor", np.hstack([q, dq]), ddq, p_fixed)[0])


def csv_columns(n: int) -> list[str]:
    """The CSV's header: the rig's names, and the acceleration beside them."""
    groups = ("pos_meas{}", "vel_meas{}", "acc{}", "tau_con{}", "tau_meas{}")
    return ["time"] + [g.format(j + 1) for g in groups for j in range(n)]


def write_excitation(
    excitation: Excitation, path: str | os.PathLike[str], *, rate: float | None = None
) -> Path:
    """Write the excitation as a CSV the rig can play and :func:`identify` can read.

    Parameters
    ----------
    excitation : Excitation
        From :func:`design_excitation`.
    path : str or os.PathLike
        The CSV, replaced whole or not at all.
    rate : float, optional
        Samples per second of the file (default: the design's grid). The series is evaluated
        there: at the rig's 500 Hz, say, whatever grid it was optimised on.

    Returns
    -------
    Path
        The file written.
    """
    from pendulum.core._outputs import atomic_write

    grid = excitation.t
    if rate is None:
        t = grid
    else:
        hz = finite_scalar("rate", rate)
        if not hz > 0:
            raise ValueError(f"rate must be > 0, got {rate}")
        duration = float(grid[-1] + (grid[1] - grid[0]))
        t = np.arange(int(math.floor(duration * hz + 1e-9))) / hz
    q, dq, ddq = excitation.evaluate(t)
    p_fixed = np.array(list(excitation.fixed.values()))
    Y = _regressor_on(
        excitation.model, excitation.a, excitation.b, excitation.q0, excitation.base_frequency, t, p_fixed
    )
    tau = Y @ excitation.base_values
    target = Path(path)
    with atomic_write(target, newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(csv_columns(q.shape[1]))
        writer.writerows(
            [[repr(float(v)) for v in row] for row in np.column_stack([t, q, dq, ddq, tau, tau])]
        )
    return target
