"""cffi (API mode) builds of ``pendulum._native`` (the paper's pendulum) and ``pendulum._native_<model>``
(every other generated model): the generated model.c and the RK4 driver, sized for that model.

Run by ``pip install`` through ``cffi_modules`` in setup.py; never imported at run time. Both C
files are included into one translation unit so the compiler can inline the generated model
into the integrator loop.

Where the toolchain has glibc's vector math (libmvec), the driver's lanes of trajectories run in
vector registers with SIMD sin/cos. The default build uses the baseline instruction set, so the
extension runs on any machine of its architecture; PENDULUM_NATIVE=1 builds for this machine's
(AVX2/AVX-512: about twice as fast, and the wheel then runs only on such CPUs).
PENDULUM_NO_VECTOR_MATH=1 builds the same code scalar.

On x86-64 the baseline build also carries a second copy of the model and the driver compiled for
AVX2 (4-lane vector sin/cos, about 2.5 times faster per trajectory than the 2-lane SSE2 ones), in
a translation unit of its own whose functions end in _avx2; sim_run_batch picks the copy for the
CPU it runs on (_csrc/isa_dispatch.h). PENDULUM_NO_DISPATCH=1 leaves the copy out.

:func:`builder` takes any folder of generated files: setup.py builds the models of generated/ (in
the source checkout and the sdist) with it at install (``cffi_modules``, which run this file as
``__cffi__``: only then are the module-level builders made), and :func:`pendulum.load_mechanism` a
user's derived folder at run time (importing this module probes nothing until :func:`build_options`
is called).
"""

from __future__ import annotations

import os
import platform
import re
import runpy
import shlex
import shutil
import subprocess
import sysconfig
import tempfile
from functools import cache
from pathlib import Path
from typing import NamedTuple

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"  # in a checkout; an installed package has none
#: The hand-written driver, package data of an installed package too (load_mechanism compiles it)
CSRC = Path(__file__).resolve().parent / "_csrc"
#: Every file of CSRC the extension is compiled from
DRIVER_SOURCES = (
    "simulate.c",
    "simulate.h",
    "simulate_block.h",
    "simulate_general.h",
    "simulate_lanes.h",
    "vector_math.h",
    "isa_dispatch.h",
)

# -fno-semantic-interposition: in a shared object, exported functions are otherwise assumed
# replaceable at load time, which stops the generated model from inlining into the loop.
BASE_FLAGS = ["-O3", "-std=c99", "-fno-semantic-interposition"]
VECTOR_FLAGS = ["-fopenmp-simd", "-fno-builtin-cos"]
NATIVE = bool(os.environ.get("PENDULUM_NATIVE"))
ISA_FLAGS = ["-march=native"] if NATIVE else []

_PROBE = r"""
#include <math.h>
#include <stdio.h>
#define PENDULUM_VECTOR_MATH
#include "vector_math.h"
int main(void) {
    double x[8], y[8];
    int i;
    for (i = 0; i < 8; ++i) x[i] = 0.25 * i;
    for (i = 0; i < 8; ++i) y[i] = sin(x[i]) + cos(x[i]);
    printf("%.17g\n", y[7]);
    return 0;
}
"""


def compiler() -> list[str]:
    """The C compiler command the build uses: $CC, else the one Python was built with."""
    return shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")


def missing_compiler() -> str | None:
    """``"CMD (from CC) was not found"`` when the compiler :func:`compiler` names is not there,
    else None: said before any build, so that a missing compiler is one line, not a failed command."""
    command = compiler()
    if command and shutil.which(command[0]):
        return None
    shown = " ".join(command) or "(empty)"
    source = "CC" if os.environ.get("CC") else "Python's build configuration (CC unset)"
    return f"{shown} (from {source}) was not found"


def _runs(source: str, flags: list[str], expected: float) -> bool:
    """Whether ``source`` builds with this compiler and ``flags``, and prints ``expected``."""
    with tempfile.TemporaryDirectory() as tmp:
        path, exe = Path(tmp) / "probe.c", Path(tmp) / "probe"
        path.write_text(source)
        command = [*compiler(), *BASE_FLAGS, *flags, f"-I{CSRC}", str(path), "-o", str(exe)]
        try:
            subprocess.run([*command, "-lmvec", "-lm"], check=True, capture_output=True, timeout=60)
            out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=10).stdout
        except (OSError, subprocess.SubprocessError):
            return False
    return abs(float(out) - expected) < 1e-14 * max(1.0, abs(expected))


def _vector_math_available() -> bool:
    """Whether this compiler builds and runs SIMD sin/cos from libmvec for this machine."""
    if os.environ.get("PENDULUM_NO_VECTOR_MATH"):
        return False
    return _runs(_PROBE, VECTOR_FLAGS + ISA_FLAGS, 0.8057398912244449)  # sin(1.75) + cos(1.75)


_DISPATCH_PROBE = r"""
#include <math.h>
#include <stdio.h>
#define PENDULUM_VECTOR_MATH
#include "vector_math.h"
#pragma GCC target("avx2")
#ifndef __AVX2__
#error "the target pragma did not take effect"
#endif
static double sum(const double *x) {
    double y[8], s = 0.0;
    int i;
    for (i = 0; i < 8; ++i) y[i] = sin(x[i]) + cos(x[i]);
    for (i = 0; i < 8; ++i) s += y[i];
    return s;
}
int main(void) {
    double x[8];
    int i;
    for (i = 0; i < 8; ++i) x[i] = 0.25 * i;
    __builtin_cpu_init();
    printf("%.17g\n", __builtin_cpu_supports("avx2") ? sum(x) : 9.506704462279991);
    return 0;
}
"""


def _dispatch_available(vector_math: bool) -> bool:
    """Whether the baseline build can carry an AVX2 copy: x86-64, a compiler that honours GCC's
    target pragma and has its CPU tests, and libmvec's AVX2 sin/cos (the probe prints the sum of
    sin x + cos x over x = 0, 0.25, ..., 1.75)."""
    if os.environ.get("PENDULUM_NO_DISPATCH") or NATIVE or not vector_math:
        return False
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    return _runs(_DISPATCH_PROBE, VECTOR_FLAGS, 9.506704462279991)


_ATAN_PROBE = r"""
#include <math.h>
#include <stdio.h>
#define PENDULUM_VECTOR_MATH
#define PENDULUM_VECTOR_ATAN
#include "vector_math.h"
TARGET
static double sum(const double *x) {
    double y[8], s = 0.0;
    int i;
    for (i = 0; i < 8; ++i) y[i] = atan(x[i]);
    for (i = 0; i < 8; ++i) s += y[i];
    return s;
}
int main(void) {
    double x[8];
    int i;
    for (i = 0; i < 8; ++i) x[i] = 0.25 * i;
    __builtin_cpu_init();
    printf("%.17g\n", CHECK sum(x));
    return 0;
}
"""


def _vector_atan_available(vector_math: bool, dispatch: bool) -> bool:
    """Whether libmvec has SIMD atan for the baseline and, with the AVX2 copy, for AVX2 (glibc
    >= 2.35); the probe prints the sum of atan x over x = 0, 0.25, ..., 1.75."""
    if not vector_math:
        return False
    expected = 5.06802486468545
    # the AVX2 variant runs only where the CPU has AVX2; elsewhere linking it is what matters
    avx2 = ('#pragma GCC target("avx2")', f'!__builtin_cpu_supports("avx2") ? {expected!r} :')
    variants = [("", "")] + ([avx2] if dispatch else [])
    return all(
        _runs(
            _ATAN_PROBE.replace("TARGET", target).replace("CHECK", check), VECTOR_FLAGS + ISA_FLAGS, expected
        )
        for target, check in variants
    )


def _function_names(declarations: str) -> list[str]:
    """The functions a header (as :func:`_declarations` gives it) declares."""
    return re.findall(r"^\s*(?:void|int|long|double)\s+(\w+)\s*\(", declarations, re.MULTILINE)


def _avx2_unit(model: str, names: list[str], work: Path) -> Path:
    """The translation unit of the AVX2 copy of ``model``, in ``work``: every external function renamed."""
    path = work / f"{model}_avx2.c"
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        f"/* Written by pendulum/_build_native.py: {model} and the RK4 driver for AVX2 (see",
        " * _csrc/isa_dispatch.h), every external function renamed *_avx2. */",
        '#pragma GCC target("avx2")',
        *(f"#define {name} {name}_avx2" for name in names),
        '#include "vector_math.h"',
        '#include "model.c"',
        '#include "simulate.c"',
    ]
    text = "\n".join(lines) + "\n"
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return path


def _declarations(header: Path) -> str:
    """The header as cffi's cdef takes it: no preprocessor lines, nor the C++-only lines between
    ``#ifdef __cplusplus`` and its ``#endif`` (the ``extern "C"`` guards)."""
    lines, cplusplus = [], False
    for line in header.read_text(encoding="utf-8").splitlines():
        if re.match(r"\s*#\s*ifdef\s+__cplusplus\b", line):
            cplusplus = True
        elif cplusplus and re.match(r"\s*#\s*endif\b", line):
            cplusplus = False
        elif not cplusplus and not re.match(r"\s*#", line):
            lines.append(line)
    return "\n".join(lines)


class BuildOptions(NamedTuple):  # not a dataclass: cffi_modules run this file outside sys.modules
    """How this machine's compiler builds the extension: probed once (see the module docstring)."""

    vector_math: bool
    vector_atan: bool  # libmvec's SIMD atan too (the rig's Coulomb friction)
    dispatch: bool
    native: bool
    # Trajectories per block: a few vector registers' worth (4 = two SSE2 registers in the baseline
    # build, 8 = one AVX-512 or two AVX2 registers natively); measured fastest per trajectory, and a
    # trajectory simulated alone pays for the padding of one block only.
    lanes: int

    def describe(self) -> str:
        return (
            f"vector math {'on (libmvec)' if self.vector_math else 'off (scalar build)'}"
            f"{' + atan' if self.vector_atan else ''}, "
            f"{'native' if self.native else 'baseline'} instruction set"
            f"{' + AVX2 copy' if self.dispatch else ''}, {self.lanes} lanes"
        )


@cache
def build_options() -> BuildOptions:
    """The probed options of this compiler and machine (a second or so, once per process)."""
    vector_math = _vector_math_available()
    dispatch = _dispatch_available(vector_math)
    return BuildOptions(
        vector_math=vector_math,
        vector_atan=_vector_atan_available(vector_math, dispatch),
        dispatch=dispatch,
        native=NATIVE,
        lanes=(8 if NATIVE else 4) if vector_math else 1,
    )


def _vector_macros(opts: BuildOptions) -> list[tuple[str, str]]:
    return ([("PENDULUM_VECTOR_MATH", "1")] if opts.vector_math else []) + (
        [("PENDULUM_VECTOR_ATAN", "1")] if opts.vector_atan else []
    )


def _prefix(folder: Path) -> str:
    """The model's C prefix, from its generated metadata."""
    return str(runpy.run_path(str(folder / "metadata.py"))["C_PREFIX"])


def _has_driver_functions(header: Path, prefix: str) -> bool:
    """Whether the model generated the computed-torque closed loop (an underactuated model, refused
    by computed torque, has only its dynamics: its driver has the open loop and state feedback)."""
    return f"{prefix}_closed_loop_prepared_lanes(" in header.read_text(encoding="utf-8")


def _has_energy_functions(header: Path, prefix: str) -> bool:
    """Whether the model generated what the driver's energy law calls: the collocated PFL torque,
    the total energy and the goal's energy (an acrobot or a pendubot)."""
    text = header.read_text(encoding="utf-8")
    return all(f"{prefix}_{name}(" in text for name in ("pfl_torque", "energy", "goal_energy"))


def builder(folder: Path, module: str, work: Path, options: BuildOptions | None = None) -> FFI:
    """The extension ``module`` of the generated files in ``folder`` (model.c, model.h,
    metadata.py): its functions and the RK4 driver compiled for it, sized by the model's
    generated enums (<PREFIX>_NQ, _NU, _NP in model.h), with its computed-torque loop where the
    model has one (SIM_COMPUTED_TORQUE). ``work`` holds the written sources (the
    AVX2 unit); ``options`` default to :func:`build_options`."""
    opts = build_options() if options is None else options
    prefix = _prefix(folder)
    upper = prefix.upper()
    ffi = FFI()
    computed_torque = _has_driver_functions(folder / "model.h", prefix)
    declarations = _declarations(folder / "model.h") + "\n" + _declarations(CSRC / "simulate.h")
    ffi.cdef(declarations)
    source = '#include "vector_math.h"\n#include "model.c"\n#include "simulate.c"\n'
    if opts.dispatch:  # the baseline sim_run_batch is renamed, and isa_dispatch.h defines the one called
        source = (
            '#include "vector_math.h"\n#include "model.c"\n'
            '#define sim_run_batch sim_run_batch_baseline\n#include "simulate.c"\n'
            '#undef sim_run_batch\n#include "isa_dispatch.h"\n'
        )
    avx2 = [str(_avx2_unit(prefix, _function_names(declarations), work))] if opts.dispatch else []
    ffi.set_source(
        module,
        source,
        sources=avx2,
        include_dirs=[str(folder), str(CSRC)],
        define_macros=_vector_macros(opts)
        + ([("PENDULUM_NATIVE_ISA", "1")] if opts.native else [])
        + [
            ("SIM_LANES", str(opts.lanes)),
            ("SIM_MODEL(name)", f"{prefix}_##name"),
            ("SIM_CONSTS(name)", f"{upper}_##name"),
            ("SIM_NQ", f"{upper}_NQ"),
            ("SIM_NU", f"{upper}_NU"),
            ("SIM_NP", f"{upper}_NP"),
        ]
        # the computed-torque loop where the model generated it (simulate.c); the open loop and
        # the state feedback of every model otherwise
        + ([("SIM_COMPUTED_TORQUE", "1")] if computed_torque else [])
        # the state feedback's energy law where the model generated its functions
        + ([("SIM_ENERGY_SWINGUP", "1")] if _has_energy_functions(folder / "model.h", prefix) else []),
        extra_compile_args=BASE_FLAGS + (VECTOR_FLAGS if opts.vector_math else []) + ISA_FLAGS,
        libraries=["mvec", "m"] if opts.vector_math else ["m"],
    )
    return ffi


if __name__ in ("__cffi__", "__main__"):  # run by setup.py's cffi_modules, or by hand
    if (_missing := missing_compiler()) is not None:
        raise SystemExit(
            f"lq-pendulum: no C compiler to build the extension: {_missing}; install one "
            "(Debian: apt-get install gcc) or set CC to one"
        )
    print(f"pendulum._native: {build_options().describe()}")
    #: Every generated model; setup.py's cffi_modules names their builders the same way.
    MODELS = sorted(path.parent.name for path in GENERATED.glob("*/metadata.py"))
    ISA_WORK = ROOT / "build" / "isa"
    ffibuilder = builder(GENERATED / "pendulum", "pendulum._native", ISA_WORK)  # the paper's API uses it
    for _model in MODELS:
        if _model != "pendulum":  # pendulum._native_<model>
            globals()[f"{_model}_ffibuilder"] = builder(
                GENERATED / _model, f"pendulum._native_{_model}", ISA_WORK
            )

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
