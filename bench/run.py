"""`make bench`: the project's engines against the engines a user would otherwise pick.

    python bench/run.py                 # about 5 minutes on 2 cores
    python bench/run.py --quick         # smaller N and fewer repeats, to try the script
    python bench/run.py --only points   # the point API alone (bench/points.py), ~10 s

Everything runs in this one process (the memory figure in a child, so that it is the child's
own peak). Each figure is the median of --repeats (>= 5) runs after one untimed warm-up, and
every comparison is a ratio of figures taken in this run: the machines are shared and noisy.

Workload: the paper's closed loop, gain set 1 (Q1 = Q2 = 20, R = 1), its reference, x0 = 0,
10 s. Rows at N = 1e5 integrate 1 s instead (their "t_final" says so): the cost per step does
not depend on the horizon, and 1e9 steps per run would make the bench take an hour.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import points  # noqa: E402

import baselines as bl  # noqa: E402
import pendulum  # noqa: E402
from pendulum._engine import build_info  # noqa: E402

K_SET1 = pendulum.lq_gains(20.0, 20.0, 1.0)
T_FINAL = 10.0
LONG_N_T_FINAL = 1.0
Runner = Callable[[np.ndarray, float, float], np.ndarray]  # (x0 (N, 2), dt, t_final) -> final (N, 2)


@dataclass
class Row:
    engine: str
    threads: int
    N: int
    ns_per_step: float | None
    us_per_trajectory: float | None
    dt: float | None
    t_final: float
    final_theta_error: float
    median_s: float
    repeats: int


def batch_runner(threads: int) -> Runner:
    def run(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
        return pendulum.simulate_batch(x0, K=K_SET1, t_final=t_final, dt=dt, threads=threads).final_state

    return run


def simulate_runner(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
    result = pendulum.simulate(pendulum.Controller(tuple(K_SET1)), x0=x0[0], t_final=t_final, dt=dt)
    return np.array([[result.theta[-1], result.dtheta[-1]]])


def baseline_runner(name: str) -> Runner:
    engine = bl.ENGINES[name]

    def run(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
        return engine(x0, dt, t_final, bl.DEFAULT_PROBLEM)

    return run


@dataclass(frozen=True)
class Cell:
    engine: str
    run: Runner
    threads: int
    n: int


def measure_together(
    cells: list[Cell], dt: float, t_final: float, repeats: int, per: str, ref: float
) -> list[Row]:
    """Time the cells round-robin (one run of each per round, after a warm-up of each), so that
    the machine's drift touches all of them alike and their ratios stay fair.

    ``per`` is "step" (the fixed-step cost) or "trajectory".
    """
    inputs = [np.zeros((cell.n, 2)) for cell in cells]
    finals = [cell.run(x0, dt, t_final) for cell, x0 in zip(cells, inputs)]  # warm-up, builds
    seconds: list[list[float]] = [[] for _ in cells]
    for _ in range(repeats):
        for cell, x0, times in zip(cells, inputs, seconds):
            start = time.perf_counter()
            cell.run(x0, dt, t_final)
            times.append(time.perf_counter() - start)
    steps = bl.n_steps_for(t_final, dt)
    rows = []
    for cell, final, times in zip(cells, finals, seconds):
        median = float(np.median(times))
        row = Row(
            engine=cell.engine,
            threads=cell.threads,
            N=cell.n,
            ns_per_step=bl.ns_per_step(median, cell.n, steps) if per == "step" else None,
            us_per_trajectory=bl.us_per_trajectory(median, cell.n) if per == "trajectory" else None,
            dt=dt if cell.engine != "solve_ivp" else None,
            t_final=t_final,
            final_theta_error=float(np.abs(final[:, 0] - ref).max()),
            median_s=median,
            repeats=repeats,
        )
        figure = (
            f"{row.ns_per_step:9.1f} ns/step" if per == "step" else f"{row.us_per_trajectory:9.1f} us/traj"
        )
        print(
            f"  {cell.engine:<16} threads={cell.threads} N={cell.n:<7} dt={dt:g} t={t_final:g}: {figure}   "
            f"|theta error| {row.final_theta_error:.1e}",
            flush=True,
        )
        rows.append(row)
    return rows


def per_step_rows(n_values: tuple[int, ...], repeats: int, refs: dict[float, float]) -> list[Row]:
    """ns per RK4 step at dt = 1e-3: the cost of the loop itself, each N timed together."""
    rows = []
    for n in n_values:
        cells = [
            Cell("simulate_batch", batch_runner(1), 1, n),
            Cell("simulate_batch", batch_runner(2), 2, n),
            Cell("hand_c", baseline_runner("hand_c"), 1, n),
            Cell("casadi_codegen", baseline_runner("casadi_codegen"), 1, n),
            Cell("numpy_rk4", baseline_runner("numpy_rk4"), 1, n),
        ]
        if n == 1:
            cells.append(Cell("simulate", simulate_runner, 1, 1))
        if n <= 1000:  # the VM costs ~0.4 us per step: 10^5 trajectories would take minutes a run
            cells.append(Cell("casadi_vm", baseline_runner("casadi_vm"), 1, n))
        t_final = T_FINAL if n <= 1000 else LONG_N_T_FINAL
        print(f" N = {n}:")
        rows += measure_together(cells, 1e-3, t_final, repeats, "step", refs[t_final])
    return rows


def equal_accuracy_rows(n: int, repeats: int, ref: float) -> list[Row]:
    """us per trajectory at about equal accuracy: fixed steps of 0.01 s against RK45 (1e-8/1e-10)."""
    cells = [
        Cell("simulate_batch", batch_runner(1), 1, n),
        Cell("simulate_batch", batch_runner(1), 1, 1),
        Cell("simulate", simulate_runner, 1, 1),
        Cell("hand_c", baseline_runner("hand_c"), 1, n),
        Cell("casadi_codegen", baseline_runner("casadi_codegen"), 1, n),
        Cell("numpy_rk4", baseline_runner("numpy_rk4"), 1, n),
        Cell("solve_ivp", baseline_runner("solve_ivp"), 1, 1),
    ]
    return measure_together(cells, 1e-2, T_FINAL, repeats, "trajectory", ref)


_MEMORY_CHILD = textwrap.dedent(
    """
    import numpy as np
    import pendulum
    if {n}:
        result = pendulum.simulate_batch(K=np.array({K}), n={n}, t_final={t_final}, dt=1e-3)
        assert result.trajectories is None and result.final_state.shape == ({n}, 2)
    with open("/proc/self/status") as status:  # VmHWM: this process's own peak resident memory
        print(next(int(line.split()[1]) for line in status if line.startswith("VmHWM:")))
    """
)


def peak_memory_mib(n: int, t_final: float) -> float:
    code = _MEMORY_CHILD.format(n=n, K=K_SET1.tolist(), t_final=t_final)
    command = [sys.executable, "-c", code]
    out = subprocess.run(command, check=True, capture_output=True, text=True, timeout=1200)
    return int(out.stdout.split()[-1]) / 1024


def find(rows: list[Row], engine: str, threads: int, n: int, per: str) -> Row:
    for row in rows:
        if (row.engine, row.threads, row.N) == (engine, threads, n) and (
            row.ns_per_step if per == "step" else row.us_per_trajectory
        ) is not None:
            return row
    raise KeyError((engine, threads, n, per))


def targets(rows: list[Row], memory: dict[str, float], n_small: int, n_large: int) -> list[dict[str, object]]:
    """The issue's targets, each a ratio of figures measured in this run."""

    def step(engine: str, threads: int, n: int) -> float:
        return float(find(rows, engine, threads, n, "step").ns_per_step or 0.0)

    def traj(engine: str, n: int) -> float:
        return float(find(rows, engine, 1, n, "trajectory").us_per_trajectory or 0.0)

    batch_1 = step("simulate_batch", 1, n_small)
    checks = [
        ("simulate_batch (1 thread) per step / hand_c", batch_1 / step("hand_c", 1, n_small), "<=", 1.1),
        (
            "casadi_codegen per step / simulate_batch (1 thread)",
            step("casadi_codegen", 1, n_small) / batch_1,
            ">=",
            1.3,
        ),
        (
            "solve_ivp per trajectory / simulate_batch (dt = 0.01)",
            traj("solve_ivp", 1) / traj("simulate_batch", n_small),
            ">=",
            100.0,
        ),
        (
            f"simulate_batch 1 thread / 2 threads at N = {n_large}",
            step("simulate_batch", 1, n_large) / step("simulate_batch", 2, n_large),
            ">=",
            1.8,
        ),
        ("peak memory of N = 1e6, summary only [MiB]", memory["peak_mib"], "<", 200.0),
    ]
    out = []
    for name, value, op, bound in checks:
        met = value <= bound if op == "<=" else value >= bound if op == ">=" else value < bound
        out.append({"target": name, "value": round(value, 3), "rule": f"{op} {bound:g}", "met": bool(met)})
    return out


def print_table(rows: list[Row]) -> None:
    print(f"\n{'engine':<16}{'thr':>4}{'N':>8}{'dt':>7}{'t':>5}{'ns/step':>10}{'us/traj':>11}{'|err θ|':>10}")
    for r in rows:
        ns = f"{r.ns_per_step:10.1f}" if r.ns_per_step is not None else f"{'-':>10}"
        us = f"{r.us_per_trajectory:11.1f}" if r.us_per_trajectory is not None else f"{'-':>11}"
        dt = f"{r.dt:7g}" if r.dt is not None else f"{'adapt':>7}"
        print(f"{r.engine:<16}{r.threads:>4}{r.N:>8}{dt}{r.t_final:>5g}{ns}{us}{r.final_theta_error:10.1e}")


def run_points(rounds: int) -> dict[str, object]:
    print(f"\npoint API, pendulum.model(backend), {rounds} rounds:", flush=True)
    rows = points.measure(rounds)
    checks = points.targets(rows)
    print("\npoint-API targets and ratios (within this run):")
    points.print_targets(checks)
    return {"rows": [asdict(r) for r in rows], "targets": checks}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="N up to 1e4 and 5 repeats")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure (>= 5)")
    parser.add_argument(
        "--out",
        type=Path,
        help="results file (default: bench/results.json for the full run, none for --only)",
    )
    parser.add_argument("--only", choices=["points"], help="run one group: points = the point API")
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be >= 5: the figures are medians")
    point_rounds = max(args.repeats, 15)  # a round of the point API takes a fraction of a second
    if args.only == "points":
        point_results = run_points(point_rounds)
        if args.out:
            args.out.write_text(json.dumps({"points": point_results}, indent=2) + "\n")
            print(f"\nwrote {args.out}")
        return 0
    n_small, n_large = 1000, 10_000 if args.quick else 100_000
    refs = {t: float(bl.reference_solution(np.zeros(2), t)[0, 0]) for t in (T_FINAL, LONG_N_T_FINAL)}
    closed_form = float(bl.analytic_final_state(np.zeros(2), T_FINAL)[0, 0])
    build = build_info()
    print(f"pendulum extension: {build} (PENDULUM_NATIVE=1 at install builds for this CPU)")
    print(f"DOP853 reference (rtol 1e-12, atol 1e-14): theta(10 s) = {refs[T_FINAL]!r}")
    print(
        f"  against the closed form of the error dynamics, eq. (18): {abs(refs[T_FINAL] - closed_form):.1e}"
    )

    print("\nper step, dt = 1e-3:")
    rows = per_step_rows((1, n_small, n_large), args.repeats, refs)
    print("\nper trajectory at equal accuracy (fixed dt = 0.01 against RK45 rtol 1e-8, atol 1e-10):")
    rows += equal_accuracy_rows(n_small, args.repeats, refs[T_FINAL])

    print("\npeak memory of simulate_batch, N = 1e6, summary only ...", flush=True)
    memory = {"peak_mib": peak_memory_mib(10**6, LONG_N_T_FINAL), "import_only_mib": peak_memory_mib(0, 1.0)}
    imported = memory["import_only_mib"]
    print(f"  peak {memory['peak_mib']:.1f} MiB (numpy and pendulum imported: {imported:.1f} MiB)")

    point_results = run_points(point_rounds)

    print_table(rows)
    checks = targets(rows, memory, n_small, n_large)
    print("\ntargets (ratios within this run):")
    for c in checks:
        print(f"  {'met    ' if c['met'] else 'NOT MET'}  {c['target']}: {c['value']:g} (want {c['rule']})")

    results = {
        "rows": [{k: v for k, v in asdict(r).items()} for r in rows],
        "targets": checks,
        "memory": memory,
        "points": point_results,
        "meta": {
            "workload": "paper closed loop, Q1 = Q2 = 20, R = 1, x0 = 0",
            "reference_theta": refs,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "numpy": np.__version__,
            "pendulum_build": build,
        },
    }
    out = args.out or HERE / "results.json"
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {out}")
    return 0  # a benchmark reports; a missed target is read from the table, not from an exit code


if __name__ == "__main__":
    raise SystemExit(main())
