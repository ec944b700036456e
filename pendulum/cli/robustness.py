"""``pendulum robustness``: the tracking error over two model-error ratios, with the derived
stability boundary."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pendulum.cli._shared import (
    Progress,
    add_gains,
    add_model_choice,
    add_params,
    add_scheduler,
    figures,
    paper_controller,
    pendulum_params,
    refuse_model,
    scenario_from_args,
)
from pendulum.core._engine import METRIC_AFTER
from pendulum.paper import section4 as paper
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller  # section IV's first gain set


def run(args: argparse.Namespace) -> int:
    from pendulum.core._checks import positive_int
    from pendulum.core._outputs import check_file
    from pendulum.paper.figures import robustness_figure
    from pendulum.studies.robustness import MAX_AXIS, data_format, ratio_axis, robustness_map

    refuse_model(
        args,
        "the map is of the pendulum's parameter ratios (m, L, g, b) and its derived boundary a1 = 0, "
        f"a0 = 0 at rest; pendulum.studies.robustness.robustness_map takes no model, so {args.model} "
        "has no map (pendulum montecarlo --model draws its plants instead)",
    )
    figures.figure_format(args.out)  # every output is checked before the run
    outputs = [check_file("--out", args.out)]
    if args.data is not None:
        data_format(args.data)
        outputs.append(check_file("--data", args.data))
    plant = pendulum_params(args, "", "plant")
    controller = paper_controller(args, plant) or Controller.lq(*DEFAULT_WEIGHTS, plant)
    nx, ny = (positive_int(f"--n {axis}", value, MAX_AXIS) for axis, value in zip(("NX", "NY"), args.n))
    xs = ratio_axis(args.x, args.x_range, nx, "--x-range")
    ys = ratio_axis(args.y, args.y_range, ny, "--y-range")
    from pendulum.core.distributed import scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        result = robustness_map(
            controller.K,
            x=args.x,
            y=args.y,
            x_ratios=xs,
            y_ratios=ys,
            plant=plant,
            tolerance=args.tolerance,
            scenario=scenario_from_args(args),
            progress=Progress(sys.stderr, f"robustness map ({nx} x {ny})"),
            client=client,
        )
    for output in outputs:  # check_file allows a folder that does not exist yet
        output.parent.mkdir(parents=True, exist_ok=True)
    figures.save(robustness_figure(result, f"{controller.describe()}: rms tracking error"), args.out)
    written = [args.out]
    if args.data is not None:
        result.save(args.data)
        written.append(args.data)
    total = result.diverged.size
    stable = result.derived_stable
    tracked = ~result.diverged & ~result.lost_tracking
    print(
        f"{controller.describe()}: {nx} x {ny} map of {args.x}^/{args.x} in [{xs[0]:g}, {xs[-1]:g}] and "
        f"{args.y}^/{args.y} in [{ys[0]:g}, {ys[-1]:g}] over {result.scenario['t_final']:g} s: "
        f"{int(result.diverged.sum())} diverged, {int(result.lost_tracking.sum())} lost tracking "
        f"(max |e| after {result.scenario['metric_after']:g} s > {result.scenario['tolerance']:g} rad), "
        f"{int(tracked.sum())} tracked, of {total}; derived stable at rest (a1 > 0, a0 > 0): "
        f"{int(stable.sum())}, of which {int((stable & tracked).sum())} tracked; derived unstable: "
        f"{int((~stable).sum())}, of which {int((~stable & tracked).sum())} tracked."
    )
    print(f"wrote {', '.join(written)}")
    return 0


def add_parser(subparsers: Any) -> None:
    from pendulum.studies.robustness import DEFAULT_RANGES, DEFAULT_SIZE, NAMES

    rob = subparsers.add_parser(
        "robustness",
        help="map the tracking error over two model-error ratios, with the derived stability boundary",
        description="Simulate the closed loop on the batch engine over a grid of two ratios p^/p of the "
        "controller's model to the plant (default m^/m and b^/b, 256 x 256) over the paper's scenario "
        "(x0 = 0, the paper's reference, 10 s, dt = 1 ms); draw the rms tracking error (log scale), mark "
        "diverged runs and lost tracking (max |e| after --metric-after above --tolerance, default the "
        "reference's amplitude 0.1 rad), and draw the derived boundary a1 = 0, a0 = 0 of the loop "
        "linearised at rest over it.",
    )
    add_model_choice(rob, "the map is of the pendulum's parameters only")
    add_gains(rob, optional=False)
    add_params(rob, "", "plant")
    axes = rob.add_argument_group("map")
    ranges = ", ".join(f"{n}: {lo:g} .. {hi:g}" for n, (lo, hi) in DEFAULT_RANGES.items())
    axes.add_argument("--x", choices=NAMES, default="m", help="the parameter of the x axis (default m)")
    axes.add_argument("--y", choices=NAMES, default="b", help="the parameter of the y axis (default b)")
    for axis in ("x", "y"):
        axes.add_argument(
            f"--{axis}-range",
            type=float,
            nargs=2,
            metavar=("LO", "HI"),
            help=f"ratios p^/p of the {axis} axis (default by parameter: {ranges})",
        )
    axes.add_argument(
        "--n",
        type=int,
        nargs=2,
        default=list(DEFAULT_SIZE),
        metavar=("NX", "NY"),
        help="points along x and y (default 256 256)",
    )
    timing = rob.add_argument_group("run")
    timing.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="duration [s] (default 10)"
    )
    timing.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    timing.add_argument(
        "--metric-after",
        type=float,
        metavar="S",
        help=f"max |e| counts from this time [s] (default min({METRIC_AFTER:g}, --t-final))",
    )
    timing.add_argument(
        "--tolerance",
        type=float,
        metavar="RAD",
        help="lost tracking: max |e| after --metric-after above this [rad] "
        "(default the reference's amplitude)",
    )
    timing.add_argument("--threads", type=int, metavar="N", help="worker threads (default: all cores)")
    add_scheduler(timing)
    out = rob.add_argument_group("output")
    out.add_argument(
        "--out",
        default="robustness.png",
        metavar="FILE",
        help="the map, .png or .svg (default robustness.png)",
    )
    out.add_argument("--data", metavar="FILE", help="the map's data, .json or .npz")
    rob.set_defaults(run=run, parser=rob)  # parser: usage errors name the subcommand
