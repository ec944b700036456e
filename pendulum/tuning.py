"""Tuning the LQ weights for a trade-off between tracking error and torque (issue 9, item 2).

J(w) = (1/T) int_0^T e^2 dt + w (1/T) int_0^T tau^2 dt, with e = q_d - q and tau summed over the
joints, both integrals by the trapezoid rule on the RK4 step grid of the C driver, by default on
the paper's scenario (x0 = 0, T = 10 s, dt = 1 ms, theta_d = 0.1 cos(pi t / 2), nominal model).

K (eq. (16)) depends on Q1/R and Q2/R only, so R = 1 is fixed and the optimisation runs over the
two ratios per joint, a = Q1/R > 0 and c = Q2/R >= 0 (K1 = sqrt(a), K2 = sqrt(2 K1 + c) >= sqrt(2 K1)),
as the variables (log a, c). J is built symbolically from the CasADi closed-loop RK4 step (the C
driver's, ``CasadiModel.rk4_step``, accumulated by ``mapaccum``) and the generated ``lq_gains``, so
its gradient is exact, and
IPOPT solves the problem. One safeguard is added: K2 dt <= ``MAX_STEP_GAIN`` (the fastest error
eigenvalue of eq. (19) has |lambda| <= K2), keeping the step well inside RK4's stability region;
the result says whether it is active. The Hessian is IPOPT's L-BFGS approximation: an exact one
through the 10^4-step rollout cost ~2.5 s an iteration (~100 s a tuning); with it one tuning of the
paper's scenario takes ~2.3 s (25-30 iterations of ~50 ms gradients), over the 2 s target.

:func:`scenario_cost` re-computes J, its two terms, from a C simulation (``simulate_batch``, every
step recorded) for any gains: the check of the CasADi value and the engine of the grid search.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum import _engine
from pendulum._checks import finite_array, finite_scalar
from pendulum.mechanism import Mechanism, mechanism
from pendulum.paper import GAIN_SETS

Array = NDArray[np.float64]
#: K2 dt is kept <= this: |lambda| dt <= 1 for every error eigenvalue, inside RK4's region (2.78).
MAX_STEP_GAIN = 1.0
#: Bounds of a = Q1/R (K1 = sqrt(a) in [1e-4, 1e4]) and of c = Q2/R.
A_BOUNDS = (1e-8, 1e8)
C_MAX = 1e8
_R = 1.0  # fixed: K depends on Q1/R and Q2/R only


@dataclass(frozen=True)
class Scenario:
    """The run J is measured on; every field is checked by :func:`scenario`."""

    model: str
    x0: tuple[float, ...]
    t_final: float
    dt: float
    n_steps: int
    reference: tuple[float, ...]  # 4 per joint: amplitude, angular frequency, phase, offset
    plant: tuple[float, ...]
    controller: tuple[float, ...]


@dataclass(frozen=True)
class WeightCost:
    """One weight set (R = 1) with its gains and the two terms of J on a scenario."""

    Q1: tuple[float, ...]
    Q2: tuple[float, ...]
    R: tuple[float, ...]
    K: tuple[tuple[float, float], ...]  # per joint [K1, K2]
    J: float
    tracking_cost: float  # (1/T) int e^2 dt
    torque_cost: float  # (1/T) int tau^2 dt (not yet multiplied by w)


@dataclass(frozen=True)
class TuningResult:
    """The optimum of J(w) over Q1/R, Q2/R (R = 1), and the paper's sets on the same scenario."""

    Q1: tuple[float, ...]
    Q2: tuple[float, ...]
    R: tuple[float, ...]
    K: tuple[tuple[float, float], ...]
    J: float
    tracking_cost: float
    torque_cost: float
    torque_weight: float
    paper: tuple[WeightCost, ...]  # the paper's two gain sets, scaled to R = 1 (same K)
    iterations: int
    seconds: float
    scenario: Scenario
    status: str  # IPOPT's return status
    step_bound_active: bool  # K2 dt reached MAX_STEP_GAIN on some joint

    def as_dict(self) -> dict[str, Any]:
        def cost(c: WeightCost | TuningResult) -> dict[str, Any]:
            return {
                "Q1": list(c.Q1),
                "Q2": list(c.Q2),
                "R": list(c.R),
                "K": [list(k) for k in c.K],
                "J": c.J,
                "tracking_cost": c.tracking_cost,
                "torque_cost": c.torque_cost,
            }

        s = self.scenario
        return {
            "torque_weight": self.torque_weight,
            "optimum": cost(self),
            "paper": [cost(p) for p in self.paper],
            "iterations": self.iterations,
            "seconds": self.seconds,
            "status": self.status,
            "step_bound_active": self.step_bound_active,
            "scenario": {
                "model": s.model,
                "x0": list(s.x0),
                "t_final": s.t_final,
                "dt": s.dt,
                "reference": list(s.reference),
                "plant": list(s.plant),
                "controller": list(s.controller),
            },
        }


def torque_weight_value(value: Any) -> float:
    """w as a float: a real, finite number > 0 (at w = 0, J falls without bound as K grows)."""
    w = finite_scalar("torque_weight", value)
    if not w > 0:
        raise ValueError(
            f"torque_weight must be > 0, got {w:g} (at 0 the tracking term alone has no minimum: "
            "it falls as the gains grow)"
        )
    return w


def scenario(
    model: str = "pendulum",
    *,
    x0: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_final: float = 10.0,
    dt: float = 1e-3,
    plant: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
) -> Scenario:
    """A checked scenario; defaults are the paper's (x0 = 0, 10 s, 1 ms, its reference, nominal)."""
    mech = mechanism(model)
    n = mech.dof
    grid = _engine.time_grid(t_final, dt, None, 1, 0.0)
    start = np.zeros(2 * n) if x0 is None else finite_array("x0", x0, 2 * n)
    if start.shape != (2 * n,):
        raise ValueError(f"x0 must have shape ({2 * n},), got {start.shape}")
    ref = mech._references(reference)
    if ref.shape[0] != 1:
        raise ValueError(f"reference must be one set of {n} sinusoids, got {ref.shape[0]} rows")
    return Scenario(
        model=model,
        x0=tuple(float(v) for v in start),
        t_final=grid.t_final,
        dt=grid.dt,
        n_steps=grid.n_steps,
        reference=tuple(float(v) for v in ref[0]),
        plant=tuple(float(v) for v in mech.params(plant, "plant")),
        controller=tuple(float(v) for v in mech.params(controller, "controller")),
    )


def _cost_function(s: Scenario) -> ca.Function:
    """(weights [Q1.., Q2.., R..]) -> (tracking_cost, torque_cost, K) of :func:`_cost`."""
    weights = ca.MX.sym("weights", 3 * mechanism(s.model).dof)
    return ca.Function(
        "tuning_cost", [weights], [*_cost(s, weights)], ["weights"], ["tracking", "torque", "K"]
    )


def _cost(s: Scenario, weights: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
    """(tracking_cost, torque_cost, K) as expressions of the weights [Q1.., Q2.., R..].

    The closed-loop step is ``CasadiModel.rk4_step`` (the C driver's RK4, the rollout's step),
    accumulated by ``mapaccum`` together with the running sums of e^2 and tau^2 at the step
    times, so that the graph carries 2 scalars rather than the (2n + n, N + 1) records: the
    trapezoid rule is then sum_{k=0}^{N} f_k - (f_0 + f_N) / 2, divided by N (T = N dt).
    """
    cm = mechanism(s.model).casadi
    n, nx, steps = cm.dof, 2 * cm.dof, s.n_steps
    step, reference = cm.rk4_step(s.dt), cm["reference_sinusoid"]
    sym = {
        "xa": ca.SX.sym("xa", nx + 2),
        "t": ca.SX.sym("t"),
        "K": ca.SX.sym("K", nx),
        "p_plant": ca.SX.sym("p_plant", cm.n_params),
        "p_ctrl": ca.SX.sym("p_ctrl", cm.n_params),
        "ref": ca.SX.sym("ref", 4 * n),
    }
    fixed = [sym[name] for name in ("K", "p_plant", "p_ctrl", "ref")]
    x = sym["xa"][:nx]
    x_next, u = step(x, sym["t"], *fixed)
    x_ref, _ = reference(sym["t"], sym["ref"])
    e2, tau2 = ca.sumsqr(x_ref[:n] - x[:n]), ca.sumsqr(u)
    point = ca.Function("point", [x, sym["t"], *fixed], [e2, tau2])
    accumulate = ca.Function(
        "accumulate",
        list(sym.values()),
        [ca.vertcat(x_next, sym["xa"][nx] + e2, sym["xa"][nx + 1] + tau2)],
    ).mapaccum("accumulate_all", steps, {"base": 100})

    K = cm["lq_gains"](weights)
    given: list[Any] = [K, ca.DM(s.plant), ca.DM(s.controller), ca.DM(s.reference)]
    times = ca.DM(range(steps)).T * s.dt  # k dt, the C driver's times
    last = accumulate(ca.vertcat(ca.DM(s.x0), 0.0, 0.0), times, *given)[:, -1]
    e2_0, tau2_0 = point(ca.DM(s.x0), 0.0, *given)
    e2_n, tau2_n = point(last[:nx], steps * s.dt, *given)
    tracking = (last[nx] + 0.5 * (e2_n - e2_0)) / steps
    torque = (last[nx + 1] + 0.5 * (tau2_n - tau2_0)) / steps
    return tracking, torque, K


def scenario_cost(K: ArrayLike, s: Scenario, torque_weight: float) -> tuple[Array, Array, Array]:
    """J, tracking and torque terms from C simulations (every step recorded) for gains K of shape
    (n, 2) or (N, n, 2): the trapezoid rule over the recorded e = q_d - q and tau, summed over joints."""
    mech = mechanism(s.model)
    n = mech.dof
    gains = np.asarray(K, dtype=np.float64).reshape(-1, n, 2)
    result = mech.simulate_batch(
        np.array(s.x0),
        K=gains,
        plant=_mapping(mech, s.plant),
        controller=_mapping(mech, s.controller),
        reference=np.array(s.reference),
        t_final=s.t_final,
        dt=s.dt,
        record_every=1,
    )
    assert result.trajectories is not None
    traj = result.trajectories
    cols = list(result.columns)
    q = traj[:, :, [cols.index(name) for name in mech.state_names[:n]]]
    q_d = traj[:, :, [cols.index(f"{name}_d") for name in mech.state_names[:n]]]
    tau = traj[:, :, [cols.index(name) for name in mech.input_names]]
    e2 = np.sum((q_d - q) ** 2, axis=2)
    t2 = np.sum(tau**2, axis=2)
    steps = traj.shape[1] - 1
    tracking = (np.sum(e2, axis=1) - 0.5 * (e2[:, 0] + e2[:, -1])) / steps
    torque = (np.sum(t2, axis=1) - 0.5 * (t2[:, 0] + t2[:, -1])) / steps
    tracking[result.diverged] = np.nan
    torque[result.diverged] = np.nan
    return tracking + torque_weight * torque, tracking, torque


def _mapping(mech: Mechanism, values: Sequence[float]) -> dict[str, float]:
    return dict(zip(mech.parameter_names, values))


def _weight_cost(cost: ca.Function, weights: Array, n: int, w: float) -> WeightCost:
    tracking, torque, K = (np.asarray(v, dtype=np.float64).ravel() for v in cost(weights))
    return WeightCost(
        Q1=tuple(float(v) for v in weights[:n]),
        Q2=tuple(float(v) for v in weights[n : 2 * n]),
        R=tuple(float(v) for v in weights[2 * n :]),
        K=tuple((float(K[2 * i]), float(K[2 * i + 1])) for i in range(n)),
        J=float(tracking[0] + w * torque[0]),
        tracking_cost=float(tracking[0]),
        torque_cost=float(torque[0]),
    )


def tune_weights(
    torque_weight: float,
    *,
    model: str = "pendulum",
    x0: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_final: float = 10.0,
    dt: float = 1e-3,
    plant: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
    start: tuple[float, float] | None = None,
    print_level: int = 0,
) -> TuningResult:
    """The weights Q1/R, Q2/R per joint (R = 1) minimising J(w) on the scenario, by IPOPT.

    Args:
        torque_weight: w > 0 in J = (1/T) int e^2 dt + w (1/T) int tau^2 dt.
        model, x0, reference, t_final, dt, plant, controller: the scenario (see :func:`scenario`);
            the default is the paper's.
        start: (Q1/R, Q2/R) on every joint to start from; default the paper's first set (20, 20).
    """
    w = torque_weight_value(torque_weight)
    s = scenario(
        model, x0=x0, reference=reference, t_final=t_final, dt=dt, plant=plant, controller=controller
    )
    n = mechanism(model).dof
    begin = time.perf_counter()
    # variables z = [log a_i, c_i]; the expressions inline (a Function call node solves ~2x slower)
    z = ca.MX.sym("z", 2 * n)
    weights = ca.vertcat(ca.exp(z[:n]), z[n:], ca.DM.ones(n) * _R)
    tracking, torque, K = _cost(s, weights)
    K2 = K[1::2]
    nlp = {"x": z, "f": tracking + w * torque, "g": K2 * s.dt}
    solver = ca.nlpsol(
        "tune",
        "ipopt",
        nlp,
        {
            "ipopt.print_level": print_level,
            "ipopt.sb": "yes",  # no banner
            "print_time": False,
            "ipopt.tol": 1e-12,
            "ipopt.acceptable_tol": 1e-10,
            "ipopt.max_iter": 200,
            # quasi-Newton: an exact Hessian through the 10^4-step rollout costs ~2.5 s an iteration
            "ipopt.hessian_approximation": "limited-memory",
        },
    )
    a0, c0 = (GAIN_SETS[0].Q1 / GAIN_SETS[0].R, GAIN_SETS[0].Q2 / GAIN_SETS[0].R) if start is None else start
    x_start = np.concatenate([np.full(n, math.log(a0)), np.full(n, c0)])
    lbx = np.concatenate([np.full(n, math.log(A_BOUNDS[0])), np.zeros(n)])
    ubx = np.concatenate([np.full(n, math.log(A_BOUNDS[1])), np.full(n, C_MAX)])
    solution = solver(x0=x_start, lbx=lbx, ubx=ubx, lbg=np.zeros(n), ubg=np.full(n, MAX_STEP_GAIN))
    stats = solver.stats()
    z_opt = np.asarray(solution["x"], dtype=np.float64).ravel()
    w_opt = np.concatenate([np.exp(z_opt[:n]), np.maximum(z_opt[n:], 0.0), np.full(n, _R)])
    seconds = time.perf_counter() - begin
    cost = _cost_function(s)  # the same J as a function of the weights, for the reports
    optimum = _weight_cost(cost, w_opt, n, w)
    paper_sets = tuple(
        _weight_cost(
            cost, np.concatenate([np.full(n, g.Q1 / g.R), np.full(n, g.Q2 / g.R), np.full(n, _R)]), n, w
        )
        for g in GAIN_SETS
    )
    return TuningResult(
        Q1=optimum.Q1,
        Q2=optimum.Q2,
        R=optimum.R,
        K=optimum.K,
        J=optimum.J,
        tracking_cost=optimum.tracking_cost,
        torque_cost=optimum.torque_cost,
        torque_weight=w,
        paper=paper_sets,
        iterations=int(stats.get("iter_count", -1)),
        seconds=seconds,
        scenario=s,
        status=str(stats.get("return_status", "")),
        step_bound_active=bool(max(k[1] for k in optimum.K) * s.dt >= MAX_STEP_GAIN * (1 - 1e-6)),
    )
