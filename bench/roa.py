"""The region of attraction of the rig's upright LQR: rho and the time of 10^5 samples, per design.

    python bench/roa.py                      # ~20 min on 2 cores: every design, 10^5 samples each
    python bench/roa.py --samples 10000      # a quicker look
    python bench/roa.py --figure docs/pendubot_roa.png   # also the pendubot's figure (model 1.1)

Designs: the acrobot and the pendubot, on the model defaults (identified model 1.0: Coulomb
friction, rotor inertia) and on the leaderboards' model 1.1, each with the swing-up's weights
(swing_up.DEFAULT_Q, DEFAULT_R) and with the hardware weights of the rig's published LQR
(pendubot design A.0, also on its own parameters). Torque limit 6 N m (the models' tl1 / tl2),
continuous LQR, 10 s per trajectory; dt = 2 ms, 1 ms for the acrobot's hardware weights (see
``step``). One JSON line per design; ``seconds`` is the search's 10^5 and the 10^4 validation runs.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import pendulum
from pendulum.studies.benchmark_scores import MODEL_1_1
from pendulum.studies.region_of_attraction import slice_ellipse
from pendulum.studies.swing_up import DEFAULT_Q, DEFAULT_R

HARDWARE_Q, HARDWARE_R = (0.0125, 6.5, 6.88, 9.36), 0.024
#: the pendubot of the published hardware LQR (design A.0: no friction, Ir = 0)
A_0 = {
    "m1": 0.5476215952387185,
    "m2": 0.5978621372377623,
    "l1": 0.3,
    "l2": 0.2,
    "r1": 0.3,
    "r2": 0.1828718132050958,
    "I1": 0.053450262258304355,
    "I2": 0.024210710672023246,
    "b1": 0.0,
    "b2": 0.0,
    "cf1": 0.0,
    "cf2": 0.0,
    "Ir": 0.0,
}
PARAMS = {"defaults": None, "model 1.1": dict(MODEL_1_1), "A.0": A_0}
WEIGHTS = {"swing-up": (DEFAULT_Q, DEFAULT_R), "hardware": (HARDWARE_Q, HARDWARE_R)}


def step(model: str, weights: str) -> float:
    """2 ms, the benchmark's; 1 ms for the acrobot's hardware weights, whose fastest closed-loop
    pole (about -1900 1/s) is outside RK4's region at 2 ms (the pendubot's, -790 .. -1360, is not)."""
    return 1e-3 if (model, weights) == ("acrobot", "hardware") else 2e-3


DESIGNS = [
    (model, params, weights)
    for model in ("pendubot", "acrobot")
    for params in ("defaults", "model 1.1")
    for weights in ("swing-up", "hardware")
] + [("pendubot", "A.0", "hardware")]


def measure(model: str, params: str, weights: str, samples: int) -> pendulum.RegionOfAttraction:
    Q, R = WEIGHTS[weights]
    return pendulum.region_of_attraction(
        model,
        Q=np.diag(Q),
        R=R,
        params=PARAMS[params],
        samples=samples,
        dt=step(model, weights),
        t_final=10.0,
    )


def figure(path: str, samples: int) -> None:
    from pendulum.paper.figures import roa_figure, save

    Q, R = WEIGHTS["swing-up"]
    dt = step("pendubot", "swing-up")
    roa = measure("pendubot", "model 1.1", "swing-up", samples)
    # the slice's span: 2.5 times the ellipse's cut on (q1, q2)
    extent = 2.5 * np.abs(slice_ellipse(roa.S, (0, 1), roa.rho)).max(axis=0)
    started = time.perf_counter()
    basin = pendulum.basin_slice(
        "pendubot",
        Q=np.diag(Q),
        R=R,
        params=PARAMS["model 1.1"],
        axes=("q1", "q2"),
        grid=(201, 201),
        span=((-extent[0], extent[0]), (-extent[1], extent[1])),
        dt=dt,
    )
    save(roa_figure(basin, roa), path)
    print(
        json.dumps({"figure": path, "slice_seconds": round(time.perf_counter() - started, 1), "rho": roa.rho})
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--figure", help="write the pendubot's figure (model 1.1, swing-up weights) here")
    parser.add_argument("--only", help="one model (pendubot or acrobot)")
    parser.add_argument("--start", type=int, default=0, help="skip the first designs of the list")
    args = parser.parse_args()
    if args.figure:
        figure(args.figure, args.samples)
        return
    for model, params, weights in DESIGNS[args.start :]:
        if args.only and model != args.only:
            continue
        roa = measure(model, params, weights, args.samples)
        print(
            json.dumps(
                {
                    "model": model,
                    "params": params,
                    "weights": weights,
                    "K": np.round(roa.K, 3).tolist(),
                    "rho": float(f"{roa.rho:.4g}"),
                    "rho_fail": float(f"{roa.rho_fail:.4g}") if math.isfinite(roa.rho_fail) else None,
                    "resolution": round(roa.resolution, 4) if roa.bounded else None,
                    "validation": f"{roa.validation_failures}/{roa.validation_samples}",
                    "samples": roa.samples,
                    "seconds": round(roa.seconds, 1),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
