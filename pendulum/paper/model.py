"""The Python API over the generated functions, the same for both backends.

Arrays broadcast over leading dimensions: ``x`` is (..., 2), parameters are a PendulumParams or
(..., 4) in the order m, L, g, b. Every input is validated before it reaches compiled code.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated.metadata import PARAMETERS
from pendulum.core._checks import all_finite, check_rule, distinct, finite_array
from pendulum.core.backends import Backend, check_backend, evaluate, get_backend
from pendulum.paper.params import PendulumParams

Array = NDArray[np.float64]
ParamsLike = PendulumParams | ArrayLike | None
#: The rules of eq. (15)'s weights.
WEIGHT_RULES = {"Q1": "positive", "Q2": "nonnegative", "R": "positive"}
# the paper's parameters, made once (PendulumParams validates on every construction); read-only
# because every call without parameters shares it
_DEFAULT_PARAMS = PendulumParams().as_array()
_DEFAULT_PARAMS.flags.writeable = False
_NONNEGATIVE = np.array([rule == "nonnegative" for _, _, _, rule, _ in PARAMETERS])


def params_array(value: ParamsLike, name: str = "params") -> Array:
    """Parameters as (..., 4), each column checked against its rule (m, L, g > 0; b >= 0)."""
    if value is None:
        return _DEFAULT_PARAMS
    if isinstance(value, PendulumParams):
        return value.as_array()
    array = finite_array(name, value, last=len(PARAMETERS))
    # every rule at once, on the stored values (a broadcast's once); only a failure goes column by
    # column, for the message
    held = distinct(array)
    if not ((held > 0) | (_NONNEGATIVE & (held == 0))).all():
        for column, (pname, _, _, rule, _) in enumerate(PARAMETERS):
            check_rule(f"{name}: {pname}", array[..., column], rule)
    return array


def weights_array(value: ArrayLike, name: str = "weights") -> Array:
    """LQ weights [Q1, Q2, R] as (..., 3): Q1 > 0 (eq. (19) needs K1 > 0), Q2 >= 0, R > 0."""
    array = finite_array(name, value, last=3)
    for column, (wname, rule) in enumerate(WEIGHT_RULES.items()):
        check_rule(f"{name}: {wname}", array[..., column], rule)
    return array


def gains_array(value: ArrayLike, name: str = "K") -> Array:
    """Gains as (..., 2); K1 > 0 and K2 > 0 make the error dynamics (eq. (18)) asymptotically stable."""
    array = finite_array(name, value, last=2)
    if not (distinct(array) > 0).all():
        raise ValueError(f"{name}: K1 and K2 must be > 0 (eq. (19): otherwise not asymptotically stable)")
    return array


def _state(name: str, value: ArrayLike) -> Array:
    """A state [theta, dtheta] as (..., 2)."""
    return finite_array(name, value, 2)


def _scalar(name: str, value: ArrayLike) -> Array:
    """A scalar-valued input given as (...): the generated functions take it as (..., 1)."""
    array = finite_array(name, value)
    return array.reshape(array.shape + (1,))


def _complex_pairs(parts: Array) -> NDArray[np.complex128]:
    """Rows [re, im] of the generated eigenvalue functions as complex numbers."""
    return parts[..., 0] + 1j * parts[..., 1]


def _loop_inputs(
    x: ArrayLike, x_ref: ArrayLike, a_ref: ArrayLike, K: ArrayLike, plant: ParamsLike, controller: ParamsLike
) -> dict[str, Array]:
    """The validated inputs of the closed loop's generated functions, by argument name."""
    return {
        "x": _state("x", x),
        "x_ref": _state("x_ref", x_ref),
        "a_ref": _scalar("a_ref", a_ref),
        "K": gains_array(K),
        "plant": params_array(plant, "plant"),
        "controller": params_array(controller, "controller"),
    }


class Model:
    """Every generated function of the paper's pendulum, evaluated on the "c" or "casadi" backend.

    Parameters
    ----------
    backend : {"c", "casadi"}, optional
        Which generated code evaluates the functions (default "c"). Use :func:`pendulum.model`
        for the shared instance.

    Raises
    ------
    ValueError
        An unknown backend.
    """

    def __init__(self, backend: str = "c") -> None:
        self.backend: Backend = get_backend(backend, "pendulum")

    def _eval(self, function: str, **inputs: Array) -> list[Array]:
        """``function`` of the validated ``inputs``, given in its argument order under the names
        this API gives them (for messages)."""
        outputs = evaluate(self.backend, function, *inputs.values(), names=tuple(inputs))
        if not all(map(all_finite, outputs)):
            # valid inputs can still overflow (m L^2 near the float range, say): never return NaN
            raise ValueError(f"{function}: the result is not finite for these inputs (overflow)")
        return outputs

    def xdot(self, x: ArrayLike, u: ArrayLike, params: ParamsLike = None) -> Array:
        """``f(x) + g(x) u`` (eq. (6)-(7)) [rad/s, rad/s^2]."""
        return self._eval("xdot", x=_state("x", x), u=_scalar("u", u), params=params_array(params))[0]

    def f(self, x: ArrayLike, params: ParamsLike = None) -> Array:
        """Drift f(x) (eq. (7))."""
        return self._eval("f", x=_state("x", x), params=params_array(params))[0]

    def g(self, x: ArrayLike, params: ParamsLike = None) -> Array:
        """Input vector field g(x) (eq. (7))."""
        return self._eval("g", x=_state("x", x), params=params_array(params))[0]

    def jacobian_x(self, x: ArrayLike, u: ArrayLike, params: ParamsLike = None) -> Array:
        """d xdot / d x, (..., 2, 2) (eq. (9))."""
        return self._eval("jacobian_x", x=_state("x", x), u=_scalar("u", u), params=params_array(params))[0]

    def jacobian_u(self, x: ArrayLike, u: ArrayLike, params: ParamsLike = None) -> Array:
        """d xdot / d u, (..., 2) (eq. (7))."""
        return self._eval("jacobian_u", x=_state("x", x), u=_scalar("u", u), params=params_array(params))[0]

    def inverse_dynamics(self, x: ArrayLike, ddtheta: ArrayLike, params: ParamsLike = None) -> Array:
        """The torque [N m] that gives acceleration ``ddtheta`` (eq. (5)), shape (...,)."""
        out = self._eval(
            "inverse_dynamics",
            x=_state("x", x),
            ddtheta=_scalar("ddtheta", ddtheta),
            params=params_array(params),
        )
        return out[0][..., 0]

    def energy(self, x: ArrayLike, params: ParamsLike = None) -> Array:
        """``[kinetic, potential, total]`` in J (eq. (3)-(4))."""
        return self._eval("energy", x=_state("x", x), params=params_array(params))[0]

    def equilibrium(self, k: ArrayLike) -> Array:
        """The equilibrium (k pi, 0) for integer k (eq. (8))."""
        index = _scalar("k", k)
        if not np.all(index == np.round(index)):
            raise ValueError("k must be an integer")
        return self._eval("equilibrium", k=index)[0]

    def trace_det(self, x: ArrayLike, params: ParamsLike = None) -> Array:
        """[T, D] of the Jacobian of f at x (eq. (10)-(11))."""
        return self._eval("trace_det", x=_state("x", x), params=params_array(params))[0]

    def jacobian_eigenvalues(self, x: ArrayLike, params: ParamsLike = None) -> NDArray[np.complex128]:
        """Eigenvalues T/2 ± sqrt(T^2/4 - D) of the Jacobian of f at x (eq. (11)), (..., 2)."""
        out = self._eval("jacobian_eigenvalues", x=_state("x", x), params=params_array(params))
        return _complex_pairs(out[0])

    def computed_torque(self, x: ArrayLike, v: ArrayLike, params: ParamsLike = None) -> Array:
        """``alpha(x) + beta(x) v`` [N m] (eq. (12)), shape (...,)."""
        out = self._eval("computed_torque", x=_state("x", x), v=_scalar("v", v), params=params_array(params))
        return out[0][..., 0]

    def tracking_control(
        self, x: ArrayLike, x_ref: ArrayLike, a_ref: ArrayLike, K: ArrayLike, params: ParamsLike = None
    ) -> Array:
        """The LQ computed-torque law, eq. (12) with v from eq. (17) [N m], shape (...,)."""
        out = self._eval(
            "tracking_control",
            x=_state("x", x),
            x_ref=_state("x_ref", x_ref),
            a_ref=_scalar("a_ref", a_ref),
            K=gains_array(K),
            params=params_array(params),
        )
        return out[0][..., 0]

    def closed_loop(
        self,
        x: ArrayLike,
        x_ref: ArrayLike,
        a_ref: ArrayLike,
        K: ArrayLike,
        plant: ParamsLike = None,
        controller: ParamsLike = None,
    ) -> tuple[Array, Array]:
        """(xdot, tau): the plant driven by the tracking law of the controller's model."""
        xdot, u = self._eval("closed_loop", **_loop_inputs(x, x_ref, a_ref, K, plant, controller))
        return xdot, u[..., 0]

    def closed_loop_jacobian(
        self,
        x: ArrayLike,
        x_ref: ArrayLike,
        a_ref: ArrayLike,
        K: ArrayLike,
        plant: ParamsLike = None,
        controller: ParamsLike = None,
    ) -> Array:
        """d xdot / d x of :meth:`closed_loop`, (..., 2, 2); at rest with zero reference it is the
        linearisation of the (possibly mismatched) loop."""
        return self._eval("closed_loop_jacobian", **_loop_inputs(x, x_ref, a_ref, K, plant, controller))[0]

    def lq_gains(self, weights: ArrayLike) -> Array:
        """K = [K1, K2] (eq. (16)) for rows of weights [Q1, Q2, R]."""
        return self._eval("lq_gains", weights=weights_array(weights))[0]

    def error_matrix(self, K: ArrayLike) -> Array:
        """[[0, 1], [-K1, -K2]] (eq. (18))."""
        return self._eval("error_matrix", K=finite_array("K", K, 2))[0]

    def error_eigenvalues(self, K: ArrayLike) -> NDArray[np.complex128]:
        """-K2/2 ± sqrt(K2^2/4 - K1) (eq. (19)), (..., 2)."""
        return _complex_pairs(self._eval("error_eigenvalues", K=finite_array("K", K, 2))[0])

    def reference_sinusoid(self, t: ArrayLike, ref: ArrayLike) -> tuple[Array, Array]:
        """([theta_d, dtheta_d], ddtheta_d) of offset + amplitude cos(angular_frequency t + phase)."""
        x_ref, a_ref = self._eval("reference_sinusoid", t=_scalar("t", t), ref=finite_array("ref", ref, 4))
        return x_ref, a_ref[..., 0]


_models: dict[str, Model] = {}


def model(backend: str = "c") -> Model:
    """The shared :class:`Model` for ``backend``.

    Parameters
    ----------
    backend : {"c", "casadi"}, optional
        Which generated code evaluates the functions.

    Returns
    -------
    Model

    Raises
    ------
    ValueError
        An unknown backend.
    """
    name = check_backend(backend)
    if name not in _models:
        _models[name] = Model(name)
    return _models[name]
