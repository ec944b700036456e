"""The python-control systems under their public name: ``import pendulum.control_export`` (or
``from pendulum.control_export import ...``) is :mod:`pendulum.core.control_export` itself, the
same module object (``import pendulum`` does not import it: it is loaded on first use)."""

import sys

from pendulum.core import control_export as _control_export

sys.modules[__name__] = _control_export
