"""Identification of 10^6 samples: the double pendulum rig's model, synthetic run of 2000 s at 500 Hz.

    python bench/identify.py

Times :func:`pendulum.identify` on one run of 10^6 samples (filtering, the C regressor, the
weighted two-pass solve, the sandwich errors), best of a few rounds; and the regressor alone.
"""

from __future__ import annotations

import time

import numpy as np

import pendulum
from pendulum.core.backends import evaluate, get_backend
from pendulum.studies.identification import identify, structure
from pendulum.studies.measured_data import checked_run

MODEL, SAMPLES, DT, ROUNDS = "double_pendulum", 1_000_000, 0.002, 3
FIXED = {"l1": 0.3, "l2": 0.2, "gr": 6.0, "g": 9.81}


def run() -> None:
    rng = np.random.default_rng(0)
    mech = pendulum.mechanism(MODEL)
    params = mech.defaults | FIXED
    t = np.arange(SAMPLES) * DT
    q, dq, ddq = (np.zeros((SAMPLES, 2)) for _ in range(3))
    for j in range(2):
        for k in range(1, 6):
            a, w, phase = 0.4 / k, 2 * np.pi * 0.15 * k * rng.uniform(0.8, 1.2), rng.uniform(0, 6.3)
            q[:, j] += a * np.sin(w * t + phase)
            dq[:, j] += a * w * np.cos(w * t + phase)
            ddq[:, j] -= a * w * w * np.sin(w * t + phase)
    tau = mech.inverse_dynamics(q, dq, ddq, params) + 0.02 * rng.standard_normal((SAMPLES, 2))
    data = checked_run("synthetic", t, q, dq, tau)
    st = structure(MODEL)
    engine = get_backend("c", MODEL)
    p_fixed = np.array([FIXED[n] for n in st.fixed])
    best_y, best, cpu = np.inf, np.inf, np.inf
    for _ in range(ROUNDS):
        start = time.perf_counter()
        evaluate(engine, "regressor", np.hstack([q, dq]), ddq, p_fixed)
        best_y = min(best_y, time.perf_counter() - start)
        start, start_cpu = time.perf_counter(), time.process_time()
        result = identify([data], model=MODEL, fixed=FIXED)
        best = min(best, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
    print(
        f"{MODEL}: regressor of {SAMPLES} samples {best_y:.3f} s; identify {best:.3f} s wall, "
        f"{cpu:.3f} s CPU (best of {ROUNDS}; the CPU time is what a loaded machine hides least)"
    )
    print(f"condition number {result.condition_number:.4g}")


if __name__ == "__main__":
    run()
