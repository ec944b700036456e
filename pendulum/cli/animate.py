"""``pendulum animate``: a planar mechanism's closed loop as a GIF."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from pendulum.cli._shared import (
    add_effects,
    add_gains,
    add_model,
    add_run,
    figures,
    mechanism_run,
    refuse_pendulum_options,
)
from pendulum.core.mechanism import mechanism


def run(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_file
    from pendulum.paper.animation import frame_indices

    model = mechanism(args.model)
    refuse_pendulum_options(args, model)
    if not args.out.lower().endswith(".gif"):
        raise ValueError(f"--out must be a .gif file, got {args.out!r}")
    check_file("--out", args.out)
    if (
        math.isfinite(args.t_final) and args.t_final > 0
    ):  # frames sized before the run; simulate checks t_final
        frame_indices(np.array([0.0, args.t_final]), args.fps, args.speed)
    try:
        import PIL  # noqa: F401  (a dependency of matplotlib, so normally there)
    except ImportError:
        raise ValueError(
            "animate writes the GIF with Pillow, which is not installed: pip install pillow"
        ) from None
    result, K, plant, _ = mechanism_run(args, model)
    title = f"{model.title}\nK = {K.round(3).tolist()}"
    path = figures.animate(
        result, model, args.out, params=plant, fps=args.fps, speed=args.speed, dpi=args.dpi, title=title
    )
    frames = len(frame_indices(result.t, args.fps, args.speed))
    print(f"{model.name}: {frames} frames at {args.fps:g} fps over t = 0 .. {result.t[-1]:g} s; wrote {path}")
    return 0


def add_parser(subparsers: Any) -> None:
    """``animate``: simulate --model's run options, and the GIF's."""
    anim = subparsers.add_parser(
        "animate",
        help="animate a planar mechanism's closed loop as a GIF",
        description="Simulate the closed loop as 'simulate --model' does and draw each link from the joint "
        "angles and the link lengths (L, or L1 .. Ln), the reference pose dashed, into a GIF.",
    )
    add_model(anim)
    add_gains(anim, optional=False)
    add_run(anim)
    gif = anim.add_argument_group("animation")
    gif.add_argument("--out", required=True, metavar="FILE", help="the GIF to write (.gif)")
    gif.add_argument(
        "--fps", type=float, default=25.0, metavar="N", help="frames per second, 0 < N <= 50 (default 25)"
    )
    gif.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="simulated seconds per second shown (default 1)"
    )
    gif.add_argument(
        "--dpi", type=int, default=80, metavar="N", help="pixels per inch of the 4 in frame (default 80)"
    )
    add_effects(anim)
    anim.set_defaults(run=run, parser=anim)  # parser: usage errors name the subcommand
