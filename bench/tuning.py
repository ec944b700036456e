"""The tuning group of ``make bench`` (issue 9): ``python bench/run.py --only tuning``.

Workload: the paper's scenario (x0 = 0, T = 10 s, dt = 1 ms, its reference, nominal model).

- one tuning at w = 10, warm (the problem built, in this process): ``tune_weights`` against the
  same IPOPT problem differentiated by CasADi's own reverse mode through the rollout in its
  virtual machine (the route of the first implementation), both prebuilt, timed round-robin;
- one tuning cold, in a fresh process each (import, build, JIT compile included), with the C
  compiler and without (``PENDULUM_TUNING_JIT=0``): what ``pendulum tune`` pays;
- a 20-point Pareto front (20 log-spaced w in [1e-1, 1e3], warm-started), the problem built;
- the grid check: 10^4 gain pairs (100 x 100: K1 log-spaced in [1e-1, 1e4], K2 = m sqrt(2 K1),
  m log-spaced in [1, 10]) through ``scenario_cost`` on the batch engine (both threads; the costs
  from the summaries' rms_error and rms_torque), against the same 10^4 runs by simulate_batch
  (the engine's floor: what scenario_cost adds).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import casadi as ca
import numpy as np
import points

from pendulum.studies import tuning

W = 10.0
FRONT = tuple(float(w) for w in np.logspace(-1, 3, 20))
_COLD = (
    "import time; t = time.perf_counter(); import pendulum; r = pendulum.tune_weights(10.0); "
    "print(time.perf_counter() - t, r.J)"
)


def _median(run: Callable[[], object], repeats: int) -> float:
    run()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _reverse_mode_solver(s: tuning.Scenario) -> tuple[ca.Function, dict[str, np.ndarray]]:
    """The same NLP with J's gradient by CasADi's reverse mode through the VM rollout."""
    costs = tuning._build_rollouts(s.model, s.dt, s.n_steps).costs.graph("tuning_costs")
    problem = tuning._problem(s)
    z, w = ca.MX.sym("z", 2), ca.MX.sym("w")
    gains = tuning.mechanism(s.model).casadi["lq_gains"](problem.weights(z))
    terms = costs(gains, ca.DM(s.x0), ca.DM(s.plants[0]), ca.DM(s.controller), ca.DM(s.reference))
    nlp = {"x": z, "p": w, "f": terms[0] + w * terms[1], "g": gains[1::2] * s.dt}
    options = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.tol": 1e-12,
        "ipopt.acceptable_tol": 1e-10,
        "ipopt.max_iter": 1000,
        "ipopt.hessian_approximation": "limited-memory",
        "show_eval_warnings": False,
    }
    return ca.nlpsol("reverse", "ipopt", nlp, options), problem.bounds()


def _cold(env: dict[str, str], repeats: int) -> tuple[float, float]:
    """Median seconds of import + one tuning in a fresh process, and its J."""
    seconds, J = [], math.nan
    for _ in range(repeats):
        out = subprocess.run(
            [sys.executable, "-c", _COLD], env=env, capture_output=True, text=True, check=True
        )
        value, J_text = out.stdout.split()
        seconds.append(float(value))
        J = float(J_text)
    return float(np.median(seconds)), J


def grid_gains() -> np.ndarray:
    K1, margin = np.meshgrid(np.logspace(-1, 4, 100), np.logspace(0, 1, 100), indexing="ij")
    return np.stack([K1.ravel(), (margin * np.sqrt(2 * K1)).ravel()], axis=-1).reshape(-1, 1, 2)


def measure(repeats: int, quick: bool) -> dict[str, object]:
    s = tuning.scenario()
    print(f"\ntuning (paper scenario, w = {W:g}; compiler: {tuning._compiler() or 'none'}):", flush=True)
    problem = tuning._problem(s)
    reverse, bounds = _reverse_mode_solver(s)
    start = tuning._start(None, 1)
    ours = tuning.tune_weights(W)
    sol = reverse(x0=start, p=W, **bounds)
    agreement = abs(float(sol["f"]) - ours.J) / ours.J
    # round-robin: the machine's drift touches both alike
    t_ours, t_reverse = [], []
    tuning.tune_weights(W)
    for _ in range(repeats):
        begin = time.perf_counter()
        tuning.tune_weights(W)
        t_ours.append(time.perf_counter() - begin)
        begin = time.perf_counter()
        reverse(x0=start, p=W, **bounds)
        t_reverse.append(time.perf_counter() - begin)
    warm, warm_reverse = float(np.median(t_ours)), float(np.median(t_reverse))
    print(
        f"  warm tuning: {warm:.3f} s ({ours.iterations} iterations, compiled: {problem.compiled}); "
        f"CasADi reverse mode in its VM: {warm_reverse:.3f} s; |J difference| {agreement:.1e} of J",
        flush=True,
    )
    cold_repeats = 3 if quick else repeats
    env = dict(os.environ)
    cold, _ = _cold(env, cold_repeats)  # tune_weights above filled the cache
    with tempfile.TemporaryDirectory() as empty:
        first, _ = _cold(env | {"PENDULUM_CACHE_DIR": empty}, 1)
    cold_vm, _ = _cold(env | {"PENDULUM_TUNING_JIT": "0"}, cold_repeats)
    print(
        f"  cold tuning in a fresh process (import and build included): {cold:.3f} s with the compiled "
        f"rollouts cached, {first:.3f} s compiling them (first run), {cold_vm:.3f} s without a compiler",
        flush=True,
    )

    front_seconds = _median(lambda: tuning.pareto_front(FRONT), max(3, repeats // 2) if quick else repeats)
    print(f"  20-point Pareto front (warm-started, problem built): {front_seconds:.2f} s", flush=True)

    gains = grid_gains()
    gains = gains[gains[:, 0, 1] * s.dt <= tuning.MAX_STEP_GAIN]
    if quick:
        gains = gains[::10]
    mech = tuning.mechanism("pendulum")
    grid = _median(lambda: tuning.scenario_cost(gains, s, W), max(3, repeats // 2))
    floor = _median(
        lambda: mech.simulate_batch(np.zeros(2), K=gains, t_final=s.t_final, dt=s.dt), max(3, repeats // 2)
    )
    J, _, _ = tuning.scenario_cost(gains, s, W)
    print(
        f"  grid check of {len(gains)} gain pairs: {grid:.2f} s "
        f"(summary-only runs of the same: {floor:.2f} s); "
        f"best grid J {np.nanmin(J):.6g} >= optimum {ours.J:.6g}: {bool(np.nanmin(J) >= ours.J)}",
        flush=True,
    )
    rows = [
        ("one tuning, warm [s]", warm, "<", 2.0),
        ("one tuning, cold in a fresh process, compiled rollouts cached [s]", cold, "<", 2.0),
        ("one tuning, cold in a fresh process, compiling (first run) [s]", first, "<", 2.0),
        ("one tuning, cold in a fresh process without a compiler [s]", cold_vm, "<", 2.0),
        ("reverse-mode (VM) tuning / ours, warm", warm_reverse / warm, None, None),
        ("20-point Pareto front [s]", front_seconds, "<", 30.0),
        (f"grid check of {len(gains)} gain pairs [s]", grid, "<", 10.0),
        ("grid check / summary-only runs of the same gains", grid / floor, None, None),
    ]
    targets = []
    for name, value, op, bound in rows:
        entry: dict[str, object] = {"target": name, "value": float(f"{value:.4g}")}
        if op is not None and bound is not None:
            entry |= {"rule": f"{op} {bound:g}", "met": bool(value < bound)}
        targets.append(entry)
    print("\ntuning targets and ratios (within this run):")
    points.print_targets(targets)
    return {
        "targets": targets,
        "meta": {
            "scenario": "paper: x0 = 0, T = 10 s, dt = 1e-3, nominal model",
            "w": W,
            "front": "20 log-spaced w in [1e-1, 1e3]",
            "grid": "100 x 100: K1 log-spaced [1e-1, 1e4], K2 = m sqrt(2 K1), m log-spaced [1, 10], "
            "K2 dt <= 1",
            "compiler": tuning._compiler(),
            "iterations": ours.iterations,
            "optimum_J": ours.J,
            "grid_best_J": float(np.nanmin(J)),
        },
    }
