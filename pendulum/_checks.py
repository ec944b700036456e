"""Input validation: every value is checked here before it can reach the compiled code.

Each failure is a ValueError that names the argument and the rule it broke.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

RULES = {"positive": "> 0", "nonnegative": ">= 0"}


def finite_scalar(name: str, value: Any) -> float:
    """``value`` as a float; it must be a real, finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise ValueError(f"{name} must be finite, got {result}")
    return result


def check_rule(name: str, values: ArrayLike, rule: str) -> None:
    """Every value is "positive" (> 0) or "nonnegative" (>= 0); the message shows the first that is not."""
    array = np.asarray(values, dtype=np.float64)
    bad = ~(array > 0) if rule == "positive" else ~(array >= 0)
    if np.any(bad):
        raise ValueError(f"{name} must be {RULES[rule]}, got {float(array[bad].ravel()[0])}")


def scalar_with_rule(name: str, value: Any, rule: str) -> float:
    """A finite scalar that is "positive" (> 0) or "nonnegative" (>= 0)."""
    result = finite_scalar(name, value)
    check_rule(name, result, rule)
    return result


def finite_array(name: str, value: ArrayLike, last: int | None = None) -> NDArray[np.float64]:
    """``value`` as a C-contiguous float64 array of finite reals, last axis of length ``last``.

    Integers are converted; strings, booleans, complex numbers and objects are refused rather
    than coerced.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of real numbers: {error}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be an array of real numbers, got {raw.dtype} entries")
    array = np.array(raw, dtype=np.float64, order="C")
    if last is not None and (array.ndim == 0 or array.shape[-1] != last):
        raise ValueError(f"{name} must have last dimension {last}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got non-finite entries")
    return array


def positive_int(name: str, value: Any, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return int(value)
