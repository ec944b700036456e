"""The figures and animations under their public name: ``import pendulum.figures`` (or
``from pendulum.figures import ...``) is :mod:`pendulum.paper.figures` itself, the same module
object, so that the drawing stays in the paper layer (``import pendulum`` does not import it:
``pendulum.figures`` is loaded on first use)."""

import sys

from pendulum.paper import figures as _figures

sys.modules[__name__] = _figures
