"""``pendulum benchmark``: the double-pendulum rig's benchmark of the swing-up controller.

Writes into --out: ``benchmark.json`` (performance, robustness, what was run), the nominal run as
``sim_swingup.csv`` with the rig's column names, ``timeseries.png``, ``swingup.gif`` and, with the
robustness sets, ``robustness.png``.

With ``--tune`` the controller's knobs are first tuned for the scores
(:func:`pendulum.tune_benchmark`), the tuning written as ``tuning.json`` beside the benchmark of
the tuned controller; ``--tuned FILE`` benchmarks a saved tuning's controller. Ctrl-C during a
tuning writes the best so far to ``tuning.json`` (marked interrupted), no benchmark, exit 130.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pendulum._version import __version__
from pendulum.core._outputs import atomic_write, replaced_set

#: the columns of the rig's own simulation CSV
CSV_COLUMNS = ("time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2", "tau_con1", "tau_con2")
#: the files of one benchmark in --out, written as one set
BENCHMARK_FILES = ("benchmark.json", "sim_swingup.csv", "timeseries.png", "swingup.gif", "robustness.png")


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


def objective_value(text: str) -> str | float:
    """``--objective``: robustness, performance or a weight w in [0, 1] of the mix."""
    if text in ("robustness", "performance"):
        return text
    try:
        weight = float(text)
    except ValueError:
        weight = math.nan
    if not 0 <= weight <= 1:
        raise ValueError(f"--objective must be robustness, performance or a weight in [0, 1], got {text!r}")
    return weight


class _TuningProgress(_StageProgress):
    """``progress(evaluation, budget, best)`` of a tuning as the stage line."""

    def evaluation(self, done: int, total: int, best: float) -> None:
        self(f"tuning {done}/{total}, best {best:.4f}", done, total)


def _tuned(args: argparse.Namespace, out: Path) -> Any:
    """The tuning of --tune (written to out/tuning.json) or of --tuned FILE, else None."""
    from pendulum.studies import benchmark_tuning as bt

    if args.tuned is not None:
        tuning = bt.load_benchmark_tuning(args.tuned)
        if tuning.model != args.model:
            raise ValueError(f"--tuned: {args.tuned!r} is a tuning of {tuning.model}, not of {args.model}")
        return tuning
    if not args.tune:
        return None
    progress = _TuningProgress()
    try:
        tuning = bt.tune_benchmark(
            args.model,
            objective=objective_value(args.objective),
            performance_floor=args.performance_floor,
            budget=args.budget,
            seed=args.seed,
            progress=progress.evaluation,
        )
    finally:
        progress.close()
    out.mkdir(parents=True, exist_ok=True)
    tuning.save(out / "tuning.json")
    if tuning.interrupted:
        print(
            f"interrupted after {len(tuning.history)} evaluations: wrote the best so far to "
            f"{out / 'tuning.json'}, no benchmark",
            file=sys.stderr,
        )
        raise KeyboardInterrupt
    return tuning


def run(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_file
    from pendulum.studies.benchmark import MODELS, run_benchmark

    if args.model not in MODELS:
        raise ValueError(f"--model must be one of {', '.join(MODELS)}, got {args.model!r}")
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.tune and args.tuned is not None:
        raise ValueError("--tune and --tuned exclude each other: tune anew, or benchmark a saved tuning")
    if not args.tune and (
        args.budget is not None or args.objective is not None or args.performance_floor is not None
    ):
        raise ValueError("--budget, --objective and --performance-floor need --tune")
    if args.tune:
        args.budget = 60 if args.budget is None else args.budget
        args.objective = "robustness" if args.objective is None else args.objective
        objective_value(args.objective)
        if args.budget < 1:
            raise ValueError(f"--budget must be an integer >= 1, got {args.budget}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out must be a directory, got the file {args.out!r}")
    for name in BENCHMARK_FILES + (("tuning.json",) if args.tune else ()):
        check_file("--out", str(out / name))
    tuning = _tuned(args, out)
    progress = _StageProgress()
    try:
        result = run_benchmark(
            args.model,
            controller=None if tuning is None else tuning.controller(),
            seed=args.seed,
            robustness=not args.no_robustness,
            progress=progress,
        )
    finally:
        progress.close()
    if tuning is not None:
        result.settings["tuning"] = {
            "file": str(out / "tuning.json") if args.tune else str(args.tuned),
            "knobs": tuning.knobs,
            "objective": tuning.objective,
        }
    from pendulum.paper import benchmark_figures as figures

    # one set, swapped in whole: a robustness.png of an earlier run never stands beside a benchmark
    # run without the robustness sets (tuning.json, written first so that Ctrl-C keeps it, is apart)
    with replaced_set(out, BENCHMARK_FILES) as staging:
        with atomic_write(staging / "benchmark.json") as handle:
            json.dump(report(result), handle, indent=2, allow_nan=False)
            handle.write("\n")
        with atomic_write(staging / "sim_swingup.csv", newline="") as handle:
            handle.write(csv_text(result.nominal, result.model))
        figures.swingup_figure(result, staging / "timeseries.png")
        figures.swingup_animation(result, staging / "swingup.gif")
        if result.robustness is not None:
            figures.robustness_figure(result.robustness, result.model, staging / "robustness.png")
    perf = result.performance
    line = f"{result.model}: performance {perf.score:.3f} (swing-up {perf.swingup_time:.3f} s)"
    if result.robustness is not None:
        rob = result.robustness
        line += f", robustness {rob.score:.3f} ({rob.seconds:.1f} s)"
    if tuning is not None:
        line += f" [tuned: {tuning.objective}, {len(tuning.history)} evaluations]"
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
    bench.add_argument(
        "--tune",
        action="store_true",
        help="first tune the controller's knobs for the scores; writes tuning.json beside the benchmark",
    )
    bench.add_argument(
        "--budget",
        type=int,
        default=None,
        metavar="N",
        help="--tune: the evaluations (default 60, ~1-5 s each)",
    )
    bench.add_argument(
        "--objective",
        default=None,
        metavar="OBJ",
        help="--tune: robustness (default; with the performance floor), performance, or a weight w in "
        "[0, 1] of w*performance + (1-w)*robustness",
    )
    bench.add_argument(
        "--performance-floor",
        type=float,
        default=None,
        metavar="P",
        help="--tune --objective robustness: the nominal performance score to keep (default the "
        "leaderboard's best: acrobot 0.655, pendubot 0.682)",
    )
    bench.add_argument(
        "--tuned", default=None, metavar="FILE", help="benchmark the controller of a saved tuning.json"
    )
    bench.set_defaults(run=run, parser=bench)
