"""The compiled extension, and the generated Python modules copied into the wheel.

Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

GENERATED = Path(__file__).resolve().parent / "generated" / "pendulum"
GENERATED_MODULES = ("metadata.py", "casadi_model.py")


class BuildPyWithGenerated(build_py):
    """Ship generated/pendulum/*.py as pendulum._generated, without a second copy in the tree."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / "pendulum" / "_generated"
        target.mkdir(parents=True, exist_ok=True)
        for name in GENERATED_MODULES:
            shutil.copy2(GENERATED / name, target / name)


setup(
    cffi_modules=["pendulum/_build_native.py:ffibuilder"],
    cmdclass={"build_py": BuildPyWithGenerated},
)
