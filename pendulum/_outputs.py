"""Output paths checked before a long run, so that a run is never lost to an unwritable path."""

from __future__ import annotations

import os
from pathlib import Path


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
