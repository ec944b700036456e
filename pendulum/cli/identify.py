"""``pendulum identify FILE... --model M [--fixed NAME=VALUE ...] [--validate FILE ...] --out DIR``.

Writes ``DIR/identification.json``, ``DIR/parameters.yaml`` (which ``pendulum simulate --params``
and :func:`pendulum.load_parameters` read) and the figures, and prints the estimates, the
validation table and the condition number.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from pendulum.studies.identification import identify, write_identification
from pendulum.studies.measured_data import Filtering


def _assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--fixed takes NAME=VALUE, got {text!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--fixed {name}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"--fixed {name}: {value!r} is not finite")
    return name, number


def _cutoff(text: str) -> float | None:
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--cutoff takes a frequency in Hz or 'none', got {text!r}"
        ) from None


def add_parser(subparsers: Any) -> None:
    """The ``identify`` subcommand on the CLI's subparsers."""
    ident = subparsers.add_parser(
        "identify",
        help="identify a model's parameters from measured runs",
        description="Fit the base parameters of the model's regressor to measured runs (CSV: the double "
        "pendulum rig's columns, or time,q1..,dq1..,tau1..), write identification.json, parameters.yaml "
        "and figures into --out.",
    )
    ident.add_argument("files", nargs="+", metavar="FILE", help="runs to fit (CSV)")
    ident.add_argument("--model", default="double_pendulum", help="the model (default double_pendulum)")
    ident.add_argument(
        "--fixed",
        nargs="+",
        action="extend",
        type=_assignment,
        default=[],
        metavar="NAME=VALUE",
        help="known parameters, e.g. --fixed l1=0.3 l2=0.2 gr=6 g=9.81 (others: the model's defaults)",
    )
    ident.add_argument(
        "--validate",
        nargs="+",
        action="extend",
        default=[],
        metavar="FILE",
        help="runs not fitted, to validate",
    )
    ident.add_argument("--out", required=True, metavar="DIR", help="output folder, created if missing")
    ident.add_argument(
        "--cutoff",
        type=_cutoff,
        default=8.0,
        metavar="HZ",
        help="Butterworth low-pass [Hz] or 'none' (default 8)",
    )
    ident.add_argument("--order", type=int, default=4, help="Butterworth order, run twice (default 4)")
    ident.add_argument(
        "--window", type=float, default=0.05, metavar="S", help="Savitzky-Golay window [s] (default 0.05)"
    )
    ident.add_argument(
        "--trim", type=float, default=0.2, metavar="S", help="trimmed at each end [s] (default 0.2)"
    )
    ident.add_argument(
        "--no-bounds", action="store_true", help="no physical-consistency bounds (plain least squares)"
    )
    ident.set_defaults(run=run, parser=ident)


def run(args: argparse.Namespace) -> int:
    fixed: dict[str, float] = {}
    for name, value in args.fixed:
        if name in fixed:
            raise ValueError(f"--fixed: {name} is given twice")
        fixed[name] = value
    filtering = Filtering(cutoff=args.cutoff, order=args.order, window=args.window, trim=args.trim)
    result = identify(
        args.files,
        model=args.model,
        fixed=fixed,
        validate=args.validate,
        filtering=filtering,
        bounds=not args.no_bounds,
    )
    from pendulum.paper.figures import identification_files  # matplotlib: only when figures are drawn

    write_identification(result, args.out, files=identification_files(result))
    print(f"{result.model}: {result.samples} samples, condition number {result.condition_number:.4g}")
    width = max(len(n) for n in result.base_names)
    for name, value, se, active in zip(
        result.base_names, result.estimate, result.standard_error, result.active
    ):
        print(f"  {name:<{width}} = {value: .6g} +- {se:.3g}{'  (at bound)' if active else ''}")
    for row in result.files:
        rms = ", ".join(f"{v:.4f}" for v in row["residual_rms"])
        print(f"  fit {row['file']}: residual RMS [{rms}] N m")
    for row in result.validation:
        rms = ", ".join(f"{v:.4f}" for v in row["torque_rms"])
        q = ", ".join(f"{v:.4f}" for v in row["replay"]["q_rms_median"])
        print(f"  validate {row['file']}: torque RMS [{rms}] N m; replay q RMS median [{q}] rad")
    print(f"wrote {args.out}/identification.json, parameters.yaml and figures")
    return 0
