"""Print lowered functions as C99: ``model.h`` declares, ``model.c`` defines.

Rules (DESIGN.md): only <math.h>, no malloc, no globals, no static state; ``const double*`` in,
``double*`` out; a comment on each declaration states its inputs, outputs and units.

A function marked ``lanes`` also gets ``<name>_lanes``: the same statements in a loop over
independent points, each argument stored lane-minor (element i of lane j at ``arg[i*lanes + j]``)
behind ``restrict`` pointers, so that a compiler can evaluate several points per instruction.
"""

from __future__ import annotations

from sympy import sstr

from derive.codegen import Argument, Lowered
from derive.printers import CPrinter

LANES = "lanes"  # the lane count parameter of a _lanes function
LANE = "lane"  # its loop index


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


def _prototype(prefix: str, lowered: Lowered, lanes: bool = False) -> str:
    fn = lowered.function
    qualifier = "*restrict " if lanes else "*"
    params = [f"const double {qualifier}{a.name}" for a in fn.inputs]
    params += [f"double {qualifier}{a.name}" for a in fn.outputs]
    if lanes:
        return f"void {_c_name(prefix, fn.name)}_lanes(int {LANES}, {', '.join(params)})"
    return f"void {_c_name(prefix, fn.name)}({', '.join(params)})"


def emit_header(prefix: str, functions: list[Lowered], header: str, model_id: int) -> str:
    guard = f"{prefix.upper()}_MODEL_H"
    out = [f"/* {header} */", f"#ifndef {guard}", f"#define {guard}", ""]
    out.append("/* Identifies this generated code; the runtime checks it against its metadata. */")
    out += [f"enum {{ {prefix.upper()}_MODEL_ID = {model_id} }};", ""]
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
        if fn.lanes:
            out.append(
                f"/* {_c_name(prefix, fn.name)} at {LANES} points at once: element i of lane j of each "
                f"argument at arg[i*{LANES} + j]. */"
            )
            out.append(_prototype(prefix, lowered, lanes=True) + ";")
        out.append("")
    out.append(f"#endif /* {guard} */")
    return "\n".join(out) + "\n"


def _body(lowered: Lowered, printer: CPrinter, index: str, indent: str) -> list[str]:
    """Unpacking, temporaries and results; ``index(arg, i)`` is the subscript of element i."""
    out = [f"{indent}const double {sym} = {arg}[{index(i)}];" for sym, arg, i in lowered.unpacked]
    out += [f"{indent}const double {sym} = {printer.doprint(expr)};" for sym, expr in lowered.temporaries]
    out += [f"{indent}{arg}[{index(i)}] = {printer.doprint(expr)};" for arg, i, expr in lowered.results]
    return out


def _lane_subscript(i: int) -> str:
    return LANE if i == 0 else f"{i}*{LANES} + {LANE}"


def _lanes_definition(prefix: str, lowered: Lowered, printer: CPrinter) -> list[str]:
    names = {str(s) for s, _, _ in lowered.unpacked} | {str(s) for s, _ in lowered.temporaries}
    if names & {LANES, LANE}:
        raise ValueError(f"{lowered.function.name}: a symbol is named {LANES!r} or {LANE!r}")
    out = [_prototype(prefix, lowered, lanes=True) + " {"]
    out += [f"    (void){name};" for name in lowered.unused_inputs]
    out.append(f"    int {LANE};")
    out.append(f"    for ({LANE} = 0; {LANE} < {LANES}; ++{LANE}) {{")
    out += _body(lowered, printer, _lane_subscript, "        ")
    out += ["    }", "}", ""]
    return out


def emit_source(prefix: str, functions: list[Lowered], header: str) -> str:
    printer = CPrinter()
    out = [f"/* {header} */", "#include <math.h>", "", '#include "model.h"', ""]
    for lowered in functions:
        fn = lowered.function
        out.append(f"/* {fn.equations}: {fn.summary} */")
        out.append(_prototype(prefix, lowered) + " {")
        out += [f"    (void){name};" for name in lowered.unused_inputs]
        out += _body(lowered, printer, str, "    ")
        out.append("}")
        out.append("")
        if fn.lanes:
            out += _lanes_definition(prefix, lowered, printer)
    return "\n".join(out)
