"""``python -m derive``: write generated/, or with --check fail with a diff when it is stale."""

from __future__ import annotations

import argparse
import difflib
import sys
import tempfile
import time
from pathlib import Path

import sympy

from derive import SYMPY_VERSION
from derive.analysis import DerivationError
from derive.generate import render

MODELS = ("pendulum",)


def write_tree(files: dict[str, str], root: Path) -> None:
    for relative, text in sorted(files.items()):
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text.encode("utf-8"))


def stale_diff(fresh: Path, committed: Path) -> str:
    """Unified diff from ``committed`` to ``fresh``, over every file either side has."""
    names = sorted(
        {p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file()}
        | {
            p.relative_to(committed)
            for p in committed.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts
        }
    )
    chunks: list[str] = []
    for name in names:
        old, new = committed / name, fresh / name
        old_lines = old.read_text(encoding="utf-8").splitlines(keepends=True) if old.exists() else []
        new_lines = new.read_text(encoding="utf-8").splitlines(keepends=True) if new.exists() else []
        chunks += difflib.unified_diff(old_lines, new_lines, f"generated/{name}", f"derived/{name}")
    return "".join(chunks)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m derive", description=__doc__)
    parser.add_argument(
        "--out", type=Path, default=Path("generated"), help="folder to write (default: generated)"
    )
    parser.add_argument("--check", action="store_true", help="compare with --out instead of writing it")
    args = parser.parse_args(argv)

    if sympy.__version__ != SYMPY_VERSION:
        print(
            f"derive: needs sympy=={SYMPY_VERSION} (pinned so that generated/ is byte-identical "
            f"everywhere), found {sympy.__version__}",
            file=sys.stderr,
        )
        return 1
    files: dict[str, str] = {}
    failures: list[str] = []
    for name in MODELS:
        start = time.perf_counter()
        print(f"derive: {name} ...", file=sys.stderr, flush=True)
        try:
            rendered = render(name)
        except DerivationError as error:
            print(f"derive: {name}: {error}", file=sys.stderr)
            return 1
        files.update(rendered.files)
        failures += [f"derive: {name}: {failure}" for failure in rendered.claim_failures]
        print(f"derive: {name} done in {time.perf_counter() - start:.1f} s", file=sys.stderr)

    if not args.check:
        if failures:
            print("\n".join(failures), file=sys.stderr)
            print(
                f"derive: the derivation disagrees with the paper; {args.out}/ left as it was",
                file=sys.stderr,
            )
            return 1
        write_tree(files, args.out)
        print(f"derive: wrote {len(files)} files under {args.out}/", file=sys.stderr)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        write_tree(files, Path(tmp))
        diff = stale_diff(Path(tmp), args.out)
    if diff:
        sys.stdout.write(diff)
    if failures:
        print("\n".join(failures), file=sys.stderr)
    if diff and failures:
        print(
            f"check-derive: {args.out}/ is stale, and the derivation disagrees with the paper (above): "
            "fix derive/ or the model's claims, then run make derive",
            file=sys.stderr,
        )
    elif diff:
        print(f"check-derive: {args.out}/ is stale: run make derive", file=sys.stderr)
    if diff or failures:
        return 1
    print(f"check-derive: {args.out}/ is up to date ({len(files)} files)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
