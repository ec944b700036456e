"""Linearisations and LQ designs in python-control's conventions (issue 9, item 4).

- :func:`linearisation` / :func:`to_statespace`: the generated Jacobians at a rest configuration
  (eq. (9)-(10)), as (A, B) or as a ``control.StateSpace`` with C = I, D = 0;
- :func:`lqr`: (K, P, E) as ``control.lqr`` returns them for the Brunovsky system of the model
  (eq. (13), n decoupled double integrators) with Q = diag(Q1, Q2), R = diag(R): u = -K x minimises
  the integral of x'Qx + u'Ru (the paper's eq. (15) has a factor 1/2, which leaves K unchanged and
  halves P).

python-control (``pip install lq-pendulum[control]``) is needed by :func:`to_statespace` only.

P is printed from derive (the generated ``riccati_solution``, checked there against the Riccati
solution derive solved for); ``tests/test_control_export.py`` holds it against the closed form.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._checks import finite_array
from pendulum.casadi_functions import casadi_model
from pendulum.mechanism import mechanism

if TYPE_CHECKING:
    import control  # type: ignore[import-untyped]  # python-control ships no stubs

Array = NDArray[np.float64]
#: |xdot(x, 0, p)| above this [rad/s^2] means a given state is not a rest configuration.
EQUILIBRIUM_TOLERANCE = 1e-9


def brunovsky(model: str = "pendulum") -> tuple[Array, Array]:
    """(A, B) of the computed-torque linear system x' = A x + B v, eq. (13), for x = [q, qd]:
    A = [[0, I], [0, 0]], B = [[0], [I]] with n x n blocks."""
    n = mechanism(model).dof
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    B = np.vstack([np.zeros((n, n)), np.eye(n)])
    return A, B


def _equilibrium_state(model: str, equilibrium: Any, p: Array) -> Array:
    """The rest state [q, 0] from a per-joint index k (q_i = k_i pi, eq. (8)), one k for every
    joint, or a state of 2n values that must be at rest."""
    n = mechanism(model).dof
    functions = casadi_model(model)
    values = np.atleast_1d(np.asarray(equilibrium, dtype=object)) if _is_sequence(equilibrium) else None
    if isinstance(equilibrium, numbers.Integral) and not isinstance(equilibrium, bool):
        values = np.full(n, int(equilibrium), dtype=object)
    if values is None or values.ndim != 1 or values.size not in (n, 2 * n):
        raise ValueError(
            f"equilibrium must be an integer k, {n} integers k_i (q_i = k_i pi) or a state of {2 * n} "
            f"values, got {equilibrium!r}"
        )
    if values.size == n:
        if not all(isinstance(k, numbers.Integral) and not isinstance(k, bool) for k in values):
            raise ValueError(
                f"equilibrium: an index must be {n} integers k_i (q_i = k_i pi), got {equilibrium!r}"
            )
        return np.array(functions["equilibrium"](np.array(values, dtype=np.float64))).ravel()
    x = finite_array("equilibrium", values.tolist(), 2 * n)
    residual = np.abs(np.array(functions["xdot"](x, np.zeros(n), p)).ravel())
    if not np.max(residual) <= EQUILIBRIUM_TOLERANCE:
        raise ValueError(
            f"equilibrium: {x.tolist()} is not at rest with u = 0: |xdot| = {np.max(residual):.3g} "
            f"> {EQUILIBRIUM_TOLERANCE:g} (eq. (8): q_i = k_i pi, qd = 0)"
        )
    return x


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def linearisation(
    model: str = "pendulum", equilibrium: Any = 0, params: Mapping[str, ArrayLike] | None = None
) -> tuple[Array, Array]:
    """(A, B) = (df/dx, df/du) of the plant at a rest configuration with u = 0, eq. (9)-(10), from
    the generated ``jacobian_x`` and ``jacobian_u``; ``equilibrium`` as for :func:`to_statespace`."""
    mech = mechanism(model)
    p = mech.params(params)
    if p.ndim != 1:
        raise ValueError("params must be one parameter set (a mapping of names to scalars)")
    x = _equilibrium_state(model, equilibrium, p)
    u = np.zeros(mech.dof)
    functions = casadi_model(model)
    A = np.array(functions["jacobian_x"](x, u, p), dtype=np.float64)
    B = np.array(functions["jacobian_u"](x, u, p), dtype=np.float64).reshape(2 * mech.dof, mech.dof)
    return A, B


def to_statespace(
    model: str = "pendulum", equilibrium: Any = 0, params: Mapping[str, ArrayLike] | None = None
) -> control.StateSpace:
    """The linearisation at a rest configuration as ``control.StateSpace(A, B, I, 0)``.

    Args:
        model: a name from :func:`pendulum.mechanisms`.
        equilibrium: an integer k (q_i = k pi on every joint), n integers k_i, or a rest state of
            2n values (checked: |xdot(x, 0, p)| <= 1e-9).
        params: parameter names to values; missing names take the defaults.
    """
    try:
        import control  # type: ignore[import-untyped]
    except ImportError:  # pragma: no cover - the extra is installed in CI
        raise ImportError("to_statespace needs python-control: pip install 'lq-pendulum[control]'") from None
    mech = mechanism(model)
    A, B = linearisation(model, equilibrium, params)
    nx = 2 * mech.dof
    return control.StateSpace(
        A,
        B,
        np.eye(nx),
        np.zeros((nx, mech.dof)),
        states=list(mech.state_names),
        inputs=list(mech.input_names),
        outputs=[f"y_{name}" for name in mech.state_names],
        name=model,
    )


def riccati_solution(Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike, model: str = "pendulum") -> Array:
    """P (2n, 2n) solving A'P + PA - P B R^-1 B'P + Q = 0 for the Brunovsky (A, B), eq. (13).

    Per joint (a double integrator, Q = diag(Q1, Q2)) the equation's entries read
    Q1 = p12^2 / R, p11 = p12 p22 / R, 2 p12 + Q2 = p22^2 / R, so with K = R^-1 B'P = [K1, K2]
    (eq. (16): K1 = sqrt(Q1/R), K2 = sqrt(2 K1 + Q2/R)):

        P_i = R_i [[K1 K2, K1], [K1, K2]],

    i.e. p11 = sqrt(Q1) sqrt(Q2 + 2 sqrt(Q1 R)), p12 = sqrt(Q1 R), p22 = sqrt(R (Q2 + 2 sqrt(Q1 R))):
    products and square roots of positive terms, nothing cancels. The joints decouple, so P has
    these entries at (i, i), (i, n + i), (n + i, i), (n + i, n + i) and zeros elsewhere. It is
    printed from derive (``riccati_solution``), checked there against the Riccati solution.
    """
    return mechanism(model).riccati_solution(Q1, Q2, R)


def lqr(
    Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike, model: str = "pendulum"
) -> tuple[Array, Array, NDArray[np.complex128]]:
    """(K, P, E) in ``control.lqr``'s convention for the Brunovsky system of ``model`` (eq. (13))
    with Q = diag(Q1, Q2) and R = diag(R) (scalars or per-joint weights; Q1 > 0, Q2 >= 0, R > 0).

    K (n, 2n): v = -K x, from the generated gains (eq. (16)): K[i, i] = K1_i, K[i, n + i] = K2_i;
    P (2n, 2n): :func:`riccati_solution`; E (2n,): the closed-loop eigenvalues, two per joint in
    joint order, from the generated ``error_eigenvalues`` (eq. (19)).
    """
    mech = mechanism(model)
    gains = mech.lq_gains(Q1, Q2, R)
    n = mech.dof
    joints = np.arange(n)
    K = np.zeros((n, 2 * n))
    K[joints, joints] = gains[:, 0]
    K[joints, n + joints] = gains[:, 1]
    P = riccati_solution(Q1, Q2, R, model)
    E = mech.error_eigenvalues(gains).ravel()
    return K, P, E
