"""SymPy printers for the emitters: C99 with only <math.h>, and Python over ``casadi``."""

from __future__ import annotations

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

# 21 significant digits: the nearest double to pi, without relying on M_PI (not in C99).
_PI_LITERAL = "3.14159265358979323846"


def _small_power(base: str, exponent: int) -> str | None:
    """``x*x*x`` for small integer powers: exact, and cheaper than pow() at any optimisation level."""
    if 2 <= exponent <= 4:
        return "*".join([base] * exponent)
    return None


class CPrinter(C99CodePrinter):
    """C99 printer: small powers multiplied out, pi as a literal, no non-standard macros."""

    def _print_Pi(self, expr: sp.Basic) -> str:
        return _PI_LITERAL

    def _print_Pow(self, expr: sp.Pow) -> str:
        base = self.parenthesize(expr.base, PRECEDENCE["Atom"], strict=True)
        exp = expr.exp
        if exp.is_Integer and (text := _small_power(base, int(exp))):
            return f"({text})"
        if exp == -1:
            return f"(1.0/{base})"
        if exp.is_Integer and exp < 0 and (text := _small_power(base, -int(exp))):
            return f"(1.0/({text}))"
        if exp == sp.S.Half:
            return f"sqrt({self._print(expr.base)})"
        if exp == -sp.S.Half:
            return f"(1.0/sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr)

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        """Nested ``?:`` on one line (SymPy's breaks each branch over three lines)."""
        *branches, (last, last_condition) = expr.args
        if last_condition != sp.true:
            raise ValueError(f"a Piecewise needs a final True branch to print: {expr}")
        text = self._print(last)
        for value, condition in reversed(branches):
            text = f"(({self._print(condition)}) ? ({self._print(value)}) : ({text}))"
        return text


class CasadiPrinter(PythonCodePrinter):
    """Python printer whose math functions are CasADi's, so the code builds SX graphs."""

    def _module_format(self, fqn: str, register: bool = True) -> str:
        if fqn.startswith("math."):
            return "ca." + fqn.removeprefix("math.")
        raise ValueError(f"no CasADi equivalent for {fqn}")

    def _fold(self, function: str, expr: sp.Basic) -> str:
        """``f(f(a, b), c)``: CasADi's fmax and fmin take two arguments."""
        args = [self._print(a) for a in expr.args]
        text = args[0]
        for arg in args[1:]:
            text = f"{function}({text}, {arg})"
        return text

    def _print_Max(self, expr: sp.Max) -> str:
        return self._fold("ca.fmax", expr)

    def _print_Min(self, expr: sp.Min) -> str:
        return self._fold("ca.fmin", expr)

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        """Nested ``ca.if_else``: a Python conditional cannot branch on a symbolic condition."""
        *branches, (last, last_condition) = expr.args
        if last_condition != sp.true:
            raise ValueError(f"a Piecewise needs a final True branch to print: {expr}")
        text = self._print(last)
        for value, condition in reversed(branches):
            text = f"ca.if_else({self._print(condition)}, {self._print(value)}, {text})"
        return text
