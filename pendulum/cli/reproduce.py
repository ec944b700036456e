"""``pendulum reproduce``: simulate section IV and write its figures, report.md and report.json."""

from __future__ import annotations

import argparse
from typing import Any

from pendulum.cli._shared import (
    add_model_choice,
    figures,
    refuse_model,
)
from pendulum.paper import section4 as paper


def run(args: argparse.Namespace) -> int:
    from pendulum.paper.report import reproduce

    refuse_model(
        args, f"section IV is the paper's pendulum; {args.model} has no paper (simulate --model runs it)"
    )

    reproduce(args.out, x0=tuple(args.x0), t_final=args.t_final, dt=args.dt, formats=args.formats)
    return 0


def add_parser(subparsers: Any) -> None:
    """``reproduce`` on the ``pendulum`` subparsers."""
    rep = subparsers.add_parser(
        "reproduce",
        help="simulate section IV, write its figures, report.md and report.json",
        description="Simulate the paper's two gain sets (Q1=Q2=20, R=1 and Q1=Q2=5, R=10) on the paper's "
        "parameters and reference, write Fig. 2, 4, 5, torque and error figures, report.md and report.json.",
    )
    add_model_choice(rep, "section IV is the pendulum's only")
    rep.add_argument(
        "--out", default="out", metavar="DIR", help="output folder, created if missing (default out)"
    )
    rep.add_argument(
        "--x0",
        type=float,
        nargs=2,
        default=paper.X0,
        metavar=("THETA", "DTHETA"),
        help="initial state [rad, rad/s]; the paper states none (default 0 0)",
    )
    rep.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="duration [s] (default 10)"
    )
    rep.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    rep.add_argument(
        "--formats",
        nargs="+",
        choices=sorted(figures.FORMATS.values()),
        default=["png", "svg"],
        help="figure formats (default png svg)",
    )
    rep.set_defaults(run=run, parser=rep)  # parser: usage errors name the subcommand
