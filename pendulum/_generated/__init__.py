"""The generated Python modules (``metadata``, ``casadi_model``) of ``generated/pendulum``.

In a source checkout they are read from ``generated/pendulum`` itself, so ``make derive`` takes
effect without a reinstall; an installed wheel carries copies here (see setup.py).
"""

from pathlib import Path

_checkout = Path(__file__).resolve().parents[2] / "generated" / "pendulum"
if (_checkout / "metadata.py").is_file():
    __path__ = [str(_checkout)]
