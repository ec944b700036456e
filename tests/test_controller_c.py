"""generated/<model>/controller.{h,c}: the sampled-data controller as C, held against the runtime.

A C harness (strict C99, linked with the model's controller.c and model.c) reads a configuration
and the measured states of a Python sampled-data run (``Mechanism.simulate(...,
control_period=h)``), calls ``<prefix>_controller_step`` at each sample and prints the torques;
the test compares them with the run's torques over 10 s: to 1e-12 in double (the same
operations on the same constants: only the vectorised sin of the engine may differ by an ulp)
and to 1e-5 of each joint's largest torque in float. The run has a controller model that differs
from the plant, a reference that is not the default one, and a torque limit that clips some
samples, so each part of the step is exercised.

Measured (gcc, x86-64, -O2): in double the torques differ by at most 3e-17 N m (an ulp); in
float by 1.9e-7 (pendulum) and 6.3e-7 (arm2) of each joint's largest torque, about 5 float
epsilons, so 1e-5 holds with a margin of 15.

With ``arm-none-eabi-gcc`` installed (Debian ``gcc-arm-none-eabi``), the float controller is
built for a Cortex-M4F and checked free of double-precision code; its size is recorded.
"""

from __future__ import annotations

import concurrent.futures
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from derive.emit_controller import NEEDED, has_controller
from derive.models import registry
from pendulum import mechanism
from pendulum.core.reference import PAPER_REFERENCE
from pendulum.paper.control import DEFAULT_WEIGHTS

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
STRICT_C = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
PRECISIONS = {"double": [], "float": ["-DMODEL_SINGLE_PRECISION", "-Wdouble-promotion"]}
DOUBLE_TOLERANCE = 1e-12  # absolute [N m], torques of at most ~1 N m
FLOAT_TOLERANCE = 1e-5  # relative to each joint's largest torque over the run
CONTROLLER_MODELS = sorted(m for m in registry() if (GENERATED / m / "controller.c").is_file())
# init's result codes, in the order of controller.h
OK, BAD_SAMPLE_PERIOD, BAD_PARAMETER, BAD_GAIN, BAD_REFERENCE, BAD_TAU_MAX = range(6)

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

HARNESS = """#include <stdio.h>
#include <string.h>

#include "controller.h"

typedef PREFIX_real real;

static int read_values(real *v, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        double d;
        if (scanf("%lf", &d) != 1) return 0;
        v[i] = (real)d;
    }
    return 1;
}

static void show(const char *name, const real *v, int n) {
    int i;
    for (i = 0; i < n; ++i) printf("%s %.17g\\n", name, (double)v[i]);
}

int main(int argc, char **argv) {
    PREFIX_controller_params params;
    PREFIX_controller_state state;
    real x[UPPER_NX], tau[UPPER_NU], t;
    long n, k;
    int status;
    if (argc > 1 && strcmp(argv[1], "defaults") == 0) {
        const PREFIX_controller_params *d = &PREFIX_controller_defaults;
        show("sample_period", &d->sample_period, 1);
        show("p_ctrl", d->p_ctrl, UPPER_NP);
        show("K", d->K, UPPER_CONTROLLER_NK);
        show("ref", d->ref, UPPER_CONTROLLER_NREF);
        show("tau_max", d->tau_max, UPPER_NU);
        return 0;
    }
    if (!read_values(&params.sample_period, 1) || !read_values(params.p_ctrl, UPPER_NP) ||
        !read_values(params.K, UPPER_CONTROLLER_NK) || !read_values(params.ref, UPPER_CONTROLLER_NREF) ||
        !read_values(params.tau_max, UPPER_NU))
        return 3;
    status = PREFIX_controller_init(&state, &params);
    printf("init %d\\n", status);
    if (status != UPPER_CONTROLLER_OK) return 0;
    if (scanf("%ld", &n) != 1) return 3;
    for (k = 0; k < n; ++k) {
        int i, clipped;
        if (!read_values(&t, 1) || !read_values(x, UPPER_NX)) return 3;
        clipped = PREFIX_controller_step(&state, x, t, tau);
        printf("%d", clipped);
        for (i = 0; i < UPPER_NU; ++i) printf(" %.17g", (double)tau[i]);
        printf("\\n");
    }
    printf("samples %lu\\n", state.samples);
    return 0;
}
"""


def _run(command: list[str], stdin: str | None = None) -> str:
    result = subprocess.run(command, input=stdin, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and not result.stderr, f"{' '.join(command)}\n{result.stderr}"
    return result.stdout


HARNESS_MODELS = ("pendulum", "arm2")


def _build(model: str, precision: str, folder: Path) -> Path:
    # one source per build: the builds run in parallel, and a shared file could be read half written
    source = folder / f"{model}_{precision}_harness.c"
    source.write_text(HARNESS.replace("PREFIX", model).replace("UPPER", model.upper()))
    exe = folder / f"{model}_{precision}"
    generated = GENERATED / model
    sources = [source, generated / "controller.c", generated / "model.c"]
    flags = [*STRICT_C, *PRECISIONS[precision], f"-I{generated}"]
    _run(["cc", *flags, *map(str, sources), "-lm", "-o", str(exe)])
    return exe


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory):
    """harness(model, precision) -> the path of the harness, every one built once, in parallel."""
    if shutil.which("cc") is None:
        pytest.skip("needs a C compiler")
    folder = tmp_path_factory.mktemp("controller_c")
    combinations = [(model, precision) for model in HARNESS_MODELS for precision in PRECISIONS]
    with concurrent.futures.ThreadPoolExecutor() as pool:
        built = dict(zip(combinations, pool.map(lambda mp: _build(*mp, folder), combinations)))
    return lambda model, precision: built[model, precision]


def _numbers(values: object) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _configuration(h: float, p_ctrl: object, K: object, ref: object, tau_max: object) -> str:
    return "\n".join(_numbers(v) for v in (h, p_ctrl, K, ref, tau_max)) + "\n"


def test_a_model_without_the_computed_torque_design_gets_no_controller():
    lowered = [SimpleNamespace(function=SimpleNamespace(name=name)) for name in NEEDED]
    assert has_controller(lowered)  # type: ignore[arg-type]
    assert not has_controller([f for f in lowered if f.function.name != "tracking_control"])  # type: ignore[arg-type]


def test_every_model_with_the_design_has_a_controller():
    # a model has a controller exactly when it has the computed-torque design (every joint driven);
    # the acrobot and the pendubot have none
    designed = sorted(name for name, (_, model) in registry().items() if model.fully_actuated)
    assert designed == CONTROLLER_MODELS
    assert {"acrobot", "pendubot"} <= set(registry()) - set(CONTROLLER_MODELS)
    for model in CONTROLLER_MODELS:
        assert (GENERATED / model / "controller.h").is_file()


@needs_cc
@pytest.mark.parametrize("model", CONTROLLER_MODELS)
def test_controller_builds_strict_in_both_precisions_and_as_cpp(tmp_path, model):
    generated = GENERATED / model
    for precision, flags in PRECISIONS.items():
        obj = tmp_path / f"{precision}.o"
        _run(
            ["cc", *STRICT_C, *flags, f"-I{generated}", "-c", str(generated / "controller.c"), "-o", str(obj)]
        )
    if shutil.which("g++") is not None:  # the header is usable from C++
        cpp = ["g++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fsyntax-only", "-x", "c++"]
        _run([*cpp, f"-I{generated}", str(generated / "controller.h")])


@needs_cc
@pytest.mark.parametrize("model", HARNESS_MODELS)
def test_defaults_are_the_runtime_defaults(harness, model):
    """The const defaults: the model's parameters, section IV's first set, the paper's reference."""
    printed: dict[str, list[float]] = {}
    for line in _run([str(harness(model, "double")), "defaults"]).splitlines():
        name, value = line.split()
        printed.setdefault(name, []).append(float(value))
    mech = mechanism(model)
    assert printed["sample_period"] == [1e-3]
    assert printed["p_ctrl"] == [mech.defaults[name] for name in mech.parameter_names]
    # the emitter evaluates eq. (16) exactly and rounds once; the C of lq_gains rounds each step
    np.testing.assert_allclose(printed["K"], mech.lq_gains(*DEFAULT_WEIGHTS).ravel(), rtol=1e-15, atol=0)
    assert printed["ref"] == list(np.tile(PAPER_REFERENCE.as_array(), mech.dof))
    assert printed["tau_max"] == [np.inf] * len(mech.input_names)


def _run_both(harness, model: str, precision: str):
    """The Python sampled-data run and the C steps on its measured states: (python tau, C tau,
    clipped counts)."""
    mech = mechanism(model)
    n = mech.dof
    rng = np.random.default_rng(20261216)
    h, dt = 0.01, 1e-3
    hold = round(h / dt)
    # a controller model 10 % off the plant, and a reference with phase and offset
    p_ctrl = {name: value * rng.uniform(0.9, 1.1) for name, value in mech.defaults.items()}
    ref = np.array([[0.3, 2.0 + i, 0.4 * i, -0.1 * i] for i in range(n)])
    K = mech.lq_gains(20.0, 10.0, 1.0)
    x0 = np.concatenate([rng.uniform(-0.3, 0.3, n), np.zeros(n)])
    free = mech.simulate(
        x0, K=K, controller=p_ctrl, reference=ref, t_final=10.0, dt=dt, control_period=h, record_every=hold
    )
    tau_max = 0.6 * np.abs(free.tau).max(axis=0)  # clips the largest torques of each joint
    run = mech.simulate(
        x0,
        K=K,
        controller=p_ctrl,
        reference=ref,
        t_final=10.0,
        dt=dt,
        control_period=h,
        record_every=hold,
        tau_max=tau_max,
    )
    assert run.t.size == 1001 and np.array_equal(run.t, np.arange(1001) * hold * dt)
    rows = np.column_stack([run.t, run.q, run.qd])
    text = _configuration(h, [p_ctrl[name] for name in mech.parameter_names], K, ref, tau_max)
    text += f"{len(rows)}\n" + "\n".join(_numbers(row) for row in rows) + "\n"
    lines = _run([str(harness(model, precision))], text).splitlines()
    assert lines[0] == "init 0" and lines[-1] == f"samples {len(rows)}"
    steps = np.array([[float(v) for v in line.split()] for line in lines[1:-1]])
    return run.tau, steps[:, 1:], steps[:, 0]


@needs_cc
@pytest.mark.parametrize("model", HARNESS_MODELS)
def test_double_step_equals_the_sampled_data_simulation(harness, model):
    python_tau, c_tau, clipped = _run_both(harness, model, "double")
    assert 0 < np.count_nonzero(clipped) < len(clipped)  # the limit acted on some samples only
    np.testing.assert_allclose(c_tau, python_tau, rtol=0, atol=DOUBLE_TOLERANCE)


@needs_cc
@pytest.mark.parametrize("model", HARNESS_MODELS)
def test_float_step_follows_the_sampled_data_simulation(harness, model):
    python_tau, c_tau, _ = _run_both(harness, model, "float")
    error = np.abs(c_tau - python_tau).max(axis=0) / np.abs(python_tau).max(axis=0)
    assert np.all(error <= FLOAT_TOLERANCE), error
    assert error.max() > 1e-9  # it did compute in float


@needs_cc
@pytest.mark.parametrize(
    ("field", "value", "code"),
    [
        ("h", 0.0, BAD_SAMPLE_PERIOD),
        ("h", np.inf, BAD_SAMPLE_PERIOD),
        ("p0", -0.1, BAD_PARAMETER),
        ("p0", np.nan, BAD_PARAMETER),
        ("b", 0.0, OK),  # viscous friction: nonnegative, 0 allowed
        ("b", -1e-3, BAD_PARAMETER),
        ("K", 0.0, BAD_GAIN),
        ("ref", np.nan, BAD_REFERENCE),
        ("tau_max", 0.0, BAD_TAU_MAX),
        ("tau_max", np.nan, BAD_TAU_MAX),
        ("tau_max", np.inf, OK),
    ],
)
def test_init_refuses_a_configuration_that_breaks_a_rule(harness, field, value, code):
    mech = mechanism("arm2")
    p_ctrl = [mech.defaults[name] for name in mech.parameter_names]
    config = {
        "h": 1e-3,
        "p": p_ctrl,
        "K": mech.lq_gains(*DEFAULT_WEIGHTS).ravel(),
        "ref": np.tile(PAPER_REFERENCE.as_array(), 2),
        "tau_max": [1.0, 1.0],
    }
    if field == "h":
        config["h"] = value
    elif field == "p0":
        config["p"][0] = value
    elif field == "b":
        config["p"][mech.parameter_names.index("b2")] = value
    else:
        config[field] = np.array(config[field], dtype=float)
        config[field][-1] = value
    text = _configuration(config["h"], config["p"], config["K"], config["ref"], config["tau_max"]) + "0\n"
    assert _run([str(harness("arm2", "double"))], text).splitlines()[0] == f"init {code}"


# ---------------------------------------------------------------- Cortex-M4F

ARM = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
# the run-time helpers of double arithmetic (ARM RTABI): __aeabi_dadd ..., and conversions to double
DOUBLE_HELPER = re.compile(r"__aeabi_(d\w+|\w+2d)\b")


def cortex_m4f_build(model: str, folder: Path) -> dict[str, int]:
    """Build ``model``'s float controller for a Cortex-M4F (``-ffreestanding -c``) and link it
    with the model functions it calls and newlib's libm (sections not reached from the
    controller's functions dropped). Returns the sizes in bytes: ``controller`` (controller.c
    and the model.c functions it calls, text and read-only data) and ``linked`` (with sinf and
    cosf from libm). Fails if any part has a double-precision helper or instruction."""
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-DMODEL_SINGLE_PRECISION", *ARM]
    flags += ["-O2", "-ffreestanding", "-ffunction-sections", "-fdata-sections"]
    generated = GENERATED / model
    objects = []
    for name in ("controller", "model"):
        obj = folder / f"{model}_{name}.o"
        _run(
            [
                "arm-none-eabi-gcc",
                *flags,
                f"-I{generated}",
                "-c",
                str(generated / f"{name}.c"),
                "-o",
                str(obj),
            ]
        )
        objects.append(obj)
    elf = folder / f"{model}_controller.elf"
    keep = [f"-Wl,-u,{model}_controller_init", f"-Wl,-u,{model}_controller_defaults"]
    _run(
        [
            "arm-none-eabi-gcc",
            *ARM,
            "-nostartfiles",
            "-Wl,--gc-sections",
            f"-Wl,-e,{model}_controller_step",
            *keep,
            *map(str, objects),
            "-lm",
            "-o",
            str(elf),
        ]
    )
    for binary in (*objects, elf):
        symbols = _run(["arm-none-eabi-nm", str(binary)])
        assert not DOUBLE_HELPER.search(symbols), f"{binary.name} calls double helpers"
        disassembly = _run(["arm-none-eabi-objdump", "-d", str(binary)])
        assert ".f64" not in disassembly, f"{binary.name} has double-precision instructions"
    undefined = _run(["arm-none-eabi-nm", "-u", str(objects[1])]).split()[1::2]
    assert all(name.endswith("f") for name in undefined), undefined  # sinf, cosf, ...: never sin
    # the controller's share of model.c: the functions it calls, by their symbol sizes
    called = set(_run(["arm-none-eabi-nm", "-u", str(objects[0])]).split()[1::2])
    own = 0
    for binary in objects:
        for line in _run(["arm-none-eabi-nm", "-S", "--defined-only", str(binary)]).splitlines():
            parts = line.split()
            if len(parts) == 4 and (binary == objects[0] or parts[3] in called):
                own += int(parts[1], 16)
    (sizes,) = _run(["arm-none-eabi-size", str(elf)]).splitlines()[1:]
    text, data, bss = (int(v) for v in sizes.split()[:3])
    return {"controller": own, "linked": text + data + bss}


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="needs arm-none-eabi-gcc")
@pytest.mark.parametrize("model", ["pendulum", "arm2"])
def test_cortex_m4f_float_build_has_no_double_code(tmp_path, model, record_property):
    sizes = cortex_m4f_build(model, tmp_path)
    record_property("cortex_m4f_bytes", sizes)  # reported in the README's "Embedded C"
    assert 0 < sizes["controller"] < sizes["linked"]
