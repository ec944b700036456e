"""``pendulum export-c``: a model's C model and controller as a self-contained folder."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pendulum.core.mechanism import mechanisms


def run(args: argparse.Namespace) -> int:
    from pendulum.core.export_c import export_c

    written = export_c(args.model, args.dir, force=args.force)
    print(f"wrote {len(written)} files to {args.dir}: make builds the example closed loop", file=sys.stderr)
    return 0


def add_parser(subparsers: Any) -> None:
    exp = subparsers.add_parser(
        "export-c",
        help="write a model's C model and controller as a self-contained folder",
        description="Write DIR with the generated model.c/.h and controller.c/.h of --model (the "
        "sampled-data LQ computed-torque controller with its nominal parameters and section IV's first "
        "gain set), equations.md, an example main.c running the closed loop and printing its final "
        "state, and a Makefile (make: C99 double build; make FLOAT=1: float build).",
    )
    exp.add_argument("--model", required=True, choices=mechanisms(), help="the generated model")
    exp.add_argument("dir", metavar="DIR", help="output folder: missing or empty (or see --force)")
    exp.add_argument(
        "--force", action="store_true", help="write into a folder that is not empty (other files are kept)"
    )
    exp.set_defaults(run=run, parser=exp)  # parser: usage errors name the subcommand
