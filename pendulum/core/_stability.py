"""dt against RK4's stability region: the system RK4 integrates (the closed loop, or the open-loop
plant at every rest configuration) linearised, row by row, and the control period of a hold."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from pendulum.core import linear_design
from pendulum.core._layout import Layout, layout
from pendulum.core._time_grid import TimeGrid
from pendulum.core.backends import evaluate, get_backend, metadata

Array = NDArray[np.float64]

#: A decaying mode lambda needs |R(dt lambda)| <= 1; dt is kept to 90% of the step where |R| = 1
#: along lambda's ray. The linearisation is at rest with zero reference, and with a mismatched
#: controller model the Jacobian changes along the run (its gravity terms go with cos(theta)); at
#: 90% a mode on the real axis is still damped by |R(-2.51)| = 0.65 a step, while at the edge
#: itself an error would never decay and a small change of the Jacobian makes it grow.
RK4_STABLE_FRACTION = 0.9
#: A growing mode (the inverted pendulum's saddle) has no stability to keep: |dt lambda| <= 1 keeps
#: RK4's growth factor R(z) within 0.83% of the exact e^z (max of |R(z) e^-z - 1| over Re z >= 0,
#: |z| <= 1; 0.37% on the real axis), so the mode grows at the rate of the continuous system.
RK4_GROWTH_LIMIT = 1.0


def _rk4_amplification(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """RK4's stability function: one step multiplies the mode of eigenvalue lambda by R(dt lambda)."""
    return 1 + z * (1 + z * (1 / 2 + z * (1 / 6 + z / 24)))


def rk4_step_limit(eigenvalues: object) -> Array:
    """The largest dt RK4 may take for each eigenvalue (see RK4_STABLE_FRACTION, RK4_GROWTH_LIMIT).

    Decaying modes (Re lambda <= 0): the edge of RK4's region along lambda's ray, found by bisection
    (the region is star-shaped on rays of the left half-plane and lies within |z| < 2.97, so
    |R(u lambda / |lambda|)| <= 1 holds exactly for u up to the edge); inf for lambda = 0.
    """
    lam = np.asarray(eigenvalues, dtype=np.complex128)
    size = np.abs(lam)
    ray = lam / np.where(size > 0, size, 1.0)
    inside, outside = np.zeros(lam.shape), np.full(lam.shape, 3.0)
    for _ in range(42):  # 3 / 2^42 < 1e-12: the edge to 1e-12
        middle = 0.5 * (inside + outside)
        # the tolerance keeps the undamped rays: |R(iy)| is 1 - y^6/72 + ... , 1 + rounding near 0
        ok = np.abs(_rk4_amplification(middle * ray)) <= 1 + 1e-12
        inside, outside = np.where(ok, middle, inside), np.where(ok, outside, middle)
    with np.errstate(divide="ignore"):
        stable = RK4_STABLE_FRACTION * inside / size
        growing = RK4_GROWTH_LIMIT / size
    return np.where(size == 0, np.inf, np.where(lam.real > 0, growing, stable))


def _square(matrices: Array, size: int) -> Array:
    return matrices.reshape(*matrices.shape[:-1], size, size) if matrices.shape[-1] != size else matrices


def _closed_loop_jacobians(shape: Layout, K: Array, p_plant: Array, p_ctrl: Array) -> Array:
    """(R, 1, 2 NQ, 2 NQ): each row's closed loop linearised at rest, zero reference."""
    nx = 2 * shape.dof
    rest = np.zeros(nx)
    (jacobian,) = evaluate(
        get_backend("c", shape.model),
        "closed_loop_jacobian",
        rest,
        rest,
        np.zeros(shape.dof),
        K,
        p_plant,
        p_ctrl,
    )
    return _square(jacobian, nx).reshape(-1, 1, nx, nx)


def rest_configurations(shape: Layout) -> list[tuple[int, ...]]:
    """The equilibrium indices k in {0, 1}^NQ: every coordinate at 0 or pi."""
    return list(itertools.product((0, 1), repeat=shape.dof))


def _plant_jacobians(shape: Layout, p_plant: Array) -> Array:
    """(R, 2^NQ, 2 NQ, 2 NQ): the open-loop plant linearised at each rest configuration (every
    coordinate hanging down or straight up)."""
    nx = 2 * shape.dof
    backend = get_backend("c", shape.model)
    (states,) = evaluate(backend, "equilibrium", np.array(rest_configurations(shape), dtype=np.float64))
    (jacobian,) = evaluate(backend, "jacobian_x", states[:, np.newaxis, :], np.zeros(shape.inputs), p_plant)
    return _square(jacobian, nx).swapaxes(0, 1)


def _linearisations(shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array) -> Array:
    """(R, places, 2 NQ, 2 NQ): what RK4 integrates, linearised: the closed loop (continuous
    control) or the open-loop plant at every rest configuration."""
    if continuous:
        return _closed_loop_jacobians(shape, K, p_plant, p_ctrl)
    return _plant_jacobians(shape, p_plant)


def _parameter_defaults(shape: Layout) -> Array:
    return np.array([row[2] for row in metadata(shape.model).PARAMETERS], dtype=np.float64)


def _extreme_parameters(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, row: int
) -> str:
    """The parameters of ``row`` that make its linearisation non-finite ("plant L1 = 1e-200"):
    each one whose default makes it finite, in the plant or the controller alone or else in
    both; when no one parameter does, every one that differs from its default."""
    names = [entry[0] for entry in metadata(shape.model).PARAMETERS]
    defaults = _parameter_defaults(shape)
    sets = {"plant": p_plant[min(row, len(p_plant) - 1)], "controller": p_ctrl[min(row, len(p_ctrl) - 1)]}
    if not continuous:
        del sets["controller"]  # the open-loop plant alone is linearised
    gains = K[min(row, len(K) - 1)][np.newaxis]

    def finite_without(j: int, which: tuple[str, ...]) -> bool:
        """Finite once parameter j of the sets ``which`` takes its default."""
        changed = {key: values.copy() for key, values in sets.items()}
        for key in which:
            changed[key][j] = defaults[j]
        plant = changed["plant"]
        controller = changed.get("controller", plant)
        jacobians = _linearisations(shape, continuous, gains, plant[np.newaxis], controller[np.newaxis])
        return bool(np.isfinite(jacobians).all())

    def shown(which: tuple[str, ...], j: int) -> list[str]:
        return [f"{key} {names[j]} = {sets[key][j]:.4g}" for key in which]

    culprits: list[str] = []
    for j in range(len(names)):
        extreme = tuple(key for key, values in sets.items() if values[j] != defaults[j])
        alone = [key for key in extreme if finite_without(j, (key,))]
        if alone:
            culprits += shown(tuple(alone), j)
        elif len(extreme) > 1 and finite_without(j, extreme):
            culprits += shown(extreme, j)
    if culprits:
        return ", ".join(culprits)
    differing = [
        text
        for j in range(len(names))
        for key in sets
        for text in shown((key,), j)
        if sets[key][j] != defaults[j]
    ]
    return ", ".join(differing) or "the defaults"


def _finite_linearisations(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, first: int = 0
) -> Array:
    """:func:`_linearisations`, refused with the parameters that make a row's model singular or
    overflow (a mass matrix that is singular in floating point, lengths of 1e-200 or 1e200)."""
    jacobians = _linearisations(shape, continuous, K, p_plant, p_ctrl)
    finite = np.isfinite(jacobians.reshape(len(jacobians), -1)).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        which = f" (trajectory {first + row})" if len(jacobians) > 1 or first else ""
        system = "closed loop" if continuous else "open-loop plant"
        raise ValueError(
            f"the parameters{which} make the model singular or overflow: the {system} linearised "
            f"at rest is not finite (its mass matrix is singular in floating point, or a term "
            f"overflows); extreme: {_extreme_parameters(shape, continuous, K, p_plant, p_ctrl, row)}"
        )
    return jacobians


def _place(shape: Layout, index: tuple[int, ...]) -> str:
    """ "at theta = pi", "at q1 = 0, q2 = pi": where a rest configuration is."""
    return "at " + ", ".join(f"{q} = {'pi' if k else '0'}" for q, k in zip(shape.state_names, index))


@dataclass(frozen=True)
class StepCheck:
    """Which parameter rows dt is too large for, and the row with the smallest limit."""

    unstable: NDArray[np.bool_]  # (R,): R = 1 when all trajectories share K, plant and controller
    row: int
    dt_max: float
    eigenvalue: complex
    where: str  # where the linearisation is taken
    held: bool  # sampled-data control: RK4 integrates the open-loop plant

    def message(self, dt: float) -> str:
        system = "open-loop plant" if self.held else "closed loop"
        label = system + (" (the torque held between samples)" if self.held else "")
        lam = self.eigenvalue
        # a double root comes out of eigvals split by rounding (-100 +- 1e-6i): shown as real
        real = abs(lam.imag) <= 1e-6 * abs(lam)
        text = f"{lam.real:.5g}" if real else f"{lam.real:.5g}{lam.imag:+.5g}i"
        which = f" (trajectory {self.row})" if len(self.unstable) > 1 else ""
        if lam.real > 0:
            problem = f"too large for RK4 on the {label}{which}"
            where = f"{self.where}; a growing mode: the {system} itself is unstable there"
            rule = f"|dt lambda| <= {RK4_GROWTH_LIMIT:g} to follow its growth"
        else:
            problem = f"outside RK4's stability region for the {label}{which}"
            where, rule = self.where, f"{RK4_STABLE_FRACTION:.0%} of RK4's stability limit along lambda"
        return (
            f"dt = {dt:g} s is {problem}: its eigenvalue {text} ({where}) needs dt <= "
            f"{self.dt_max:.4g} s ({rule}); take a smaller dt"
        )


CHECK_ROWS = 1 << 16  # rows per evaluation of the linearisation: bounded temporaries


def _step_limits(
    shape: Layout, continuous: bool, K: Array, p_plant: Array, p_ctrl: Array, first: int = 0
) -> tuple[Array, NDArray[np.complex128], NDArray[np.intp]]:
    """Per row: the smallest step limit of its eigenvalues, that eigenvalue, its place's index
    (``first``: the index of row 0 in the batch, for messages)."""
    jacobians = _finite_linearisations(shape, continuous, K, p_plant, p_ctrl, first)
    lam = np.linalg.eigvals(jacobians).astype(np.complex128)
    lam = lam.reshape(len(lam), -1)
    limits = rk4_step_limit(lam)
    which = limits.argmin(axis=1)
    rows = np.arange(len(which))
    return limits[rows, which], lam[rows, which], which // (2 * shape.dof)


@lru_cache(maxsize=1024)
def _one_row_limit(
    shape: Layout,
    continuous: bool,
    K: tuple[float, ...],
    p_plant: tuple[float, ...],
    p_ctrl: tuple[float, ...],
) -> tuple[float, complex, int]:
    """_step_limits of one parameter set, remembered: simulate() is often called with the same one."""
    limit, lam, place = _step_limits(
        shape, continuous, np.array([K]), np.array([p_plant]), np.array([p_ctrl])
    )
    return float(limit[0]), complex(lam[0]), int(place[0])


def check_steps(
    grid: TimeGrid,
    K: Array,
    p_plant: Array,
    p_ctrl: Array,
    shape: Layout | None = None,
    open_loop: bool = False,
) -> StepCheck:
    """dt against RK4's stability region for the system RK4 integrates, row by row.

    Continuous control: the closed loop of the plant and controller models run, linearised at
    rest with zero reference. Sampled-data control: within a hold RK4 integrates the plant alone,
    so the open-loop plant at every rest configuration (each coordinate at 0 or pi); so too with a
    given torque
    (``open_loop``: a torque table or a user controller, held over each step).
    """
    shape = shape or layout()
    continuous = grid.hold_steps == 0 and not open_loop
    places = (
        ("linearised at rest",) if continuous else tuple(_place(shape, k) for k in rest_configurations(shape))
    )
    rows = max(len(K), len(p_plant), len(p_ctrl)) if continuous else len(p_plant)
    if rows == 1:
        limit, eigenvalue, at = _one_row_limit(
            shape, continuous, *(tuple(a[0]) for a in (K, p_plant, p_ctrl))
        )
        return StepCheck(np.array([grid.dt > limit]), 0, limit, eigenvalue, places[at], not continuous)
    unstable = np.empty(rows, dtype=bool)
    best = (math.inf, 0, 0j, places[0])
    for start in range(0, rows, CHECK_ROWS):
        piece = slice(start, min(start + CHECK_ROWS, rows))
        gains, plant, ctrl = (a if len(a) == 1 else a[piece] for a in (K, p_plant, p_ctrl))
        smallest, lam, place = _step_limits(shape, continuous, gains, plant, ctrl, start)
        unstable[piece] = grid.dt > smallest
        i = int(smallest.argmin())
        if smallest[i] < best[0]:
            best = (float(smallest[i]), start + i, complex(lam[i]), places[place[i]])
    return StepCheck(unstable, best[1], best[0], best[2], best[3], not continuous)


def check_period(
    grid: TimeGrid, K: Array, shape: Layout, open_loop: bool = False
) -> linear_design.PeriodCheck | None:
    """Sampled-data control (a hold of the LQ computed torque): the control period against the
    closed-loop discrete eigenvalues of each gain row's error dynamics
    (:func:`pendulum.core.linear_design.check_control_period`); None when nothing is held."""
    if grid.hold_steps == 0 or open_loop:
        return None
    return linear_design.check_control_period(grid.hold_steps * grid.dt, K, shape.dof)
