"""The generated Python modules (``metadata``, ``casadi_model``) of every model.

``pendulum._generated.metadata`` is the paper's pendulum (``generated/pendulum``);
``pendulum._generated.<model>.metadata`` is any model's, the pendulum included. In a source
checkout they are read from ``generated/`` itself, so ``make derive`` takes effect without a
reinstall; an installed wheel carries copies here (see setup.py).

A user's model, derived into a folder of its own, joins them at run time when
:func:`pendulum.load_mechanism` registers it (:func:`register`): then
``pendulum._generated.<model>`` is that folder, and everything that finds a model by name (the
backends, the C driver, tuning, Monte Carlo) finds it the same way as an installed one.
"""

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

_generated = Path(__file__).resolve().parents[2] / "generated"
if (_generated / "pendulum" / "metadata.py").is_file():
    __path__ = [str(_generated / "pendulum"), str(_generated)]


@dataclass(frozen=True)
class Loaded:
    """A model registered at run time: its folder of generated files, and how to get its compiled
    extension (``pendulum._native_<model>``: compiled into the cache on first use)."""

    folder: Path
    native: Callable[[], ModuleType]


_LOADED: dict[str, Loaded] = {}

#: The model the package is built around: ``pendulum._native`` is its extension (every other
#: model's is ``pendulum._native_<model>``), ``pendulum._generated.metadata`` is its metadata, and
#: the studies that take ``model=`` default to it. Named here once, so that the generic layers
#: (``pendulum.core``, ``pendulum.studies``) never spell it.
DEFAULT_MODEL = "pendulum"


def installed() -> list[str]:
    """The models whose generated modules came with the package, by name."""
    return sorted({p.parent.name for entry in __path__ for p in Path(entry).glob("*/metadata.py")})


def models() -> list[str]:
    """The models with generated modules here, installed or registered, by name."""
    return sorted({*installed(), *_LOADED})


def loaded(name: str) -> Loaded | None:
    """The registration of ``name`` when a user's folder provides it, else None."""
    return _LOADED.get(name)


def register(name: str, folder: Path, native: Callable[[], ModuleType]) -> None:
    """Make ``folder`` the package ``pendulum._generated.<name>`` (its metadata and casadi_model
    modules import from there) with ``native`` the way to its extension. The caller checks that
    ``name`` is new or the same folder (an imported module cannot be swapped for another)."""
    package = ModuleType(f"{__name__}.{name}")
    package.__path__ = [str(folder)]
    package.__package__ = package.__name__
    sys.modules[package.__name__] = package
    setattr(sys.modules[__name__], name, package)
    _LOADED[name] = Loaded(folder, native)
