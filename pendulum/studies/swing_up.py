"""The swing-up controller as a Python object, and a reference RK4 simulation of any controller.

:func:`swingup_controller` tracks an optimised swing-up (:func:`pendulum.studies.trajopt.optimise_swingup`)
with the time-varying LQR (:func:`pendulum.studies.trajopt.tvlqr`) and switches to the LQR at the goal
once the state is in its ellipsoid. It does, once per call, the arithmetic of the C driver's
controllers, so a run in another simulator can be compared with the batch engine's:

- TVLQR: u = sat(u_ref(t) - K(t) (x ⊖ x_ref(t))), the tables x_ref, u_ref, K linearly
  interpolated in t (held at their ends outside the table);
- LQR: u = sat(u_eq - K (x ⊖ x_eq));
- the switch: to the LQR when (x ⊖ x_eq)' S (x ⊖ x_eq) < rho, back to the TVLQR only above
  ``rho_exit`` (default: never), angles wrapped (:func:`pendulum.core.linear_design.state_difference`);
- sat: clipped to |u_j| <= the torque limit.

:func:`simulate_controller` is the benchmark's sampled-data loop in Python: RK4 on the generated
forward dynamics at dt, the controller's torque held over each step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar
from pendulum.core.linear_design import state_difference, weight_matrix
from pendulum.core.mechanism import Mechanism, ParamsMapping, mechanism

if TYPE_CHECKING:  # casadi is imported when a trajectory is optimised, not with pendulum
    from pendulum.studies.trajopt import SwingUpCost, SwingUpTrajectory

Array = NDArray[np.float64]

#: the defaults of :func:`swingup_controller`, per state [q1, q2, qd1, qd2] and per input: a large
#: R keeps the gains, and so the torque's steps (the benchmark's smoothness), small; measured
#: on the rig's acrobot and pendubot (model 1.1), R = 1 scores 0.61 / 0.68, R = 100 0.69 / 0.69
DEFAULT_Q = (10.0, 10.0, 1.0, 1.0)
DEFAULT_R = 100.0


class SwingUpController:
    """The controller u = c(t, x): TVLQR along tables, then the LQR at the goal.

    Built by :func:`swingup_controller` (see the module :mod:`pendulum.studies.swing_up` for the
    laws); call it as ``controller(t, x)`` and ``reset()`` it before each run. After a call,
    ``mode`` is ``"tvlqr"`` or ``"lqr"`` and ``switched_at`` the time of the first switch (None
    before).

    Parameters
    ----------
    dof : int
        n, the model's number of coordinates.
    t : ndarray (T,)
        The table's times [s].
    x_ref, u_ref, K : ndarray
        The TVLQR's tables at those times: (T, 2n), (T, m), (T, m, 2n).
    x_eq, u_eq : ndarray
        The goal (2n,) and the input that holds it (m,).
    K_eq, S_eq : ndarray
        The goal LQR's gain (m, 2n) and Riccati solution (2n, 2n).
    rho : float
        Switch to the LQR when (x - x_eq)' S_eq (x - x_eq) < rho (angles wrapped).
    rho_exit : float
        And back to the TVLQR above this (>= rho; inf: never).
    torque_limit : ndarray (m,)
        |u_j| bounds [N m].
    """

    def __init__(
        self,
        *,
        dof: int,
        t: Array,
        x_ref: Array,
        u_ref: Array,
        K: Array,
        x_eq: Array,
        u_eq: Array,
        K_eq: Array,
        S_eq: Array,
        rho: float,
        rho_exit: float,
        torque_limit: Array,
    ) -> None:
        self.dof = dof
        self.t, self.x_ref, self.u_ref, self.K = t, x_ref, u_ref, K
        self.x_eq, self.u_eq, self.K_eq, self.S_eq = x_eq, u_eq, K_eq, S_eq
        self.rho, self.rho_exit = rho, rho_exit
        self.torque_limit = torque_limit
        self.reset()

    def reset(self) -> None:
        """Back to the TVLQR, as at the start of a run."""
        self.mode = "tvlqr"
        self.switched_at: float | None = None

    def _table(self, t: float) -> tuple[Array, Array, Array]:
        """x_ref, u_ref, K at t, linear between the table's times, held outside."""
        last = len(self.t) - 1
        if t <= self.t[0]:
            return self.x_ref[0], self.u_ref[0], self.K[0]
        if t >= self.t[last]:
            return self.x_ref[last], self.u_ref[last], self.K[last]
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        w = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return (
            self.x_ref[i] + w * (self.x_ref[i + 1] - self.x_ref[i]),
            self.u_ref[i] + w * (self.u_ref[i + 1] - self.u_ref[i]),
            self.K[i] + w * (self.K[i + 1] - self.K[i]),
        )

    def level(self, x: ArrayLike) -> float:
        """The LQR's cost-to-go (x - x_eq)' S (x - x_eq) from x, angles wrapped.

        Parameters
        ----------
        x : array_like (2n,)
            The state.

        Returns
        -------
        float
        """
        e = state_difference(x, self.x_eq, self.dof)
        return float(e @ self.S_eq @ e)

    def __call__(self, t: float, x: ArrayLike) -> Array:
        state = np.asarray(x, dtype=np.float64)
        level = self.level(state)
        if self.mode == "tvlqr" and level < self.rho:
            self.mode = "lqr"
            if self.switched_at is None:
                self.switched_at = float(t)
        elif self.mode == "lqr" and level > self.rho_exit:
            self.mode = "tvlqr"
        if self.mode == "lqr":
            u = self.u_eq - self.K_eq @ state_difference(state, self.x_eq, self.dof)
        else:
            x_ref, u_ref, K = self._table(float(t))
            u = u_ref - K @ state_difference(state, x_ref, self.dof)
        return np.clip(u, -self.torque_limit, self.torque_limit)


def swingup_controller(
    model: str | Mechanism,
    *,
    trajectory: SwingUpTrajectory | None = None,
    Q: ArrayLike = DEFAULT_Q,
    R: ArrayLike = DEFAULT_R,
    Q_eq: ArrayLike | None = None,
    R_eq: ArrayLike | None = None,
    rho: float = 1.0,
    rho_exit: float = math.inf,
    params: ParamsMapping = None,
    cost: SwingUpCost | None = None,
    torque_limit: ArrayLike | None = None,
    table_dt: float | None = None,
) -> SwingUpController:
    """The TVLQR swing-up with the switch to the LQR at the top, as a stateful ``u = c(t, x)``.

    Parameters
    ----------
    model : str or Mechanism
        A model name or :class:`pendulum.Mechanism` (the controller's model).
    trajectory : SwingUpTrajectory, optional
        The nominal swing-up; default :func:`pendulum.studies.trajopt.optimise_swingup` of the
        model with ``params`` and ``cost`` (which needs casadi).
    Q, R : array_like, optional
        The TVLQR's weights (the Riccati differential equation's), Q >= 0, R > 0.
    Q_eq, R_eq : array_like, optional
        The LQR's at the goal; default Q, R. Its S is also the TVLQR's S(T).
    rho : float, optional
        Switch to the LQR when (x - x_eq)' S (x - x_eq) < rho.
    rho_exit : float, optional
        And back to the TVLQR above this (>= rho; default never).
    params : mapping, optional
        The controller's model parameters (the trajectory's when it is given).
    cost : SwingUpCost, optional
        The trajectory's cost weights when it is optimised here.
    torque_limit : array_like (m,), optional
        |u_j| bounds [N m]; default the model's torque-limit parameters.
    table_dt : float, optional
        The TVLQR tables' spacing [s]; default the trajectory's nodes.

    Returns
    -------
    SwingUpController
        Call ``reset()`` before each run.

    Raises
    ------
    ValueError
        A trajectory of another model, rho not > 0 or rho_exit < rho, invalid weights or
        table_dt.
    """
    from pendulum.studies import trajopt

    mech = model if isinstance(model, Mechanism) else mechanism(model)
    if trajectory is None:
        trajectory = trajopt.optimise_swingup(mech, params=params, cost=cost, torque_limit=torque_limit)
    elif trajectory.model != mech.name:
        raise ValueError(f"trajectory is of {trajectory.model}, the controller's model is {mech.name}")
    n2, m = 2 * mech.dof, len(mech.input_names)
    values = {k: float(v) for k, v in zip(mech.parameter_names, trajectory.params)}
    limit = trajopt._torque_limit(mech, torque_limit, trajectory.params)
    threshold = finite_scalar("rho", rho)
    exit_level = float(rho_exit)
    if not threshold > 0 or not exit_level >= threshold:
        raise ValueError(f"rho must be > 0 and rho_exit >= rho, got {rho}, {rho_exit}")
    Qe = weight_matrix("Q_eq", Q if Q_eq is None else Q_eq, n2, definite=False)
    Re = weight_matrix("R_eq", R if R_eq is None else R_eq, m, definite=True)
    x_eq, u_eq = trajectory.x[-1].copy(), trajectory.u[-1].copy()
    K_eq, S_eq, _ = mech.lqr(Qe, Re, x_eq=x_eq, u_eq=u_eq, params=values)
    times = None
    if table_dt is not None:
        spacing = finite_scalar("table_dt", table_dt)
        if not spacing > 0:
            raise ValueError(f"table_dt must be > 0, got {table_dt}")
        count = max(int(round(trajectory.duration / spacing)), 1)
        times = np.linspace(trajectory.t[0], trajectory.t[-1], count + 1)
    gains = trajopt.tvlqr(trajectory, Q, R, S_final=S_eq, t=times)
    return SwingUpController(
        dof=mech.dof,
        t=gains.t,
        x_ref=trajectory.state_at(gains.t),
        u_ref=trajectory.input_at(gains.t),
        K=gains.K,
        x_eq=x_eq,
        u_eq=u_eq,
        K_eq=K_eq,
        S_eq=S_eq,
        rho=threshold,
        rho_exit=exit_level,
        torque_limit=limit,
    )


@dataclass(frozen=True)
class ControllerRun:
    """A sampled-data run: the samples at the controller's steps t_k = k dt, k = 0 .. steps.

    Attributes
    ----------
    t : ndarray (S,)
        The step times [s].
    x : ndarray (S, 2n)
        The states.
    u : ndarray (S, m)
        The commanded inputs, the last computed at the final state.
    """

    t: Array  # (S,)
    x: Array  # (S, 2n)
    u: Array  # (S, m) the commanded inputs, the last computed at the final state


def simulate_controller(
    model: str | Mechanism,
    controller: Callable[[float, Array], ArrayLike],
    *,
    x0: ArrayLike | None = None,
    t_final: float = 10.0,
    dt: float = 0.002,
    params: ParamsMapping = None,
) -> ControllerRun:
    """RK4 at ``dt`` with u = controller(t_k, x_k) held over each step, on the generated dynamics.

    The benchmark's simulation loop, in Python (about 0.1 ms per step): the reference a run of
    the batch engine is checked against, and a way to run any Python controller.

    Parameters
    ----------
    model : str or Mechanism
        The plant's model.
    controller : callable
        ``controller(t, x) -> u``, x (2n,), u (m,) [N m].
    x0 : array_like (2n,), optional
        The initial state; default rest.
    t_final : float, optional
        The horizon [s], > 0.
    dt : float, optional
        The step [s], > 0.
    params : mapping, optional
        The plant's parameters; default the model's defaults.

    Returns
    -------
    ControllerRun

    Raises
    ------
    ValueError
        dt or t_final not > 0, an invalid x0 or params, a diverging simulation.
    """
    mech = model if isinstance(model, Mechanism) else mechanism(model)
    n = mech.dof
    step = finite_scalar("dt", dt)
    horizon = finite_scalar("t_final", t_final)
    if not step > 0 or not horizon > 0:
        raise ValueError(f"dt and t_final must be > 0, got {dt}, {t_final}")
    steps = int(round(horizon / step))
    state = np.zeros(2 * n) if x0 is None else finite_array("x0", x0, 2 * n).copy()
    p = mech.params(params)  # checked once, not at each of the 4 evaluations per step
    if p.ndim != 1:
        raise ValueError("params: one plant parameter set (a mapping of scalars)")

    def f(z: Array, u: Array) -> Array:
        # the generated x' = f(x, u) on the mechanism's backend, the inputs already checked
        return mech._eval("xdot", z, u, p)[0]

    t = np.arange(steps + 1, dtype=np.float64) * step  # k dt, as the C driver's times
    xs = np.empty((steps + 1, 2 * n))
    us = np.empty((steps + 1, len(mech.input_names)))
    for k in range(steps + 1):
        u = np.asarray(controller(float(t[k]), state), dtype=np.float64).reshape(-1)
        xs[k], us[k] = state, u
        if k == steps:
            break
        k1 = f(state, u)
        k2 = f(state + 0.5 * step * k1, u)
        k3 = f(state + 0.5 * step * k2, u)
        k4 = f(state + step * k3, u)
        state = state + (step / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if not np.all(np.isfinite(state)):
            raise ValueError(f"the simulation diverged at t = {t[k + 1]:.6g} s")
    return ControllerRun(t=t, x=xs, u=us)


def joint_torques(model: str | Mechanism, u: ArrayLike) -> Array:
    """The inputs u as torques at every joint, zero at the joints no motor drives.

    Parameters
    ----------
    model : str or Mechanism
    u : array_like (..., m)
        The inputs [N m].

    Returns
    -------
    ndarray (..., n)
        The benchmark's torque columns.
    """
    mech = model if isinstance(model, Mechanism) else mechanism(model)
    inputs = np.asarray(u, dtype=np.float64)
    joints = [j for j in range(mech.dof) if j + 1 not in mech.unactuated_joints]
    out = np.zeros((*inputs.shape[:-1], mech.dof))
    out[..., joints] = inputs
    return out
