"""Every derived mechanism through one API: names, sizes and rules come from its generated metadata.

``mechanisms()`` lists the models the package was generated with (the paper's pendulum and the planar
arms); ``mechanism(name)`` evaluates their generated functions on either backend, vectorised over
leading dimensions like :class:`pendulum.Model`. Nothing here knows a model by name.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum import _generated
from pendulum.core import _engine, linear_design
from pendulum.core._checks import check_rule, distinct, finite_array, positive_int
from pendulum.core._saturation_noise import check_disturbances, check_effects
from pendulum.core.backends import BACKENDS, check_model, check_points, evaluate, get_backend, metadata
from pendulum.core.batch import BatchResult, Plan, as_rows, check_trajectories
from pendulum.core.distributed import run_batch
from pendulum.core.reference import PAPER_REFERENCE, Reference, Sinusoid
from pendulum.core.results import SimulationDiverged, Trajectory
from pendulum.core.scenario import Scenario, positional_start, scenario_of
from pendulum.core.state_feedback import (
    LQRController,
    StateFeedback,
    SwitchedController,
    TVLQRController,
    feedback_rows,
)

if TYPE_CHECKING:  # casadi is imported when .casadi is first asked for, not with pendulum
    from pendulum.core.casadi_functions import CasadiModel

Array = NDArray[np.float64]
ParamsMapping = Mapping[str, ArrayLike] | None
#: the rule of a parameter any finite value passes (Mechanism._benchmark_plants only)
_ANY_SIGN = "any"
#: |xdot| above this [rad/s, rad/s^2] means a state (and input) is not an equilibrium.
EQUILIBRIUM_TOLERANCE = 1e-9
#: The state-feedback laws of :mod:`pendulum.core.state_feedback`, given as ``control=``.
STATE_FEEDBACK = (LQRController, TVLQRController, SwitchedController)
#: What ``control=`` takes: a state-feedback law, or a Python ``control(t, x, x_ref, a_ref) -> tau``.
Control = StateFeedback | _engine.UserController

__all__ = ["Mechanism", "RestConfiguration", "Trajectory", "mechanism", "mechanisms", "stability_class"]


def _control_law(controller: ParamsMapping | StateFeedback, control: Any) -> tuple[ParamsMapping, Any]:
    """(controller parameters, control law): a state-feedback law given as ``controller=`` (the
    old spelling) moves to ``control=``, with a DeprecationWarning."""
    if isinstance(controller, STATE_FEEDBACK):
        warnings.warn(
            "controller= is the controller's model parameters; give a state-feedback law as control=",
            DeprecationWarning,
            stacklevel=3,
        )
        if control is not None:
            raise ValueError("give the control law once: as control= (controller= is its model parameters)")
        return None, controller
    return cast(ParamsMapping, controller), control


def mechanisms() -> list[str]:
    """The names of the generated models, e.g. ``['arm2', 'arm3', 'pendulum']``.

    Returns
    -------
    list of str
        The models installed with the package, and those :func:`pendulum.load_mechanism` loaded
        in this process, sorted.

    Examples
    --------
    >>> import pendulum
    >>> "pendulum" in pendulum.mechanisms()
    True
    """
    return sorted(_generated.models())


@dataclass(frozen=True)
class RestConfiguration:
    """An equilibrium with every coordinate at 0 or pi (qd = 0, u = 0), linearised there.

    Attributes
    ----------
    q : tuple of float
        The coordinates [rad], each 0 or pi.
    eigenvalues : tuple of complex
        The eigenvalues of the linearisation (eq. (10)), largest real part first.
    unstable_directions : int
        How many eigenvalues have a positive real part.
    kind : str
        ``"stable"``, ``"unstable (k unstable directions)"`` or ``"marginal"``.
    """

    q: tuple[float, ...]
    eigenvalues: tuple[complex, ...]
    unstable_directions: int
    kind: str  # "stable", "unstable (k unstable directions)" or "marginal"


def stability_class(eigenvalues: NDArray[np.complex128], rtol: float = 1e-12) -> tuple[str, int]:
    """The stability of a linearisation from its eigenvalues.

    Parameters
    ----------
    eigenvalues : ndarray of complex
        The eigenvalues of the linearisation.
    rtol : float, optional
        A real part within ``rtol`` times the largest modulus counts as zero (marginal).

    Returns
    -------
    kind : str
        ``"stable"``, ``"unstable (k unstable directions)"`` or ``"marginal"``.
    unstable : int
        k, the number of eigenvalues with a positive real part.
    """
    scale = max(float(np.max(np.abs(eigenvalues), initial=0.0)), 1e-300)
    unstable = int(np.sum(eigenvalues.real > rtol * scale))
    if unstable:
        return f"unstable ({unstable} unstable direction{'s' if unstable > 1 else ''})", unstable
    marginal = bool(np.any(np.abs(eigenvalues.real) <= rtol * scale))
    return ("marginal" if marginal else "stable"), 0


@dataclass(frozen=True)
class _Joined:
    """Arrays (..., w_i) to be joined along their last axis, sized before they are: ``leading``
    is their broadcast leading shape, ``core`` the leading shape of the entries they hold (a
    broadcast's rows once), which is all the join allocates."""

    parts: tuple[Array, ...]
    leading: tuple[int, ...]
    core: tuple[int, ...]

    @classmethod
    def of(cls, parts: list[Array]) -> _Joined:
        leading = np.broadcast_shapes(*(p.shape[:-1] for p in parts))  # ValueError: callers name them
        core = np.broadcast_shapes(*(distinct(p).shape[:-1] for p in parts))
        return cls(tuple(parts), leading, core)

    @property
    def shape(self) -> tuple[int, ...]:
        return (*self.leading, sum(p.shape[-1] for p in self.parts))

    @property
    def nbytes(self) -> int:
        """What :meth:`join` allocates: nothing for one part, else the core rows of the join."""
        return 0 if len(self.parts) == 1 else 8 * math.prod(self.core) * self.shape[-1]

    def join(self) -> Array:
        """The joined array (*leading, sum w_i): the core rows joined, broadcast back (read-only)."""
        if len(self.parts) == 1:
            return self.parts[0]
        held = [np.broadcast_to(distinct(p), (*self.core, p.shape[-1])) for p in self.parts]
        joined = np.concatenate(held, axis=-1)
        return joined if self.core == self.leading else np.broadcast_to(joined, self.shape)


class Mechanism:
    """The generated functions of one model on the "c" (default) or "casadi" backend.

    Every method is vectorised over leading dimensions: give (..., n) coordinates and a mapping
    of parameter names to scalars or rows, and get (..., n) results. Nothing here knows a model by
    name: the names, sizes and parameter rules come from the model's generated metadata.

    Parameters
    ----------
    name : str
        A model of :func:`pendulum.mechanisms` (e.g. ``"pendulum"``, ``"arm2"``).
    backend : {"c", "casadi"}, optional
        Which generated code evaluates the functions: the compiled C extension, or the
        CasADi functions (``casadi`` must be installed).

    Attributes
    ----------
    name, title : str
        The model's name and its one-line title.
    dof : int
        n, the number of coordinates.
    parameter_names : tuple of str
        The model's parameters, in the order of its parameter vector.
    units, defaults : dict
        Each parameter's unit and default value.
    state_names, input_names : tuple of str
        The names of the state x = [q, qd] (2n) and of the inputs u (m).
    unactuated_joints : tuple of int
        The joints (1-based) no input drives; empty for a fully actuated model.

    Raises
    ------
    KeyError
        An unknown model (the message lists the known ones).
    ValueError
        An unknown backend.

    Examples
    --------
    >>> import pendulum
    >>> arm = pendulum.Mechanism("arm2")
    >>> arm.dof
    2
    >>> arm.mass_matrix([0.0, 0.0]).shape
    (2, 2)
    """

    def __init__(self, name: str, backend: str = "c") -> None:
        check_model(name, "mechanism")  # a KeyError (UnknownName) listing the models
        if not isinstance(backend, str) or backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        meta = metadata(name)
        self.name: str = name
        self.title: str = meta.TITLE
        self.dof: int = meta.DOF
        self.parameter_names: tuple[str, ...] = tuple(row[0] for row in meta.PARAMETERS)
        self.units: dict[str, str] = {row[0]: row[1] for row in meta.PARAMETERS}
        self.defaults: dict[str, float] = {row[0]: row[2] for row in meta.PARAMETERS}
        self._rules: dict[str, str] = {row[0]: row[3] for row in meta.PARAMETERS}
        self._rk4_checked = True  # False only in a copy of _benchmark_plants
        self.state_names: tuple[str, ...] = meta.SLOTS["x"]
        self.input_names: tuple[str, ...] = meta.SLOTS["u"]
        # joints no input drives (underactuated: no computed torque), and each input's limit
        self.unactuated_joints: tuple[int, ...] = tuple(getattr(meta, "UNACTUATED_JOINTS", ()))
        self._limit_names: tuple[str, ...] = tuple(getattr(meta, "TORQUE_LIMITS", ()))
        self._backend = get_backend(backend, name)

    def __repr__(self) -> str:
        return f"Mechanism({self.name!r}, backend={self._backend.name!r})"

    @property
    def rules(self) -> dict[str, str]:
        """Each parameter's rule, name -> ``"positive"`` (> 0) or ``"nonnegative"`` (>= 0), in order."""
        return dict(self._rules)

    @property
    def casadi(self) -> CasadiModel:
        """The generated ``casadi.Function`` objects and the steps built from them (imports casadi)."""
        from pendulum.core.casadi_functions import casadi_model

        return casadi_model(self.name)

    def _benchmark_plants(self, names: tuple[str, ...]) -> Mechanism:
        """A copy of this mechanism for the double-pendulum benchmark's model set: its parameters
        ``names`` take any finite value, and its runs are not refused by RK4's check at rest.

        Private to pendulum/studies/benchmark.py. The benchmark defines plants with negative
        friction (b over -0.1 .. 0.1, cf over -0.2 .. 0.2), which the model's rules (>= 0, physical
        friction) refuse; and with cf2 near 0.2 the smoothed Coulomb term cf atan(100 qd) is stiff
        at rest (an eigenvalue of -1835 1/s), beyond RK4's region at the benchmark's 2 ms, where
        the makers' simulator still integrates it (the velocity chatters near zero, bounded by the
        atan). These runs are integrated as theirs are; one that leaves the divergence bound is
        still flagged diverged. Every other Mechanism keeps its rules and its check.
        """
        unknown = sorted(set(names) - set(self.parameter_names))
        if unknown:
            raise ValueError(f"names: {self.name} has no parameters {unknown}")
        twin = copy.copy(self)
        twin._rules = {**self._rules, **{n: _ANY_SIGN for n in names}}
        twin._rk4_checked = False
        return twin

    def require_computed_torque(self) -> None:
        """Refuse the paper's computed-torque controller on a model that cannot use it.

        Raises
        ------
        ValueError
            The model has joints without a motor (its input map is not invertible, so only its
            dynamics were generated); the message names them.
        """
        if self.unactuated_joints:
            joints = ", ".join(str(j) for j in self.unactuated_joints)
            plural = "s" if len(self.unactuated_joints) > 1 else ""
            raise ValueError(
                f"{self.name}: computed torque (eq. (12)) needs a motor at every joint, joint{plural} "
                f"{joints} {'have' if plural else 'has'} none; its dynamics (forward_dynamics, "
                "mass_matrix, jacobian, equilibria) are available, the paper's LQ controller is not"
            )

    def torque_limits(self, params: ParamsMapping = None) -> Array | None:
        """The limit of each input, |u_j| <= limit_j [N m], from the model's torque-limit parameters.

        This is the default ``tau_max`` of :meth:`simulate_batch` and :meth:`simulate`.

        Parameters
        ----------
        params : mapping, optional
            Parameter names to values (or rows of values); missing names take the defaults.

        Returns
        -------
        ndarray (..., m) or None
            The limits, or None for a model without torque-limit parameters.
        """
        if not self._limit_names:
            return None
        p = self.params(params)
        return np.stack([p[..., self.parameter_names.index(name)] for name in self._limit_names], axis=-1)

    # ------------------------------------------------------------------ inputs

    def params(self, params: ParamsMapping = None, name: str = "params") -> Array:
        """The parameter vector from a mapping of names to values, each checked against its rule.

        Parameters
        ----------
        params : mapping, optional
            Parameter names to values or rows of values (broadcast together); missing names take
            the defaults. A value that is a broadcast (``np.broadcast_to``) stays one: the result is
            then a read-only view.
        name : str, optional
            What the error messages call the mapping (e.g. ``"plant"``).

        Returns
        -------
        ndarray (..., P)
            The values in the order of :attr:`parameter_names`.

        Raises
        ------
        ValueError
            An unknown name, a non-finite value, a value breaking its rule (> 0 or >= 0), or values
            that do not broadcast together.
        """
        return self._param_columns(params, name).join()

    def _param_columns(self, params: ParamsMapping, name: str) -> _Joined:
        """The validated parameter columns (..., 1), not yet stacked: sized first by the callers."""
        if params is None:
            return _Joined.of([np.array([self.defaults[p] for p in self.parameter_names])])
        if not isinstance(params, Mapping):
            raise ValueError(
                f"{name} must be a mapping of parameter names {list(self.parameter_names)} to values"
            )
        unknown = sorted(set(params) - set(self.parameter_names))
        if unknown:
            raise ValueError(
                f"{name}: {self.name} has no parameters {unknown}; it has {list(self.parameter_names)}"
            )
        columns = [
            finite_array(f"{name}: {p}", params.get(p, self.defaults[p])) for p in self.parameter_names
        ]
        for p, column in zip(self.parameter_names, columns):
            if self._rules[p] != _ANY_SIGN:
                check_rule(f"{name}: {p}", column, self._rules[p])
        try:
            return _Joined.of([c[..., np.newaxis] for c in columns])
        except ValueError:
            shapes = {p: c.shape for p, c in zip(self.parameter_names, columns)}
            raise ValueError(f"{name}: the parameter values do not broadcast together: {shapes}") from None

    def _coordinates(self, name: str, value: ArrayLike) -> Array:
        return finite_array(name, value, self.dof)

    def _state(self, q: ArrayLike, qd: ArrayLike) -> _Joined:
        q_, qd_ = self._coordinates("q", q), self._coordinates("qd", qd)
        try:
            return _Joined.of([q_, qd_])
        except ValueError:
            raise ValueError(f"q {q_.shape} and qd {qd_.shape} do not broadcast together") from None

    def _points(self, function: str, *arguments: Array | _Joined) -> list[Array]:
        """``function`` at the arguments, sized from their shapes (and what joining the parts of
        a state or a parameter vector allocates) before any of them is joined or copied."""
        joins = [a if isinstance(a, _Joined) else _Joined.of([a]) for a in arguments]
        check_points(
            self._backend, function, [j.shape for j in joins], assembled=sum(j.nbytes for j in joins)
        )
        return self._eval(function, *(j.join() for j in joins))

    def _eval(self, function: str, *inputs: Any) -> list[Array]:
        outputs = evaluate(self._backend, function, *inputs)
        if not all(np.all(np.isfinite(out)) for out in outputs):
            raise ValueError(f"{function}: the result is not finite for these inputs (overflow)")
        return outputs

    # ------------------------------------------------------------------ dynamics (eq. (5))

    def forward_dynamics(
        self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, params: ParamsMapping = None
    ) -> Array:
        """The accelerations qdd solving M(q) qdd = tau - h(q, qd), eq. (5).

        Parameters
        ----------
        q, qd : array_like (..., n)
            The coordinates [rad] and their rates [rad/s].
        tau : array_like (..., m)
            The inputs [N m].
        params : mapping, optional
            Parameter names to values (or rows); missing names take the defaults.

        Returns
        -------
        ndarray (..., n)
            qdd [rad/s^2].

        Raises
        ------
        ValueError
            Inputs of the wrong width, not finite, or not broadcasting together; a result that
            overflows.
        """
        return self._points(
            "forward_dynamics",
            self._state(q, qd),
            finite_array("tau", tau, self._inputs),
            self._param_columns(params, "params"),
        )[0]

    def inverse_dynamics(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, params: ParamsMapping = None
    ) -> Array:
        """The generalised forces tau = M(q) qdd + h(q, qd) that give the accelerations qdd.

        For an underactuated model these are the generalised forces M qdd + h that B tau must
        equal (one per coordinate).

        Parameters
        ----------
        q, qd, qdd : array_like (..., n)
            The coordinates [rad], their rates [rad/s] and accelerations [rad/s^2].
        params : mapping, optional
            Parameter names to values (or rows); missing names take the defaults.

        Returns
        -------
        ndarray (..., n)
            tau [N m].

        Raises
        ------
        ValueError
            As for :meth:`forward_dynamics`.
        """
        return self._points(
            "inverse_dynamics",
            self._state(q, qd),
            self._coordinates("qdd", qdd),
            self._param_columns(params, "params"),
        )[0]

    def mass_matrix(self, q: ArrayLike, params: ParamsMapping = None) -> Array:
        """The mass matrix M(q), symmetric positive definite.

        Parameters
        ----------
        q : array_like (..., n)
            The coordinates [rad].
        params : mapping, optional
            Parameter names to values (or rows); missing names take the defaults.

        Returns
        -------
        ndarray (..., n, n)
            M(q) [kg m^2].
        """
        M = self._points("mass_matrix", self._coordinates("q", q), self._param_columns(params, "params"))[0]
        return (
            M.reshape(*M.shape[:-2], self.dof, self.dof) if self.dof > 1 else M.reshape(*M.shape[:-1], 1, 1)
        )

    def energy(self, q: ArrayLike, qd: ArrayLike, params: ParamsMapping = None) -> Array:
        """The kinetic, potential and total energy; the potential is 0 hanging straight down.

        Parameters
        ----------
        q, qd : array_like (..., n)
            The coordinates [rad] and their rates [rad/s].
        params : mapping, optional
            Parameter names to values (or rows); missing names take the defaults.

        Returns
        -------
        ndarray (..., 3)
            ``[kinetic, potential, total]`` [J].
        """
        return self._points("energy", self._state(q, qd), self._param_columns(params, "params"))[0]

    # ------------------------------------------------------------------ analysis (eq. (8)-(11))

    def equilibria(self, params: ParamsMapping = None) -> list[RestConfiguration]:
        """The 2^n rest configurations q in {0, pi}^n (eq. (8)), each linearised (eq. (10)).

        Parameters
        ----------
        params : mapping of str to float, optional
            One parameter set (scalars); missing names take the defaults.

        Returns
        -------
        list of RestConfiguration
            Each with the eigenvalues of the generated Jacobian and its number of unstable
            directions.

        Raises
        ------
        ValueError
            ``params`` holds rows rather than one parameter set.
        """
        p = self.params(params)
        if p.ndim != 1:
            raise ValueError("equilibria takes one parameter set (a mapping of scalars)")
        rows = []
        for index in _engine.rest_configurations(_engine.layout(self.name)):
            x = self._eval("equilibrium", np.array(index, dtype=np.float64))[0]
            A = self._eval("jacobian_x", x, np.zeros(self._inputs), p)[0].reshape(2 * self.dof, 2 * self.dof)
            eigenvalues = np.linalg.eigvals(A).astype(np.complex128)
            order = np.lexsort((-eigenvalues.imag, -eigenvalues.real))
            kind, unstable = stability_class(eigenvalues)
            rows.append(
                RestConfiguration(
                    tuple(float(v) for v in x[: self.dof]),
                    tuple(complex(e) for e in eigenvalues[order]),
                    unstable,
                    kind,
                )
            )
        return rows

    # ------------------------------------------------------------------ control (eq. (16), (19))

    def lq_gains(self, Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike) -> Array:
        """Per-joint LQ gains [[K1_i, K2_i]] (eq. (16)) for Q = diag(Q1_i, Q2_i), R = diag(R_i).

        Only diagonal weights: with them the n double integrators of eq. (13) decouple and each
        joint has the closed form of eq. (16). A weight matrix is refused, since off-diagonal terms
        couple the joints and leave no closed form (use :meth:`lqr`, or
        scipy.linalg.solve_continuous_are).

        Parameters
        ----------
        Q1 : float or array_like (n,)
            The position-error weights, > 0 (a scalar is used for every joint).
        Q2 : float or array_like (n,)
            The velocity-error weights, >= 0.
        R : float or array_like (n,)
            The input weights, > 0.

        Returns
        -------
        ndarray (n, 2)
            A row [K1_i, K2_i] per joint, the ``K`` of :meth:`simulate`.

        Raises
        ------
        ValueError
            A weight matrix, a weight of the wrong length or breaking its rule; a model with
            joints that have no motor.

        Examples
        --------
        >>> import pendulum
        >>> pendulum.Mechanism("arm2").lq_gains(Q1=20.0, Q2=20.0, R=1.0).shape
        (2, 2)
        """
        self.require_computed_torque()
        K = self._eval("lq_gains", self._weights(Q1, Q2, R))[0]
        return K.reshape(self.dof, 2)

    def riccati_solution(self, Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike) -> Array:
        """P of A'P + PA - P B R^-1 B'P + Q = 0 for the Brunovsky form (eq. (13), (15)).

        Generated symbolically with the model: each joint's block R [[K1 K2, K1], [K1, K2]] sits at
        (i, i), (i, n + i), (n + i, n + i), zeros elsewhere.

        Parameters
        ----------
        Q1, Q2, R : float or array_like (n,)
            The weights, as for :meth:`lq_gains`.

        Returns
        -------
        ndarray (2n, 2n)
            The stabilising solution P.

        Raises
        ------
        ValueError
            As for :meth:`lq_gains`.
        """
        self.require_computed_torque()
        P = self._eval("riccati_solution", self._weights(Q1, Q2, R))[0]
        return P.reshape(2 * self.dof, 2 * self.dof)

    def _weights(self, Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike) -> Array:
        """The generated functions' weights [Q1_1.., Q2_1.., R_1..], each checked (see lq_gains)."""
        columns = []
        for name, value, rule in (("Q1", Q1, "positive"), ("Q2", Q2, "nonnegative"), ("R", R, "positive")):
            array = finite_array(name, value)
            if array.ndim == 2:
                raise ValueError(
                    f"{name} must be the n = {self.dof} diagonal weights, not a matrix: off-diagonal weights "
                    "couple the joints and eq. (16) has no closed form for them"
                )
            if array.ndim > 1 or array.size not in (1, self.dof):
                raise ValueError(
                    f"{name} must be a scalar or {self.dof} per-joint weights, got shape {array.shape}"
                )
            check_rule(name, array, rule)
            columns.append(np.broadcast_to(array, (self.dof,)))
        return np.concatenate(columns)

    # ------------------------------------------------------------------ simulation

    def simulate_batch(
        self,
        x0: ArrayLike | Scenario | None = None,
        /,
        *,
        scenario: Scenario | None = None,
        K: ArrayLike | None = None,
        plant: ParamsMapping = None,
        controller: ParamsMapping | StateFeedback = None,
        control: StateFeedback | None = None,
        n: int | None = None,
        **settings: Any,
    ) -> BatchResult:
        """N runs in C (RK4), each by the same code as one run.

        Every per-trajectory input is one row (broadcast to every trajectory) or N rows.

        Parameters
        ----------
        x0 : array_like or Scenario, optional
            (2n,) or (N, 2n) initial states [q, dq] (default: the scenario's, else rest); a
            Scenario given here is taken as ``scenario``.
        scenario : Scenario, optional
            The run settings (:class:`pendulum.Scenario`: horizon, dt, x0, reference, limits,
            noise, disturbances, torque replay, progress, threads, client).
        K : array_like, optional
            (n, 2) or (N, n, 2) gains of the computed-torque LQ law (eq. (12), (17) per joint), a
            row [K1_i, K2_i] per joint (see :meth:`lq_gains`). Required unless ``control`` or an
            open-loop ``torque`` is given.
        plant, controller : mapping, optional
            Parameter names to values or (N,) rows, missing names the defaults: the plant's, and
            the model the computed torque believes in (it may differ from the plant).
        control : LQRController, TVLQRController or SwitchedController, optional
            A full-state feedback law instead of K (any model, actuated or not); the records'
            reference is then the law's x_ref (a_ref 0).
        n : int, optional
            The number of trajectories when every input is one row.
        **settings
            Any field of :class:`pendulum.Scenario`, over ``scenario``'s.

        Returns
        -------
        BatchResult
            The summaries (``final_state`` (N, 2n); the errors e = q_d - q over all joints), and
            the records when ``record_every`` is given. A diverging trajectory is flagged
            (``diverged``, ``diverged_time``) with NaN metrics, the others unaffected; so is one
            whose dt is outside RK4's stability region (``unstable_step``).

        Raises
        ------
        ValueError
            An invalid input (naming it); a batch above the engine's bounds (trajectories x steps
            <= 10^11, 8 GiB), checked before anything is allocated; every trajectory's dt outside
            RK4's region.
        TypeError
            An unknown setting.
        KeyboardInterrupt
            Ctrl-C, once every C worker has stopped (within a fraction of a second).

        Examples
        --------
        >>> import pendulum
        >>> arm = pendulum.Mechanism("arm2")
        >>> K = arm.lq_gains(Q1=20.0, Q2=20.0, R=1.0)
        >>> batch = arm.simulate_batch(K=K, plant={"m1": [0.1, 0.2]}, t_final=1.0)
        >>> len(batch)
        2
        """
        s = self._scenario(x0, scenario, settings)
        params, law = _control_law(controller, control)
        if law is not None and not isinstance(law, STATE_FEEDBACK):
            raise ValueError(
                "control of a batch must be a state-feedback law (LQRController, TVLQRController, "
                "SwitchedController); a Python callable runs one trajectory: simulate(control=...)"
            )
        return run_batch(self._plan(s, K, plant, params, law, s.record_every), s, n)

    @staticmethod
    def _scenario(first: object, scenario: Scenario | None, settings: dict[str, Any]) -> Scenario:
        """The Scenario of a call: its first argument (x0 or a Scenario), ``scenario=`` and the
        keyword settings over them."""
        return scenario_of(*positional_start(first, scenario, settings))

    def _plan(
        self,
        s: Scenario,
        K: ArrayLike | None,
        plant: ParamsMapping,
        controller: ParamsMapping,
        law: StateFeedback | None,
        record_every: int | None,
    ) -> Plan:
        """The validated rows, grid, reference, saturation, noise and disturbances of a run."""
        feedback = None
        if law is not None:
            if K is not None or s.torque is not None or s.reference is not None:
                raise ValueError(
                    "a state-feedback controller replaces K, torque and reference: give none of them"
                )
            feedback = feedback_rows(law, self.dof, self._inputs)
            source = None
        else:
            if s.torque is None:
                self.require_computed_torque()
            source = self._open_loop(K, controller, s.control_period, s.torque)
        grid = _engine.time_grid(s.t_final, s.dt, s.control_period, record_every, s.metric_after)
        nx = 2 * self.dof
        start = np.zeros(nx) if s.x0 is None else finite_array("x0", s.x0, nx)
        # open loop: the driver still reads (and ignores) gains: any valid ones
        gains = np.ones((self.dof, 2)) if K is None else K
        models = {
            "plant": self._param_columns(plant, "plant"),
            "controller": self._param_columns(controller, "controller"),
        }
        for columns in models.values():
            # N from the shapes, before the columns are stacked into rows of parameters
            check_trajectories(math.prod(columns.leading))
        rows = {
            "x0": as_rows("x0", start, nx),
            "K": self._gains(gains),
            **{
                name: as_rows(name, columns.join(), len(self.parameter_names))
                for name, columns in models.items()
            },
        }
        sinusoids, tabulated = self._reference_rows(s.reference)
        if sinusoids is not None:
            rows["reference"] = sinusoids
        tau_max = self.torque_limits(plant) if s.tau_max is None else s.tau_max  # the rig's own limits
        fx = check_disturbances(
            check_effects(tau_max, s.noise_std, s.seed, self.dof, self._inputs),
            grid.dt,
            self.dof,
            self._inputs,
            s.torque_noise_std,
            s.torque_factor,
            s.delay,
            s.pulses,
        )
        if not self._rk4_checked:
            fx = dataclasses.replace(fx, rk4_unchecked=True)
        if fx.disturbed and feedback is None and source is None:
            raise ValueError(
                "torque_noise_std, torque_factor, delay and pulses act with a state-feedback controller "
                "or an open-loop torque, not with computed torque"
            )
        return Plan(self.name, rows, tabulated, grid, fx, source, feedback)

    def _gains(self, K: ArrayLike) -> Array:
        """Gains (n, 2) or (N, n, 2), every one > 0, as the driver's rows (N or 1, 2n)."""
        gains = finite_array("K", K)
        if gains.shape[-2:] != (self.dof, 2) or gains.ndim not in (2, 3):
            raise ValueError(
                f"K must have shape ({self.dof}, 2) or (N, {self.dof}, 2): a row [K1_i, K2_i] per joint"
            )
        if not np.all(distinct(gains) > 0):
            raise ValueError(
                "K: every K1_i and K2_i must be > 0 (eq. (19): otherwise not asymptotically stable)"
            )
        return gains.reshape(-1, 2 * self.dof)

    def _references(self, reference: object) -> Array:
        """Sinusoid rows (N or 1, 4n) of ``reference`` (see :meth:`_reference_rows`), no table."""
        rows, tabulated = self._reference_rows(reference)
        if rows is None:
            raise ValueError("reference must be sinusoid rows here: a tabulated reference is for a run")
        return rows

    def _reference_rows(self, reference: object) -> tuple[Array | None, Reference | None]:
        """(sinusoid rows (N or 1, 4n), None): per joint amplitude, angular frequency, phase,
        offset, evaluated in C; or (None, reference) for a one-coordinate model's tabulated one."""
        if reference is None:
            reference = PAPER_REFERENCE
        if isinstance(reference, Sinusoid):
            return np.tile(reference.as_array(), self.dof)[np.newaxis], None
        if isinstance(reference, Reference):
            if self.dof != 1:
                raise ValueError(
                    f"reference: a tabulated reference (CallableReference, SampledReference) is for a "
                    f"one-coordinate model; {self.name} has {self.dof}: give sinusoid rows of each joint"
                )
            return None, reference
        if isinstance(reference, (str, bytes)) or np.ndim(reference) == 0:  # type: ignore[arg-type]
            raise ValueError(
                "reference must be a Sinusoid, CallableReference, SampledReference or sinusoid rows"
            )
        rows = finite_array("reference", reference)  # type: ignore[arg-type]
        if rows.ndim >= 2 and rows.shape[-2:] == (self.dof, 4):
            rows = rows.reshape(*rows.shape[:-2], 4 * self.dof)
        return as_rows("reference", rows, 4 * self.dof), None

    @staticmethod
    def _open_loop(
        K: object, controller: object, control_period: object, torque: object
    ) -> _engine.TorqueSource | None:
        """The validated torque= of an open-loop run, None for the closed loop (then K is needed)."""
        if torque is None:
            if K is None:
                raise ValueError("K is required: the gains of the closed loop (or give an open-loop torque=)")
            return None
        if K is not None or controller is not None:
            raise ValueError("give either a controller (K, controller) or an open-loop torque, not both")
        if control_period is not None:
            raise ValueError("control_period is for a controller: an open-loop torque is held over each step")
        return _engine.torque_source(torque)

    def simulate(
        self,
        x0: ArrayLike | Scenario | None = None,
        /,
        *,
        scenario: Scenario | None = None,
        K: ArrayLike | None = None,
        plant: ParamsMapping = None,
        controller: ParamsMapping | StateFeedback = None,
        control: Control | None = None,
        **settings: Any,
    ) -> Trajectory:
        """One run, recorded: :meth:`simulate_batch` of one trajectory, the same code bit for bit.

        Parameters
        ----------
        x0 : array_like or Scenario, optional
            (2n,) the initial state, or the Scenario, as for :meth:`simulate_batch`.
        scenario : Scenario, optional
            The run settings, as for :meth:`simulate_batch`; ``record_every`` None records every
            step; ``threads``, ``client`` and ``chunk_size`` are for a batch.
        K, plant, controller
            As for :meth:`simulate_batch`, one trajectory's.
        control : callable or state-feedback law, optional
            Instead of K: a state-feedback law as for :meth:`simulate_batch`, or a Python callable
            ``control(t, x, x_ref, a_ref) -> tau`` of (2n,), (2n,), (n,) arrays returning the
            inputs, called once per step, its torque held over the step (control_period None or
            dt). A callable runs in Python (arm2, 10^4 steps: ~26 us a step returning zeros, ~45 us
            with the LQ law through ``backends.evaluate``, against ~1.3 us for the C loop) and
            applies its own limits, measurements and disturbances (tau_max, noise_std and the
            disturbances must be None).
        **settings
            Any field of :class:`pendulum.Scenario`, over ``scenario``'s.

        Returns
        -------
        Trajectory
            The records, the metrics and the run's settings (``info``).

        Raises
        ------
        SimulationDiverged
            The state left ``divergence_bound`` or a metric overflowed.
        ValueError, TypeError, KeyboardInterrupt
            As for :meth:`simulate_batch`.

        Examples
        --------
        >>> import pendulum
        >>> arm = pendulum.Mechanism("arm2")
        >>> run = arm.simulate(K=arm.lq_gains(Q1=20.0, Q2=20.0, R=1.0), t_final=1.0)
        >>> run.q.shape
        (1001, 2)
        """
        s = self._scenario(x0, scenario, settings)
        if s.threads is not None or s.client is not None or s.chunk_size is not None:
            raise ValueError(
                "threads, client and chunk_size are for simulate_batch: simulate runs one trajectory"
            )
        params, law = _control_law(controller, control)
        record_every = 1 if s.record_every is None else s.record_every
        if law is not None and not isinstance(law, STATE_FEEDBACK):
            return self._simulate_user(law, s, K, plant, params, record_every)
        gains = None if K is None else finite_array("K", K)
        if gains is not None and gains.ndim != 2:
            raise ValueError(f"K must have shape ({self.dof}, 2) for one trajectory, got {gains.shape}")
        start = None if s.x0 is None else finite_array("x0", s.x0, 2 * self.dof)
        if start is not None and start.ndim != 1:
            raise ValueError(f"x0 must have shape ({2 * self.dof},) for one trajectory, got {start.shape}")
        plan = self._plan(s.with_(x0=start), gains, plant, params, law, record_every)
        batch = run_batch(plan, s.with_(threads=1), 1)
        if len(batch) != 1:
            raise ValueError("simulate runs one trajectory: give one row of plant, controller and reference")
        if batch.diverged[0] or batch.trajectories is None:
            raise SimulationDiverged(
                float(batch.diverged_time[0]), _engine.divergence_bound(s.divergence_bound)
            )
        kind = (
            "state feedback" if law is not None else "open-loop torque" if plan.torque is not None else "lq"
        )
        info = self._info(plan, kind)
        metrics = (batch.rms_error[0], batch.max_abs_error_after[0], batch.max_abs_torque[0])
        return self._trajectory(batch.t, batch.trajectories[0], metrics, plan.grid, info)

    def _trajectory(
        self, t: Array, record: Array, metrics: Any, grid: _engine.TimeGrid, info: dict[str, Any]
    ) -> Trajectory:
        return Trajectory.from_record(
            t,
            record,
            self.dof,
            metrics,
            self._inputs,
            metric_after=grid.metric_from_step * grid.dt,
            model=self.name,
            info=info,
        )

    def _info(self, plan: Plan, kind: str) -> dict[str, Any]:
        """The settings of one run, JSON-ready: what its :class:`Trajectory` records in ``info``."""
        rows, grid, fx = plan.rows, plan.grid, plan.effects
        lq = kind == "lq"
        return {
            "K": rows["K"][0].reshape(self.dof, 2).tolist() if lq else None,
            "controller_params": self._mapping(rows["controller"][0]) if lq else None,
            "plant_params": self._mapping(rows["plant"][0]),
            "x0": rows["x0"][0].tolist(),
            "dt": grid.dt,
            "t_final": grid.t_final,
            "control_period": None if grid.hold_steps == 0 else grid.hold_steps * grid.dt,
            "control": kind,
            "tau_max": None if fx.tau_max is None else fx.tau_max[0].tolist(),
            "noise_std": None if fx.noise_std is None else fx.noise_std[0].tolist(),
            "seed": fx.seed if fx.noise_std is not None else None,
        }

    def _simulate_user(
        self,
        control: Control,
        s: Scenario,
        K: ArrayLike | None,
        plant: ParamsMapping,
        controller: ParamsMapping,
        record_every: int,
    ) -> Trajectory:
        if not callable(control):
            raise ValueError("control must be a callable control(t, x, x_ref, a_ref) -> tau")
        if s.tau_max is not None or s.noise_std is not None or s.disturbed:
            raise ValueError(
                "tau_max, noise_std and the disturbances act in the C engine's loop: a Python "
                "control applies its own limits, measurements and disturbances"
            )
        if K is not None or controller is not None or s.torque is not None:
            raise ValueError("a user control replaces K, controller and torque: give none of them")
        grid = _engine.time_grid(
            s.t_final, s.dt, s.control_period, positive_int("record_every", record_every), s.metric_after
        )
        if grid.hold_steps not in (0, 1):
            raise ValueError("a user controller is sampled at every step: control_period must be None or dt")
        nx = 2 * self.dof
        start = np.zeros(nx) if s.x0 is None else finite_array("x0", s.x0, nx)
        if start.ndim != 1:
            raise ValueError(f"x0 must have shape ({nx},) for one trajectory, got {start.shape}")
        p = as_rows("plant", self.params(plant, "plant"), len(self.parameter_names))
        sinusoids, tabulated = self._reference_rows(s.reference)
        if len(p) != 1 or (sinusoids is not None and len(sinusoids) != 1):
            raise ValueError("simulate runs one trajectory: give one row of plant and reference")
        spec = _engine.RunSpec(
            x0=start[np.newaxis],
            p_plant=p,
            p_ctrl=p,  # unused
            K=np.ones((1, nx)),  # unused
            sinusoids=sinusoids,
            reference=tabulated,
            count=1,
            model=self.name,
        )
        bound = _engine.divergence_bound(s.divergence_bound)
        run = _engine.run_user_controller(control, spec, grid, bound, _engine.progress_callback(s.progress))
        summary = run.summaries[0]
        if summary[nx + 3] or run.records is None:
            raise SimulationDiverged(float(summary[nx + 4]), bound)
        plan = Plan(
            self.name, {"x0": start[np.newaxis], "K": spec.K, "plant": p, "controller": p}, None, grid
        )
        return self._trajectory(run.t, run.records[0], summary[nx : nx + 3], grid, self._info(plan, "user"))

    def error_eigenvalues(self, K: ArrayLike) -> NDArray[np.complex128]:
        """The closed-loop error eigenvalues of each joint under the gains K (eq. (19)).

        Parameters
        ----------
        K : array_like (n, 2)
            A row [K1_i, K2_i] per joint, every one > 0.

        Returns
        -------
        ndarray of complex (n, 2)
            The two eigenvalues of each joint's error dynamics.

        Raises
        ------
        ValueError
            K of the wrong shape or not positive; a model with joints that have no motor.
        """
        self.require_computed_torque()
        gains = finite_array("K", K)
        if gains.shape != (self.dof, 2) or not np.all(gains > 0):
            raise ValueError(f"K must be {self.dof} rows [K1_i, K2_i], all > 0, got shape {gains.shape}")
        parts = self._eval("error_eigenvalues", gains.ravel())[0].reshape(self.dof, 2, 2)
        return parts[..., 0] + 1j * parts[..., 1]

    # ------------------------------------------------------------------ linear designs (eq. (9)-(10))

    def holding_torque(self, x_eq: ArrayLike, params: ParamsMapping = None) -> Array:
        """The input u_eq that holds the state x_eq at rest: xdot(x_eq, u_eq) = 0.

        The generalised forces that hold q at rest are the inverse dynamics at zero velocity and
        acceleration, tau = h(q, 0) (gravity; friction vanishes at rest); the inputs reach them
        through S = M(q) B_qd, B_qd the velocity rows of the generated ``jacobian_u``, so u_eq solves
        S u = tau (least squares; exact for a fully actuated model). An underactuated model holds
        only the q whose unactuated generalised forces vanish there.

        Parameters
        ----------
        x_eq : array_like (2n,)
            The state [q, qd]; qd must be 0.
        params : mapping of str to float, optional
            One parameter set; missing names take the defaults.

        Returns
        -------
        ndarray (m,)
            u_eq [N m].

        Raises
        ------
        ValueError
            x_eq is not a finite (2n,) state, has a velocity, or no input holds it (the message
            names the coordinates that are left accelerating and the force they would need).
        """
        p = self._one_params(params)
        x = self._one_state("x_eq", x_eq)
        n = self.dof
        moving = [name for name, v in zip(self.state_names[n:], x[n:]) if v != 0]
        if moving:
            raise ValueError(
                f"x_eq must be at rest: an equilibrium has zero velocity, got {', '.join(moving)} != 0"
            )
        tau = self._eval("inverse_dynamics", x, np.zeros(n), p)[0].reshape(n)
        S = self.mass_matrix(x[:n], self._mapping(p)) @ self._input_jacobian(x, np.zeros(self._inputs), p)[n:]
        u = np.asarray(np.linalg.lstsq(S, tau, rcond=None)[0], dtype=np.float64)
        rates = self._eval("xdot", x, u, p)[0].reshape(2 * n)
        left = np.abs(rates[n:]) > EQUILIBRIUM_TOLERANCE
        if left.any():
            residual = tau - S @ u
            # the coordinates whose force no input supplies (the unactuated ones); the others
            # accelerate only through the coupling of M(q)
            short = np.abs(residual) > 1e-12 * max(float(np.max(np.abs(tau))), 1.0)
            unactuated = set(getattr(metadata(self.name), "UNACTUATED_JOINTS", ()))
            names = ", ".join(
                f"{self.state_names[i]}{' (unactuated)' if i + 1 in unactuated else ''} "
                f"({residual[i]:.6g} N m)"
                for i in np.flatnonzero(short if short.any() else left)
            )
            raise ValueError(
                f"x_eq = {x.tolist()} is not an equilibrium of {self.name}: no input torque holds it; "
                f"the generalised force it needs at rest (inverse dynamics) is not supplied at {names}, "
                f"so |qdd| = {np.max(np.abs(rates[n:])):.3g} rad/s^2 > {EQUILIBRIUM_TOLERANCE:g}"
            )
        return u

    def linearise(
        self, x_eq: ArrayLike, u_eq: ArrayLike | None = None, params: ParamsMapping = None
    ) -> tuple[Array, Array]:
        """(A, B) = (df/dx, df/du) of x' = f(x, u) at (x_eq, u_eq), eq. (9)-(10).

        From the generated ``jacobian_x`` and ``jacobian_u`` on this mechanism's backend.

        Parameters
        ----------
        x_eq : array_like (2n,)
            The state [q, qd].
        u_eq : array_like (m,), optional
            The input there; default :meth:`holding_torque` (x_eq must then be an equilibrium).
            Given, any operating point is linearised, equilibrium or not.
        params : mapping of str to float, optional
            One parameter set; missing names take the defaults.

        Returns
        -------
        A : ndarray (2n, 2n)
            df/dx.
        B : ndarray (2n, m)
            df/du.

        Raises
        ------
        ValueError
            An invalid state, input or parameter set; without u_eq, a state no input holds.
        """
        x, u, p = self._operating_point(x_eq, u_eq, params, equilibrium=False)
        return self._jacobians(x, u, p)

    def lqr(
        self,
        Q: ArrayLike,
        R: ArrayLike,
        *,
        x_eq: ArrayLike | None = None,
        u_eq: ArrayLike | None = None,
        params: ParamsMapping = None,
    ) -> tuple[Array, Array, NDArray[np.complex128]]:
        """LQR about an equilibrium, (K, S, E) in control.lqr's convention.

        The law u = u_eq - K (x - x_eq) (angles wrapped, see
        :func:`pendulum.core.linear_design.state_difference`) minimises the integral of
        dx'Q dx + du'R du on the linearisation at x_eq (scipy's ``solve_continuous_are``).

        Parameters
        ----------
        Q : array_like (2n, 2n)
            The state weight (or 2n diagonal weights, or a scalar), symmetric, >= 0.
        R : array_like (m, m)
            The input weight (or m diagonal weights, or a scalar), symmetric, > 0.
        x_eq : array_like (2n,), optional
            The equilibrium; None: the computed-torque design's linear system, the n double
            integrators of eq. (13) (fully actuated models only), whose K for diagonal weights is
            eq. (16)'s (:meth:`lq_gains`).
        u_eq : array_like (m,), optional
            The input that holds x_eq; default :meth:`holding_torque`.
        params : mapping of str to float, optional
            The model's parameters (the controller's model); default the defaults.

        Returns
        -------
        K : ndarray (m, 2n)
            The gain.
        S : ndarray (2n, 2n)
            The stabilising Riccati solution.
        E : ndarray of complex (2n,)
            The closed-loop eigenvalues eig(A - B K).

        Raises
        ------
        ValueError
            Bad weights or x_eq (not an equilibrium); the linearisation not stabilisable, or
            (Q, A) not detectable (naming the modes).

        Examples
        --------
        >>> import numpy as np, pendulum
        >>> arm = pendulum.Mechanism("arm2")
        >>> K, S, E = arm.lqr(np.eye(4), np.eye(2), x_eq=[np.pi, 0.0, 0.0, 0.0])
        >>> bool(np.all(E.real < 0))
        True
        """
        A, B = self._design_system(x_eq, u_eq, params)
        return linear_design.lqr(A, B, Q, R)

    def c2d(
        self,
        h: float,
        *,
        x_eq: ArrayLike | None = None,
        u_eq: ArrayLike | None = None,
        params: ParamsMapping = None,
    ) -> tuple[Array, Array]:
        """The exact zero-order hold (Ad, Bd) of the linearisation over a sample period h.

        As control.c2d(sys, h, 'zoh'): Ad = e^{A h}, Bd = int_0^h e^{A s} ds B (scipy.linalg.expm of
        the augmented matrix). With x_eq None, the computed-torque design's n double integrators
        (eq. (13)) in closed form, per joint Ad = [[1, h], [0, 1]], Bd = [h^2/2, h]
        (:func:`pendulum.core.linear_design.double_integrator_zoh`).

        Parameters
        ----------
        h : float
            The sample period [s], > 0.
        x_eq, u_eq, params : optional
            The operating point and the model's parameters, as for :meth:`lqr`.

        Returns
        -------
        Ad : ndarray (2n, 2n)
        Bd : ndarray (2n, m)

        Raises
        ------
        ValueError
            As for :meth:`lqr`; a period that is not > 0.
        """
        if x_eq is None:
            self._design_system(None, u_eq, params)  # the same refusals as lqr
            return linear_design.double_integrator_zoh(h, self.dof)
        return linear_design.zoh(*self._design_system(x_eq, u_eq, params), h)

    def dlqr(
        self,
        Q: ArrayLike,
        R: ArrayLike,
        h: float,
        *,
        x_eq: ArrayLike | None = None,
        u_eq: ArrayLike | None = None,
        params: ParamsMapping = None,
    ) -> tuple[Array, Array, NDArray[np.complex128]]:
        """Discrete-time LQR of :meth:`c2d` at period h, (K, S, E) in control.dlqr's convention.

        u_k = u_eq - K (x_k - x_eq), held over each period, minimises the sum of
        dx_k'Q dx_k + du_k'R du_k (scipy's ``solve_discrete_are``). With x_eq None (the
        computed-torque double integrators) K is the gain of the sampled v, not of the torque.

        Parameters
        ----------
        Q, R : array_like
            The weights, as for :meth:`lqr`.
        h : float
            The sample period [s], > 0.
        x_eq, u_eq, params : optional
            As for :meth:`lqr`.

        Returns
        -------
        K : ndarray (m, 2n)
            The gain.
        S : ndarray (2n, 2n)
            The stabilising solution of the discrete Riccati equation.
        E : ndarray of complex (2n,)
            The eigenvalues of Ad - Bd K.

        Raises
        ------
        ValueError
            As for :meth:`lqr`.
        """
        Ad, Bd = self.c2d(h, x_eq=x_eq, u_eq=u_eq, params=params)
        return linear_design.dlqr(Ad, Bd, Q, R)

    def _design_system(
        self, x_eq: ArrayLike | None, u_eq: ArrayLike | None, params: ParamsMapping
    ) -> tuple[Array, Array]:
        """(A, B) a design works on: the linearisation at an equilibrium, or eq. (13)."""
        if x_eq is None:
            if u_eq is not None or params is not None:
                raise ValueError(
                    "u_eq and params are for a linearisation at x_eq: give x_eq, or neither (the "
                    "computed-torque design's double integrators involve no model)"
                )
            if "lq_gains" not in metadata(self.name).SIGNATURES:
                raise ValueError(
                    f"x_eq is required: {self.name} has no computed-torque design (not every joint has "
                    "an input), so there is no double-integrator system to design on"
                )
            return linear_design.double_integrator(self.dof)
        return self._jacobians(*self._operating_point(x_eq, u_eq, params, equilibrium=True))

    @property
    def _inputs(self) -> int:
        return len(self.input_names)

    def _one_params(self, params: ParamsMapping) -> Array:
        p = self.params(params)
        if p.ndim != 1:
            raise ValueError("params must be one parameter set (a mapping of names to scalars)")
        return np.array(p, dtype=np.float64)

    def _mapping(self, p: Array) -> dict[str, float]:
        return {name: float(v) for name, v in zip(self.parameter_names, p)}

    def _one_state(self, name: str, value: ArrayLike) -> Array:
        x = finite_array(name, value, 2 * self.dof)
        if x.ndim != 1:
            raise ValueError(f"{name} must be one state of {2 * self.dof} values, got shape {x.shape}")
        return np.array(x, dtype=np.float64)

    def _operating_point(
        self, x_eq: ArrayLike, u_eq: ArrayLike | None, params: ParamsMapping, equilibrium: bool
    ) -> tuple[Array, Array, Array]:
        """Validated (x, u, p); u from :meth:`holding_torque` when not given; with ``equilibrium``
        a given u must hold x (|xdot| <= EQUILIBRIUM_TOLERANCE)."""
        if u_eq is None:
            u = self.holding_torque(x_eq, params)
            return self._one_state("x_eq", x_eq), u, self._one_params(params)
        p = self._one_params(params)
        x = self._one_state("x_eq", x_eq)
        u = np.array(finite_array("u_eq", u_eq, self._inputs), dtype=np.float64)
        if u.ndim != 1:
            raise ValueError(f"u_eq must be one input of {self._inputs} values, got shape {u.shape}")
        if equilibrium:
            rates = self._eval("xdot", x, u, p)[0].reshape(2 * self.dof)
            worst = int(np.argmax(np.abs(rates)))
            if not abs(rates[worst]) <= EQUILIBRIUM_TOLERANCE:
                raise ValueError(
                    f"(x_eq, u_eq) is not an equilibrium of {self.name}: d{self.state_names[worst]}/dt = "
                    f"{rates[worst]:.6g} (|xdot| must be <= {EQUILIBRIUM_TOLERANCE:g}); leave u_eq out for "
                    "the torque that holds x_eq"
                )
        return x, u, p

    def _slot(self, argument: str) -> tuple[str, ...]:
        """The element names of a generated argument (metadata SLOTS), e.g. "x_ref"."""
        return tuple(metadata(self.name).SLOTS[argument])

    def _input_jacobian(self, x: Array, u: Array, p: Array) -> Array:
        return self._eval("jacobian_u", x, u, p)[0].reshape(2 * self.dof, self._inputs)

    def _jacobians(self, x: Array, u: Array, p: Array) -> tuple[Array, Array]:
        nx = 2 * self.dof
        A = self._eval("jacobian_x", x, u, p)[0].reshape(nx, nx)
        return A, self._input_jacobian(x, u, p)


def mechanism(name: str, backend: str = "c") -> Mechanism:
    """The generated model ``name`` as a :class:`Mechanism`.

    Parameters
    ----------
    name : str
        A model of :func:`mechanisms`.
    backend : {"c", "casadi"}, optional
        Which generated code evaluates it.

    Returns
    -------
    Mechanism

    Raises
    ------
    KeyError
        An unknown model (the message lists the known ones).
    ValueError
        An unknown backend.
    """
    return Mechanism(name, backend)
