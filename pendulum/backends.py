"""The two backends over the generated functions: compiled C (default) and CasADi.

Both take and return numpy arrays with the shapes in ``metadata.SIGNATURES``, vectorised over
leading dimensions, so every generated function has one signature whichever backend runs it.
Inputs must already be validated (see ``pendulum.model``).
"""

from __future__ import annotations

from functools import cache
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from pendulum._generated.metadata import C_PREFIX, MODEL_ID, SIGNATURES

Array = NDArray[np.float64]


class Backend(Protocol):
    name: str

    def call(self, function: str, inputs: list[Array], count: int) -> list[Array]:
        """Evaluate ``function`` at ``count`` points; inputs and outputs are (count, size)."""
        ...


class CBackend:
    """The generated C, compiled into ``pendulum._native`` when the package was installed."""

    name = "c"

    def __init__(self) -> None:
        self._ffi, self._lib = native()

    def call(self, function: str, inputs: list[Array], count: int) -> list[Array]:
        ffi = self._ffi
        sig = SIGNATURES[function]
        fn = getattr(self._lib, f"{C_PREFIX}_{function}")
        outputs = [np.empty((count, r * c)) for _, (r, c) in sig["outputs"]]
        arrays = [*inputs, *outputs]
        pointers = [ffi.cast("double *", ffi.from_buffer(a, require_writable=False)) for a in arrays]
        sizes = [a.shape[1] for a in arrays]
        for i in range(count):
            fn(*[p + i * s for p, s in zip(pointers, sizes)])
        return outputs


class CasadiBackend:
    """The generated CasADi functions, evaluated with ``Function.map`` over the points."""

    name = "casadi"

    def __init__(self) -> None:
        from pendulum._generated.casadi_model import FUNCTIONS

        self._functions = FUNCTIONS

    def call(self, function: str, inputs: list[Array], count: int) -> list[Array]:
        sig = SIGNATURES[function]
        mapped = self._functions[function].map(count)
        results = mapped(*[a.T for a in inputs])
        results = results if isinstance(results, tuple) else (results,)
        outputs = []
        for value, (_, (rows, cols)) in zip(results, sig["outputs"]):
            # map places the points side by side: (rows, count * cols)
            array = np.asarray(value, dtype=np.float64).reshape(rows, count, cols).transpose(1, 0, 2)
            outputs.append(np.ascontiguousarray(array.reshape(count, rows * cols)))
        return outputs


@cache
def native() -> tuple[Any, Any]:
    """The compiled extension's (ffi, lib), checked to come from the same derive as the metadata."""
    from pendulum._native import ffi, lib

    compiled = getattr(lib, f"{C_PREFIX.upper()}_MODEL_ID")
    if compiled != MODEL_ID:
        raise ImportError(
            f"the compiled extension (model {compiled}) is older or newer than generated/ (model "
            f"{MODEL_ID}): rebuild it with `make` in the checkout, or `pip install .`"
        )
    return ffi, lib


@cache
def get_backend(name: str) -> Backend:
    """The backend called ``name``: "c" or "casadi"."""
    if name == "c":
        return CBackend()
    if name == "casadi":
        return CasadiBackend()
    raise ValueError(f"backend must be 'c' or 'casadi', got {name!r}")


def evaluate(backend: Backend, function: str, *inputs: Any) -> list[Array]:
    """Broadcast the inputs, each (..., size), over leading dimensions; shape the outputs back."""
    sig = SIGNATURES[function]
    arrays, leading = [], []
    for value, (name, (rows, cols)) in zip(inputs, sig["inputs"]):
        size = rows * cols
        array = np.asarray(value, dtype=np.float64)
        if array.ndim == 0 or array.shape[-1] != size:
            raise ValueError(f"{name} must have last dimension {size}, got shape {array.shape}")
        arrays.append(array)
        leading.append(array.shape[:-1])
    shape = np.broadcast_shapes(*leading)
    count = int(np.prod(shape, dtype=np.int64))
    flat = [
        np.ascontiguousarray(np.broadcast_to(a, (*shape, a.shape[-1])).reshape(count, a.shape[-1]))
        for a in arrays
    ]
    outputs = (
        backend.call(function, flat, count)
        if count
        else [np.empty((0, r * c)) for _, (r, c) in sig["outputs"]]
    )
    shaped = []
    for out, (_, (rows, cols)) in zip(outputs, sig["outputs"]):
        tail = (rows,) if cols == 1 else (rows, cols)
        shaped.append(out.reshape(*shape, *tail))
    return shaped
