"""``pendulum phase-portrait``: Fig. 2, the open-loop phase portrait."""

from __future__ import annotations

import argparse
import math
from typing import Any

from pendulum.cli._shared import (
    add_model_choice,
    add_params,
    figures,
    pendulum_params,
    refuse_model,
)
from pendulum.core.mechanism import mechanism


def run(args: argparse.Namespace) -> int:
    dof = mechanism(args.model).dof
    if dof != 1:
        raise ValueError(
            f"phase-portrait: the phase portrait is of one-coordinate models; {args.model} has {dof}"
        )
    # the figure draws the pendulum's closed-form drift and equilibria (k pi, 0) of m, L, g, b
    refuse_model(
        args, f"the phase portrait is drawn from the pendulum's m, L, g, b; {args.model} has other parameters"
    )
    figures.figure_format(args.out)
    params = pendulum_params(args, "", "params")
    fig = figures.phase_portrait_figure(params, tuple(args.theta_range), tuple(args.dtheta_range))
    figures.save(fig, args.out)
    print(f"wrote {args.out}")
    return 0


def add_parser(subparsers: Any) -> None:
    """``phase-portrait`` on the ``pendulum`` subparsers."""
    pp = subparsers.add_parser(
        "phase-portrait",
        help="draw Fig. 2, the open-loop phase portrait",
        description="Streamlines of the open-loop drift f(x) (eq. (7), u = 0) with the equilibria by class.",
    )
    add_model_choice(pp, "the phase portrait is of the one-coordinate pendulum only")
    pp.add_argument("--out", required=True, metavar="FILE", help="output file, .png or .svg")
    add_params(pp, "", "plant")
    pp.add_argument(
        "--theta-range",
        type=float,
        nargs=2,
        default=(-2.25 * math.pi, 2.25 * math.pi),
        metavar=("LO", "HI"),
        help="theta axis [rad] (default -2.25 pi .. 2.25 pi)",
    )
    pp.add_argument(
        "--dtheta-range",
        "--omega-range",  # the old name, kept for compatibility
        dest="dtheta_range",
        type=float,
        nargs=2,
        default=(-20.0, 20.0),
        metavar=("LO", "HI"),
        help="dtheta axis [rad/s] (default -20 .. 20; --omega-range is its old name)",
    )
    pp.set_defaults(run=run, parser=pp)  # parser: usage errors name the subcommand
