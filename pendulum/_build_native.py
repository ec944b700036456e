"""cffi (API mode) build of ``pendulum._native``: the generated model.c and the RK4 driver.

Run by ``pip install`` through ``cffi_modules`` in setup.py; never imported at run time. Both C
files are included into one translation unit so the compiler can inline the generated model
into the integrator loop.
"""

from __future__ import annotations

import re
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated" / "pendulum"
CSRC = ROOT / "pendulum" / "_csrc"


def _declarations(header: Path) -> str:
    """The header without preprocessor lines, which cffi's cdef does not take."""
    text = header.read_text(encoding="utf-8")
    return "\n".join(line for line in text.splitlines() if not re.match(r"\s*#", line))


ffibuilder = FFI()
ffibuilder.cdef(_declarations(GENERATED / "model.h") + "\n" + _declarations(CSRC / "simulate.h"))
ffibuilder.set_source(
    "pendulum._native",
    '#include "model.c"\n#include "simulate.c"\n',
    include_dirs=[str(GENERATED), str(CSRC)],
    # -fno-semantic-interposition: let the compiler inline the generated model into the RK4 loop
    # (in a shared object, exported functions are otherwise assumed replaceable at load time).
    extra_compile_args=["-O3", "-std=c99", "-fno-semantic-interposition"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
