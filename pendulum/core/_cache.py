"""The folder where the package keeps what it compiles at run time, between processes."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """PENDULUM_CACHE_DIR, else the user's cache folder (XDG_CACHE_HOME or ~/.cache) /pendulum.

    The tuner keeps its compiled rollouts there (in /tuning below the default folder, or in
    PENDULUM_CACHE_DIR itself), :func:`pendulum.load_mechanism` its compiled models in /models.
    """
    if os.environ.get("PENDULUM_CACHE_DIR"):
        return Path(os.environ["PENDULUM_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pendulum"
