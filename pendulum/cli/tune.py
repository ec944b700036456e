"""``pendulum tune``: the LQ weights that minimise tracking error against torque (IPOPT)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from pendulum.cli._shared import (
    PAPER,
    PROG,
    assignments,
    scenario_from_args,
    write_output,
)
from pendulum.core.mechanism import mechanism, mechanisms
from pendulum.paper import section4 as paper


def _weights_text(cost: Any) -> str:
    q1 = ", ".join(f"{v:.6g}" for v in cost.Q1)
    q2 = ", ".join(f"{v:.6g}" for v in cost.Q2)
    K = "; ".join(f"{k1:.6g}, {k2:.6g}" for k1, k2 in cost.K)
    return f"Q1/R = [{q1}], Q2/R = [{q2}] (R = 1), K = [{K}]"


def _cost_text(cost: Any, w: float) -> str:
    return f"J = {cost.J:.9g} = tracking {cost.tracking_cost:.9g} + {w:g} * torque {cost.torque_cost:.9g}"


def _tune_plants(args: argparse.Namespace) -> list[dict[str, float]] | None:
    """``--plant m=0.12,b=0.01`` (repeatable): the robust set, each plant its own --plant."""
    if not args.plant:
        return None
    names = mechanism(args.model).parameter_names
    return [assignments("--plant", item.split(","), names) for item in args.plant]


def _plant_text(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


def run(args: argparse.Namespace) -> int:
    from pendulum.studies.tuning import TuningFailed, torque_weight_value, tune_weights

    w = torque_weight_value(args.torque_weight)
    plants = _tune_plants(args)
    # a line on a terminal when the tuning is long (10^5 steps and more: ~1.5 s and up)
    shown = sys.stderr.isatty() and args.t_final >= 1e5 * args.dt

    def progress(done: int) -> None:
        sys.stderr.write(f"\rtune: IPOPT iteration {done}")
        sys.stderr.flush()

    try:
        result = tune_weights(
            w,
            model=args.model,
            scenario=scenario_from_args(args),
            plants=plants,
            progress=progress if shown else None,
        )
    except TuningFailed as failure:  # not a usage error: 1, the run's failure
        print(f"{PROG}: error: {failure}", file=sys.stderr)
        return 1
    finally:
        if shown:
            sys.stderr.write("\r" + " " * 40 + "\r")
    s = result.scenario
    robust = len(s.plants) > 1
    plant_text = (
        f"the mean J over {len(s.plants)} plants ({'; '.join(args.plant)}), the controller's model nominal"
        if robust
        else "nominal model"
        if plants is None
        else f"plant {args.plant[0]}, the controller's model nominal"
    )
    bounds = f"; bound active: {'; '.join(result.active_bounds)}" if result.active_bounds else ""
    lines = [
        f"scenario: {s.model}, x0 = 0, T = {s.t_final:g} s, dt = {s.dt:g} s, the paper's reference, "
        f"{plant_text}; J = (1/T) int e^2 dt + w (1/T) int tau^2 dt, w = {w:g}",
        f"optimum: {_weights_text(result)}",
        f"  {_cost_text(result, w)}",
        f"  IPOPT {result.status}, {result.iterations} iterations, {result.seconds:.2f} s{bounds}",
    ]
    if robust:
        lines.append(f"  J on each plant: [{_plant_text(result.optimum.plant_J)}]")
    for i, (cost, gain_set) in enumerate(zip(result.paper, paper.GAIN_SETS), start=1):
        lines.append(f"paper set {i} ({gain_set.weights_label()}): {_weights_text(cost)}")
        lines.append(f"  {_cost_text(cost, w)}")
        if robust:
            lines.append(f"  J on each plant: [{_plant_text(cost.plant_J)}]")
    if args.json:
        write_output(args.json, json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n")
    if args.json != "-":  # stdout holds the JSON alone, as for simulate and analyze
        print("\n".join(lines))
    return 0


def add_parser(subparsers: Any) -> None:
    """``tune`` on the ``pendulum`` subparsers."""
    tune = subparsers.add_parser(
        "tune",
        help="tune the LQ weights for tracking error against torque",
        description="Minimise J = (1/T) int e^2 dt + w (1/T) int tau^2 dt over Q1/R and Q2/R per joint "
        "(R = 1: K depends on the ratios only) by IPOPT with exact gradients through the CasADi rollout, "
        "on x0 = 0, the paper's reference and the nominal model; print the optimum and the paper's two "
        "gain sets on the same scenario. T / dt is at most 10^6 steps; exit code 1 when IPOPT finds no "
        "optimum.",
    )
    tune.add_argument(
        "--torque-weight", required=True, type=float, metavar="W", help="w > 0, the weight of the torque term"
    )
    tune.add_argument(
        "--model", default=PAPER, choices=mechanisms(), help="the generated model (default pendulum)"
    )
    tune.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="horizon T [s] (default 10)"
    )
    tune.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    tune.add_argument(
        "--plant",
        action="append",
        metavar="NAME=VALUE[,NAME=VALUE]",
        help="a plant of the robust set (repeat for each; missing names nominal): minimise the mean J "
        "over them, the controller's model staying nominal (e.g. --plant m=0.12 --plant m=0.08)",
    )
    tune.add_argument("--json", metavar="FILE", help="write the result as JSON ('-': stdout)")
    tune.set_defaults(run=run, parser=tune)  # parser: usage errors name the subcommand
