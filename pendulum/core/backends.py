"""The two backends over the generated functions: compiled C (default) and CasADi.

Both take and return numpy arrays with the shapes in ``metadata.SIGNATURES``, vectorised over
leading dimensions, so every generated function has one signature whichever backend runs it.
Values must already be validated (see ``pendulum.model``); :func:`evaluate` checks shapes and
sizes the work before anything is allocated.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from pendulum import _generated

Array = NDArray[np.float64]
BACKENDS = ("c", "casadi")
#: The most one evaluate may allocate, outputs and broadcast copies of inputs together.
MAX_EVALUATE_BYTES = 2**30
_MAX_MAPS = 64  # CasADi maps kept, by function and number of points


@dataclass(frozen=True)
class FunctionInfo:
    """A generated function's arguments, read once from the metadata: the per-call path reads
    tuples, not the metadata's nested dicts."""

    name: str
    input_names: tuple[str, ...]
    input_sizes: tuple[int, ...]
    output_sizes: tuple[int, ...]
    output_tails: tuple[tuple[int, ...], ...]  # each output's trailing shape, (rows,) or (rows, cols)


class UnknownName(KeyError):
    """A name looked up among known ones (a model, a generated function) and not found.

    A KeyError, as for any lookup by name, whose message reads as written: ``str()`` of a plain
    KeyError shows the repr of its message, quotes and escapes included.

    Parameters
    ----------
    kind : str
        What was looked up, e.g. ``"model"`` or ``"function"``.
    name : object
        The name given.
    known : iterable of str
        The names that exist, listed in the message.
    """

    def __init__(self, kind: str, name: object, known: Iterable[str]) -> None:
        self.kind, self.name, self.known = kind, name, sorted(known)
        super().__init__(f"{kind} must be one of {self.known}, got {name!r}")

    def __str__(self) -> str:
        return str(self.args[0])


def check_model(model: object, kind: str = "model") -> str:
    """``model`` if it names a generated model (installed, or loaded by
    :func:`pendulum.load_mechanism`), else an :class:`UnknownName` listing them, the argument
    called ``kind`` in the message."""
    known = _generated.models()
    if not isinstance(model, str) or model not in known:
        raise UnknownName(kind, model, known)
    return model


@cache
def metadata(model: str) -> ModuleType:
    """The generated metadata of ``model``; an :class:`UnknownName` for a model that does not exist."""
    return importlib.import_module(f"pendulum._generated.{check_model(model)}.metadata")


@cache
def function_info(function: str, model: str) -> FunctionInfo:
    signatures = metadata(model).SIGNATURES
    if function not in signatures:
        raise UnknownName("function", function, signatures)
    sig = signatures[function]
    return FunctionInfo(
        name=function,
        input_names=tuple(name for name, _ in sig["inputs"]),
        input_sizes=tuple(rows * cols for _, (rows, cols) in sig["inputs"]),
        output_sizes=tuple(rows * cols for _, (rows, cols) in sig["outputs"]),
        output_tails=tuple((rows,) if cols == 1 else (rows, cols) for _, (rows, cols) in sig["outputs"]),
    )


@dataclass(frozen=True)
class Plan:
    """How to evaluate a function at arguments of given shapes, worked out once per shapes."""

    function: FunctionInfo
    count: int  # the number of points
    strides: tuple[int, ...]  # per input: 0 (one row for every point) or its size (a row per point)
    copied: tuple[bool, ...]  # per input: broadcast otherwise, so copied out to a row per point
    points: tuple[int, ...]  # the broadcast leading shape
    output_shapes: tuple[tuple[int, ...], ...]  # (*points, rows) or (*points, rows, cols)


class Backend(Protocol):
    name: str
    model: str

    def call(self, plan: Plan, inputs: list[Array]) -> list[Array]:
        """Evaluate ``plan.function`` at ``plan.count`` >= 1 points.

        Each input is a C-contiguous array of one row for every point (stride 0) or of one row
        per point (stride = its size); the outputs have ``plan.output_shapes``.
        """
        ...


class CBackend:
    """The generated C of a model, compiled into ``pendulum._native`` (the paper's pendulum) or
    ``pendulum._native_<model>`` when the package was installed: one call of
    ``<prefix>_<function>_points`` per evaluation, whatever the number of points."""

    name = "c"

    def __init__(self, model: str) -> None:
        self.model = model
        self._ffi, self._lib = native(model)
        self._prefix = metadata(model).C_PREFIX
        self._entries: dict[str, Any] = {}

    def _entry(self, function: str) -> Any:
        entry = self._entries.get(function)
        if entry is None:
            entry = self._entries[function] = getattr(self._lib, f"{self._prefix}_{function}_points")
        return entry

    def call(self, plan: Plan, inputs: list[Array]) -> list[Array]:
        from_buffer = self._ffi.from_buffer
        args: list[Any] = [plan.count]
        for array, stride in zip(inputs, plan.strides):
            args += (from_buffer("double[]", array, require_writable=False), stride)
        outputs = [np.empty(shape) for shape in plan.output_shapes]
        args += [from_buffer("double[]", out) for out in outputs]
        self._entry(plan.function.name)(*args)
        return outputs


class CasadiBackend:
    """The generated CasADi functions, evaluated with ``Function.map`` over the points (a single
    row is broadcast by ``map`` itself)."""

    name = "casadi"

    def __init__(self, model: str) -> None:
        self.model = model
        self._functions = importlib.import_module(f"pendulum._generated.{model}.casadi_model").FUNCTIONS
        self._maps: dict[tuple[str, int], Any] = {}

    def _mapped(self, function: str, count: int) -> Any:
        """``map(count)`` of the function, kept: building a map costs up to milliseconds."""
        mapped = self._maps.get((function, count))
        if mapped is None:
            if len(self._maps) >= _MAX_MAPS:
                self._maps.clear()
            mapped = self._maps[function, count] = self._functions[function].map(count)
        return mapped

    def call(self, plan: Plan, inputs: list[Array]) -> list[Array]:
        function, count = plan.function, plan.count
        mapped = self._mapped(function.name, count)
        results: Any = mapped(*[a.reshape(-1, size).T for a, size in zip(inputs, function.input_sizes)])
        results = results if isinstance(results, tuple) else (results,)
        outputs = []
        for value, tail, shape in zip(results, function.output_tails, plan.output_shapes):
            rows, cols = tail if len(tail) == 2 else (tail[0], 1)
            # map places the points side by side: (rows, count * cols)
            array = np.asarray(value, dtype=np.float64).reshape(rows, count, cols).transpose(1, 0, 2)
            outputs.append(np.ascontiguousarray(array).reshape(shape))
        return outputs


@cache
def native(model: str) -> tuple[Any, Any]:
    """The compiled extension's (ffi, lib) of ``model``, its generated functions and the RK4 driver,
    checked to come from the same derive as the metadata. The package's default model's extension
    is ``pendulum._native``, every other's ``pendulum._native_<model>``."""
    user = _generated.loaded(model)  # a user's derived folder: compiled into the cache on first use
    if user is not None:
        module = user.native()
    else:
        module = importlib.import_module(
            "pendulum._native" if model == _generated.DEFAULT_MODEL else f"pendulum._native_{model}"
        )
    ffi, lib = module.ffi, module.lib
    meta = metadata(model)
    compiled = getattr(lib, f"{meta.C_PREFIX.upper()}_MODEL_ID")
    if compiled != meta.MODEL_ID:
        raise ImportError(
            f"the compiled extension (model {compiled}) is older or newer than generated/ (model "
            f"{meta.MODEL_ID}): rebuild it with `make` in the checkout, or `pip install .`"
            if user is None
            else f"the compiled extension of {model} (model {compiled}) does not match the metadata of "
            f"{user.folder} (model {meta.MODEL_ID})"
        )
    return ffi, lib


def check_backend(name: object) -> str:
    """``name`` if it names a backend, else a ValueError listing them."""
    if not isinstance(name, str) or name not in BACKENDS:
        raise ValueError(f"backend must be {' or '.join(map(repr, BACKENDS))}, got {name!r}")
    return name


def get_backend(name: object, model: str) -> Backend:
    """The backend called ``name`` ("c" or "casadi") of ``model``."""
    return _backend(check_backend(name), model)


@cache
def _backend(name: str, model: str) -> Backend:
    return CBackend(model) if name == "c" else CasadiBackend(model)


def _shown(shape: tuple[int, ...], size: int) -> str:
    """An argument's shape as its caller wrote it: a single value per point has no last axis."""
    return str(shape[:-1] if size == 1 else shape)


def _arguments(names: tuple[str, ...], shapes: list[tuple[int, ...]], sizes: tuple[int, ...]) -> str:
    return ", ".join(f"{name} {_shown(shape, size)}" for name, shape, size in zip(names, shapes, sizes))


def _points_shape(
    info: FunctionInfo, names: tuple[str, ...], shapes: list[tuple[int, ...]]
) -> tuple[int, ...]:
    """The broadcast of the arguments' leading shapes: the points to evaluate."""
    distinct = {shape[:-1] for shape in shapes}
    distinct.discard(())  # a single row broadcasts to any shape
    if len(distinct) <= 1:
        return distinct.pop() if distinct else ()
    try:
        return np.broadcast_shapes(*distinct)
    except ValueError:
        raise ValueError(
            f"{info.name}: the arguments do not broadcast together: "
            f"{_arguments(names, shapes, info.input_sizes)}; their shapes without the last axis of "
            "values must broadcast (numpy rules: equal, or 1, or missing)"
        ) from None


def plan(
    info: FunctionInfo,
    names: tuple[str, ...],
    shapes: list[tuple[int, ...]],
    held: list[int] | None = None,
    assembled: int = 0,
) -> Plan:
    """Check the arguments' shapes and size the work from the shapes alone, before anything is
    allocated.

    ``held``: per argument, the rows it holds in a C-contiguous row per point (its rows when it
    is such an array; 1 when it is one row broadcast, passed with stride 0; 0 when it is any other
    view, which is copied out). Default: every argument is C-contiguous. ``assembled``: bytes the
    caller allocates to build the arguments (a concatenation, a stack), counted in the limit too.
    """
    sizes = info.input_sizes
    for shape, name, size in zip(shapes, names, sizes):
        if shape[-1:] != (size,):
            raise ValueError(f"{name} must have last dimension {size}, got shape {shape}")
    points = _points_shape(info, names, shapes)
    count = math.prod(points)
    rows = held if held is not None else [math.prod(shape) // size for shape, size in zip(shapes, sizes)]
    copied = tuple(r != 1 and r != count for r in rows)
    outputs = 8 * count * sum(info.output_sizes)
    copies = 8 * count * sum(size for size, c in zip(sizes, copied) if c)
    if outputs + copies + assembled > MAX_EVALUATE_BYTES:
        parts = f"{outputs / 2**30:.1f} GiB of outputs"
        if copies:
            copy_names = ", ".join(name for name, c in zip(names, copied) if c)
            parts += f", {copies / 2**30:.1f} GiB of copies of {copy_names}"
        if assembled:
            parts += f", {assembled / 2**30:.1f} GiB to assemble the arguments"
        raise ValueError(
            f"{info.name}: {_arguments(names, shapes, sizes)} broadcast to {count} points "
            f"(shape {points}), which need {(outputs + copies + assembled) / 2**30:.1f} GiB ({parts}), "
            f"over the limit of {MAX_EVALUATE_BYTES / 2**30:g} GiB per call: evaluate fewer points per "
            "call (split the arrays), or check that the shapes broadcast as intended"
        )
    return Plan(
        function=info,
        count=count,
        strides=tuple(0 if r == 1 else size for r, size in zip(rows, sizes)),
        copied=copied,
        points=points,
        output_shapes=tuple(points + tail for tail in info.output_tails),
    )


def _held_rows(array: Array, size: int) -> int:
    """The rows ``array`` (..., size) gives the C code as it is: all of them when C-contiguous, 1
    when it is one row broadcast, 0 (to be copied) for any other view."""
    if array.flags.c_contiguous:
        return array.size // size
    if all(s == 0 for s in array.strides[:-1]) and array[(0,) * (array.ndim - 1)].flags.c_contiguous:
        return 1
    return 0


def check_points(
    backend: Backend,
    function: str,
    shapes: list[tuple[int, ...]],
    names: tuple[str, ...] | None = None,
    assembled: int = 0,
) -> None:
    """Size ``function`` at arguments of ``shapes`` (as :func:`evaluate` would, plus ``assembled``
    bytes the caller allocates to build them) before any of them is built: a ValueError when over
    ``MAX_EVALUATE_BYTES``."""
    info = function_info(function, backend.model)
    if len(shapes) != len(info.input_sizes):
        raise ValueError(f"{function} takes {len(info.input_sizes)} arguments, got {len(shapes)}")
    plan(info, names or info.input_names, shapes, assembled=assembled)


# Plans by function and argument shapes: repeated calls with the same shapes (single points in a
# loop, batches of one size) skip the checks that only depend on shapes.
_plans: dict[tuple[str, str, tuple[tuple[int, ...], ...], tuple[int, ...]], Plan] = {}
_MAX_PLANS = 1024


def evaluate(
    backend: Backend, function: str, *inputs: Any, names: tuple[str, ...] | None = None
) -> list[Array]:
    """``function`` at every point of the inputs, each (..., size), broadcast over the leading
    dimensions; the outputs are (*points, rows) or (*points, rows, cols).

    ``names`` are the arguments' names in messages (default: the generated ones). The work is
    sized from the shapes before anything is allocated or copied: more than ``MAX_EVALUATE_BYTES``
    is a ValueError. An input that is one row broadcast (``np.broadcast_to``) is passed as that
    row, never copied out to a row per point.
    """
    arrays = [np.asarray(value, dtype=np.float64) for value in inputs]
    info = function_info(function, backend.model)
    if len(arrays) != len(info.input_sizes):
        names = names or info.input_names
        raise ValueError(
            f"{function} takes {len(info.input_sizes)} arguments ({', '.join(names)}), got {len(arrays)}"
        )
    held = [
        _held_rows(a, size) if a.shape[-1:] == (size,) else 0 for a, size in zip(arrays, info.input_sizes)
    ]
    key = (backend.model, function, tuple([a.shape for a in arrays]), tuple(held))
    work = _plans.get(key)
    if work is None:
        work = plan(info, names or info.input_names, [a.shape for a in arrays], held)
        if len(_plans) >= _MAX_PLANS:
            _plans.clear()
        _plans[key] = work
    if work.count == 0:
        return [np.empty(shape) for shape in work.output_shapes]
    passed = []
    for a, size, rows, copied in zip(arrays, info.input_sizes, held, work.copied):
        if rows == 1 and a.ndim > 1:
            a = a[(0,) * (a.ndim - 1)]  # one row for every point: stride 0, no copy
        elif copied:
            a = np.broadcast_to(a, work.points + (size,)).copy()
        passed.append(a)
    return backend.call(work, passed)
