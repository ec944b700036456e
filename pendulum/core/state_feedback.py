"""Full-state feedback controllers run by the C driver, for any model (actuated or not).

Each is a small description, given as ``controller=`` of :meth:`pendulum.Mechanism.simulate` and
:meth:`~pendulum.Mechanism.simulate_batch`; the driver (``pendulum/_csrc/simulate_general.h``)
evaluates it over the plant's generated dynamics, with every effect of the batch engine. With dx
the measured state minus the reference, each angle's difference wrapped into (-pi, pi]:

- :class:`LQRController`: u = sat(u_eq - K dx) about an equilibrium x_eq;
- :class:`TVLQRController`: u = sat(u_ref(t) - K(t) dx) along tables linearly interpolated in t
  (the first knot held before it, the last after it, or the ``final`` LQR after it);
- :class:`SwitchedController`: a TVLQR swing-up that hands over to an LQR when
  dx' S dx < rho about x_eq (back when it exceeds ``rho_out``; latched by default), optionally
  with a third law, :class:`EnergySwingUpLaw` (``recover``): the energy-based swing-up through the
  generated collocated PFL, taken when the state leaves the LQR's ellipsoid (V > ``rho_out``) or
  the table ends outside it, so that a run knocked out of the LQR's basin swings up again.

The law is chosen at each control update (each step start in continuous control, each sample
with ``control_period``) and kept to the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar, one_row, strictly_increasing

Array = NDArray[np.float64]


def _wrap_mask(wrap: object, dof: int) -> NDArray[np.int64]:
    if isinstance(wrap, (bool, np.bool_)):
        return np.full(dof, int(bool(wrap)), dtype=np.int64)
    mask = np.asarray(wrap)
    if mask.shape != (dof,) or mask.dtype.kind not in "bui":
        raise ValueError(f"wrap must be True, False or {dof} booleans (one per coordinate), got {wrap!r}")
    return mask.astype(bool).astype(np.int64)


@dataclass(frozen=True)
class LQRController:
    """The state feedback u = sat(u_eq - K (x - x_eq)), the angles of x - x_eq wrapped.

    Given as ``control=`` to :meth:`pendulum.Mechanism.simulate` or ``simulate_batch``, for any
    model, actuated or not (see :meth:`pendulum.Mechanism.lqr` for K).

    Parameters
    ----------
    K : array_like (NU, 2 NQ) or (N, NU, 2 NQ)
        The gain, or one per trajectory.
    x_eq : array_like (2 NQ,) or (N, 2 NQ)
        The state regulated to.
    u_eq : array_like (NU,) or (N, NU), optional
        The input that holds x_eq; default 0 (an equilibrium at rest with no torque).
    wrap : bool or sequence of bool, optional
        Which coordinates are angles, wrapped to (-pi, pi] in x - x_eq (True: all).
    """

    K: ArrayLike
    x_eq: ArrayLike
    u_eq: ArrayLike | None = None
    wrap: object = True


@dataclass(frozen=True)
class TVLQRController:
    """The time-varying feedback u = sat(u_ref(t) - K(t) (x - x_ref(t))), shared by every trajectory.

    The knots are linearly interpolated in t; after ``t[-1]`` the last knot holds, or ``final``
    takes over.

    Parameters
    ----------
    t : array_like (T,)
        The knot times [s], strictly increasing.
    x_ref : array_like (T, 2 NQ)
        The reference states.
    u_ref : array_like (T, NU)
        The feedforward inputs ((T,) with one input).
    K : array_like (T, NU, 2 NQ)
        The gains.
    final : LQRController, optional
        The law after ``t[-1]``.
    wrap : bool or sequence of bool, optional
        Which coordinates are angles (True: all).
    """

    t: ArrayLike
    x_ref: ArrayLike
    u_ref: ArrayLike
    K: ArrayLike
    final: LQRController | None = None
    wrap: object = True


@dataclass(frozen=True)
class EnergySwingUpLaw:
    """The energy-based swing-up through collocated PFL, as a law of the C driver.

    The torque is the generated ``pfl_torque(x, v, p)`` (an acrobot's or a pendubot's: the models
    with the collocated PFL derived) that makes the driven coordinate a accelerate at

        v = -kp e_a - kd qd_a + ke sat((E(x) - E_goal) x[pump_rate]),

    e_a = q_a - x_eq[a] (wrapped into (-pi, pi] with ``wrap``), x_eq the LQR's goal, sat the clip
    to +-``pump_limit``, E the generated total energy and E_goal the goal's
    (``goal_energy``), all on the parameters ``params`` (:mod:`pendulum.studies.energy_swingup`).

    Parameters
    ----------
    params : array_like (NP,) or (N, NP)
        The law's model parameters in the model's order (``Mechanism.params``), or one row per
        trajectory: the controller's model, whatever the plant.
    driven : int
        a, the driven coordinate (0-based).
    kp, kd : float
        The driven joint's PD gains [1/s^2], [1/s], >= 0.
    ke : float
        The pumping gain [rad/s^2].
    pump_rate : int
        The state entry w the energy error is multiplied by (0-based, of x = [q, qd]).
    pump_limit : float, optional
        The saturation of (E - E_goal) w [J rad/s], > 0.
    wrap : bool, optional
        Whether e_a is wrapped.
    rho : float, optional
        The level of V below which the LQR takes over from this law (> 0, <= the controller's
        ``rho_out``); None: the controller's ``rho``.
    """

    params: ArrayLike
    driven: int
    kp: float
    kd: float
    ke: float
    pump_rate: int
    pump_limit: float = 1.0
    wrap: bool = True
    rho: float | None = None


@dataclass(frozen=True)
class SwitchedController:
    """A swing-up that hands over to a stabilising LQR inside its region of attraction.

    ``swing_up`` acts until V = (x - x_eq)' S (x - x_eq) < ``rho`` about the ``stabilise`` law's
    x_eq, then that law; back to the swing-up when V > ``rho_out``.

    Parameters
    ----------
    swing_up : TVLQRController or None
        The law away from the equilibrium (None: ``recover`` from the start).
    stabilise : LQRController
        The law near it.
    S : array_like (2 NQ, 2 NQ) or (N, 2 NQ, 2 NQ)
        The weight of V (e.g. the Riccati solution of the LQR).
    rho : float
        The level of V below which ``stabilise`` takes over.
    rho_out : float, optional
        The level (>= rho) above which the swing-up (or ``recover``) takes over again; None:
        never (the switch latches).
    recover : EnergySwingUpLaw, optional
        The third law: taken instead of the table when V > ``rho_out``, and from the table once
        its last knot has passed with V >= rho; the LQR again when V < its ``rho``. Only for models whose
        generated code has the collocated PFL (refused elsewhere). None: two laws, as without it.
    """

    swing_up: TVLQRController | None
    stabilise: LQRController
    S: ArrayLike
    rho: float
    rho_out: float | None = None
    recover: EnergySwingUpLaw | None = None


StateFeedback = LQRController | TVLQRController | SwitchedController


@dataclass(frozen=True)
class EnergyRows:
    """An :class:`EnergySwingUpLaw` as the driver reads it (``sim_feedback``'s energy fields)."""

    p: Array  # (R, NP)
    driven: int
    kp: float
    kd: float
    ke: float
    pump_rate: int
    pump_limit: float
    wrap: bool
    rho: float  # the level that hands over to the LQR


@dataclass(frozen=True)
class Feedback:
    """A controller as the driver's rows (``sim_feedback`` of simulate.h); one row broadcasts."""

    lqr: Array | None  # (R, 2 NQ + NU + NU 2 NQ)
    table: Array | None  # (R, knots (1 + 2 NQ + NU + NU 2 NQ))
    knots: int
    S: Array | None  # (R, (2 NQ)^2)
    rho: float = 0.0
    rho_out: float = math.inf
    lqr_after_table: bool = False
    wrap: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    energy: EnergyRows | None = None  # the third law, or None (off)

    def arrays(self) -> dict[str, Array]:
        energy_p = None if self.energy is None else self.energy.p
        named = (("lqr", self.lqr), ("table", self.table), ("S", self.S), ("energy_p", energy_p))
        return {name: a for name, a in named if a is not None}

    def rows(self, piece: slice) -> Feedback:
        """The rows of trajectories ``piece`` (one row stays one row)."""

        def cut(a: Array | None) -> Array | None:
            return a if a is None or len(a) == 1 else a[piece]

        energy = (
            None
            if self.energy is None
            else replace(
                self.energy, p=self.energy.p[:1] if len(self.energy.p) == 1 else self.energy.p[piece]
            )
        )
        return Feedback(
            cut(self.lqr),
            cut(self.table),
            self.knots,
            cut(self.S),
            self.rho,
            self.rho_out,
            self.lqr_after_table,
            self.wrap,
            energy,
        )

    def one_rows(self) -> Feedback:
        def first(a: Array | None) -> Array | None:
            return None if a is None else one_row(a)

        energy = None if self.energy is None else replace(self.energy, p=one_row(self.energy.p))
        return Feedback(
            first(self.lqr),
            first(self.table),
            self.knots,
            first(self.S),
            self.rho,
            self.rho_out,
            self.lqr_after_table,
            self.wrap,
            energy,
        )


def _per_trajectory(name: str, value: ArrayLike, shape: tuple[int, ...]) -> Array:
    """``value`` of ``shape`` or (N, *shape), as rows (R, prod(shape))."""
    array = finite_array(name, value)
    if array.shape == shape:
        return array.reshape(1, -1)
    if array.ndim == len(shape) + 1 and array.shape[1:] == shape and array.shape[0] >= 1:
        return array.reshape(len(array), -1)
    raise ValueError(f"{name} must have shape {shape} or (N, *{shape}), got {array.shape}")


def _lqr_rows(c: LQRController, nq: int, nu: int, name: str) -> Array:
    nx = 2 * nq
    K = finite_array(f"{name}.K", c.K)
    if nu == 1 and K.shape[-1:] == (nx,) and K.ndim in (1, 2) and K.shape != (1, nx):
        K = K.reshape(-1, 1, nx) if K.ndim == 2 else K.reshape(1, nx)
    K_rows = _per_trajectory(f"{name}.K", K, (nu, nx))
    x_rows = _per_trajectory(f"{name}.x_eq", c.x_eq, (nx,))
    u_rows = _per_trajectory(f"{name}.u_eq", np.zeros(nu) if c.u_eq is None else c.u_eq, (nu,))
    count = {len(a) for a in (K_rows, x_rows, u_rows)} - {1}
    if len(count) > 1:
        raise ValueError(f"{name}: K, x_eq and u_eq have different numbers of rows {sorted(count)}")
    rows = max(len(K_rows), len(x_rows), len(u_rows))
    return np.ascontiguousarray(
        np.concatenate([np.broadcast_to(a, (rows, a.shape[1])) for a in (x_rows, u_rows, K_rows)], axis=1)
    )


def _table_rows(c: TVLQRController, nq: int, nu: int, name: str) -> tuple[Array, int]:
    nx = 2 * nq
    t = finite_array(f"{name}.t", c.t)
    if t.ndim != 1 or t.size == 0 or not strictly_increasing(t):
        raise ValueError(f"{name}.t must be a non-empty, strictly increasing 1-D array of times")
    knots = t.size
    x = finite_array(f"{name}.x_ref", c.x_ref)
    u = finite_array(f"{name}.u_ref", c.u_ref)
    K = finite_array(f"{name}.K", c.K)
    if nu == 1 and u.shape == (knots,):
        u = u.reshape(knots, 1)
    if nu == 1 and K.shape == (knots, nx):
        K = K.reshape(knots, 1, nx)
    for label, array, want in (
        ("x_ref", x, (knots, nx)),
        ("u_ref", u, (knots, nu)),
        ("K", K, (knots, nu, nx)),
    ):
        if array.shape != want:
            raise ValueError(f"{name}.{label} must have shape {want}, a row per knot of t, got {array.shape}")
    table = np.concatenate([t[:, None], x, u, K.reshape(knots, nu * nx)], axis=1)
    return np.ascontiguousarray(table.reshape(1, -1)), knots


def _index(name: str, value: object, size: int) -> int:
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, np.integer))
        or not 0 <= value < size
    ):
        raise ValueError(f"{name} must be an integer index 0 .. {size - 1}, got {value!r}")
    return int(value)


def _energy_rows(law: object, nq: int, name: str, rho: float, rho_out: float) -> EnergyRows:
    if not isinstance(law, EnergySwingUpLaw):
        raise ValueError(f"{name} must be an EnergySwingUpLaw or None, got {type(law).__name__}")
    p = finite_array(f"{name}.params", law.params)
    if p.ndim not in (1, 2) or p.shape[-1] == 0 or (p.ndim == 2 and len(p) == 0):
        raise ValueError(f"{name}.params must be a parameter vector (NP,) or rows (N, NP), got {p.shape}")
    gains = {g: finite_scalar(f"{name}.{g}", getattr(law, g)) for g in ("kp", "kd", "ke", "pump_limit")}
    for g in ("kp", "kd"):
        if not gains[g] >= 0:
            raise ValueError(f"{name}.{g} must be >= 0, got {gains[g]}")
    if not gains["pump_limit"] > 0:
        raise ValueError(f"{name}.pump_limit must be > 0, got {gains['pump_limit']}")
    level = rho if law.rho is None else finite_scalar(f"{name}.rho", law.rho)
    if not 0 < level <= rho_out:
        raise ValueError(f"{name}.rho must be > 0 and <= rho_out = {rho_out:g}, got {level:g}")
    return EnergyRows(
        np.ascontiguousarray(p.reshape(-1, p.shape[-1])),
        _index(f"{name}.driven", law.driven, nq),
        gains["kp"],
        gains["kd"],
        gains["ke"],
        _index(f"{name}.pump_rate", law.pump_rate, 2 * nq),
        gains["pump_limit"],
        bool(law.wrap),
        level,
    )


def feedback_rows(controller: StateFeedback, nq: int, nu: int) -> Feedback:
    """The validated driver rows of a controller for a model of ``nq`` coordinates, ``nu`` inputs."""
    nx = 2 * nq
    if isinstance(controller, LQRController):
        return Feedback(
            _lqr_rows(controller, nq, nu, "LQRController"),
            None,
            0,
            None,
            wrap=_wrap_mask(controller.wrap, nq),
        )
    if isinstance(controller, TVLQRController):
        table, knots = _table_rows(controller, nq, nu, "TVLQRController")
        lqr = (
            None if controller.final is None else _lqr_rows(controller.final, nq, nu, "TVLQRController.final")
        )
        return Feedback(
            lqr, table, knots, None, lqr_after_table=lqr is not None, wrap=_wrap_mask(controller.wrap, nq)
        )
    if isinstance(controller, SwitchedController):
        recover = controller.recover
        if not isinstance(controller.stabilise, LQRController) or not (
            isinstance(controller.swing_up, TVLQRController)
            or (controller.swing_up is None and recover is not None)
        ):
            raise ValueError(
                "SwitchedController: swing_up must be a TVLQRController (or None with recover), "
                "stabilise an LQRController"
            )
        swing_table: Array | None = None
        knots = 0
        if controller.swing_up is not None:
            swing_table, knots = _table_rows(controller.swing_up, nq, nu, "SwitchedController.swing_up")
        lqr = _lqr_rows(controller.stabilise, nq, nu, "SwitchedController.stabilise")
        S = _per_trajectory("SwitchedController.S", controller.S, (nx, nx))
        rho = float(finite_array("SwitchedController.rho", controller.rho))
        if not rho > 0 or np.ndim(controller.rho) != 0:
            raise ValueError(f"SwitchedController.rho must be a scalar > 0, got {controller.rho!r}")
        rho_out = (
            math.inf
            if controller.rho_out is None
            else float(finite_array("SwitchedController.rho_out", controller.rho_out))
        )
        if not rho_out >= rho:
            raise ValueError(f"SwitchedController.rho_out must be >= rho = {rho:g}, got {rho_out:g}")
        energy = (
            None if recover is None else _energy_rows(recover, nq, "SwitchedController.recover", rho, rho_out)
        )
        if controller.swing_up is not None and controller.swing_up.final is not None:
            raise ValueError(
                "SwitchedController: the swing-up's final LQR is the stabilise one: give final=None"
            )
        wrap = controller.stabilise.wrap if controller.swing_up is None else controller.swing_up.wrap
        return Feedback(
            lqr,
            swing_table,
            knots,
            np.ascontiguousarray(S),
            rho,
            rho_out,
            wrap=_wrap_mask(wrap, nq),
            energy=energy,
        )
    raise ValueError(
        "controller must be a mapping of the controller model's parameters, or an LQRController, "
        f"TVLQRController or SwitchedController, got {type(controller).__name__}"
    )
