"""Every derived mechanism through one API: names, sizes and rules come from its generated metadata.

``mechanisms()`` lists the models ``make derive`` generated (the paper's pendulum and the planar
arms); ``mechanism(name)`` evaluates their generated functions on either backend, vectorised over
leading dimensions like :class:`pendulum.Model`. Nothing here knows a model by name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum import _generated
from pendulum.core import _engine, linear_design
from pendulum.core._checks import check_rule, distinct, finite_array, positive_int
from pendulum.core._saturation_noise import check_disturbances, check_effects
from pendulum.core.backends import BACKENDS, check_model, check_points, evaluate, get_backend, metadata
from pendulum.core.batch import BatchResult, _rows, check_trajectories, run_batch
from pendulum.core.reference import PAPER_REFERENCE
from pendulum.core.state_feedback import (
    LQRController,
    StateFeedback,
    SwitchedController,
    TVLQRController,
    feedback_rows,
)
from pendulum.paper.simulate import SimulationDiverged

if TYPE_CHECKING:  # casadi is imported when .casadi is first asked for, not with pendulum
    from distributed import Client

    from pendulum.core.casadi_functions import CasadiModel

Array = NDArray[np.float64]
ParamsMapping = Mapping[str, ArrayLike] | None
#: |xdot| above this [rad/s, rad/s^2] means a state (and input) is not an equilibrium.
EQUILIBRIUM_TOLERANCE = 1e-9


def mechanisms() -> list[str]:
    """The names of the generated models, e.g. ``['arm2', 'arm3', 'pendulum']``: those installed
    with the package, and those :func:`pendulum.load_mechanism` loaded in this process."""
    return sorted(_generated.models())


@dataclass(frozen=True)
class RestConfiguration:
    """An equilibrium with every coordinate at 0 or pi (qd = 0, u = 0), linearised there."""

    q: tuple[float, ...]
    eigenvalues: tuple[complex, ...]
    unstable_directions: int
    kind: str  # "stable", "unstable (k unstable directions)" or "marginal"


def stability_class(eigenvalues: NDArray[np.complex128], rtol: float = 1e-12) -> tuple[str, int]:
    """('stable' | 'unstable (k unstable directions)' | 'marginal', k) from a linearisation's eigenvalues."""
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
    """The generated functions of one model on the "c" (default) or "casadi" backend."""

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
        """Each parameter's rule, name -> "positive" (> 0) or "nonnegative" (>= 0), in parameter order."""
        return dict(self._rules)

    @property
    def casadi(self) -> CasadiModel:
        """The generated ``casadi.Function`` objects and the steps built from them."""
        from pendulum.core.casadi_functions import casadi_model

        return casadi_model(self.name)

    def require_computed_torque(self) -> None:
        """A ValueError naming the joints without a motor, for the paper's controller on a model
        whose input map is not invertible (derive generated its dynamics only)."""
        if self.unactuated_joints:
            joints = ", ".join(str(j) for j in self.unactuated_joints)
            plural = "s" if len(self.unactuated_joints) > 1 else ""
            raise ValueError(
                f"{self.name}: computed torque (eq. (12)) needs a motor at every joint, joint{plural} "
                f"{joints} {'have' if plural else 'has'} none; its dynamics (forward_dynamics, "
                "mass_matrix, jacobian, equilibria) are available, the paper's LQ controller is not"
            )

    def torque_limits(self, params: ParamsMapping = None) -> Array | None:
        """|u_j| <= limit_j [N m] of each input from the model's torque-limit parameters, (..., NU),
        or None for a model without them. The default ``tau_max`` of :meth:`simulate_batch`."""
        if not self._limit_names:
            return None
        p = self.params(params)
        return np.stack([p[..., self.parameter_names.index(name)] for name in self._limit_names], axis=-1)

    # ------------------------------------------------------------------ inputs

    def params(self, params: ParamsMapping = None, name: str = "params") -> Array:
        """The parameter vector (..., P) from a mapping of names to values (or rows of values);
        missing names take the defaults. Each is checked against its rule (> 0 or >= 0). A value
        that is a broadcast (``np.broadcast_to``) stays one: the result is then a read-only view."""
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
        """qdd solving M(q) qdd = tau - h(q, qd) [rad/s^2], (..., n)."""
        return self._points(
            "forward_dynamics",
            self._state(q, qd),
            finite_array("tau", tau, self._inputs),
            self._param_columns(params, "params"),
        )[0]

    def inverse_dynamics(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, params: ParamsMapping = None
    ) -> Array:
        """tau = M(q) qdd + h(q, qd) [N m], (..., n); for an underactuated model the generalised
        forces M qdd + h that B tau must equal (one per coordinate)."""
        return self._points(
            "inverse_dynamics",
            self._state(q, qd),
            self._coordinates("qdd", qdd),
            self._param_columns(params, "params"),
        )[0]

    def mass_matrix(self, q: ArrayLike, params: ParamsMapping = None) -> Array:
        """M(q) [kg m^2], (..., n, n), symmetric positive definite."""
        M = self._points("mass_matrix", self._coordinates("q", q), self._param_columns(params, "params"))[0]
        return (
            M.reshape(*M.shape[:-2], self.dof, self.dof) if self.dof > 1 else M.reshape(*M.shape[:-1], 1, 1)
        )

    def energy(self, q: ArrayLike, qd: ArrayLike, params: ParamsMapping = None) -> Array:
        """``[kinetic, potential, total]`` in J, (..., 3); the potential is 0 hanging straight down."""
        return self._points("energy", self._state(q, qd), self._param_columns(params, "params"))[0]

    # ------------------------------------------------------------------ analysis (eq. (8)-(11))

    def equilibria(self, params: ParamsMapping = None) -> list[RestConfiguration]:
        """The 2^n rest configurations q in {0, pi}^n (eq. (8)), each linearised (eq. (10)) with the
        eigenvalues of the generated Jacobian and the number of unstable directions."""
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
        """Per-joint LQ gains [[K1_i, K2_i]] (eq. (16)) for Q = diag(Q1_i, Q2_i), R = diag(R_i),
        each a length-n sequence (a scalar is used for every joint).

        Only diagonal weights: with them the n double integrators of eq. (13) decouple and each
        joint has the closed form of eq. (16). A weight matrix is refused, since off-diagonal
        terms couple the joints and leave no closed form (use scipy.linalg.solve_continuous_are).
        """
        self.require_computed_torque()
        K = self._eval("lq_gains", self._weights(Q1, Q2, R))[0]
        return K.reshape(self.dof, 2)

    def riccati_solution(self, Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike) -> Array:
        """P (2n, 2n) of A'P + PA - P B R^-1 B'P + Q = 0 for the Brunovsky form (eq. (13), (15)),
        generated from derive: each joint's block R [[K1 K2, K1], [K1, K2]] at (i, i), (i, n + i),
        (n + i, n + i), zeros elsewhere. Weights as for :meth:`lq_gains`."""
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

    def _references(self, reference: ArrayLike | None) -> Array:
        """Sinusoid rows (N or 1, 4n): per joint amplitude, angular frequency, phase, offset."""
        if reference is None:
            return np.tile(PAPER_REFERENCE.as_array(), self.dof)[np.newaxis]
        rows = finite_array("reference", reference)
        if rows.ndim >= 2 and rows.shape[-2:] == (self.dof, 4):
            rows = rows.reshape(*rows.shape[:-2], 4 * self.dof)
        return _rows("reference", rows, 4 * self.dof)

    def simulate_batch(
        self,
        x0: ArrayLike | None = None,
        *,
        K: ArrayLike | None = None,
        plant: ParamsMapping = None,
        controller: ParamsMapping | StateFeedback = None,
        reference: ArrayLike | None = None,
        t_final: float = 10.0,
        dt: float = 1e-3,
        control_period: float | None = None,
        record_every: int | None = None,
        metric_after: float | None = None,
        threads: int | None = None,
        divergence_bound: float = 1e6,
        n: int | None = None,
        progress: _engine.Progress | None = None,
        torque: object = None,
        tau_max: ArrayLike | None = None,
        noise_std: ArrayLike | None = None,
        seed: int = 0,
        trajectory_offset: int = 0,
        client: Client | None = None,
        chunk_size: int | None = None,
        torque_noise_std: ArrayLike | None = None,
        torque_factor: ArrayLike | None = None,
        delay: ArrayLike | None = None,
        pulses: ArrayLike | None = None,
    ) -> BatchResult:
        """N closed loops of LQ computed torque (eq. (12), (17) per joint) with RK4 in C.

        Args:
            x0: (2n,) or (N, 2n) initial states [q, qd]; default rest.
            K: (n, 2) or (N, n, 2) gains, a row [K1_i, K2_i] per joint (see :meth:`lq_gains`).
            plant, controller: mappings of parameter names to values or (N,) rows; missing names
                take the defaults. The controller's model may differ from the plant.
            reference: per-joint sinusoids, (n, 4) or (N, n, 4) (or rows of 4n) of amplitude,
                angular frequency, phase, offset; default the paper's 0.1 cos(pi t / 2) on every joint.
            torque: open loop instead of K and controller (both must then be None): the joint
                torques held over each step, shared by every trajectory, as ``torque=`` of
                :func:`pendulum.simulate` with a row of n torques per step: (n_steps, n) or
                (n_steps + 1, n) samples, a SampledTorque of (S, n) rows, or a callable t -> (n,).
            tau_max: joint torque saturation |tau_i| <= tau_max_i [N m]: a scalar for every joint,
                (n,) per joint or (N, n) per trajectory and joint (> 0, inf: none). Default: the
                plant's torque-limit parameters for a model that has them (the double pendulum
                rig's tl1, tl2, see :meth:`torque_limits`), else none.
            noise_std: measurement noise seen by the controller: (2,) [std of q, std of qd] of
                every joint, (n, 2) a row per joint or (N, n, 2) per trajectory [rad, rad/s].
            seed, trajectory_offset, client, chunk_size: as for :func:`pendulum.simulate_batch`.
            controller: also a full-state feedback law of :mod:`pendulum.core.state_feedback`
                (LQRController, TVLQRController, SwitchedController) instead of K: any model,
                actuated or not; the records' reference is then the law's x_ref (a_ref 0).
            torque_noise_std, torque_factor, delay, pulses: the benchmark's disturbances (with a
                state-feedback controller or an open-loop torque): Gaussian noise [N m] on the
                applied torque, applied = factor x commanded, measurements delay [s] late
                (round(delay / dt) steps), and Gaussian torque pulses (P, 4) or (N, P, 4) rows
                (t_center, sigma, amplitude, joint index) on any joint; see simulate.h.
            Other arguments as for :func:`pendulum.simulate_batch`, whose summaries this returns
            (``final_state`` (N, 2n); the errors are e = q_d - q over all joints).
        """
        feedback = None
        if isinstance(controller, (LQRController, TVLQRController, SwitchedController)):
            if K is not None or torque is not None or reference is not None:
                raise ValueError(
                    "a state-feedback controller replaces K, torque and reference: give none of them"
                )
            feedback = feedback_rows(controller, self.dof, self._inputs)
            controller = None
            source = None
        else:
            if torque is None:
                self.require_computed_torque()
            source = self._open_loop(K, controller, control_period, torque)
        grid = _engine.time_grid(t_final, dt, control_period, record_every, metric_after)
        nx = 2 * self.dof
        start = np.zeros(nx) if x0 is None else finite_array("x0", x0, nx)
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
            "x0": _rows("x0", start, nx),
            "K": self._gains(gains),
            **{
                name: _rows(name, columns.join(), len(self.parameter_names))
                for name, columns in models.items()
            },
            "reference": self._references(reference),
        }
        if tau_max is None:  # the rig's own limits, from the plant's parameters
            tau_max = self.torque_limits(plant)
        fx = check_disturbances(
            check_effects(tau_max, noise_std, seed, self.dof, self._inputs),
            grid.dt,
            self.dof,
            self._inputs,
            torque_noise_std,
            torque_factor,
            delay,
            pulses,
        )
        if fx.disturbed and feedback is None and source is None:
            raise ValueError(
                "torque_noise_std, torque_factor, delay and pulses act with a state-feedback controller "
                "or an open-loop torque, not with computed torque"
            )
        return run_batch(
            self.name,
            rows,
            None,
            grid,
            n=n,
            threads=threads,
            divergence_bound=divergence_bound,
            progress=progress,
            torque=source,
            effects=fx,
            trajectory_offset=trajectory_offset,
            client=client,
            chunk_size=chunk_size,
            feedback=feedback,
        )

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
        x0: ArrayLike | None = None,
        *,
        K: ArrayLike | None = None,
        plant: ParamsMapping = None,
        controller: ParamsMapping | StateFeedback = None,
        reference: ArrayLike | None = None,
        t_final: float = 10.0,
        dt: float = 1e-3,
        control_period: float | None = None,
        record_every: int = 1,
        metric_after: float | None = None,
        divergence_bound: float = 1e6,
        progress: _engine.Progress | None = None,
        torque: object = None,
        control: _engine.UserController | None = None,
        tau_max: ArrayLike | None = None,
        noise_std: ArrayLike | None = None,
        seed: int = 0,
        torque_noise_std: ArrayLike | None = None,
        torque_factor: ArrayLike | None = None,
        delay: ArrayLike | None = None,
        pulses: ArrayLike | None = None,
    ) -> Trajectory:
        """One closed loop, recorded: :meth:`simulate_batch` of one trajectory, the same code bit
        for bit. Raises SimulationDiverged when it diverges. ``torque``: open loop, as for
        :meth:`simulate_batch` (K and controller None).

        ``control``: a user controller instead of K and controller (both None), a callable
        ``control(t, x, x_ref, a_ref) -> tau`` of (2n,), (2n,), (n,) arrays returning (n,) joint
        torques; called once per step, its torque held over the step (sampled-data control,
        control_period None or dt), as ``controller=callable`` of :func:`pendulum.simulate`. It
        runs in Python: measured on arm2 (10^4 steps), ~26 us a step with a controller returning
        np.zeros(2) and ~45 us with the LQ law through ``backends.evaluate``, against ~1.3 us a
        step for the C driver's sampled-data loop of one trajectory (~0.8 us open loop).

        ``tau_max``, ``noise_std``, ``seed``: saturation and measurement noise as for
        :meth:`simulate_batch` (one trajectory: its global index is 0); not with ``control``; so
        too ``controller`` (a state-feedback law) and the disturbances ``torque_noise_std``,
        ``torque_factor``, ``delay``, ``pulses``.
        """
        if control is not None:
            disturbances = (torque_noise_std, torque_factor, delay, pulses)
            if tau_max is not None or noise_std is not None or any(d is not None for d in disturbances):
                raise ValueError(
                    "tau_max, noise_std and the disturbances act in the C engine's loop: a Python "
                    "control applies its own limits, measurements and disturbances"
                )
            if isinstance(controller, (LQRController, TVLQRController, SwitchedController)):
                raise ValueError("a user control replaces K, controller and torque: give none of them")
            return self._simulate_user(
                control,
                x0,
                K,
                plant,
                controller,
                reference,
                t_final,
                dt,
                control_period,
                record_every,
                metric_after,
                divergence_bound,
                progress,
                torque,
            )
        gains = None if K is None else finite_array("K", K)
        if gains is not None and gains.ndim != 2:
            raise ValueError(f"K must have shape ({self.dof}, 2) for one trajectory, got {gains.shape}")
        start = None if x0 is None else finite_array("x0", x0, 2 * self.dof)
        if start is not None and start.ndim != 1:
            raise ValueError(f"x0 must have shape ({2 * self.dof},) for one trajectory, got {start.shape}")
        batch = self.simulate_batch(
            start,
            K=gains,
            plant=plant,
            controller=controller,
            reference=reference,
            t_final=t_final,
            dt=dt,
            control_period=control_period,
            record_every=record_every,
            metric_after=metric_after,
            threads=1,
            divergence_bound=divergence_bound,
            n=1,
            progress=progress,
            torque=torque,
            tau_max=tau_max,
            noise_std=noise_std,
            seed=seed,
            torque_noise_std=torque_noise_std,
            torque_factor=torque_factor,
            delay=delay,
            pulses=pulses,
        )
        if len(batch) != 1:
            raise ValueError("simulate runs one trajectory: give one row of plant, controller and reference")
        if batch.diverged[0] or batch.trajectories is None:
            raise SimulationDiverged(
                float(batch.diverged_time[0]), _engine.divergence_bound(divergence_bound)
            )
        metrics = (batch.rms_error[0], batch.max_abs_error_after[0], batch.max_abs_torque[0])
        return Trajectory.from_record(batch.t, batch.trajectories[0], self.dof, metrics, self._inputs)

    def _simulate_user(
        self,
        control: _engine.UserController,
        x0: ArrayLike | None,
        K: ArrayLike | None,
        plant: ParamsMapping,
        controller: ParamsMapping,
        reference: ArrayLike | None,
        t_final: float,
        dt: float,
        control_period: float | None,
        record_every: int,
        metric_after: float | None,
        divergence_bound: float,
        progress: _engine.Progress | None,
        torque: object,
    ) -> Trajectory:
        if not callable(control):
            raise ValueError("control must be a callable control(t, x, x_ref, a_ref) -> tau")
        if K is not None or controller is not None or torque is not None:
            raise ValueError("a user control replaces K, controller and torque: give none of them")
        grid = _engine.time_grid(
            t_final, dt, control_period, positive_int("record_every", record_every), metric_after
        )
        if grid.hold_steps not in (0, 1):
            raise ValueError("a user controller is sampled at every step: control_period must be None or dt")
        nx = 2 * self.dof
        start = np.zeros(nx) if x0 is None else finite_array("x0", x0, nx)
        if start.ndim != 1:
            raise ValueError(f"x0 must have shape ({nx},) for one trajectory, got {start.shape}")
        p = _rows("plant", self.params(plant, "plant"), len(self.parameter_names))
        ref = self._references(reference)
        if len(p) != 1 or len(ref) != 1:
            raise ValueError("simulate runs one trajectory: give one row of plant and reference")
        spec = _engine.RunSpec(
            x0=start[np.newaxis],
            p_plant=p,
            p_ctrl=p,  # unused
            K=np.ones((1, nx)),  # unused
            sinusoids=ref,
            reference=None,
            count=1,
            model=self.name,
        )
        bound = _engine.divergence_bound(divergence_bound)
        run = _engine.run_user_controller(control, spec, grid, bound, _engine.progress_callback(progress))
        summary = run.summaries[0]
        if summary[nx + 3] or run.records is None:
            raise SimulationDiverged(float(summary[nx + 4]), bound)
        return Trajectory.from_record(run.t, run.records[0], self.dof, summary[nx : nx + 3], self._inputs)

    def error_eigenvalues(self, K: ArrayLike) -> NDArray[np.complex128]:
        """The closed-loop error eigenvalues of each joint (eq. (19)), (n, 2)."""
        self.require_computed_torque()
        gains = finite_array("K", K)
        if gains.shape != (self.dof, 2) or not np.all(gains > 0):
            raise ValueError(f"K must be {self.dof} rows [K1_i, K2_i], all > 0, got shape {gains.shape}")
        parts = self._eval("error_eigenvalues", gains.ravel())[0].reshape(self.dof, 2, 2)
        return parts[..., 0] + 1j * parts[..., 1]

    # ------------------------------------------------------------------ linear designs (eq. (9)-(10))

    def holding_torque(self, x_eq: ArrayLike, params: ParamsMapping = None) -> Array:
        """The input u_eq (m,) that holds the state x_eq at rest: xdot(x_eq, u_eq) = 0.

        The generalised forces that hold q at rest are the inverse dynamics at zero velocity and
        acceleration, tau = h(q, 0) (gravity; friction vanishes at rest); the inputs reach them
        through S = M(q) B_qd, B_qd the velocity rows of the generated ``jacobian_u``, so
        u_eq solves S u = tau (least squares; exact for a fully actuated model). An underactuated
        model holds only the q whose unactuated generalised forces vanish there.

        Args:
            x_eq: (2n,) the state [q, qd]; qd must be 0.
            params: parameter names to scalars; missing names take the defaults.

        Raises:
            ValueError: x_eq is not a finite (2n,) state, has a velocity, or no input holds it
                (the message names the coordinates that are left accelerating and the force
                they would need).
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
        """(A, B) = (df/dx, df/du) of x' = f(x, u) at (x_eq, u_eq), eq. (9)-(10), from the generated
        ``jacobian_x`` and ``jacobian_u`` on this mechanism's backend.

        Args:
            x_eq: (2n,) the state [q, qd].
            u_eq: (m,) the input there; default :meth:`holding_torque` (x_eq must then be an
                equilibrium). Given, any operating point is linearised, equilibrium or not.
            params: parameter names to scalars; missing names take the defaults.

        Returns:
            A (2n, 2n) and B (2n, m).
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
        """LQR about an equilibrium, (K, S, E) in control.lqr's convention (scipy's
        ``solve_continuous_are``): the law u = u_eq - K (x ⊖ x_eq) (angles wrapped, see
        :func:`pendulum.core.linear_design.state_difference`) minimises the integral of
        dx'Q dx + du'R du on the linearisation at x_eq.

        Args:
            Q: (2n, 2n) state weight (or 2n diagonal weights, or a scalar), symmetric, >= 0.
            R: (m, m) input weight (or m diagonal weights, or a scalar), symmetric, > 0.
            x_eq: (2n,) the equilibrium; None: the computed-torque design's linear system, the n
                double integrators of eq. (13) (fully actuated models only), whose K for
                diagonal weights is eq. (16)'s (:meth:`lq_gains`).
            u_eq: (m,) the input that holds x_eq; default :meth:`holding_torque`.
            params: the model's parameters (the controller's model); default the defaults.

        Returns:
            K (m, 2n), S (2n, 2n) the stabilising Riccati solution, E (2n,) eig(A - B K).

        Raises:
            ValueError: bad weights or x_eq (not an equilibrium); the linearisation not
                stabilisable, or (Q, A) not detectable (naming the modes).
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
        """The exact zero-order hold (Ad, Bd) of the linearisation over a sample period h [s], as
        control.c2d(sys, h, 'zoh'): Ad = e^{A h}, Bd = int_0^h e^{A s} ds B (scipy.linalg.expm of
        the augmented matrix).

        x_eq None: the computed-torque design's n double integrators (eq. (13)) in closed form,
        per joint Ad = [[1, h], [0, 1]], Bd = [h^2/2, h]
        (:func:`pendulum.core.linear_design.double_integrator_zoh`). Other arguments as for :meth:`lqr`.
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
        """Discrete-time LQR of :meth:`c2d` at period h [s], (K, S, E) in control.dlqr's convention
        (scipy's ``solve_discrete_are``): u_k = u_eq - K (x_k ⊖ x_eq), held over each period,
        minimises the sum of dx_k'Q dx_k + du_k'R du_k; E the eigenvalues of Ad - Bd K.
        Arguments as for :meth:`lqr` (x_eq None: the computed-torque double integrators, whose
        K here is the gain of the sampled v, not of the torque)."""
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


@dataclass(frozen=True)
class Trajectory:
    """One simulated closed loop of a mechanism, sampled every ``record_every`` steps."""

    t: Array  # (S,)
    q: Array  # (S, n)
    qd: Array  # (S, n)
    tau: Array  # (S, NU)
    q_d: Array  # (S, n) the reference
    qd_d: Array  # (S, n)
    qdd_d: Array  # (S, n)
    rms_error: float  # sqrt((1/T) int |e|^2 dt), e = q_d - q over all joints, trapezoid rule
    max_abs_error_after: float  # the largest |e_i| from metric_after on
    max_abs_torque: float

    @property
    def error(self) -> Array:
        """e = q_d - q [rad], (S, n)."""
        return self.q_d - self.q

    @classmethod
    def from_record(
        cls, t: Array, record: Array, n: int, metrics: Any, inputs: int | None = None
    ) -> Trajectory:
        """From the driver's record columns x, u, x_ref, a_ref (n coordinates, ``inputs`` inputs,
        default n) and the metrics (rms error, max |e| after, max |tau|)."""
        rms, after, torque = (float(v) for v in metrics)
        nu = n if inputs is None else inputs
        widths = (n, n, nu, n, n, n)
        edges = np.cumsum((0, *widths))
        q, qd, tau, q_d, qd_d, qdd_d = (record[:, edges[i] : edges[i + 1]] for i in range(6))
        return cls(t, q, qd, tau, q_d, qd_d, qdd_d, rms, after, torque)


def mechanism(name: str, backend: str = "c") -> Mechanism:
    """The generated model ``name`` (see :func:`mechanisms`) on ``backend`` ("c" or "casadi")."""
    return Mechanism(name, backend)
