"""What the code emitters print: functions of named vector arguments, lowered to CSE'd assignments.

Both the CasADi and the C emitter print the same :class:`Lowered` form, so the two backends
compute the same operations in the same order. Nothing here knows physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class Slot:
    """One element of a vector argument: its symbol (inputs) or expression (outputs), and unit."""

    name: str
    value: sp.Basic
    unit: str


@dataclass(frozen=True)
class Argument:
    """A named vector argument; ``shape`` is (rows, cols), stored row-major."""

    name: str
    description: str
    slots: tuple[Slot, ...]
    shape: tuple[int, int]

    @property
    def size(self) -> int:
        return len(self.slots)


@dataclass(frozen=True)
class Function:
    """A generated function: named vector inputs to named vector outputs."""

    name: str
    summary: str
    equations: str  # where the paper has it, e.g. "eq. (12), (17)" or "section IV"
    inputs: tuple[Argument, ...]
    outputs: tuple[Argument, ...]


@dataclass(frozen=True)
class Lowered:
    """A function as straight-line code: input unpacking, temporaries, output assignments."""

    function: Function
    unpacked: tuple[tuple[sp.Symbol, str, int], ...]  # symbol, argument name, index
    temporaries: tuple[tuple[sp.Symbol, sp.Expr], ...]
    results: tuple[tuple[str, int, sp.Expr], ...]  # argument name, index, expression
    unused_inputs: tuple[str, ...]
    operation_count: int


def vector_argument(name: str, description: str, slots: list[tuple[str, sp.Basic, str]]) -> Argument:
    """A column vector argument from (name, symbol or expression, unit) triples."""
    return Argument(name, description, tuple(Slot(*s) for s in slots), (len(slots), 1))


def matrix_argument(name: str, description: str, matrix: sp.Matrix, unit: str) -> Argument:
    """A matrix output, stored row-major, each element named ``name[i][j]``."""
    rows, cols = matrix.shape
    slots = tuple(Slot(f"{name}[{i}][{j}]", matrix[i, j], unit) for i in range(rows) for j in range(cols))
    return Argument(name, description, slots, (rows, cols))


class NameClash(ValueError):
    """An argument shares its name with a symbol: printed code would shadow one with the other."""


def lower(function: Function) -> Lowered:
    """Eliminate common subexpressions across all outputs of ``function``, deterministically."""
    arg_names = [a.name for a in (*function.inputs, *function.outputs)]
    symbol_names = {str(slot.value) for a in function.inputs for slot in a.slots}
    if clash := (set(arg_names) & symbol_names) or len(set(arg_names)) != len(arg_names):
        raise NameClash(f"{function.name}: argument names {sorted(clash or arg_names)} clash")
    exprs = [slot.value for out in function.outputs for slot in out.slots]
    temporaries, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), order="canonical")
    results, it = [], iter(reduced)
    for out in function.outputs:
        for index in range(out.size):
            results.append((out.name, index, next(it)))
    used = set().union(*(e.free_symbols for _, e in temporaries), *(e.free_symbols for *_, e in results))
    unpacked = tuple(
        (slot.value, arg.name, index)
        for arg in function.inputs
        for index, slot in enumerate(arg.slots)
        if slot.value in used
    )
    unused = tuple(arg.name for arg in function.inputs if not any(s.value in used for s in arg.slots))
    count = sum(sp.count_ops(e) for _, e in temporaries) + sum(sp.count_ops(e) for *_, e in results)
    return Lowered(function, unpacked, tuple(temporaries), tuple(results), unused, int(count))
