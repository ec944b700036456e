"""LQ computed-torque control: the gains of eq. (16) and a controller built on them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import scalar_with_rule, shown
from pendulum.paper.model import WEIGHT_RULES, gains_array, model
from pendulum.paper.params import PendulumParams

#: Section IV's first gain set (Q1, Q2, R): the default controller.
DEFAULT_WEIGHTS = (20.0, 20.0, 1.0)


def lq_gains(Q1: float, Q2: float, R: float) -> NDArray[np.float64]:
    """Optimal gains K = [K1, K2] of the Brunovsky double integrator (eq. (16)).

    K1 = sqrt(Q1 / R), K2 = sqrt(2 K1 + Q2 / R) minimise eq. (15).

    Parameters
    ----------
    Q1 : float
        The position-error weight, > 0 (with Q1 = 0, K1 = 0 leaves a closed-loop pole at 0: not
        asymptotically stable, see eq. (19)).
    Q2 : float
        The velocity-error weight, >= 0.
    R : float
        The input weight, > 0.

    Returns
    -------
    ndarray (2,)
        [K1, K2].

    Raises
    ------
    ValueError
        A weight that is not a finite real number or breaks its rule.

    Examples
    --------
    >>> import pendulum
    >>> pendulum.lq_gains(20.0, 20.0, 1.0).round(4).tolist()
    [4.4721, 5.38]
    """
    return model().lq_gains(_weights(Q1, Q2, R))


def _weights(Q1: float, Q2: float, R: float) -> tuple[float, float, float]:
    """(Q1, Q2, R) as floats, each checked against its rule of eq. (15)."""
    q1, q2, r = (
        scalar_with_rule(name, value, rule) for (name, rule), value in zip(WEIGHT_RULES.items(), (Q1, Q2, R))
    )
    return q1, q2, r


@dataclass(frozen=True)
class Controller:
    """Computed torque (eq. (12)) with the LQ tracking law (eq. (17)) on the controller's own model.

    Parameters
    ----------
    K : (float, float)
        The gains [K1, K2], both > 0.
    params : PendulumParams, optional
        The model the controller believes in (default the paper's); the plant may differ
        (mismatch studies).
    weights : (float, float, float), optional
        (Q1, Q2, R) when the gains were designed by LQ (see :meth:`lq`).

    Raises
    ------
    ValueError
        Gains not a pair of numbers > 0, ``params`` not a PendulumParams, invalid weights.

    Examples
    --------
    >>> import pendulum
    >>> pendulum.Controller.lq(20.0, 20.0, 1.0).describe()
    'Q1=20, Q2=20, R=1: K = [4.4721, 5.3800]'
    """

    K: tuple[float, float]
    params: PendulumParams = field(default_factory=PendulumParams)
    weights: tuple[float, float, float] | None = None  # (Q1, Q2, R) when designed by LQ

    def __post_init__(self) -> None:
        gains = gains_array(self.K)
        if gains.shape != (2,):
            raise ValueError(f"K must be [K1, K2], got shape {gains.shape}")
        object.__setattr__(self, "K", (float(gains[0]), float(gains[1])))
        if not isinstance(self.params, PendulumParams):
            raise ValueError(f"params must be a PendulumParams, got {shown(self.params)}")
        if self.weights is not None:
            if not isinstance(self.weights, tuple) or len(self.weights) != 3:
                raise ValueError(f"weights must be None or (Q1, Q2, R), got {shown(self.weights)}")
            object.__setattr__(self, "weights", _weights(*self.weights))

    @classmethod
    def lq(cls, Q1: float, Q2: float, R: float, params: PendulumParams | None = None) -> Controller:
        """The controller whose gains minimise eq. (15) for Q = diag(Q1, Q2) and R.

        Parameters
        ----------
        Q1, Q2, R : float
            The weights, as for :func:`pendulum.lq_gains`.
        params : PendulumParams, optional
            The controller's model; None means the paper's (0 or [] is refused, not taken for the
            default).

        Returns
        -------
        Controller
        """
        weights = _weights(Q1, Q2, R)
        K = model().lq_gains(weights)
        return cls((float(K[0]), float(K[1])), PendulumParams() if params is None else params, weights)

    @property
    def gains(self) -> NDArray[np.float64]:
        """K as an array [K1, K2]."""
        return np.array(self.K)

    def torque(self, x: ArrayLike, x_ref: ArrayLike, a_ref: ArrayLike) -> NDArray[np.float64]:
        """The torque this controller applies at state x for the reference (eq. (12), (17)).

        Parameters
        ----------
        x : array_like (..., 2)
            The measured state [theta, dtheta].
        x_ref : array_like (..., 2)
            The reference state [theta_d, dtheta_d].
        a_ref : array_like (...,)
            The reference acceleration [rad/s^2].

        Returns
        -------
        ndarray (...,)
            The torque [N m].
        """
        return model().tracking_control(x, x_ref, a_ref, self.gains, self.params)

    def error_eigenvalues(self) -> NDArray[np.complex128]:
        """The closed-loop error eigenvalues (eq. (19)).

        Returns
        -------
        ndarray of complex (2,)
        """
        return model().error_eigenvalues(self.gains)

    def describe(self) -> str:
        """The controller in one line, e.g. ``"Q1=20, Q2=20, R=1: K = [4.4721, 5.3800]"``.

        Returns
        -------
        str
        """
        weights = "" if self.weights is None else "Q1={:g}, Q2={:g}, R={:g}: ".format(*self.weights)
        return f"{weights}K = [{self.K[0]:.4f}, {self.K[1]:.4f}]"
