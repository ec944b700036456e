"""Linear solves with a symmetric positive-definite matrix, as definitions for generated code.

Forward dynamics solve ``M(q) qdd = tau - h`` (DESIGN.md): printing ``M^-1`` symbolically grows
fast with the number of coordinates and divides by a determinant that cancels badly, so the
solve is written out as an unrolled LDL^T factorisation, one named value per step, which the
code lowering turns into straight-line code (:attr:`derive.codegen.Function.definitions`).
LDL^T needs no square roots and is stable without pivoting for a positive-definite matrix, which
a mass matrix is.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import sympy as sp

Definitions = list[tuple[sp.Symbol, sp.Expr]]


@dataclass
class Factorisation:
    """``M = L D L^T`` of an n-by-n matrix as definitions: unit lower ``L``, diagonal ``D``."""

    prefix: str
    size: int
    definitions: Definitions
    lower: dict[tuple[int, int], sp.Symbol]  # L[i, j], i > j
    inverse_diagonal: list[sp.Symbol]  # 1 / D[j]

    def _define(self, name: str, expr: sp.Expr) -> sp.Symbol:
        symbol = sp.Symbol(f"{self.prefix}{name}", real=True)
        self.definitions.append((symbol, expr))
        return symbol

    def solve(self, rhs: sp.Matrix, name: str) -> sp.Matrix:
        """The definitions of ``x`` with ``M x = rhs``, a column; returns the symbols of x."""
        n = self.size
        y: list[sp.Expr] = []
        for i in range(n):  # L y = rhs
            y.append(
                self._define(f"{name}y{i}", rhs[i] - sum((self.lower[i, k] * y[k] for k in range(i)), 0))
            )
        x: list[sp.Expr] = [sp.S.Zero] * n
        for i in reversed(range(n)):  # D L^T x = y
            x[i] = self._define(
                f"{name}{i}",
                y[i] * self.inverse_diagonal[i] - sum((self.lower[k, i] * x[k] for k in range(i + 1, n)), 0),
            )
        return sp.Matrix(x)

    def fork(self) -> Factorisation:
        """A copy whose solves add their definitions to a list of its own: one factorisation is
        shared by every generated function that solves with the same matrix, and each function
        gets the factors' definitions followed by those of its own solves."""
        return replace(self, definitions=list(self.definitions))


def factorise(matrix: sp.Matrix, prefix: str) -> Factorisation:
    """Definitions of the LDL^T factors of the symmetric ``matrix``; names start with ``prefix``."""
    n = matrix.shape[0]
    if matrix.shape != (n, n) or (matrix - matrix.T).applyfunc(sp.expand) != sp.zeros(n, n):
        raise ValueError(f"{prefix}: LDL^T needs a symmetric matrix")
    fact = Factorisation(prefix, n, [], {}, [])
    entries = {}
    for i in range(n):
        for j in range(i + 1):
            entries[i, j] = fact._define(f"M{i}{j}", matrix[i, j])
    diagonal: list[sp.Symbol] = []
    for j in range(n):
        d = entries[j, j] - sum((fact.lower[j, k] ** 2 * diagonal[k] for k in range(j)), 0)
        diagonal.append(fact._define(f"D{j}", d))
        fact.inverse_diagonal.append(fact._define(f"Dinv{j}", 1 / diagonal[j]))
        for i in range(j + 1, n):
            off = entries[i, j] - sum(
                (fact.lower[i, k] * fact.lower[j, k] * diagonal[k] for k in range(j)), 0
            )
            fact.lower[i, j] = fact._define(f"L{i}{j}", off * fact.inverse_diagonal[j])
    return fact
