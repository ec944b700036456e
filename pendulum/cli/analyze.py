"""``pendulum analyze``: equilibria, their eigenvalues and classes; with gains, the closed loop's."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from pendulum.cli._shared import (
    PAPER,
    add_gains,
    add_model,
    add_params,
    gain_options,
    gains_json,
    mechanism_gains,
    paper_controller,
    param_values,
    pendulum_params,
    refuse_generic_params,
    refuse_pendulum_options,
    weights_json,
    write_output,
)
from pendulum.core.mechanism import mechanism
from pendulum.paper.analysis import (
    MAX_EQUILIBRIUM_INDEX,
    eigen_class,
    eigenvalues_text,
    equilibria,
)

MAX_EQUILIBRIA = 10_000


def run(args: argparse.Namespace) -> int:
    if args.ctrl_param or args.ctrl_params:  # analyze has no controller: they would be ignored
        raise ValueError("--ctrl-param and --ctrl-params are for simulate: analyze has no controller's model")
    if args.model != PAPER:
        return _analyze_mechanism(args)
    refuse_generic_params(args)
    params = pendulum_params(args, "", "params")
    if args.k_max < args.k_min:
        raise ValueError(f"--k-max must be >= --k-min, got k-min = {args.k_min}, k-max = {args.k_max}")
    if max(abs(args.k_min), abs(args.k_max)) > MAX_EQUILIBRIUM_INDEX:
        raise ValueError(
            f"--k-min and --k-max must be within +-{MAX_EQUILIBRIUM_INDEX} "
            "(beyond, k pi as a double is not an equilibrium)"
        )
    if args.k_max - args.k_min + 1 > MAX_EQUILIBRIA:
        raise ValueError(f"--k-min .. --k-max must span at most {MAX_EQUILIBRIA} equilibria")
    ks = list(range(args.k_min, args.k_max + 1))
    eqs = equilibria(params, ks)
    controller = paper_controller(args, params)
    data: dict[str, Any] = {"params": params.as_dict(), "equilibria": [e.to_dict() for e in eqs]}
    if controller is not None:
        eigenvalues = controller.error_eigenvalues()
        data["closed_loop"] = {
            "weights": weights_json(controller),
            "K": list(controller.K),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in eigenvalues],
            "eigen_class": eigen_class(eigenvalues),
        }
    # the keys every model's --json has: its name, each equilibrium's q, the gains of each joint
    data["model"] = PAPER
    for entry, e in zip(data["equilibria"], eqs):
        entry["q"] = [e.theta]
    if controller is not None:
        data["gains"] = gains_json(mechanism(PAPER), controller.K)
    if args.json is not None:
        write_output(args.json, json.dumps(data, indent=2, allow_nan=False) + "\n")
        if args.json == "-":
            return 0
    print(", ".join(f"{name} = {value:g}" for name, value in params.as_dict().items()))
    print(f"{'k':>4}  {'theta [rad]':>12}  {'trace T':>10}  {'det D':>10}  eigenvalues (eq. (11)) -> class")
    for e in eqs:
        # + 0.0 turns the -0.0 of b = 0 into 0.0
        print(
            f"{e.k:>4}  {e.theta:>12.6f}  {e.trace + 0.0:>10.4f}  {e.determinant:>10.4f}  "
            f"{eigenvalues_text(e.eigenvalues)} -> {e.kind}"
        )
    if controller is not None:
        closed = data["closed_loop"]
        print(
            f"closed loop: {controller.describe()}; eigenvalues (eq. (19)) "
            f"{eigenvalues_text(controller.error_eigenvalues())} ({closed['eigen_class']})"
        )
    return 0


def _analyze_mechanism(args: argparse.Namespace) -> int:
    model = mechanism(args.model)
    refuse_pendulum_options(args, model)
    if (args.k_min, args.k_max) != (-1, 2):
        raise ValueError(
            f"--k-min/--k-max are the pendulum's; {model.name}'s equilibria are its 2^n rest configurations"
        )
    params = param_values(args, model)
    rows = model.equilibria(params)
    data: dict[str, Any] = {
        "model": model.name,
        "params": {**model.defaults, **params},
        "equilibria": [
            {"q": list(e.q), "eigenvalues": [[z.real, z.imag] for z in e.eigenvalues], "class": e.kind}
            for e in rows
        ],
    }
    gains = None
    if gain_options(args) != (None, None):
        gains = mechanism_gains(args, model)
        data["closed_loop"] = {
            "K": gains.tolist(),
            "eigenvalues": [
                [[float(e.real), float(e.imag)] for e in row] for row in model.error_eigenvalues(gains)
            ],
        }
        data["gains"] = gains_json(model, gains)
    if args.json is not None:
        write_output(args.json, json.dumps(data, indent=2, allow_nan=False) + "\n")
        if args.json == "-":
            return 0
    print(f"{model.title}: " + ", ".join(f"{k} = {v:g}" for k, v in data["params"].items()))
    for e in rows:
        angles = ", ".join("0" if q == 0 else "pi" for q in e.q)
        print(f"q = ({angles}): {eigenvalues_text(np.array(e.eigenvalues))} -> {e.kind}")
    if gains is not None:
        for i, row in enumerate(model.error_eigenvalues(gains)):
            print(
                f"closed loop, joint {i + 1}: K = [{gains[i, 0]:.4f}, {gains[i, 1]:.4f}]; "
                f"eigenvalues (eq. (19)) {eigenvalues_text(row)}"
            )
    return 0


def add_parser(subparsers: Any) -> None:
    """``analyze`` on the ``pendulum`` subparsers."""
    ana = subparsers.add_parser(
        "analyze",
        help="equilibria, eigenvalues, classes; closed-loop eigenvalues",
        description="Equilibria (k pi, 0) (eq. (8)), the eigenvalues of their linearisation (eq. (10)-(11)) "
        "and their class; with gains, the closed-loop error eigenvalues (eq. (19)).",
    )
    add_model(ana)
    add_params(ana, "", "plant")
    ana.add_argument("--k-min", type=int, default=-1, metavar="K", help="first k (default -1)")
    ana.add_argument("--k-max", type=int, default=2, metavar="K", help="last k (default 2)")
    add_gains(ana, optional=True)
    ana.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="write JSON to FILE, or to stdout when FILE is omitted or '-'",
    )
    ana.set_defaults(run=run, parser=ana)  # parser: usage errors name the subcommand
