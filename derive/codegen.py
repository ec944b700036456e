"""What the code emitters print: functions of named vector arguments, lowered to CSE'd assignments.

Both the CasADi and the C emitter print the same :class:`Lowered` form, so the two backends
compute the same operations in the same order. Nothing here knows physics.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import sympy as sp

from derive.trig_sums import sums_of_angles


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
    export_size: bool = False  # the C header names its size, for callers that allocate it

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
    lanes: bool = False  # C also gets <name>_lanes: the same code over many points at once
    # Named intermediate values, in order: each may use the inputs and the names before it, and the
    # outputs may use all of them. A linear solve is printed this way (an unrolled factorisation)
    # instead of as a symbolic inverse.
    definitions: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()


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


def input_layouts(functions: list[Lowered]) -> dict[str, tuple[str, ...]]:
    """The element names of every input argument, by argument name, collected once for the
    metadata's SLOTS and the C index enums; the constants of the ``_prepare`` functions, which
    differ per function, are left out. Two layouts under one name are a ValueError."""
    found: dict[str, tuple[str, ...]] = {}
    for lowered in functions:
        for arg in lowered.function.inputs:
            if arg.name == "consts":
                continue
            names = tuple(slot.name for slot in arg.slots)
            if found.setdefault(arg.name, names) != names:
                raise ValueError(f"input {arg.name!r}: layouts differ: {sorted({found[arg.name], names})}")
    return found


class NameClash(ValueError):
    """An argument shares its name with a symbol: printed code would shadow one with the other."""


class UnknownSymbol(ValueError):
    """An output uses a symbol that is neither an input nor a definition: the code would not compile."""


def _in_dependency_order(assignments: list[tuple[sp.Symbol, sp.Expr]]) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The assignments reordered so that each comes after every assignment it uses; among those
    ready, the earliest in the given order first (deterministic)."""
    assigned = {symbol for symbol, _ in assignments}
    done: set[sp.Symbol] = set()
    pending, ordered = list(assignments), []
    while pending:
        for i, (symbol, expr) in enumerate(pending):
            if (expr.free_symbols & assigned) <= done:
                ordered.append(pending.pop(i))
                done.add(symbol)
                break
        else:
            raise ValueError(f"cyclic definitions: {[str(s) for s, _ in pending]}")
    return ordered


def lower(function: Function) -> Lowered:
    """Eliminate common subexpressions across all outputs of ``function``, deterministically.

    One elimination runs over the definitions and the outputs together, the defined names taken as
    atoms, so a subexpression shared by a definition and an output (sin(q2) in the controller's
    torque and in the plant's bias forces) is computed once; the temporaries and definitions are
    then put in dependency order, so a value is always computed before its first use. Before
    that, sines and cosines of sums of angles are written with the addition formulas where this
    saves library calls (:mod:`derive.trig_sums`): arm3's closed loop calls 6 instead of 9.
    """
    arg_names = [a.name for a in (*function.inputs, *function.outputs)]
    input_symbols = {slot.value for a in function.inputs for slot in a.slots}
    defined = [symbol for symbol, _ in function.definitions]
    symbol_names = {str(s) for s in input_symbols} | {str(s) for s in defined}
    clash = (set(arg_names) & symbol_names) | {n for n in arg_names if arg_names.count(n) > 1}
    if clash:
        raise NameClash(f"{function.name}: argument names {sorted(clash)} clash with symbols or each other")
    if len(set(map(str, defined))) != len(defined) or input_symbols & set(defined):
        raise NameClash(f"{function.name}: a definition repeats a name, or redefines an input")
    exprs = [slot.value for out in function.outputs for slot in out.slots]
    known = input_symbols | set(defined)
    for expr in [*exprs, *(e for _, e in function.definitions)]:
        unknown = sp.sympify(expr).free_symbols - known
        if unknown:
            raise UnknownSymbol(
                f"{function.name}: {sorted(map(str, unknown))} are not among its inputs or definitions"
            )
    # sin/cos of sums of angles from those of the single angles, before CSE (derive/trig_sums.py)
    trig, rewritten, _ = sums_of_angles(
        [*(e for _, e in function.definitions), *exprs], set(arg_names) | symbol_names
    )
    named = [*trig, *zip(defined, rewritten[: len(defined)])]
    exprs = rewritten[len(defined) :]
    definitions = [expr for _, expr in named]
    shared, reduced_all = sp.cse([*definitions, *exprs], symbols=sp.numbered_symbols("t"), order="canonical")
    defined_values = list(zip((symbol for symbol, _ in named), reduced_all[: len(definitions)]))
    temporaries = _in_dependency_order([*shared, *defined_values])
    reduced = reduced_all[len(definitions) :]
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


def _hoist(expr: sp.Basic, invariant: set[sp.Symbol], table: dict[sp.Basic, sp.Symbol]) -> sp.Basic:
    """Replace the largest invariant-only subexpressions of ``expr`` by constant symbols.

    In a sum or product the invariant-only terms are grouped into one constant, so that
    ``-b*dtheta/(L**2*m)`` becomes ``c0*dtheta``. Traversal follows SymPy's canonical argument
    order, so the numbering is deterministic.
    """
    if expr.is_Number:
        return expr
    if expr.is_Atom and not expr.free_symbols <= invariant:
        return expr
    if expr.free_symbols <= invariant:
        if expr not in table:
            table[expr] = sp.Symbol(f"c{len(table)}", real=True)
        return table[expr]
    if isinstance(expr, (sp.Add, sp.Mul)):
        fixed = [a for a in expr.args if a.free_symbols <= invariant]
        varying = [_hoist(a, invariant, table) for a in expr.args if not a.free_symbols <= invariant]
        if fixed:
            varying.append(_hoist(expr.func(*fixed), invariant, table))
        return expr.func(*varying)
    return expr.func(*(_hoist(a, invariant, table) for a in expr.args))


def hoisted(function: Function, invariant: tuple[str, ...]) -> tuple[Function, Function]:
    """Split ``function`` into ``<name>_prepare`` (invariant inputs to constants) and
    ``<name>_prepared`` (the other inputs and the constants to the outputs).

    A caller that evaluates the function many times with the same invariant inputs (the gains
    and parameters of a simulation) computes the constants once: divisions and products of
    parameters leave the inner loop.
    """
    unknown = set(invariant) - {a.name for a in function.inputs}
    if unknown:
        raise ValueError(f"{function.name}: no inputs named {sorted(unknown)}")
    fixed_args = tuple(a for a in function.inputs if a.name in invariant)
    free_args = tuple(a for a in function.inputs if a.name not in invariant)
    symbols = {slot.value for a in fixed_args for slot in a.slots}
    table: dict[sp.Basic, sp.Symbol] = {}
    outputs = tuple(
        Argument(
            out.name,
            out.description,
            tuple(Slot(s.name, _hoist(s.value, symbols, table), s.unit) for s in out.slots),
            out.shape,
        )
        for out in function.outputs
    )
    definitions = tuple((symbol, _hoist(expr, symbols, table)) for symbol, expr in function.definitions)
    constants = replace(
        vector_argument(
            "consts",
            f"constants of {function.name} from {', '.join(invariant)}",
            [(str(sym), expr, "") for expr, sym in table.items()],
        ),
        export_size=True,
    )
    prepare = Function(
        f"{function.name}_prepare",
        f"the constants of {function.name}: the parts that depend on {', '.join(invariant)} only",
        function.equations,
        fixed_args,
        (constants,),
    )
    consts_in = vector_argument(
        "consts", constants.description, [(str(sym), sym, "") for sym in table.values()]
    )
    prepared = Function(
        f"{function.name}_prepared",
        f"{function.summary}, from the constants of {function.name}_prepare",
        function.equations,
        (*free_args, consts_in),
        outputs,
        lanes=True,
        definitions=definitions,
    )
    return prepare, prepared
