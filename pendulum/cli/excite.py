"""``pendulum excite --model M --out FILE.csv [...]``: an optimised excitation trajectory for a rig.

A finite Fourier series on each joint whose regressor is as well conditioned as IPOPT can make it
within the joint angle, velocity and torque limits (:func:`pendulum.studies.excitation.design_excitation`),
written as a CSV of q, qd, qdd and the feed-forward torque in the rig's column names, which the rig
plays and ``pendulum identify`` reads back. Progress (IPOPT iterations over all starts) on stderr.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pendulum.cli._shared import Progress
from pendulum.studies.excitation import (
    ANGLE_LIMIT,
    PRECISION_WEIGHT,
    VELOCITY_LIMIT,
    design_excitation,
    write_excitation,
)


def add_parser(subparsers: Any) -> None:
    """The ``excite`` subcommand on the CLI's subparsers."""
    excite = subparsers.add_parser(
        "excite",
        help="design an excitation trajectory for identification (CasADi/IPOPT)",
        description="Optimise a finite Fourier series on each joint to minimise the condition number of "
        "the model's regressor within angle, velocity and torque limits; write q, dq, ddq and the "
        "feed-forward torque as a CSV in the rig's columns (time, pos_meas<i>, vel_meas<i>, acc<i>, "
        "tau_con<i>, tau_meas<i>) that pendulum identify reads.",
    )
    excite.add_argument("--model", default="double_pendulum", help="the model (default double_pendulum)")
    excite.add_argument("--out", required=True, metavar="FILE.csv", help="the CSV to write")
    excite.add_argument("--harmonics", type=int, default=5, help="harmonics per joint (default 5)")
    excite.add_argument(
        "--base-frequency", type=float, default=0.1, metavar="HZ", help="f [Hz], period 1/f (default 0.1)"
    )
    excite.add_argument(
        "--duration", type=float, default=None, metavar="S", help="time the grid spans [s] (default 1/f)"
    )
    excite.add_argument(
        "--samples", type=int, default=200, help="grid points of the optimisation (default 200)"
    )
    excite.add_argument(
        "--rate", type=float, default=500.0, metavar="HZ", help="samples per second of the CSV (default 500)"
    )
    excite.add_argument(
        "--angle-limit",
        type=float,
        nargs="+",
        default=[ANGLE_LIMIT],
        metavar="RAD",
        help=f"|q_j - q_start_j| per joint or for all (default {ANGLE_LIMIT})",
    )
    excite.add_argument(
        "--velocity-limit",
        type=float,
        nargs="+",
        default=[VELOCITY_LIMIT],
        metavar="RAD_S",
        help=f"|dq_j| per joint or for all (default {VELOCITY_LIMIT})",
    )
    excite.add_argument(
        "--torque-limit",
        type=float,
        nargs="+",
        default=None,
        metavar="NM",
        help="|tau_j| per joint or for all (default the model's torque limits)",
    )
    excite.add_argument(
        "--limit-margin",
        type=float,
        default=0.05,
        help="the limits shrunk by this fraction on the grid, to hold between its points (default 0.05)",
    )
    excite.add_argument(
        "--precision-weight",
        type=float,
        default=PRECISION_WEIGHT,
        metavar="W",
        help="weight of the estimates' summed variance beside the condition number; 0: the condition "
        f"number alone (default {PRECISION_WEIGHT:g})",
    )
    excite.add_argument("--starts", type=int, default=3, help="random starts, the best kept (default 3)")
    excite.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    excite.add_argument(
        "--max-iterations", type=int, default=300, help="IPOPT iterations per start (default 300)"
    )
    excite.add_argument(
        "--fixed",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME=VALUE",
        help="the rig's known parameters, e.g. --fixed l1=0.3 l2=0.2 gr=6 (others: the model's defaults)",
    )
    excite.set_defaults(run=run, parser=excite)


def _one_or_all(values: list[float] | None) -> Any:
    return None if values is None else (values[0] if len(values) == 1 else values)


def run(args: argparse.Namespace) -> int:
    from pendulum.cli.identify import _assignment

    params: dict[str, float] = {}
    for text in args.fixed:
        try:
            name, value = _assignment(text)
        except argparse.ArgumentTypeError as error:
            raise ValueError(str(error)) from None
        if name in params:
            raise ValueError(f"--fixed: {name} is given twice")
        params[name] = value
    excitation = design_excitation(
        args.model,
        args.harmonics,
        base_frequency=args.base_frequency,
        duration=args.duration,
        samples=args.samples,
        angle_limit=_one_or_all(args.angle_limit),
        velocity_limit=_one_or_all(args.velocity_limit),
        torque_limit=_one_or_all(args.torque_limit),
        limit_margin=args.limit_margin,
        params=params or None,
        seed=args.seed,
        starts=args.starts,
        max_iterations=args.max_iterations,
        precision_weight=args.precision_weight,
        progress=Progress(sys.stderr, "excitation design (IPOPT iterations)", min_total=1),
    )
    path = write_excitation(excitation, args.out, rate=args.rate)
    e = excitation
    print(
        f"{e.model}: {e.a.shape[1]} harmonics at {e.base_frequency:g} Hz, condition number "
        f"{e.condition_number:.4g} (start {e.start_condition_number:.4g}), best of {len(e.starts)} starts"
    )
    for name, values in (
        ("|q - q_start|", abs(excitation.q - excitation.limits["q_start"]).max(axis=0)),
        ("|dq|", abs(excitation.dq).max(axis=0)),
        ("|tau|", abs(excitation.tau).max(axis=0)),
    ):
        print(f"  max {name}: [{', '.join(f'{v:.3f}' for v in values)}]")
    print(f"wrote {path}")
    return 0
