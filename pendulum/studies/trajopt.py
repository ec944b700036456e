"""Swing-up by trajectory optimisation on the generated CasADi model, and the time-varying LQR along it.

:func:`optimise_swingup` transcribes the swing-up from hanging down to upright by direct multiple
shooting: N intervals over a fixed horizon T, the torque piecewise linear between the nodes (a
first-order hold, so the tables a tracking controller interpolates linearly are the optimum's own
input), each interval integrated by the generated ``xdot`` with RK4
(:meth:`pendulum.core.casadi_functions.CasadiModel.open_loop_ramp_step`), the torque bounded by the
model's torque limits, solved by IPOPT. The cost is the user's mix of :class:`SwingUpCost` terms:
torque², velocity², a height deficit (a smooth surrogate of the swing-up time) and the benchmark's
energy and torque smoothness as smooth surrogates.

:func:`tvlqr` integrates the Riccati differential equation backwards along the optimum,
-S' = A'S + SA - S B R^-1 B'S + Q with S(T) the infinite-horizon LQR solution at the goal
(:meth:`pendulum.Mechanism.lqr`), A(t), B(t) from the generated ``jacobian_x`` and ``jacobian_u``
at the interpolated trajectory; K(t) = R^-1 B(t)' S(t).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar, positive_int
from pendulum.core.linear_design import weight_matrix
from pendulum.core.mechanism import Mechanism, ParamsMapping, mechanism

Array = NDArray[np.float64]

#: the shooting intervals and RK4 sub-steps per interval :func:`optimise_swingup` allows at most
MAX_INTERVALS = 2000


class TrajectoryOptimisationFailed(RuntimeError):
    """IPOPT did not find a feasible swing-up (the message says what it returned)."""


@dataclass(frozen=True)
class SwingUpCost:
    """The weights of the terms :func:`optimise_swingup` minimises (each >= 0, not all zero).

    With h = T / N, the nodes k = 0 .. N and q_k, qd_k, u_k there:

    - ``torque``: sum_k h u_k'u_k (the benchmark's torque cost);
    - ``velocity``: sum_k h qd_k'qd_k (its velocity cost);
    - ``height``: sum_k h (1 - y_ee,k / (l1 + l2)) / 2, 0 upright and 1 hanging down: getting up
      early, a smooth surrogate of the swing-up time (a model with link lengths ``l1``, ``l2``);
    - ``energy``: sum_k sum_j sqrt(((q_j,k+1 - q_j,k) u_j,k)^2 + eps^2) - eps, the benchmark's energy
      with |.| smoothed over ``energy_smoothing`` = eps [J];
    - ``smoothness``: sum_k |u_k+1 - u_k|^2, a smooth stand-in for the std of the torque steps.
    """

    torque: float = 1.0
    velocity: float = 0.0
    height: float = 0.0
    energy: float = 0.0
    smoothness: float = 0.0
    energy_smoothing: float = 1e-3

    def __post_init__(self) -> None:
        weights = (self.torque, self.velocity, self.height, self.energy, self.smoothness)
        for name, value in zip(("torque", "velocity", "height", "energy", "smoothness"), weights):
            if not finite_scalar(name, value) >= 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if not any(w > 0 for w in weights):
            raise ValueError("at least one cost weight must be > 0")
        if not finite_scalar("energy_smoothing", self.energy_smoothing) > 0:
            raise ValueError(f"energy_smoothing must be > 0, got {self.energy_smoothing}")


@dataclass(frozen=True)
class SwingUpTrajectory:
    """An optimised open-loop trajectory: nodes t_k, states x_k, torques u_k (linear in between)."""

    model: str
    t: Array  # (N + 1,) [s]
    x: Array  # (N + 1, 2n)
    u: Array  # (N + 1, m) the model's inputs, linear in t between nodes
    params: Array  # (P,) the parameter vector it was optimised for
    cost: float
    iterations: int
    seconds: float  # wall time of the IPOPT solve
    substeps: int  # RK4 steps per interval of the transcription
    extras: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.t.ndim == 1 and len(self.t) >= 2 and np.all(np.diff(self.t) > 0)):
            raise ValueError("t must be increasing, at least 2 nodes")
        if self.x.shape[0] != len(self.t) or self.u.shape[0] != len(self.t):
            raise ValueError(f"x {self.x.shape} and u {self.u.shape} need one row per node ({len(self.t)})")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def state_at(self, t: ArrayLike) -> Array:
        """x_ref(t) linearly interpolated between nodes, held outside [t_0, t_N]; (..., 2n)."""
        return _interpolate(self.t, self.x, t)

    def input_at(self, t: ArrayLike) -> Array:
        """u_ref(t), linear between nodes (the transcription's own input), held outside; (..., m)."""
        return _interpolate(self.t, self.u, t)


def _interpolate(nodes: Array, table: Array, t: ArrayLike) -> Array:
    times = np.asarray(t, dtype=np.float64)
    columns = [np.interp(times, nodes, table[:, j]) for j in range(table.shape[1])]
    return np.stack(columns, axis=-1)


def _end_effector_height(mech: Mechanism, q: ca.MX, p: Array) -> tuple[ca.MX, float]:
    """y_ee of the rig's convention, -l1 cos q1 - l2 cos(q1 + q2), and l1 + l2, from its parameters."""
    names = mech.parameter_names
    if mech.dof != 2 or "l1" not in names or "l2" not in names:
        raise ValueError(
            f"height: the end-effector height needs a two-link model with l1, l2; {mech.name} is not"
        )
    l1, l2 = float(p[names.index("l1")]), float(p[names.index("l2")])
    return -l1 * ca.cos(q[0, :]) - l2 * ca.cos(q[0, :] + q[1, :]), l1 + l2


def _actuated_joints(mech: Mechanism) -> list[int]:
    """The 0-based joints the model's inputs drive, in input order."""
    return [j for j in range(mech.dof) if j + 1 not in mech.unactuated_joints]


def optimise_swingup(
    model: str | Mechanism,
    *,
    duration: float = 4.0,
    intervals: int = 100,
    substeps: int = 4,
    cost: SwingUpCost | None = None,
    params: ParamsMapping = None,
    x_start: ArrayLike | None = None,
    x_goal: ArrayLike | None = None,
    torque_limit: ArrayLike | None = None,
    initial_guess: SwingUpTrajectory | None = None,
    tolerance: float = 1e-8,
    max_iterations: int = 1000,
    print_level: int = 0,
) -> SwingUpTrajectory:
    """The optimal swing-up from ``x_start`` (hanging down, 0) to ``x_goal`` (upright, (pi, 0, 0, 0)).

    Direct multiple shooting with IPOPT on the generated CasADi model: ``intervals`` nodes over the
    fixed ``duration``, the torque linear between nodes and at rest at the goal (u_N = 0: the
    upright equilibrium holds without torque), |u_j| <= the model's torque limits, each interval
    integrated by ``substeps`` RK4 steps of the generated ``xdot``.

    Parameters
    ----------
    model : str or Mechanism
        A model name or :class:`pendulum.Mechanism`.
    duration : float, optional
        The horizon T [s].
    intervals : int, optional
        N, the shooting intervals.
    substeps : int, optional
        RK4 steps per interval.
    cost : SwingUpCost, optional
        The weights; default torque² only.
    params : mapping, optional
        The model's parameters (names to scalars); default its defaults.
    x_start, x_goal : array_like (2n,), optional
        The boundary states; default all zeros and (pi, 0, ..., 0).
    torque_limit : array_like (m,), optional
        |u_j| bounds [N m]; default the model's torque-limit parameters.
    initial_guess : SwingUpTrajectory, optional
        A trajectory to start IPOPT from (resampled onto the nodes); default the angles linear
        from start to goal, at rest, no torque.
    tolerance, max_iterations, print_level : optional
        IPOPT's ``tol``, ``max_iter``, ``print_level``.

    Returns
    -------
    SwingUpTrajectory
        The trajectory at the N + 1 nodes, with IPOPT's cost, iterations and solve time.

    Raises
    ------
    ValueError
        A bad argument.
    TrajectoryOptimisationFailed
        IPOPT found no solution.
    """
    mech = model if isinstance(model, Mechanism) else mechanism(model)
    n, m = mech.dof, len(mech.input_names)
    T = finite_scalar("duration", duration)
    if not T > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    N = positive_int("intervals", intervals, MAX_INTERVALS)
    weights = cost if cost is not None else SwingUpCost()
    p = mech.params(params)
    if p.ndim != 1:
        raise ValueError("params: trajectory optimisation takes one parameter set (a mapping of scalars)")
    start = np.zeros(2 * n) if x_start is None else finite_array("x_start", x_start, 2 * n)
    goal = np.r_[math.pi, np.zeros(2 * n - 1)] if x_goal is None else finite_array("x_goal", x_goal, 2 * n)
    if start.shape != (2 * n,) or goal.shape != (2 * n,):
        raise ValueError(f"x_start and x_goal must be ({2 * n},) states")
    limit = _torque_limit(mech, torque_limit, p)
    h = T / N
    step = mech.casadi.open_loop_ramp_step(h, substeps)

    opti = ca.Opti()
    X = opti.variable(2 * n, N + 1)
    U = opti.variable(m, N + 1)
    opti.subject_to(X[:, 0] == ca.DM(start))
    opti.subject_to(X[:, N] == ca.DM(goal))
    opti.subject_to(U[:, N] == 0)
    # the continuity (shooting) constraints of all intervals at once
    step_all = step.map(N)
    opti.subject_to(X[:, 1:] == step_all(X[:, :-1], U[:, :-1], U[:, 1:], ca.repmat(ca.DM(p), 1, N)))
    for j in range(m):
        opti.subject_to(opti.bounded(-limit[j], U[j, :], limit[j]))

    terms: dict[str, ca.MX] = {}
    terms["torque"] = h * ca.sumsqr(U[:, :-1])
    terms["velocity"] = h * ca.sumsqr(X[n:, :-1])
    if weights.height > 0:
        y_ee, reach = _end_effector_height(mech, X[:n, :], p)
        terms["height"] = h * ca.sum2(0.5 * (1 - y_ee[:, :-1] / reach))
    if weights.energy > 0:
        joints = _actuated_joints(mech)
        work = ca.vertcat(*[(X[j, 1:] - X[j, :-1]) * U[i, :-1] for i, j in enumerate(joints)])
        eps = weights.energy_smoothing
        terms["energy"] = ca.sum1(ca.sum2(ca.sqrt(work**2 + eps**2) - eps))
    terms["smoothness"] = ca.sumsqr(U[:, 1:] - U[:, :-1])
    objective = sum(
        getattr(weights, name) * term for name, term in terms.items() if getattr(weights, name) > 0
    )
    opti.minimize(objective)

    times = np.linspace(0.0, T, N + 1)
    if initial_guess is not None:
        scale = initial_guess.duration / T
        opti.set_initial(X, initial_guess.state_at(initial_guess.t[0] + times * scale).T)
        opti.set_initial(
            U, np.clip(initial_guess.input_at(initial_guess.t[0] + times * scale), -limit, limit).T
        )
    else:
        opti.set_initial(X, np.outer(start, 1 - times / T) + np.outer(goal, times / T))
    opti.solver(
        "ipopt",
        # expand: the MX graph to SX, whose derivatives IPOPT evaluates many times faster
        {"print_time": False, "expand": True},
        {"print_level": print_level, "sb": "yes", "tol": tolerance, "max_iter": max_iterations},
    )
    started = time.perf_counter()
    try:
        solution = opti.solve()
    except RuntimeError as error:
        status = opti.stats().get("return_status", str(error))
        raise TrajectoryOptimisationFailed(f"IPOPT found no swing-up of {mech.name}: {status}") from None
    seconds = time.perf_counter() - started
    x = np.asarray(solution.value(X), dtype=np.float64).reshape(2 * n, N + 1).T
    u = np.asarray(solution.value(U), dtype=np.float64).reshape(m, N + 1).T
    return SwingUpTrajectory(
        model=mech.name,
        t=times,
        x=x,
        u=u,
        params=np.array(p, dtype=np.float64),
        cost=float(solution.value(opti.f)),
        iterations=int(solution.stats()["iter_count"]),
        seconds=seconds,
        substeps=int(substeps),
        extras={name: float(solution.value(term)) for name, term in terms.items()},
    )


def _torque_limit(mech: Mechanism, torque_limit: ArrayLike | None, p: Array) -> Array:
    m = len(mech.input_names)
    if torque_limit is None:
        limits = mech.torque_limits({k: float(v) for k, v in zip(mech.parameter_names, p)})
        if limits is None:
            raise ValueError(f"torque_limit is required: {mech.name} has no torque-limit parameters")
        limit = np.asarray(limits, dtype=np.float64)
    else:
        limit = np.broadcast_to(finite_array("torque_limit", torque_limit), (m,)).astype(np.float64)
    if limit.shape != (m,) or not np.all(limit > 0):
        raise ValueError(f"torque_limit must be {m} values > 0, got {limit.tolist()}")
    return limit


# ----------------------------------------------------------------------------- time-varying LQR


@dataclass(frozen=True)
class TVLQRGains:
    """K(t), S(t) of the time-varying LQR along a trajectory, tabulated at ``t``."""

    t: Array  # (M,)
    K: Array  # (M, m, 2n)
    S: Array  # (M, 2n, 2n)
    Q: Array
    R: Array
    S_final: Array  # S(T)


def tvlqr(
    trajectory: SwingUpTrajectory,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    S_final: ArrayLike | None = None,
    t: ArrayLike | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-8,
) -> TVLQRGains:
    """Gains along ``trajectory`` from the Riccati differential equation, integrated backwards.

    -S' = A(t)'S + S A(t) - S B(t) R^-1 B(t)'S + Q, S(T) = ``S_final`` (default: the
    infinite-horizon LQR solution at the trajectory's last state, :meth:`pendulum.Mechanism.lqr`
    with the same Q, R), integrated by scipy's ``solve_ivp`` (RK45, ``rtol``, ``atol``); A(t), B(t)
    the generated ``jacobian_x``, ``jacobian_u`` at the trajectory's x_ref(t), u_ref(t) (linear
    between nodes). K(t) = R^-1 B(t)'S(t), for u = u_ref(t) - K(t) (x ⊖ x_ref(t)).

    Parameters
    ----------
    trajectory : SwingUpTrajectory
        The nominal trajectory (its model and parameters).
    Q : array_like (2n, 2n)
        The state weight (or a diagonal, or a scalar), >= 0.
    R : array_like (m, m)
        The input weight, > 0.
    S_final : array_like (2n, 2n), optional
        The terminal weight; default the LQR's S at the goal.
    t : array_like, optional
        The times to tabulate at, within the trajectory; default its nodes.
    rtol, atol : float, optional
        ``solve_ivp``'s tolerances.

    Returns
    -------
    TVLQRGains
        K (M, m, 2n) and S (M, 2n, 2n) at the M times, S symmetrised.
    """
    from scipy.integrate import solve_ivp

    mech = mechanism(trajectory.model)
    n2, m = 2 * mech.dof, len(mech.input_names)
    Qm = weight_matrix("Q", Q, n2, definite=False)
    Rm = weight_matrix("R", R, m, definite=True)
    values = {k: float(v) for k, v in zip(mech.parameter_names, trajectory.params)}
    if S_final is None:
        _, S_end, _ = mech.lqr(Qm, Rm, x_eq=trajectory.x[-1], u_eq=trajectory.u[-1], params=values)
    else:
        S_end = weight_matrix("S_final", S_final, n2, definite=False)
    times = trajectory.t if t is None else finite_array("t", t)
    if times.ndim != 1 or np.any(times < trajectory.t[0]) or np.any(times > trajectory.t[-1]):
        raise ValueError("t must be a 1-D array of times within the trajectory")
    p = trajectory.params

    def jacobians(x: Array, u: Array) -> tuple[Array, Array]:
        # the generated jacobian_x, jacobian_u on the C backend, the inputs checked above
        A = mech._eval("jacobian_x", x, u, p)[0].reshape(n2, n2)
        return A, mech._eval("jacobian_u", x, u, p)[0].reshape(n2, m)

    R_inv = np.linalg.inv(Rm)
    t_end = float(trajectory.t[-1])

    def rhs(s: float, flat: Array) -> Array:
        # s = T - t runs forwards: dS/ds = -dS/dt = A'S + SA - S B R^-1 B'S + Q
        when = t_end - s
        A, B = jacobians(trajectory.state_at(when), trajectory.input_at(when))
        S = flat.reshape(n2, n2)
        SB = S @ B
        return (A.T @ S + S @ A - SB @ R_inv @ SB.T + Qm).ravel()

    solution = solve_ivp(
        rhs,
        (0.0, t_end - float(trajectory.t[0])),
        S_end.ravel(),
        method="RK45",
        rtol=rtol,
        atol=atol,
        dense_output=True,
    )
    if not solution.success:
        raise RuntimeError(f"the Riccati differential equation did not integrate: {solution.message}")
    S_t = solution.sol(t_end - times).T.reshape(len(times), n2, n2)
    S_t = 0.5 * (S_t + np.swapaxes(S_t, 1, 2))
    x_t, u_t = trajectory.state_at(times), trajectory.input_at(times)
    K_t = np.empty((len(times), m, n2))
    for i in range(len(times)):
        K_t[i] = R_inv @ jacobians(x_t[i], u_t[i])[1].T @ S_t[i]
    return TVLQRGains(t=np.array(times, dtype=np.float64), K=K_t, S=S_t, Q=Qm, R=Rm, S_final=S_end)
