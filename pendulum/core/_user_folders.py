"""A user's derived model folder, checked and registered as ``pendulum._generated.<model>``.

The folder's generated files are checked against each other, and the C backend's extension is
compiled from its ``model.c`` and the package's driver (``pendulum/_csrc``) by the builder of the
installed models (``pendulum/_build_native.py``), once, into the cache folder (``PENDULUM_CACHE_DIR``,
else ``~/.cache/pendulum``, /models), named by a hash of everything the build reads; later loads, in
any process, reuse it. Nothing here makes a Mechanism (:mod:`pendulum.core.user_model` does), so the
engine's Dask workers can register a model without importing the API above them.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import runpy
import shutil
import sys
import sysconfig
import tempfile
import time
from functools import cache
from pathlib import Path
from types import ModuleType

from pendulum import _generated
from pendulum.core._cache import cache_root

#: The files ``pendulum derive`` writes into DIR/<model>/ that the runtime reads.
REQUIRED_FILES = ("metadata.py", "casadi_model.py", "model.c", "model.h")


class CompilerNotFound(RuntimeError):
    """No C compiler to build a loaded model's extension (the CasADi backend needs none).

    Raised by :func:`pendulum.load_mechanism` and by the first simulation of a loaded model; the
    message names the ``CC`` environment variable that chooses the compiler.
    """


def _model_folder(path: Path, name: str | None) -> Path:
    """The folder of generated files that ``path`` (a model's folder, or the --out folder of
    ``pendulum derive``) and ``name`` designate."""
    if not path.is_dir():
        raise ValueError(f"path: {str(path)!r} is not a folder (give the --out folder of `pendulum derive`)")
    if (path / "metadata.py").is_file():
        return path
    found = sorted(p.parent.name for p in path.glob("*/metadata.py"))
    if name is not None:
        if name not in found:
            raise ValueError(
                f"name: {str(path)!r} holds no model {name!r} (no {name}/metadata.py); it holds {found}"
            )
        return path / name
    if not found:
        raise ValueError(
            f"path: {str(path)!r} holds no generated model (no metadata.py in it, nor in a folder of "
            "it): derive one with `pendulum derive MODEL_FILE --out DIR`"
        )
    if len(found) > 1:
        raise ValueError(f"path: {str(path)!r} holds the models {found}: choose one with name=")
    return path / found[0]


def _checked_metadata(folder: Path, name: str | None) -> dict[str, object]:
    """The folder's metadata, once its files are checked to be whole and from one derive."""
    missing = [f for f in REQUIRED_FILES if not (folder / f).is_file()]
    if missing:
        raise ValueError(
            f"path: {str(folder)!r} lacks {', '.join(missing)}: not a folder `pendulum derive` wrote "
            "(derive the model again)"
        )
    try:
        meta = runpy.run_path(str(folder / "metadata.py"))
    except Exception as error:
        raise ValueError(
            f"path: {folder / 'metadata.py'} does not run: {type(error).__name__}: {error}"
        ) from None
    model, prefix, model_id = meta.get("MODEL"), meta.get("C_PREFIX"), meta.get("MODEL_ID")
    if not isinstance(model, str) or not isinstance(prefix, str) or not isinstance(model_id, int):
        raise ValueError(
            f"path: {folder / 'metadata.py'} is not generated metadata (no MODEL, C_PREFIX, MODEL_ID)"
        )
    if name is not None and name != model:
        raise ValueError(f"name: {str(folder)!r} holds the model {model!r}, not {name!r}")
    if not model.isidentifier():
        raise ValueError(f"path: the model name {model!r} in {folder / 'metadata.py'} is not an identifier")
    # model.h states the MODEL_ID derive gave model.c, a hash of model.c itself (derive/generate.py):
    # a file left from another derive shows as a mismatch here, before anything is compiled
    header = (folder / "model.h").read_text(encoding="utf-8")
    stated = f"enum {{ {prefix.upper()}_MODEL_ID = {model_id} }};"
    source_id = int(hashlib.sha256((folder / "model.c").read_bytes()).hexdigest()[:7], 16)
    if stated not in header or source_id != model_id:
        stale = "model.h" if stated not in header else "model.c"
        raise ValueError(
            f"path: {str(folder)!r} mixes files of different derives: {stale} is not from the derive "
            f"of metadata.py (MODEL_ID {model_id}): derive the model again into a clean folder"
        )
    return meta


def _fingerprint(folder: Path) -> str:
    """A hash of the generated files, telling one derive of a model from another."""
    digest = hashlib.sha256()
    for name in REQUIRED_FILES:
        digest.update(name.encode() + b"\0" + (folder / name).read_bytes() + b"\0")
    return digest.hexdigest()


def register_folder(path: str | os.PathLike[str], name: str | None = None) -> str:
    """Check a derived model's folder and register it as ``pendulum._generated.<model>``; its name.

    What :func:`pendulum.core.user_model.load_mechanism` does before it makes the Mechanism, and all
    that a Dask worker needs to run the model (its extension is built on first use).
    """
    folder = _model_folder(Path(path).expanduser(), name).resolve()
    meta = _checked_metadata(folder, name)
    model = str(meta["MODEL"])
    if model in _generated.installed():
        raise ValueError(
            f"path: the model {model!r} of {str(folder)!r} has the name of a model installed with the "
            "package: rename it in its model file and derive it again"
        )
    fingerprint = _fingerprint(folder)
    previous = _generated.loaded(model)
    if previous is None:
        _generated.register(model, folder, lambda: _extension(model, folder, fingerprint))
        _fingerprints[model] = fingerprint
    elif previous.folder != folder or _fingerprints[model] != fingerprint:
        raise ValueError(
            f"path: a model {model!r} was loaded in this process from {str(previous.folder)!r} "
            f"({'other files' if previous.folder == folder else 'another folder'}): a model loads once "
            "per process; restart Python, or give the new model another name"
        )
    return model


_fingerprints: dict[str, str] = {}


def _cache_key(model: str, folder: Path, options: str) -> str:
    """Names the compiled extension by everything the build reads: the generated files, the driver,
    the builder, the compiler and its flags, the probed options, this Python and cffi."""
    from pendulum import _build_native

    digest = hashlib.sha256(_fingerprint(folder).encode())
    for source in (
        *(_build_native.CSRC / f for f in _build_native.DRIVER_SOURCES),
        Path(_build_native.__file__),
    ):
        digest.update(source.read_bytes())
    import cffi

    flags = [os.environ.get(v, "") for v in ("CFLAGS", "CPPFLAGS", "LDFLAGS", "PENDULUM_NATIVE")]
    context = [
        *_build_native.compiler(),
        *flags,
        options,
        sysconfig.get_config_var("EXT_SUFFIX") or "",
        cffi.__version__,
    ]
    digest.update("\0".join([model, *context]).encode())
    return digest.hexdigest()[:24]


def _missing_compiler() -> str | None:
    """The message when the compiler the build would use is not there, else None."""
    from pendulum._build_native import missing_compiler

    missing = missing_compiler()
    if missing is None:
        return None
    return (
        f"no C compiler to build this model's extension: {missing}; set CC "
        'to a C compiler (e.g. CC=gcc), or load it with backend="casadi", whose functions need '
        "none (simulations run the C driver and need one)"
    )


@cache
def _extension(model: str, folder: Path, fingerprint: str) -> ModuleType:
    """``pendulum._native_<model>`` from the cache, compiled into it first if it is not there."""
    module_name = f"pendulum._native_{model}"
    missing = _missing_compiler()
    if missing is not None:
        raise CompilerNotFound(missing)
    from pendulum import _build_native

    options = _build_native.build_options()
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    target = cache_root() / "models" / f"{model}-{_cache_key(model, folder, options.describe())}{suffix}"
    if not target.is_file():
        _compile(model, folder, target, options)
    spec = importlib.util.spec_from_file_location(
        module_name, target, loader=importlib.machinery.ExtensionFileLoader(module_name, str(target))
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[module_name] = module
    return module


def _compile(model: str, folder: Path, target: Path, options: object) -> None:
    """Build the extension of ``folder`` and place it at ``target`` atomically: two processes
    compiling at once each build in a folder of their own, and a reader sees a whole file or none."""
    from pendulum import _build_native

    assert isinstance(options, _build_native.BuildOptions)
    start = time.perf_counter()
    print(
        f"pendulum: compiling {model} from {folder} into {target.parent} (once) ...",
        file=sys.stderr,
        flush=True,
    )
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        work = tempfile.mkdtemp(prefix=f".build-{model}-", dir=target.parent)
    except OSError as error:
        raise RuntimeError(
            f"cannot write the cache folder {target.parent}: {error.strerror or error}; set "
            "PENDULUM_CACHE_DIR to a writable folder"
        ) from None
    try:
        ffi = _build_native.builder(folder, f"pendulum._native_{model}", Path(work), options)
        try:
            built = ffi.compile(tmpdir=work, verbose=False)
        except Exception as error:  # cffi and setuptools raise several kinds; the message says it
            raise RuntimeError(
                f"compiling {model} with {' '.join(_build_native.compiler())} failed: "
                f"{' '.join(str(error).split())}"
            ) from error
        os.replace(built, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"pendulum: compiled {model} in {time.perf_counter() - start:.1f} s", file=sys.stderr, flush=True)
