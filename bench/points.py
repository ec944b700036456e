"""The point API, ``pendulum.model(backend)``: what a call over many points and a single call cost.

Figures are medians of round-robin rounds (one sample of every cell per round, so that the
machine's drift touches all alike); a single-call sample is the mean of ``inner`` calls. Each
figure is compared with baselines timed in the same rounds:

- ``numpy``: the same formulas written by hand with NumPy arrays (what a user would otherwise
  write for many points), and with ``math`` on floats for a single point;
- ``cffi_loop``: the previous C path, a Python loop of one cffi call per point (measured on
  fewer points: it costs microseconds a point);
- ``floor``: the generated ``_points`` function called through cffi on buffers made beforehand,
  without validation: what is left is the C itself and one cffi call.

The arms (``pendulum.mechanism(name)``, :func:`measure_mechanisms`) time ``forward_dynamics`` on
the same number of points against the CasADi backend and ``numpy_solve``: ``np.linalg.solve`` of
the batched M(q) qdd = tau - h alone, with M and h computed beforehand (a lower bound of any
NumPy route that has M and h).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import pendulum
from pendulum.core.backends import native

N_POINTS = 100_000
N_LOOP = 2_000  # points of the cffi_loop baseline
P = pendulum.PendulumParams()
K = pendulum.lq_gains(20.0, 20.0, 1.0)


@dataclass(frozen=True)
class Cell:
    function: str  # "xdot" or "closed_loop"
    engine: str
    points: int  # points per call; 1 = a single call
    run: Callable[[], object]
    inner: int  # calls per sample


@dataclass
class PointRow:
    function: str
    engine: str
    points: int
    ns_per_point: float | None
    us_per_call: float | None
    median_s: float
    repeats: int


def _numpy_xdot(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    mL2 = P.m * P.L * P.L
    th, om = x[:, 0], x[:, 1]
    return np.column_stack([om, -(P.g / P.L) * np.sin(th) - P.b / mL2 * om + u / mL2])


def _numpy_closed_loop(
    x: np.ndarray, x_ref: np.ndarray, a_ref: np.ndarray, gains: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    th, om = x[:, 0], x[:, 1]
    s = np.sin(th)
    v = a_ref + gains[0] * (x_ref[:, 0] - th) + gains[1] * (x_ref[:, 1] - om)
    tau = P.m * P.g * P.L * s + P.b * om + P.m * P.L * P.L * v
    mL2 = P.m * P.L * P.L
    return np.column_stack([om, -(P.g / P.L) * s - P.b / mL2 * om + tau / mL2]), tau


def _math_xdot(x: tuple[float, float], u: float) -> tuple[float, float]:
    mL2 = P.m * P.L * P.L
    return x[1], -(P.g / P.L) * math.sin(x[0]) - P.b / mL2 * x[1] + u / mL2


def _math_closed_loop(
    x: tuple[float, float], x_ref: tuple[float, float], a_ref: float, gains: tuple[float, float]
) -> tuple[tuple[float, float], float]:
    s = math.sin(x[0])
    v = a_ref + gains[0] * (x_ref[0] - x[0]) + gains[1] * (x_ref[1] - x[1])
    tau = P.m * P.g * P.L * s + P.b * x[1] + P.m * P.L * P.L * v
    mL2 = P.m * P.L * P.L
    return (x[1], -(P.g / P.L) * s - P.b / mL2 * x[1] + tau / mL2), tau


def _cffi_loop(function: str, inputs: list[np.ndarray], out_sizes: list[int]) -> Callable[[], object]:
    """One cffi call of the plain generated function per point, as model("c") did before."""
    ffi, lib = native("pendulum")
    fn = getattr(lib, f"pendulum_{function}")
    count = inputs[0].shape[0]

    def run() -> list[np.ndarray]:
        outputs = [np.empty((count, s)) for s in out_sizes]
        arrays = [*inputs, *outputs]
        pointers = [ffi.cast("double *", ffi.from_buffer(a, require_writable=False)) for a in arrays]
        sizes = [a.shape[1] for a in arrays]
        for i in range(count):
            fn(*[p + i * s for p, s in zip(pointers, sizes)])
        return outputs

    return run


def _floor(function: str, inputs: list[np.ndarray], out_sizes: list[int]) -> Callable[[], object]:
    """The _points function on buffers made once: no validation, no allocation."""
    ffi, lib = native("pendulum")
    fn = getattr(lib, f"pendulum_{function}_points")
    count = max(a.shape[0] for a in inputs)
    outputs = [np.empty((count, s)) for s in out_sizes]
    args: list[object] = [count]
    for a in inputs:
        args += [ffi.from_buffer("double[]", a), 0 if a.shape[0] == 1 else a.shape[1]]
    args += [ffi.from_buffer("double[]", o) for o in outputs]

    def run() -> None:
        fn(*args)

    return run


def cells(inner: int) -> list[Cell]:
    rng = np.random.default_rng(0)
    n = N_POINTS
    x, x_ref = rng.uniform(-1, 1, (n, 2)), rng.uniform(-1, 1, (n, 2))
    u, a_ref = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    p_row, k_row = P.as_array()[np.newaxis], K[np.newaxis]
    c, ca = pendulum.model("c"), pendulum.model("casadi")
    x1, xr1, u1, a1 = x[0], x_ref[0], float(u[0]), float(a_ref[0])
    x1t, xr1t, k1t = tuple(x1.tolist()), tuple(xr1.tolist()), tuple(K.tolist())
    m = N_LOOP
    loop_xdot = [x[:m], u[:m, None], np.repeat(p_row, m, 0)]
    loop_cl = [x[:m], x_ref[:m], a_ref[:m, None], np.repeat(k_row, m, 0), np.repeat(p_row, m, 0)]
    loop_cl.append(loop_cl[-1])
    floor_xdot = [x, u[:, None].copy(), p_row]
    floor_cl = [x, x_ref, a_ref[:, None].copy(), k_row, p_row, p_row]
    return [
        Cell("xdot", "c", n, lambda: c.xdot(x, u), 1),
        Cell("xdot", "casadi", n, lambda: ca.xdot(x, u), 1),
        Cell("xdot", "numpy", n, lambda: _numpy_xdot(x, u), 1),
        Cell("xdot", "floor", n, _floor("xdot", floor_xdot, [2]), 1),
        Cell("xdot", "cffi_loop", m, _cffi_loop("xdot", loop_xdot, [2]), 1),
        Cell("closed_loop", "c", n, lambda: c.closed_loop(x, x_ref, a_ref, K), 1),
        Cell("closed_loop", "casadi", n, lambda: ca.closed_loop(x, x_ref, a_ref, K), 1),
        Cell("closed_loop", "numpy", n, lambda: _numpy_closed_loop(x, x_ref, a_ref, K), 1),
        Cell("closed_loop", "floor", n, _floor("closed_loop", floor_cl, [2, 1]), 1),
        Cell("closed_loop", "cffi_loop", m, _cffi_loop("closed_loop", loop_cl, [2, 1]), 1),
        Cell("xdot", "c", 1, lambda: c.xdot(x1, u1), inner),
        Cell("xdot", "casadi", 1, lambda: ca.xdot(x1, u1), max(1, inner // 10)),
        Cell("xdot", "numpy", 1, lambda: _math_xdot(x1t, u1), inner),
        Cell("xdot", "floor", 1, _floor("xdot", [x[:1], u[:1, None].copy(), p_row], [2]), inner),
        Cell("closed_loop", "c", 1, lambda: c.closed_loop(x1, xr1, a1, K), inner),
        Cell("closed_loop", "casadi", 1, lambda: ca.closed_loop(x1, xr1, a1, K), max(1, inner // 10)),
        Cell("closed_loop", "numpy", 1, lambda: _math_closed_loop(x1t, xr1t, a1, k1t), inner),
        Cell(
            "closed_loop",
            "floor",
            1,
            _floor("closed_loop", [x[:1], x_ref[:1], a_ref[:1, None].copy(), k_row, p_row, p_row], [2, 1]),
            inner,
        ),
    ]


def mechanism_cells(models: tuple[str, ...]) -> tuple[list[Cell], dict[str, float]]:
    """forward_dynamics of each model on N_POINTS seeded points: c, casadi and numpy_solve, and
    the largest difference of each baseline from c (name -> value)."""
    rng = np.random.default_rng(0)
    todo, agreement = [], {}
    for model in models:
        c, ca = pendulum.mechanism(model), pendulum.mechanism(model, "casadi")
        q, qd, tau = rng.uniform(-1, 1, (3, N_POINTS, c.dof))
        M, h = c.mass_matrix(q), c.inverse_dynamics(q, qd, np.zeros_like(q))  # h = tau at qdd = 0
        function = f"{model}.forward_dynamics"
        runs = {
            "c": lambda c=c, q=q, qd=qd, tau=tau: c.forward_dynamics(q, qd, tau),
            "casadi": lambda ca=ca, q=q, qd=qd, tau=tau: ca.forward_dynamics(q, qd, tau),
            "numpy_solve": lambda M=M, b=(tau - h)[..., np.newaxis]: np.linalg.solve(M, b)[..., 0],
        }
        reference = runs["c"]()
        for engine, run in runs.items():
            todo.append(Cell(function, engine, N_POINTS, run, 1))
            if engine != "c":
                agreement[f"{function}: max |{engine} - c|"] = float(np.abs(run() - reference).max())
    return todo, agreement


def measure_mechanisms(models: tuple[str, ...], repeats: int) -> tuple[list[PointRow], dict[str, float]]:
    todo, agreement = mechanism_cells(models)
    return measure(repeats, todo=todo), agreement


def mechanism_targets(rows: list[PointRow], agreement: dict[str, float]) -> list[dict[str, object]]:
    """Ratios of the baselines to the C backend per point, and the routes' agreement (<= 1e-9)."""
    out: list[dict[str, object]] = []
    for function in dict.fromkeys(r.function for r in rows):
        many = _figure(rows, function, "c", False)
        out.append({"target": f"{function} c, {N_POINTS} points [ns/point]", "value": round(many, 3)})
        for engine in ("casadi", "numpy_solve"):
            value = _figure(rows, function, engine, False) / many
            out.append({"target": f"{function}: {engine} / c per point", "value": round(value, 3)})
    for name, value in agreement.items():
        out.append({"target": name, "value": float(f"{value:.4g}"), "rule": "<= 1e-09", "met": value <= 1e-9})
    return out


def measure(repeats: int, inner: int = 2000, todo: list[Cell] | None = None) -> list[PointRow]:
    """Every cell (default: the pendulum's) timed round-robin, ``repeats`` rounds after one
    warm-up of each."""
    todo = cells(inner) if todo is None else todo
    for cell in todo:
        cell.run()
    seconds: list[list[float]] = [[] for _ in todo]
    for _ in range(repeats):
        for cell, times in zip(todo, seconds):
            run, calls = cell.run, cell.inner
            start = time.perf_counter()
            for _ in range(calls):
                run()
            times.append((time.perf_counter() - start) / calls)
    rows = []
    for cell, times in zip(todo, seconds):
        median = float(np.median(times))
        many = cell.points > 1
        row = PointRow(
            function=cell.function,
            engine=cell.engine,
            points=cell.points,
            ns_per_point=median * 1e9 / cell.points if many else None,
            us_per_call=None if many else median * 1e6,
            median_s=median,
            repeats=repeats,
        )
        figure = f"{row.ns_per_point:10.1f} ns/point" if many else f"{row.us_per_call:10.2f} us/call "
        print(f"  {cell.function:<12} {cell.engine:<11} points={cell.points:<7} {figure}", flush=True)
        rows.append(row)
    return rows


def _figure(rows: list[PointRow], function: str, engine: str, single: bool) -> float:
    for r in rows:
        if (r.function, r.engine, r.points == 1) == (function, engine, single):
            value = r.us_per_call if single else r.ns_per_point
            return float(value or 0.0)
    raise KeyError((function, engine, single))


def targets(rows: list[PointRow]) -> list[dict[str, object]]:
    """Issue 7's point-API targets (absolute, as the issue states them), then ratios to the
    baselines of this run."""
    checks: list[tuple[str, float, str, float | None]] = []
    for function in ("xdot", "closed_loop"):
        many, one = _figure(rows, function, "c", False), _figure(rows, function, "c", True)
        checks += [
            (f"{function} c, {N_POINTS} points [ns/point]", many, "<=", 50.0),
            (f"{function} c, single call [us]", one, "<=", 20.0),
            (
                f"{function}: cffi_loop / c per point",
                _figure(rows, function, "cffi_loop", False) / many,
                "",
                None,
            ),
            (f"{function}: numpy / c per point", _figure(rows, function, "numpy", False) / many, "", None),
            (f"{function}: c / floor per point", many / _figure(rows, function, "floor", False), "", None),
            (f"{function}: casadi / c per point", _figure(rows, function, "casadi", False) / many, "", None),
            (f"{function}: c / math single call", one / _figure(rows, function, "numpy", True), "", None),
            (f"{function}: c / floor single call", one / _figure(rows, function, "floor", True), "", None),
            (f"{function}: casadi / c single call", _figure(rows, function, "casadi", True) / one, "", None),
        ]
    out = []
    for name, value, op, bound in checks:
        entry: dict[str, object] = {"target": name, "value": round(value, 3)}
        if bound is not None:
            entry |= {"rule": f"{op} {bound:g}", "met": bool(value <= bound)}
        out.append(entry)
    return out


def print_targets(checks: list[dict[str, object]]) -> None:
    for c in checks:
        value = "not available" if c["value"] is None else f"{c['value']:g}"
        if "met" in c:
            status = "n/a    " if c["value"] is None else "met    " if c["met"] else "NOT MET"
            print(f"  {status}  {c['target']}: {value} (want {c['rule']})")
        else:
            print(f"           {c['target']}: {value}")
