"""A user's own model at run time: a folder that ``pendulum derive`` wrote, as a :class:`Mechanism`.

:func:`load_mechanism` checks the folder's generated files, registers them as
``pendulum._generated.<model>`` (see :mod:`pendulum._generated`) and returns the same
:class:`Mechanism` an installed model gives, so every front end (simulate, batches, tuning,
margins, Monte Carlo, Dask) runs it unchanged. The C backend and the RK4 driver need the model's
extension: it is compiled from the folder's ``model.c`` and the package's driver
(``pendulum/_csrc``) by the same builder as the installed models' (``pendulum/_build_native.py``),
once, into the cache folder (``PENDULUM_CACHE_DIR``, else ``~/.cache/pendulum``, /models), named
by a hash of everything the build reads; later loads, in any process, reuse it.

Nothing here imports SymPy or ``derive``: the folder is plain generated C and Python.
"""

from __future__ import annotations

import os

from pendulum.core._user_folders import REQUIRED_FILES, CompilerNotFound, register_folder
from pendulum.core.mechanism import Mechanism

__all__ = ["REQUIRED_FILES", "CompilerNotFound", "load_mechanism", "register_folder"]


def load_mechanism(path: str | os.PathLike[str], name: str | None = None, backend: str = "c") -> Mechanism:
    """The model a user derived (``pendulum derive MODEL_FILE --out DIR``) as a :class:`Mechanism`.

    The C backend, and the RK4 driver of every simulation, compile the folder's C once into the
    cache (a line on stderr says so; a few seconds to a minute); with ``backend="casadi"`` the
    point functions need no compiler. A model loads once per process: loading the same folder
    again is free, a model of the same name from other files is refused (restart Python to load
    it), as is the name of a model installed with the package.

    Parameters
    ----------
    path : str or os.PathLike
        The model's folder ``DIR/<model>``, or ``DIR`` itself when it holds one model (with
        several, ``name`` chooses).
    name : str, optional
        The model's name; default the one model in ``path``.
    backend : {"c", "casadi"}, optional
        As for :func:`pendulum.mechanism`.

    Returns
    -------
    Mechanism
        With the whole API of an installed one: point functions, ``simulate``, ``simulate_batch``
        (also on a Dask client), and every study that takes a model's name
        (``pendulum.tune_weights(..., model=mech.name)``, ``stability_margins``, ``monte_carlo``).

    Raises
    ------
    ValueError
        The folder is missing, holds no (or several) models, lacks generated files, or mixes files
        of different derives (metadata.py, model.h and model.c disagree); the model has the name of
        an installed one, or of one loaded from other files.
    CompilerNotFound
        No C compiler for the C backend (the message names ``CC``).
    """
    return Mechanism(register_folder(path, name), backend)
