"""``pendulum export-c``: a model and its controller as a self-contained C folder.

The folder holds the generated ``model.c``/``model.h`` and ``controller.c``/``controller.h`` of
the model (shipped in the wheel as package data, so no checkout is needed), its
``equations.md``, an example ``main.c`` that runs the closed loop (RK4 on the model's ``xdot``
with the torque held over each sample, the controller every sample, from rest, on the
controller's nominal configuration ``<prefix>_controller_defaults`` for 10 s) and prints the
final state, and a ``Makefile``: ``make`` builds ``closed_loop`` with ``-std=c99 -Wall -Wextra
-Werror -pedantic -O2 -lm``, ``make FLOAT=1`` the float build ``closed_loop_float``.

The run of ``main.c`` is ``Mechanism(model).simulate(K=lq_gains(20, 20, 1), dt=h,
control_period=h)`` of the runtime (section IV's first gain set, the paper's reference).
"""

from __future__ import annotations

from pathlib import Path

from pendulum import _generated
from pendulum.core._outputs import check_folder, replaced_set, write_text
from pendulum.core.backends import metadata
from pendulum.core.mechanism import mechanisms

#: The generated files copied into an export, in the order they are written.
GENERATED_FILES = ("model.h", "model.c", "controller.h", "controller.c", "equations.md")
#: The files written for the export itself.
WRITTEN_FILES = ("main.c", "Makefile")
#: The example's duration [s].
T_FINAL = 10.0


def generated_folder(model: str) -> Path:
    """The folder holding ``model``'s generated C (``generated/<model>`` in a source checkout, the wheel's
    package data otherwise).

    Raises
    ------
    ValueError
        ``model`` is not a generated model, or its C sources are not installed.
    """
    if not isinstance(model, str) or model not in mechanisms():
        raise ValueError(f"model must be one of {mechanisms()}, got {model!r}")
    for entry in _generated.__path__:
        folder = Path(entry) / model
        if (folder / "model.c").is_file():
            return folder
    raise ValueError(f"model {model!r}: its C sources are not installed (reinstall the package)")


def has_controller(model: str) -> bool:
    """True when ``model`` has a generated controller (the computed-torque design)."""
    return (generated_folder(model) / "controller.c").is_file()


def _main_source(model: str) -> str:
    meta = metadata(model)
    prefix = meta.C_PREFIX
    upper, real = prefix.upper(), f"{prefix}_real"
    names = meta.SLOTS["x"]
    shown = "\n".join(f'    printf("{name} %.17g\\n", (double)x[{i}]);' for i, name in enumerate(names))
    return f"""/* An example closed loop of {model}, written by `pendulum export-c`: the plant (RK4 on
 * {prefix}_xdot of model.h, with the torque held over each sample) driven by the sampled-data
 * controller of controller.h, called every sample period h. Plant and controller both have the
 * nominal parameters; the run starts at rest and lasts T_FINAL seconds. It prints the final state
 * [q, dq/dt], one "name value" line per element. The same run in Python:
 *     pendulum.mechanism("{model}").simulate(K=model.lq_gains(20, 20, 1), dt=h, control_period=h)
 * Build: make (double) or make FLOAT=1 (float, -DMODEL_SINGLE_PRECISION). */
#include <stdio.h>

#include "controller.h"
#include "model.h"

#ifndef T_FINAL
#define T_FINAL {T_FINAL!r} /* [s] */
#endif

/* x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4): one RK4 step of the plant at the held torque u. */
static void rk4_step({real} *x, const {real} *u, const {real} *p, {real} h) {{
    {real} k1[{upper}_NX], k2[{upper}_NX], k3[{upper}_NX], k4[{upper}_NX], xs[{upper}_NX];
    int i;
    {prefix}_xdot(x, u, p, k1);
    for (i = 0; i < {upper}_NX; ++i) xs[i] = x[i] + ({real})0.5 * h * k1[i];
    {prefix}_xdot(xs, u, p, k2);
    for (i = 0; i < {upper}_NX; ++i) xs[i] = x[i] + ({real})0.5 * h * k2[i];
    {prefix}_xdot(xs, u, p, k3);
    for (i = 0; i < {upper}_NX; ++i) xs[i] = x[i] + h * k3[i];
    {prefix}_xdot(xs, u, p, k4);
    for (i = 0; i < {upper}_NX; ++i) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}}

int main(void) {{
    const {prefix}_controller_params *params = &{prefix}_controller_defaults;
    const {real} h = params->sample_period;
    const long samples = (long)(T_FINAL / (double)h + 0.5);
    {prefix}_controller_state controller;
    {real} x[{upper}_NX] = {{0}};
    {real} tau[{upper}_NU];
    long k;
    int status = {prefix}_controller_init(&controller, params);
    if (status != {upper}_CONTROLLER_OK) {{
        fprintf(stderr, "{prefix}_controller_init: error %d\\n", status);
        return 1;
    }}
    for (k = 0; k < samples; ++k) {{
        /* the measurement of sample k, its torque, then the plant over the sample period */
        {prefix}_controller_step(&controller, x, ({real})k * h, tau);
        rk4_step(x, tau, params->p_ctrl, h);
    }}
{shown}
    return 0;
}}
"""


_MAKEFILE = """# Written by `pendulum export-c`: make builds closed_loop (double), make FLOAT=1
# closed_loop_float (float: -DMODEL_SINGLE_PRECISION, no double arithmetic in model.c and
# controller.c). make run runs it.
CC ?= cc
CFLAGS = -std=c99 -Wall -Wextra -Werror -pedantic -O2
LDLIBS = -lm
SOURCES = main.c model.c controller.c
HEADERS = model.h controller.h

ifeq ($(FLOAT),1)
PRECISION = -DMODEL_SINGLE_PRECISION
PROGRAM = closed_loop_float
else
PRECISION =
PROGRAM = closed_loop
endif

all: $(PROGRAM)

$(PROGRAM): $(SOURCES) $(HEADERS)
\t$(CC) $(CFLAGS) $(PRECISION) -o $@ $(SOURCES) $(LDLIBS)

run: $(PROGRAM)
\t./$(PROGRAM)

clean:
\trm -f closed_loop closed_loop_float

.PHONY: all run clean
"""


def export_c(model: str, folder: str | Path, *, force: bool = False) -> list[Path]:
    """Write ``model``'s C deliverable into ``folder``: the generated model and controller
    sources, ``equations.md``, an example ``main.c`` and a ``Makefile`` (see the module).

    The files are staged in a hidden folder inside ``folder`` and renamed in together
    (:func:`pendulum.core._outputs.replaced_set`): an error or an interrupt leaves ``folder`` as it was.

    Parameters
    ----------
    model : str
        A generated model with a controller design (``pendulum.mechanisms()``).
    folder : str or Path
        The output folder: missing or empty, or with ``force`` any folder (its files of the
        export's names are replaced, the others kept).
    force : bool
        Write into a folder that is not empty.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ValueError
        An unknown model, a model without a controller design, or a folder that is a file, not
        writable, or not empty (without ``force``).
    """
    source = generated_folder(model)
    if not (source / "controller.c").is_file():
        raise ValueError(
            f"model {model!r} has no controller design (the computed-torque tracking law): "
            f"export-c needs one; models with one: {[m for m in mechanisms() if has_controller(m)]}"
        )
    target = check_folder("the export folder", folder)
    if target.exists() and any(target.iterdir()) and not force:
        raise ValueError(f"the export folder {str(target)!r} is not empty: give --force to write into it")
    texts = {name: (source / name).read_text(encoding="utf-8") for name in GENERATED_FILES}
    texts["main.c"] = _main_source(model)
    texts["Makefile"] = _MAKEFILE
    with replaced_set(target, texts) as staging:
        for name, text in texts.items():
            write_text(staging / name, text)
    return [target / name for name in texts]
