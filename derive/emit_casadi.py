"""Print lowered functions as a readable Python module that builds ``casadi.Function`` objects.

The module is source, not a serialised blob, so it survives CasADi upgrades and reviews as text.
"""

from __future__ import annotations

from derive.codegen import Argument, Lowered
from derive.printers import CasadiPrinter


def _output_expr(arg: Argument, values: list[str]) -> str:
    rows, cols = arg.shape
    if cols == 1:
        return f"ca.vertcat({', '.join(values)})"
    grid = ", ".join("[" + ", ".join(values[r * cols : (r + 1) * cols]) + "]" for r in range(rows))
    return f"ca.blockcat([{grid}])"


def _builder(lowered: Lowered, printer: CasadiPrinter) -> list[str]:
    fn = lowered.function
    out = [f"def _build_{fn.name}() -> ca.Function:", f'    """{fn.summary}, {fn.equations}."""']
    out += [f'    {a.name} = ca.SX.sym("{a.name}", {a.size})' for a in fn.inputs]
    out += [f"    {sym} = {arg}[{i}]" for sym, arg, i in lowered.unpacked]
    out += [f"    {sym} = {printer.doprint(expr)}" for sym, expr in lowered.temporaries]
    for arg in fn.outputs:
        values = [printer.doprint(e) for name, _, e in lowered.results if name == arg.name]
        out.append(f"    {arg.name}_out = {_output_expr(arg, values)}")
    ins = ", ".join(a.name for a in fn.inputs)
    outs = ", ".join(f"{a.name}_out" for a in fn.outputs)
    names_in = ", ".join(f'"{a.name}"' for a in fn.inputs)
    names_out = ", ".join(f'"{a.name}"' for a in fn.outputs)
    out.append(f'    return ca.Function("{fn.name}", [{ins}], [{outs}], [{names_in}], [{names_out}])')
    return out


def emit_casadi(functions: list[Lowered], header: str) -> str:
    printer = CasadiPrinter()
    out = [f'"""{header}"""', "", "import casadi as ca", ""]
    for lowered in functions:
        out += ["", *_builder(lowered, printer), ""]
    out += ["", "FUNCTIONS = {"]
    out += [f'    "{lowered.function.name}": _build_{lowered.function.name}(),' for lowered in functions]
    out += ["}", ""]
    return "\n".join(out)
