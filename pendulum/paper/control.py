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

    K1 = sqrt(Q1 / R), K2 = sqrt(2 K1 + Q2 / R) minimise eq. (15). Q1 must be > 0 (with Q1 = 0,
    K1 = 0 leaves a closed-loop pole at 0: not asymptotically stable, see eq. (19)), Q2 >= 0, R > 0.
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

    ``params`` is the model the controller believes in; the plant may differ (mismatch studies).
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

        ``params`` None means the paper's; anything else must be a PendulumParams (0 or [] is
        refused, not taken for the default).
        """
        weights = _weights(Q1, Q2, R)
        K = model().lq_gains(weights)
        return cls((float(K[0]), float(K[1])), PendulumParams() if params is None else params, weights)

    @property
    def gains(self) -> NDArray[np.float64]:
        return np.array(self.K)

    def torque(self, x: ArrayLike, x_ref: ArrayLike, a_ref: ArrayLike) -> NDArray[np.float64]:
        """The torque [N m] this controller applies at state x for the reference (eq. (12), (17))."""
        return model().tracking_control(x, x_ref, a_ref, self.gains, self.params)

    def error_eigenvalues(self) -> NDArray[np.complex128]:
        """Closed-loop error eigenvalues (eq. (19))."""
        return model().error_eigenvalues(self.gains)

    def describe(self) -> str:
        weights = "" if self.weights is None else "Q1={:g}, Q2={:g}, R={:g}: ".format(*self.weights)
        return f"{weights}K = [{self.K[0]:.4f}, {self.K[1]:.4f}]"
