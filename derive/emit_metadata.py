"""Print the model's parameters and the functions' signatures as a plain-data Python module.

Both runtime backends read it, so parameter defaults, validation rules and argument shapes have
one source: the model in ``derive/``.
"""

from __future__ import annotations

from collections.abc import Sequence

from derive.codegen import Argument, Lowered, input_layouts
from derive.designs import Layout
from derive.model import LagrangianModel


def _arguments(args: tuple[Argument, ...]) -> str:
    return "(" + "".join(f'("{a.name}", ({a.shape[0]}, {a.shape[1]})), ' for a in args).rstrip(", ") + ",)"


def _slot_width(slot: tuple[str, int] | None) -> str:
    """A design's (argument, width) as Python source; None for a design without one."""
    return "None" if slot is None else f"({slot[0]!r}, {slot[1]})"


def emit_metadata(
    model: LagrangianModel,
    functions: list[Lowered],
    prefix: str,
    header: str,
    model_id: int,
    designs: Sequence[Layout] = (),
) -> str:
    out = [
        f'"""{header}"""',
        "",
        f'MODEL = "{model.name}"',
        f'TITLE = "{model.title}"',
        f'C_PREFIX = "{prefix}"',
    ]
    out.append(f"DOF = {len(model.coordinates)}  # coordinates; the state is [q, dq/dt], 2 * DOF values")
    # Printed only for the models that have them, so that the files of every other model stay as
    # they were: the joints no input drives (computed torque refused), the torque limits.
    free = [i + 1 for i in range(len(model.coordinates)) if all(v == 0 for v in model.input_map.row(i))]
    if not model.fully_actuated:
        out.append("# joints (1-based) no input drives: the paper's computed torque needs one at every joint")
        out.append(f"UNACTUATED_JOINTS = ({''.join(f'{j}, ' for j in free).rstrip(' ')})")
    if model.torque_limits:
        out.append("# the parameter bounding each input, |u_j| <= limit_j: the default torque saturation")
        out.append(f"TORQUE_LIMITS = ({''.join(f'{s.name!r}, ' for s in model.torque_limits).rstrip(' ')})")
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
    out += [")", ""]
    out.append("# the element names of every input argument, in order: column layouts for the runtime")
    out.append("SLOTS = {")
    for name, names in sorted(input_layouts(functions).items()):
        out.append(f'    "{name}": ({"".join(f"{n!r}, " for n in names).rstrip(" ")}),')
    out += [
        "}",
        "",
        "# the controller designs derived for the model (derive/designs): their functions, and the",
        "# argument of SLOTS that carries their gains and their reference, with its width",
        "CONTROLLER_DESIGNS = {",
    ]
    for d in designs:
        out += [
            f'    "{d.name}": {{',
            '        "functions": (',
            *(f"            {name!r}," for name in d.functions),
            "        ),",
            f'        "gains": {_slot_width(d.gains)},',
            f'        "reference": {_slot_width(d.reference)},',
            "    },",
        ]
    out += [
        "}",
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
