"""tests/asan_ctrl_c.sh covers every model's extension (issue 14, item 10).

The script itself is a manual check (about 4 minutes: three ASan builds, then the engine's tests):
too slow for the suite even when marked slow. What can drift without it running is checked here:
its list of models, builders and extensions against the generated models, pendulum/_build_native.py
and the installed extensions.
"""

from __future__ import annotations

import importlib
import runpy
import subprocess
from pathlib import Path

from pendulum import _generated
from pendulum.core.backends import metadata

SCRIPT = Path(__file__).resolve().parent / "asan_ctrl_c.sh"


def test_the_asan_check_builds_every_models_extension() -> None:
    """Before, it built pendulum._native alone: arm2 and arm3 ran their batches unchecked."""
    from pendulum import _build_native

    # the builders exist where setup.py's cffi_modules (and the script) run the file: as __cffi__
    builders = runpy.run_path(_build_native.__file__, run_name="__cffi__")
    listed = subprocess.run(["sh", str(SCRIPT), "--list"], capture_output=True, text=True, timeout=120)
    assert listed.returncode == 0, listed.stderr
    rows = [line.split() for line in listed.stdout.splitlines()]
    # the installed models: pendulum.mechanisms() also names the user models another test of this
    # process loaded (test_user_model.py, on the same pytest-xdist worker)
    assert [row[0] for row in rows] == _generated.installed() == builders["MODELS"]
    for model, builder, module in rows:
        assert builder in builders, builder
        lib = importlib.import_module(module).lib  # the extension of that name is this model's
        meta = metadata(model)
        assert getattr(lib, f"{meta.C_PREFIX.upper()}_MODEL_ID") == meta.MODEL_ID
