"""Swing the paper's pendulum up from (0, 0) to (pi, 0) by direct multiple shooting with IPOPT.

Run it: ``python docs/swing_up.py``. It prints the result and saves nothing.

The torque is piecewise constant on N = 100 intervals over T = 3 s and bounded by |tau| <= 0.1 N m,
less than the m g L = 0.147 N m that holding the pendulum out horizontally takes, so the optimum
pumps energy in over several swings. Each interval is integrated by the pendulum's generated
``open_loop_step`` (RK4 on the generated ``xdot``, ``SUBSTEPS`` sub-steps); the objective is the
sum of tau^2 dt, the effort.

The optimal torque is then replayed through the C simulator, ``pendulum.simulate(torque=...)``,
at the same sub-step: the CasADi solution checked against the compiled driver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

import pendulum

N = 100  # shooting intervals
T = 3.0  # s
TAU_MAX = 0.1  # N m
SUBSTEPS = 4  # RK4 steps per interval: dt = T / N / SUBSTEPS = 7.5 ms, omega dt = 0.06
START = (0.0, 0.0)
TARGET = (math.pi, 0.0)


@dataclass(frozen=True)
class SwingUp:
    tau: NDArray[np.float64]  # (N,) the optimal torque of each interval [N m]
    states: NDArray[np.float64]  # (N + 1, 2) the shooting nodes [rad, rad/s]
    replayed: NDArray[np.float64]  # (2,) the final state with tau replayed through the C
    cost: float  # sum tau^2 dt [N^2 m^2 s]
    iterations: int
    seconds: float  # wall time of the solve

    @property
    def angle_error(self) -> float:
        """|theta(T) - pi| of the replay [rad]."""
        return abs(float(self.replayed[0]) - TARGET[0])


def solve(print_level: int = 0) -> SwingUp:
    """The minimum-effort swing-up by direct multiple shooting (``casadi.Opti`` + IPOPT)."""
    arm = pendulum.mechanism("pendulum")
    p = arm.params()  # the paper's m, L, g, b
    step = arm.casadi.open_loop_step(T / N, SUBSTEPS)

    opti = ca.Opti()
    X = opti.variable(2, N + 1)
    U = opti.variable(1, N)
    opti.minimize(ca.sumsqr(U) * (T / N))
    opti.subject_to(X[:, 0] == ca.DM(START))
    opti.subject_to(X[:, N] == ca.DM(TARGET))
    for k in range(N):  # continuity at the nodes: the shooting constraints
        opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k], p))
    opti.subject_to(opti.bounded(-TAU_MAX, U, TAU_MAX))
    # a straight line in theta is far from the swinging optimum but gives IPOPT a path to it
    opti.set_initial(X[0, :], np.linspace(START[0], TARGET[0], N + 1))
    opti.solver("ipopt", {"print_time": False}, {"print_level": print_level, "sb": "yes", "tol": 1e-10})

    started = time.perf_counter()
    solution = opti.solve()
    seconds = time.perf_counter() - started
    tau = np.atleast_1d(np.asarray(solution.value(U), dtype=np.float64))
    states = np.asarray(solution.value(X), dtype=np.float64).T
    return SwingUp(
        tau=tau,
        states=states,
        replayed=replay(tau),
        cost=float(solution.value(opti.f)),
        iterations=int(solution.stats()["iter_count"]),
        seconds=seconds,
    )


def replay(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The final state from START with ``tau`` held on each interval, run by the C simulator
    (``pendulum.simulate(torque=...)``: RK4 with the torque held over each step) at the shooting's
    sub-step, each interval's torque repeated over its SUBSTEPS steps."""
    run = pendulum.simulate(
        x0=START, torque=np.repeat(tau, SUBSTEPS), t_final=T, dt=T / N / SUBSTEPS, record_every=N * SUBSTEPS
    )
    return np.array([run.theta[-1], run.dtheta[-1]])


def main() -> None:
    result = solve()
    print(f"swing-up of the pendulum, N = {N}, T = {T} s, |tau| <= {TAU_MAX} N m")
    print(f"  IPOPT: {result.iterations} iterations, {result.seconds:.2f} s")
    print(f"  cost sum tau^2 dt = {result.cost:.6g} N^2 m^2 s, max |tau| = {np.max(np.abs(result.tau)):.6g}")
    print(
        f"  replayed through the C simulator: theta(T) - pi = {result.replayed[0] - math.pi:.3e} rad, "
        f"dtheta(T) = {result.replayed[1]:.3e} rad/s"
    )


if __name__ == "__main__":
    main()
