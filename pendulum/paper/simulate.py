"""The paper's pendulum runs, as a thin layer over ``Mechanism("pendulum")``.

:func:`simulate` and :func:`simulate_batch` translate the paper's inputs (a
:class:`~pendulum.Controller`, :class:`~pendulum.PendulumParams` or (4,) rows of m, L, g, b,
[K1, K2] rows, a Sinusoid or a tabulated reference) into the mechanism's and return its results
under the paper's names (theta, dtheta, ...); the runs themselves are the mechanism's.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core import _engine
from pendulum.core._checks import finite_array, positive_int
from pendulum.core._saturation_noise import check_effects
from pendulum.core.batch import BatchResult, as_rows
from pendulum.core.mechanism import Mechanism, mechanism
from pendulum.core.reference import PAPER_REFERENCE, Reference, Sinusoid, sinusoid_rows
from pendulum.core.results import SimulationDiverged, Trajectory
from pendulum.core.scenario import Scenario, positional_start, scenario_of
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller
from pendulum.paper.model import ParamsLike, gains_array, params_array
from pendulum.paper.params import PendulumParams

SampledTorque = _engine.SampledTorque  # torque samples on their own time grid (zero-order hold)
PAPER_MODEL = "pendulum"  # the paper's model among the derived mechanisms

Array = NDArray[np.float64]
#: The settings of a call that gives none.
DEFAULT_SCENARIO = Scenario()

__all__ = ["SampledTorque", "SimulationDiverged", "SimulationResult", "simulate", "simulate_batch"]


class SimulationResult(Trajectory):
    """A run of the paper's pendulum: a :class:`pendulum.Trajectory` with 1-D columns (one joint).

    The columns are also named as in the paper: state ``theta``, ``dtheta``; input ``tau``;
    reference ``theta_d``, ``dtheta_d``, ``ddtheta_d`` (aliases of ``q``, ``dq``, ``q_d``, ...).

    Attributes
    ----------
    t : ndarray (S,)
        The recorded times [s].
    q, dq, tau, q_d, dq_d, ddq_d : ndarray (S,)
        The state, torque and reference, as for :class:`pendulum.Trajectory` (one joint).
    rms_error, max_abs_error_after, max_abs_torque, metric_after : float
        The metrics, as for :class:`pendulum.Trajectory`.
    model : str
        ``"pendulum"``.
    info : dict
        The run's settings, JSON-ready.
    """

    @property
    def theta(self) -> Array:
        """Alias of ``q`` [rad]."""
        return self.q

    @property
    def dtheta(self) -> Array:
        """Alias of ``dq`` [rad/s]."""
        return self.dq

    @property
    def theta_d(self) -> Array:
        """Alias of ``q_d`` [rad]."""
        return self.q_d

    @property
    def dtheta_d(self) -> Array:
        """Alias of ``dq_d`` [rad/s]."""
        return self.dq_d

    @property
    def ddtheta_d(self) -> Array:
        """Alias of ``ddq_d`` [rad/s^2]."""
        return self.ddq_d

    @property
    def omega(self) -> Array:
        """Alias of ``dtheta``, kept for compatibility."""
        return self.dq

    @property
    def omega_d(self) -> Array:
        """Alias of ``dtheta_d``, kept for compatibility."""
        return self.dq_d

    @property
    def alpha_d(self) -> Array:
        """Alias of ``ddtheta_d``, kept for compatibility."""
        return self.ddq_d

    @classmethod
    def of(cls, run: Trajectory) -> SimulationResult:
        """The one-joint ``run`` with 1-D columns.

        Parameters
        ----------
        run : Trajectory
            A run of the pendulum.

        Returns
        -------
        SimulationResult
        """
        return cls(
            t=run.t,
            q=run.q[:, 0],
            dq=run.dq[:, 0],
            tau=run.tau[:, 0],
            q_d=run.q_d[:, 0],
            dq_d=run.dq_d[:, 0],
            ddq_d=run.ddq_d[:, 0],
            rms_error=run.rms_error,
            max_abs_error_after=run.max_abs_error_after,
            max_abs_torque=run.max_abs_torque,
            metric_after=run.metric_after,
            model=run.model,
            info=run.info,
        )

    def overshoot(self) -> float:
        """The largest excursion of e past zero, opposite to e(0), in percent of |e(0)|.

        Returns
        -------
        float
            0 if e(0) = 0 or e never crosses zero.
        """
        e = self.error
        if e[0] == 0:
            return 0.0
        past = -np.sign(e[0]) * e
        return float(max(0.0, past.max()) / abs(e[0]) * 100.0)

    def columns(self) -> dict[str, Array]:
        """The recorded columns under the paper's names, with the error and its rate.

        Returns
        -------
        dict of str to ndarray (S,)
            ``t``, ``theta``, ``dtheta``, ``tau``, ``theta_d``, ``dtheta_d``, ``ddtheta_d``, ``error``,
            ``error_rate``.
        """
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
        """The columns (as lists), the metrics and ``info``, JSON-ready.

        Returns
        -------
        dict
        """
        out = super().to_dict()
        del out["model"]  # the paper's JSON shape, unchanged
        return out


@cache
def _pendulum() -> Mechanism:
    """The paper's model as a mechanism, made once."""
    return mechanism(PAPER_MODEL)


def _paper_scenario(
    first: object, scenario: Scenario | None, settings: dict[str, Any]
) -> tuple[Scenario, Any]:
    """The Scenario of a call and its x0: the first argument is x0 or a Scenario, as for the
    mechanism (:func:`pendulum.core.scenario.positional_start`), except that None there is x0 and
    refused, as an x0 of None always was (the default start is the scenario's, else rest)."""
    if first is None:
        if "x0" in settings:
            raise TypeError("x0 given twice: positionally and as a keyword")
        return scenario_of(scenario, settings), None
    s = scenario_of(*positional_start(None if first is DEFAULT_SCENARIO else first, scenario, settings))
    return s, (0.0, 0.0) if s.x0 is None else s.x0


def simulate(
    controller: Controller | PendulumParams | None = None,
    reference: Reference | None = None,
    *,
    K: ArrayLike | None = None,
    plant: PendulumParams | None = None,
    control: _engine.UserController | None = None,
    scenario: Scenario | None = None,
    **settings: Any,
) -> SimulationResult:
    """Simulate the paper's pendulum under LQ computed torque with fixed-step RK4.

    ``Mechanism("pendulum").simulate`` under the paper's names; with an open-loop ``torque``
    setting, the plant under that torque instead.

    Parameters
    ----------
    controller : Controller or PendulumParams, optional
        A :class:`pendulum.Controller` (its gains and its model), or the controller's model
        parameters alone (with ``K``). Default ``Controller.lq(20, 20, 1)``. A callable here is
        deprecated: give it as ``control=``. A Scenario here is taken as ``scenario``.
    reference : Sinusoid, CallableReference or SampledReference, optional
        The desired trajectory; default the paper's (section IV). Also a Scenario setting.
    K : array_like, optional
        The gains [K1, K2] (both > 0) instead of a Controller's; its model is then ``controller``
        (default the paper's).
    plant : PendulumParams, optional
        The plant's parameters (default the paper's); may differ from the controller's.
    control : callable, optional
        A Python controller ``control(t, x, x_ref, a_ref) -> tau`` of floats and (2,), (2,), (1,)
        arrays, returning a scalar torque, instead of the LQ law: called once per step at
        t = k dt, its torque held over the step (control_period None or dt); x_ref and a_ref are
        read-only, x is its own copy. It runs in Python: ~10 us a step plus its own time, against
        ~0.15 us a step for the C loop, at most 10^7 steps; not with ``tau_max`` or ``noise_std``.
    scenario : Scenario, optional
        The run settings (:class:`pendulum.Scenario`): ``x0`` [theta, dtheta] (default rest),
        t_final, dt, control_period, record_every (default 1), metric_after, divergence_bound,
        progress, the open-loop ``torque`` (no controller then), ``tau_max`` (a scalar here),
        ``noise_std`` [std of theta, std of dtheta] and ``seed`` (the run is trajectory 0 of
        :func:`simulate_batch` with the same seed, bit for bit).
    **settings
        Any field of :class:`pendulum.Scenario`, over ``scenario``'s.

    Returns
    -------
    SimulationResult
        The records (every ``record_every``-th step and the last), the metrics over every step
        (``rms_error`` the trapezoid-rule RMS of e, ``max_abs_error_after`` from
        ``metric_after``, ``max_abs_torque``) and the settings (``info``).

    Raises
    ------
    ValueError
        An invalid argument; a run above the engine's bounds (steps, memory); a dt outside RK4's
        stability region for the closed loop (continuous control) or for the open-loop plant at
        theta = 0 and pi (sampled-data control), with the largest dt allowed; a control_period
        at which the sampled-data loop is unstable, with the largest stable period.
    SimulationDiverged
        The state left ``divergence_bound`` or a metric overflowed.
    TypeError
        An unknown setting.
    KeyboardInterrupt
        Ctrl-C, within a fraction of a second, once the C worker has stopped.

    Examples
    --------
    >>> import pendulum
    >>> run = pendulum.simulate(pendulum.Controller.lq(20, 20, 1), t_final=2.0)
    >>> run.theta.shape
    (2001,)
    """
    if isinstance(controller, Scenario):  # simulate(scenario): the settings given first
        if scenario is not None:
            raise TypeError("scenario given twice: positionally and as scenario=")
        scenario, controller = controller, None
    if "record_every" in settings:  # None is a batch's summaries only: a run records
        positive_int("record_every", settings["record_every"])
    if reference is not None:
        settings = {**settings, "reference": reference}
    s = scenario_of(scenario, settings)
    given = controller
    if callable(controller) and not isinstance(controller, (Controller, PendulumParams)):
        warnings.warn(
            "simulate(callable) is deprecated: give a Python controller as control=", DeprecationWarning, 2
        )
        if control is not None:
            raise ValueError("give the Python controller once, as control=")
        control, controller = controller, None
    if s.torque is not None and (given is not None or control is not None):
        raise ValueError(
            "give either a controller or an open-loop torque, not both (controller must be None)"
        )
    if s.torque is not None and s.control_period is not None:
        raise ValueError("control_period is for a controller: an open-loop torque is held over each step")
    if controller is not None and not isinstance(controller, (Controller, PendulumParams)):
        raise ValueError(
            "controller must be a pendulum.Controller (or its model, a PendulumParams); "
            "a Python controller is control=callable(t, x, x_ref, a_ref) -> tau"
        )
    if control is not None and not callable(control):
        raise ValueError("control must be a callable control(t, x, x_ref, a_ref) -> tau")
    fx = check_effects(s.tau_max, s.noise_std, s.seed, dof=1, inputs=1)
    if control is not None and not fx.none:
        raise ValueError(
            "tau_max and noise_std act on the C engine's LQ controller: a Python controller "
            "applies its own limits and measurements"
        )
    if s.torque is not None and fx.noise_std is not None:
        raise ValueError("noise_std is measurement noise seen by a controller: an open-loop torque has none")
    plant = PendulumParams() if plant is None else plant
    if not isinstance(plant, PendulumParams):
        raise ValueError("plant must be a PendulumParams")
    start = finite_array("x0", (0.0, 0.0) if s.x0 is None else s.x0)
    if start.shape != (2,):
        raise ValueError(f"x0 must be [theta, dtheta], got shape {start.shape}")
    ref = PAPER_REFERENCE if s.reference is None else s.reference
    if not isinstance(ref, (Sinusoid, Reference)):
        raise ValueError("reference must be a Sinusoid, CallableReference or SampledReference")
    gains, model_params = _gains_and_model(controller, K, lq=s.torque is None and control is None)
    if control is not None:
        s = s.with_(tau_max=None, noise_std=None)  # a limit of inf is none: checked above
    run = _pendulum().simulate(
        s.with_(x0=start, reference=ref),
        K=gains,
        plant=plant.as_dict(),
        controller=model_params,
        control=control,
    )
    info = dict(run.info)
    if info["K"] is not None:
        info["K"] = info["K"][0]  # the paper's [K1, K2]
    if info["tau_max"] is not None:
        info["tau_max"] = info["tau_max"][0]  # the paper's scalar limit
    return SimulationResult.of(replace(run, info=info))


def _gains_and_model(
    controller: Controller | PendulumParams | None, K: ArrayLike | None, lq: bool
) -> tuple[Array | None, dict[str, float] | None]:
    """The mechanism's K (1, 2) and controller parameters of the paper's controller arguments."""
    if isinstance(controller, Controller):
        if K is not None:
            raise ValueError("give the gains once: a Controller, or K= with the controller's model")
        return controller.gains[np.newaxis], controller.params.as_dict()
    if not lq:
        if K is not None or controller is not None:
            raise ValueError("an open-loop torque or a Python control replaces K and the controller's model")
        return None, None
    if K is None:
        return Controller.lq(*DEFAULT_WEIGHTS).gains[np.newaxis], (controller or PendulumParams()).as_dict()
    gains = gains_array(K)
    if gains.shape != (2,):
        raise ValueError(f"K must be [K1, K2] for one trajectory, got shape {gains.shape}")
    return gains[np.newaxis], (controller or PendulumParams()).as_dict()


def simulate_batch(
    x0: ArrayLike | Scenario = DEFAULT_SCENARIO,
    /,
    *,
    scenario: Scenario | None = None,
    K: ArrayLike | None = None,
    plant: ParamsLike = None,
    controller: ParamsLike = None,
    n: int | None = None,
    **settings: Any,
) -> BatchResult:
    """Simulate N closed loops of the paper's pendulum in C, each by the same code as one run.

    ``Mechanism("pendulum").simulate_batch`` under the paper's names; every per-trajectory
    input is one row (broadcast) or N rows.

    Parameters
    ----------
    x0 : array_like or Scenario, optional
        (2,) or (N, 2) initial states (default: the scenario's, else rest); a Scenario given
        here is taken as ``scenario``.
    scenario : Scenario, optional
        The run settings (:class:`pendulum.Scenario`).
        ``reference``: a Sinusoid or (4,)/(N, 4) rows of sinusoid parameters (amplitude, angular
        frequency, phase, offset), evaluated in C; or any Reference, shared by all.
        ``tau_max``: a scalar, or (N,) a limit per trajectory; ``noise_std``: (2,) or (N, 2) std
        of theta [rad] and dtheta [rad/s]. ``record_every`` None keeps summaries only.
    K : array_like, optional
        (2,) or (N, 2) gains [K1, K2], both > 0.
    plant, controller : PendulumParams or array_like, optional
        PendulumParams, or (4,)/(N, 4) rows of m, L, g, b; default the paper's.
    n : int, optional
        The number of trajectories when every input is a single row.
    **settings
        Any field of :class:`pendulum.Scenario`, over ``scenario``'s.

    Returns
    -------
    BatchResult
        As :meth:`pendulum.Mechanism.simulate_batch`'s.

    Raises
    ------
    ValueError, TypeError, KeyboardInterrupt
        As :meth:`pendulum.Mechanism.simulate_batch`.

    Examples
    --------
    >>> import numpy as np, pendulum
    >>> K = np.array([[4.0, 4.0], [9.0, 6.0]])
    >>> batch = pendulum.simulate_batch(K=K, t_final=2.0)
    >>> len(batch), bool(batch.diverged.any())
    (2, False)
    """
    s, start = _paper_scenario(x0, scenario, settings)
    # checked in the mechanism's order (the controller, the grid, then the rows), before the rows
    # are translated: the same refusal comes first
    if s.torque is None and K is None:
        raise ValueError("K is required: the gains of the closed loop (or give an open-loop torque=)")
    if s.torque is not None and (K is not None or controller is not None):
        raise ValueError("give either a controller (K, controller) or an open-loop torque, not both")
    _engine.time_grid(s.t_final, s.dt, s.control_period, s.record_every, s.metric_after)
    x0 = as_rows("x0", finite_array("x0", start, 2), 2)
    gains = None if K is None else as_rows("K", gains_array(K), 2)[:, np.newaxis, :]
    reference = PAPER_REFERENCE if s.reference is None else s.reference
    sinusoids = sinusoid_rows(reference)
    return _pendulum().simulate_batch(
        s.with_(x0=x0, reference=reference if sinusoids is None else as_rows("reference", sinusoids, 4)),
        K=gains,
        plant=_columns("plant", plant),
        controller=None if controller is None else _columns("controller", controller),
        n=n,
    )


def _columns(name: str, value: ParamsLike) -> dict[str, Array]:
    """The paper's parameters (PendulumParams or rows of m, L, g, b) as the mechanism's mapping."""
    rows = as_rows(name, params_array(value, name), 4)
    return {p: rows[:, i] for i, p in enumerate(_pendulum().parameter_names)}
