"""``pendulum montecarlo``: a Monte Carlo over plant parameters, the controller fixed."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from pendulum.cli._shared import (
    PAPER,
    Progress,
    add_gains,
    add_param_files,
    add_scheduler,
    figures,
    file_values,
    gain_options,
    name_values,
    param_values,
    scenario_from_args,
)
from pendulum.core._outputs import write_text
from pendulum.core.mechanism import mechanism, mechanisms
from pendulum.paper.control import DEFAULT_WEIGHTS  # section IV's first gain set

#: The files of one ``montecarlo`` run in its --out folder: replaced as one set.
MONTE_CARLO_FILES = frozenset({"montecarlo.json", "montecarlo.png", "montecarlo.npz"})


def _sample_count(text: str) -> int:
    """--n as an integer; 1e6 and 1_000_000 are read too (a whole number written as a float)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid sample count: {text!r}") from None
    if not (math.isfinite(value) and value.is_integer()):
        raise argparse.ArgumentTypeError(f"the sample count must be a whole number, got {text!r}")
    return int(value)


def run(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_folder, replaced_set
    from pendulum.studies.montecarlo import Distribution, monte_carlo, parse_distribution

    def distribution(option: str, name: str, text: str) -> Distribution:
        return parse_distribution(text, f"{option} {name}")

    model = mechanism(args.model)
    names = model.parameter_names
    dists = name_values("--param", args.param, names, distribution, "DIST")
    ctrl = param_values(args, model, controller=True)
    fixed, weights = gain_options(args)
    gains: dict[str, Any] = (
        {"K": [list(fixed)] * model.dof}
        if fixed is not None
        else dict(zip(("Q1", "Q2", "R"), weights or DEFAULT_WEIGHTS))
    )
    out = check_folder("--out", args.out)  # before the run, not after it
    from pendulum.core.distributed import scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        result = monte_carlo(
            args.n,
            dists,
            model=model.name,
            controller=ctrl,
            plant=file_values(args, model.name, controller=False),
            tolerance=args.tolerance,
            scenario=scenario_from_args(args, model.dof),
            progress=Progress(sys.stderr, "monte carlo"),
            client=client,
            **gains,
        )
    data = result.to_dict()
    files = ["montecarlo.json", "montecarlo.png", *(["montecarlo.npz"] if args.npz else [])]
    # one set: a montecarlo.npz of an earlier run would not describe these samples, so it goes
    with replaced_set(out, MONTE_CARLO_FILES) as staging:
        write_text(staging / files[0], json.dumps(data, indent=2, allow_nan=False) + "\n")
        figures.save(figures.montecarlo_figure(result), staging / files[1])
        if args.npz:
            result.save_npz(staging / files[2])
    written = [out / name for name in files]
    varied = ", ".join(f"{name} ~ {d.text()}" for name, d in result.distributions.items()) or "none"
    K = "; ".join(f"{k1:.4g}, {k2:.4g}" for k1, k2 in result.K)
    print(
        f"monte carlo: {len(result)} samples of {result.model}, seed {result.seed}; varied: {varied}; "
        f"K = [{K}]; T = {args.t_final:g} s, dt = {args.dt:g} s"
    )
    for name, stats in data["metrics"].items():
        p = stats["percentiles"]
        if stats["count"] == 0:
            print(f"  {name}: no sample without divergence")
            continue
        print(
            f"  {name} [{stats['unit']}] over {stats['count']} samples: mean {stats['mean']:.4g}, "
            f"p5 {p['5']:.4g}, p50 {p['50']:.4g}, p95 {p['95']:.4g}, p99 {p['99']:.4g}"
        )
    counts = data["counts"]
    print(
        f"  lost tracking: {result.fraction_lost:.2%} ({counts['lost']} of {counts['samples']}: "
        f"{counts['diverged']} diverged, {counts['lost'] - counts['diverged']} with max |e| after "
        f"{result.metric_after:g} s > {result.tolerance:g} rad)"
    )
    print(f"wrote {', '.join(str(path) for path in written)}")
    return 0


def add_parser(subparsers: Any) -> None:
    from pendulum.studies import montecarlo

    mc = subparsers.add_parser(
        "montecarlo",
        help="Monte Carlo over plant parameters, the controller fixed",
        description="Draw N plant parameter sets (--param NAME=uniform:LO:HI or NAME=normal:MEAN:STD; "
        "a normal is truncated to the parameter's physical range by rejection; parameters not given stay "
        "nominal), simulate each under one controller whose model is nominal (or --ctrl-param) on the "
        "paper's scenario (x0 = 0, its reference, 5 s), and write the distributions of the rms error, "
        "max |tau| and the fraction that lost tracking (diverged, or max |e| after --metric-after above "
        "--tolerance) to DIR/montecarlo.json and DIR/montecarlo.png.",
    )
    mc.add_argument(
        "--n",
        required=True,
        type=_sample_count,
        metavar="N",
        help=f"samples, 1 .. {montecarlo.MAX_SAMPLES:.0e} (1e6 is read as 1000000)",
    )
    mc.add_argument(
        "--model", default=PAPER, choices=mechanisms(), help="the generated model (default pendulum)"
    )
    mc.add_argument(
        "--param",
        action="append",
        metavar="NAME=DIST",
        help="a plant parameter's distribution, uniform:LO:HI or normal:MEAN:STD (repeatable)",
    )
    mc.add_argument(
        "--ctrl-param",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter of the controller's model (default nominal; repeatable)",
    )
    add_param_files(mc)  # --params: the nominal plant, whose parameters not drawn keep their value
    mc.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the samples (default 0)")
    add_gains(mc, optional=False)
    timing = mc.add_argument_group("run")
    timing.add_argument(
        "--x0", type=float, nargs="+", metavar="X", help="initial state, 2 values per joint (default rest)"
    )
    timing.add_argument(
        "--t-final", type=float, default=montecarlo.T_FINAL, metavar="S", help="horizon [s] (default 5)"
    )
    timing.add_argument(
        "--dt", type=float, default=montecarlo.DT, metavar="S", help="RK4 step [s] (default 0.001)"
    )
    timing.add_argument(
        "--metric-after",
        type=float,
        metavar="S",
        help="max |e| counts from this time [s] (default --t-final / 2)",
    )
    timing.add_argument(
        "--tolerance",
        type=float,
        default=montecarlo.TOLERANCE,
        metavar="RAD",
        help="lost tracking: max |e| after --metric-after above this [rad] (default "
        f"{montecarlo.TOLERANCE:g}, half the reference's amplitude)",
    )
    timing.add_argument("--threads", type=int, metavar="T", help="worker threads (default: all cores)")
    add_scheduler(timing)
    out = mc.add_argument_group("output")
    out.add_argument(
        "--out", default="out", metavar="DIR", help="output folder, created if missing (default out)"
    )
    out.add_argument(
        "--npz",
        action="store_true",
        help="also write every sample to DIR/montecarlo.npz (without it, an earlier run's "
        "montecarlo.npz is removed: DIR's montecarlo files are replaced as one set)",
    )
    mc.set_defaults(run=run, parser=mc)  # parser: usage errors name the subcommand
