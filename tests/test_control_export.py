"""Linearisations as control.StateSpace and (K, P, E) in control.lqr's convention (issue 9, item 4).

As python-control's own statefbk tests do, the LQ design is checked three ways: the closed form of
the double integrator (symbolically), the Riccati residual, and a second solver (control.lqr).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import pendulum
from pendulum.core.control_export import brunovsky, linearisation, lqr, riccati_solution, to_statespace

# the models the paper's computed-torque LQ applies to (not the underactuated acrobot, pendubot)
COMPUTED_TORQUE_MODELS = [n for n in pendulum.mechanisms() if not pendulum.mechanism(n).unactuated_joints]


def test_the_closed_form_solves_the_riccati_equation_symbolically() -> None:
    """P = R [[K1 K2, K1], [K1, K2]] with eq. (16)'s gains solves A'P + PA - P B R^-1 B'P + Q = 0,
    is positive definite, gives K = R^-1 B'P, and equals the forms in the docstring."""
    Q1, R = sp.symbols("Q1 R", positive=True)
    Q2 = sp.symbols("Q2", nonnegative=True)
    K1 = sp.sqrt(Q1 / R)
    K2 = sp.sqrt(2 * K1 + Q2 / R)
    P = R * sp.Matrix([[K1 * K2, K1], [K1, K2]])
    A, B = sp.Matrix([[0, 1], [0, 0]]), sp.Matrix([0, 1])
    residual = A.T * P + P * A - P * B * B.T * P / R + sp.diag(Q1, Q2)
    assert sp.simplify(residual) == sp.zeros(2, 2)
    assert sp.simplify(B.T * P / R - sp.Matrix([[K1, K2]])) == sp.zeros(1, 2)
    # both sides are positive, so equal squares mean equal entries
    forms = {
        (0, 0): sp.sqrt(Q1) * sp.sqrt(Q2 + 2 * sp.sqrt(Q1 * R)),
        (0, 1): sp.sqrt(Q1 * R),
        (1, 1): sp.sqrt(R * (Q2 + 2 * sp.sqrt(Q1 * R))),
    }
    for (i, j), form in forms.items():
        assert sp.simplify(P[i, j] ** 2 - form**2) == 0
    # positive definite: p11 > 0 and det P = R^2 K1 (K2^2 - K1) = R^2 K1 (K1 + Q2 / R) > 0
    assert sp.simplify(P.det() - R**2 * K1 * (K1 + Q2 / R)) == 0
    # and the generated riccati_solution is this closed form, at weights over decades
    for q1, q2, r in ((20, 20, 1), (5, 5, 10), (1e-3, 0, 7.5), (3e4, 2e2, 1e-2)):
        exact = P.subs({Q1: q1, Q2: q2, R: r}).evalf(30)
        generated = pendulum.mechanism("pendulum").riccati_solution(q1, q2, r)
        assert np.allclose(generated, np.array(exact.tolist(), dtype=float), rtol=1e-14, atol=0)


def _weights(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-joint weights over three decades, log-uniform: well conditioned for a Riccati solver."""
    rng = np.random.default_rng(seed)
    return tuple(10 ** rng.uniform(-1, 2, n) for _ in range(3))  # type: ignore[return-value]


@pytest.mark.parametrize("name", COMPUTED_TORQUE_MODELS)
@pytest.mark.parametrize("seed", range(5))
def test_lqr_equals_control_lqr(name: str, seed: int) -> None:
    """Measured: K, P to 2e-15 relative, E to 2e-15 absolute."""
    control = pytest.importorskip("control")
    n = pendulum.mechanism(name).dof
    Q1, Q2, R = _weights(n, seed)
    K, P, E = lqr(Q1, Q2, R, model=name)
    A, B = brunovsky(name)
    K_c, P_c, E_c = control.lqr(A, B, np.diag(np.r_[Q1, Q2]), np.diag(R))
    assert K.shape == (n, 2 * n) and P.shape == (2 * n, 2 * n) and E.shape == (2 * n,)
    assert np.max(np.abs(K - K_c)) <= 1e-12 * np.max(np.abs(K))
    assert np.max(np.abs(P - P_c)) <= 1e-12 * np.max(np.abs(P))
    assert np.max(np.abs(np.sort_complex(E) - np.sort_complex(E_c))) <= 1e-12 * np.max(np.abs(E))


@pytest.mark.parametrize("name", COMPUTED_TORQUE_MODELS)
def test_lqr_without_a_second_solver(name: str) -> None:
    """The Riccati residual, K = R^-1 B'P, E = eig(A - B K), and the paper's gains (section IV)."""
    n = pendulum.mechanism(name).dof
    Q1, Q2, R = _weights(n, 11)
    K, P, E = lqr(Q1, Q2, R, model=name)
    A, B = brunovsky(name)
    Rinv = np.diag(1 / R)
    residual = A.T @ P + P @ A - P @ B @ Rinv @ B.T @ P + np.diag(np.r_[Q1, Q2])
    assert np.max(np.abs(residual)) <= 1e-12 * np.max(np.abs(P))
    assert np.allclose(K, Rinv @ B.T @ P, rtol=1e-14, atol=0)
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.array_equal(P, P.T)
    closed = np.linalg.eigvals(A - B @ K)
    assert np.max(np.abs(np.sort_complex(E) - np.sort_complex(closed))) <= 1e-12 * np.max(np.abs(E))
    # section IV prints K = [4.72, 5.38] for Q1 = Q2 = 20, R = 1: K1 = sqrt(20) = 4.472 (a typo there)
    assert np.allclose(lqr(20, 20, 1)[0], [[math.sqrt(20), 5.3800]], rtol=0, atol=5e-5)


def test_lqr_refuses_bad_weights() -> None:
    with pytest.raises(ValueError, match="Q1 must be > 0"):
        lqr(0, 1, 1)
    with pytest.raises(ValueError, match="R must be > 0"):
        lqr(1, 1, -1)
    with pytest.raises(ValueError, match="Q2 must be a scalar or 2 per-joint weights"):
        lqr(1, [1, 2, 3], 1, model="arm2")
    with pytest.raises(KeyError, match="mechanism must be one of"):
        riccati_solution(1, 1, 1, model="arm9")


@pytest.mark.parametrize("k", [0, 1, 2, -1])
def test_statespace_of_the_pendulum_is_eq_10(k: int) -> None:
    """A = [[0, 1], [(-1)^(k+1) g/L, -b/(m L^2)]], B = [0, 1/(m L^2)]; C = I, D = 0."""
    control = pytest.importorskip("control")
    params = {"m": 0.2, "L": 0.3, "g": 9.0, "b": 0.01}
    sys = to_statespace("pendulum", k, params)
    assert isinstance(sys, control.StateSpace)
    m, L, g, b = params.values()
    A = [[0.0, 1.0], [(-1) ** (k + 1) * g / L, -b / (m * L**2)]]
    assert np.allclose(sys.A, A, rtol=1e-15, atol=1e-13)
    assert np.allclose(sys.B, [[0.0], [1 / (m * L**2)]], rtol=1e-15, atol=0)
    assert np.array_equal(sys.C, np.eye(2)) and np.array_equal(sys.D, np.zeros((2, 1)))
    assert sys.state_labels == ["theta", "dtheta"] and sys.input_labels == ["tau"]
    # a rest state gives the same system as its index
    same = to_statespace("pendulum", [k * math.pi, 0.0], params)
    assert np.allclose(same.A, sys.A, rtol=0, atol=1e-13) and np.array_equal(same.B, sys.B)


@pytest.mark.parametrize(("name", "index"), [("arm2", (0, 1)), ("arm2", (1, 0)), ("arm3", (1, 0, 1))])
def test_statespace_of_the_arms_is_the_c_dynamics_differentiated(name: str, index: tuple[int, ...]) -> None:
    """Central differences of the compiled C forward dynamics (a different backend) agree to 1e-7."""
    arm = pendulum.mechanism(name)
    n = arm.dof
    A, B = linearisation(name, index)
    x = np.r_[np.array(index) * math.pi, np.zeros(n)]

    def xdot(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.r_[x[n:], arm.forward_dynamics(x[:n], x[n:], u)]

    h = 1e-6
    eye = np.eye(2 * n)
    A_fd = np.stack([(xdot(x + h * e, np.zeros(n)) - xdot(x - h * e, np.zeros(n))) / (2 * h) for e in eye], 1)
    B_fd = np.stack([(xdot(x, h * e) - xdot(x, -h * e)) / (2 * h) for e in np.eye(n)], 1)
    assert np.max(np.abs(A - A_fd)) <= 1e-7 * np.max(np.abs(A))
    assert np.max(np.abs(B - B_fd)) <= 1e-7 * np.max(np.abs(B))
    # the unstable directions are those of the equilibria listing
    rows = {row.q: row for row in arm.equilibria()}
    listed = rows[tuple(float(v) for v in x[:n])].unstable_directions
    assert int(np.sum(np.linalg.eigvals(A).real > 1e-9)) == listed


@pytest.mark.parametrize(
    ("equilibrium", "message"),
    [
        ([math.pi, 1e-3], "x_eq must be at rest"),
        ([0, 1, 2], "must be an integer k"),
        ([0.5], "an index must be 1 integers"),
        (True, "must be an integer k"),
        ("0", "must be an integer k"),
        ([math.nan, 0.0], "x_eq must be finite"),
    ],
)
def test_bad_equilibria_are_refused(equilibrium: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        linearisation("pendulum", equilibrium)


def test_a_rest_state_off_the_vertical_is_held_by_its_gravity_torque() -> None:
    """Any q of a fully actuated model is an equilibrium with u = G(q); with u = 0 it is not."""
    A, B = linearisation("pendulum", [0.5, 0.0])
    assert np.allclose(A[1, 0], -9.81 / 0.15 * math.cos(0.5), rtol=1e-14)
    with pytest.raises(ValueError, match="not an equilibrium"):
        linearisation("pendulum", [0.5, 0.0], u_eq=[0.0])


def test_params_are_validated() -> None:
    with pytest.raises(ValueError, match="m must be > 0"):
        linearisation("pendulum", 0, {"m": -1.0})
    with pytest.raises(ValueError, match="one parameter set"):
        linearisation("pendulum", 0, {"m": [0.1, 0.2]})
