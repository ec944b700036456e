"""The generated files of one model, loaded directly (not through the ``pendulum`` runtime).

``generated/<model>/casadi_model.py`` is imported from its path, ``generated/<model>/model.c`` is
compiled into a shared library and called through ctypes; both are evaluated by one
:meth:`GeneratedModel.evaluate` that takes the same arrays and returns the same shapes, so a test
can hold the backends against each other and against an independent reference.

Array convention: an argument is either one point, shape ``(size,)``, or a batch, shape
``(N, size)``; one-point arguments are broadcast over the batch. Outputs have shape
``(N, rows)`` for vectors and ``(N, rows, cols)`` for matrices (row-major, as in ``model.h``),
without the leading ``N`` when no argument is a batch.
"""

from __future__ import annotations

import ctypes
import importlib.util
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
CC_FLAGS = ("-std=c99", "-O2", "-shared", "-fPIC")


def _import_path(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def compiler() -> str | None:
    """The C compiler, or None when the machine has none."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def compile_libraries(models: Sequence[str], out_dir: Path) -> dict[str, ctypes.CDLL]:
    """``cc -std=c99 -O2 -shared -fPIC model.c -lm`` for each model (in parallel) into
    ``out_dir``, each loaded with ctypes."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler")
    paths = {model: out_dir / f"lib{model}.so" for model in models}
    runs = {
        model: subprocess.Popen(
            [cc, *CC_FLAGS, str(GENERATED / model / "model.c"), "-lm", "-o", str(path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for model, path in paths.items()
    }
    for model, run in runs.items():
        _, err = run.communicate(timeout=120)
        if run.returncode != 0:
            raise RuntimeError(f"{model}: model.c does not compile:\n{err}")
    return {model: ctypes.CDLL(str(path)) for model, path in paths.items()}


@dataclass
class GeneratedModel:
    """One model's generated metadata, CasADi functions and (optionally) compiled C."""

    name: str
    metadata: ModuleType
    casadi_functions: dict
    library: ctypes.CDLL | None = None

    @classmethod
    def load(cls, name: str, library: ctypes.CDLL | None = None) -> GeneratedModel:
        folder = GENERATED / name
        metadata = _import_path(f"_generated_{name}_metadata", folder / "metadata.py")
        casadi_module = _import_path(f"_generated_{name}_casadi", folder / "casadi_model.py")
        return cls(name, metadata, casadi_module.FUNCTIONS, library)

    @property
    def dof(self) -> int:
        return self.signature("mass_matrix")["outputs"][0][1][0]

    @property
    def defaults(self) -> np.ndarray:
        return np.array([row[2] for row in self.metadata.PARAMETERS])

    @property
    def parameter_names(self) -> list[str]:
        return [row[0] for row in self.metadata.PARAMETERS]

    def signature(self, function: str) -> dict:
        return self.metadata.SIGNATURES[function]

    def evaluate(self, backend: str, function: str, *arrays: np.ndarray) -> list[np.ndarray]:
        """Outputs of the generated ``function`` on ``backend`` ("c" or "casadi") at every point."""
        signature = self.signature(function)
        sizes = [rows * cols for _, (rows, cols) in signature["inputs"]]
        if len(arrays) != len(sizes):
            raise TypeError(f"{function} takes {len(sizes)} arguments, got {len(arrays)}")
        inputs = [np.asarray(a, dtype=float) for a in arrays]
        for (name, _), size, a in zip(signature["inputs"], sizes, inputs):
            if a.ndim not in (1, 2) or a.shape[-1] != size:
                raise ValueError(f"{function}: argument {name} has shape {a.shape}, needs (..., {size})")
        batches = {a.shape[0] for a in inputs if a.ndim == 2}
        if len(batches) > 1:
            raise ValueError(f"{function}: batch sizes {sorted(batches)} differ")
        batched = bool(batches)
        count = batches.pop() if batched else 1
        inputs = [np.ascontiguousarray(np.broadcast_to(a, (count, a.shape[-1]))) for a in inputs]
        shapes = [shape for _, shape in signature["outputs"]]
        if backend == "c":
            outputs = self._evaluate_c(function, inputs, shapes, count)
        elif backend == "casadi":
            outputs = self._evaluate_casadi(function, inputs, shapes, count)
        else:
            raise ValueError(f"unknown backend {backend!r}")
        results = []
        for out, (rows, cols) in zip(outputs, shapes):
            out = out.reshape(count, rows) if cols == 1 else out.reshape(count, rows, cols)
            results.append(out if batched else out[0])
        return results

    def _evaluate_c(
        self, function: str, inputs: list[np.ndarray], shapes: Sequence[tuple[int, int]], count: int
    ) -> list[np.ndarray]:
        if self.library is None:
            raise RuntimeError(f"{self.name}: the C library is not compiled")
        c_function = getattr(self.library, f"{self.metadata.C_PREFIX}_{function}")
        c_function.restype = None
        c_function.argtypes = [ctypes.c_void_p] * (len(inputs) + len(shapes))
        outputs = [np.zeros((count, rows * cols)) for rows, cols in shapes]
        arrays = [*inputs, *outputs]
        bases = [a.ctypes.data for a in arrays]
        strides = [a.strides[0] for a in arrays]
        for i in range(count):  # one C call per point
            c_function(*(base + i * stride for base, stride in zip(bases, strides)))
        return outputs

    def _evaluate_casadi(
        self, function: str, inputs: list[np.ndarray], shapes: Sequence[tuple[int, int]], count: int
    ) -> list[np.ndarray]:
        mapped = self.casadi_functions[function].map(count)
        # a mapped function takes its inputs side by side, one column per point
        raw = mapped(*(a.T for a in inputs))
        raw = raw if isinstance(raw, (list, tuple)) else [raw]
        outputs = []
        for value, (rows, cols) in zip(raw, shapes):
            # point j occupies columns j*cols .. (j+1)*cols - 1 of a (rows, cols*count) matrix
            block = np.asarray(value, dtype=float).reshape(rows, count, cols).transpose(1, 0, 2)
            outputs.append(block.reshape(count, rows * cols))
        return outputs


def load_all(names: Sequence[str], library_dir: Path | None) -> dict[str, GeneratedModel]:
    """Every model of ``names``; with ``library_dir``, its C compiled there as well."""
    libraries = compile_libraries(names, library_dir) if library_dir else {}
    return {name: GeneratedModel.load(name, libraries.get(name)) for name in names}
