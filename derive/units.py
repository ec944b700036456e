"""A small unit algebra: products of powers of unit names, parsed from and printed as the strings
the models declare (``"N*m*s/rad"``, ``"m/s^2"``, ``"kg*m^2"``).

The generated functions' units are derived from the model's coordinate, input and parameter
units with it (:mod:`derive.dynamics`, :mod:`derive.designs`), never typed per function. A unit
keeps the names it was written in (``N*m`` stays ``N*m``), so derived strings read as a person
writes them; :meth:`Unit.base` reduces to SI base units with the radian dimensionless (SI: rad =
m/m = 1), the form in which a mass matrix of rad coordinates and N*m inputs is ``kg*m^2``, and in
which two units are compared (:meth:`Unit.same_dimension`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction

#: Printing order of the names in a product; others follow alphabetically.
_ORDER = ("N", "J", "kg", "m", "s", "rad")
#: Derived SI units in base units, and the radian as 1: what :meth:`Unit.base` reduces by.
_SI: dict[str, dict[str, Fraction]] = {
    "N": {"kg": Fraction(1), "m": Fraction(1), "s": Fraction(-2)},
    "J": {"kg": Fraction(1), "m": Fraction(2), "s": Fraction(-2)},
    "W": {"kg": Fraction(1), "m": Fraction(2), "s": Fraction(-3)},
    "rad": {},
}
_TOKEN = re.compile(r"\s*([A-Za-z]+|\d+|[*/^()-])")


def _order(name: str) -> tuple[int, str]:
    return (_ORDER.index(name), "") if name in _ORDER else (len(_ORDER), name)


def _power_text(name: str, power: Fraction) -> str:
    if power == 1:
        return name
    return f"{name}^{power}" if power.denominator == 1 else f"{name}^({power})"


@dataclass(frozen=True)
class Unit:
    """``prod(name^power)``: ``powers`` in printing order, zero powers dropped.

    ``text`` is the canonical print unless the unit was composed by :meth:`per`, which keeps
    the two units it divides readable (``rad/s^2/(N*m)``, a rate per input).
    """

    powers: tuple[tuple[str, Fraction], ...]
    text: str

    @classmethod
    def of(cls, powers: dict[str, Fraction]) -> Unit:
        kept = tuple(sorted(((n, p) for n, p in powers.items() if p != 0), key=lambda item: _order(item[0])))
        top = [_power_text(n, p) for n, p in kept if p > 0]
        bottom = [_power_text(n, -p) for n, p in kept if p < 0]
        text = "*".join(top) or "1"
        if bottom:
            text += "/" + (bottom[0] if len(bottom) == 1 else "(" + "*".join(bottom) + ")")
        return cls(kept, text)

    def _dict(self) -> dict[str, Fraction]:
        return dict(self.powers)

    def __mul__(self, other: Unit) -> Unit:
        merged = self._dict()
        for name, power in other.powers:
            merged[name] = merged.get(name, Fraction(0)) + power
        return Unit.of(merged)

    def __truediv__(self, other: Unit) -> Unit:
        return self * other**-1

    def __pow__(self, exponent: int | Fraction) -> Unit:
        return Unit.of({n: p * Fraction(exponent) for n, p in self.powers})

    def per(self, other: Unit) -> Unit:
        """``self / other`` printed as the two units divided, e.g. ``rad/s^2/(N*m)``: the unit of
        a derivative of a quantity of unit ``self`` by one of unit ``other``."""
        quotient = self / other
        if other.text == "1":
            return quotient
        right = other.text if len(other.powers) == 1 and other.powers[0][1] > 0 else f"({other.text})"
        return Unit(quotient.powers, f"{self.text}/{right}")

    def base(self) -> Unit:
        """The same unit in SI base units, the radian dimensionless: ``N*m*s^2/rad`` is ``kg*m^2``."""
        merged: dict[str, Fraction] = {}
        for name, power in self.powers:
            for base, p in _SI.get(name, {name: Fraction(1)}).items():
                merged[base] = merged.get(base, Fraction(0)) + p * power
        return Unit.of(merged)

    def same_dimension(self, other: Unit) -> bool:
        """Equal in SI base units (the radian dimensionless)."""
        return self.base().powers == other.base().powers

    def __str__(self) -> str:
        return self.text


def parse(text: str) -> Unit:
    """The unit written ``text``: names and integer powers joined by ``*`` and ``/``, with
    parentheses (``"1"`` is dimensionless). A malformed text is a ValueError naming it."""
    tokens = _TOKEN.findall(text)
    if "".join(tokens) != text.replace(" ", ""):
        raise ValueError(f"unit {text!r}: only names, integers, *, /, ^ and parentheses are allowed")
    position = 0

    def peek() -> str | None:
        return tokens[position] if position < len(tokens) else None

    def take() -> str:
        nonlocal position
        if position >= len(tokens):
            raise ValueError(f"unit {text!r} ends early")
        position += 1
        return tokens[position - 1]

    def factor() -> Unit:
        token = take()
        if token == "(":
            inner = product()
            if take() != ")":
                raise ValueError(f"unit {text!r}: unbalanced parentheses")
            found = inner
        elif token.isdigit():
            if token != "1":
                raise ValueError(f"unit {text!r}: a number other than 1 is not a unit")
            found = Unit.of({})
        elif token.isalpha():
            found = Unit.of({token: Fraction(1)})
        else:
            raise ValueError(f"unit {text!r}: unexpected {token!r}")
        if peek() == "^":
            take()
            sign = -1 if peek() == "-" and take() else 1
            found = found ** (sign * int(take()))
        return found

    def product() -> Unit:
        found = factor()
        while peek() in ("*", "/"):
            found = found * factor() if take() == "*" else found / factor()
        return found

    result = product()
    if position != len(tokens):
        raise ValueError(f"unit {text!r}: unexpected {tokens[position]!r}")
    return result


ONE = Unit.of({})
SECOND = parse("s")
JOULE = parse("J")  # energy: the kinetic and potential energies of eq. (3)-(4)


def generalised_force(coordinate: Unit) -> Unit:
    """The unit of the generalised force of a coordinate, energy per coordinate (dL/dq): a
    torque ``N*m`` for an angle, a force ``N`` for a length, ``J/<unit>`` otherwise."""
    if coordinate.same_dimension(ONE):
        return parse("N*m")
    if coordinate.base().powers == parse("m").powers:
        return parse("N")
    return JOULE.per(coordinate)


def summary(units: list[Unit]) -> str:
    """The distinct units of a matrix's elements, as one string: ``"1/s, 1/s^2"``."""
    return ", ".join(sorted({u.text for u in units}))
