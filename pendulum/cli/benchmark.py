"""``pendulum benchmark``: the double-pendulum rig's benchmark of the swing-up controller.

Writes into --out: ``benchmark.json`` (performance, robustness, what was run), the nominal run as
``sim_swingup.csv`` with the rig's column names, ``timeseries.png``, ``swingup.gif`` and, with the
robustness sets, ``robustness.png``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pendulum._version import __version__
from pendulum.core._outputs import atomic_write

#: the columns of the rig's own simulation CSV
CSV_COLUMNS = ("time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2", "tau_con1", "tau_con2")


class _StageProgress:
    """``progress(stage, done, total)`` as one line on a terminal's stderr, nothing otherwise."""

    def __init__(self) -> None:
        self._stream = sys.stderr
        self._enabled = self._stream.isatty()
        self._width = 0
        self._last: tuple[str | None, int] = (None, -1)

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self._enabled:
            return
        percent = int(100 * done / total) if total else 100
        if (stage, percent) == self._last:
            return
        self._last = (stage, percent)
        text = f"benchmark: {stage} {percent:3d} %"
        self._stream.write("\r" + text.ljust(self._width))
        self._stream.flush()
        self._width = max(self._width, len(text))

    def close(self) -> None:
        if self._enabled and self._width:
            self._stream.write("\r" + " " * self._width + "\r")
            self._stream.flush()


def csv_text(run: Any, model: str) -> str:
    """The nominal run in the rig's CSV columns (joint torques, zero at the passive joint)."""
    from pendulum.studies.swing_up import joint_torques

    torques = joint_torques(model, run.tau)
    table = np.column_stack([run.t, run.q, run.dq, torques])
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    writer.writerows([[repr(float(v)) for v in row] for row in table])
    return buffer.getvalue()


def report(result: Any) -> dict[str, Any]:
    """``benchmark.json``'s content."""
    import importlib.metadata

    data: dict[str, Any] = {
        "model": result.model,
        "performance": result.performance.as_dict(),
        "robustness": None if result.robustness is None else result.robustness.as_dict(),
        "seed": result.seed,
        "settings": result.settings,
        "versions": {
            "pendulum": __version__,
            "numpy": np.__version__,
            "scipy": importlib.metadata.version("scipy"),
            "casadi": importlib.metadata.version("casadi"),
        },
    }
    if result.robustness is not None:
        data["robustness_runs"] = {
            c: {
                "runs": len(ok),
                "succeeded": int(np.count_nonzero(ok)),
                "diverged": result.robustness.diverged[c],
            }
            for c, ok in result.robustness.successes.items()
        }
        data["robustness_seconds"] = result.robustness.seconds
    return data


def run(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_file
    from pendulum.studies.benchmark import MODELS, run_benchmark

    if args.model not in MODELS:
        raise ValueError(f"--model must be one of {', '.join(MODELS)}, got {args.model!r}")
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out must be a directory, got the file {args.out!r}")
    names = ["benchmark.json", "sim_swingup.csv", "timeseries.png", "swingup.gif", "robustness.png"]
    for name in names:
        check_file("--out", str(out / name))
    progress = _StageProgress()
    try:
        result = run_benchmark(
            args.model, seed=args.seed, robustness=not args.no_robustness, progress=progress
        )
    finally:
        progress.close()
    from pendulum.paper import benchmark_figures as figures

    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "benchmark.json") as handle:
        json.dump(report(result), handle, indent=2, allow_nan=True)
        handle.write("\n")
    with atomic_write(out / "sim_swingup.csv", newline="") as handle:
        handle.write(csv_text(result.nominal, result.model))
    figures.swingup_figure(result, out / "timeseries.png")
    figures.swingup_animation(result, out / "swingup.gif")
    if result.robustness is not None:
        figures.robustness_figure(result.robustness, result.model, out / "robustness.png")
    perf = result.performance
    line = f"{result.model}: performance {perf.score:.3f} (swing-up {perf.swingup_time:.3f} s)"
    if result.robustness is not None:
        rob = result.robustness
        line += f", robustness {rob.score:.3f} ({rob.seconds:.1f} s)"
    print(f"{line}; wrote {out}")
    return 0


def add_parser(subparsers: Any) -> None:
    """``benchmark``: the rig's benchmark (performance and robustness) of the swing-up controller."""
    bench = subparsers.add_parser(
        "benchmark",
        help="the double-pendulum rig's benchmark of the swing-up controller",
        description="Swing up the rig's acrobot or pendubot with the TVLQR + LQR controller and score it "
        "as the rig's leaderboard does: the nominal run's performance criteria and RealAI score, and the "
        "six robustness sets on the batch engine. Writes benchmark.json, sim_swingup.csv, timeseries.png, "
        "swingup.gif and robustness.png into --out.",
    )
    bench.add_argument("--model", required=True, metavar="NAME", help="acrobot or pendubot")
    bench.add_argument("--out", required=True, metavar="DIR", help="the folder to write (made if missing)")
    bench.add_argument(
        "--seed", type=int, default=0, metavar="S", help="the robustness sets' seed (default 0)"
    )
    bench.add_argument(
        "--no-robustness", action="store_true", help="only the nominal run (no robustness sets)"
    )
    bench.set_defaults(run=run, parser=bench)
