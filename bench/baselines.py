"""Baseline engines for the pendulum closed-loop benchmark.

The system is the paper's LQ-based computed-torque control of an actuated
pendulum with viscous friction:

    plant       theta' = omega
                omega' = -(g/L) sin(theta) - b/(m L^2) omega + tau/(m L^2)
    reference   theta_d = A cos(w t + phi) + offset
    controller  e = theta_d - theta,  de = dtheta_d - omega
                v = ddtheta_d + K1 e + K2 de                       (eq. 17)
                tau = m_c g_c L_c sin(theta) + b_c omega + m_c L_c^2 v (eq. 12)

Every fixed-step engine integrates the same closed loop with classic RK4,
evaluating the controller at every stage (so the reference is evaluated at
t, t + dt/2 and t + dt) and using t_k = k*dt rather than an accumulated sum,
so that the engines agree to rounding and differ only in how fast they are.

Each engine is a function ``engine(x0, dt, t_final, problem) -> x_final``
with ``x0`` and ``x_final`` of shape (N, 2).

The CasADi route (SX RK4 step -> mapaccum -> map -> generated C, -O2) is
generic: it takes the pendulum's :class:`Problem` above or an
:class:`ArmProblem`, whose closed loop is the generated CasADi function
``closed_loop`` of any model (``pendulum._generated.<model>.casadi_model``)
with its ``reference_sinusoid``; states are then (N, 2n). Anything that has to be built
first (C compilation, CasADi graphs) is built on the first call and cached,
so after one untimed warm-up call the engine can be timed with
:func:`time_call`.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HAND_C_SOURCE = HERE / "hand_c.c"
C_COMPILER = os.environ.get("CC", "cc")
C_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared")


# --------------------------------------------------------------------------
# Problem definition
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class PendulumParams:
    """Physical parameters (m, L, g, b) of a pendulum, SI units."""

    m: float = 0.1
    L: float = 0.15
    g: float = 9.81
    b: float = 5e-3


@dataclass(frozen=True)
class Reference:
    """theta_d(t) = A cos(w t + phi) + offset."""

    A: float = 0.1
    w: float = math.pi / 2
    phi: float = 0.0
    offset: float = 0.0


K1_SET1 = math.sqrt(20.0)
K2_SET1 = math.sqrt(2.0 * K1_SET1 + 20.0)


@dataclass(frozen=True)
class Problem:
    """Everything that defines one closed-loop simulation except x0 and dt.

    ``controller`` is the controller's model of the plant; it defaults to the
    plant itself (perfect model), in which case the closed loop reduces to the
    linear error dynamics e'' + K2 e' + K1 e = 0 (see :func:`analytic_final_state`).
    Frozen, hence hashable, so it can key the build caches.
    """

    plant: PendulumParams = PendulumParams()
    controller: PendulumParams = PendulumParams()
    reference: Reference = Reference()
    K1: float = K1_SET1
    K2: float = K2_SET1

    n_states = 2


@dataclass(frozen=True)
class ArmProblem:
    """The closed loop of a generated model (e.g. "arm2"), for the CasADi baseline.

    Every field is a flat tuple in the generated layout (metadata SLOTS), so the
    problem is hashable and keys the build caches: ``K`` is (K1_1, K2_1, K1_2, ...),
    ``plant`` and ``controller`` are parameter vectors, ``reference`` is the
    ``ref`` input of ``reference_sinusoid`` (amplitude, angular_frequency, phase,
    offset per joint).
    """

    model: str
    dof: int
    K: tuple[float, ...]
    plant: tuple[float, ...]
    controller: tuple[float, ...]
    reference: tuple[float, ...]

    @property
    def n_states(self) -> int:
        return 2 * self.dof

    @property
    def gains(self) -> np.ndarray:
        """(n, 2) rows [K1_i, K2_i]."""
        return np.array(self.K).reshape(self.dof, 2)


def arm_problem(model: str, reference: Reference = Reference()) -> ArmProblem:
    """The paper's workload on every joint of ``model``: Q1 = Q2 = 20, R = 1, default
    parameters for plant and controller, theta_d = 0.1 cos(pi t / 2)."""
    import importlib

    import pendulum

    meta = importlib.import_module(f"pendulum._generated.{model}.metadata")
    gains = pendulum.mechanism(model).lq_gains(20.0, 20.0, 1.0)
    params = tuple(float(row[2]) for row in meta.PARAMETERS)
    ref = (reference.A, reference.w, reference.phi, reference.offset)
    return ArmProblem(
        model, int(meta.DOF), tuple(gains.ravel().tolist()), params, params, ref * int(meta.DOF)
    )


AnyProblem = Problem | ArmProblem


DEFAULT_PROBLEM = Problem()
DEFAULT_DT = 1e-3
DEFAULT_T_FINAL = 10.0

Engine = Callable[[np.ndarray, float, float, Problem], np.ndarray]


def n_steps_for(t_final: float, dt: float) -> int:
    """Number of fixed steps; refuse a dt that does not divide t_final, since
    the engines would then stop at a different time than the reference."""
    n = round(t_final / dt)
    if n < 1 or abs(n * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ValueError(f"dt={dt} does not divide t_final={t_final}")
    return n


def _as_batch(x0: np.ndarray, width: int = 2) -> np.ndarray:
    """Initial states as a C-contiguous float64 (N, width) array."""
    x = np.ascontiguousarray(np.asarray(x0, dtype=np.float64))
    if x.ndim == 1:
        x = x.reshape(1, width)
    if x.ndim != 2 or x.shape[1] != width:
        raise ValueError(f"x0 must have shape (N, {width}), got {x.shape}")
    return x


# --------------------------------------------------------------------------
# Scalar closed loop (used by solve_ivp, DOP853 and as the spec of the others)
# --------------------------------------------------------------------------


def closed_loop_rhs(t: float, x: np.ndarray, problem: Problem = DEFAULT_PROBLEM) -> list[float]:
    """x' = plant(x, tau(x, t)) for one state x = (theta, omega)."""
    p, c, r = problem.plant, problem.controller, problem.reference
    theta, omega = float(x[0]), float(x[1])
    s = math.sin(theta)  # shared by the plant and the controller
    arg = r.w * t + r.phi
    theta_d = r.A * math.cos(arg) + r.offset
    dtheta_d = -r.A * r.w * math.sin(arg)
    ddtheta_d = -r.A * r.w * r.w * math.cos(arg)
    v = ddtheta_d + problem.K1 * (theta_d - theta) + problem.K2 * (dtheta_d - omega)
    tau = c.m * c.g * c.L * s + c.b * omega + c.m * c.L * c.L * v
    mL2 = p.m * p.L * p.L
    return [omega, -(p.g / p.L) * s - p.b / mL2 * omega + tau / mL2]


def _solve_ivp_final(
    x0: np.ndarray, t_final: float, problem: Problem, method: str, rtol: float, atol: float
) -> np.ndarray:
    from scipy.integrate import solve_ivp as _scipy_solve_ivp

    out = np.empty_like(x0)
    for i, xi in enumerate(x0):
        sol = _scipy_solve_ivp(
            closed_loop_rhs,
            (0.0, t_final),
            xi,
            method=method,
            rtol=rtol,
            atol=atol,
            args=(problem,),
        )
        if not sol.success:
            raise RuntimeError(f"{method} failed: {sol.message}")
        out[i] = sol.y[:, -1]
    return out


def solve_ivp(
    x0: np.ndarray,
    dt: float | None = None,
    t_final: float = DEFAULT_T_FINAL,
    problem: Problem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """scipy RK45, rtol=1e-8, atol=1e-10, Python right-hand side.

    ``dt`` is ignored (adaptive steps); it is accepted so that every engine
    has the same signature. Loops over trajectories, so use it with N=1.
    """
    return _solve_ivp_final(_as_batch(x0), t_final, problem, "RK45", 1e-8, 1e-10)


def reference_solution(
    x0: np.ndarray | None = None,
    t_final: float = DEFAULT_T_FINAL,
    problem: Problem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """Final state from scipy DOP853 at rtol=1e-12, atol=1e-14, shape (N, 2).

    This is the yardstick for the accuracy figures.
    """
    x = _as_batch(np.zeros(2) if x0 is None else x0)
    return _solve_ivp_final(x, t_final, problem, "DOP853", 1e-12, 1e-14)


def analytic_final_state(
    x0: np.ndarray | None = None,
    t_final: float = DEFAULT_T_FINAL,
    problem: Problem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """Closed-form final state, valid only when the controller's model equals
    the plant: then tau cancels the plant's dynamics and theta'' = v exactly,
    i.e. e'' + K2 e' + K1 e = 0. Used to check DOP853 itself.
    """
    if problem.controller != problem.plant:
        raise ValueError("closed form needs controller == plant")
    x = _as_batch(np.zeros(2) if x0 is None else x0)
    r, k1, k2 = problem.reference, problem.K1, problem.K2
    disc = complex(k2 * k2 - 4.0 * k1) ** 0.5
    s1, s2 = (-k2 + disc) / 2.0, (-k2 - disc) / 2.0  # distinct roots assumed
    T = t_final
    arg0, argT = r.phi, r.w * T + r.phi
    out = np.empty_like(x)
    for i, (th0, om0) in enumerate(x):
        e0 = r.A * math.cos(arg0) + r.offset - th0
        de0 = -r.A * r.w * math.sin(arg0) - om0
        # e(t) = c1 exp(s1 t) + c2 exp(s2 t), fitted to e(0), e'(0)
        c1 = (de0 - s2 * e0) / (s1 - s2)
        c2 = e0 - c1
        eT = (c1 * np.exp(s1 * T) + c2 * np.exp(s2 * T)).real
        deT = (c1 * s1 * np.exp(s1 * T) + c2 * s2 * np.exp(s2 * T)).real
        out[i, 0] = r.A * math.cos(argT) + r.offset - eT
        out[i, 1] = -r.A * r.w * math.sin(argT) - deT
    return out


def arm_analytic_q(t_final: float, problem: ArmProblem) -> np.ndarray:
    """Closed-form q(t_final) of every joint from x0 = 0, shape (n,): with the controller's
    model equal to the plant, computed torque leaves n decoupled error dynamics
    e_i'' + K2_i e_i' + K1_i e_i = 0, each the pendulum's closed form above."""
    if problem.controller != problem.plant:
        raise ValueError("closed form needs controller == plant")
    q = []
    for (k1, k2), ref in zip(problem.gains, np.reshape(problem.reference, (problem.dof, 4))):
        joint = Problem(reference=Reference(*map(float, ref)), K1=float(k1), K2=float(k2))
        q.append(analytic_final_state(np.zeros(2), t_final, joint)[0, 0])
    return np.array(q)


# --------------------------------------------------------------------------
# Build directory for compiled engines
# --------------------------------------------------------------------------


@functools.cache
def _build_dir() -> Path:
    """One temp dir per process; removed at interpreter exit. Loaded shared
    libraries stay usable after their file is unlinked (Linux, macOS)."""
    tmp = tempfile.TemporaryDirectory(prefix="pendulum_bench_")
    _KEEP_ALIVE.append(tmp)  # the TemporaryDirectory finaliser deletes it
    return Path(tmp.name)


_KEEP_ALIVE: list[tempfile.TemporaryDirectory] = []


def _compile_shared(source: Path, lib: Path) -> None:
    """cc -O2 -std=c99 -fPIC -shared source -o lib -lm, raising with the
    compiler's output on failure."""
    if shutil.which(C_COMPILER) is None:
        raise RuntimeError(f"C compiler {C_COMPILER!r} not found")
    cmd = [C_COMPILER, *C_FLAGS, str(source), "-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")


# --------------------------------------------------------------------------
# 1. hand-written C
# --------------------------------------------------------------------------


class HandCParams(ctypes.Structure):
    """Mirror of ``hand_c_params`` in hand_c.c (14 doubles, same order)."""

    _fields_ = [
        (name, ctypes.c_double)
        for name in (
            "m",
            "L",
            "g",
            "b",
            "m_c",
            "L_c",
            "g_c",
            "b_c",
            "K1",
            "K2",
            "A",
            "w",
            "phi",
            "offset",
        )
    ]

    @classmethod
    def from_problem(cls, problem: Problem) -> HandCParams:
        p, c, r = problem.plant, problem.controller, problem.reference
        return cls(
            p.m,
            p.L,
            p.g,
            p.b,
            c.m,
            c.L,
            c.g,
            c.b,
            problem.K1,
            problem.K2,
            r.A,
            r.w,
            r.phi,
            r.offset,
        )


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


@functools.cache
def _hand_c_lib() -> ctypes.CDLL:
    """Compile hand_c.c once per process and load it in-process."""
    lib_path = _build_dir() / "hand_c.so"
    _compile_shared(HAND_C_SOURCE, lib_path)
    lib = ctypes.CDLL(str(lib_path))
    fn = lib.hand_c_run
    fn.argtypes = [
        ctypes.c_long,
        _DOUBLE_P,
        ctypes.c_double,
        ctypes.c_long,
        ctypes.POINTER(HandCParams),
        _DOUBLE_P,
    ]
    fn.restype = None
    return lib


def hand_c(
    x0: np.ndarray,
    dt: float = DEFAULT_DT,
    t_final: float = DEFAULT_T_FINAL,
    problem: Problem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """Plain hand-written C RK4 loop (hand_c.c), single thread, via ctypes."""
    x = _as_batch(x0)
    n_steps = n_steps_for(t_final, dt)
    out = np.empty_like(x)
    params = HandCParams.from_problem(problem)
    _hand_c_lib().hand_c_run(
        x.shape[0],
        x.ctypes.data_as(_DOUBLE_P),
        dt,
        n_steps,
        ctypes.byref(params),
        out.ctypes.data_as(_DOUBLE_P),
    )
    return out


# --------------------------------------------------------------------------
# 2./3. CasADi: SX RK4 step -> mapaccum over steps -> map over trajectories
# --------------------------------------------------------------------------


def casadi_rhs(problem: AnyProblem):
    """The closed loop x' = f(t, x) as a function of SX (t, x), x of length problem.n_states.

    For the pendulum it is the formulas above; for an :class:`ArmProblem` the generated
    ``reference_sinusoid`` and ``closed_loop`` of its model, called on SX arguments (so they
    are inlined and the numeric K and parameters are folded into the expression).
    """
    import casadi as ca

    if isinstance(problem, ArmProblem):
        import importlib

        functions = importlib.import_module(f"pendulum._generated.{problem.model}.casadi_model").FUNCTIONS
        closed_loop, reference = functions["closed_loop"], functions["reference_sinusoid"]
        columns = (problem.K, problem.plant, problem.controller, problem.reference)
        K, plant, ctrl, ref = (ca.DM(list(v)) for v in columns)

        def f_arm(t, x):
            x_ref, a_ref = reference(t, ref)
            xdot, _u = closed_loop(x, x_ref, a_ref, K, plant, ctrl)
            return xdot

        return f_arm

    p, c, r = problem.plant, problem.controller, problem.reference
    mL2 = p.m * p.L * p.L

    def f(t, x):
        theta, omega = x[0], x[1]
        s = ca.sin(theta)  # shared by the plant and the controller
        arg = r.w * t + r.phi
        theta_d = r.A * ca.cos(arg) + r.offset
        dtheta_d = -r.A * r.w * ca.sin(arg)
        ddtheta_d = -r.A * r.w * r.w * ca.cos(arg)
        v = ddtheta_d + problem.K1 * (theta_d - theta) + problem.K2 * (dtheta_d - omega)
        tau = c.m * c.g * c.L * s + c.b * omega + c.m * c.L * c.L * v
        return ca.vertcat(omega, -(p.g / p.L) * s - p.b / mL2 * omega + tau / mL2)

    return f


def casadi_step(problem: AnyProblem, dt: float):
    """One RK4 step as an SX Function of z = (x, k) -> z_next, x of length problem.n_states.

    The step index k is folded into the state (k -> k + 1, exact in floating
    point) so that t = k*dt exactly as in the other engines, and mapaccum needs
    no time input; the reference is evaluated at t, t + dt/2 and t + dt.
    """
    import casadi as ca

    f, nx = casadi_rhs(problem), problem.n_states
    z = ca.SX.sym("z", nx + 1)
    x, k = z[:nx], z[nx]
    t = k * dt
    h = 0.5 * dt
    k1 = f(t, x)
    k2 = f(t + h, x + h * k1)
    k3 = f(t + h, x + h * k2)
    k4 = f(t + dt, x + dt * k3)
    z_next = ca.vertcat(x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), k + 1.0)
    return ca.Function("rk4_step", [z], [z_next])


@functools.cache
def casadi_batch_function(problem: AnyProblem, dt: float, n_steps: int, n_traj: int):
    """(nx + 1, N) initial z -> (nx + 1, N) final z.

    mapaccum over the steps (CasADi builds it as a base-10 tree of unrolled
    calls, i.e. loops, not 10^4 inlined copies); only its last column is kept,
    so each trajectory needs a (nx + 1) x n_steps work buffer that the serial map
    reuses. map over trajectories is 'serial': one thread.
    """
    import casadi as ca

    step = casadi_step(problem, dt)
    accum = step.mapaccum("rk4_accum", n_steps)
    z0 = ca.MX.sym("z0", problem.n_states + 1)
    final = ca.Function("rk4_final", [z0], [accum(z0)[:, n_steps - 1]])
    return final.map("closed_loop_batch", "serial", n_traj, [], [])


@functools.cache
def _casadi_compiled(problem: AnyProblem, dt: float, n_steps: int, n_traj: int):
    """Generate C for the batch Function, compile with cc -O2, load it back
    with casadi.external. Cached per (problem, dt, n_steps, N), since N and
    dt are baked into the generated code."""
    import casadi as ca

    fn = casadi_batch_function(problem, dt, n_steps, n_traj)
    tag = f"cg_{len(_casadi_compiled_tags)}"
    _casadi_compiled_tags.append(tag)
    build = _build_dir()
    cg = ca.CodeGenerator(f"{tag}.c", {"with_header": False})
    cg.add(fn)
    cg.generate(str(build) + os.sep)
    lib = build / f"{tag}.so"
    _compile_shared(build / f"{tag}.c", lib)
    return ca.external(fn.name(), str(lib))


_casadi_compiled_tags: list[str] = []


def _z0(x: np.ndarray) -> np.ndarray:
    """(N, nx) states -> (nx + 1, N) CasADi layout with step index 0 appended."""
    return np.vstack([x.T, np.zeros((1, x.shape[0]))])


def _final_states(build, x0: np.ndarray, dt: float, t_final: float, problem: AnyProblem) -> np.ndarray:
    """Run a batch Function from ``build(problem, dt, n_steps, n_traj)``: (N, nx) final states."""
    x = _as_batch(x0, problem.n_states)
    fn = build(problem, dt, n_steps_for(t_final, dt), x.shape[0])
    return np.asarray(fn(_z0(x)))[: problem.n_states].T.copy()


def casadi_codegen(
    x0: np.ndarray,
    dt: float = DEFAULT_DT,
    t_final: float = DEFAULT_T_FINAL,
    problem: AnyProblem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """CasADi-generated C, compiled -O2, called through casadi.external."""
    return _final_states(_casadi_compiled, x0, dt, t_final, problem)


def casadi_vm(
    x0: np.ndarray,
    dt: float = DEFAULT_DT,
    t_final: float = DEFAULT_T_FINAL,
    problem: AnyProblem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """The same batch Function evaluated by CasADi's virtual machine."""
    return _final_states(casadi_batch_function, x0, dt, t_final, problem)


# --------------------------------------------------------------------------
# 4. NumPy
# --------------------------------------------------------------------------


def numpy_rk4(
    x0: np.ndarray,
    dt: float = DEFAULT_DT,
    t_final: float = DEFAULT_T_FINAL,
    problem: Problem = DEFAULT_PROBLEM,
) -> np.ndarray:
    """Pure NumPy RK4, vectorised over trajectories (the time loop is Python).

    All trajectories share t, so the reference is a scalar per stage and only
    the state-dependent terms are array operations.
    """
    x = _as_batch(x0)
    n_steps = n_steps_for(t_final, dt)
    p, c, r = problem.plant, problem.controller, problem.reference
    mL2 = p.m * p.L * p.L
    g_over_L, b_over_mL2, inv_mL2 = p.g / p.L, p.b / mL2, 1.0 / mL2
    mgL_c, b_c, mL2_c = c.m * c.g * c.L, c.b, c.m * c.L * c.L
    K1, K2 = problem.K1, problem.K2

    def f(t: float, th: np.ndarray, om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        arg = r.w * t + r.phi
        theta_d = r.A * math.cos(arg) + r.offset
        dtheta_d = -r.A * r.w * math.sin(arg)
        ddtheta_d = -r.A * r.w * r.w * math.cos(arg)
        s = np.sin(th)
        v = ddtheta_d + K1 * (theta_d - th) + K2 * (dtheta_d - om)
        tau = mgL_c * s + b_c * om + mL2_c * v
        return om, -g_over_L * s - b_over_mL2 * om + tau * inv_mL2

    th, om = x[:, 0].copy(), x[:, 1].copy()
    h = 0.5 * dt
    for k in range(n_steps):
        t = k * dt
        k1t, k1o = f(t, th, om)
        k2t, k2o = f(t + h, th + h * k1t, om + h * k1o)
        k3t, k3o = f(t + h, th + h * k2t, om + h * k2o)
        k4t, k4o = f(t + dt, th + dt * k3t, om + dt * k3o)
        th = th + dt / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        om = om + dt / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    return np.column_stack([th, om])


ENGINES: dict[str, Engine] = {
    "hand_c": hand_c,
    "casadi_codegen": casadi_codegen,
    "casadi_vm": casadi_vm,
    "numpy_rk4": numpy_rk4,
    "solve_ivp": solve_ivp,
}
FIXED_STEP_ENGINES = ("hand_c", "casadi_codegen", "casadi_vm", "numpy_rk4")


# --------------------------------------------------------------------------
# Measuring
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Timing:
    """Wall times of repeated calls; the median is the figure to report
    because shared machines are noisy and the median ignores outliers."""

    seconds: tuple[float, ...]

    @property
    def median(self) -> float:
        return float(np.median(self.seconds))

    @property
    def spread(self) -> float:
        """(max - min) / median, a rough noise indicator."""
        return (max(self.seconds) - min(self.seconds)) / self.median


def time_call(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> Timing:
    """Median-ready wall times (time.perf_counter) of ``repeats`` calls after
    ``warmup`` untimed calls (which also trigger any build/compile)."""
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    for _ in range(warmup):
        fn()
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        seconds.append(time.perf_counter() - t0)
    return Timing(tuple(seconds))


def ns_per_step(seconds: float, n_traj: int, n_steps: int) -> float:
    """Wall time per (trajectory x RK4 step), in ns."""
    return seconds * 1e9 / (n_traj * n_steps)


def us_per_trajectory(seconds: float, n_traj: int) -> float:
    """Wall time per whole trajectory, in us."""
    return seconds * 1e6 / n_traj
