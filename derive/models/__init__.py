"""The models: each module here defines ``MODELS``, a tuple of :class:`derive.model.LagrangianModel`.

A new mechanism is a new module in this folder; ``python -m derive`` finds it by itself.
"""

from __future__ import annotations

import importlib
import pkgutil

from derive.model import LagrangianModel


def registry() -> dict[str, tuple[str, LagrangianModel]]:
    """Every model by name, with the module that defines it, in module then definition order."""
    found: dict[str, tuple[str, LagrangianModel]] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        for model in getattr(module, "MODELS", ()):
            if model.name in found:
                raise ValueError(f"model {model.name!r} is defined in {found[model.name][0]} and {info.name}")
            found[model.name] = (info.name, model)
    return found
