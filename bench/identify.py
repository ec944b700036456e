"""Identification of 10^6 samples: the double pendulum rig's model, synthetic run of 2000 s at 500 Hz.

    python bench/identify.py

Times :func:`pendulum.identify` on one run of 10^6 samples (filtering, the C regressor, the
weighted two-pass solve, the sandwich errors, the margin verdict): the median and the best of a few
rounds, wall and CPU, against the issue's target of 2 s; and, to say where the time goes, the
filtering and differentiation alone and the regressor alone. The load average is printed with
them: on a shared machine the wall time is the CPU time stretched by the others' work.
"""

from __future__ import annotations

import os
import time

import numpy as np

import pendulum
from pendulum.core.backends import evaluate, get_backend
from pendulum.studies.identification import identify, structure
from pendulum.studies.measured_data import Filtering, checked_run, prepare

MODEL, SAMPLES, DT, ROUNDS = "double_pendulum", 1_000_000, 0.002, 5
TARGET = 2.0  # s, issue 18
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
    walls, cpus, regressor, filtering = [], [], [], []
    identify([data], model=MODEL, fixed=FIXED)  # the imports and the first call's set-up, not timed
    for _ in range(ROUNDS):
        start = time.perf_counter()
        prepare(data, Filtering())
        filtering.append(time.perf_counter() - start)
        start = time.perf_counter()
        evaluate(engine, "regressor", np.hstack([q, dq]), ddq, p_fixed)
        regressor.append(time.perf_counter() - start)
        start, start_cpu = time.perf_counter(), time.process_time()
        result = identify([data], model=MODEL, fixed=FIXED)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - start_cpu)
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(
        f"{MODEL}: identify of {SAMPLES} samples {wall:.3f} s wall (best {min(walls):.3f}), "
        f"{cpu:.3f} s CPU (best {min(cpus):.3f}), median of {ROUNDS}: {wall / TARGET:.2f} of the "
        f"{TARGET:g} s target (CPU {cpu / TARGET:.2f}); load average {load}"
    )
    print(
        f"  of which, alone: filtering and differentiation {np.median(filtering):.3f} s, "
        f"the regressor {np.median(regressor):.3f} s (median)"
    )
    print(f"condition number {result.condition_number:.4g}")


if __name__ == "__main__":
    run()
