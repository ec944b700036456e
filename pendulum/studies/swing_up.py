"""The swing-up controller as a Python object, and a reference RK4 simulation of any controller.

:func:`swingup_controller` tracks an optimised swing-up (:func:`pendulum.studies.trajopt.optimise_swingup`)
with the time-varying LQR (:func:`pendulum.studies.trajopt.tvlqr`) and switches to the LQR at the goal
once the state is in its ellipsoid. It does, once per call, the arithmetic of the C driver's
controllers, so a run in another simulator can be compared with the batch engine's:

- TVLQR: u = sat(u_ref(t) - K(t) (x ⊖ x_ref(t))), the tables x_ref, u_ref, K linearly
  interpolated in t (held at their ends outside the table);
- LQR: u = sat(u_eq - K (x ⊖ x_eq));
- the switch: to the LQR when (x ⊖ x_eq)' S (x ⊖ x_eq) < rho, back to the TVLQR only above
  ``rho_exit`` (without the recovery; default: never), angles wrapped
  (:func:`pendulum.core.linear_design.state_difference`);
- the recovery (``recover``, on by default for the acrobot and the pendubot): a third law, the
  energy-based swing-up through the generated collocated PFL (:class:`PFLEnergyLaw`, the law of
  :mod:`pendulum.studies.energy_swingup` without its start kick), taken when the state leaves the
  LQR's ellipsoid, (x ⊖ x_eq)' S (x ⊖ x_eq) > ``rho_exit``, or when the TVLQR table has ended
  outside it (V >= rho); back to the LQR when V < ``energy_rho``. A run knocked out of the LQR's
  basin (a torque pulse), or one the table misses (a heavier link), swings up again instead of
  tracking a table whose time has passed;
- sat: clipped to |u_j| <= the torque limit.

:meth:`SwingUpController.as_state_feedback` gives the same law as the C driver's
:class:`pendulum.SwitchedController` (run with ``control_period = dt`` and ``tau_max`` the
controller's ``torque_limit``), which the batch engine runs with every effect.

:func:`simulate_controller` is the benchmark's sampled-data loop in Python: RK4 on the generated
forward dynamics at dt, the controller's torque held over each step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar
from pendulum.core.linear_design import state_difference, weight_matrix
from pendulum.core.mechanism import Mechanism, ParamsMapping, mechanism
from pendulum.core.results import Trajectory
from pendulum.core.state_feedback import EnergySwingUpLaw, LQRController, SwitchedController, TVLQRController

if TYPE_CHECKING:  # casadi is imported when a trajectory is optimised, not with pendulum
    from pendulum.studies.trajopt import SwingUpCost, SwingUpTrajectory

Array = NDArray[np.float64]

#: the defaults of :func:`swingup_controller`, per state [q1, q2, qd1, qd2] and per input: a large
#: R keeps the gains, and so the torque's steps (the benchmark's smoothness), small; measured
#: on the rig's acrobot and pendubot (model 1.1), R = 1 scores 0.61 / 0.68, R = 100 0.69 / 0.69
DEFAULT_Q = (10.0, 10.0, 1.0, 1.0)
DEFAULT_R = 100.0

#: the recovery's defaults per rig (:func:`swingup_controller` with ``recover=True``): the energy
#: law's gains kp, kd, ke, the state entry pumped with, the pumping's saturation, whether the PD's
#: error is wrapped, and rho_exit, the level of the LQR's cost-to-go above which it takes over
RECOVERY_DEFAULTS: dict[str, dict[str, Any]] = {
    "acrobot": {
        "energy_kp": 14.49,
        "energy_kd": 8.0,
        "energy_ke": 172.3,
        "energy_pump": "free",
        "energy_pump_limit": 0.879,
        "energy_wrap": True,
        "energy_rho": 517.5,
        "rho_exit": 2498.0,
    },
    "pendubot": {
        "energy_kp": 36.3196,
        "energy_kd": 6.85074,
        "energy_ke": -37.825,
        "energy_pump": "driven",
        "energy_pump_limit": 1.87036,
        "energy_wrap": False,
        "energy_rho": 367.715,
        "rho_exit": 367.715,
    },
}


class PFLEnergyLaw:
    """The energy-based swing-up through collocated PFL: the C driver's third law, in Python.

    u = pfl_torque(x, v, p) with v = -kp e_a - kd qd_a + ke sat((E(x) - E_goal) x[pump_rate]),
    sat the clip to +-pump_limit, e_a the driven joint's angle less the goal's (wrapped or not),
    each step in the order of ``energy_torque`` in simulate_general.h
    (:class:`pendulum.core.state_feedback.EnergySwingUpLaw`).

    Parameters
    ----------
    mech : Mechanism
        The controller's model, one with the generated collocated PFL (acrobot, pendubot).
    params : ndarray (NP,)
        Its parameter vector.
    x_eq : ndarray (2n,)
        The goal (the PD pulls the driven joint to ``x_eq[a]``).
    kp, kd, ke : float
        The gains.
    pump_rate : int
        The state entry the energy error is multiplied by.
    pump_limit : float
        The saturation of the pumping term.
    wrap : bool
        Whether the PD's angle error is wrapped to (-pi, pi].
    rho : float
        The level of the LQR's cost-to-go below which the LQR takes over from this law.

    Raises
    ------
    ValueError
        A model without one free and one driven joint, or without the generated collocated PFL.
    """

    def __init__(
        self,
        *,
        mech: Mechanism,
        params: Array,
        x_eq: Array,
        kp: float,
        kd: float,
        ke: float,
        pump_rate: int,
        pump_limit: float,
        wrap: bool,
        rho: float,
    ) -> None:
        if len(mech.unactuated_joints) != 1 or mech.dof != 2 or len(mech.input_names) != 1:
            raise ValueError(
                f"model: the energy law needs two joints, one of them free; {mech.name} has "
                f"{mech.dof} joints, free joints {list(mech.unactuated_joints)}"
            )
        try:
            goal = mech._eval("goal_energy", params)[0]
        except (KeyError, ValueError, AttributeError) as error:
            raise ValueError(f"model: {mech.name} has no generated collocated PFL ({error})") from None
        (free,) = mech.unactuated_joints
        self.mech, self.p, self.x_eq = mech, params, x_eq
        self.dof, self.driven, self.free = mech.dof, 2 - free, free - 1  # 0-based
        self.kp, self.kd, self.ke = kp, kd, ke
        self.pump_rate, self.pump_limit, self.wrap = pump_rate, pump_limit, wrap
        self.rho = rho
        self.goal_energy = float(goal[0])

    def energy_error(self, x: ArrayLike) -> float:
        """E(x) - E_goal [J] on the law's model.

        Parameters
        ----------
        x : array_like (2n,)
            The state.

        Returns
        -------
        float
        """
        state = np.asarray(x, dtype=np.float64)
        return float(self.mech._eval("energy", state, self.p)[0][2]) - self.goal_energy

    def acceleration(self, x: Array) -> float:
        """v [rad/s^2], the driven joint's commanded acceleration at x.

        Parameters
        ----------
        x : ndarray (2n,)
            The state.

        Returns
        -------
        float
        """
        a, n = self.driven, self.dof
        pumping = min(max(self.energy_error(x) * x[self.pump_rate], -self.pump_limit), self.pump_limit)
        error = state_difference(x, self.x_eq, n)[a] if self.wrap else x[a] - self.x_eq[a]
        return -self.kp * error - self.kd * x[n + a] + self.ke * pumping

    def torque(self, x: Array, v: float | None = None) -> Array:
        """The PFL torque (m,) that gives the driven joint the acceleration v (default the law's).

        Parameters
        ----------
        x : ndarray (2n,)
            The state.
        v : float, optional
            The acceleration [rad/s^2].

        Returns
        -------
        ndarray (m,)
        """
        accel = self.acceleration(x) if v is None else v
        return self.mech._eval("pfl_torque", x, np.array([accel]), self.p)[0].reshape(-1)

    def as_law(self) -> EnergySwingUpLaw:
        """The same law for the C driver (``SwitchedController.recover``).

        Returns
        -------
        EnergySwingUpLaw
        """
        return EnergySwingUpLaw(
            params=self.p,
            driven=self.driven,
            kp=self.kp,
            kd=self.kd,
            ke=self.ke,
            pump_rate=self.pump_rate,
            pump_limit=self.pump_limit,
            wrap=self.wrap,
            rho=self.rho,
        )


class SwingUpController:
    """The controller u = c(t, x): TVLQR along tables, then the LQR at the goal.

    Built by :func:`swingup_controller` (see the module :mod:`pendulum.studies.swing_up` for the
    laws); call it as ``controller(t, x)`` and ``reset()`` it before each run. After a call,
    ``mode`` is ``"tvlqr"``, ``"lqr"`` or ``"energy"`` (the recovery) and ``switched_at`` the time
    of the first switch to the LQR (None before).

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
        And back to the TVLQR (the recovery, with one) above this (>= rho; inf: never).
    torque_limit : ndarray (m,)
        |u_j| bounds [N m].
    recover : PFLEnergyLaw, optional
        The recovery: the law above ``rho_exit``, and once the table has ended outside the
        ellipsoid; None: none.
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
        recover: PFLEnergyLaw | None = None,
    ) -> None:
        self.dof = dof
        self.recover = recover
        self.t, self.x_ref, self.u_ref, self.K = t, x_ref, u_ref, K
        self.x_eq, self.u_eq, self.K_eq, self.S_eq = x_eq, u_eq, K_eq, S_eq
        self.rho, self.rho_exit = rho, rho_exit
        self.torque_limit = torque_limit
        self.reset()

    def as_state_feedback(self) -> SwitchedController:
        """The same law as the C driver's controller, for ``control=`` of ``Mechanism.simulate``.

        Run it with ``control_period = dt`` (decided and held once per step, as this object is
        called) and ``tau_max = self.torque_limit`` (the clip; the SwitchedController has none of
        its own): the trajectory is then this object's under :func:`simulate_controller` to
        rounding (measured 1e-13 on the rigs' 10 s swing-ups).

        Returns
        -------
        SwitchedController
            The TVLQR tables, the LQR at the goal, S_eq, rho and rho_exit (None when infinite:
            the switch latches), and the recovery's energy law (``recover``) if there is one.
        """
        return SwitchedController(
            swing_up=TVLQRController(t=self.t, x_ref=self.x_ref, u_ref=self.u_ref, K=self.K),
            stabilise=LQRController(K=self.K_eq, x_eq=self.x_eq, u_eq=self.u_eq),
            S=self.S_eq,
            rho=self.rho,
            rho_out=None if math.isinf(self.rho_exit) else self.rho_exit,
            recover=None if self.recover is None else self.recover.as_law(),
        )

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
        e = state_difference(x, self.x_eq, self.dof).tolist()
        # summed in the C driver's order (choose_law of simulate_general.h): the same bits
        return _ordered_dot(e, [_ordered_dot(row, e) for row in self.S_eq.tolist()])

    def __call__(self, t: float, x: ArrayLike) -> Array:
        state = np.asarray(x, dtype=np.float64)
        level = self.level(state)
        # the order of choose_law in simulate_general.h
        if (self.mode == "tvlqr" and level < self.rho) or (
            self.mode == "energy" and self.recover is not None and level < self.recover.rho
        ):
            self.mode = "lqr"
            if self.switched_at is None:
                self.switched_at = float(t)
        elif self.mode == "lqr" and level > self.rho_exit:
            self.mode = "tvlqr" if self.recover is None else "energy"
        elif self.mode == "tvlqr" and self.recover is not None and t >= self.t[-1]:
            self.mode = "energy"  # the table has ended outside the ellipsoid
        if self.mode == "energy":
            assert self.recover is not None
            u = self.recover.torque(state)
        elif self.mode == "lqr":
            u = _feedback(self.u_eq, self.K_eq, state_difference(state, self.x_eq, self.dof))
        else:
            x_ref, u_ref, K = self._table(float(t))
            u = _feedback(u_ref, K, state_difference(state, x_ref, self.dof))
        return np.clip(u, -self.torque_limit, self.torque_limit)


def _feedback(u_ref: Array, K: Array, e: Array) -> Array:
    """u_ref - K e, each row's sum in the C driver's order (feedback_torque of simulate_general.h),
    so that this controller and the driver's agree to the last bit, not only to rounding."""
    error = e.tolist()
    return np.array([u_ref[m] - _ordered_dot(row, error) for m, row in enumerate(np.asarray(K).tolist())])


def _ordered_dot(a: list[float], b: list[float]) -> float:
    """sum_i a_i b_i accumulated from i = 0 on, as the C driver's loops do (np.dot may pair terms)."""
    s = 0.0
    for x, y in zip(a, b):
        s += x * y
    return s


def swingup_controller(
    model: str | Mechanism,
    *,
    trajectory: SwingUpTrajectory | None = None,
    Q: ArrayLike = DEFAULT_Q,
    R: ArrayLike = DEFAULT_R,
    Q_eq: ArrayLike | None = None,
    R_eq: ArrayLike | None = None,
    rho: float = 1.0,
    rho_exit: float | None = None,
    params: ParamsMapping = None,
    cost: SwingUpCost | None = None,
    torque_limit: ArrayLike | None = None,
    table_dt: float | None = None,
    recover: bool | None = None,
    energy_kp: float | None = None,
    energy_kd: float | None = None,
    energy_ke: float | None = None,
    energy_pump: str | None = None,
    energy_pump_limit: float | None = None,
    energy_wrap: bool | None = None,
    energy_rho: float | None = None,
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
        And back to the TVLQR (with ``recover``, to the energy law) above this (>= rho; default
        never without the recovery, :data:`RECOVERY_DEFAULTS` with it).
    params : mapping, optional
        The controller's model parameters (the trajectory's when it is given).
    cost : SwingUpCost, optional
        The trajectory's cost weights when it is optimised here.
    torque_limit : array_like (m,), optional
        |u_j| bounds [N m]; default the model's torque-limit parameters.
    table_dt : float, optional
        The TVLQR tables' spacing [s]; default the trajectory's nodes.
    recover : bool, optional
        Add the recovery: the energy law through the collocated PFL above ``rho_exit`` and once
        the table has ended outside the ellipsoid (a model with the collocated PFL derived).
        Default: on for the models of :data:`RECOVERY_DEFAULTS` (the acrobot and the pendubot,
        where it lifts the benchmark's robustness score), off for the others.
    energy_kp, energy_kd : float, optional
        The recovery's PD gains on the driven joint [1/s^2], [1/s], >= 0.
    energy_ke : float, optional
        Its pumping gain [rad/s^2].
    energy_pump : {"free", "driven"}, optional
        Which joint's rate the energy error is multiplied by.
    energy_pump_limit : float, optional
        The saturation of that product [J rad/s], > 0.
    energy_wrap : bool, optional
        Whether the PD's angle error is wrapped.
    energy_rho : float, optional
        The level of V below which the LQR takes over from the energy law (> 0, <= rho_exit;
        the default is lowered to rho_exit when that is below it).
        Each ``energy_*`` left None takes the model's
        :data:`RECOVERY_DEFAULTS`; without the recovery they must stay None.

    Returns
    -------
    SwingUpController
        Call ``reset()`` before each run.

    Raises
    ------
    ValueError
        A trajectory of another model, rho not > 0 or rho_exit < rho, invalid weights or
        table_dt; ``recover`` on a model without the collocated PFL, energy gains without
        ``recover`` or invalid ones.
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
    energy = {
        "energy_kp": energy_kp,
        "energy_kd": energy_kd,
        "energy_ke": energy_ke,
        "energy_pump": energy_pump,
        "energy_pump_limit": energy_pump_limit,
        "energy_wrap": energy_wrap,
        "energy_rho": energy_rho,
    }
    if recover is None:
        recover = mech.name in RECOVERY_DEFAULTS
    if not recover and any(value is not None for value in energy.values()):
        given = [name for name, value in energy.items() if value is not None]
        raise ValueError(f"{given}: the energy law's gains are the recovery's: give recover=True")
    defaults = RECOVERY_DEFAULTS.get(mech.name, {}) if recover else {}
    if rho_exit is None:
        rho_exit = defaults.get("rho_exit", math.inf)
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
    law = _recovery(mech, trajectory.params, x_eq, energy, defaults, exit_level) if recover else None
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
        recover=law,
    )


def _recovery(
    mech: Mechanism,
    params: Array,
    x_eq: Array,
    given: dict[str, Any],
    defaults: dict[str, Any],
    rho_exit: float,
) -> PFLEnergyLaw:
    """The recovery's energy law of ``swingup_controller``'s ``energy_*`` arguments."""
    missing = [name for name, value in given.items() if value is None and name not in defaults]
    if missing:
        raise ValueError(f"{missing}: {mech.name} has no recovery defaults, give every one")
    chosen = {name: defaults[name] if value is None else value for name, value in given.items()}
    gains = {name: finite_scalar(name, chosen[name]) for name in ("energy_kp", "energy_kd", "energy_ke")}
    for name in ("energy_kp", "energy_kd"):
        if not gains[name] >= 0:
            raise ValueError(f"{name} must be >= 0, got {gains[name]}")
    limit = finite_scalar("energy_pump_limit", chosen["energy_pump_limit"])
    if not limit > 0:
        raise ValueError(f"energy_pump_limit must be > 0, got {limit}")
    # a default level never above a rho_exit the caller chose: the hysteresis stays
    level = (
        min(float(defaults["energy_rho"]), rho_exit)
        if given["energy_rho"] is None and "energy_rho" in defaults
        else finite_scalar("energy_rho", chosen["energy_rho"])
    )
    if not 0 < level <= rho_exit:
        raise ValueError(f"energy_rho must be > 0 and <= rho_exit = {rho_exit:g}, got {level:g}")
    pump = chosen["energy_pump"]
    if pump not in ("driven", "free"):
        raise ValueError(f"energy_pump must be 'driven' or 'free', got {pump!r}")
    if not isinstance(chosen["energy_wrap"], (bool, np.bool_)):
        raise ValueError(f"energy_wrap must be True or False, got {chosen['energy_wrap']!r}")
    if len(mech.unactuated_joints) != 1 or mech.dof != 2:
        raise ValueError(f"recover: the energy law needs two joints, one of them free; {mech.name} has not")
    (free,) = mech.unactuated_joints
    joint = (2 - free) if pump == "driven" else free - 1  # 0-based
    return PFLEnergyLaw(
        mech=mech,
        params=np.asarray(params, dtype=np.float64),
        x_eq=x_eq,
        kp=gains["energy_kp"],
        kd=gains["energy_kd"],
        ke=gains["energy_ke"],
        pump_rate=mech.dof + joint,
        pump_limit=limit,
        wrap=bool(chosen["energy_wrap"]),
        rho=level,
    )


def simulate_controller(
    model: str | Mechanism,
    controller: Callable[[float, Array], ArrayLike],
    *,
    x0: ArrayLike | None = None,
    t_final: float = 10.0,
    dt: float = 0.002,
    params: ParamsMapping = None,
) -> Trajectory:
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
    Trajectory
        Every step k = 0 .. steps at t_k = k dt: ``q``, ``dq`` and ``tau`` the controller's
        input there (the last computed at the final state), as the C driver records a
        state-feedback run; no reference (``q_d`` and its derivatives zero, so the error metrics
        are of q itself).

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
    start = state.copy()
    p = mech.params(params)  # checked once, not at each of the 4 evaluations per step
    if p.ndim != 1:
        raise ValueError("params: one plant parameter set (a mapping of scalars)")

    # the generated x' = f(x, u) from its parameter constants, prepared once, as the C driver
    # evaluates it: on the C backend a step is then bitwise the driver's (xdot from p directly
    # rounds differently, ~1e-16 a step, grown to ~1e-12 over a swing-up)
    consts = mech._eval("xdot_prepare", p)[0]

    def f(z: Array, u: Array) -> Array:
        return mech._eval("xdot_prepared", z, u, consts)[0]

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
    q, dq = xs[:, :n], xs[:, n:]
    zero = np.zeros_like(q)
    # the driver's metrics with no reference: e = -q, the trapezoid rule over the steps
    weights = np.full(steps + 1, step)
    weights[[0, -1]] *= 0.5
    rms = math.sqrt(float(np.sum(weights * np.sum(q**2, axis=1))) / horizon)
    after = min(5.0, horizon)
    late = t >= after - 1e-9 * step
    return Trajectory(
        t=t,
        q=q,
        dq=dq,
        tau=us,
        q_d=zero,
        dq_d=zero.copy(),
        ddq_d=zero.copy(),
        rms_error=rms,
        max_abs_error_after=float(np.max(np.abs(q[late]))) if late.any() else math.nan,
        max_abs_torque=float(np.max(np.abs(us))),
        metric_after=after,
        model=mech.name,
        info={"dt": step, "t_final": horizon, "x0": start.tolist(), "simulator": "simulate_controller"},
    )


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
