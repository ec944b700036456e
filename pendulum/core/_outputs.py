"""Output files: paths checked before a long run, and every file written whole or not at all.

Every file the package writes goes through :func:`atomic_write`: the bytes go to a temporary
file next to the target, which is flushed, fsynced and renamed over the target (``os.replace``)
only once it is complete. A full disk, an error or an interrupt therefore leaves the old file (or
none) and no temporary file, never a truncated one; readers never see a half-written file; and the
error names the target, not the temporary file.

A set of files that belong together (``pendulum reproduce``'s figures and report, ``montecarlo``'s
outputs) is staged with :func:`replaced_set`: written into a hidden folder inside the output
folder, then renamed in one by one, with SIGINT and SIGTERM deferred and other writers of the
same set locked out, so that the folder holds either the old complete set or the new one.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
import signal
import stat
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, Any

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; concurrent sets may then interleave
    fcntl = None  # type: ignore[assignment]

#: errno values of a write that failed because the machine ran out of room, not because the
#: path was wrong: the CLI exits with 1 for these (see :func:`out_of_space`), 2 for a bad path.
OUT_OF_SPACE = frozenset({errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG})

_TEMPORARY_SUFFIX = ".tmp"


def _nearest_existing(path: Path) -> Path:
    return next(p for p in (path, *path.parents) if p.exists())  # "." or "/" at worst


def check_folder(what: str, folder: str | Path) -> Path:
    """``folder`` exists as a writable folder, or can be created; ValueError naming ``what`` if not."""
    target = Path(folder)
    existing = _nearest_existing(target)
    if not existing.is_dir():
        raise ValueError(f"{what} must be a folder, but {str(existing)!r} is a file")
    if not os.access(existing, os.W_OK):
        raise ValueError(f"cannot write {what} {str(target)!r}: {str(existing)!r} is not writable")
    return target


def check_file(what: str, file: str | Path) -> Path:
    """``file`` can be written (its folder exists writable or can be created, and it is not a folder)."""
    target = Path(file)
    if target.is_dir():
        raise ValueError(f"{what} must be a file, but {str(target)!r} is a folder")
    if target.exists() and not os.access(target, os.W_OK):
        raise ValueError(f"cannot write {what} {str(target)!r}: the file is not writable")
    check_folder(f"the folder of {what}", target.parent)
    return target


def out_of_space(error: BaseException) -> bool:
    """True for an OSError that says the disk (or the quota, or the file size limit) is full."""
    return isinstance(error, OSError) and error.errno in OUT_OF_SPACE


def _naming(error: OSError, path: Path) -> OSError:
    """``error`` with ``path`` as its file name (an error of the temporary file, or of a write,
    which names no file, would not say which output failed); the errno's subclass is kept."""
    if error.errno is None:
        return error
    named = OSError(error.errno, error.strerror or os.strerror(error.errno), str(path))
    named.__cause__ = error
    return named


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable; a no-op where folders cannot be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a folder; the rename is done all the same
    finally:
        os.close(fd)


def _temporary_name(target: Path) -> Path:
    # hidden, and named after the target, so that a leftover of a killed process says what it was
    return target.with_name(f".{target.name}.{secrets.token_hex(4)}{_TEMPORARY_SUFFIX}")


@contextmanager
def atomic_write(
    path: str | Path, mode: str = "w", *, encoding: str | None = None, newline: str | None = None
) -> Iterator[IO[Any]]:
    """Open ``path`` for writing so that it is replaced only when the ``with`` block completes.

    The handle writes a temporary file in the same folder (so the rename never crosses a file
    system); on a clean exit it is flushed, fsynced and renamed over ``path`` with ``os.replace``,
    keeping the mode bits of a file it replaces. On any exception (a full disk, an error of the
    caller, KeyboardInterrupt) the temporary file is removed and ``path`` is left as it was.
    A path that exists and is not a regular file (``/dev/null``, a FIFO) is written directly.

    Parameters
    ----------
    path : str or Path
        The file to write. A symbolic link is followed: the file it points to is replaced.
    mode : {"w", "wb"}
        Text or binary.
    encoding, newline : str, optional
        As for :func:`open`, text mode only (text defaults to UTF-8).

    Yields
    ------
    IO
        The open handle of the temporary file.

    Raises
    ------
    OSError
        The file cannot be created or written (a missing or read-only folder, a full disk); its
        ``filename`` is ``path``, never the temporary file.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    encoding = (encoding or "utf-8") if mode == "w" else encoding  # binary: open refuses an encoding
    try:
        status = os.stat(target)
    except FileNotFoundError:
        status = None
    except OSError as error:
        raise _naming(error, target) from None
    if status is not None and not stat.S_ISREG(status.st_mode):
        if stat.S_ISDIR(status.st_mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(target))
        # a device or a pipe cannot be renamed over: written directly
        with open(target, mode, encoding=encoding, newline=newline) as handle:
            yield handle
        return
    if status is not None and not os.access(target, os.W_OK):
        # os.replace would replace a read-only file; open(path, "w") refuses it, and so does this
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(target))
    real = Path(os.path.realpath(target))
    temporary = _temporary_name(real)
    try:
        # "x": created new with the umask's permissions, as open(path, "w") would create the file
        handle = open(temporary, mode.replace("w", "x"), encoding=encoding, newline=newline)  # noqa: SIM115
    except OSError as error:
        raise _naming(error, target) from None
    try:
        try:
            with handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            if status is not None:
                os.chmod(temporary, stat.S_IMODE(status.st_mode))
            os.replace(temporary, real)
        except OSError as error:
            if error.filename not in (None, str(temporary)):
                raise  # the caller's own error, about another file
            raise _naming(error, target) from None
    except BaseException:
        with suppress(OSError):
            os.unlink(temporary)
        raise
    _fsync_folder(real.parent)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` with :func:`atomic_write`; returns ``Path(path)``."""
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return Path(path)


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM held until the block ends, then handled as they would have been: a few
    renames must not be cut in the middle. Off the main thread (no handler runs there) a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, Any]] = []
    previous: dict[int, Any] = {}
    held_signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
    for held in held_signals:
        if signal.getsignal(held) is not None:  # None: a handler not set from Python, left alone
            previous[held] = signal.signal(held, lambda number, frame: pending.append((number, frame)))
    try:
        yield
    finally:
        for held, handler in previous.items():
            signal.signal(held, handler)
        for number, frame in pending:
            handler = previous[number]
            if callable(handler):
                handler(number, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(number)


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``folder`` itself (no lock file is left in it): two
    processes that swap a set into the same folder take turns."""
    if fcntl is None:
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


@contextmanager
def replaced_set(folder: str | Path, owned: Iterable[str]) -> Iterator[Path]:
    """Stage a set of files and swap it into ``folder`` as a whole.

    The block writes its files (plain names, no subfolders) into the yielded staging folder, a
    hidden folder inside ``folder`` (inside, not next to it, so that the renames never cross a
    file system even when ``folder`` is a mount point). On a clean exit, under a lock on
    ``folder`` and with SIGINT/SIGTERM deferred, each staged file is renamed over its namesake
    and every name of ``owned`` that the new set lacks is removed (a stale file of an older set
    would mix with the new one); files of ``folder`` outside ``owned`` are never touched. On any
    exception the staging folder is removed, and so is ``folder`` if this call created it and it
    is still empty: ``folder`` keeps its old set.

    Parameters
    ----------
    folder : str or Path
        The output folder, created if missing.
    owned : iterable of str
        Every file name the set may hold.

    Yields
    ------
    Path
        The staging folder.
    """
    directory = Path(folder)
    created = not directory.exists()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        staging = _temporary_name(directory / "pendulum-set")
        staging.mkdir()
    except OSError as error:
        raise _naming(error, directory) from None
    try:
        try:
            yield staging
            staged = sorted(p.name for p in staging.iterdir())
            with _locked(directory), _signals_deferred():
                for name in staged:
                    os.replace(staging / name, directory / name)
                for name in set(owned) - set(staged):
                    with suppress(FileNotFoundError):
                        os.unlink(directory / name)
                staging.rmdir()
        except OSError as error:
            if error.filename is not None and Path(error.filename).parent == staging:
                raise _naming(error, directory / Path(error.filename).name) from None
            raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        if created:
            with suppress(OSError):
                directory.rmdir()  # only if empty: never a file of another writer
        raise
    _fsync_folder(directory)
