"""The region of attraction of an LQR design, estimated on the batch engine.

:func:`region_of_attraction` estimates the largest level set V(x) = e' S e <= rho, e = x ⊖ x_eq
(angles wrapped, :func:`pendulum.core.linear_design.state_difference`), S the Riccati solution of
:meth:`pendulum.Mechanism.lqr`, whose sampled states all converge under the saturated LQR
u = sat(u_eq - K e) (:class:`pendulum.LQRController`, run by the C driver). That rho is the switch
level of :func:`pendulum.swingup_controller` (``rho=``) and of :class:`pendulum.SwitchedController`.
:func:`basin_slice` simulates the basin itself on a 2-D slice through x_eq, for the figure
:func:`pendulum.figures.roa_figure`.

Converged: the trajectory did not diverge (the engine's flag) and its final state is within
``tolerance`` of x_eq in every coordinate, max_j |(x(T) ⊖ x_eq)_j| < tolerance [rad, rad/s].

The estimate (a sampled one: no sampling proves a region of attraction):

1. Explore: ``samples // 2`` trajectories, directions z uniform on the unit sphere of R^2n, each
   started on the level surface of every level of a geometric ladder (``levels`` levels over
   ``rho_range``), x0 = x_eq + sqrt(level) L^-T z with S = L L' (so V(x0) = level exactly).
2. Refine: the other half, in ``ROUNDS`` ladders of ``levels`` levels, each centred on the
   estimate so far and spanning its bracket's ratio squared (so the bracket shrinks to about its
   (2 / (levels - 1))-th power each round), on fresh directions and on jittered copies of the
   directions that failed first (the boundary is where the ellipsoid first touches the basin's
   edge: near them). If the lowest level of the default range already fails, the explore ladder
   is run again ``EXTEND_BY`` lower (at most ``EXTENSIONS`` times).
3. rho = the largest level tested below the smallest failing level rho_fail: every sampled state
   at a level below rho_fail converged. ``resolution`` = rho_fail / rho (about the refined
   ladder's last ratio). No failure up to the top of the range: ``bounded`` False, rho the top.
4. Validate: ``validation_samples`` fresh states uniform inside the ellipsoid V <= rho, each
   simulated: ``validation_failures`` counts the ones that did not converge. A failure means the
   search's directions missed part of the boundary (too few samples for the dimension): every
   sampled state below ``validation_min_failing_level`` converged, the smaller, safer bound.

The default range tops out at the level where the ellipsoid first reaches an angle error of pi
(beyond it the wrapped error of a state is no longer the point sampled) and starts 10^-3 below the
smaller of that and the largest level on which the LQR does not saturate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core import _engine
from pendulum.core._checks import finite_array, low_high, positive_int, scalar_with_rule
from pendulum.core._repr import compact_repr
from pendulum.core._saturation_noise import seed_value
from pendulum.core.batch import BatchResult
from pendulum.core.linear_design import state_difference
from pendulum.core.mechanism import Mechanism, ParamsMapping, mechanism
from pendulum.core.state_feedback import LQRController

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: The horizon [s] and step [s] of each trajectory: the rig's benchmark's 10 s at 2 ms.
T_FINAL = 10.0
DT = 2e-3
#: Converged: max_j |(x(T) ⊖ x_eq)_j| below this [rad, rad/s].
TOLERANCE = 1e-2
#: Levels of each ladder (explore and refine).
LEVELS = 24
#: Fresh states checked inside the estimated ellipsoid.
VALIDATION_SAMPLES = 10_000
#: The default range's bottom, below min(the unsaturated level, the angle-pi level).
RANGE_BELOW = 1e-3
#: When the default range's lowest level already fails: the ladder again this factor lower, at
#: most this many times.
EXTEND_BY = 1e3
#: The refine ladders, each centred on the estimate so far (the resolution shrinks to about
#: resolution^(2 / (levels - 1)) in each).
ROUNDS = 2
EXTENSIONS = 3
#: The spread of the jittered copies of the first-failing directions (on the unit sphere).
JITTER = 0.1
MAX_SAMPLES = 10**7
DEFAULT_GRID = (101, 101)
MAX_GRID = 2048


@dataclass(frozen=True, repr=False)
class RegionOfAttraction:
    """A sampled estimate of the largest level set e' S e <= rho (e = x ⊖ x_eq) that converges.

    Attributes
    ----------
    model : str
        The model's name.
    x_eq : ndarray (2n,)
        The equilibrium.
    u_eq : ndarray (m,)
        The input that holds it.
    K : ndarray (m, 2n)
        The LQR gain, u = sat(u_eq - K e).
    S : ndarray (2n, 2n)
        The Riccati solution: V(x) = e' S e.
    rho : float
        The estimate: every sampled state with V below ``rho_fail`` converged, and ``rho`` is the
        largest level tested below it.
    rho_fail : float
        The smallest level at which a sampled state failed (inf: none did).
    resolution : float
        rho_fail / rho (inf when unbounded).
    bounded : bool
        A sampled state failed within the range; False: rho is the range's top.
    failing_state : ndarray (2n,)
        The state that failed at rho_fail (NaN when none did): just outside the estimate.
    rho_range : tuple of float
        The (low, high) levels of the explore ladder.
    levels : ndarray
        Every level tested, ascending.
    samples : int
        The trajectories of the search (explore and refine).
    validation_samples : int
        The fresh states simulated inside V <= rho.
    validation_failures : int
        How many of them did not converge (0 expected).
    validation_min_failing_level : float
        The smallest V of a failing validation state (NaN when none failed).
    tolerance : float
        Converged: max_j |(x(T) ⊖ x_eq)_j| < tolerance.
    tau_max : ndarray (m,) or None
        The torque limits the LQR saturated at (None: none).
    t_final, dt : float
        Each trajectory's horizon and step [s].
    control_period : float or None
        The sample period of the LQR [s] (None: continuous).
    seed : int
        The seed of the sampled directions.
    seconds : float
        The wall time of the estimate (search and validation).
    """

    model: str
    x_eq: Array
    u_eq: Array
    K: Array
    S: Array
    rho: float
    rho_fail: float
    resolution: float
    bounded: bool
    failing_state: Array
    rho_range: tuple[float, float]
    levels: Array
    samples: int
    validation_samples: int
    validation_failures: int
    validation_min_failing_level: float
    tolerance: float
    tau_max: Array | None
    t_final: float
    dt: float
    control_period: float | None
    seed: int
    seconds: float

    def __repr__(self) -> str:
        parts = [
            f"model={self.model!r}",
            f"rho={self.rho:.4g}",
            f"rho_fail={self.rho_fail:.4g}",
            f"resolution={self.resolution:.3g}",
            f"samples={self.samples}",
            f"validation_failures={self.validation_failures}/{self.validation_samples}",
            f"seconds={self.seconds:.3g}",
        ]
        return compact_repr(type(self).__name__, parts)

    def level(self, x: ArrayLike) -> Array:
        """V(x) = (x ⊖ x_eq)' S (x ⊖ x_eq), angles wrapped.

        Parameters
        ----------
        x : array_like (..., 2n)
            States.

        Returns
        -------
        ndarray (...)
        """
        e = state_difference(finite_array("x", x, len(self.x_eq)), self.x_eq, len(self.x_eq) // 2)
        return np.asarray(np.einsum("...i,ij,...j->...", e, self.S, e), dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (inf as None)."""

        def number(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "model": self.model,
            "x_eq": self.x_eq.tolist(),
            "u_eq": self.u_eq.tolist(),
            "K": self.K.tolist(),
            "S": self.S.tolist(),
            "rho": number(self.rho),
            "rho_fail": number(self.rho_fail),
            "resolution": number(self.resolution),
            "bounded": self.bounded,
            "failing_state": [number(v) for v in self.failing_state],
            "rho_range": list(self.rho_range),
            "samples": self.samples,
            "validation_samples": self.validation_samples,
            "validation_failures": self.validation_failures,
            "validation_min_failing_level": number(self.validation_min_failing_level),
            "tolerance": self.tolerance,
            "tau_max": None if self.tau_max is None else self.tau_max.tolist(),
            "t_final": self.t_final,
            "dt": self.dt,
            "control_period": self.control_period,
            "seed": self.seed,
            "seconds": self.seconds,
        }


@dataclass(frozen=True, repr=False)
class BasinSlice:
    """The simulated basin of the saturated LQR on a 2-D slice through x_eq.

    Every 2-D array is (len(y_values), len(x_values)); the state's other coordinates are x_eq's.

    Attributes
    ----------
    model : str
        The model's name.
    axes : tuple of int
        The state coordinates on the (x, y) axes.
    axis_names : tuple of str
        Their names (the model's state names).
    x_values, y_values : ndarray
        The coordinates' values on the grid (the state, not its difference from x_eq).
    converged : ndarray of bool
        The trajectory from that state converged.
    diverged : ndarray of bool
        The engine flagged it diverged.
    x_eq : ndarray (2n,)
        The equilibrium.
    K, S : ndarray
        The LQR's gain and Riccati solution.
    tolerance : float
        Converged: max_j |(x(T) ⊖ x_eq)_j| < tolerance.
    tau_max : ndarray (m,) or None
        The torque limits (None: none).
    t_final, dt : float
        Each trajectory's horizon and step [s].
    control_period : float or None
        The LQR's sample period [s] (None: continuous).
    seconds : float
        The wall time of the batch.
    """

    model: str
    axes: tuple[int, int]
    axis_names: tuple[str, str]
    x_values: Array
    y_values: Array
    converged: BoolArray
    diverged: BoolArray
    x_eq: Array
    K: Array
    S: Array
    tolerance: float
    tau_max: Array | None
    t_final: float
    dt: float
    control_period: float | None
    seconds: float

    def __repr__(self) -> str:
        parts = [
            f"model={self.model!r}",
            f"axes={self.axis_names}",
            f"grid={len(self.y_values)}x{len(self.x_values)}",
            f"converged={int(np.count_nonzero(self.converged))}",
            f"diverged={int(np.count_nonzero(self.diverged))}",
            f"seconds={self.seconds:.3g}",
        ]
        return compact_repr(type(self).__name__, parts)


@dataclass(frozen=True)
class _Design:
    """A validated LQR design and the settings of its runs."""

    mech: Mechanism
    x_eq: Array
    u_eq: Array
    K: Array
    S: Array
    plant: ParamsMapping
    tau_max: Array | None
    t_final: float
    dt: float
    control_period: float | None
    tolerance: float
    threads: int | None
    steps: int

    @property
    def law(self) -> LQRController:
        return LQRController(K=self.K, x_eq=self.x_eq, u_eq=self.u_eq)

    def run(self, x0: Array, progress: _engine.Progress | None) -> BatchResult:
        return self.mech.simulate_batch(
            x0,
            control=self.law,
            plant=self.plant,
            t_final=self.t_final,
            dt=self.dt,
            control_period=self.control_period,
            tau_max=np.inf if self.tau_max is None else self.tau_max,
            threads=self.threads,
            progress=progress,
        )

    def converged(self, batch: BatchResult) -> BoolArray:
        """Not diverged and max_j |(x(T) ⊖ x_eq)_j| < tolerance (NaN final states fail)."""
        error = np.abs(state_difference(batch.final_state, self.x_eq, self.mech.dof))
        with np.errstate(invalid="ignore"):
            near = np.max(error, axis=1) < self.tolerance
        return np.asarray(near & ~batch.diverged, dtype=np.bool_)

    def unsaturated_level(self) -> float:
        """The largest level on which |u_eq_j - K_j e| <= tau_max_j for every e (inf: no limit)."""
        if self.tau_max is None:
            return math.inf
        S_inv = np.linalg.inv(self.S)
        room = self.tau_max - np.abs(self.u_eq)
        spread = np.einsum("ji,ik,jk->j", self.K, S_inv, self.K)
        return float(np.min(room**2 / np.where(spread > 0, spread, np.inf)))

    def angle_level(self) -> float:
        """The level at which the ellipsoid first reaches an angle error of pi."""
        S_inv = np.linalg.inv(self.S)
        n = self.mech.dof
        return float(np.min(math.pi**2 / np.diag(S_inv)[:n]))


def _mechanism(model: object) -> Mechanism:
    if isinstance(model, Mechanism):
        return model
    if not isinstance(model, str):
        raise ValueError(f"model must be a model name or a Mechanism, got {type(model).__name__}")
    return mechanism(model)


def upright(mech: Mechanism, params: ParamsMapping = None) -> Array:
    """The rest configuration with the most unstable directions (the inverted one), at rest."""
    rows = mech.equilibria(params)
    top = max(rows, key=lambda r: r.unstable_directions)
    return np.concatenate([np.array(top.q, dtype=np.float64), np.zeros(mech.dof)])


def _design(
    model: object,
    Q: ArrayLike,
    R: ArrayLike,
    x_eq: ArrayLike | None,
    params: ParamsMapping,
    plant: ParamsMapping,
    tau_max: ArrayLike | None,
    t_final: float,
    dt: float,
    control_period: float | None,
    tolerance: float,
    threads: int | None,
) -> _Design:
    mech = _mechanism(model)
    x = upright(mech, params) if x_eq is None else finite_array("x_eq", x_eq, 2 * mech.dof)
    if x.shape != (2 * mech.dof,):
        raise ValueError(f"x_eq must be one state of {2 * mech.dof} values, got shape {x.shape}")
    u_eq = mech.holding_torque(x, params)
    K, S, _ = mech.lqr(Q, R, x_eq=x, u_eq=u_eq, params=params)
    plant_params = params if plant is None else plant
    m = len(mech.input_names)
    if tau_max is None:
        limits = mech.torque_limits(plant_params)
        if limits is not None and np.ndim(limits) != 1:
            raise ValueError("plant must be one parameter set (a mapping of scalars)")
    else:
        limits = _limits(tau_max, m)
    if limits is not None and bool(np.all(np.isposinf(limits))):
        limits = None
    if limits is not None and np.any(np.abs(u_eq) >= limits):
        raise ValueError(
            f"tau_max = {np.asarray(limits).tolist()} cannot hold x_eq: it needs |u_eq| = "
            f"{np.abs(u_eq).tolist()} N m"
        )
    T = scalar_with_rule("t_final", t_final, "positive")
    h = scalar_with_rule("dt", dt, "positive")
    period = (
        None if control_period is None else scalar_with_rule("control_period", control_period, "positive")
    )
    grid = _engine.time_grid(T, h, period, None, None)
    return _Design(
        mech=mech,
        x_eq=x,
        u_eq=np.asarray(u_eq, dtype=np.float64),
        K=np.asarray(K, dtype=np.float64),
        S=np.asarray((S + S.T) / 2, dtype=np.float64),
        plant=plant_params,
        tau_max=None if limits is None else np.asarray(limits, dtype=np.float64),
        t_final=T,
        dt=h,
        control_period=period,
        tolerance=scalar_with_rule("tolerance", tolerance, "positive"),
        threads=threads,
        steps=grid.n_steps,
    )


def _limits(tau_max: ArrayLike, m: int) -> Array:
    """``tau_max`` as (m,) limits, each > 0 (inf: none)."""
    try:
        raw = np.array(tau_max, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"tau_max must be a number or {m} numbers [N m], got {tau_max!r}") from None
    if raw.ndim > 1 or raw.size not in (1, m):
        raise ValueError(f"tau_max must be a scalar or ({m},): a limit per input, got shape {raw.shape}")
    limits = np.broadcast_to(raw.reshape(-1), (m,)).copy()
    if np.any(np.isnan(limits)) or np.any(limits <= 0):
        raise ValueError(f"tau_max must be > 0 (inf: no limit), got {limits.tolist()}")
    return limits


def _stream(seed: int, key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))


def _unit(rng: np.random.Generator, count: int, dim: int) -> Array:
    """``count`` directions uniform on the unit sphere of R^dim."""
    z = rng.standard_normal((count, dim))
    return z / np.linalg.norm(z, axis=1, keepdims=True)


class _Progress:
    """One progress(done, total) in trajectory-steps over the study's several batches."""

    def __init__(self, report: _engine.Progress | None, total: int) -> None:
        self.report, self.total, self.offset = report, total, 0

    def batch(self, count: int, steps: int) -> _engine.Progress | None:
        if self.report is None:
            return None
        offset, report, total = self.offset, self.report, self.total
        self.offset += count * steps

        def forward(done: int, _batch_total: int) -> None:
            report(offset + done, total)

        return forward


def _ladder_run(
    d: _Design, L_inv_T: Array, directions: Array, levels: Array, progress: _Progress
) -> tuple[Array, Array]:
    """Every direction at every level in one batch: (first failing level per direction (inf:
    none), the error e of that failure (NaN rows where none))."""
    scale = np.sqrt(levels)
    e = (directions @ L_inv_T.T)[:, None, :] * scale[None, :, None]  # (D, L, 2n)
    x0 = (d.x_eq + e).reshape(-1, len(d.x_eq))
    batch = d.run(x0, progress.batch(len(x0), d.steps))
    ok = d.converged(batch).reshape(len(directions), len(levels))
    failed = ~ok
    any_fail: BoolArray = np.asarray(failed.any(axis=1), dtype=np.bool_)
    first = np.argmax(failed, axis=1)
    level = np.where(any_fail, levels[first], np.inf)
    at = np.where(any_fail[:, None], e[np.arange(len(directions)), first], np.nan)
    return level, at


def _estimate(tested: list[Array], fails: list[Array]) -> tuple[float, float]:
    """(the smallest failing level, the largest level tested below it); (inf, top) if none failed."""
    levels = np.concatenate(tested)
    rho_fail = float(np.concatenate(fails).min())
    return rho_fail, float(levels[levels < rho_fail].max())


def region_of_attraction(
    model: str | Mechanism,
    *,
    Q: ArrayLike,
    R: ArrayLike,
    x_eq: ArrayLike | None = None,
    params: ParamsMapping = None,
    plant: ParamsMapping = None,
    samples: int = 100_000,
    validation_samples: int = VALIDATION_SAMPLES,
    levels: int = LEVELS,
    rho_range: ArrayLike | None = None,
    t_final: float = T_FINAL,
    dt: float = DT,
    tau_max: ArrayLike | None = None,
    control_period: float | None = None,
    tolerance: float = TOLERANCE,
    seed: int = 0,
    threads: int | None = None,
    progress: _engine.Progress | None = None,
) -> RegionOfAttraction:
    """The largest level set (x ⊖ x_eq)' S (x ⊖ x_eq) <= rho whose sampled states all converge.

    Under the saturated LQR u = sat(u_eq - K (x ⊖ x_eq)) of ``model.lqr(Q, R, x_eq=x_eq)``, each
    sampled state one trajectory of the batch engine. The method (see the module
    :mod:`pendulum.studies.region_of_attraction`): directions uniform on the ellipsoid's surface
    at a geometric ladder of levels, then a finer ladder around the smallest failing level; rho is
    the largest level tested below the smallest failing one (``resolution`` = their ratio), and
    is checked on fresh states uniform inside the ellipsoid.

    Parameters
    ----------
    model : str or Mechanism
        The model (any: actuated or not).
    Q, R : array_like
        The LQR's weights (see :meth:`pendulum.Mechanism.lqr`).
    x_eq : array_like (2n,), optional
        The equilibrium; default the model's inverted rest configuration (the one with the most
        unstable directions, (pi, 0, 0, 0) for the rig).
    params : mapping, optional
        The controller's model (the LQR's linearisation); default the model's defaults.
    plant : mapping, optional
        The simulated plant (one parameter set); default ``params``.
    samples : int, optional
        The trajectories of the search (half explore, half refine), >= 2 ``levels``.
    validation_samples : int, optional
        The fresh states simulated inside the estimate, >= 1.
    levels : int, optional
        The levels of each ladder, >= 2.
    rho_range : (float, float), optional
        (low, high) of the explore ladder, 0 < low < high; default see the module.
    t_final, dt : float, optional
        Each trajectory's horizon and RK4 step [s].
    tau_max : float or array_like (m,), optional
        The torque limits, > 0 (inf: none); default the plant's torque-limit parameters.
    control_period : float, optional
        The LQR's sample period [s] (a multiple of dt); default continuous.
    tolerance : float, optional
        Converged: max_j |(x(T) ⊖ x_eq)_j| < tolerance [rad, rad/s].
    seed : int, optional
        The seed of the sampled directions and validation states.
    threads : int, optional
        The engine's worker threads.
    progress : callable, optional
        ``progress(done, total)`` in trajectory-steps over the whole estimate.

    Returns
    -------
    RegionOfAttraction
        rho, the smallest failing level, the resolution and the validation.

    Raises
    ------
    ValueError
        An invalid argument (named), x_eq not an equilibrium, or the lowest level of the range
        already failing (give a smaller ``rho_range``).
    KeyboardInterrupt
        Ctrl-C, once the engine's workers have stopped.

    Examples
    --------
    >>> import pendulum
    >>> roa = pendulum.region_of_attraction(
    ...     "pendulum", Q=[10.0, 1.0], R=1.0, tau_max=0.1, samples=2000, validation_samples=200
    ... )  # doctest: +SKIP
    >>> roa.validation_failures  # doctest: +SKIP
    0
    """
    started = time.perf_counter()
    d = _design(model, Q, R, x_eq, params, plant, tau_max, t_final, dt, control_period, tolerance, threads)
    count = positive_int("samples", samples, MAX_SAMPLES)
    checks = positive_int("validation_samples", validation_samples, MAX_SAMPLES)
    ladder = positive_int("levels", levels, 10_000)
    if ladder < 2:
        raise ValueError(f"levels must be >= 2, got {ladder}")
    if count < 2 * ladder:
        raise ValueError(f"samples must be >= 2 levels = {2 * ladder} (a direction per ladder), got {count}")
    key = seed_value(seed)
    report = _engine.progress_callback(progress)
    top = d.angle_level()
    if rho_range is None:
        lo, hi = RANGE_BELOW * min(d.unsaturated_level(), top), top
    else:
        lo, hi = low_high("rho_range", rho_range)
        if lo <= 0:
            raise ValueError(f"rho_range must be (low, high) with 0 < low, got ({lo:g}, {hi:g})")
    explore = count // 2 // ladder
    refine = (count - explore * ladder) // ladder
    search = (explore + refine) * ladder
    total = _Progress(report, (search + checks) * d.steps)
    dim = len(d.x_eq)
    L = np.linalg.cholesky(d.S)
    L_inv_T = np.linalg.inv(L).T  # e = L^-T z has e' S e = z' z

    tested: list[Array] = []
    fails: list[Array] = []
    ats: list[Array] = []
    top_of_ladder, extensions = hi, 0
    while True:
        coarse = np.geomspace(lo, top_of_ladder, ladder)
        first_dirs = _unit(_stream(key, 0 if extensions == 0 else 2 + extensions), explore, dim)
        fail1, at1 = _ladder_run(d, L_inv_T, first_dirs, coarse, total)
        tested.append(coarse)
        fails.append(fail1)
        ats.append(at1)
        k = int(np.searchsorted(coarse, fail1.min()))
        if k > 0:  # nothing failed (k = ladder) or a level converged below the first failure
            break
        if rho_range is not None or extensions == EXTENSIONS:
            raise ValueError(
                f"rho_range: a state at the lowest level {lo:.4g} already fails to converge; "
                "give a smaller low (or check the design, the horizon and the tolerance)"
            )
        # the default range was too high for this design: the ladder again, a factor below
        extensions += 1
        top_of_ladder, lo = lo, lo / EXTEND_BY
        total.total += explore * ladder * d.steps
    directions, first_fail = first_dirs, fail1
    if np.isfinite(fail1).any():
        rng = _stream(key, 1)
        for r in range(ROUNDS):
            share = refine // ROUNDS if r < ROUNDS - 1 else refine - (ROUNDS - 1) * (refine // ROUNDS)
            if share == 0:
                continue
            rho_fail, rho = _estimate(tested, fails)
            # a ladder centred on the estimate, spanning its bracket's ratio squared
            fine = np.geomspace(rho * rho / rho_fail, rho_fail, ladder)
            worst = directions[np.argsort(first_fail, kind="stable")[: max(1, share // 2)]]
            jittered = worst[np.arange(share - share // 2) % len(worst)]
            jittered = jittered + JITTER * rng.standard_normal(jittered.shape)
            jittered /= np.linalg.norm(jittered, axis=1, keepdims=True)
            round_dirs = np.concatenate([jittered, _unit(rng, share // 2, dim)])
            fail2, at2 = _ladder_run(d, L_inv_T, round_dirs, fine, total)
            tested.append(fine)
            fails.append(fail2)
            ats.append(at2)
            directions = np.concatenate([directions, round_dirs])
            first_fail = np.concatenate([first_fail, fail2])
    else:
        # nothing failed: the refine budget checks the top level on more directions
        extra = _unit(_stream(key, 1), refine * ladder, dim)
        fail2, at2 = _ladder_run(d, L_inv_T, extra, np.array([hi]), total)
        fails.append(fail2)
        ats.append(at2)
    search += extensions * explore * ladder
    every_fail = np.concatenate(fails)
    every_at = np.concatenate(ats)
    all_levels = np.unique(np.concatenate(tested))
    rho_fail, rho = _estimate(tested, fails)
    bounded = math.isfinite(rho_fail)
    if bounded:
        failing = d.x_eq + every_at[int(np.argmin(every_fail))]
    else:
        rho, failing = hi, np.full(dim, np.nan)

    rng = _stream(key, 2)
    radius = rng.random(checks) ** (1.0 / dim)
    e = math.sqrt(rho) * radius[:, None] * (_unit(rng, checks, dim) @ L_inv_T.T)
    batch = d.run(d.x_eq + e, total.batch(checks, d.steps))
    bad = ~d.converged(batch)
    values = np.einsum("ni,ij,nj->n", e, d.S, e)
    return RegionOfAttraction(
        model=d.mech.name,
        x_eq=d.x_eq,
        u_eq=d.u_eq,
        K=d.K,
        S=d.S,
        rho=rho,
        rho_fail=rho_fail,
        resolution=rho_fail / rho if bounded else math.inf,
        bounded=bounded,
        failing_state=np.asarray(failing, dtype=np.float64),
        rho_range=(float(lo), float(hi)),
        levels=all_levels,
        samples=search,
        validation_samples=checks,
        validation_failures=int(np.count_nonzero(bad)),
        validation_min_failing_level=float(values[bad].min()) if bad.any() else math.nan,
        tolerance=d.tolerance,
        tau_max=d.tau_max,
        t_final=d.t_final,
        dt=d.dt,
        control_period=d.control_period,
        seed=key,
        seconds=time.perf_counter() - started,
    )


def _axis(mech: Mechanism, value: object, name: str) -> int:
    names = mech.state_names
    if isinstance(value, str):
        if value not in names:
            raise ValueError(f"{name}: {mech.name} has no state {value!r}; it has {list(names)}")
        return names.index(value)
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        if not 0 <= int(value) < len(names):
            raise ValueError(f"{name} must be a state index in 0 .. {len(names) - 1}, got {value}")
        return int(value)
    raise ValueError(f"{name} must be a state index or name of {list(names)}, got {value!r}")


def basin_slice(
    model: str | Mechanism,
    *,
    Q: ArrayLike,
    R: ArrayLike,
    x_eq: ArrayLike | None = None,
    params: ParamsMapping = None,
    plant: ParamsMapping = None,
    axes: Sequence[int | str] = (0, 1),
    grid: Sequence[int] = DEFAULT_GRID,
    span: ArrayLike | None = None,
    t_final: float = T_FINAL,
    dt: float = DT,
    tau_max: ArrayLike | None = None,
    control_period: float | None = None,
    tolerance: float = TOLERANCE,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> BasinSlice:
    """The simulated basin of the saturated LQR on a 2-D slice through x_eq, in one batch.

    A grid of initial states varies two coordinates, the others held at x_eq's; each is one
    trajectory under u = sat(u_eq - K (x ⊖ x_eq)), converged or not (as for
    :func:`region_of_attraction`).

    Parameters
    ----------
    model : str or Mechanism
        The model.
    Q, R : array_like
        The LQR's weights.
    x_eq : array_like (2n,), optional
        The equilibrium; default the model's inverted rest configuration.
    params, plant : mapping, optional
        The controller's model and the simulated plant (default ``params``).
    axes : (int or str, int or str), optional
        The two state coordinates on (x, y): indices or state names (e.g. ``("q1", "dq1")``).
    grid : (int, int), optional
        Points along x and y, each 2 .. 2048.
    span : array_like ((low, high), (low, high)), optional
        Each axis' offsets from x_eq; default the extent on that axis of the ellipsoid that first
        reaches an angle error of pi.
    t_final, dt : float, optional
        Each trajectory's horizon and step [s].
    tau_max : float or array_like (m,), optional
        The torque limits, > 0 (inf: none); default the plant's torque-limit parameters.
    control_period : float, optional
        The LQR's sample period [s]; default continuous.
    tolerance : float, optional
        Converged: max_j |(x(T) ⊖ x_eq)_j| < tolerance.
    threads : int, optional
        The engine's worker threads.
    progress : callable, optional
        ``progress(done, total)`` in trajectory-steps.

    Returns
    -------
    BasinSlice
        The grid and which of its states converged; drawn by :func:`pendulum.figures.roa_figure`.

    Raises
    ------
    ValueError
        An invalid argument (named).
    KeyboardInterrupt
        Ctrl-C, once the engine's workers have stopped.
    """
    started = time.perf_counter()
    d = _design(model, Q, R, x_eq, params, plant, tau_max, t_final, dt, control_period, tolerance, threads)
    if isinstance(axes, str) or len(axes) != 2:
        raise ValueError(f"axes must be two state coordinates, got {axes!r}")
    i, j = _axis(d.mech, axes[0], "axes[0]"), _axis(d.mech, axes[1], "axes[1]")
    if i == j:
        raise ValueError(f"axes must be two different coordinates, got {d.mech.state_names[i]!r} twice")
    if isinstance(grid, (str, int)) or len(grid) != 2:
        raise ValueError(f"grid must be (nx, ny), got {grid!r}")
    nx, ny = (positive_int(f"grid[{k}]", g, MAX_GRID) for k, g in enumerate(grid))
    if nx < 2 or ny < 2:
        raise ValueError(f"grid must have >= 2 points along each axis, got ({nx}, {ny})")
    if span is None:
        extent = np.sqrt(d.angle_level() * np.diag(np.linalg.inv(d.S)))
        spans = [(-extent[i], extent[i]), (-extent[j], extent[j])]
    else:
        raw = finite_array("span", span)
        if raw.shape != (2, 2):
            raise ValueError(f"span must be ((low, high), (low, high)), got shape {raw.shape}")
        spans = [low_high(f"span[{k}]", raw[k]) for k in range(2)]
    xs = d.x_eq[i] + np.linspace(*spans[0], nx)
    ys = d.x_eq[j] + np.linspace(*spans[1], ny)
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    x0 = np.tile(d.x_eq, (X.size, 1))
    x0[:, i] = X.ravel()
    x0[:, j] = Y.ravel()
    batch = d.run(x0, _engine.progress_callback(progress))
    return BasinSlice(
        model=d.mech.name,
        axes=(i, j),
        axis_names=(d.mech.state_names[i], d.mech.state_names[j]),
        x_values=xs,
        y_values=ys,
        converged=d.converged(batch).reshape(X.shape),
        diverged=batch.diverged.reshape(X.shape),
        x_eq=d.x_eq,
        K=d.K,
        S=d.S,
        tolerance=d.tolerance,
        tau_max=d.tau_max,
        t_final=d.t_final,
        dt=d.dt,
        control_period=d.control_period,
        seconds=time.perf_counter() - started,
    )


def slice_ellipse(S: ArrayLike, axes: tuple[int, int], rho: float, points: int = 361) -> Array:
    """The cut of e' S e = rho by the plane of coordinates ``axes`` (the others 0): (points, 2)
    offsets (a, b) with S_ii a^2 + 2 S_ij a b + S_jj b^2 = rho, a closed curve."""
    W = np.asarray(S, dtype=np.float64)[np.ix_(axes, axes)]
    L = np.linalg.cholesky(W)
    angle = np.linspace(0.0, 2 * math.pi, points)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.asarray(math.sqrt(rho) * circle @ np.linalg.inv(L), dtype=np.float64)
