"""Input validation: every value is checked here before it can reach the compiled code.

Each failure is a ValueError that names the argument and the rule it broke; no input, however
large or odd, escapes as an OverflowError or as another library's message.
"""

from __future__ import annotations

import math
import numbers
from decimal import Decimal
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

RULES = {"positive": "> 0", "nonnegative": ">= 0"}
#: What ``finite_scalar`` accepts, as the messages say it.
REAL_TYPES = "int, float, Decimal or Fraction"
#: Counts go to C as int64: a larger one is refused even when no smaller maximum is given.
MAX_INT = 2**63 - 1
_SHOWN_LENGTH = 40


def shown(value: Any) -> str:
    """``repr(value)`` short enough for a one-line message, for any value.

    A 400-digit integer is shown by its size: its repr is unreadable, and Python refuses to print
    an int of more than 4300 digits at all.
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) and abs(int(value)) > MAX_INT:
        sign = "-" if value < 0 else ""
        return f"an integer of about {sign}10^{round(math.log10(abs(int(value))))}"
    try:
        text = repr(value)
    except ValueError:  # e.g. a Fraction of two huge ints
        return f"a {type(value).__name__}"
    return text if len(text) <= _SHOWN_LENGTH else text[: _SHOWN_LENGTH - 3] + "..."


def _is_real(value: Any) -> bool:
    # numbers.Real covers int, float, Fraction and numpy's integers and floats; Decimal is a
    # real number too, only not registered as one
    return isinstance(value, (numbers.Real, Decimal)) and not isinstance(value, (bool, np.bool_))


def _to_float(name: str, value: Any) -> float:
    """A real ``value`` as a float, rounded; ValueError (never OverflowError) when it does not fit."""
    try:
        return float(value)
    except OverflowError:  # a huge int or Fraction; a huge Decimal gives inf instead
        raise ValueError(f"{name} must be finite (|{name}| <= 1.8e308), got {shown(value)}") from None
    except ValueError:  # Decimal('sNaN')
        raise ValueError(f"{name} must be finite, got {shown(value)}") from None


def finite_scalar(name: str, value: Any) -> float:
    """``value`` as a float; it must be a real, finite number (int, float, Decimal, Fraction, numpy)."""
    if not _is_real(value):
        raise ValueError(f"{name} must be a real number ({REAL_TYPES}), got {shown(value)}")
    result = _to_float(name, value)
    if not math.isfinite(result):
        # a float shows as nan or inf; a Decimal('1e400') that became inf shows as itself
        raise ValueError(f"{name} must be finite, got {result if isinstance(value, float) else shown(value)}")
    return result


def check_rule(name: str, values: ArrayLike, rule: str) -> None:
    """Every value is "positive" (> 0) or "nonnegative" (>= 0); the message shows the first that is not."""
    array = distinct(np.asarray(values, dtype=np.float64))  # a broadcast: each value once
    bad = ~(array > 0) if rule == "positive" else ~(array >= 0)
    if np.any(bad):
        raise ValueError(f"{name} must be {RULES[rule]}, got {float(array[bad].ravel()[0])}")


def scalar_with_rule(name: str, value: Any, rule: str) -> float:
    """A finite scalar that is "positive" (> 0) or "nonnegative" (>= 0)."""
    result = finite_scalar(name, value)
    check_rule(name, result, rule)
    return result


def _object_entries(name: str, raw: NDArray[Any]) -> NDArray[np.float64]:
    """An object array (huge ints, Decimal, Fraction, mixed types) converted entry by entry."""
    values = []
    for entry in raw.flat:
        if not _is_real(entry):
            raise ValueError(
                f"{name} must be an array of real numbers ({REAL_TYPES}), got the entry {shown(entry)}"
            )
        values.append(_to_float(name, entry))
    return np.array(values, dtype=np.float64).reshape(raw.shape)


def _holds_a_bool(value: ArrayLike) -> bool:
    """Whether a (nested) sequence holds a bool that numpy would silently turn into 0 or 1."""
    entries = np.asarray(value, dtype=object)
    return any(isinstance(entry, (bool, np.bool_)) for entry in entries.flat)


def distinct(array: NDArray[Any]) -> NDArray[Any]:
    """The entries ``array`` holds, without the repeats of a broadcast: a view in which every axis
    of stride 0 (``np.broadcast_to``) has length 1. It broadcasts back to ``array.shape``; a check
    of every entry (finite, a rule) on it reads each stored value once, however large the
    broadcast, and allocates nothing in proportion to the broadcast shape."""
    if array.flags.c_contiguous or not any(s == 0 for s in array.strides):
        return array  # a contiguous array of two or more entries has no stride-0 axis
    return array[tuple(slice(0, 1) if s == 0 else slice(None) for s in array.strides)]


def one_row(rows: NDArray[Any]) -> NDArray[Any]:
    """Rows (N, width) that are one row broadcast (stride 0 along the trajectories) as that row
    (1, width): the C driver reads it with stride 0 instead of a copy per trajectory, and the
    step check linearises it once."""
    return rows[:1] if len(rows) > 1 and rows.strides[0] == 0 else rows


def strictly_increasing(values: NDArray[np.float64]) -> bool:
    """Whether a 1-D array is strictly increasing; a broadcast of two or more entries repeats
    one, so it is not (found from its strides: nothing in proportion to its length is read)."""
    if distinct(values).shape != values.shape:
        return False
    return bool(np.all(np.diff(values) > 0))


def _real_view(name: str, value: Any) -> NDArray[np.float64] | None:
    """A real-dtype ndarray as float64 without a copy of its broadcast: a read-only view when it
    is float64 already; else its distinct entries converted, broadcast back (read-only) to its
    shape. None when ``value`` is not such an array. Nothing is allocated in proportion to a
    broadcast shape: its size is checked by the caller before anything is copied out."""
    if type(value) is not np.ndarray or value.dtype.kind not in "iuf":
        return None
    if value.dtype == np.float64:
        array = value.view()
        array.flags.writeable = False
        return array
    held = distinct(value)
    converted = held.astype(np.float64)
    if held.shape == value.shape:
        return converted
    return np.broadcast_to(converted, value.shape)


def finite_array(name: str, value: ArrayLike, last: int | None = None) -> NDArray[np.float64]:
    """``value`` as a float64 array of finite reals, last axis of length ``last``.

    Integers, Decimals and Fractions are converted; strings, booleans (also inside a list of
    numbers), complex numbers and other objects are refused rather than coerced. A numpy array is
    not copied: a float64 one comes back as a read-only view of it (C-contiguous or not: a
    broadcast stays a broadcast, so its size can be checked before anything is allocated), and
    another real dtype as its distinct entries converted and broadcast back. A caller that keeps
    the result beyond the call copies it; one that hands it to C makes it C-contiguous once the
    work is sized (``np.ascontiguousarray``).
    """
    if type(value) is float:  # the common scalar: no array, no bool scan
        if last is not None:
            raise ValueError(f"{name} must have last dimension {last}, got shape ()")
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got non-finite entries")
        return np.array(value)
    if type(value) in (list, tuple) and all(type(v) is float for v in value):  # type: ignore[union-attr]
        # a flat row of exact floats ([4.47, 5.38]) holds no bool, Decimal or ragged row
        view: NDArray[np.float64] | None = np.array(value, dtype=np.float64)
    else:
        view = _real_view(name, value)
    if view is not None:
        array = view
        if last is not None and (array.ndim == 0 or array.shape[-1] != last):
            raise ValueError(f"{name} must have last dimension {last}, got shape {array.shape}")
        if not all_finite(array):
            raise ValueError(f"{name} must be finite, got non-finite entries")
        return array
    try:
        raw = np.asarray(value)
    except ValueError:  # numpy's message for ragged rows is long and names numpy's internals
        raise ValueError(
            f"{name} must be an array of real numbers, rows of equal length, got {shown(value)}"
        ) from None
    except (TypeError, OverflowError):
        raise ValueError(f"{name} must be an array of real numbers, got {shown(value)}") from None
    if raw.dtype == object:
        array = _object_entries(name, raw)
    elif raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be an array of real numbers, got {raw.dtype} entries")
    elif not isinstance(value, (np.ndarray, np.generic)) and raw.size and _holds_a_bool(value):
        raise ValueError(f"{name} must be an array of real numbers, got a bool entry")
    else:
        array = np.array(raw, dtype=np.float64, order="C")
    if last is not None and (array.ndim == 0 or array.shape[-1] != last):
        raise ValueError(f"{name} must have last dimension {last}, got shape {array.shape}")
    if not all_finite(array):
        raise ValueError(f"{name} must be finite, got non-finite entries")
    return array


#: Entries per piece of a finite check: its temporary is bounded (1 MiB of flags), whatever the size.
_FINITE_PIECE = 1 << 20


def all_finite(array: NDArray[np.float64]) -> bool:
    """Every entry finite: a few values by math.isfinite on a list, which beats numpy's per-call
    overhead by ~1 us; more by numpy reductions over pieces of the distinct entries (a broadcast
    is read once, and no temporary grows with the array)."""
    if array.size <= 64:
        return all(map(math.isfinite, array.ravel().tolist()))
    held = distinct(array)
    if held.size <= _FINITE_PIECE or held.ndim == 0:
        return bool(np.isfinite(held).all())
    # pieces along the first axis: slicing never copies, whatever the strides
    step = max(1, _FINITE_PIECE * held.shape[0] // held.size)
    return all(bool(np.isfinite(held[i : i + step]).all()) for i in range(0, held.shape[0], step))


def positive_int(name: str, value: Any, maximum: int | None = None) -> int:
    """``value`` as an int in 1 .. ``maximum`` (at most 2**63 - 1: counts go to C as int64)."""
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {shown(value)}")
    number = int(value)
    if number < 1:
        raise ValueError(f"{name} must be >= 1, got {shown(number)}")
    limit = MAX_INT if maximum is None else min(maximum, MAX_INT)
    if number > limit:
        raise ValueError(f"{name} must be <= {limit}, got {shown(number)}")
    return number


def low_high(name: str, bounds: ArrayLike, *, equal: bool = False) -> tuple[float, float]:
    """``bounds`` as (low, high) of finite floats with low < high (low <= high when ``equal``), and a
    width high - low that is a finite float too (a grid spacing must be)."""
    values = finite_array(name, bounds)
    if values.shape != (2,):
        raise ValueError(f"{name} must be (low, high), got shape {values.shape}")
    lo, hi = float(values[0]), float(values[1])
    if not (lo <= hi if equal else lo < hi):
        raise ValueError(
            f"{name} must be (low, high) with low {'<=' if equal else '<'} high, got ({lo:g}, {hi:g})"
        )
    if not math.isfinite(hi - lo):
        raise ValueError(f"{name} must have a finite width high - low, got ({lo:g}, {hi:g})")
    return lo, hi


def gains_rows(value: Any, n: int, name: str = "K") -> NDArray[np.float64]:
    """Per-joint gains as a new (n, 2) array, a row [K1_i, K2_i] per joint ((2,) is read as (1, 2)
    for a pendulum); every K1_i and K2_i > 0, which makes each joint's error dynamics (eq. (18))
    asymptotically stable (eq. (19))."""
    gains = finite_array(name, value)
    shapes = ((n, 2), (2,)) if n == 1 else ((n, 2),)
    if gains.shape not in shapes:
        alternative = " or (2,)" if n == 1 else ""
        raise ValueError(
            f"{name} must have shape ({n}, 2){alternative}: a row [K1_i, K2_i] per joint, got {gains.shape}"
        )
    if not (gains > 0).all():
        raise ValueError(
            f"{name}: every K1_i and K2_i must be > 0 (eq. (19): otherwise not asymptotically stable)"
        )
    return np.array(gains, dtype=np.float64).reshape(n, 2)
