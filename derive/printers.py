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
    """C99 printer for code that builds in double or in single precision from one text.

    Every floating-point literal is a cast to the ``real`` type name (``(arm2_real)1/2``,
    ``(arm2_real)3.14159265358979323846``) or an integer (``1/x``), and every math function is
    printed as ``<MATH_PREFIX><NAME>`` (``ARM2_SIN(q1)``), a macro that model.c maps to ``sin`` or
    ``sinf``: in double the arithmetic is that of plain ``1.0/2.0`` and ``sin``, and in float no
    operation is promoted to double. The macro names used are collected in :attr:`math_functions`.
    Small powers are multiplied out; pi is a literal (M_PI is not C99).
    """

    def __init__(self, real: str = "double", math_prefix: str = "", **settings: object) -> None:
        super().__init__(settings)
        self.real = real
        self.math_prefix = math_prefix
        self.math_functions: dict[str, str] = {}  # macro name -> C99 double-precision function

    def _math(self, function: str) -> str:
        """The macro standing for the C99 function ``function`` (``sin``, ``fmax``, ...)."""
        if function not in self._prec_funcs:
            raise ValueError(f"no float variant of {function}() in C99 <math.h>")
        macro = f"{self.math_prefix}{function.upper()}"
        self.math_functions[macro] = function
        return macro

    def _print_math_func(self, expr: sp.Basic, nest: bool = False, known: str | None = None) -> str:
        function = known if known is not None else self.known_functions[type(expr).__name__]
        if not isinstance(function, str):  # [(condition on the arguments, name), ...]
            function = next((name for test, name in function if test(*expr.args)), None)
            if function is None:
                raise ValueError(f"no C99 function for {expr}")
        args = [self._print(a) for a in expr.args]
        if nest:  # fmax(fmax(a, b), c): the C functions take two arguments
            text = args[0]
            for arg in args[1:]:
                text = f"{self._math(function)}({text}, {arg})"
            return text
        return f"{self._math(function)}({', '.join(args)})"

    def _print_Pi(self, expr: sp.Basic) -> str:
        return f"({self.real}){_PI_LITERAL}"

    def _print_Rational(self, expr: sp.Rational) -> str:
        """``(real)1/3``: the cast binds before the division, so this is ``1.0/3.0`` in double."""
        sign = "-" if expr.p < 0 else ""
        return f"{sign}({self.real}){abs(int(expr.p))}/{int(expr.q)}"

    def _print_Float(self, flt: sp.Float) -> str:
        text = super()._print_Float(flt)
        return f"-({self.real}){text[1:]}" if text.startswith("-") else f"({self.real}){text}"

    def _print_Pow(self, expr: sp.Pow) -> str:
        base = self.parenthesize(expr.base, PRECEDENCE["Atom"], strict=True)
        exp = expr.exp
        if exp.is_Integer and (text := _small_power(base, int(exp))):
            return f"({text})"
        # 1/x: the integer converts exactly, so this is 1.0/x in double and 1.0F/x in float
        if exp == -1:
            return f"(1/{base})"
        if exp.is_Integer and exp < 0 and (text := _small_power(base, -int(exp))):
            return f"(1/({text}))"
        if exp == sp.S.Half:
            return f"{self._math('sqrt')}({self._print(expr.base)})"
        if exp == -sp.S.Half:
            return f"(1/{self._math('sqrt')}({self._print(expr.base)}))"
        if exp == sp.S.One / 3:
            return f"{self._math('cbrt')}({self._print(expr.base)})"
        return f"{self._math('pow')}({self._print(expr.base)}, {self._print(exp)})"

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        """Nested ``?:`` on one line (SymPy's breaks each branch over three lines)."""
        return _nested_branches(self, expr, "(({condition}) ? ({value}) : ({otherwise}))")


# SymPy binds each function's printer to C99CodePrinter._print_math_func itself: rebind to ours
for _name in [name for name in dir(C99CodePrinter) if name.startswith("_print_")]:
    if getattr(C99CodePrinter, _name) is C99CodePrinter._print_math_func:
        setattr(CPrinter, _name, CPrinter._print_math_func)


def _nested_branches(printer: C99CodePrinter | PythonCodePrinter, expr: sp.Piecewise, template: str) -> str:
    """A Piecewise as nested two-way choices, innermost last: ``template`` has the fields
    condition, value and otherwise."""
    *branches, (last, last_condition) = expr.args
    if last_condition != sp.true:
        raise ValueError(f"a Piecewise needs a final True branch to print: {expr}")
    text = printer._print(last)
    for value, condition in reversed(branches):
        text = template.format(
            condition=printer._print(condition), value=printer._print(value), otherwise=text
        )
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
        return _nested_branches(self, expr, "ca.if_else({condition}, {value}, {otherwise})")
