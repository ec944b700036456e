"""Energy-based swing-up of an acrobot or a pendubot through collocated PFL, then the LQR at the top.

The generated collocated partial feedback linearisation (``pfl_torque``, derived in the source
checkout's ``derive/designs/collocated_pfl.py``) turns the driven joint a into a double integrator,
qdd_a = v. The outer law chooses v (Spong's energy pumping, a PD on the driven joint plus a
saturated energy term):

    v = -kp e_a - kd qd_a + ke sat(Ẽ w),     Ẽ = E(x) - E_goal,

with e_a the driven joint's angle less its angle at the goal, sat(z) = min(max(z, -1), 1) (z in
J rad/s) and w the rate the energy is pumped with:

- the acrobot (elbow driven): w = qd_1, the free shoulder's rate (Spong, "The swing up control
  problem for the acrobot", 1995): the elbow is swung in phase with the shoulder while the energy
  is short, the PD keeping the elbow near straight;
- the pendubot (shoulder driven): w = qd_1, the driven shoulder's own rate: the motor's power is
  qd_1 tau (no friction), so with ke < 0 and Ẽ < 0 the pumping term accelerates the shoulder the
  way it already turns and E rises; the PD pulls the shoulder to the upright (Fantoni, Lozano and
  Spong's energy law for the pendubot has the same structure).

The pendubot's PD acts on the shoulder's angle itself (``wrap`` False): wrapped, its error would
jump by 2 pi kp where the shoulder passes the bottom it starts from, a step in the torque the
benchmark's smoothness criterion punishes; the acrobot's acts on the elbow's wrapped angle (the
elbow, flung round, is pulled to the nearest straight configuration). At rest hanging down the
acrobot's law is at an equilibrium (every term vanishes), so its run starts with a kick: a half
sine v = kick sin(pi t / kick_time) for t < kick_time.

The torque is clipped to the limit; once (x ⊖ x_eq)' S (x ⊖ x_eq) < rho the LQR about the upright
takes over, u = u_eq - K (x ⊖ x_eq) (:meth:`pendulum.Mechanism.lqr`), as the TVLQR swing-up's
switch does (:mod:`pendulum.studies.swing_up`), and stays on; with ``blend`` > 0 the step
between the two laws' torques at the switch, d, fades out, u = u_LQR + d exp(-(t - t_s) / blend)
(a torque step is again what the smoothness criterion punishes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar
from pendulum.core.linear_design import state_difference, weight_matrix
from pendulum.core.mechanism import Mechanism, ParamsMapping, mechanism
from pendulum.core.state_feedback import LQRController, SwitchedController
from pendulum.studies.benchmark_scores import GOAL
from pendulum.studies.swing_up import DEFAULT_Q, DEFAULT_R, PFLEnergyLaw, _feedback, _ordered_dot

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EnergyGains:
    """The outer law's gains (see :mod:`pendulum.studies.energy_swingup`).

    Attributes
    ----------
    kp : float
        Stiffness of the driven joint's PD [1/s^2].
    kd : float
        Its damping [1/s].
    ke : float
        The pumping gain [rad/s^2] on sat(Ẽ w).
    pump : str
        ``"driven"`` (w = the driven joint's rate) or ``"free"`` (the free joint's).
    kick : float
        The driven joint's acceleration at the start [rad/s^2].
    kick_time : float
        How long the kick lasts [s].
    rho : float
        The switch's level of the LQR's cost-to-go.
    blend : float
        The time constant the torque step at the switch fades with [s] (0: none).
    wrap : bool
        Whether the PD's angle error is wrapped to (-pi, pi].
    """

    kp: float
    kd: float
    ke: float
    pump: str
    kick: float
    kick_time: float
    rho: float
    blend: float
    wrap: bool


#: the gains tuned (by hand and a small grid) on the rig's model 1.1 at the 6 N m limit
DEFAULT_GAINS: dict[str, EnergyGains] = {
    "acrobot": EnergyGains(
        kp=7.172, kd=9.076, ke=90.31, pump="free", kick=40.0, kick_time=0.1, rho=125.7, blend=0.3, wrap=True
    ),
    "pendubot": EnergyGains(
        kp=37.64,
        kd=4.488,
        ke=-5.75,
        pump="driven",
        kick=0.0,
        kick_time=0.0,
        rho=21.7,
        blend=0.422,
        wrap=False,
    ),
}


class EnergySwingUpController:
    """The controller u = c(t, x): energy pumping through collocated PFL, then the LQR at the top.

    Built by :func:`energy_swingup_controller`; call it as ``controller(t, x)`` and ``reset()`` it
    before each run. After a call, ``mode`` is ``"energy"`` or ``"lqr"`` and ``switched_at`` the
    time of the switch (None before).

    Parameters
    ----------
    mech : Mechanism
        The controller's model (its generated ``pfl_torque`` and ``energy``).
    params : ndarray
        The controller's parameter vector.
    gains : EnergyGains
        The outer law's gains.
    x_eq, u_eq : ndarray
        The goal (2n,) and the input that holds it (m,).
    K_eq, S_eq : ndarray
        The goal LQR's gain (m, 2n) and Riccati solution (2n, 2n).
    torque_limit : ndarray (m,)
        |u_j| bounds [N m].
    """

    def __init__(
        self,
        *,
        mech: Mechanism,
        params: Array,
        gains: EnergyGains,
        x_eq: Array,
        u_eq: Array,
        K_eq: Array,
        S_eq: Array,
        torque_limit: Array,
    ) -> None:
        (free,) = mech.unactuated_joints
        self.mech, self.p, self.gains = mech, params, gains
        self.dof = mech.dof
        self.free, self.driven = free - 1, 2 - free  # 0-based
        self.x_eq, self.u_eq, self.K_eq, self.S_eq = x_eq, u_eq, K_eq, S_eq
        self.torque_limit = torque_limit
        # the outer law without its kick: the C driver's energy law (swing_up.PFLEnergyLaw)
        self.law = PFLEnergyLaw(
            mech=mech,
            params=params,
            x_eq=x_eq,
            kp=gains.kp,
            kd=gains.kd,
            ke=gains.ke,
            pump_rate=self.dof + (self.driven if gains.pump == "driven" else self.free),
            pump_limit=1.0,
            wrap=gains.wrap,
            rho=gains.rho,
        )
        self.goal_energy = self.law.goal_energy
        self.reset()

    def as_state_feedback(self) -> SwitchedController:
        """The energy law then the LQR, for the C driver (``control=`` of ``Mechanism.simulate``).

        Without the start kick and the blend: the same run as this object's under
        :func:`pendulum.studies.swing_up.simulate_controller` when ``kick_time`` and ``blend``
        are 0 (run it with ``control_period = dt`` and ``tau_max = self.torque_limit``); from rest
        the acrobot's law, at an equilibrium, then stays at rest.

        Returns
        -------
        SwitchedController
            No table: the energy law (``recover``) from the start, the LQR once V < rho, latched.
        """
        return SwitchedController(
            swing_up=None,
            stabilise=LQRController(K=self.K_eq, x_eq=self.x_eq, u_eq=self.u_eq),
            S=self.S_eq,
            rho=self.gains.rho,
            recover=self.law.as_law(),
        )

    def reset(self) -> None:
        """Back to the energy law, as at the start of a run."""
        self.mode = "energy"
        self.switched_at: float | None = None
        self._step = np.zeros(len(self.torque_limit))  # the torque step at the switch

    def energy_error(self, x: ArrayLike) -> float:
        """Ẽ = E(x) - E_goal [J], on the controller's model.

        Parameters
        ----------
        x : array_like (2n,)
            The state.

        Returns
        -------
        float
        """
        return self.law.energy_error(x)

    def level(self, x: ArrayLike) -> float:
        """The LQR's cost-to-go (x ⊖ x_eq)' S (x ⊖ x_eq), angles wrapped.

        Parameters
        ----------
        x : array_like (2n,)
            The state.

        Returns
        -------
        float
        """
        e = state_difference(x, self.x_eq, self.dof).tolist()
        # summed in the C driver's order (choose_law of simulate_general.h), as SwingUpController's
        return _ordered_dot(e, [_ordered_dot(row, e) for row in self.S_eq.tolist()])

    def acceleration(self, t: float, x: Array) -> float:
        """The outer law's v [rad/s^2] at (t, x).

        Parameters
        ----------
        t : float
            The time [s].
        x : ndarray (2n,)
            The state.

        Returns
        -------
        float
        """
        g = self.gains
        if t < g.kick_time:
            return g.kick * math.sin(math.pi * t / g.kick_time)
        return self.law.acceleration(x)

    def _limited(self, u: Array) -> Array:
        return np.clip(u, -self.torque_limit, self.torque_limit)

    def _swing(self, t: float, x: Array) -> Array:
        return self._limited(self.law.torque(x, self.acceleration(t, x)))

    def _lqr(self, x: Array) -> Array:
        return self._limited(_feedback(self.u_eq, self.K_eq, state_difference(x, self.x_eq, self.dof)))

    def __call__(self, t: float, x: ArrayLike, *reference: ArrayLike) -> Array:
        # reference: the x_ref, a_ref Mechanism.simulate passes a callable, unused by a swing-up
        state, now = np.asarray(x, dtype=np.float64), float(t)
        if self.mode == "energy" and self.level(state) < self.gains.rho:
            self.mode, self.switched_at = "lqr", now
            if self.gains.blend > 0:
                self._step = self._swing(now, state) - self._lqr(state)
        if self.mode == "energy":
            return self._swing(now, state)
        u = self._lqr(state)
        if self.gains.blend > 0 and self.switched_at is not None:
            u = self._limited(u + self._step * math.exp(-(now - self.switched_at) / self.gains.blend))
        return u


def energy_swingup_controller(
    model: str | Mechanism,
    *,
    kp: float | None = None,
    kd: float | None = None,
    ke: float | None = None,
    pump: str | None = None,
    kick: float | None = None,
    kick_time: float | None = None,
    rho: float | None = None,
    blend: float | None = None,
    wrap: bool | None = None,
    Q: ArrayLike = DEFAULT_Q,
    R: ArrayLike = DEFAULT_R,
    torque_limit: ArrayLike | None = None,
    params: ParamsMapping = None,
) -> EnergySwingUpController:
    """Energy-based swing-up through collocated PFL with the switch to the LQR at the top.

    The law is the module's (:mod:`pendulum.studies.energy_swingup`); every gain left None takes
    the model's default (:data:`DEFAULT_GAINS`, tuned on the rig's model 1.1).

    Parameters
    ----------
    model : str or Mechanism
        ``"acrobot"``, ``"pendubot"`` or another model with one motor and one free joint whose
        collocated PFL was derived (the controller's model).
    kp, kd : float, optional
        The driven joint's PD gains [1/s^2], [1/s], >= 0.
    ke : float, optional
        The pumping gain [rad/s^2] on sat(Ẽ w).
    pump : {"driven", "free"}, optional
        Which joint's rate w pumps the energy.
    kick, kick_time : float, optional
        The starting acceleration [rad/s^2] and how long it lasts [s], >= 0.
    rho : float, optional
        Switch to the LQR when (x ⊖ x_eq)' S (x ⊖ x_eq) < rho, > 0.
    blend : float, optional
        The time constant the torque step at the switch fades with [s], >= 0 (0: none).
    wrap : bool, optional
        Whether the PD's angle error is wrapped to (-pi, pi].
    Q, R : array_like, optional
        The goal LQR's weights, Q >= 0, R > 0.
    torque_limit : array_like (m,), optional
        |u_j| bounds [N m]; default the model's torque-limit parameters.
    params : mapping, optional
        The controller's model parameters; default the model's defaults.

    Returns
    -------
    EnergySwingUpController
        Call ``reset()`` before each run.

    Raises
    ------
    ValueError
        A model without the collocated PFL (fully actuated, or no such design derived); a gain
        not finite, kp, kd, kick_time, blend < 0, rho not > 0, pump not "driven" or "free"; bad
        weights, torque limits or params.
    """
    mech = model if isinstance(model, Mechanism) else mechanism(model)
    if len(mech.unactuated_joints) != 1 or mech.dof != 2 or len(mech.input_names) != 1:
        raise ValueError(
            f"model: the energy swing-up needs two joints, one of them free; {mech.name} has "
            f"{mech.dof} joints, free joints {list(mech.unactuated_joints)}"
        )
    given = {
        "kp": kp,
        "kd": kd,
        "ke": ke,
        "pump": pump,
        "kick": kick,
        "kick_time": kick_time,
        "rho": rho,
        "blend": blend,
        "wrap": wrap,
    }
    base = DEFAULT_GAINS.get(mech.name)
    if base is None and any(value is None for value in given.values()):
        missing = [name for name, value in given.items() if value is None]
        raise ValueError(f"{missing}: {mech.name} has no default gains, give every one")
    chosen = {name: getattr(base, name) if value is None else value for name, value in given.items()}
    way, wrapped = chosen.pop("pump"), bool(chosen.pop("wrap"))
    values = {name: finite_scalar(name, value) for name, value in chosen.items()}
    for name in ("kp", "kd", "kick_time", "blend"):
        if not values[name] >= 0:
            raise ValueError(f"{name} must be >= 0, got {values[name]}")
    if not values["rho"] > 0:
        raise ValueError(f"rho must be > 0, got {values['rho']}")
    if way not in ("driven", "free"):
        raise ValueError(f"pump must be 'driven' or 'free', got {pump!r}")
    gains = EnergyGains(pump=way, wrap=wrapped, **values)
    p = mech.params(params)
    if p.ndim != 1:
        raise ValueError("params: one parameter set (a mapping of scalars)")
    if torque_limit is None:
        limits = mech.torque_limits(params)
        limit = np.full(1, np.inf) if limits is None else np.asarray(limits, dtype=np.float64).reshape(1)
    else:
        limit = finite_array("torque_limit", torque_limit, 1).reshape(1)
    if not np.all(limit > 0):
        raise ValueError(f"torque_limit must be > 0, got {limit}")
    n2 = 2 * mech.dof
    x_eq = np.array(GOAL)
    u_eq = np.zeros(1)
    values_p = {k: float(v) for k, v in zip(mech.parameter_names, p)}
    K_eq, S_eq, _ = mech.lqr(
        weight_matrix("Q", Q, n2, definite=False),
        weight_matrix("R", R, 1, definite=True),
        x_eq=x_eq,
        u_eq=u_eq,
        params=values_p,
    )
    return EnergySwingUpController(
        mech=mech, params=p, gains=gains, x_eq=x_eq, u_eq=u_eq, K_eq=K_eq, S_eq=S_eq, torque_limit=limit
    )
