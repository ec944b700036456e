"""Print lowered functions as C99: ``model.h`` declares, ``model.c`` defines.

Rules (DESIGN.md): only <math.h>, no malloc, no globals, no static state; ``const double*`` in,
``double*`` out; a comment on each declaration states its inputs, outputs and units. The header
is also valid C++ (``extern "C"``, no ``restrict``): ``restrict`` on a parameter is not part of a
function's type (C99 6.7.5.3p15), so only the definitions in model.c carry it.

Every function ``<name>`` also gets ``<name>_points``: the same statements in a loop over
``points`` points, so that a caller evaluates many points in one call. Input ``a`` of point j is
the row at ``a + j*a_stride`` (stride 0: one row shared by every point, stride = its size: one
row per point); outputs are written row after row, (points, size).

A function marked ``lanes`` also gets ``<name>_lanes``: the same statements in a loop over
independent points, each argument stored lane-minor (element i of lane j at ``arg[i*lanes + j]``),
so that a compiler can evaluate several points per instruction.

Precision: every value is ``<prefix>_real``, ``double`` by default and ``float`` when compiled
with ``-DMODEL_SINGLE_PRECISION`` (one switch for every model, for processors without a double
FPU). The printed expressions are the same text in both (see :class:`derive.printers.CPrinter`):
math functions are ``<PREFIX>_SIN``-style macros that model.c maps to ``sin`` or ``sinf``, and
literals are integers or casts to ``<prefix>_real``. In double, ``<prefix>_real`` is a typedef
(what a reader without a preprocessor, such as cffi's cdef, sees); in float it is a macro.

Index enums: the sizes ``<PREFIX>_NQ``, ``_NX``, ``_NU``, ``_NP`` and one name per element of the
inputs named ``x``, ``u`` and ``p`` (``<PREFIX>_X_Q1``, ...), from the functions' own arguments.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

from sympy import sstr

from derive.codegen import Argument, Lowered, input_layouts
from derive.printers import CPrinter

LANES = "lanes"  # the lane count parameter of a _lanes function
LANE = "lane"  # its loop index
POINTS = "points"  # the point count parameter of a _points function
POINT = "point"  # its loop index
STRIDE = "_stride"  # suffix of the row stride parameter of each input of a _points function

PRECISION_SWITCH = "MODEL_SINGLE_PRECISION"  # the define that builds every model in float
STATE, INPUT, PARAMETERS = "x", "u", "p"  # the inputs whose elements get index enums
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

# ``index(argument name, element)``: the subscript of that element in the printed code
Index = Callable[[str, int], str]


def _c_name(prefix: str, name: str) -> str:
    return f"{prefix}_{name}"


def _describe(direction: str, arg: Argument) -> list[str]:
    rows, cols = arg.shape
    shape = f"[{arg.size}]" if cols == 1 else f"[{rows}*{cols}] row-major"
    lines = [f" * {direction} {arg.name}{shape}: {arg.description}"]
    for i, slot in enumerate(arg.slots):
        if slot.unit:
            lines.append(f" *     [{i}] {slot.name} [{slot.unit}]")
        elif direction == "out":  # a derived constant: say what it is
            lines.append(f" *     [{i}] {slot.name} = {sstr(slot.value)}")
        else:
            lines.append(f" *     [{i}] {slot.name} (see the _prepare function)")
    return lines


def _real(prefix: str) -> str:
    """The floating-point type name of a model's code."""
    return f"{prefix}_real"


def _precision_block(prefix: str) -> list[str]:
    real = _real(prefix)
    return [
        f"/* {real}: the type of every argument and of all arithmetic below. double by default;",
        f" * float when compiled with -D{PRECISION_SWITCH} (model.c then calls sinf, cosf, ...",
        " * and has no double operation, for processors without a double-precision FPU). In float it",
        " * is a macro, so that readers without a preprocessor (cffi) see the one typedef. */",
        f"#ifdef {PRECISION_SWITCH}",
        f"#define {real} float",
        "#else",
        f"typedef double {real};",
        "#endif",
    ]


def _input_slots(functions: list[Lowered], name: str) -> tuple[str, ...]:
    """The element names of the input ``name``: the same in every function that takes it."""
    layouts = input_layouts(functions)
    if name not in layouts:
        raise ValueError(f"input {name!r} for the index enums: no function takes it")
    return layouts[name]


def _index_enums(prefix: str, functions: list[Lowered]) -> list[str]:
    """Sizes and element indices of the state, input and parameter vectors."""
    upper = prefix.upper()
    state, inputs, parameters = (_input_slots(functions, n) for n in (STATE, INPUT, PARAMETERS))
    if len(state) % 2:
        raise ValueError(f"the state {STATE!r} has {len(state)} elements: not [q, dq/dt]")
    out = [
        "/* Sizes: NQ coordinates q, NX = 2 NQ states x = [q, dq/dt], NU inputs u, NP parameters p. */",
        f"enum {{ {upper}_NQ = {len(state) // 2}, {upper}_NX = {len(state)}, "
        f"{upper}_NU = {len(inputs)}, {upper}_NP = {len(parameters)} }};",
        "/* The index of each element of x, u and p. */",
    ]
    for arg, slots in ((STATE, state), (INPUT, inputs), (PARAMETERS, parameters)):
        names = [f"{upper}_{arg.upper()}_{slot.upper()}" for slot in slots]
        bad = [n for n in names if not _IDENTIFIER.fullmatch(n)]
        if bad or len(set(names)) != len(names):
            raise ValueError(f"input {arg!r}: index names {names} are not distinct C identifiers")
        out.append(
            f"enum {{ {names[0]} = 0, {', '.join(names[1:])} }};"
            if names[1:]
            else f"enum {{ {names[0]} = 0 }};"
        )
    return out


def _prototype(prefix: str, lowered: Lowered, variant: str = "", restrict: bool = False) -> str:
    """The declaration of ``<name>``, ``<name>_lanes`` or ``<name>_points`` (``variant``)."""
    fn = lowered.function
    pointer = "*restrict " if restrict else "*"
    real = _real(prefix)
    params = []
    for a in fn.inputs:
        params.append(f"const {real} {pointer}{a.name}")
        if variant == "points":
            params.append(f"long {a.name}{STRIDE}")
    params += [f"{real} {pointer}{a.name}" for a in fn.outputs]
    count = {"": [], "lanes": [f"int {LANES}"], "points": [f"long {POINTS}"]}[variant]
    name = _c_name(prefix, fn.name) + (f"_{variant}" if variant else "")
    return f"void {name}({', '.join(count + params)})"


def _points_comment(prefix: str, lowered: Lowered) -> str:
    name = _c_name(prefix, lowered.function.name)
    return (
        f"/* {name}_points: {name} at points j = 0 .. {POINTS}-1, reading each input a at row "
        f"a + j*a{STRIDE} (stride 0: one row for all points); outputs (points, size), row after "
        "row, not overlapping the inputs. */"
    )


def emit_header(prefix: str, functions: list[Lowered], header: str, model_id: int) -> str:
    guard = f"{prefix.upper()}_MODEL_H"
    out = [f"/* {header} */", f"#ifndef {guard}", f"#define {guard}", ""]
    out += ["#ifdef __cplusplus", 'extern "C" {', "#endif", ""]
    out.append("/* Identifies this generated code; the runtime checks it against its metadata. */")
    out += [f"enum {{ {prefix.upper()}_MODEL_ID = {model_id} }};", ""]
    out += [*_precision_block(prefix), ""]
    out += [*_index_enums(prefix, functions), ""]
    for lowered in functions:
        fn = lowered.function
        out.append(f"/* {_c_name(prefix, fn.name)}: {fn.summary}, {fn.equations}.")
        for arg in fn.inputs:
            out += _describe("in ", arg)
        for arg in fn.outputs:
            out += _describe("out", arg)
        out.append(f" * {lowered.operation_count} operations after common-subexpression elimination.")
        out.append(" */")
        out.append(_prototype(prefix, lowered) + ";")
        out += [
            f"enum {{ {_c_name(prefix, fn.name).upper()}_{arg.name.upper()}_SIZE = {arg.size} }};"
            for arg in fn.outputs
            if arg.export_size
        ]
        out.append(_points_comment(prefix, lowered))
        out.append(_prototype(prefix, lowered, "points") + ";")
        if fn.lanes:
            name = _c_name(prefix, fn.name)
            out.append(
                f"/* {name}_lanes: {name} at {LANES} points at once: element i of lane j of each "
                f"argument at arg[i*{LANES} + j], no argument overlapping another. */"
            )
            out.append(_prototype(prefix, lowered, "lanes") + ";")
        out.append("")
    out += ["#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */"]
    return "\n".join(out) + "\n"


@dataclass(frozen=True)
class _Printed:
    """A lowered function with its expressions printed as C once, for all its variants."""

    lowered: Lowered
    temporaries: tuple[tuple[str, str], ...]  # name, C expression
    results: tuple[tuple[str, int, str], ...]  # argument name, index, C expression


def _print(lowered: Lowered, printer: CPrinter) -> _Printed:
    return _Printed(
        lowered,
        tuple((str(sym), printer.doprint(expr)) for sym, expr in lowered.temporaries),
        tuple((arg, i, printer.doprint(expr)) for arg, i, expr in lowered.results),
    )


def _body(printed: _Printed, index: Index, indent: str, real: str) -> list[str]:
    """Unpacking, temporaries and results."""
    out = [
        f"{indent}const {real} {sym} = {arg}[{index(arg, i)}];" for sym, arg, i in printed.lowered.unpacked
    ]
    out += [f"{indent}const {real} {sym} = {text};" for sym, text in printed.temporaries]
    out += [f"{indent}{arg}[{index(arg, i)}] = {text};" for arg, i, text in printed.results]
    return out


def _check_free(lowered: Lowered, names: set[str]) -> None:
    """The loop's own names must not shadow a symbol, a temporary or an argument."""
    fn = lowered.function
    taken = {str(s) for s, _, _ in lowered.unpacked} | {str(s) for s, _ in lowered.temporaries}
    taken |= {a.name for a in (*fn.inputs, *fn.outputs)}
    clash = sorted(names & taken)
    if clash:
        raise ValueError(f"{fn.name}: a symbol or argument is named {', '.join(map(repr, clash))}")


def _loop(prefix: str, printed: _Printed, variant: str, index: Index) -> list[str]:
    """``<name>_<variant>``: the body in a loop over ``lanes`` or ``points``."""
    lowered = printed.lowered
    count, counter, kind = (LANES, LANE, "int") if variant == "lanes" else (POINTS, POINT, "long")
    unused = list(lowered.unused_inputs)
    if variant == "points":
        unused += [f"{name}{STRIDE}" for name in lowered.unused_inputs]
    fn = lowered.function
    out = [f"/* {fn.equations}: {fn.summary}, at each of {count} points */"]
    out.append(_prototype(prefix, lowered, variant, restrict=True) + " {")
    out += [f"    (void){name};" for name in unused]
    out.append(f"    {kind} {counter};")
    out.append(f"    for ({counter} = 0; {counter} < {count}; ++{counter}) {{")
    out += _body(printed, index, "        ", _real(prefix))
    out += ["    }", "}", ""]
    return out


def _lanes_definition(prefix: str, printed: _Printed) -> list[str]:
    _check_free(printed.lowered, {LANES, LANE})

    def index(arg: str, i: int) -> str:
        return LANE if i == 0 else f"{i}*{LANES} + {LANE}"

    return _loop(prefix, printed, "lanes", index)


def _points_definition(prefix: str, printed: _Printed) -> list[str]:
    fn = printed.lowered.function
    _check_free(printed.lowered, {POINTS, POINT} | {f"{a.name}{STRIDE}" for a in fn.inputs})
    # inputs step by their stride, outputs by their size
    step = {a.name: f"{a.name}{STRIDE}" for a in fn.inputs} | {a.name: str(a.size) for a in fn.outputs}

    def index(arg: str, i: int) -> str:
        row = f"{POINT}*{step[arg]}"
        return f"{row} + {i}" if i else row

    return _loop(prefix, printed, "points", index)


def _math_block(math_functions: dict[str, str]) -> list[str]:
    """The math function macros of the printed code, mapped to the functions of each precision.

    Macros rather than ``#define sin sinf``: the names of <math.h> are reserved (C99 7.1.3).
    """
    used = sorted(math_functions.items())
    out = [f"/* The math functions of each precision (see {PRECISION_SWITCH} in model.h). */"]
    out.append(f"#ifdef {PRECISION_SWITCH}")
    out += [f"#define {macro} {function}f" for macro, function in used]
    out.append("#else")
    out += [f"#define {macro} {function}" for macro, function in used]
    return [*out, "#endif", ""]


def emit_source(prefix: str, functions: list[Lowered], header: str) -> str:
    printer = CPrinter(real=_real(prefix), math_prefix=f"{prefix.upper()}_")
    body: list[str] = []
    for lowered in functions:
        fn = lowered.function
        printed = _print(lowered, printer)
        body.append(f"/* {fn.equations}: {fn.summary} */")
        body.append(_prototype(prefix, lowered) + " {")
        body += [f"    (void){name};" for name in lowered.unused_inputs]
        body += _body(printed, lambda arg, i: str(i), "    ", _real(prefix))
        body.append("}")
        body.append("")
        body += _points_definition(prefix, printed)
        if fn.lanes:
            body += _lanes_definition(prefix, printed)
    out = [f"/* {header} */", "#include <math.h>", "", '#include "model.h"', ""]
    out += _math_block(printer.math_functions)
    # a translation unit that includes model.c (the cffi build) keeps no macro of it
    undefine = ["/* This file's macros end here: a file that includes it does not see them. */"]
    undefine += [f"#undef {macro}" for macro in sorted(printer.math_functions)]
    return "\n".join([*out, *body, *undefine]) + "\n"
