"""``pendulum derive``: derive a model file of your own into generated C and CasADi code."""

from __future__ import annotations

import argparse
from typing import Any

from pendulum.cli._shared import (
    UsageError,
)

DERIVE_EXTRA = "pip install 'lq-pendulum[derive]'"


def run(args: argparse.Namespace) -> int:
    """``python -m derive --model-file``: the ``derive`` package needs SymPy, which only the [derive]
    extra installs."""
    try:
        import sympy  # noqa: F401  (imported here only: the runtime never imports it)

        from derive.__main__ import main as derive_main
    except ImportError:
        raise UsageError(f"deriving a model needs SymPy: {DERIVE_EXTRA}") from None

    chosen = [item for name in args.model or () for item in ("--model", name)]
    return derive_main(["--model-file", args.model_file, "--out", args.out, *chosen])


def add_parser(subparsers: Any) -> None:
    der = subparsers.add_parser(
        "derive",
        help="derive your own model file into generated C and CasADi code",
        description="Derive the models of a Python file that defines MODELS (a tuple of "
        "derive.model.LagrangianModel, as the package's derive/models do) and write DIR/<model>/ "
        "(equations.md, casadi_model.py, metadata.py, model.c, model.h), the files `make derive` "
        f"writes; then run it with pendulum.load_mechanism(DIR). Needs SymPy: {DERIVE_EXTRA}.",
    )
    der.add_argument("model_file", metavar="MODEL_FILE", help="the Python file defining MODELS")
    der.add_argument(
        "--out", required=True, metavar="DIR", help="output folder; only DIR/<model>/ is written"
    )
    der.add_argument(
        "--model", action="append", metavar="NAME", help="derive only this model of the file (repeatable)"
    )
    der.set_defaults(run=run, parser=der)  # parser: usage errors name the subcommand
