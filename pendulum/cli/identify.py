"""``pendulum identify FILE... --model M [--fixed NAME=VALUE ...] [--validate FILE ...] --out DIR``.

Writes ``DIR/identification.json``, ``DIR/parameters.yaml`` (which ``pendulum simulate --params``
and :func:`pendulum.load_parameters` read) and the figures, and prints the estimates, the
validation table, the condition number and, for a model with a motor at every joint, whether the
estimates' 95 % confidence intervals lie inside the stability margins of a computed-torque LQ design
(``--design-weights Q1 Q2 R`` or ``--design-K``; default section IV's weights 20, 20, 1).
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
    design = ident.add_mutually_exclusive_group()
    design.add_argument(
        "--design-weights",
        nargs=3,
        type=float,
        metavar=("Q1", "Q2", "R"),
        help="the LQ design whose stability margins the estimates are judged against (eq. (16) on "
        "every joint; default section IV's 20 20 1)",
    )
    design.add_argument(
        "--design-K",
        nargs="+",
        type=float,
        metavar="K",
        help="that design's gains instead, row by row: K1_1 K2_1 K1_2 K2_2 ...",
    )
    ident.set_defaults(run=run, parser=ident)


def verdict_line(verdict: dict[str, Any]) -> str:
    """One line: the margin verdict, the worst parameter's margin use and its ratio range."""
    design = verdict["design"]
    if "weights" in design:
        w = design["weights"]
        what = f"LQ Q1={w['Q1']} Q2={w['Q2']} R={w['R']}"
    else:
        what = f"K={verdict['K']}"
    level = f"{100 * verdict['confidence']['level']:g} %"
    text = f"margins ({what}): {level} intervals {verdict['verdict']} the stability margins"
    worst = verdict["worst"]
    if worst is not None:
        row = verdict["parameters"][worst["parameter"]]
        use = "inf" if worst["margin_use"] is None else f"{100 * worst['margin_use']:.0f} %"
        lo, hi = row["ratio_range"]
        ratios = f"[{lo:.4g}, {'inf' if hi is None else format(hi, '.4g')}]"
        text += f"; worst {worst['parameter']}: ratios {ratios} use {use} of its margin"
    if verdict["outside"]:
        text += f"; outside: {', '.join(verdict['outside'])}"
    return text


def run(args: argparse.Namespace) -> int:
    fixed: dict[str, float] = {}
    for name, value in args.fixed:
        if name in fixed:
            raise ValueError(f"--fixed: {name} is given twice")
        fixed[name] = value
    filtering = Filtering(cutoff=args.cutoff, order=args.order, window=args.window, trim=args.trim)
    design_K = None
    if args.design_K is not None:
        if len(args.design_K) % 2:
            raise ValueError(f"--design-K takes two gains per joint (K1_i K2_i), got {len(args.design_K)}")
        design_K = [args.design_K[i : i + 2] for i in range(0, len(args.design_K), 2)]
    result = identify(
        args.files,
        model=args.model,
        fixed=fixed,
        validate=args.validate,
        filtering=filtering,
        bounds=not args.no_bounds,
        design_K=design_K,
        design_weights=args.design_weights,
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
    if result.margin_verdict is not None:
        print(f"  {verdict_line(result.margin_verdict)}")
    print(f"wrote {args.out}/identification.json, parameters.yaml and figures")
    return 0
