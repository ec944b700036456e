"""The generated Python modules (``metadata``, ``casadi_model``) of every model.

``pendulum._generated.metadata`` is the paper's pendulum (``generated/pendulum``);
``pendulum._generated.<model>.metadata`` is any model's, the pendulum included. In a source
checkout they are read from ``generated/`` itself, so ``make derive`` takes effect without a
reinstall; an installed wheel carries copies here (see setup.py).
"""

from pathlib import Path

_generated = Path(__file__).resolve().parents[2] / "generated"
if (_generated / "pendulum" / "metadata.py").is_file():
    __path__ = [str(_generated / "pendulum"), str(_generated)]


def models() -> list[str]:
    """The models with generated modules here, by name."""
    return sorted({p.parent.name for entry in __path__ for p in Path(entry).glob("*/metadata.py")})
