"""A model's parameter values however a study's caller gives them, read by the model's own rules."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from pendulum.core._checks import finite_array
from pendulum.core.mechanism import Mechanism

#: The (Q1, Q2, R) weight sets of section IV of the paper, on every joint: the first is the
#: studies' default controller (Monte Carlo), and a tuned result is compared with each.
SECTION_IV_WEIGHTS: tuple[tuple[float, float, float], ...] = ((20.0, 20.0, 1.0), (5.0, 5.0, 10.0))


def parameter_values(mech: Mechanism, value: object, name: str = "params") -> NDArray[np.float64]:
    """The parameter vector (..., P) of ``mech``, each value checked against its rule.

    Parameters
    ----------
    mech : Mechanism
        The model whose parameters these are.
    value : None, mapping, object with ``as_dict()``, or array_like
        None: the model's defaults. A mapping of parameter names to values (missing names: the
        defaults). Any object with an ``as_dict()`` method giving such a mapping (a parameter set
        of a model's own type, e.g. ``pendulum.PendulumParams``). Or an array (..., P) of values in
        the model's parameter order (``mech.parameter_names``).
    name : str
        The argument's name in messages.

    Returns
    -------
    numpy.ndarray
        (..., P) in the model's parameter order.

    Raises
    ------
    ValueError
        A name the model does not have, a value that is not finite or breaks its rule, or an
        array whose last axis is not P long.
    """
    if value is not None and not isinstance(value, Mapping):
        as_dict = getattr(value, "as_dict", None)
        if callable(as_dict):
            value = as_dict()
        else:
            array = finite_array(name, value, last=len(mech.parameter_names))  # type: ignore[arg-type]
            value = {p: array[..., i] for i, p in enumerate(mech.parameter_names)}
    return mech.params(value, name)  # type: ignore[arg-type]
