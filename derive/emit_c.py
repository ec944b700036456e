"""Print lowered functions as C99: ``model.h`` declares, ``model.c`` defines.

Rules (DESIGN.md): only <math.h>, no malloc, no globals, no static state; ``const double*`` in,
``double*`` out; a comment on each declaration states its inputs, outputs and units.
"""

from __future__ import annotations

from derive.codegen import Argument, Lowered
from derive.printers import CPrinter


def _c_name(prefix: str, name: str) -> str:
    return f"{prefix}_{name}"


def _describe(direction: str, arg: Argument) -> list[str]:
    rows, cols = arg.shape
    shape = f"[{arg.size}]" if cols == 1 else f"[{rows}*{cols}] row-major"
    lines = [f" * {direction} {arg.name}{shape}: {arg.description}"]
    lines += [f" *     [{i}] {slot.name} [{slot.unit}]" for i, slot in enumerate(arg.slots)]
    return lines


def _prototype(prefix: str, lowered: Lowered) -> str:
    fn = lowered.function
    params = [f"const double *{a.name}" for a in fn.inputs] + [f"double *{a.name}" for a in fn.outputs]
    return f"void {_c_name(prefix, fn.name)}({', '.join(params)})"


def emit_header(prefix: str, functions: list[Lowered], header: str) -> str:
    guard = f"{prefix.upper()}_MODEL_H"
    out = [f"/* {header} */", f"#ifndef {guard}", f"#define {guard}", ""]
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
        out.append("")
    out.append(f"#endif /* {guard} */")
    return "\n".join(out) + "\n"


def emit_source(prefix: str, functions: list[Lowered], header: str) -> str:
    printer = CPrinter()
    out = [f"/* {header} */", "#include <math.h>", "", '#include "model.h"', ""]
    for lowered in functions:
        fn = lowered.function
        out.append(f"/* {fn.equations}: {fn.summary} */")
        out.append(_prototype(prefix, lowered) + " {")
        out += [f"    (void){name};" for name in lowered.unused_inputs]
        out += [f"    const double {sym} = {arg}[{i}];" for sym, arg, i in lowered.unpacked]
        out += [f"    const double {sym} = {printer.doprint(expr)};" for sym, expr in lowered.temporaries]
        out += [f"    {arg}[{i}] = {printer.doprint(expr)};" for arg, i, expr in lowered.results]
        out.append("}")
        out.append("")
    return "\n".join(out)
