"""Stability margins under model mismatch: how wrong may one parameter of the controller's model be?

For each parameter alone (every other exact), the interval of the ratio r = p^/p (controller's
value over the plant's) containing r = 1 over which the loop of eq. (12), (17), linearised at rest
with zero reference, is asymptotically stable. With an exact model (r = 1) it is, by eq. (19).

- The pendulum (``method="derived"``, its default): exact. The derivation gives the coefficients
  of s^2 + a1 s + a0 as polynomials of degree <= 2 in r (``equations.md``, M.r.*); the loop is
  stable iff a1(r) > 0 and a0(r) > 0 (Routh–Hurwitz), so the ends are roots of a1 or a0, found
  in closed form.
- Any mechanism (``method="numeric"``): the largest real part of the eigenvalues of the generated
  ``closed_loop_jacobian`` at rest, bracketed on a grid of ``GRID_PER_DECADE`` ratios per decade
  outward from 1 and then bisected, within ``ratio_range`` (default 1e-3 .. 1e3). A window of
  instability narrower than the grid spacing can be missed; an end not found within the range is
  reported at the range's limit and flagged (``text()`` shows it as "≥ 1000 (search limit)").
  An eigenvalue counts as unstable when its real part exceeds ``STABILITY_RTOL`` times the
  largest eigenvalue magnitude: the computed real parts are only that accurate, so a plain
  ``>= 0`` would call the loop of K = [1e300, 1e300] (eigenvalues about -1 and -1e300) or of
  K = [1e-300, 1e-300] (real parts -5e-301 beside |lambda| = 1e-150) unstable. The price: in a
  loop whose eigenvalues spread over more than ~1/STABILITY_RTOL (K2^2 >> K1, e.g. K = [1e-8,
  1e8]) a slow eigenvalue crossing into the right half-plane is below that resolution, and the
  end found lies beyond the true one; the derived method has no such limit.

Conventions: an unbounded upper end is None (JSON null). Ratios are >= 0; a lower end of 0 means
every smaller positive ratio is stable too; ``lower_open`` says whether 0 itself is included, which
it can be only for a parameter that may be 0 (friction b: a controller that ignores friction).
An end at a root of a1 or a0 (or where an eigenvalue crosses the imaginary axis) is open: there
the loop is only marginally stable. A plant parameter of 0 (b = 0) has no ratio: its entry is None.
The stable set may have further pieces away from r = 1 (for L^/L: stable again beyond the larger
root of a0 = K1 r^2 - (g/L) r + g/L): the derived method gives every piece (``pieces``), of which
the one containing 1 (``intervals``) is the margin; the numeric method finds that piece only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._checks import finite_scalar, gains_rows, low_high
from pendulum.core._repr import compact_repr, shape_text
from pendulum.core.backends import UnknownName, evaluate, get_backend, metadata
from pendulum.core.mechanism import Mechanism
from pendulum.studies._parameters import parameter_values

Array = NDArray[np.float64]
#: The default search range of the numeric method, in r = p^/p.
RATIO_RANGE = (1e-3, 1e3)
#: Grid points per decade of r before bisection (the numeric method).
GRID_PER_DECADE = 100
#: Bisection stops when the bracket's ends differ by this relative amount.
BISECTION_RTOL = 1e-13
#: The numeric method: unstable when max Re(lambda) > STABILITY_RTOL * max |lambda| (see above).
STABILITY_RTOL = 1e-12
METHODS = ("derived", "numeric")


@dataclass(frozen=True)
class RatioInterval:
    """The stable ratios r = p^/p of one parameter, from ``lower`` to ``upper``.

    ``ratio in interval`` says whether a ratio is stable.

    Attributes
    ----------
    parameter : str
        The parameter's name.
    lower : float
        The lower end (0 when every smaller ratio down to 0 is stable).
    upper : float or None
        The upper end; None: unbounded.
    lower_open, upper_open : bool
        Whether each end is excluded.
    lower_is_search_limit, upper_is_search_limit : bool
        Numeric method only: no end was found within the searched range, whose limit is reported
        instead.
    """

    parameter: str
    lower: float
    upper: float | None
    lower_open: bool
    upper_open: bool
    # numeric method only: no end found within the searched range, which is reported instead
    lower_is_search_limit: bool = False
    upper_is_search_limit: bool = False

    def __contains__(self, ratio: object) -> bool:
        r = finite_scalar("ratio", ratio)
        above = r > self.lower or (r == self.lower and not self.lower_open)
        below = self.upper is None or r < self.upper or (r == self.upper and not self.upper_open)
        return above and below

    def as_list(self) -> list[float | None]:
        """[lower, upper] as report.json has it (None for an unbounded end).

        Returns
        -------
        list
        """
        return [self.lower, self.upper]

    def text(self) -> str:
        """The interval in the usual notation, e.g. ``"(0, 1.0734)"``, ``"[0, 3.4208)"``, ``"(0, inf)"``.

        An end the numeric search did not find shows as the limit it reached:
        ``"(≤ 0.001 (search limit), 1.07)"``.

        Returns
        -------
        str
        """
        lower = f"≤ {self.lower:.6g} (search limit)" if self.lower_is_search_limit else f"{self.lower:.6g}"
        if self.upper is None:
            upper = "inf"
        elif self.upper_is_search_limit:
            upper = f"≥ {self.upper:.6g} (search limit)"
        else:
            upper = f"{self.upper:.6g}"
        left = "(" if self.lower_open or self.lower_is_search_limit else "["
        right = ")" if self.upper_open or self.upper is None or self.upper_is_search_limit else "]"
        return f"{left}{lower}, {upper}{right}"


@dataclass(frozen=True)
class StabilityMargins:
    """The stable ratio interval of every parameter of ``model`` for gains ``K`` and ``plant``.

    ``margins[name]`` is the :class:`RatioInterval` of a parameter (a KeyError listing the
    parameters for an unknown one).

    Attributes
    ----------
    model : str
        The mechanism's name.
    K : ndarray
        The gains.
    plant : dict of str to float
        The plant's parameters.
    method : str
        ``"derived"`` (closed form) or ``"numeric"``.
    intervals : dict of str to RatioInterval or None
        Each parameter's interval about ratio 1; None where the plant's value is 0 (no ratio).
    ratio_range : (float, float) or None
        The searched range (numeric method).
    pieces : dict of str to tuple of RatioInterval or None
        Every stable piece, in increasing order (derived method); the numeric method: the interval
        alone.
    """

    model: str
    K: Array
    plant: dict[str, float]
    method: str  # "derived" or "numeric"
    intervals: dict[str, RatioInterval | None]  # None: the plant's value is 0, no ratio
    ratio_range: tuple[float, float] | None = None  # searched (numeric method)
    # every stable piece, in increasing order (derived); the numeric method: the interval alone
    pieces: dict[str, tuple[RatioInterval, ...] | None] = field(default_factory=dict)

    def __getitem__(self, parameter: str) -> RatioInterval | None:
        if parameter not in self.intervals:
            raise UnknownName(f"{self.model}: parameter", parameter, self.intervals)
        return self.intervals[parameter]

    def __repr__(self) -> str:
        """The model, method, gains' shape and each parameter's interval, as many as fit in 200
        characters (every one is in :meth:`as_dict`)."""
        parts = [repr(self.model), f"method={self.method!r}", f"K={shape_text(self.K)}"]
        parts += [f"{name}={'None' if iv is None else iv.text()}" for name, iv in self.intervals.items()]
        return compact_repr(type(self).__name__, parts)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: per parameter [lower, upper] (None unbounded), which ends are open, the pieces.

        Returns
        -------
        dict
        """
        return {
            "model": self.model,
            "K": self.K.tolist(),
            "plant": self.plant,
            "method": self.method,
            "ratio_range": None if self.ratio_range is None else list(self.ratio_range),
            "intervals": {name: None if iv is None else iv.as_list() for name, iv in self.intervals.items()},
            "open": {
                name: None if iv is None else [iv.lower_open, iv.upper_open]
                for name, iv in self.intervals.items()
            },
            "pieces": {
                name: None if parts is None else [iv.as_list() for iv in parts]
                for name, parts in self.pieces.items()
            },
        }


def stability_margins(
    K: ArrayLike,
    plant: object = None,
    *,
    model: str = DEFAULT_MODEL,
    method: str | None = None,
    ratio_range: tuple[float, float] = RATIO_RANGE,
) -> StabilityMargins:
    """For each parameter alone, the ratios p^/p at which the mismatched loop stays stable.

    The loop is linearised at rest; the interval is where it is asymptotically stable (see the
    module :mod:`pendulum.studies.margins` for the conventions).

    Parameters
    ----------
    K : array_like
        Gains [K1, K2] of a one-joint model, or a row [K1_i, K2_i] per joint (n, 2); all > 0.
    plant : mapping, object with ``as_dict()``, array_like or None
        The plant's parameters: a mapping of names to values (missing: the model's defaults), a
        parameter set with ``as_dict()`` (e.g. ``pendulum.PendulumParams``), or the values (P,) in
        the model's parameter order. Default: the model's defaults.
    model : str
        Any of :func:`pendulum.mechanisms`; default the package's default model.
    method : {"derived", "numeric"}, optional
        "derived": closed form, for a model of one coordinate (its default); "numeric": every
        model (the default for the others).
    ratio_range : (float, float)
        (low, high) with 0 < low < 1 < high: where the numeric method searches.

    Returns
    -------
    StabilityMargins
        The interval of every parameter.

    Raises
    ------
    UnknownName
        A KeyError listing the models, for a model that does not exist.
    ValueError
        Gains or parameters that break their rules, a method the model does not have.

    Examples
    --------
    >>> import pendulum
    >>> margins = pendulum.stability_margins(pendulum.lq_gains(20, 20, 1))
    >>> 1.0 in margins["m"]
    True
    """
    mech = Mechanism(model)  # validates the name
    mech.require_computed_torque()
    chosen = method if method is not None else ("derived" if mech.dof == 1 else "numeric")
    if chosen not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {chosen!r}")
    if chosen == "derived" and "mismatch_ratio_polynomials" not in metadata(mech.name).SIGNATURES:
        raise ValueError(f"method 'derived' needs one coordinate; {mech.name} has {mech.dof}: use 'numeric'")
    gains = _gains(mech, K)
    p = _plant(mech, plant)
    names = mech.parameter_names
    rules = {row[0]: row[3] for row in metadata(mech.name).PARAMETERS}
    plant_dict = {name: float(v) for name, v in zip(names, p)}
    if chosen == "derived":
        (rows,) = evaluate(get_backend("c", mech.name), "mismatch_ratio_polynomials", gains.ravel(), p)
        pieces = {
            name: None if p[j] == 0 else _derived_pieces(name, rows[j], rules[name] == "nonnegative")
            for j, name in enumerate(names)
        }
        intervals = {
            name: None if parts is None else _containing_one(parts) for name, parts in pieces.items()
        }
        return StabilityMargins(mech.name, gains, plant_dict, chosen, intervals, None, pieces)
    lo, hi = _ratio_range(ratio_range)
    loop = _RestLoop(mech, gains, p)
    intervals = {name: None if p[j] == 0 else loop.interval(j, name, lo, hi) for j, name in enumerate(names)}
    found: dict[str, tuple[RatioInterval, ...] | None] = {
        name: None if iv is None else (iv,) for name, iv in intervals.items()
    }
    return StabilityMargins(mech.name, gains, plant_dict, chosen, intervals, (lo, hi), found)


def _gains(mech: Mechanism, K: ArrayLike) -> Array:
    """(2,) gains of the pendulum, (n, 2) of an arm."""
    rows = gains_rows(K, mech.dof)
    return rows[0] if mech.dof == 1 else rows


def _plant(mech: Mechanism, plant: object) -> Array:
    p = parameter_values(mech, plant, "plant")
    if p.shape != (len(mech.parameter_names),):
        raise ValueError(f"plant must be one parameter set, got shape {p.shape}")
    return np.array(p, dtype=np.float64)


def _ratio_range(value: tuple[float, float]) -> tuple[float, float]:
    lo, hi = low_high("ratio_range", value)
    if not 0 < lo < 1 < hi:
        raise ValueError(f"ratio_range must satisfy 0 < low < 1 < high, got ({lo:g}, {hi:g})")
    return lo, hi


# ----------------------------------------------------------------------------- derived (closed form)


def positive_roots(c0: float, c1: float, c2: float) -> list[float]:
    """The real roots > 0 of c0 + c1 r + c2 r^2, without cancellation (the larger root by a sum of
    like signs, the other from the product of the roots)."""
    if c2 == 0:
        return [] if c1 == 0 else [r for r in (-c0 / c1,) if r > 0]
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0:
        return []
    q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
    roots = [q / c2] if q == 0 else [q / c2, c0 / q]
    return sorted(r for r in roots if r > 0)


def _derived_pieces(name: str, row: Array, may_be_zero: bool) -> tuple[RatioInterval, ...]:
    """Every piece of {r > 0: a1(r) > 0 and a0(r) > 0}, in increasing order; row = a1's then a0's
    coefficients of r^0, r^1, r^2 (the generated mismatch_ratio_polynomials)."""
    a1, a0 = row[:3], row[3:]
    ends = sorted(set(positive_roots(*a1) + positive_roots(*a0)))
    pieces = []
    # between two consecutive roots neither coefficient changes sign: one point tells the piece
    for lower, upper in zip([0.0, *ends], [*ends, None]):
        r = 2.0 * lower + 1.0 if upper is None else 0.5 * (lower + upper)
        if _value(a1, r) > 0 and _value(a0, r) > 0:
            # r = 0 belongs when the parameter may be 0 and both coefficients are positive there
            zero_in = lower == 0 and may_be_zero and a1[0] > 0 and a0[0] > 0
            end = None if upper is None else float(upper)
            pieces.append(RatioInterval(name, float(lower), end, not zero_in, True))
    return tuple(pieces)


def _value(c: Array, r: float) -> float:
    return float(c[0] + r * (c[1] + r * c[2]))


def _containing_one(pieces: tuple[RatioInterval, ...]) -> RatioInterval:
    """The margin: the piece with r = 1 (the exact model, stable by eq. (19)), or, when a root
    rounds to 1 itself (K1 = 1e-300: m^/m < 1 + 1.5e-302), the piece that ends there."""
    for piece in pieces:
        if 1.0 in piece:
            return piece
    for piece in pieces:
        if piece.lower <= 1 and (piece.upper is None or piece.upper >= 1):
            return piece
    raise ValueError("the loop with the exact model is not stable: check K")  # pragma: no cover


# ----------------------------------------------------------------------------- numeric (any mechanism)


class _RestLoop:
    """The largest real part of the eigenvalues of the mismatched loop at rest, as a function of
    the ratio of one parameter of the controller's model."""

    def __init__(self, mech: Mechanism, gains: Array, plant: Array) -> None:
        n = mech.dof
        self._backend = get_backend("c", mech.name)
        self._zeros = (np.zeros(2 * n), np.zeros(2 * n), np.zeros(n))
        self._K, self._plant = gains.ravel(), plant

    def unstable(self, j: int, ratios: Array) -> NDArray[np.bool_]:
        """Per ratio: an eigenvalue's real part above STABILITY_RTOL times the largest |lambda|."""
        ctrl = np.tile(self._plant, (len(ratios), 1))
        ctrl[:, j] *= ratios
        (A,) = evaluate(self._backend, "closed_loop_jacobian", *self._zeros, self._K, self._plant, ctrl)
        if not np.all(np.isfinite(A)):
            raise ValueError("closed_loop_jacobian: the result is not finite for these inputs (overflow)")
        eigenvalues = np.linalg.eigvals(A)
        scale = np.abs(eigenvalues).max(axis=-1)
        return np.asarray(eigenvalues.real.max(axis=-1) > STABILITY_RTOL * scale)

    def _end(self, j: int, limit: float) -> tuple[float, bool]:
        """The first ratio from 1 toward ``limit`` where the loop stops being stable (bisected), or
        (limit, True) when it is stable all the way."""
        points = max(2, math.ceil(GRID_PER_DECADE * abs(math.log10(limit))) + 1)
        grid = np.geomspace(1.0, limit, points)
        unstable = np.flatnonzero(self.unstable(j, grid))
        if unstable.size == 0:
            return limit, True
        inside, outside = float(grid[unstable[0] - 1]), float(grid[unstable[0]])
        while abs(outside - inside) > BISECTION_RTOL * max(abs(inside), abs(outside)):
            middle = math.sqrt(inside * outside)
            if middle in (inside, outside):
                break
            if self.unstable(j, np.array([middle]))[0]:
                outside = middle
            else:
                inside = middle
        return 0.5 * (inside + outside), False

    def interval(self, j: int, name: str, lo: float, hi: float) -> RatioInterval:
        if self.unstable(j, np.array([1.0]))[0]:  # pragma: no cover - eq. (19) with K > 0
            raise ValueError("the loop with the exact model is not stable: check K")
        lower, lower_limit = self._end(j, lo)
        upper, upper_limit = self._end(j, hi)
        return RatioInterval(name, lower, upper, not lower_limit, not upper_limit, lower_limit, upper_limit)
