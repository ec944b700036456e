"""Physical parameters of the pendulum; names, defaults and rules come from the derived model."""

from __future__ import annotations

from dataclasses import astuple, dataclass

import numpy as np
from numpy.typing import NDArray

from pendulum._generated.metadata import PARAMETERS
from pendulum.core._checks import scalar_with_rule

_DEFAULTS = {name: default for name, _, default, _, _ in PARAMETERS}
_RULES = {name: rule for name, _, _, rule, _ in PARAMETERS}
UNITS: dict[str, str] = {name: unit for name, unit, _, _, _ in PARAMETERS}


@dataclass(frozen=True)
class PendulumParams:
    """The paper's pendulum: a point mass on a massless link, with viscous friction.

    Defaults are the paper's (section II.B).

    Parameters
    ----------
    m : float, optional
        The mass [kg], > 0; default 0.1.
    L : float, optional
        The link length [m], > 0; default 0.15.
    g : float, optional
        Gravity [m/s^2], > 0; default 9.81.
    b : float, optional
        The friction coefficient [N m s/rad], >= 0; default 5e-3.

    Raises
    ------
    ValueError
        A value that is not finite or breaks its rule.

    Examples
    --------
    >>> import pendulum
    >>> pendulum.PendulumParams(m=0.2).as_dict()
    {'m': 0.2, 'L': 0.15, 'g': 9.81, 'b': 0.005}
    """

    m: float = _DEFAULTS["m"]
    L: float = _DEFAULTS["L"]
    g: float = _DEFAULTS["g"]
    b: float = _DEFAULTS["b"]

    def __post_init__(self) -> None:
        for name in _RULES:
            object.__setattr__(self, name, scalar_with_rule(name, getattr(self, name), _RULES[name]))

    def as_array(self) -> NDArray[np.float64]:
        """The parameter vector ``p`` of the generated functions, in their order."""
        return np.array(astuple(self), dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """The parameters by name, as :class:`pendulum.Mechanism` takes ``plant=`` and ``controller=``.

        Returns
        -------
        dict of str to float
        """
        return {name: getattr(self, name) for name in _RULES}


if tuple(_RULES) != ("m", "L", "g", "b"):  # pragma: no cover - guards a regenerated model
    raise ImportError(f"generated parameters {tuple(_RULES)} do not match PendulumParams")
