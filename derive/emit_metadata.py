"""Print the model's parameters and the functions' signatures as a plain-data Python module.

Both runtime backends read it, so parameter defaults, validation rules and argument shapes have
one source: the model in ``derive/``.
"""

from __future__ import annotations

from derive.codegen import Argument, Lowered
from derive.model import LagrangianModel


def _arguments(args: tuple[Argument, ...]) -> str:
    return "(" + "".join(f'("{a.name}", ({a.shape[0]}, {a.shape[1]})), ' for a in args).rstrip(", ") + ",)"


def emit_metadata(
    model: LagrangianModel, functions: list[Lowered], prefix: str, header: str, model_id: int
) -> str:
    out = [f'"""{header}"""', "", f'MODEL = "{model.name}"', f'C_PREFIX = "{prefix}"']
    out += [
        "# equal to <PREFIX>_MODEL_ID in model.h: the compiled C and this file come from one derive",
        f"MODEL_ID = {model_id}",
        "",
    ]
    out.append("# name, unit, default, rule, description; the order of the parameter vector p")
    out.append("PARAMETERS = (")
    out += [
        f'    ("{p.name}", "{p.unit}", {p.default!r}, "{p.rule}", "{p.description}"),'
        for p in model.parameters
    ]
    out += [
        ")",
        "",
        "# function name -> argument names and (rows, cols); matrices are row-major",
        "SIGNATURES: dict[str, dict[str, tuple[tuple[str, tuple[int, int]], ...]]] = {",
    ]
    for lowered in functions:
        fn = lowered.function
        out.append(f'    "{fn.name}": {{')
        out.append(f'        "inputs": {_arguments(fn.inputs)},')
        out.append(f'        "outputs": {_arguments(fn.outputs)},')
        out.append("    },")
    out += ["}", ""]
    return "\n".join(out)
