"""Linearisations, LQ designs and nonlinear systems in python-control's conventions.

- :func:`linearisation` / :func:`to_statespace`: the generated Jacobians at any equilibrium of any
  model (eq. (9)-(10)), as (A, B) or as a ``control.StateSpace`` with C = I, D = 0
  (:meth:`pendulum.Mechanism.linearise`);
- :func:`to_nlsys`: the plant, or a closed loop, as a ``control.NonlinearIOSystem`` whose update
  function calls the generated C;
- :func:`lqr`: (K, P, E) as ``control.lqr`` returns them for the Brunovsky system of the model
  (eq. (13), n decoupled double integrators) with Q = diag(Q1, Q2), R = diag(R): u = -K x minimises
  the integral of x'Qx + u'Ru (the paper's eq. (15) has a factor 1/2, which leaves K unchanged and
  halves P). LQR about an equilibrium, with full weights: :meth:`pendulum.Mechanism.lqr`.

python-control (``pip install lq-pendulum[control]``) is needed by :func:`to_statespace` and
:func:`to_nlsys` only, and imported when they are first called: ``import pendulum`` makes this
module reachable as ``pendulum.core.control_export`` without importing python-control.

P is the generated ``riccati_solution``, checked when it was generated against the Riccati solution
solved symbolically; the test suite (``tests/test_control_export.py`` in the source checkout) holds it
against the closed form.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._checks import finite_array
from pendulum.core.backends import evaluate, get_backend
from pendulum.core.linear_design import double_integrator, state_difference
from pendulum.core.mechanism import Mechanism, mechanism

if TYPE_CHECKING:
    import control  # type: ignore[import-untyped]  # python-control ships no stubs

Array = NDArray[np.float64]
ParamsMapping = Mapping[str, ArrayLike] | None


def brunovsky(model: str = DEFAULT_MODEL) -> tuple[Array, Array]:
    """(A, B) of the computed-torque linear system x' = A x + B v, eq. (13), for x = [q, qd]:
    A = [[0, I], [0, 0]], B = [[0], [I]] with n x n blocks."""
    return double_integrator(mechanism(model).dof)


def _control() -> Any:
    try:
        import control  # type: ignore[import-untyped]
    except ImportError:  # pragma: no cover - the extra is installed in CI
        raise ImportError("this needs python-control: pip install 'lq-pendulum[control]'") from None
    return control


def _equilibrium_state(model: str, x_eq: Any) -> Array:
    """The state [q, qd] from a per-joint index k (q_i = k_i pi, eq. (8)), one k for every joint,
    or a state of 2n values (checked by the callers)."""
    n = mechanism(model).dof
    values = np.atleast_1d(np.asarray(x_eq, dtype=object)) if _is_sequence(x_eq) else None
    if isinstance(x_eq, numbers.Integral) and not isinstance(x_eq, bool):
        values = np.full(n, int(x_eq), dtype=object)
    if values is None or values.ndim != 1 or values.size not in (n, 2 * n):
        raise ValueError(
            f"x_eq must be an integer k, {n} integers k_i (q_i = k_i pi) or a state of {2 * n} "
            f"values, got {x_eq!r}"
        )
    if values.size == n:
        if not all(isinstance(k, numbers.Integral) and not isinstance(k, bool) for k in values):
            raise ValueError(f"x_eq: an index must be {n} integers k_i (q_i = k_i pi), got {x_eq!r}")
        index = np.array(values, dtype=np.float64)
        return np.asarray(evaluate(get_backend("c", model), "equilibrium", index)[0], dtype=np.float64)
    return np.array(finite_array("x_eq", values.tolist(), 2 * n), dtype=np.float64)


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def linearisation(
    model: str = DEFAULT_MODEL,
    x_eq: Any = 0,
    params: ParamsMapping = None,
    u_eq: ArrayLike | None = None,
) -> tuple[Array, Array]:
    """(A, B) = (df/dx, df/du) of the plant at an equilibrium, eq. (9)-(10).

    From the generated ``jacobian_x`` and ``jacobian_u`` in C (:meth:`pendulum.Mechanism.linearise`).

    Parameters
    ----------
    model : str, optional
        A name from :func:`pendulum.mechanisms`.
    x_eq, params, u_eq : optional
        The equilibrium, the parameters and the input there, as for :func:`to_statespace`.

    Returns
    -------
    A : ndarray (2n, 2n)
    B : ndarray (2n, m)

    Raises
    ------
    ValueError
        An invalid x_eq or u_eq, or a state that is not an equilibrium.
    """
    mech = mechanism(model)
    x = _equilibrium_state(model, x_eq)
    if u_eq is None:
        return mech.linearise(x, mech.holding_torque(x, params), params)
    return mech._design_system(x, u_eq, params)


def to_statespace(
    model: str = DEFAULT_MODEL,
    x_eq: Any = 0,
    params: ParamsMapping = None,
    u_eq: ArrayLike | None = None,
) -> control.StateSpace:
    """The linearisation at an equilibrium as ``control.StateSpace(A, B, I, 0)``.

    The system's state and input are the deviations x - x_eq and u - u_eq.

    Parameters
    ----------
    model : str, optional
        A name from :func:`pendulum.mechanisms`.
    x_eq : int, sequence of int or array_like (2n,), optional
        An integer k (q_i = k pi on every joint), n integers k_i, or a state of 2n values at
        rest (qd = 0): any q of a fully actuated model, one whose unactuated generalised forces
        vanish for an underactuated one (:meth:`pendulum.Mechanism.holding_torque`).
    params : mapping, optional
        Parameter names to values; missing names take the defaults.
    u_eq : array_like (m,), optional
        The input at x_eq; default the torque that holds it. Given, (x_eq, u_eq) must be an
        equilibrium (|xdot| <= 1e-9).

    Returns
    -------
    control.StateSpace
        With C = I, D = 0, the states, inputs and outputs named after the model's.

    Raises
    ------
    ImportError
        python-control is not installed (``pip install lq-pendulum[control]``).
    ValueError
        An invalid x_eq or u_eq, or a state that is not an equilibrium.
    """
    control = _control()
    mech = mechanism(model)
    A, B = linearisation(model, x_eq, params, u_eq)
    nx = 2 * mech.dof
    return control.StateSpace(
        A,
        B,
        np.eye(nx),
        np.zeros((nx, len(mech.input_names))),
        states=list(mech.state_names),
        inputs=list(mech.input_names),
        outputs=[f"y_{name}" for name in mech.state_names],
        name=model,
    )


def to_nlsys(
    model: str = DEFAULT_MODEL,
    *,
    closed_loop: bool = False,
    K: ArrayLike | None = None,
    x_eq: Any = None,
    u_eq: ArrayLike | None = None,
    params: ParamsMapping = None,
    controller: ParamsMapping = None,
    name: str | None = None,
) -> control.NonlinearIOSystem:
    """The nonlinear plant, or a closed loop, as a continuous-time ``control.NonlinearIOSystem``.

    Its update function calls the generated C (one point per call); the outputs are the state
    (``y_<state>``) and, for a closed loop, the applied torques.

    Three systems:

    - ``closed_loop=False``: the plant x' = f(x, u) (generated ``xdot``); inputs the torques
      (the model's input names), outputs y = x. ``params``: the plant's parameters.
    - ``closed_loop=True`` with ``K`` (n, 2) and no ``x_eq``: the paper's LQ computed-torque
      tracking loop (eq. (12), (17) per joint; generated ``closed_loop``), continuous control as
      :meth:`pendulum.Mechanism.simulate` with ``control_period=None``. Inputs: the reference,
      the desired state x_ref = [q_d, qd_d] and acceleration a_ref = qdd_d (the names of the
      generated ``x_ref`` and ``a_ref``, 3n in all); outputs y = x and the torques.
      ``params`` is the plant, ``controller`` the controller's model (default: the plant's).
    - ``closed_loop=True`` with ``K`` (m, 2n) and ``x_eq``: the LQR regulator of
      :meth:`pendulum.Mechanism.lqr`, u = u_eq - K (x ⊖ x_eq) + w (angles wrapped). Inputs: w,
      a torque added at each input (``w_<input>``; zero to regulate); outputs y = x and u.
      ``u_eq`` defaults to the torque that holds x_eq in the ``controller`` model (default: the
      plant's).

    Parameters
    ----------
    model : str, optional
        A name from :func:`pendulum.mechanisms`.
    closed_loop : bool, optional
        The plant (False) or a closed loop (True, then ``K`` is required).
    K : array_like, optional
        The gains of the closed loop (see above).
    x_eq : optional
        The equilibrium of the LQR loop, as for :func:`to_statespace`.
    u_eq : array_like (m,), optional
        The input that holds x_eq (LQR loop).
    params, controller : mapping, optional
        Parameter names to values; missing names take the defaults.
    name : str, optional
        The system's name (default the model's, or ``<model>_closed_loop``).

    Returns
    -------
    control.NonlinearIOSystem

    Raises
    ------
    ImportError
        python-control is not installed.
    ValueError
        K missing or of the wrong shape, arguments of the other kind of system, an invalid
        equilibrium.
    """
    control = _control()
    mech = Mechanism(model)
    n, m = mech.dof, len(mech.input_names)
    states = list(mech.state_names)
    outputs = [f"y_{s}" for s in states]
    p = mech._one_params(params)
    if not isinstance(closed_loop, bool):
        raise ValueError(f"closed_loop must be True or False, got {closed_loop!r}")
    if not closed_loop:
        if K is not None or x_eq is not None or u_eq is not None or controller is not None:
            raise ValueError("K, x_eq, u_eq and controller are for closed_loop=True: the plant takes params")

        def plant(t: float, x: Array, u: Array, _: object) -> Array:
            return mech._eval("xdot", x, u, p)[0].reshape(2 * n)

        return control.NonlinearIOSystem(
            plant,
            lambda t, x, u, _: np.array(x, dtype=np.float64),
            inputs=list(mech.input_names),
            outputs=outputs,
            states=states,
            name=name or model,
        )
    if K is None:
        raise ValueError(
            "K is required with closed_loop=True: (n, 2) computed-torque gains or (m, 2n) LQR gains"
        )
    p_ctrl = mech._one_params(params if controller is None else controller)
    loop_name = name or f"{model}_closed_loop"
    if x_eq is None:
        gains = mech._gains(K)
        if gains.shape[0] != 1:
            raise ValueError(f"K must have shape ({n}, 2) for one closed loop")
        refs = [*mech._slot("x_ref"), *mech._slot("a_ref")]

        def tracking(t: float, x: Array, r: Array, _: object) -> Array:
            return mech._eval("closed_loop", x, r[: 2 * n], r[2 * n :], gains[0], p, p_ctrl)[0].reshape(2 * n)

        def tracking_out(t: float, x: Array, r: Array, _: object) -> Array:
            u = mech._eval("closed_loop", x, r[: 2 * n], r[2 * n :], gains[0], p, p_ctrl)[1]
            return np.r_[x, u.reshape(m)]

        return control.NonlinearIOSystem(
            tracking,
            tracking_out,
            inputs=refs,
            outputs=[*outputs, *mech.input_names],
            states=states,
            name=loop_name,
        )
    x0 = _equilibrium_state(model, x_eq)
    mapping = mech._mapping(p_ctrl)
    x_star, u_star, _ = mech._operating_point(x0, u_eq, mapping, equilibrium=True)
    gain = finite_array("K", K)
    if gain.shape != (m, 2 * n):
        raise ValueError(f"K must have shape ({m}, {2 * n}) for the LQR loop about x_eq, got {gain.shape}")
    gain = np.array(gain, dtype=np.float64)

    def law(x: Array, w: Array) -> Array:
        return np.asarray(u_star - gain @ state_difference(x, x_star, n) + w, dtype=np.float64)

    def regulator(t: float, x: Array, w: Array, _: object) -> Array:
        return mech._eval("xdot", x, law(x, w), p)[0].reshape(2 * n)

    return control.NonlinearIOSystem(
        regulator,
        lambda t, x, w, _: np.r_[x, law(x, w)],
        inputs=[f"w_{u}" for u in mech.input_names],
        outputs=[*outputs, *mech.input_names],
        states=states,
        name=loop_name,
    )


def riccati_solution(Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike, model: str = DEFAULT_MODEL) -> Array:
    """P (2n, 2n) solving A'P + PA - P B R^-1 B'P + Q = 0 for the Brunovsky (A, B), eq. (13).

    Per joint (a double integrator, Q = diag(Q1, Q2)) the equation's entries read
    Q1 = p12^2 / R, p11 = p12 p22 / R, 2 p12 + Q2 = p22^2 / R, so with K = R^-1 B'P = [K1, K2]
    (eq. (16): K1 = sqrt(Q1/R), K2 = sqrt(2 K1 + Q2/R)):

        P_i = R_i [[K1 K2, K1], [K1, K2]],

    i.e. p11 = sqrt(Q1) sqrt(Q2 + 2 sqrt(Q1 R)), p12 = sqrt(Q1 R), p22 = sqrt(R (Q2 + 2 sqrt(Q1 R))):
    products and square roots of positive terms, nothing cancels. The joints decouple, so P has
    these entries at (i, i), (i, n + i), (n + i, i), (n + i, n + i) and zeros elsewhere. It is
    the generated ``riccati_solution``, checked against the Riccati solution when generated.

    Parameters
    ----------
    Q1, Q2, R : float or array_like (n,)
        The weights, as for :meth:`pendulum.Mechanism.lq_gains`.
    model : str, optional
        A name from :func:`pendulum.mechanisms`.

    Returns
    -------
    ndarray (2n, 2n)
        P.
    """
    return mechanism(model).riccati_solution(Q1, Q2, R)


def lqr(
    Q1: ArrayLike, Q2: ArrayLike, R: ArrayLike, model: str = DEFAULT_MODEL
) -> tuple[Array, Array, NDArray[np.complex128]]:
    """(K, P, E) in ``control.lqr``'s convention for the Brunovsky system of ``model`` (eq. (13))
    with Q = diag(Q1, Q2) and R = diag(R) (scalars or per-joint weights; Q1 > 0, Q2 >= 0, R > 0).

    K (n, 2n): v = -K x, from the generated gains (eq. (16)): K[i, i] = K1_i, K[i, n + i] = K2_i;
    P (2n, 2n): :func:`riccati_solution`; E (2n,): the closed-loop eigenvalues, two per joint in
    joint order, from the generated ``error_eigenvalues`` (eq. (19)).

    Parameters
    ----------
    Q1, Q2, R : float or array_like (n,)
        The weights, as for :meth:`pendulum.Mechanism.lq_gains`.
    model : str, optional
        A name from :func:`pendulum.mechanisms`.

    Returns
    -------
    K : ndarray (n, 2n)
    P : ndarray (2n, 2n)
    E : ndarray of complex (2n,)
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
