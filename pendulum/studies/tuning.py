"""Tuning the LQ weights for a trade-off between tracking error and torque.

J(w) = (1/T) int_0^T e^2 dt + w (1/T) int_0^T tau^2 dt, with e = q_d - q and tau summed over the
joints, both integrals by the trapezoid rule on the RK4 step grid of the C driver, by default on
the paper's scenario (x0 = 0, T = 10 s, dt = 1 ms, theta_d = 0.1 cos(pi t / 2), nominal model).
A robust variant minimises the mean J over a set of plants (the controller's model nominal).

K (eq. (16)) depends on Q1/R and Q2/R only, so R = 1 is fixed and the optimisation runs over the
two ratios per joint, a = Q1/R > 0 and c = Q2/R >= 0 (K1 = sqrt(a), K2 = sqrt(2 K1 + c) >= sqrt(2 K1)),
by IPOPT over the scale-free variables (log a, log m), m = K2 / sqrt(2 K1) >= 1 the damping margin
(c = 2 K1 (m^2 - 1)): with c itself the steps span 1e-2 .. 1e4 and L-BFGS stalls on an arm.
One safeguard is added: K2 dt <= ``MAX_STEP_GAIN`` (the
fastest error eigenvalue of eq. (19) has |lambda| <= K2), keeping the step well inside RK4's
stability region. Every bound the optimum stops on is reported (``active_bounds``); IPOPT, an
interior-point method, stops a little inside a variable's active bound, so the solve is then
polished: re-solved with that variable fixed on its bound (:func:`_polished`), which gives the
bound's exact value (Q2/R = 0 at critical damping) and J no higher.

J is the CasADi closed-loop RK4 step of the C driver (``CasadiModel.rk4_step``, generated
functions only) accumulated by ``mapaccum``. Its gradient is exact and comes from forward
sensitivities S = dx/dK carried along the same rollout (one pass of 2n + 2n (2n) states: a third
of the cost of CasADi's reverse mode through 10^4 steps), given to CasADi as the custom Jacobian
of J(K). The Hessian is IPOPT's L-BFGS approximation (an exact one through the rollout costs
more than the iterations it saves). The step index is a state of the rollout (t = k dt) and the
steps run in chunks of _CHUNK (:class:`_Chunked`), so code and memory do not grow with the
horizon, capped at ``MAX_TUNING_STEPS`` (10^6: ~15 s and ~110 MB a tuning). When a C compiler is found, both
rollouts are generated as C by CasADi, compiled (-O1) once per machine, model, dt and step count,
and kept in a cache folder (:func:`_cache_dir`, its ``MAX_CACHED_LIBRARIES`` newest; ~1 s the
first time, then ~1.5 ms a rollout of 10^4 steps against ~10 ms in CasADi's virtual machine);
without a compiler, with an unwritable cache, or with ``PENDULUM_TUNING_JIT=0``, they run in the
virtual machine, with the same results to rounding.

Only an optimum is returned: an IPOPT status outside ``CONVERGED_STATUSES`` is retried once from
the best point of a coarse grid (J is not convex in the gains: with the plant's mass twice the
controller's model, L-BFGS stalls from the paper's start though the loop is stable for every gain
and J has its minimum), and then raises :class:`TuningFailed` (``pendulum tune``: one line, exit
1). IPOPT minimises J itself up to w = 1e3 and J 1e3 / w above (any finite w > 0 works). Ctrl-C
raises KeyboardInterrupt within a chunk of a rollout (~0.2 ms compiled): the chunks are run one
by one from Python (:class:`_Terms`, a CasADi callback in IPOPT's graph) with a check between
them, which stops the evaluation and IPOPT with it; an iteration callback checks too (CasADi would
swallow the interrupt otherwise).

:func:`scenario_cost` re-computes J, its two terms, from C simulations (the batch engine, every
step recorded) for any gains: the check of the CasADi value and the engine of the grid search.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core import _engine, casadi_functions
from pendulum.core._cache import cache_root
from pendulum.core._checks import finite_array, finite_scalar, positive_int
from pendulum.core._repr import compact_repr
from pendulum.core.mechanism import mechanism
from pendulum.core.scenario import Scenario as RunScenario
from pendulum.studies._parameters import SECTION_IV_WEIGHTS
from pendulum.studies._settings import study_scenario

Array = NDArray[np.float64]
#: K2 dt is kept <= this: |lambda| dt <= 1 for every error eigenvalue, inside RK4's region (2.78).
MAX_STEP_GAIN = 1.0
#: Bounds of a = Q1/R (K1 = sqrt(a) in [1e-4, 1e4]) and of the margin m = K2 / sqrt(2 K1) (c >= 0).
A_BOUNDS = (1e-8, 1e8)
M_BOUNDS = (1.0, 1e4)
MAX_PLANTS = 64
#: The tuning horizon's cap, T / dt: ~15 s and ~110 MB for one tuning at 10^6 steps (IPOPT's
#: ~15 iterations, each a rollout of the states and their sensitivities).
MAX_TUNING_STEPS = 10**6
#: The compiled rollouts kept on disk (one per model, dt, step count): the newest are kept.
MAX_CACHED_LIBRARIES = 16
MAX_FRONT_POINTS = 200
#: The Pareto sweep of ``pendulum reproduce``: 17 log-spaced w in [1e-1, 1e3] (4 a decade, so that
#: 1, 10 and 100 are on it).
FRONT_WEIGHTS: tuple[float, ...] = tuple(float(10.0 ** (k / 4 - 1)) for k in range(17))
_NOT_MODELLED = "the CasADi cost J (the rollout IPOPT differentiates) does not model it"
_IN_PROCESS = "IPOPT evaluates the CasADi rollout in this process and thread, not on the batch engine"
#: The :class:`pendulum.Scenario` settings tuning cannot honour, and why: J is the CasADi rollout
#: of the continuous, unsaturated, noiseless loop from x0 over [0, t_final] (x0, reference, t_final
#: and dt are honoured).
REFUSED = {
    "control_period": f"{_NOT_MODELLED}: the controller acts at every RK4 stage (continuous)",
    "record_every": "J is integrated inside the rollout: nothing is recorded",
    "metric_after": "J integrates over the whole horizon, from t = 0",
    "divergence_bound": f"{_NOT_MODELLED}: a diverging run is a large J, not a flag",
    "tau_max": f"{_NOT_MODELLED}: no torque saturation",
    "noise_std": f"{_NOT_MODELLED}: J is deterministic, with no measurement noise",
    "seed": "J is deterministic: there is no noise to seed",
    "torque": "it tunes the gains of the closed loop: an open-loop torque has none",
    "torque_noise_std": f"{_NOT_MODELLED}: none of the benchmark's disturbances",
    "torque_factor": f"{_NOT_MODELLED}: none of the benchmark's disturbances",
    "delay": f"{_NOT_MODELLED}: none of the benchmark's disturbances",
    "pulses": f"{_NOT_MODELLED}: none of the benchmark's disturbances",
    "progress": "tuning reports IPOPT iterations, not trajectory-steps: give tune_weights(progress=) "
    "a callable of the iteration count",
    "threads": _IN_PROCESS,
    "client": _IN_PROCESS,
    "chunk_size": _IN_PROCESS,
    "trajectory_offset": "J has no noise keyed by trajectory",
}
#: IPOPT's return statuses that are an optimum; any other is a failure (:class:`TuningFailed`).
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_R = 1.0  # fixed: K depends on Q1/R and Q2/R only
_SCALE_FROM = 1e3  # the w from which IPOPT minimises J / w (see _Problem)
_CHUNK = 1000  # steps of a rollout's piece, between two checks for Ctrl-C (see _Chunked)
_ACTIVE = 1e-6  # a bound's multiplier, relative to J, above which it counts as active


@dataclass(frozen=True)
class Scenario:
    """The run J is measured on; every field is checked by :func:`scenario`. ``plants`` holds one
    parameter vector (the nominal or a given plant) or several (the robust variant: J is the mean)."""

    model: str
    x0: tuple[float, ...]
    t_final: float
    dt: float
    n_steps: int
    reference: tuple[float, ...]  # 4 per joint: amplitude, angular frequency, phase, offset
    plants: tuple[tuple[float, ...], ...]
    controller: tuple[float, ...]

    def as_dict(self) -> dict[str, Any]:
        names = mechanism(self.model).parameter_names
        return {
            "model": self.model,
            "x0": list(self.x0),
            "t_final": self.t_final,
            "dt": self.dt,
            "reference": list(self.reference),
            "plants": [dict(zip(names, p)) for p in self.plants],
            "controller": dict(zip(names, self.controller)),
        }


@dataclass(frozen=True)
class WeightCost:
    """One weight set (R = 1) with its gains and the two terms of J on a scenario (means over its
    plants; ``plant_J`` is J on each)."""

    Q1: tuple[float, ...]
    Q2: tuple[float, ...]
    R: tuple[float, ...]
    K: tuple[tuple[float, float], ...]  # per joint [K1, K2]
    J: float
    tracking_cost: float  # (1/T) int e^2 dt
    torque_cost: float  # (1/T) int tau^2 dt (not yet multiplied by w)
    plant_J: tuple[float, ...]

    def as_dict(self) -> dict[str, Any]:
        return {
            "Q1": list(self.Q1),
            "Q2": list(self.Q2),
            "R": list(self.R),
            "K": [list(k) for k in self.K],
            "J": self.J,
            "tracking_cost": self.tracking_cost,
            "torque_cost": self.torque_cost,
            "plant_J": list(self.plant_J),
        }


@dataclass(frozen=True)
class TuningResult:
    """The optimum of J(w) over Q1/R, Q2/R (R = 1), and the paper's sets on the same scenario.

    ``Q1``, ``Q2``, ``R``, ``K``, ``J``, ``tracking_cost``, ``torque_cost`` are the optimum's.

    Attributes
    ----------
    optimum : WeightCost
        The optimal weights, their gains and costs.
    torque_weight : float
        The w of J(w) = tracking cost + w x torque cost.
    paper : tuple of WeightCost
        The paper's two gain sets on the same scenario, scaled to R = 1 (same K).
    iterations : int
        IPOPT's iterations.
    seconds : float
        The wall time of the call, building the problem included.
    scenario : Scenario
        The tuning's scenario (model, horizon, grid, reference, plants).
    status : str
        IPOPT's return status.
    active_bounds : tuple of str
        The bounds the optimum is on (e.g. "joint 1: K2 dt <= 1").
    """

    optimum: WeightCost
    torque_weight: float
    paper: tuple[WeightCost, ...]  # the paper's two gain sets, scaled to R = 1 (same K)
    iterations: int
    seconds: float  # wall time of the call, building included
    scenario: Scenario
    status: str  # IPOPT's return status
    active_bounds: tuple[str, ...]  # e.g. "joint 1: K2 dt <= 1": the bounds the optimum is on

    def __repr__(self) -> str:
        """The model, torque weight, J, the optimum's gains and the status, in <= 200 characters."""
        gains = "; ".join(f"{k1:.4g}, {k2:.4g}" for k1, k2 in self.K)
        parts = [
            repr(self.scenario.model),
            f"torque_weight={self.torque_weight:g}",
            f"J={self.J:.6g}",
            f"status={self.status!r}",
            f"K=[{gains}]",
        ]
        return compact_repr(type(self).__name__, parts)

    @property
    def converged(self) -> bool:
        """IPOPT's status is one of CONVERGED_STATUSES (tune_weights and pareto_front return
        only such results; a :class:`TuningFailed` holds the other ones)."""
        return self.status in CONVERGED_STATUSES

    @property
    def Q1(self) -> tuple[float, ...]:  # noqa: N802 - the paper's symbol
        return self.optimum.Q1

    @property
    def Q2(self) -> tuple[float, ...]:  # noqa: N802
        return self.optimum.Q2

    @property
    def R(self) -> tuple[float, ...]:  # noqa: N802
        return self.optimum.R

    @property
    def K(self) -> tuple[tuple[float, float], ...]:  # noqa: N802
        return self.optimum.K

    @property
    def J(self) -> float:  # noqa: N802
        return self.optimum.J

    @property
    def tracking_cost(self) -> float:
        return self.optimum.tracking_cost

    @property
    def torque_cost(self) -> float:
        return self.optimum.torque_cost

    @property
    def step_bound_active(self) -> bool:
        """K2 dt reached MAX_STEP_GAIN on some joint."""
        return any("K2 dt" in bound for bound in self.active_bounds)

    def as_dict(self) -> dict[str, Any]:
        return {
            "torque_weight": self.torque_weight,
            "optimum": self.optimum.as_dict(),
            "paper": [p.as_dict() for p in self.paper],
            "iterations": self.iterations,
            "seconds": self.seconds,
            "status": self.status,
            "converged": self.converged,
            "active_bounds": list(self.active_bounds),
            "step_bound_active": self.step_bound_active,
            "scenario": self.scenario.as_dict(),
        }


class TuningFailed(RuntimeError):
    """IPOPT stopped without an optimum; ``result`` holds its last iterate (``converged`` False).

    Parameters
    ----------
    result : TuningResult
        The last iterate, kept as the ``result`` attribute.
    """

    def __init__(self, result: TuningResult) -> None:
        self.result = result
        k = "; ".join(f"{k1:.4g}, {k2:.4g}" for k1, k2 in result.K)
        super().__init__(
            f"the tuning for w = {result.torque_weight:g} did not converge: IPOPT {result.status} after "
            f"{result.iterations} iterations, at K = [{k}], J = {result.J:.6g} (not an optimum). J is not "
            "convex in the gains (a plant far from the controller's model makes it so): another start "
            "(start=, a (Q1/R, Q2/R) pair) can converge"
        )


def torque_weight_value(value: Any) -> float:
    """w as a float: a real, finite number > 0 (at w = 0, J falls without bound as K grows)."""
    w = finite_scalar("torque_weight", value)
    if not w > 0:
        raise ValueError(
            f"torque_weight must be > 0, got {w:g} (at 0 the tracking term alone has no minimum: "
            "it falls as the gains grow)"
        )
    return w


def scenario(
    model: str = DEFAULT_MODEL,
    *,
    scenario: RunScenario | None = None,
    x0: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    plant: Mapping[str, Any] | None = None,
    plants: Sequence[Mapping[str, Any]] | None = None,
    controller: Mapping[str, Any] | None = None,
) -> Scenario:
    """The checked run J is measured on; the defaults are the paper's (x0 = 0, 10 s, 1 ms, its
    reference, the nominal plant and controller's model).

    Parameters
    ----------
    model : str
        Any of :func:`pendulum.mechanisms` with the computed-torque LQ law.
    scenario : pendulum.Scenario, optional
        The run settings, documented in :class:`pendulum.Scenario`: tuning honours ``x0`` (one
        state), ``reference`` (one set of sinusoids), ``t_final`` and ``dt`` (T / dt <=
        ``MAX_TUNING_STEPS``) and refuses every other setting given, with the reason
        (``REFUSED``: J is the CasADi rollout of the continuous, unsaturated, noiseless loop).
    x0, reference, t_final, dt : optional
        Settings of :class:`pendulum.Scenario` given as keywords: each one given (not None)
        overrides ``scenario``'s.
    plant : mapping, optional
        The one plant (parameter names to values, missing names nominal).
    plants : sequence of mappings, optional
        Instead, a set of 1 .. MAX_PLANTS plants for the robust variant (mean J).
    controller : mapping, optional
        The controller's model (missing names nominal).

    Returns
    -------
    Scenario
        The tuning scenario (this module's :class:`Scenario`, the rows J is computed on).

    Raises
    ------
    ValueError
        An argument that breaks its rule, or a setting tuning cannot honour (naming it).
    """
    run = study_scenario(
        "tuning", scenario, {"x0": x0, "reference": reference, "t_final": t_final, "dt": dt}, REFUSED
    )
    x0, reference, t_final, dt = run.x0, run.reference, run.t_final, run.dt
    mech = mechanism(model)
    n = mech.dof
    grid = _engine.time_grid(t_final, dt, None, 1, 0.0)
    if grid.n_steps > MAX_TUNING_STEPS:
        raise ValueError(
            f"t_final / dt must be <= {MAX_TUNING_STEPS} steps for tuning, got {grid.n_steps}: "
            "a larger dt or a shorter t_final"
        )
    start = np.zeros(2 * n) if x0 is None else finite_array("x0", x0, 2 * n)
    if start.shape != (2 * n,):
        raise ValueError(f"x0 must have shape ({2 * n},), got {start.shape}")
    ref = mech._references(reference)
    if ref.shape[0] != 1:
        raise ValueError(f"reference must be one set of {n} sinusoids, got {ref.shape[0]} rows")
    if plants is None:
        rows = [mech.params(plant, "plant")]
    else:
        if plant is not None:
            raise ValueError("give either plant (one) or plants (the robust set), not both")
        if isinstance(plants, Mapping) or not isinstance(plants, Sequence) or isinstance(plants, str):
            raise ValueError("plants must be a sequence of mappings of parameter names to values")
        if not 1 <= len(plants) <= MAX_PLANTS:
            raise ValueError(f"plants must hold 1 .. {MAX_PLANTS} plants, got {len(plants)}")
        rows = [mech.params(p, f"plants[{i}]") for i, p in enumerate(plants)]
    for i, row in enumerate(rows):
        if row.shape != (len(mech.parameter_names),):
            raise ValueError(f"plants[{i}]: one value per parameter, got shape {row.shape}")
    return Scenario(
        model=model,
        x0=tuple(float(v) for v in start),
        t_final=grid.t_final,
        dt=grid.dt,
        n_steps=grid.n_steps,
        reference=tuple(float(v) for v in ref[0]),
        plants=tuple(tuple(float(v) for v in row) for row in rows),
        controller=tuple(float(v) for v in mech.params(controller, "controller")),
    )


#: :func:`scenario` under a name that the ``scenario=`` parameter of the studies does not hide.
_checked_scenario = scenario


# ----------------------------------------------------------------------------- the rollouts


@cache
def _compiler() -> str | None:
    """The C compiler for the rollouts, None when there is none or PENDULUM_TUNING_JIT=0."""
    if os.environ.get("PENDULUM_TUNING_JIT", "1") == "0":
        return None
    return next((path for cc in ("gcc", "cc", "clang") if (path := shutil.which(cc))), None)


def _cache_dir() -> Path:
    """Where compiled rollouts are kept between processes: PENDULUM_CACHE_DIR, else the user's
    cache folder (XDG_CACHE_HOME or ~/.cache) /pendulum/tuning."""
    root = cache_root()
    return root if os.environ.get("PENDULUM_CACHE_DIR") else root / "tuning"


def _library_key(model: str, dt: float, steps: int, compiler: str) -> str:
    """Names the compiled library by everything its code depends on: the generated model, the
    modules that build the step and the rollout, CasADi, the compiler, dt and the step count."""
    spec = importlib.util.find_spec(f"pendulum._generated.{model}.casadi_model")
    assert spec is not None and spec.origin is not None
    digest = hashlib.sha256()
    for source in (spec.origin, casadi_functions.__file__, __file__):
        digest.update(Path(source).read_bytes())
    digest.update(f"{ca.CasadiMeta.version()}|{compiler}|{dt!r}|{steps}".encode())
    return f"{model}_{digest.hexdigest()[:24]}"


def _compiled_library(functions: Callable[[], Sequence[ca.Function]], key: str, compiler: str) -> Path | None:
    """The shared library of ``functions()`` (generated C, -O1), compiled once per key and kept in
    :func:`_cache_dir`; None when it cannot be compiled or written (the VM then runs them)."""
    target = _cache_dir() / f"{key}.so"
    if target.is_file():
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as work:
            generator = ca.CodeGenerator(f"{key}.c")
            for function in functions():
                generator.add(function)
            generator.generate(os.path.join(work, ""))
            built = os.path.join(work, f"{key}.so")
            # -O1: -O2 compiles ~30 % slower and runs no faster here
            command = [
                compiler,
                "-O1",
                "-fPIC",
                "-shared",
                "-o",
                built,
                os.path.join(work, f"{key}.c"),
                "-lm",
            ]
            subprocess.run(command, check=True, capture_output=True, timeout=300)
            os.replace(built, target)  # atomic: a concurrent process sees all of it or nothing
    except (OSError, subprocess.SubprocessError, RuntimeError):
        return None
    _trim_cache(target.parent)
    return target


def _trim_cache(folder: Path) -> None:
    """Keep the MAX_CACHED_LIBRARIES newest libraries (by the time they were compiled)."""

    def stamp(path: Path) -> float:
        try:
            return path.stat().st_mtime
        except OSError:  # removed meanwhile by another process
            return math.inf

    libraries = sorted(folder.glob("*.so"), key=stamp, reverse=True)
    for old in libraries[MAX_CACHED_LIBRARIES:]:
        with suppress(OSError):  # another process has removed it, or owns it: no harm
            old.unlink()


@dataclass(frozen=True)
class _Chunked:
    """One rollout, in pieces run chunk by chunk from Python, so that Ctrl-C is seen between two
    chunks and not only between IPOPT iterations (a rollout of 10^6 steps takes ~1 s, an
    iteration several). A chunk of the sensitivities takes ~0.3 ms compiled and a few ms in the
    VM for the pendulum; arm3's, the largest, ~20 ms compiled and ~0.4 s in the VM (2 loaded cores).

    Each piece is a CasADi function: ``start(x0)`` is the carried state, ``chunk(state, K,
    p_plant, p_ctrl, ref)`` the state _CHUNK steps later (``rest``: after the steps % _CHUNK
    left, None when there are none), ``end(state, x0, K, p_plant, p_ctrl, ref)`` the outputs (the
    trapezoid rule's end terms). The state passes between the pieces as doubles, so the results
    are those of one graph over the horizon (:meth:`graph`) to the bit.
    """

    start: ca.Function
    chunk: ca.Function
    rest: ca.Function | None
    end: ca.Function
    chunks: int  # steps // _CHUNK

    def functions(self) -> list[ca.Function]:
        """The pieces (compiled into one library by :func:`_compiled_library`)."""
        return [f for f in (self.start, self.chunk, self.rest, self.end) if f is not None]

    def __call__(
        self, K: ArrayLike, x0: ArrayLike, p_plant: ArrayLike, p_ctrl: ArrayLike, ref: ArrayLike
    ) -> list[Array]:
        """The outputs for one plant; KeyboardInterrupt between two chunks after Ctrl-C inside
        :func:`_interruptible`. The pieces run on NumPy buffers (``Function.buffer``): a plain
        call costs ~30 us more per chunk, ~20 % of a compiled rollout."""
        given = [np.array(v, dtype=np.float64).ravel() for v in (K, p_plant, p_ctrl, ref)]
        start = np.array(x0, dtype=np.float64).ravel()
        (state,) = _evaluate(self.start, [start])
        later = np.empty_like(state)
        for piece, count in ((self.chunk, self.chunks), (self.rest, 1)):
            if piece is None or count == 0:
                continue
            run = _Buffered(piece, [state, *given], [later])
            for _ in range(count):
                _check_interrupt()
                run()
                state[:] = later
        return _evaluate(self.end, [state, start, *given])

    def graph(self, name: str) -> ca.Function:
        """The whole horizon as one CasADi function of (K, x0, p_plant, p_ctrl, ref), which CasADi
        can differentiate itself (``bench/tuning.py`` times its reverse mode)."""
        state = ca.MX.sym("state", self.chunk.sparsity_in(0).shape[0])
        given = [ca.MX.sym(self.chunk.name_in(i), self.chunk.sparsity_in(i).shape[0]) for i in range(1, 5)]
        x0 = ca.MX.sym("x0", self.start.sparsity_in(0).shape[0])
        state = self.start(x0)
        if self.chunks:
            state = self.chunk.mapaccum(f"{name}_chunks", self.chunks)(state, *given)[:, -1]
        if self.rest is not None:
            state = self.rest(state, *given)
        return ca.Function(name, [given[0], x0, *given[1:]], _outputs(self.end(state, x0, *given)))


def _outputs(out: Any) -> list[Any]:
    """A CasADi call's outputs as a list (a function of one output returns it bare)."""
    return list(out) if isinstance(out, (tuple, list)) else [out]


class _Buffered:
    """f evaluated from and into these arrays (dense, contiguous, read and written in place at
    each call) through a ``Function.buffer``, without a call's conversions (~30 us)."""

    def __init__(self, f: ca.Function, inputs: Sequence[Array], outputs: Sequence[Array]) -> None:
        # the buffer holds pointers into the arrays: both are kept as long as this object
        self._buffer, self._run = f.buffer()
        self._arrays = (*inputs, *outputs)
        # (CasADi's stubs name the size SWIG takes from the buffer itself)
        for i, values in enumerate(inputs):
            self._buffer.set_arg(i, values.data)  # type: ignore[call-arg]
        for i, values in enumerate(outputs):
            self._buffer.set_res(i, values.data)  # type: ignore[call-arg]

    def __call__(self) -> None:
        self._run()


def _evaluate(f: ca.Function, inputs: Sequence[Array]) -> list[Array]:
    """f's outputs as arrays of their shapes (CasADi's column-major order)."""
    outputs = [np.empty(f.nnz_out(i)) for i in range(f.n_out())]
    _Buffered(f, inputs, outputs)()
    return [
        values.reshape(f.size_out(i), order="F") if f.size2_out(i) > 1 else values
        for i, values in enumerate(outputs)
    ]


@dataclass(frozen=True)
class _Rollouts:
    """The costs of one closed-loop run, functions of (K, x0, p_plant, p_ctrl, ref).

    ``costs`` -> [tracking, torque]; ``sensitivities`` -> the same and their Jacobian (2, 2n) in K.
    """

    costs: _Chunked
    sensitivities: _Chunked
    compiled: bool

    def functions(self) -> list[ca.Function]:
        return self.costs.functions() + self.sensitivities.functions()


_ROLLOUTS: dict[tuple[str, float, int, str | None], _Rollouts] = {}
_ROLLOUT_NAMES = ("tuning_costs", "tuning_sensitivities")  # the prefixes of their pieces' names
_MAX_CACHED = 16


def _rollouts(model: str, dt: float, steps: int) -> _Rollouts:
    key = (model, dt, steps, _compiler())
    if key not in _ROLLOUTS:
        if len(_ROLLOUTS) >= _MAX_CACHED:
            _ROLLOUTS.clear()
        _ROLLOUTS[key] = _load_rollouts(model, dt, steps, key[3])
    return _ROLLOUTS[key]


def _load_rollouts(model: str, dt: float, steps: int, compiler: str | None) -> _Rollouts:
    """The compiled rollouts (from the disk cache, or compiled into it), else the VM's."""
    if compiler is not None:
        built: list[_Rollouts] = []

        def functions() -> Sequence[ca.Function]:
            built.append(_build_rollouts(model, dt, steps))
            return built[0].functions()

        library = _compiled_library(functions, _library_key(model, dt, steps, compiler), compiler)
        if library is not None:
            try:
                costs, sensitivities = (_external(name, steps, library) for name in _ROLLOUT_NAMES)
                return _Rollouts(costs, sensitivities, compiled=True)
            except RuntimeError:  # not loadable here: the virtual machine computes the same
                pass
        if built:
            return built[0]
    return _build_rollouts(model, dt, steps)


def _external(name: str, steps: int, library: Path) -> _Chunked:
    """The pieces of the rollout ``name`` (as :func:`_chunked` names them), from the library."""

    def external(piece: str) -> ca.Function:
        return ca.external(f"{name}_{piece}", str(library))

    chunks, rest = divmod(steps, _CHUNK)
    return _Chunked(
        external("start"), external("chunk"), external("rest") if rest else None, external("end"), chunks
    )


def _build_rollouts(model: str, dt: float, steps: int) -> _Rollouts:
    """Both rollouts, each in pieces (:class:`_Chunked`) over one ``mapaccum`` of an SX step.

    The running sums of e^2 and tau^2 (and of their K-derivatives) are carried as states, so the
    graph holds a few scalars rather than the (3n, N + 1) records: the trapezoid rule is then
    sum_{k=0}^{N} f_k - (f_0 + f_N) / 2, divided by N (T = N dt). The sensitivities follow
    S+ = (d step / dx) S + d step / dK from S(0) = 0, and d f_k / dK = (df/dx) S_k + df/dK.
    """
    cm = mechanism(model).casadi
    n, nx = cm.dof, 2 * cm.dof
    step, reference = cm.rk4_step(dt), cm["reference_sinusoid"]
    x = ca.SX.sym("x", nx)
    K, p_plant, p_ctrl = (
        ca.SX.sym("K", nx),
        ca.SX.sym("p_plant", cm.n_params),
        ca.SX.sym("p_ctrl", cm.n_params),
    )
    ref, S = ca.SX.sym("ref", 4 * n), ca.SX.sym("S", nx, nx)
    fixed = [K, p_plant, p_ctrl, ref]
    # the step index k is carried as a state (t = k dt inside the step, the C driver's times,
    # exact: k is a whole float): the code holds no table of times and its size does not grow
    # with the number of steps
    k = ca.SX.sym("k")
    x_next, u = step(x, k * dt, *fixed)
    x_ref, _ = reference(k * dt, ref)
    f = ca.vertcat(ca.sumsqr(x_ref[:n] - x[:n]), ca.sumsqr(u))  # e^2 and tau^2 at (x, t)
    df = ca.jacobian(f, x) @ S + ca.jacobian(f, K)
    S_next = ca.jacobian(x_next, x) @ S + ca.jacobian(x_next, K)
    sums, dsums = ca.SX.sym("sums", 2), ca.SX.sym("dsums", 2 * nx)
    point = ca.Function("point", [x, k, *fixed], [f])
    dpoint = ca.Function("dpoint", [x, S, k, *fixed], [f, df])
    plain = ca.Function("plain", [ca.vertcat(x, sums, k), *fixed], [ca.vertcat(x_next, sums + f, k + 1)])
    carried = ca.vertcat(x, ca.vec(S), sums, dsums, k)
    carried_next = ca.vertcat(x_next, ca.vec(S_next), sums + f, dsums + ca.vec(df), k + 1)
    sensitive = ca.Function("sensitive", [carried, *fixed], [carried_next])

    def costs_end(last: ca.MX, x0: ca.MX, given: list[ca.MX]) -> list[ca.MX]:
        f_0, f_n = point(x0, 0.0, *given), point(last[:nx], steps, *given)
        return [(last[nx : nx + 2] + 0.5 * (f_n - f_0)) / steps]

    zero_S = ca.DM.zeros(nx, nx)

    def sensitivities_end(last: ca.MX, x0: ca.MX, given: list[ca.MX]) -> list[ca.MX]:
        x_n, S_n = last[:nx], ca.reshape(last[nx : nx + nx * nx], nx, nx)
        f_0, df_0 = dpoint(x0, zero_S, 0.0, *given)
        f_n, df_n = dpoint(x_n, S_n, steps, *given)
        offset = nx + nx * nx
        d_costs = (ca.reshape(last[offset + 2 : offset + 2 + 2 * nx], 2, nx) + 0.5 * (df_n - df_0)) / steps
        s_costs = (last[offset : offset + 2] + 0.5 * (f_n - f_0)) / steps
        return [s_costs, d_costs]

    sizes = {"K": nx, "p_plant": cm.n_params, "p_ctrl": cm.n_params, "ref": 4 * n}
    return _Rollouts(
        _chunked(
            _ROLLOUT_NAMES[0],
            plain,
            steps,
            sizes,
            lambda x0: ca.vertcat(x0, 0.0, 0.0, 0.0),
            costs_end,
            ["costs"],
        ),
        _chunked(
            _ROLLOUT_NAMES[1],
            sensitive,
            steps,
            sizes,
            lambda x0: ca.vertcat(x0, ca.vec(zero_S), ca.DM.zeros(2 + 2 * nx + 1)),
            sensitivities_end,
            ["costs", "jac"],
        ),
        compiled=False,
    )


def _chunked(
    name: str,
    step: ca.Function,
    steps: int,
    sizes: Mapping[str, int],
    start: Callable[[ca.MX], ca.MX],
    end: Callable[[ca.MX, ca.MX, list[ca.MX]], list[ca.MX]],
    outputs: list[str],
) -> _Chunked:
    """The pieces of ``steps`` applications of ``step(state, *given)``: a ``mapaccum`` returns
    every intermediate state and broadcasts ``given`` to one column per step, so one over all the
    steps would cost memory (and code: its broadcast) in proportion to them; a chunk holds _CHUNK
    states, and the chunks are applied one after the other by :meth:`_Chunked.__call__`."""
    state = ca.MX.sym("state", step.sparsity_in(0).shape[0])
    x0 = ca.MX.sym("x0", sizes["K"])
    given = [ca.MX.sym(key, size) for key, size in sizes.items()]
    names = ["state", *sizes]

    def advance(count: int, piece: str) -> ca.Function:
        last = step.mapaccum(f"{name}_{piece}_steps", count)(state, *given)[:, -1]
        return ca.Function(f"{name}_{piece}", [state, *given], [last], names, ["later"])

    chunks, rest = divmod(steps, _CHUNK)  # (:func:`_external` loads them by these names)
    return _Chunked(
        start=ca.Function(f"{name}_start", [x0], [start(x0)], ["x0"], ["state"]),
        chunk=advance(_CHUNK, "chunk"),
        rest=advance(rest, "rest") if rest else None,
        end=ca.Function(
            f"{name}_end", [state, x0, *given], end(state, x0, given), ["state", "x0", *sizes], outputs
        ),
        chunks=chunks,
    )


class _Interrupt(ca.Callback):  # type: ignore[misc]  # CasADi has no type hints
    """IPOPT's iteration callback: returns 1 (IPOPT stops: User_Requested_Stop) once ``_STOP`` is
    set, by the SIGINT handler :func:`_interruptible` installs; calls ``on_iteration`` first."""

    def __init__(self, nx: int, ng: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "f": 1, "g": ng, "lam_x": nx, "lam_g": ng, "lam_p": n_p}
        self.on_iteration: Callable[[], None] | None = None
        self.construct("tuning_interrupt", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        if self.on_iteration is not None:
            self.on_iteration()
        return [1 if _STOP.is_set() else 0]


_STOP = threading.Event()  # set by Ctrl-C inside :func:`_interruptible`


@contextmanager
def _interruptible() -> Iterator[None]:
    """Ctrl-C inside: KeyboardInterrupt, raised at the end of the rollout's current chunk
    (:class:`_Chunked`; inside IPOPT the evaluation stops it at once) or at IPOPT's next iteration
    (:class:`_Interrupt`): CasADi's calls would otherwise swallow it. Off the main thread (no
    signal handler there) a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STOP.clear()
    previous = signal.signal(signal.SIGINT, lambda signum, frame: _STOP.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        stopped = _STOP.is_set()
        _STOP.clear()
    if stopped:
        raise KeyboardInterrupt


def _check_interrupt() -> None:
    """KeyboardInterrupt when Ctrl-C has been pressed (``_STOP`` stays set until
    :func:`_interruptible` ends, so every evaluation IPOPT still tries stops at once too)."""
    if _STOP.is_set():
        raise KeyboardInterrupt


class _StderrUntilInterrupt:
    """sys.stderr while IPOPT runs: writes pass through (the CLI's progress) until Ctrl-C, and are
    dropped from then on: CasADi warns on stderr when an evaluation stops IPOPT by raising
    KeyboardInterrupt, which would precede the CLI's one line "interrupted"."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        return len(text) if _STOP.is_set() else int(self._stream.write(text))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextmanager
def _solving() -> Iterator[None]:
    """Around an IPOPT solve: KeyboardInterrupt when Ctrl-C has stopped it, whether IPOPT returned
    (an evaluation raised it inside IPOPT, or the iteration callback stopped it) or CasADi raised
    it as a RuntimeError (an evaluation outside IPOPT's loop); CasADi's warning about it muted."""
    stream = sys.stderr
    # only the main thread is interrupted (:func:`_interruptible`), and only it swaps the stream
    # (two threads swapping and restoring it could leave the wrapper in place)
    main = threading.current_thread() is threading.main_thread()
    if main:
        sys.stderr = _StderrUntilInterrupt(stream)  # type: ignore[assignment]  # write() is what CasADi uses
    try:
        yield
    except RuntimeError:
        _check_interrupt()
        raise
    finally:
        if main:
            sys.stderr = stream
    _check_interrupt()


class _Terms(ca.Callback):  # type: ignore[misc]  # CasADi has no type hints
    """A function of K (2n) evaluated in Python, ``evaluate(K)`` of shape ``shape``: the rollouts
    run chunk by chunk (:class:`_Chunked`) inside IPOPT's graph, so that Ctrl-C stops an
    evaluation between two chunks (the KeyboardInterrupt makes IPOPT return at once)."""

    def __init__(
        self, name: str, nk: int, shape: tuple[int, int], evaluate: Callable[[Array], Array]
    ) -> None:
        ca.Callback.__init__(self)
        self.nk, self.shape, self.evaluate = nk, shape, evaluate
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.nk, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(*self.shape)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        return [ca.DM(self.evaluate(np.asarray(arg[0], dtype=np.float64).ravel()))]


class _Problem:
    """J(K) of one scenario (mean over its plants), its exact Jacobian, and the IPOPT solver."""

    def __init__(self, s: Scenario) -> None:
        cm = mechanism(s.model).casadi
        self.scenario, self.n = s, cm.dof
        r = _rollouts(s.model, s.dt, s.n_steps)
        nx, count = 2 * cm.dof, len(s.plants)

        def each_plant(K: Array) -> Array:
            """(2, P): J's two terms on each plant."""
            return np.column_stack(
                [np.asarray(r.costs(K, s.x0, p, s.controller, s.reference)[0]).ravel() for p in s.plants]
            )

        def jacobian_sum(K: Array) -> Array:
            """(2, 2n): the Jacobians of the two terms in K, summed over the plants."""
            total = np.zeros((2, nx))
            for p in s.plants:
                total = total + np.asarray(r.sensitivities(K, s.x0, p, s.controller, s.reference)[1])
            return total

        self.each_plant = each_plant
        # kept here: the graph below refers to them, Python must not free them
        self._terms = _Terms("tuning_plant_terms", nx, (2, count), each_plant)
        self._jacobian = _Terms("tuning_plant_jacobian", nx, (2, nx), jacobian_sum)
        K = ca.MX.sym("K", nx)
        mean = ca.sum2(self._terms(K)) / count
        jac_sum = self._jacobian(K)
        outputs = [ca.MX.sym("tracking"), ca.MX.sym("torque")]
        jacobian = ca.Function("jac_tuning_J", [K, *outputs], [jac_sum[0, :] / count, jac_sum[1, :] / count])
        # jac_penalty 0: CasADi differentiates J through the custom Jacobian, never its own AD
        self.J = ca.Function(
            "tuning_J", [K], [mean[0], mean[1]], {"custom_jacobian": jacobian, "jac_penalty": 0}
        )
        self.compiled = r.compiled
        # f = J / s(w), as [1, w] / s (:func:`_scaled`): the same minimiser; J itself up to
        # w = _SCALE_FROM (IPOPT's settings are those of the sweep 0.1 .. 1e3), then sized as
        # there (with J itself IPOPT fails in its step at w = 1e300, J ~ 1e296)
        z, weights = ca.MX.sym("z", 2 * self.n), ca.MX.sym("w", 2)
        gains = cm["lq_gains"](self.weights(z))
        tracking, torque = self.J(gains)
        f = weights[0] * tracking + weights[1] * torque
        nlp = {"x": z, "p": weights, "f": f, "g": gains[1::2] * s.dt}
        options: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",  # no banner
            "print_time": False,
            "ipopt.tol": 1e-12,
            "ipopt.acceptable_tol": 1e-10,
            "ipopt.max_iter": 300,  # 5 .. 30 when it converges
            "ipopt.hessian_approximation": "limited-memory",
            # a trial step to huge gains can blow the rollout up: IPOPT then shortens the step
            "show_eval_warnings": False,
        }
        # IPOPT runs in C, deaf to Ctrl-C: this callback, called at every iteration, stops it
        self.interrupt = _Interrupt(2 * self.n, self.n, 2)
        options["iteration_callback"] = self.interrupt
        self.solver = ca.nlpsol("tune", "ipopt", nlp, options)
        # from a neighbouring optimum and its multipliers (a sweep): a barrier this small and
        # bounds pushed this little keep IPOPT near it; this halves the iterations of a sweep
        warm: dict[str, Any] = {
            "ipopt.mu_init": 1e-8,
            "ipopt.bound_push": 1e-9,
            "ipopt.bound_frac": 1e-9,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
        }
        self.warm_solver = ca.nlpsol("tune_warm", "ipopt", nlp, options | warm)

    def weights(self, z: Any) -> Any:
        """[Q1.., Q2.., R..] from the variables z = [log(Q1/R).., log m..]: c = 2 sqrt(a) (m^2 - 1)."""
        n = self.n
        return ca.vertcat(
            ca.exp(z[:n]), 2.0 * ca.exp(0.5 * z[:n]) * ca.expm1(2.0 * z[n:]), ca.DM.ones(n) * _R
        )

    def bounds(self) -> dict[str, Array]:
        lo, hi = _problem_bounds(self.n)
        return {"lbx": lo, "ubx": hi, "lbg": np.zeros(self.n), "ubg": np.full(self.n, MAX_STEP_GAIN)}

    def cost(self, weights: ArrayLike, w: float) -> WeightCost:
        """The weight set (Q1.., Q2.., R..) with its gains and J on the scenario's plants."""
        n = self.n
        values = np.asarray(weights, dtype=np.float64).ravel()
        gains = np.asarray(mechanism(self.scenario.model).casadi["lq_gains"](values)).ravel()
        each = np.asarray(self.each_plant(gains), dtype=np.float64).reshape(2, -1)
        tracking, torque = (float(v) for v in each.mean(axis=1))
        return WeightCost(
            Q1=tuple(float(v) for v in values[:n]),
            Q2=tuple(float(v) for v in values[n : 2 * n]),
            R=tuple(float(v) for v in values[2 * n :]),
            K=tuple((float(gains[2 * i]), float(gains[2 * i + 1])) for i in range(n)),
            J=tracking + w * torque,
            tracking_cost=tracking,
            torque_cost=torque,
            plant_J=tuple(float(v) for v in each[0] + w * each[1]),
        )

    def active_bounds(self, lam_x: Array, lam_g: Array, f: float) -> tuple[str, ...]:
        """The bounds the optimum stops on: those whose IPOPT multiplier is not negligible (an
        inactive bound's is ~1e-12 of J or less, an active one's 1e-2 of J or more here)."""
        n, threshold = self.n, _ACTIVE * abs(f)
        names = [
            (f"Q1/R >= {A_BOUNDS[0]:g}", f"Q1/R <= {A_BOUNDS[1]:g}"),
            ("Q2/R >= 0 (K2 = sqrt(2 K1): critical damping)", f"K2 / sqrt(2 K1) <= {M_BOUNDS[1]:g}"),
        ]
        active = []
        for i in range(n):
            for kind, lam in ((0, lam_x[i]), (1, lam_x[n + i])):
                if abs(lam) > threshold:  # CasADi's sign: < 0 on a lower bound, > 0 on an upper
                    active.append(f"joint {i + 1}: {names[kind][0 if lam < 0 else 1]}")
            if lam_g[i] > threshold:
                active.append(f"joint {i + 1}: K2 dt <= {MAX_STEP_GAIN:g}")
        return tuple(active)


_PROBLEMS: dict[tuple[Scenario, str | None], _Problem] = {}


def _problem(s: Scenario) -> _Problem:
    key = (s, _compiler())
    if key not in _PROBLEMS:
        if len(_PROBLEMS) >= _MAX_CACHED:
            _PROBLEMS.clear()
        _PROBLEMS[key] = _Problem(s)
    return _PROBLEMS[key]


# ----------------------------------------------------------------------------- the C check


def scenario_cost(K: ArrayLike, s: Scenario, torque_weight: float) -> tuple[Array, Array, Array]:
    """J, tracking and torque terms (means over the scenario's plants) from C simulations, for gains
    K of shape (n, 2) or (G, n, 2), NaN where a run diverged: the tracking term is rms_error^2 and
    the torque term rms_torque^2 of the batch summaries, the trapezoid rule on the step grid of
    |e|^2 = sum over joints of (q_d - q)^2 and of |tau|^2, so nothing is recorded. Each gain set
    runs on every plant, all G x P runs in one batch call."""
    w = torque_weight_value(torque_weight)
    mech = mechanism(s.model)
    n, count = mech.dof, len(s.plants)
    values = finite_array("K", K)
    if values.ndim not in (2, 3) or values.shape[-2:] != (n, 2) or values.size == 0:
        raise ValueError(f"K must have shape ({n}, 2) or (G, {n}, 2), got {values.shape}")
    gains = values.reshape(-1, n, 2)
    plants = np.tile(np.array(s.plants), (len(gains), 1))
    result = mech.simulate_batch(
        np.array(s.x0),
        K=np.repeat(gains, count, axis=0),
        plant=dict(zip(mech.parameter_names, plants.T)),
        controller=dict(zip(mech.parameter_names, s.controller)),
        reference=np.array(s.reference),
        t_final=s.t_final,
        dt=s.dt,
    )
    tracking = (result.rms_error**2).reshape(-1, count).mean(axis=1)
    torque = (result.rms_torque**2).reshape(-1, count).mean(axis=1)
    return tracking + w * torque, tracking, torque


# ----------------------------------------------------------------------------- tuning


def _paper_weights(n: int) -> list[Array]:
    return [
        np.concatenate([np.full(n, q1 / r), np.full(n, q2 / r), np.full(n, _R)])
        for q1, q2, r in SECTION_IV_WEIGHTS
    ]


def _start(start: tuple[float, float] | WeightCost | None, n: int) -> Array:
    """z = [log(Q1/R).., log m..] to start from: a (Q1/R, Q2/R) pair on every joint or a weight set."""
    if isinstance(start, WeightCost):
        a, c = np.array(start.Q1) / np.array(start.R), np.array(start.Q2) / np.array(start.R)
        if a.shape != (n,):
            raise ValueError(f"start must have {n} joints, got {a.shape[0]}")
    else:
        q1, q2, r = SECTION_IV_WEIGHTS[0]
        pair = (q1 / r, q2 / r) if start is None else start
        values = finite_array("start", pair)
        if values.shape != (2,) or not values[0] > 0 or not values[1] >= 0:
            raise ValueError(f"start must be (Q1/R > 0, Q2/R >= 0), got {pair!r}")
        a, c = np.full(n, values[0]), np.full(n, values[1])
    z = np.concatenate([np.log(a), 0.5 * np.log1p(c / (2.0 * np.sqrt(a)))])
    b = _problem_bounds(n)
    return np.clip(z, b[0], b[1])


def _problem_bounds(n: int) -> tuple[Array, Array]:
    lo = np.concatenate([np.full(n, math.log(A_BOUNDS[0])), np.full(n, math.log(M_BOUNDS[0]))])
    hi = np.concatenate([np.full(n, math.log(A_BOUNDS[1])), np.full(n, math.log(M_BOUNDS[1]))])
    return lo, hi


def _tune(
    problem: _Problem, w: float, z_start: Array, begin: float, multipliers: dict[str, Any] | None = None
) -> tuple[TuningResult, dict[str, Any]]:
    """The optimum from z_start (warm, with a previous solution's ``multipliers``), and its own."""
    n = problem.n
    solver = problem.solver if multipliers is None else problem.warm_solver
    warm = {}
    if multipliers is not None:  # they scale with f = J / s(w)
        ratio = multipliers["scale"] / _scale(w)
        warm = {"lam_x0": multipliers["lam_x0"] * ratio, "lam_g0": multipliers["lam_g0"] * ratio}
    with _solving():
        solution = solver(x0=z_start, p=_scaled(w), **problem.bounds(), **warm)
    stats = solver.stats()
    status, iterations = str(stats.get("return_status", "")), int(stats.get("iter_count", -1))
    lam_x, lam_g = np.asarray(solution["lam_x"]).ravel(), np.asarray(solution["lam_g"]).ravel()
    z_opt = np.asarray(solution["x"], dtype=np.float64).ravel()
    z_opt[n:] = np.maximum(z_opt[n:], 0.0)
    optimum = problem.cost(np.asarray(problem.weights(z_opt)).ravel(), w)
    if status in CONVERGED_STATUSES:
        polished = _polished(problem, w, z_opt, solution)
        if polished is not None:
            z_on, more = polished
            iterations += more
            on_bounds = problem.cost(np.asarray(problem.weights(z_on)).ravel(), w)
            if on_bounds.J <= optimum.J:  # never worse than the point IPOPT stopped at
                optimum = on_bounds
    result = TuningResult(
        optimum=optimum,
        torque_weight=w,
        paper=tuple(problem.cost(weights, w) for weights in _paper_weights(n)),
        iterations=iterations,
        seconds=time.perf_counter() - begin,
        scenario=problem.scenario,
        status=status,
        active_bounds=problem.active_bounds(lam_x, lam_g, float(solution["f"])),
    )
    return result, {"lam_x0": solution["lam_x"], "lam_g0": solution["lam_g"], "scale": _scale(w)}


def _polished(problem: _Problem, w: float, z: Array, solution: dict[str, Any]) -> tuple[Array, int] | None:
    """The optimum with each variable whose bound is active fixed on it, from z, and IPOPT's
    iterations; None when no variable bound is active or this solve does not converge.

    IPOPT is an interior-point method: it stops a little inside an active bound (Q2/R ~ 1e-3
    where the optimum is at critical damping, Q2/R = 0, with J ~ 3e-9 higher), and a fixed
    variable is removed from its problem, so the bound's value is then exact.
    """
    lo, hi = _problem_bounds(problem.n)
    lam_x = np.asarray(solution["lam_x"]).ravel()
    on = np.abs(lam_x) > _ACTIVE * abs(float(solution["f"]))  # as in _Problem.active_bounds
    if not on.any():
        return None
    at = np.where(lam_x < 0, lo, hi)  # CasADi's sign: < 0 on a lower bound, > 0 on an upper
    lbx, ubx = np.where(on, at, lo), np.where(on, at, hi)
    with _solving():
        polish = problem.warm_solver(
            x0=np.where(on, at, z),
            p=_scaled(w),
            lbx=lbx,
            ubx=ubx,
            lbg=problem.bounds()["lbg"],
            ubg=problem.bounds()["ubg"],
            lam_x0=solution["lam_x"],
            lam_g0=solution["lam_g"],
        )
    stats = problem.warm_solver.stats()
    if stats.get("return_status") not in CONVERGED_STATUSES:
        return None
    z_on = np.asarray(polish["x"], dtype=np.float64).ravel()
    z_on[on] = at[on]
    return z_on, int(stats.get("iter_count", 0))


def _scale(w: float) -> float:
    return max(1.0, w / _SCALE_FROM)


def _scaled(w: float) -> Array:
    """[1, w] / s(w): J itself up to w = _SCALE_FROM, J _SCALE_FROM / w above (no overflow)."""
    s = _scale(w)
    return np.array([1.0 / s, w / s if s == 1.0 else _SCALE_FROM])


def _solved(
    problem: _Problem, w: float, z_start: Array, begin: float, multipliers: dict[str, Any] | None = None
) -> tuple[TuningResult, dict[str, Any]]:
    """:func:`_tune`, and when IPOPT stalls (J is not convex in the gains: with a plant far from
    the controller's model L-BFGS can wander on a ridge for hundreds of iterations), once more
    from the best point of a coarse grid (:func:`_grid_start`); the iterations are summed."""
    result, found = _tune(problem, w, z_start, begin, multipliers)
    if result.converged:
        return result, found
    again, found_again = _tune(problem, w, _grid_start(problem, w), begin)
    iterations = result.iterations + again.iterations
    if again.converged or again.J < result.J:
        return replace(again, iterations=iterations), found_again
    return replace(result, seconds=again.seconds, iterations=iterations), found


def _grid_start(problem: _Problem, w: float) -> Array:
    """z of the best of the same gains on every joint over a grid: K1 = 10^-1 .. 10^4 (16
    log-spaced), K2 = m sqrt(2 K1) with m = 1 .. 10 (6 log-spaced), K2 dt <= MAX_STEP_GAIN; J by
    the CasADi rollout (~0.1 s on the paper's scenario)."""
    n, dt = problem.n, problem.scenario.dt
    best, z = math.inf, _start(None, n)
    for k1 in np.logspace(-1.0, 4.0, 16):
        for m in np.logspace(0.0, 1.0, 6):
            k2 = m * math.sqrt(2.0 * k1)
            if k2 * dt > MAX_STEP_GAIN:
                continue
            _check_interrupt()  # up to 96 rollouts: ~15 s at 10^6 steps
            each = np.asarray(problem.each_plant(np.tile([k1, k2], n)), dtype=np.float64).reshape(2, -1)
            J = float(each[0].mean() + w * each[1].mean())
            if best > J:  # NaN (a blown-up run) never is lower
                best, z = J, np.concatenate([np.full(n, 2.0 * math.log(k1)), np.full(n, math.log(m))])
    lo, hi = _problem_bounds(n)
    return np.clip(z, lo, hi)


def tune_weights(
    torque_weight: float,
    *,
    model: str = DEFAULT_MODEL,
    scenario: RunScenario | None = None,
    x0: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    plant: Mapping[str, Any] | None = None,
    plants: Sequence[Mapping[str, Any]] | None = None,
    controller: Mapping[str, Any] | None = None,
    start: tuple[float, float] | WeightCost | None = None,
    progress: Callable[[int], None] | None = None,
) -> TuningResult:
    """The weights Q1/R, Q2/R per joint (R = 1) minimising J(w) on the scenario, by IPOPT.

    Parameters
    ----------
    torque_weight : float
        w > 0 in J = (1/T) int e^2 dt + w (1/T) int tau^2 dt.
    model : str
        Any of :func:`pendulum.mechanisms` with the computed-torque LQ law.
    scenario : pendulum.Scenario, optional
        The run settings (:class:`pendulum.Scenario`); tuning honours x0, reference, t_final and
        dt and refuses the others with the reason (see :func:`scenario`). Default the paper's.
    x0, reference, t_final, dt : optional
        Settings of :class:`pendulum.Scenario` as keywords, over ``scenario``'s.
    plant, controller : mapping, optional
        The plant and the controller's model (parameter names to values, missing names nominal).
    plants : sequence of mappings, optional
        The robust variant: minimise the mean J over these plants, the controller's model
        staying ``controller``.
    start : (float, float) or WeightCost, optional
        (Q1/R, Q2/R) on every joint, or a weight set (a result's ``optimum``), to start from;
        default the paper's first set (20, 20).
    progress : callable, optional
        Called with the number of IPOPT iterations done, after each (a retry from the grid
        counts on). Not the Scenario's ``progress`` (trajectory-steps), which is refused.

    Returns
    -------
    TuningResult
        The optimum, its gains and J, beside the paper's sets on the same scenario.

    Raises
    ------
    ValueError
        A bad argument (w must be finite and > 0; T / dt <= MAX_TUNING_STEPS), or a setting
        tuning cannot honour (naming it and why).
    TuningFailed
        IPOPT stopped on a status not in CONVERGED_STATUSES (its last iterate is the
        exception's ``result``): a non-optimum is never returned as the optimum.
    """
    begin = time.perf_counter()
    w = torque_weight_value(torque_weight)
    s = _checked_scenario(
        model,
        scenario=scenario,
        x0=x0,
        reference=reference,
        t_final=t_final,
        dt=dt,
        plant=plant,
        plants=plants,
        controller=controller,
    )
    with _interruptible():
        return _tune_weights(w, s, start, begin, progress)


def _tune_weights(
    w: float,
    s: Scenario,
    start: tuple[float, float] | WeightCost | None,
    begin: float,
    progress: Callable[[int], None] | None,
) -> TuningResult:
    problem = _problem(s)
    done = 0

    def iteration() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done)

    problem.interrupt.on_iteration = iteration
    try:
        result = _solved(problem, w, _start(start, problem.n), begin)[0]
    finally:
        problem.interrupt.on_iteration = None
    if not result.converged:
        raise TuningFailed(result)
    return result


def pareto_front(
    torque_weights: Sequence[float] = FRONT_WEIGHTS,
    *,
    model: str = DEFAULT_MODEL,
    scenario: RunScenario | None = None,
    x0: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    plant: Mapping[str, Any] | None = None,
    plants: Sequence[Mapping[str, Any]] | None = None,
    controller: Mapping[str, Any] | None = None,
    progress: Callable[[int, int, TuningResult], None] | None = None,
) -> tuple[TuningResult, ...]:
    """The optimum of J(w) for each w of an increasing sweep, on one scenario (the arguments as
    for :func:`tune_weights`): the trade-off of tracking against torque. Each tuning starts from
    the previous optimum; ``progress(done, total, result)`` is called after each."""
    if isinstance(torque_weights, (str, bytes)) or not isinstance(torque_weights, Sequence):
        raise ValueError("torque_weights must be a sequence of w > 0")
    weights = [torque_weight_value(w) for w in torque_weights]
    positive_int("the number of torque_weights", len(weights), MAX_FRONT_POINTS)
    if any(b <= a for a, b in zip(weights, weights[1:])):
        raise ValueError("torque_weights must be strictly increasing")
    s = _checked_scenario(
        model,
        scenario=scenario,
        x0=x0,
        reference=reference,
        t_final=t_final,
        dt=dt,
        plant=plant,
        plants=plants,
        controller=controller,
    )
    with _interruptible():
        return _front(_problem(s), weights, progress)


def _front(
    problem: _Problem, weights: list[float], progress: Callable[[int, int, TuningResult], None] | None
) -> tuple[TuningResult, ...]:
    results: list[TuningResult] = []
    z, multipliers = _start(None, problem.n), None
    for w in weights:
        result, multipliers = _solved(problem, w, z, time.perf_counter(), multipliers)
        results.append(result)
        z = _start(result.optimum, problem.n)
        if progress is not None:
            progress(len(results), len(weights), result)
    front = _repaired(problem, results)
    for result in front:
        if not result.converged:
            raise TuningFailed(result)
    return tuple(front)


def _repaired(problem: _Problem, results: list[TuningResult]) -> list[TuningResult]:
    """J(w) has local minima (the front jumps where two branches tie): where another point of
    the sweep gives a lower J at some w, the warm start has followed a worse branch, and that w is
    tuned again from the better point."""
    for i, r in enumerate(results):
        w = r.torque_weight
        values = [p.tracking_cost + w * p.torque_cost for p in results]
        best = int(np.argmin(values))
        if values[best] < r.J * (1 - 1e-9):
            again, _ = _tune(problem, w, _start(results[best].optimum, problem.n), time.perf_counter())
            if again.J < r.J:
                results[i] = replace(again, seconds=r.seconds + again.seconds)
    return results
