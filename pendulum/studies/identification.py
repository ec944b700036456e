"""Identification of a model's parameters from measured runs: ``tau = Y(q, qd, qdd) pi``.

The generated ``regressor`` (derived by ``derive/regressor.py`` in the source checkout) gives
the generalised forces as linear in the model's base parameters ``pi`` once the fixed parameters
(lengths, gear ratio, gravity) are given. :func:`identify` filters the runs
(:mod:`pendulum.studies.measured_data`), stacks every sample of every file, and solves one bounded
least-squares problem:

- the regressor is evaluated at the low-passed states and then low-passed itself, by the same
  filter as the torque (see :func:`_filtered_regressor`);

- each joint's rows are weighted by the inverse of that joint's residual RMS of a first,
  unweighted pass (the joints' torques differ in noise and scale);
- the columns are scaled to unit RMS, and the problem is reduced to the small triangular factor
  of its normal equations before ``scipy.optimize.lsq_linear`` runs on it (one factorisation:
  10^6 samples take well under a second);
- physical consistency: a base parameter that is a sum of products of nonnegative parameters
  with nonnegative coefficients (a mass, an inertia, I1 + l1^2 m2, a friction coefficient) is
  bounded below by 0, unless ``bounds=False``;
- standard errors from the sandwich covariance with the per-sample scores summed over blocks
  longer than the filter's memory (batch means): filtered residuals are correlated in time, and
  the textbook ``sigma^2 (A^T A)^-1`` would understate the errors by the square root of the
  samples per correlation time.

Where the model has inertias about joints with their masses and centres of mass (I_k, m_k, r_k),
the final fit is over the physical parameters themselves, within their rules and I_k >= m_k r_k^2
(SLSQP on the reduced problem, from the box solution): the base parameters then always have a
physical set behind them (on the rig's run 00 both inertia constraints are active).

A full set of physical parameters is then chosen that reproduces the base parameters: the
parameters identified alone are set from them; the split of a combination (m2 inside
I1 + l1^2 m2 and m1 r1 + l1 m2, r2 inside m2 r2) is one consistent choice, the nearest to the
model's defaults (in log scale) that keeps every inertia about its joint at least m r^2.

Is the identified model good enough for a controller? :func:`margin_verdict` (run by
:func:`identify` for every model with a motor at each joint) takes a computed-torque LQ design (its
gains K; default eq. (16) of section IV's first weights) and asks, per identified physical parameter,
whether its 95 % confidence interval lies inside the design's stability margins
(:func:`pendulum.studies.margins.stability_margins` at the identified parameters): the controller's
model is the estimate p^, the true plant anywhere in p^ +- 1.96 sigma, so the loop must tolerate the
ratios p^/p in [p^/(p^ + 1.96 sigma), p^/(p^ - 1.96 sigma)] (up to infinity when the interval
reaches 0). The margins depend on the plant as well as on the ratio (a friction enters as the
difference b^ - b, a ratio of 3 at b = 0.01 is harmless where one of 1.5 at b = 1 is not), so each end
of the interval is judged by the margin with the plant there (the margins' own search,
:mod:`pendulum.studies.margins`): exact at both ends. sigma of a physical parameter is the base
parameters' covariance carried through the file's choice: the least change in log scale (the rule
that chose the split) that moves the base parameters by a given amount, linearised at the estimate.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pendulum.core._checks import scalar_with_rule, shown
from pendulum.core._repr import compact_repr
from pendulum.core.backends import check_model, evaluate, get_backend, metadata
from pendulum.studies.measured_data import (
    Filtering,
    MeasuredRun,
    PreparedRun,
    check_same_rig,
    lowpass_rows,
    prepare,
    read_run,
    trim_samples,
    trimmed,
)

Array = NDArray[np.float64]

#: The files :func:`write_identification` writes into its folder.
OUTPUT_FILES = (
    "identification.json",
    "parameters.yaml",
    "torque_fit.png",
    "residuals.png",
    "validation_torque.png",
    "replay.png",
)
#: Length of the open-loop replay windows [s].
REPLAY_WINDOW = 0.5
#: Relative error within which the chosen physical parameters must reproduce the base parameters.
RECONSTRUCTION_TOLERANCE = 1e-6
#: The confidence level of :func:`margin_verdict` and its two-sided normal quantile.
CONFIDENCE_LEVEL = 0.95
CONFIDENCE_Z = 1.959963984540054


@dataclass(frozen=True)
class Structure:
    """The generated regressor's layout: fixed and free parameters, monomials, base parameters."""

    model: str
    fixed: tuple[str, ...]
    free: tuple[str, ...]
    monomials: tuple[tuple[tuple[str, int], ...], ...]
    base: tuple[str, ...]
    dof: int
    parameters: tuple[tuple[str, str, float, str, str], ...]  # the metadata's PARAMETERS rows

    @property
    def defaults(self) -> dict[str, float]:
        return {row[0]: float(row[2]) for row in self.parameters}

    @property
    def rules(self) -> dict[str, str]:
        return {row[0]: row[3] for row in self.parameters}

    @property
    def units(self) -> dict[str, str]:
        return {row[0]: row[1] for row in self.parameters}


def structure(model: str) -> Structure:
    """The regressor layout of ``model``; an :class:`~pendulum.core.backends.UnknownName` (a
    KeyError listing the models) for a model that does not exist, a ValueError for one without a
    regressor."""
    meta = metadata(check_model(model))
    reg = getattr(meta, "REGRESSOR", None)
    if reg is None:
        raise ValueError(f"model {model!r} has no regressor: its dynamics are not linear in its parameters")
    return Structure(
        model, reg["fixed"], reg["free"], reg["monomials"], reg["base"], int(meta.DOF), meta.PARAMETERS
    )


def _fixed_values(st: Structure, fixed: Mapping[str, Any] | None) -> tuple[dict[str, float], dict[str, str]]:
    """Values of the fixed parameters (given, or the model's defaults) and where each came from;
    also any parameter absent from the dynamics (a length that only places the end effector)."""
    given = dict(fixed or {})
    if not isinstance(fixed, (Mapping, type(None))):
        raise ValueError(f"fixed must be a mapping of parameter names to values, got {shown(fixed)}")
    settable = [name for name, *_ in st.parameters if name not in st.free]
    for name in given:
        if name in st.free:
            raise ValueError(
                f"fixed: {name} is identified from the data; the parameters that can be fixed are "
                f"{', '.join(settable)}"
            )
        if name not in st.rules:
            raise ValueError(f"fixed: {st.model} has no parameter {name!r}; it has {', '.join(st.rules)}")
    values, sources = {}, {}
    for name in settable:
        if name in given:
            values[name] = scalar_with_rule(f"fixed {name}", given[name], st.rules[name])
            sources[name] = "given"
        else:
            values[name], sources[name] = st.defaults[name], "model default"
    return values, sources


@cache
def _exponents(st: Structure) -> tuple[tuple[str, ...], Array]:
    """The free parameters in the monomials and the (monomials, parameters) exponent matrix."""
    names = tuple(sorted({n for m in st.monomials for n, _ in m}))
    table = np.zeros((len(st.monomials), len(names)))
    for k, m in enumerate(st.monomials):
        for n, e in m:
            table[k, names.index(n)] = e
    return names, table


def _monomials(st: Structure, values: Mapping[str, float]) -> Array:
    """The monomials of the free parameters at ``values``."""
    names, table = _exponents(st)
    v = np.array([values[n] for n in names])
    return np.asarray(np.prod(v[None, :] ** table, axis=1), dtype=np.float64)


def _regressor(backend: Any, run: PreparedRun, p_fixed: Array) -> Array:
    """Y of every sample, (N, joints, base)."""
    return evaluate(backend, "regressor", run.state, run.ddq, p_fixed)[0]


#: Relative residual below which a regressor entry counts as a combination of others (at the probes).
COMBINATION_TOLERANCE = 1e-10


@cache
def _structure_of_entries(
    model: str, backend_name: str, p_fixed: tuple[float, ...]
) -> tuple[NDArray[np.intp], NDArray[np.intp], Array]:
    """Which entries (joint * base + column) of the regressor are not identically zero, and which
    few of them every other is a fixed linear combination of: filtering is linear, so only those
    few are filtered and the rest are combined from them (the rig: 9 of 12; its I2 and shoulder Ir
    entries are combinations of qdd1 and qdd2). Found at random states (a function that is not 0,
    or not a combination, is almost surely not so at all of them), seeded; a combination is
    accepted only when it reproduces its entry at every probe to ``COMBINATION_TOLERANCE``.

    Returns the nonzero entries, the positions of the filtered ones among them, and the mixing
    matrix (entries, filtered) with entry = mix @ filtered.
    """
    from scipy.linalg import qr

    backend = get_backend(backend_name, model)
    st = structure(model)
    rng = np.random.default_rng(0)
    width = st.dof * len(st.base)
    probes = 4 * width + 8
    x = rng.uniform(-3.0, 3.0, (probes, 2 * st.dof))
    qdd = rng.uniform(-3.0, 3.0, (probes, st.dof))
    values = evaluate(backend, "regressor", x, qdd, np.array(p_fixed))[0].reshape(probes, -1)
    used = np.flatnonzero(np.any(values != 0.0, axis=0))
    P = values[:, used] / np.linalg.norm(values[:, used], axis=0)
    _, R, pivots = qr(P, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(R))
    rank = int(np.sum(diagonal > COMBINATION_TOLERANCE * diagonal[0]))
    kept = np.sort(pivots[:rank])
    coefficients = np.linalg.lstsq(values[:, used][:, kept], values[:, used], rcond=None)[0]
    misfit = np.abs(values[:, used][:, kept] @ coefficients - values[:, used]).max(axis=0)
    if np.any(misfit > COMBINATION_TOLERANCE * np.abs(values[:, used]).max(axis=0)):
        kept, coefficients = np.arange(used.size), np.eye(used.size)  # filter every entry
    mix = np.asarray(coefficients.T, dtype=np.float64)
    mix[kept] = np.eye(kept.size)  # the filtered entries are themselves, exactly
    return used, kept, mix


@dataclass(frozen=True)
class FilteredRegressor:
    """A run's regressor, low-passed and trimmed, held as its nonzero entries only: entry r is
    (``joint[r]``, ``column[r]``) of Y with time series ``mix[r] @ signals`` (every other entry is
    0; ``signals`` are the few entries every other is a fixed combination of). The products the
    fit needs (normal equations, predictions, the covariance's scores) are matrix products over
    these rows: no (samples, joints, base) array is built."""

    signals: Array  # (S, N), each row contiguous
    mix: Array  # (K, S)
    joint: NDArray[np.intp]  # (K,)
    column: NDArray[np.intp]  # (K,)
    dof: int
    base: int

    @property
    def samples(self) -> int:
        return int(self.signals.shape[1])

    @property
    def rows(self) -> Array:
        """Every nonzero entry's time series, (K, N)."""
        return np.asarray(self.mix @ self.signals)

    def dense(self) -> Array:
        """Y as (N, joints, base)."""
        Y = np.zeros((self.samples, self.dof, self.base))
        Y[:, self.joint, self.column] = self.rows.T
        return Y

    def predict(self, estimate: Array) -> Array:
        """Y pi, (N, joints)."""
        A = np.zeros((self.dof, self.mix.shape[0]))
        A[self.joint, np.arange(self.mix.shape[0])] = estimate[self.column]
        return np.ascontiguousarray(((A @ self.mix) @ self.signals).T)

    def normal_equations(self, tau: Array) -> tuple[Array, Array]:
        """Per joint j, Y_j^T Y_j (joints, base, base) and Y_j^T tau_j (joints, base)."""
        # (K, K) and (K, joints): one product of the signals for every joint's Gram matrix
        products = self.mix @ (self.signals @ self.signals.T) @ self.mix.T
        against = self.mix @ (self.signals @ tau)
        grams = np.zeros((self.dof, self.base, self.base))
        rhss = np.zeros((self.dof, self.base))
        for j in range(self.dof):
            mine = np.flatnonzero(self.joint == j)
            grams[j][np.ix_(self.column[mine], self.column[mine])] = products[np.ix_(mine, mine)]
            rhss[j, self.column[mine]] = against[mine, j]
        return grams, rhss

    def block_scores(self, weighted_error: Array, length: int) -> Array:
        """The scores sum_j e_tj Y_tj summed over consecutive blocks of ``length`` samples,
        (blocks, base): the batch means of the sandwich covariance."""
        starts = np.arange(0, self.samples, length)
        sums = np.zeros((starts.size, self.base))
        blocks: dict[tuple[int, int], Array] = {}  # (signal, joint): its block sums against e_j
        for r in range(self.mix.shape[0]):
            j = int(self.joint[r])
            for s in (int(v) for v in np.flatnonzero(self.mix[r])):
                if (s, j) not in blocks:
                    blocks[s, j] = np.add.reduceat(self.signals[s] * weighted_error[:, j], starts)
                sums[:, self.column[r]] += self.mix[r, s] * blocks[s, j]
        return sums


def _filtered_regressor(
    backend: Any, run: MeasuredRun, p_fixed: Array, filtering: Filtering
) -> tuple[PreparedRun, FilteredRegressor]:
    """The run prepared and its regressor, evaluated at the low-passed states and then low-passed
    itself by the same filter before both are trimmed, so that the torque the model predicts is
    smoothed as the measured one is: Y of filtered states is not a filtered Y, cf atan(100 qd)
    switches sharply at each velocity reversal where the filtered measured torque is smooth. (On
    the rig's runs this predicts the other run's torques better, 0.14 against 0.15 N m on joint 1,
    than Y of the filtered states alone, or Y of states filtered at a higher cut-off.)"""
    whole = prepare(run, filtering, trim=False)
    raw = _regressor(backend, whole, p_fixed)
    count, dof, base = (int(n) for n in raw.shape)
    used, kept, mix = _structure_of_entries(backend.model, backend.name, tuple(float(v) for v in p_fixed))
    # the entries filtered as contiguous rows (one gather), along them: no transposes back
    signals = np.ascontiguousarray(raw.reshape(count, -1)[:, used[kept]].T)
    del raw
    signals = lowpass_rows(signals, float(whole.time[1] - whole.time[0]), filtering)
    cut = trim_samples(whole, filtering)
    view = signals[:, cut : count - cut]  # each row stays contiguous
    return trimmed(whole, cut), FilteredRegressor(view, mix, used // base, used % base, dof, base)


@dataclass(frozen=True)
class ReplayWindow:
    start: float
    rms: tuple[float, ...]  # of q_sim - q_meas, per joint [rad]
    final: tuple[float, ...]  # |q_sim - q_meas| at the window's end, per joint [rad]


@dataclass
class Identification:
    """The result of :func:`identify`; :meth:`as_dict` is ``identification.json``.

    Attributes
    ----------
    model : str
        The identified model.
    base_names : tuple of str
        The base parameters, the combinations the data can tell apart.
    estimate, standard_error : ndarray
        Their estimates and standard errors (sandwich, batch means), in ``base_names``' order.
    correlation : ndarray
        The estimates' correlation matrix.
    lower_bounds : ndarray
        The physical-consistency bounds of the fit; ``active`` says which the estimate is on.
    active : tuple of bool
        Whether each estimate is on its bound.
    condition_number, condition_number_scaled : float
        The weighted regressor's condition number, before and after column scaling.
    joint_weights : ndarray
        The inverse residual RMS each joint's rows were weighted by.
    fixed, fixed_sources : dict
        The fixed parameters' values and where each came from.
    parameters : dict
        A full physical parameter set (the one written to ``parameters.yaml``).
    reconstruction : dict
        Which physical values were chosen within an identifiable combination.
    filtering : dict
        The filter and differentiation settings used.
    files, validation : list of dict
        Per fitted file (residual RMS per joint) and per validation file (torque RMS, replay).
    samples : int
        The number of samples fitted.
    margin_verdict : dict or None
        The estimates' 95 % intervals against a design's stability margins (:func:`margin_verdict`);
        None for a model without a motor at every joint.
    fit_runs, validation_runs : list
        The prepared runs behind the figures (not in :meth:`as_dict`).
    """

    model: str
    base_names: tuple[str, ...]
    estimate: Array
    standard_error: Array
    correlation: Array
    lower_bounds: Array
    active: tuple[bool, ...]
    condition_number: float
    condition_number_scaled: float
    joint_weights: Array
    fixed: dict[str, float]
    fixed_sources: dict[str, str]
    parameters: dict[str, float]
    reconstruction: dict[str, Any]
    filtering: dict[str, Any]
    files: list[dict[str, Any]]
    validation: list[dict[str, Any]] = field(default_factory=list)
    samples: int = 0
    # margin_verdict(): None for a model without a motor at every joint
    margin_verdict: dict[str, Any] | None = None
    fit_runs: list[tuple[PreparedRun, Array]] = field(default_factory=list, repr=False)
    validation_runs: list[tuple[PreparedRun, Array, Array, list[tuple[Array, Array]]]] = field(
        default_factory=list, repr=False
    )

    def __repr__(self) -> str:
        """The model, samples, runs, condition number and the estimates, as many as fit in 200
        characters (everything is in :meth:`as_dict`)."""
        parts = [
            repr(self.model),
            f"samples={self.samples}",
            f"files={len(self.files)}",
            f"condition_number={self.condition_number:.4g}",
            *(f"{name}={float(value):.4g}" for name, value in zip(self.base_names, self.estimate)),
        ]
        return compact_repr(type(self).__name__, parts)

    def as_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "samples": self.samples,
            "base_parameters": [
                {
                    "name": name,
                    "estimate": float(value),
                    "standard_error": float(se),
                    "lower_bound": None if not math.isfinite(lb) else float(lb),
                    "at_bound": bool(active),
                }
                for name, value, se, lb, active in zip(
                    self.base_names, self.estimate, self.standard_error, self.lower_bounds, self.active
                )
            ],
            "correlation": self.correlation.round(6).tolist(),
            "condition_number": self.condition_number,
            "condition_number_column_scaled": self.condition_number_scaled,
            "joint_weights": self.joint_weights.tolist(),
            "fixed": {
                name: {"value": v, "source": self.fixed_sources[name]} for name, v in self.fixed.items()
            },
            "filtering": self.filtering,
            "files": self.files,
            "validation": self.validation,
            "parameters": self.parameters,
            "reconstruction": self.reconstruction,
            "margin_verdict": self.margin_verdict,
        }

    @property
    def covariance(self) -> Array:
        """The base parameters' covariance, from the standard errors and the correlation."""
        return np.asarray(self.correlation * np.outer(self.standard_error, self.standard_error))


def _as_runs(files: Any, dof: int, what: str) -> list[MeasuredRun]:
    if isinstance(files, (str, os.PathLike, MeasuredRun)):
        files = [files]
    if not isinstance(files, Sequence) or isinstance(files, str):
        raise ValueError(f"{what} must be a sequence of CSV paths or MeasuredRun objects, got {shown(files)}")
    runs = []
    for item in files:
        if isinstance(item, MeasuredRun):
            if item.dof != dof:
                raise ValueError(f"{what}: {item.name} has {item.dof} joints, the model {dof}")
            runs.append(item)
        elif isinstance(item, (str, os.PathLike)):
            runs.append(read_run(item, dof))
        else:
            raise ValueError(f"{what} must hold CSV paths or MeasuredRun objects, got {shown(item)}")
    return runs


def _lower_bounds(st: Structure, coefficients: Array, bounded: bool) -> Array:
    """0 for a base parameter that is a nonnegative combination of products of nonnegative
    parameters (every parameter of these models is > 0 or >= 0 by its rule), else -inf."""
    lower = np.full(len(st.base), -np.inf)
    if not bounded:
        return lower
    rules = st.rules
    for j in range(len(st.base)):
        row = coefficients[j]
        used = np.nonzero(row)[0]
        nonnegative = all(
            rules[name] in ("positive", "nonnegative") for k in used for name, _ in st.monomials[k]
        )
        if nonnegative and (row[used] > 0).all():
            lower[j] = 0.0
    return lower


def _block_length(filtering: Filtering, step: float) -> int:
    """Samples per block of the batch-means covariance: several times the filter's memory."""
    memory = 5.0 * filtering.window
    if filtering.cutoff is not None:
        memory = max(memory, 2.5 / filtering.cutoff)
    return max(1, int(round(memory / step)))


def _solve(gram: Array, rhs: Array, lower: Array) -> tuple[Array, Array, Array]:
    """Bounded least squares of the stacked rows from their normal equations: the Cholesky factor
    R stands for the stacked matrix (||A x - b||^2 = ||R x - z||^2 + constant)."""
    from scipy.optimize import lsq_linear

    try:
        R = np.asarray(np.linalg.cholesky(gram).T, dtype=np.float64)
    except np.linalg.LinAlgError:
        raise ValueError(
            "files: the regressor of these runs is rank deficient: they do not excite every base parameter"
        ) from None
    z = np.asarray(np.linalg.solve(R.T, rhs), dtype=np.float64)
    result = lsq_linear(R, z, bounds=(lower, np.full(lower.shape[0], np.inf)), method="bvls", tol=1e-12)
    return np.asarray(result.x, dtype=np.float64), R, z


def identify(
    files: Any,
    model: str = "double_pendulum",
    fixed: Mapping[str, Any] | None = None,
    *,
    validate: Any = (),
    filtering: Filtering | None = None,
    bounds: bool = True,
    backend: str = "c",
    validation_filtering: Filtering | None = None,
    design_K: Any = None,
    design_weights: Sequence[Any] | None = None,
) -> Identification:
    """Identify the base parameters of ``model`` from measured runs.

    Parameters
    ----------
    files
        CSV paths (the rig's layout or the generic one, see :mod:`pendulum.studies.measured_data`) or
        :class:`pendulum.studies.measured_data.MeasuredRun` objects; every sample of every run is fitted.
    model
        A generated model with a regressor (``double_pendulum``, ``acrobot``, ``arm2``, ...).
    fixed
        Values of the fixed parameters (lengths, gear ratio, g; the model's ``REGRESSOR["fixed"]``)
        and of parameters outside the dynamics; those not given take the model's defaults (the
        result says which).
    validate
        Runs not used for fitting: their torques are predicted and their measured torques
        replayed open loop (0.5 s windows).
    filtering
        Low-pass, differentiation and trimming (default: 4th-order Butterworth at 8 Hz, zero phase;
        Savitzky–Golay window 0.05 s; 0.2 s trimmed at each end).
    validation_filtering
        How the validation runs are filtered (default: as the fitted ones): the comparison of
        models is made at one filter whatever the fit used.
    bounds
        Bound the base parameters that are physically nonnegative below by 0 (default).
    backend
        "c" (default) or "casadi": which generated regressor evaluates.
    design_K, design_weights
        The computed-torque LQ design :func:`margin_verdict` judges the estimates against: its gains
        (n, 2), or its weights (Q1, Q2, R) for eq. (16) (default: section IV's first set, 20, 20, 1).
        Ignored, and no verdict, for a model without a motor at every joint.

    Returns
    -------
    Identification
        Estimates, standard errors, correlations, condition number, residuals per file and
        joint, a full physical parameter set, and the validation.

    Raises
    ------
    UnknownName
        A KeyError listing the models, for a model that does not exist.
    ValueError
        A model without a regressor, an unknown or non-fixable fixed parameter, bad files
        (missing columns, time not increasing, NaN rows, too few samples, runs of different rigs),
        runs that do not excite every base parameter.
    """
    st = structure(model)
    filtering = filtering if filtering is not None else Filtering()
    if not isinstance(filtering, Filtering):
        raise ValueError(f"filtering must be a Filtering, got {shown(filtering)}")
    values, sources = _fixed_values(st, fixed)
    runs = _as_runs(files, st.dof, "files")
    if not runs:
        raise ValueError("files must name at least one run")
    checks = _as_runs(validate, st.dof, "validate")
    check_same_rig(runs + checks)
    engine = get_backend(backend, model)
    p_fixed = np.array([values[name] for name in st.fixed])
    coefficients = evaluate(engine, "base_coefficients", p_fixed)[0]
    pairs = [_filtered_regressor(engine, run, p_fixed, filtering) for run in runs]
    prepared = [prep for prep, _ in pairs]
    regressors = [Y for _, Y in pairs]
    nb = len(st.base)
    # per joint, the normal equations of every run together: any weighting of the joints is then
    # a sum of small matrices, and no weighted copy of the (samples, joints, base) regressor is made
    grams = np.zeros((st.dof, nb, nb))
    rhss = np.zeros((st.dof, nb))
    for Y, run in zip(regressors, prepared):
        gram_run, rhs_run = Y.normal_equations(run.tau)
        grams += gram_run
        rhss += rhs_run
    taus = sum((run.tau**2).sum(axis=0) for run in prepared)
    samples = sum(run.time.shape[0] for run in prepared)
    scale = np.sqrt(np.einsum("jkk->k", grams) / (samples * st.dof))
    scale[scale == 0] = 1.0
    lower = _lower_bounds(st, coefficients, bounds)
    outer = np.outer(scale, scale)

    def normal(weights: Array) -> tuple[Array, Array]:
        w2 = weights**2
        return np.einsum("j,jkl->kl", w2, grams) / outer, np.einsum("j,jk->k", w2, rhss) / scale

    first, *_ = _solve(*normal(np.ones(st.dof)), lower * scale)
    beta = first / scale
    # residual sum of squares per joint from the normal equations: tau'tau - 2 beta'h + beta'G beta
    residual_sq = np.maximum(taus - 2 * rhss @ beta + np.einsum("k,jkl,l->j", beta, grams, beta), 0.0)
    joint_rms = np.sqrt(residual_sq / samples)
    weights = 1.0 / np.maximum(joint_rms, 1e-12 * max(1.0, float(joint_rms.max())))
    weights /= weights.max()
    gram, rhs = normal(weights)
    scaled, factor, target = _solve(gram, rhs, lower * scale)
    estimate = scaled / scale
    parameters, reconstruction = physical_parameters(st, estimate, values, coefficients)
    if bounds and _inertia_triples(st):
        # the box solution may have no physical parameters behind it (I2 >= m2 r2^2 with
        # I1 >= 0 bounds I1 + l1^2 m2 from below): fit the physical parameters themselves
        parameters, estimate = _consistent_fit(st, factor, target, scale, coefficients, parameters)
        scaled = estimate * scale
        reconstruction = _described(st, estimate, parameters, coefficients, reconstruction)

    # the sandwich covariance with batch means of the per-sample scores (module docstring), in
    # the scaled weighted problem: score_t = sum_j w_j^2 e_tj Y_tj / scale
    length = _block_length(filtering, runs[0].step)
    meat = np.zeros((nb, nb))
    count = 0
    predictions = []
    for Y, run in zip(regressors, prepared):
        predicted = Y.predict(estimate)
        predictions.append(predicted)
        sums = Y.block_scores((run.tau - predicted) * weights**2, length) / scale
        meat += sums.T @ sums
        count += sums.shape[0]
    bread = np.linalg.inv(gram)
    correction = count / max(count - nb, 1)
    cov = correction * bread @ meat @ bread / outer
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr = np.nan_to_num(corr)
    # of the weighted stacked regressor, as it is and with its columns scaled to unit RMS
    factor = np.asarray(np.linalg.cholesky(gram).T, dtype=np.float64)
    scaled_sv = np.linalg.svd(factor, compute_uv=False)
    raw_sv = np.linalg.svd(factor * scale[None, :], compute_uv=False)

    file_rows = []
    fit_runs = []
    for predicted, run in zip(predictions, prepared):
        fit_runs.append((run, predicted))
        file_rows.append(
            {
                "file": run.name,
                "samples": int(run.time.shape[0]),
                "residual_rms": np.sqrt(((run.tau - predicted) ** 2).mean(axis=0)).tolist(),
            }
        )
    result = Identification(
        model=model,
        base_names=st.base,
        estimate=estimate,
        standard_error=se,
        correlation=corr,
        lower_bounds=lower,
        active=tuple(
            bool(math.isfinite(lb) and abs(e - lb) <= 1e-12 * max(1.0, abs(e)))
            for e, lb in zip(estimate, lower)
        ),
        condition_number=float(raw_sv[0] / raw_sv[-1]),
        condition_number_scaled=float(scaled_sv[0] / scaled_sv[-1]),
        joint_weights=weights,
        fixed=values,
        fixed_sources=sources,
        parameters=parameters,
        reconstruction=reconstruction,
        filtering=filtering.as_dict(runs[0].step) | {"covariance_block_samples": length},
        files=file_rows,
        samples=samples,
        fit_runs=fit_runs,
    )
    checking = validation_filtering if validation_filtering is not None else filtering
    if not isinstance(checking, Filtering):
        raise ValueError(f"validation_filtering must be a Filtering or None, got {shown(checking)}")
    for check in checks:
        result.validation.append(_validate(result, st, engine, check, p_fixed, checking))
    if _has_computed_torque(model):
        result.margin_verdict = margin_verdict(result, K=design_K, weights=design_weights)
    elif design_K is not None or design_weights is not None:
        raise ValueError(f"design_K, design_weights: {model} has no motor at every joint, no LQ design")
    return result


def _has_computed_torque(model: str) -> bool:
    meta = metadata(model)
    return not getattr(meta, "UNACTUATED_JOINTS", ()) and "closed_loop_jacobian" in meta.SIGNATURES


def physical_covariance(result: Identification) -> tuple[tuple[str, ...], Array]:
    """The covariance of the identified physical parameters (the model's free ones) of
    ``result.parameters``: the base parameters' covariance carried through the file's choice.

    The choice moves the split of a combination as little as it can in log scale; linearised at
    the estimate, a change d pi of the base parameters becomes d theta = D (J D)^+ d pi, with J =
    d pi / d theta and D = diag(theta) (a parameter at 0 scaled by its default instead, so that a
    parameter identified alone, such as a friction at its bound, keeps its base parameter's
    sigma). The inertia rule I >= m r^2, where active, is not part of the linearisation.

    Returns
    -------
    names : tuple of str
        The free parameters, in the model's order.
    covariance : numpy.ndarray
        (F, F).
    """
    st = structure(result.model)
    engine = get_backend("c", result.model)
    coefficients = evaluate(engine, "base_coefficients", np.array([result.fixed[n] for n in st.fixed]))[0]
    names, table = _exponents(st)
    free = tuple(n for n, *_ in st.parameters if n in st.free)
    values = np.array([result.parameters[n] for n in names])
    # d mu_k / d theta_i = e_ki theta_i^(e_ki - 1) prod_{l != i} theta_l^e_kl, exact at theta_i = 0
    dmu = np.zeros((len(st.monomials), len(names)))
    for i in range(len(names)):
        others = np.prod(np.delete(values, i)[None, :] ** np.delete(table, i, axis=1), axis=1)
        e = table[:, i]
        dmu[:, i] = np.where(e > 0, e * values[i] ** np.maximum(e - 1, 0) * others, 0.0)
    J = coefficients @ dmu
    defaults = st.defaults
    D = np.array([v if v > 0 else max(defaults[n], 1.0e-12) for n, v in zip(names, values)])
    P = D[:, None] * np.linalg.pinv(J * D[None, :])
    cov = P @ result.covariance @ P.T
    order = [names.index(n) for n in free]
    return free, np.asarray(cov[np.ix_(order, order)])


def _design_gains(model: str, K: Any, weights: Sequence[Any] | None) -> tuple[Array, dict[str, Any]]:
    """The design's gains (n, 2) and how they were chosen."""
    from pendulum.core._checks import gains_rows
    from pendulum.core.mechanism import Mechanism
    from pendulum.studies._parameters import SECTION_IV_WEIGHTS

    mech = Mechanism(model)
    if K is not None and weights is not None:
        raise ValueError("design: give the gains K or the weights (Q1, Q2, R), not both")
    if K is not None:
        return gains_rows(K, mech.dof, "design_K"), {"source": "given K"}
    chosen = SECTION_IV_WEIGHTS[0] if weights is None else weights
    if isinstance(chosen, (str, bytes)) or not isinstance(chosen, Sequence) or len(chosen) != 3:
        raise ValueError(f"design_weights must be the three weights (Q1, Q2, R), got {shown(chosen)}")
    gains = mech.lq_gains(*chosen)
    shown_weights = {k: np.asarray(v, dtype=float).tolist() for k, v in zip(("Q1", "Q2", "R"), chosen)}
    source = "section IV weights (default)" if weights is None else "given weights"
    return gains, {"source": f"eq. (16) of the {source}", "weights": shown_weights}


def _loop_stable(backend: Any, K: Array, plant: Array, controller: Array) -> bool:
    """The computed-torque loop linearised at rest, controller's model ``controller`` on
    ``plant``: asymptotically stable, by the margins' own rule (STABILITY_RTOL)."""
    from pendulum.studies.margins import STABILITY_RTOL

    n = K.shape[0]
    zeros = (np.zeros(2 * n), np.zeros(2 * n), np.zeros(n))
    (A,) = evaluate(backend, "closed_loop_jacobian", *zeros, K.ravel(), plant, controller)
    if not np.all(np.isfinite(A)):
        return False
    eigenvalues = np.linalg.eigvals(A.reshape(2 * n, 2 * n))
    return bool(eigenvalues.real.max() <= STABILITY_RTOL * np.abs(eigenvalues).max())


def _log_use(ratio: float, end: float | None) -> float:
    """How much of the margin's side toward ``end`` a ratio uses, in log scale: 1 at the end."""
    if ratio == 1.0:
        return 0.0
    if end is None or end == 0.0:
        return 0.0  # that side has no end (beyond a ratio of 0 there is nothing)
    if math.isinf(ratio):
        return math.inf
    return math.log(ratio) / math.log(end)


def margin_verdict(
    result: Identification,
    *,
    K: Any = None,
    weights: Sequence[Any] | None = None,
) -> dict[str, Any]:
    """Whether the identified model is accurate enough for a computed-torque LQ design.

    For each identified physical parameter p: the 95 % confidence interval p^ +- 1.96 sigma
    (:func:`physical_covariance`) as the ratios controller/plant p^/p the loop must tolerate (the
    controller's model is the estimate, every other parameter exact). At each end of the interval
    the design's margin of p with the plant there (the search of
    :func:`pendulum.studies.margins.stability_margins`) must contain that end's ratio; the margin
    use is the log ratio over the margin's end on its side (1: at the end), the larger of the two
    ends: "inside" below 1. An interval reaching 0: a parameter that may be 0 (a friction) is
    checked with the plant at 0 directly (the loop's eigenvalues); one that must be > 0 (a mass)
    is outside. A ratio outside the margins' search range (1e-3 .. 1e3) is checked directly too.

    Parameters
    ----------
    result : Identification
        From :func:`identify`, of a model with a motor at every joint.
    K : array_like, optional
        The design's gains (n, 2), a row [K1_i, K2_i] per joint.
    weights : (Q1, Q2, R), optional
        The design's LQ weights for eq. (16) instead (scalars or per joint). Default (neither
        given): section IV's first set (20, 20, 1).

    Returns
    -------
    dict
        ``verdict`` ("inside" when every parameter is), ``worst`` (parameter and margin use),
        ``K``, ``design``, ``confidence`` and per parameter its estimate, sigma, interval, ratio
        range (None: unbounded), at each end of the interval the plant, ratio and margin end, the
        margin use (None: infinite) and verdict (JSON-ready).

    Raises
    ------
    ValueError
        Both K and weights, gains or weights that break their rules, a model without a motor at
        every joint.
    """
    from pendulum.core.mechanism import Mechanism

    # the margins' own search (stability_margins(method="numeric")), of the identified parameters only
    from pendulum.studies.margins import RATIO_RANGE, _RestLoop

    model = result.model
    if not _has_computed_torque(model):
        raise ValueError(f"result: {model} has no motor at every joint, so no computed-torque design")
    gains, design = _design_gains(model, K, weights)
    st = structure(model)
    mech = Mechanism(model)
    names, cov = physical_covariance(result)
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    order = list(mech.parameter_names)
    estimate_vector = np.array([result.parameters[n] for n in order])
    backend = get_backend("c", model)
    z = CONFIDENCE_Z
    rows: dict[str, dict[str, Any]] = {}
    for name, s in zip(names, sigma):
        est = float(result.parameters[name])
        j = order.index(name)
        low, high = est - z * float(s), est + z * float(s)
        row: dict[str, Any] = {
            "estimate": est,
            "sigma": float(s),
            "interval": [low, high],
            "ratio_range": [est / high if high > 0 else 0.0, est / low if low > 0 else None],
        }
        uses: list[float] = []
        ends: list[dict[str, Any]] = []
        notes: list[str] = []
        for edge in (low, high):
            plant = estimate_vector.copy()
            if edge <= 0:
                if st.rules[name] == "positive":
                    notes.append(f"the interval reaches {name} <= 0: the data do not bound it away from 0")
                    uses.append(math.inf)
                    continue
                plant[j] = 0.0  # a plant without it: no ratio, the loop checked directly
                stable = _loop_stable(backend, gains, plant, estimate_vector)
                notes.append(f"{name} = 0 in the plant: the loop is {'stable' if stable else 'unstable'}")
                uses.append(0.0 if stable else math.inf)
                continue
            ratio = est / edge
            plant[j] = edge
            lo, hi = RATIO_RANGE
            if not lo <= ratio <= hi:  # 0 (estimated 0, at its bound) or beyond the search: directly
                stable = _loop_stable(backend, gains, plant, estimate_vector)
                notes.append(
                    f"{name} = {est:.4g} in the controller, {edge:.4g} in the plant: the loop is checked "
                    f"directly, {'stable' if stable else 'unstable'}"
                )
                uses.append(0.0 if stable else math.inf)
                continue
            # the design's margin end on this ratio's side, the plant at the interval's end
            end, limited = _RestLoop(mech, gains, plant)._end(j, hi if ratio >= 1 else lo)
            ends.append({"plant": edge, "ratio": ratio, "margin_end": end, "search_limit": limited})
            inside = (ratio < end) if ratio >= 1 else (ratio > end)
            use = _log_use(ratio, end)
            uses.append(use if inside or limited else max(use, 1.0))
        use = max(uses)
        row["interval_ends"] = ends
        row["margin_use"] = None if math.isinf(use) else use
        row["verdict"] = "inside" if use < 1.0 else "outside"
        if notes:
            row["notes"] = notes
        rows[name] = row
    uses_of = {n: (math.inf if r["margin_use"] is None else r["margin_use"]) for n, r in rows.items()}
    worst = max(uses_of, key=lambda n: uses_of[n]) if uses_of else None
    outside = [n for n, r in rows.items() if r["verdict"] == "outside"]
    return {
        "verdict": "outside" if outside else "inside",
        "outside": outside,
        "worst": None if worst is None else {"parameter": worst, "margin_use": rows[worst]["margin_use"]},
        "K": gains.tolist(),
        "design": design,
        "confidence": {"level": CONFIDENCE_LEVEL, "z": z},
        "margins": "at each end of the interval, the design's margin end on that ratio's side with the plant "
        "there, the controller at the estimate (the search of stability_margins, method 'numeric')",
        "parameters": rows,
    }


def _validate(
    result: Identification, st: Structure, engine: Any, run: MeasuredRun, p_fixed: Array, filtering: Filtering
) -> dict[str, Any]:
    """Torque RMS and the open-loop replay of one run not used for fitting."""
    prep, Y = _filtered_regressor(engine, run, p_fixed, filtering)
    predicted = Y.predict(result.estimate)
    rms = np.sqrt(((prep.tau - predicted) ** 2).mean(axis=0))
    windows, traces = replay(st.model, result.parameters, prep)
    result.validation_runs.append((prep, predicted, prep.tau - predicted, traces))
    table = np.array([w.rms for w in windows])
    return {
        "file": run.name,
        "samples": int(prep.time.shape[0]),
        "torque_rms": rms.tolist(),
        "replay": {
            "window_s": REPLAY_WINDOW,
            "windows": len(windows),
            "q_rms_median": np.median(table, axis=0).tolist(),
            "q_rms_max": table.max(axis=0).tolist(),
            "table": [
                {"start": w.start, "q_rms": list(w.rms), "q_final_error": list(w.final)} for w in windows
            ],
        },
    }


def replay(
    model: str, params: Mapping[str, float], run: PreparedRun, window: float = REPLAY_WINDOW
) -> tuple[list[ReplayWindow], list[tuple[Array, Array]]]:
    """The measured torque of ``run`` replayed open loop through ``model`` from the measured state
    at the start of each ``window``-second window (RK4 at the run's step, the torque linear between
    samples); returns the error of each window and its (time, simulated q) trace."""
    from pendulum.core.mechanism import mechanism

    mech = mechanism(model)
    step = float(np.median(np.diff(run.time)))
    length = int(round(window / step))
    starts = np.arange(0, run.time.shape[0] - length, length)
    if starts.size == 0:
        return [], []
    n = run.q.shape[1]
    x = run.state[starts].copy()
    sims = np.empty((starts.size, length + 1, n))
    sims[:, 0] = x[:, :n]

    def f(state: Array, tau: Array) -> Array:
        qdd = mech.forward_dynamics(state[:, :n], state[:, n:], tau, params)
        return np.concatenate([state[:, n:], qdd], axis=1)

    for k in range(length):
        t0, t1 = run.tau[starts + k], run.tau[starts + k + 1]
        mid = 0.5 * (t0 + t1)
        k1 = f(x, t0)
        k2 = f(x + 0.5 * step * k1, mid)
        k3 = f(x + 0.5 * step * k2, mid)
        k4 = f(x + step * k3, t1)
        x = x + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        sims[:, k + 1] = x[:, :n]
    windows, traces = [], []
    for i, s in enumerate(starts):
        measured = run.q[s : s + length + 1]
        error = sims[i] - measured
        windows.append(
            ReplayWindow(
                float(run.time[s]),
                tuple(float(v) for v in np.sqrt((error**2).mean(axis=0))),
                tuple(float(v) for v in np.abs(error[-1])),
            )
        )
        traces.append((run.time[s : s + length + 1], sims[i]))
    return windows, traces


def _inertia_triples(st: Structure) -> list[tuple[str, str, str]]:
    """(inertia about the joint, mass, centre-of-mass distance) of each body, by their units and
    a shared index (I2, m2, r2), all free: the rule I >= m r^2."""
    units = st.units
    triples = []
    for name in st.free:
        match = re.fullmatch(r"I(\d+)", name)
        if match and units[name] == "kg*m^2":
            k = match.group(1)
            if f"m{k}" in st.free and f"r{k}" in st.free:
                triples.append((name, f"m{k}", f"r{k}"))
    return triples


def physical_parameters(
    st: Structure, estimate: Array, fixed: Mapping[str, float], coefficients: Array
) -> tuple[dict[str, float], dict[str, Any]]:
    """A full parameter set whose base parameters equal ``estimate`` (module docstring), and a
    description of the choice."""
    from scipy.optimize import least_squares

    defaults = st.defaults
    values = dict(defaults) | dict(fixed)
    direct: dict[str, int] = {}  # a free parameter that is a base parameter of its own
    for j in range(len(st.base)):
        used = np.nonzero(coefficients[j])[0]
        if len(used) == 1 and len(st.monomials[used[0]]) == 1 and st.monomials[used[0]][0][1] == 1:
            name = st.monomials[used[0]][0][0]
            if sum(1 for m in st.monomials if any(n == name for n, _ in m)) == 1:
                direct[name] = j
    for name, j in direct.items():
        values[name] = max(float(estimate[j] / coefficients[j][np.nonzero(coefficients[j])[0][0]]), 0.0)
    shared = [name for name in st.free if name not in direct]
    rows = [j for j in range(len(st.base)) if j not in direct.values()]
    triples = _inertia_triples(st)
    scale = np.maximum(np.abs(estimate[rows]), 1e-9) if rows else np.ones(0)

    def assemble(u: Array) -> dict[str, float]:
        return values | dict(zip(shared, np.exp(u)))

    def residuals(u: Array) -> Array:
        v = assemble(u)
        mismatch = (coefficients[rows] @ _monomials(st, v) - estimate[rows]) / scale
        violation = [max(0.0, v[m] * v[r] ** 2 - v[i]) / max(defaults[i], 1e-12) for i, m, r in triples]
        prior = 1e-3 * (u - np.log([max(defaults[n], 1e-12) for n in shared]))
        return np.concatenate([1e3 * mismatch, 1e3 * np.array(violation), prior])

    reconstruction: dict[str, Any] = {"direct": sorted(direct), "combined": shared}
    if shared:
        u0 = np.log([max(defaults[n], 1e-12) for n in shared])
        fit = least_squares(residuals, u0, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=300)
        values = assemble(fit.x)
    base_of_choice = coefficients @ _monomials(st, values)
    gap = np.abs(base_of_choice - estimate) / np.maximum(np.abs(estimate), 1e-12)
    worst = float(gap.max()) if gap.size else 0.0
    reconstruction["max_relative_base_error"] = worst
    reconstruction["exact"] = bool(
        worst <= RECONSTRUCTION_TOLERANCE or np.allclose(base_of_choice, estimate, atol=1e-9)
    )
    reconstruction["inertia_rule"] = [f"{i} >= {m} {r}^2" for i, m, r in triples]
    for name, rule in st.rules.items():
        if rule == "positive" and values[name] <= 0:
            values[name] = 1e-9  # a base parameter at its bound of 0: the least positive choice
    return {name: float(values[name]) for name, *_ in st.parameters}, reconstruction


def _consistent_fit(
    st: Structure,
    factor: Array,
    target: Array,
    scale: Array,
    coefficients: Array,
    start: Mapping[str, float],
) -> tuple[dict[str, float], Array]:
    """The least squares over the free physical parameters themselves, each within its rule
    (> 0, >= 0) and every inertia about its joint at least m r^2: ``||R diag(scale) C mu(theta) - z||``,
    the reduced form of the stacked problem, from ``start``. A tiny pull towards ``start`` fixes
    the directions the data cannot see (the split of a combination)."""
    from scipy.optimize import minimize

    names = list(st.free)
    x0 = np.array([start[n] for n in names])
    unit = np.where(x0 > 0, x0, np.maximum(np.abs(x0).max(), 1.0) * 1e-3)
    position = {n: i for i, n in enumerate(names)}
    base_rows = coefficients * scale[:, None]

    def pi_scaled(v: Array) -> Array:
        values = dict(start) | dict(zip(names, v * unit))
        return np.asarray(base_rows @ _monomials(st, values))

    def objective(v: Array) -> float:
        r = factor @ pi_scaled(v) - target
        return float(r @ r)

    scale0 = max(objective(x0 / unit), 1e-12)
    prior = 1e-9 * scale0

    def total(v: Array) -> float:
        return objective(v) / scale0 + prior / scale0 * float(((v - x0 / unit) ** 2).sum())

    constraints = [
        {
            "type": "ineq",
            "fun": lambda v, i=position[i], m=position[m], r=position[r]: (
                (v[i] * unit[i] - v[m] * unit[m] * (v[r] * unit[r]) ** 2) / unit[i]
            ),
        }
        for i, m, r in _inertia_triples(st)
    ]
    bounds = [(1e-9 / unit[k] if st.rules[n] == "positive" else 0.0, None) for k, n in enumerate(names)]
    best = minimize(
        total,
        x0 / unit,
        method="SLSQP",
        bounds=bounds,
        constraints=constraints,
        options={"maxiter": 500, "ftol": 1e-15},
    )
    v = best.x if objective(best.x) <= objective(x0 / unit) * (1 + 1e-9) else x0 / unit
    # what SLSQP leaves at a bound of 0 is 0 to rounding (1e-26): written as 0
    chosen = dict(start) | {
        n: float(val) if val > 1e-12 * abs(u) else 0.0 for n, val, u in zip(names, v * unit, unit)
    }
    return {name: chosen[name] for name, *_ in st.parameters}, pi_scaled(v) / scale


def _described(
    st: Structure,
    estimate: Array,
    parameters: Mapping[str, float],
    coefficients: Array,
    before: dict[str, Any],
) -> dict[str, Any]:
    """The reconstruction's description after the physically consistent fit."""
    active = [
        f"{i} = {m} {r}^2"
        for i, m, r in _inertia_triples(st)
        if parameters[i] - parameters[m] * parameters[r] ** 2 <= 1e-6 * parameters[i]
    ]
    active += [n for n in st.free if parameters[n] <= 1e-9]
    gap = np.abs(coefficients @ _monomials(st, parameters) - estimate)
    return before | {
        "fit": "physical parameters (the base parameters follow from them)",
        "active_constraints": active,
        "max_relative_base_error": float((gap / np.maximum(np.abs(estimate), 1e-12)).max()),
        "exact": True,
    }


def _note(result: Identification, names: Sequence[str]) -> str:
    rec = result.reconstruction
    combined = ", ".join(rec["combined"]) or "none"
    fixed = ", ".join(f"{k}={v:g} ({result.fixed_sources[k]})" for k, v in result.fixed.items())
    text = (
        f"identified by pendulum identify from {', '.join(names)}; base parameters "
        f"{', '.join(result.base_names)}; fixed {fixed}. Identified only in combination: {combined} "
        "(one consistent choice: nearest the model's defaults with I >= m r^2)"
    )
    if not rec["exact"]:
        text += f"; the choice misses the base parameters by {rec['max_relative_base_error']:.2g} (relative)"
    return text


def write_identification(
    result: Identification,
    out: str | os.PathLike[str],
    *,
    files: Mapping[str, Callable[[Path], object]] | None = None,
) -> list[Path]:
    """Write ``identification.json``, ``parameters.yaml`` and ``files`` into ``out``, as one set.

    Parameters
    ----------
    result : Identification
        From :func:`identify`.
    out : str or os.PathLike
        The folder, created if missing; the set replaces its previous one as a whole.
    files : mapping of str to callable, optional
        More files of the set (names among ``OUTPUT_FILES``), each written by its callable given
        the path to write: the figures, which the presentation layer draws
        (:func:`pendulum.paper.figures.identification_files`). Default: none.

    Returns
    -------
    list of Path
        The files of the set now in ``out``.

    Raises
    ------
    ValueError
        A name of ``files`` outside ``OUTPUT_FILES``, or an ``out`` that is not a folder.
    """
    from pendulum.core._outputs import check_folder, replaced_set, write_text
    from pendulum.core.parameter_files import save_parameters

    extra = dict(files or {})
    unknown = sorted(set(extra) - set(OUTPUT_FILES[2:]))
    if unknown:
        raise ValueError(f"files: {unknown} are not figures of the set; they are {list(OUTPUT_FILES[2:])}")
    folder = check_folder("out", Path(out))
    with replaced_set(folder, OUTPUT_FILES) as staging:
        write_text(staging / "identification.json", json.dumps(result.as_dict(), indent=2) + "\n")
        save_parameters(
            staging / "parameters.yaml",
            result.parameters,
            result.model,
            note=_note(result, [f["file"] for f in result.files]),
        )
        for name, write in extra.items():
            write(staging / name)
    return [folder / name for name in OUTPUT_FILES if (folder / name).exists()]
