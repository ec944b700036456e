"""`make bench`: the project's engines against the engines a user would otherwise pick.

    python bench/run.py                 # about 10 minutes on 2 cores (not the robustness map)
    python bench/run.py --quick         # smaller N and fewer repeats, to try the script
    python bench/run.py --only points   # the point API alone (bench/points.py), ~10 s
    python bench/run.py --only arms     # the planar arms alone, about 1 minute on 2 cores
    python bench/run.py --only robustness  # the 256 x 256 robustness map, 6-8 minutes
    python bench/run.py --only tuning   # tuning the LQ weights (bench/tuning.py), ~2-3 minutes
    python bench/run.py --only montecarlo   # pendulum.monte_carlo, 10^6 x 5 s: about 3 minutes
    python bench/run.py --only dask     # the Dask path against local threads, about 2 minutes

Everything runs in this one process (the memory figure in a child, so that it is the child's
own peak). Each figure is the median of --repeats (>= 5) runs after one untimed warm-up, and
every comparison is a ratio of figures taken in this run: the machines are shared and noisy.

Workload: the paper's closed loop, gain set 1 (Q1 = Q2 = 20, R = 1), its reference, x0 = 0,
10 s. Rows at N = 1e5 integrate 1 s instead (their "t_final" says so): the cost per step does
not depend on the horizon, and 1e9 steps per run would make the bench take an hour.

Arms group (issue 8): arm2 and arm3 with the same gains and reference on every joint, default
parameters for plant and controller, x0 = 0, N = 1000 trajectories of 1 s at dt = 1e-3 (10^6
RK4 steps a run): ``pendulum.mechanism(name).simulate_batch`` on 1 and 2 threads against the
CasADi route of the same closed loop (the generated ``closed_loop`` and ``reference_sinusoid``
in an SX RK4 step, mapaccum, map, generated C at -O2), both checked against the closed form of
the decoupled error dynamics and against each other; then ``forward_dynamics`` on 1e5 points.

Monte Carlo group (issue 10): ``pendulum.monte_carlo`` with m ~ uniform[0.08, 0.12] and
b ~ normal(5e-3, 1e-3) on the paper's scenario over 5 s: medians per step against simulate_batch
on the same plant rows at N = 1e4, then one timed run of N = 1e6 (5e9 RK4 steps, 1-2 minutes: a
median of five would take ten) and its peak memory.

Dask group (issue 10): 10^6 trajectories of the paper's scenario, summaries only, with the
horizon shortened to 0.5 s (the per-step cost does not depend on it), by ``simulate_batch`` on a
local cluster of two worker processes of one thread each (``client=``) against the same call on
two local threads; the target is an overhead ratio <= 1.3, and the final states bitwise equal.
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
import tuning as tuning_bench  # noqa: E402

import baselines as bl  # noqa: E402
import pendulum  # noqa: E402
from pendulum.core._engine import build_info  # noqa: E402

K_SET1 = pendulum.lq_gains(20.0, 20.0, 1.0)
T_FINAL = 10.0
LONG_N_T_FINAL = 1.0
Runner = Callable[[np.ndarray, float, float], np.ndarray]  # (x0 (N, 2), dt, t_final) -> final (N, 2)


ARM_MODELS = ("arm2", "arm3")
ARM_N = 1000
ARM_T_FINAL = 1.0
ARM_DT = 1e-3
AGREEMENT = 1e-9  # max |final state difference| between two routes of one closed loop


@dataclass
class Row:
    engine: str
    threads: int
    N: int
    ns_per_step: float | None
    us_per_trajectory: float | None
    dt: float | None
    t_final: float
    final_theta_error: float  # max over joints of |q_i(t_final) - reference| for an arm
    median_s: float
    repeats: int
    model: str = "pendulum"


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


def arm_batch_runner(model: str, gains: np.ndarray, threads: int) -> Runner | None:
    """``pendulum.mechanism(model).simulate_batch``, or None where this build has none yet."""
    mech = pendulum.mechanism(model)
    if not hasattr(mech, "simulate_batch"):
        return None

    def run(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
        return mech.simulate_batch(x0, K=gains, t_final=t_final, dt=dt, threads=threads).final_state

    return run


def arm_casadi_runner(problem: bl.ArmProblem) -> Runner:
    def run(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
        return bl.casadi_codegen(x0, dt, t_final, problem)

    return run


@dataclass(frozen=True)
class Cell:
    engine: str
    run: Runner
    threads: int
    n: int
    width: int = 2  # states per trajectory: 2 for the pendulum, 2n for an n-link arm


def measure_together(
    cells: list[Cell],
    dt: float,
    t_final: float,
    repeats: int,
    per: str,
    ref: float | np.ndarray,
    model: str = "pendulum",
) -> tuple[list[Row], list[np.ndarray]]:
    """Time the cells round-robin (one run of each per round, after a warm-up of each), so that
    the machine's drift touches all of them alike and their ratios stay fair.

    ``per`` is "step" (the fixed-step cost) or "trajectory"; ``ref`` is the reference value of
    the coordinates at t_final (theta, or q of every joint). Returns the rows and each cell's
    final states (of the warm-up run).
    """
    inputs = [np.zeros((cell.n, cell.width)) for cell in cells]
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
            final_theta_error=float(np.abs(final[:, : np.size(ref)] - ref).max()),
            median_s=median,
            repeats=repeats,
            model=model,
        )
        figure = (
            f"{row.ns_per_step:9.1f} ns/step" if per == "step" else f"{row.us_per_trajectory:9.1f} us/traj"
        )
        print(
            f"  {model:<8} {cell.engine:<16} threads={cell.threads} N={cell.n:<7} dt={dt:g} t={t_final:g}: "
            f"{figure}   |q error| {row.final_theta_error:.1e}",
            flush=True,
        )
        rows.append(row)
    return rows, finals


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
        rows += measure_together(cells, 1e-3, t_final, repeats, "step", refs[t_final])[0]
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
    return measure_together(cells, 1e-2, T_FINAL, repeats, "trajectory", ref)[0]


def arm_rows(n: int, t_final: float, repeats: int) -> tuple[list[Row], list[dict[str, object]]]:
    """ns per RK4 step of each arm's closed loop, every route of one model timed together, and
    the targets: CasADi codegen / simulate_batch >= 1.3, the two routes' final states equal."""
    rows: list[Row] = []
    checks: list[dict[str, object]] = []
    for model in ARM_MODELS:
        problem = bl.arm_problem(model)
        ref = bl.arm_analytic_q(t_final, problem)
        cells = [Cell("casadi_codegen", arm_casadi_runner(problem), 1, n, problem.n_states)]
        batch = {threads: arm_batch_runner(model, problem.gains, threads) for threads in (1, 2)}
        for threads, run in batch.items():
            if run is not None:
                cells.append(Cell("simulate_batch", run, threads, n, problem.n_states))
        print(f" {model}, N = {n}:", flush=True)
        got, finals = measure_together(cells, ARM_DT, t_final, repeats, "step", ref, model)
        rows += got
        casadi = got[0]
        batch_rows = {
            c.threads: (r, f) for c, r, f in zip(cells, got, finals) if c.engine == "simulate_batch"
        }
        for threads in (1, 2):
            plural = "s" * (threads > 1)
            ratio = f"{model}: casadi_codegen / simulate_batch ({threads} thread{plural}) per step"
            if threads not in batch_rows:
                print(f"  {model} simulate_batch threads={threads}: not available (not in this build)")
                checks.append(check(ratio, None, ">=", 1.3))
                continue
            row, final = batch_rows[threads]
            difference = float(np.abs(final - finals[0]).max())
            checks += [
                check(ratio, (casadi.ns_per_step or 0.0) / (row.ns_per_step or 1.0), ">=", 1.3),
                check(
                    f"{model}: max |simulate_batch ({threads}) - casadi_codegen| final",
                    difference,
                    "<=",
                    AGREEMENT,
                ),
            ]
        for row in got:  # every route against the closed form
            name = f"{model}: max |q(t) - closed form| of {row.engine} ({row.threads})"
            checks.append(check(name, row.final_theta_error, "<=", AGREEMENT))
    return rows, checks


DASK_N = 10**6
DASK_T_FINAL = 0.5


def dask_runner(client: object) -> Runner:
    def run(x0: np.ndarray, dt: float, t_final: float) -> np.ndarray:
        return pendulum.simulate_batch(x0, K=K_SET1, t_final=t_final, dt=dt, client=client).final_state

    return run


def run_dask(repeats: int, n: int) -> dict[str, object]:
    """simulate_batch on a local two-process Dask cluster against two local threads, timed
    together (the cluster's start is not timed: a cluster is started once for many runs)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("\nDask group: dask.distributed is not installed (pip install 'lq-pendulum[dask]')")
        return {"note": "dask.distributed not installed"}
    print(f"\nDask path, N = {n}, t = {DASK_T_FINAL:g} s, dt = 1e-3, summaries only:", flush=True)
    ref = float(bl.reference_solution(np.zeros(2), DASK_T_FINAL)[0, 0])
    with (
        LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        cells = [
            Cell("simulate_batch", batch_runner(2), 2, n),
            Cell("simulate_batch dask", dask_runner(client), 2, n),
        ]
        rows, finals = measure_together(cells, 1e-3, DASK_T_FINAL, repeats, "step", ref)
    ratio = (rows[1].ns_per_step or 0.0) / (rows[0].ns_per_step or 1.0)
    equal = bool(np.array_equal(finals[0], finals[1]))
    checks = [
        check(f"dask 2 processes / 2 local threads per step at N = {n}", ratio, "<=", 1.3),
        check("dask final states bitwise equal to local (1 = yes)", float(equal), ">=", 1.0),
    ]
    print("\nDask targets (ratios within this run):")
    points.print_targets(checks)
    return {"rows": [asdict(r) for r in rows], "targets": checks, "meta": {"N": n, "t_final": DASK_T_FINAL}}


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


def check(name: str, value: float | None, op: str, bound: float) -> dict[str, object]:
    """One target as results.json holds it; ``value`` None: not measured in this build."""
    entry: dict[str, object] = {"target": name, "value": None, "rule": f"{op} {bound:g}", "met": False}
    if value is None:
        return entry | {"note": "not available"}
    met = value <= bound if op == "<=" else value >= bound if op == ">=" else value < bound
    return entry | {"value": float(f"{value:.4g}"), "met": bool(met)}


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
    return [check(name, value, op, bound) for name, value, op, bound in checks]


def print_table(rows: list[Row]) -> None:
    print(f"\n{'engine':<22}{'thr':>4}{'N':>8}{'dt':>7}{'t':>5}{'ns/step':>10}{'us/traj':>11}{'|err q|':>10}")
    for r in rows:
        ns = f"{r.ns_per_step:10.1f}" if r.ns_per_step is not None else f"{'-':>10}"
        us = f"{r.us_per_trajectory:11.1f}" if r.us_per_trajectory is not None else f"{'-':>11}"
        dt = f"{r.dt:7g}" if r.dt is not None else f"{'adapt':>7}"
        engine = r.engine if r.model == "pendulum" else f"{r.model} {r.engine}"
        print(f"{engine:<22}{r.threads:>4}{r.N:>8}{dt}{r.t_final:>5g}{ns}{us}{r.final_theta_error:10.1e}")


def run_points(rounds: int) -> dict[str, object]:
    print(f"\npoint API, pendulum.model(backend), {rounds} rounds:", flush=True)
    rows = points.measure(rounds)
    checks = points.targets(rows)
    print("\npoint-API targets and ratios (within this run):")
    points.print_targets(checks)
    return {"rows": [asdict(r) for r in rows], "targets": checks}


def run_arms(repeats: int, point_rounds: int, n: int) -> dict[str, object]:
    print(
        f"\nplanar arms, closed loop per RK4 step (N = {n}, t = {ARM_T_FINAL:g} s, dt = {ARM_DT:g}; "
        "reference: closed form of the decoupled error dynamics):",
        flush=True,
    )
    rows, checks = arm_rows(n, ARM_T_FINAL, repeats)
    print(f"\npoint API of the arms, {points.N_POINTS} points, {point_rounds} rounds:", flush=True)
    point_rows, agreement = points.measure_mechanisms(ARM_MODELS, point_rounds)
    point_checks = points.mechanism_targets(point_rows, agreement)
    print_table(rows)
    print("\narm targets (ratios within this run):")
    points.print_targets(checks)
    print("\narm point-API figures (ratios within this run):")
    points.print_targets(point_checks)
    return {
        "rows": [asdict(r) for r in rows],
        "targets": checks,
        "points": {"rows": [asdict(r) for r in point_rows], "targets": point_checks},
        "meta": {"N": n, "t_final": ARM_T_FINAL, "dt": ARM_DT, "x0": "0", "weights": "Q1 = Q2 = 20, R = 1"},
    }


def run_robustness(repeats: int, quick: bool) -> dict[str, object]:
    """The 256 x 256 map of ``pendulum robustness`` (m^/m x b^/b, 10 s, dt = 1e-3) against a plain
    simulate_batch of as many exact-model trajectories, timed round-robin in this process."""
    from pendulum.studies.robustness import robustness_map

    size = 64 if quick else 256
    n = size * size
    steps = bl.n_steps_for(T_FINAL, 1e-3)

    def the_map() -> object:
        return robustness_map(
            K_SET1, x_ratios=np.linspace(0.5, 1.5, size), y_ratios=np.linspace(0.0, 5.0, size)
        )

    def plain() -> object:
        return pendulum.simulate_batch(K=K_SET1, t_final=T_FINAL, n=n)

    print(
        f"\nrobustness map {size} x {size}, {T_FINAL:g} s, dt = 1e-3 ({n * steps:.2g} steps), all cores:",
        flush=True,
    )
    runs = {"map": the_map, "simulate_batch": plain}
    for run in runs.values():
        run()  # warm-up
    seconds: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            seconds[name].append(time.perf_counter() - start)
    medians = {name: float(np.median(times)) for name, times in seconds.items()}
    for name, median in medians.items():
        print(f"  {name:<15} median {median:7.2f} s   {1e9 * median / (n * steps):6.1f} ns/step", flush=True)
    ratio = medians["map"] / medians["simulate_batch"]
    print(f"  map / plain batch of the same N: {ratio:.3f}")
    return {
        "size": [size, size],
        "t_final": T_FINAL,
        "dt": 1e-3,
        "repeats": repeats,
        "median_s": medians,
        "ns_per_step": {name: 1e9 * median / (n * steps) for name, median in medians.items()},
        "map_over_plain_batch": ratio,
    }


# ----------------------------------------------------------------------------- Monte Carlo (issue 10)

MC_SPREAD = {"m": "uniform:0.08:0.12", "b": "normal:5e-3:1e-3"}
MC_T_FINAL = 5.0
MC_N = 10**6
MC_QUICK_N = 10**5
MC_OVERHEAD_N = 10**4  # the per-run figures: ~0.3 s a run on 2 threads

_MC_MEMORY_CHILD = textwrap.dedent(
    """
    import pendulum
    result = pendulum.monte_carlo({n}, {spread!r}, t_final={t_final})
    assert len(result) == {n}
    with open("/proc/self/status") as status:  # VmHWM: this process's own peak resident memory
        print(next(int(line.split()[1]) for line in status if line.startswith("VmHWM:")))
    """
)


def run_montecarlo(quick: bool, repeats: int) -> dict[str, object]:
    """``pendulum.monte_carlo`` on the paper's scenario (set 1, x0 = 0, 5 s, dt = 1 ms), m and b drawn.

    Per run, round-robin medians at N = 1e4 on 2 threads: monte_carlo against simulate_batch on the
    same plant rows (its baseline: what sampling, checks and summaries add). Then the issue's figure,
    N = 1e6 x 5 s on 2 threads (--quick: 1e5): one timed run, since one takes 1-2 minutes; and the peak
    memory of a 1e6 run in a child (at 0.1 s: memory does not depend on the horizon)."""
    n_big = MC_QUICK_N if quick else MC_N
    steps = bl.n_steps_for(MC_T_FINAL, 1e-3)
    print(f"\nMonte Carlo: {MC_SPREAD}, set 1, x0 = 0, {MC_T_FINAL:g} s, dt = 1e-3, 2 threads", flush=True)
    sampled = pendulum.monte_carlo(MC_OVERHEAD_N, MC_SPREAD, threads=2)
    plant = np.tile(pendulum.PendulumParams().as_array(), (MC_OVERHEAD_N, 1))
    plant[:, 0], plant[:, 3] = sampled.samples["m"], sampled.samples["b"]

    def direct() -> object:
        return pendulum.simulate_batch(
            K=K_SET1, plant=plant, t_final=MC_T_FINAL, metric_after=MC_T_FINAL / 2, threads=2
        )

    def monte_carlo() -> object:
        return pendulum.monte_carlo(MC_OVERHEAD_N, MC_SPREAD, threads=2)

    cells = {"monte_carlo": monte_carlo, "simulate_batch": direct}
    seconds: dict[str, list[float]] = {name: [] for name in cells}
    for run in cells.values():
        run()  # warm-up
    for _ in range(repeats):
        for name, run in cells.items():
            start = time.perf_counter()
            run()
            seconds[name].append(time.perf_counter() - start)
    medians = {name: float(np.median(times)) for name, times in seconds.items()}
    per_step = {name: bl.ns_per_step(t, MC_OVERHEAD_N, steps) for name, t in medians.items()}
    for name in cells:
        print(f"  {name:<16} N={MC_OVERHEAD_N}: {per_step[name]:7.1f} ns/step (median of {repeats})")

    print(f"  N = {n_big:.0e} x {MC_T_FINAL:g} s = {n_big * steps:.1e} RK4 steps, one run ...", flush=True)
    start = time.perf_counter()
    big = pendulum.monte_carlo(n_big, MC_SPREAD, threads=2)
    wall = time.perf_counter() - start
    big_ns = bl.ns_per_step(wall, n_big, steps)
    print(
        f"  monte_carlo N={n_big}: {wall:.1f} s, {big_ns:.1f} ns/step; lost tracking {big.fraction_lost:.1%}"
    )
    code = _MC_MEMORY_CHILD.format(n=MC_N, spread=MC_SPREAD, t_final=0.1)
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=600
    )
    peak = int(out.stdout.split()[-1]) / 1024
    print(f"  peak memory of a {MC_N:.0e}-sample run: {peak:.1f} MiB")
    checks = [
        check(
            "monte_carlo / simulate_batch per step, same rows",
            per_step["monte_carlo"] / per_step["simulate_batch"],
            "<=",
            1.05,
        ),
        check(f"monte_carlo N = {n_big:.0e} x 5 s, one run [s]", wall, "<=", 180.0),
        check(f"peak memory of monte_carlo N = {MC_N:.0e} [MiB]", peak, "<", 300.0),
    ]
    points.print_targets(checks)
    return {
        "rows": [
            {
                "engine": name,
                "threads": 2,
                "N": MC_OVERHEAD_N,
                "ns_per_step": per_step[name],
                "median_s": medians[name],
                "repeats": repeats,
            }
            for name in cells
        ]
        + [
            {
                "engine": "monte_carlo",
                "threads": 2,
                "N": n_big,
                "ns_per_step": big_ns,
                "seconds": wall,
                "repeats": 1,
                "fraction_lost": big.fraction_lost,
            }
        ],
        "targets": checks,
        "peak_mib": peak,
        "meta": {
            "distributions": MC_SPREAD,
            "t_final": MC_T_FINAL,
            "dt": 1e-3,
            "weights": "Q1 = Q2 = 20, R = 1",
        },
    }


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
    parser.add_argument(
        "--only",
        choices=["points", "arms", "robustness", "tuning", "montecarlo", "dask"],
        help="run one group: points = the point API, arms = arm2 and arm3 (closed loop and points), "
        "robustness = the 256 x 256 robustness map, "
        "tuning = the LQ weights (one tuning, a Pareto front, the grid check), "
        "montecarlo = pendulum.monte_carlo (10^6 x 5 s; --quick: 10^5), "
        "dask = the Dask path against local threads",
    )
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be >= 5: the figures are medians")
    point_rounds = max(args.repeats, 15)  # a round of the point API takes a fraction of a second
    arm_n = 100 if args.quick else ARM_N
    dask_n = 10**5 if args.quick else DASK_N
    groups: dict[str, Callable[[], dict[str, object]]] = {
        "points": lambda: run_points(point_rounds),
        "arms": lambda: run_arms(args.repeats, point_rounds, arm_n),
        "robustness": lambda: run_robustness(args.repeats, args.quick),
        "tuning": lambda: tuning_bench.measure(args.repeats, args.quick),
        "montecarlo": lambda: run_montecarlo(args.quick, args.repeats),
        "dask": lambda: run_dask(args.repeats, dask_n),
    }
    if args.only:
        group = groups[args.only]()
        if args.out:
            args.out.write_text(json.dumps({args.only: group}, indent=2) + "\n")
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
    arm_results = run_arms(args.repeats, point_rounds, arm_n)
    tuning_results = tuning_bench.measure(args.repeats, args.quick)
    montecarlo_results = run_montecarlo(args.quick, args.repeats)
    dask_results = run_dask(args.repeats, dask_n)

    print_table(rows)
    checks = targets(rows, memory, n_small, n_large)
    print("\ntargets (ratios within this run):")
    points.print_targets(checks)

    results = {
        "rows": [{k: v for k, v in asdict(r).items()} for r in rows],
        "targets": checks,
        "memory": memory,
        "points": point_results,
        "arms": arm_results,
        "tuning": tuning_results,
        "montecarlo": montecarlo_results,
        "dask": dask_results,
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
