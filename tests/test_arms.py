"""The planar arms arm2 and arm3: the derivation against independent routes, the generated code
against an independent numeric model, and the physics the generated code must show.

The generated files are used directly (``tests/generated_models.py``): the runtime package does
not know the arms yet. Every tolerance is relative to the largest term of the quantity compared
at that point (e.g. for tau = M qdd + C qd + G + F the largest of |M_ij qdd_j|, |C qd|, |G|,
|F|, |tau|), so that no term can be wrong by more than that fraction of the biggest one.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
import sympy as sp
from generated_models import GeneratedModel, compiler, load_all

from derive import control
from derive.analysis import DerivationError
from derive.euler_lagrange import euler_lagrange
from derive.models import pendulum
from derive.models.planar_arm import planar_arm
from derive.pipeline import derive_all

ARMS = ("arm2", "arm3")
N_POINTS = 1000
BACKENDS = ("c", "casadi")
# relative to the largest term; the worst measured is 5e-13 (the Jacobians of arm3, whose mass
# matrices reach condition numbers ~1e4 at these parameters), most are below 1e-13
RTOL = 1e-12


# --- the generated code of both arms -------------------------------------------------------------


@pytest.fixture(scope="module")
def arms(tmp_path_factory: pytest.TempPathFactory) -> dict[str, GeneratedModel]:
    """Both arms' CasADi functions; their C compiled too when the machine has a compiler."""
    library_dir = tmp_path_factory.mktemp("arms_c") if compiler() else None
    return load_all(ARMS, library_dir)


def backend_of(arms: dict[str, GeneratedModel], name: str, backend: str) -> GeneratedModel:
    model = arms[name]
    if backend == "c" and model.library is None:
        pytest.skip("no C compiler")
    return model


def dof_of(name: str) -> int:
    return int(name.removeprefix("arm"))


def defaults(n: int) -> np.ndarray:
    """p = [m1..mn, L1..Ln, b1..bn, g] at the paper's values (section II.B) for every link."""
    return np.array([0.1] * n + [0.15] * n + [5e-3] * n + [9.81])


@pytest.mark.parametrize("name", ARMS)
def test_parameter_layout_is_the_one_these_tests_assume(arms, name):
    """The generated metadata orders p as [m1..mn, L1..Ln, b1..bn, g], with the paper's defaults."""
    n = dof_of(name)
    model = arms[name]
    assert model.dof == n
    expected = [f"{s}{i}" for s in "mLb" for i in range(1, n + 1)] + ["g"]
    assert model.parameter_names == expected
    assert np.array_equal(model.defaults, defaults(n))


def random_parameters(rng: np.random.Generator, n: int, count: int) -> np.ndarray:
    """m, L log-uniform over one decade around the defaults, b over two decades (one point in ten
    without friction), g over one decade."""
    base = defaults(n)
    spread = np.concatenate([np.full(2 * n, 0.5), np.full(n, 1.0), [0.5]])
    p = base * 10.0 ** rng.uniform(-spread, spread, (count, 3 * n + 1))
    p[rng.random(count) < 0.1, 2 * n : 3 * n] = 0.0
    return p


@dataclass(frozen=True)
class Sample:
    """Seeded random points: states over several turns and up to 20 rad/s, inputs, parameters."""

    x: np.ndarray
    u: np.ndarray
    qdd: np.ndarray
    p: np.ndarray
    p_ctrl: np.ndarray  # a different parameter set: the controller's model is not the plant's
    x_ref: np.ndarray
    a_ref: np.ndarray
    K: np.ndarray


def sample(n: int, count: int = N_POINTS, seed: int = 8) -> Sample:
    rng = np.random.default_rng([seed, n])
    turns = 3 * 2 * np.pi

    def state() -> np.ndarray:
        return np.hstack([rng.uniform(-turns, turns, (count, n)), rng.uniform(-20.0, 20.0, (count, n))])

    return Sample(
        x=state(),
        u=rng.uniform(-0.5, 0.5, (count, n)),
        qdd=rng.uniform(-200.0, 200.0, (count, n)),
        p=random_parameters(rng, n, count),
        p_ctrl=random_parameters(rng, n, count),
        x_ref=state(),
        a_ref=rng.uniform(-20.0, 20.0, (count, n)),
        K=10.0 ** rng.uniform(-1.0, 2.0, (count, 2 * n)),
    )


# --- an independent numeric model: recursive Newton-Euler for a planar chain of point masses ------


def split(p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """m, L, b of shape (N, n) and g of shape (N,) from parameter vectors (N, 3n + 1)."""
    return p[:, :n], p[:, n : 2 * n], p[:, 2 * n : 3 * n], p[:, 3 * n]


def link_vectors(q: np.ndarray, L: np.ndarray) -> np.ndarray:
    """r_i from joint i to mass i, (N, n, 2): absolute angle phi_i = q_1 + ... + q_i from the
    downward vertical, so r_i = L_i (sin phi_i, -cos phi_i)."""
    phi = np.cumsum(q, axis=1)
    return L[..., None] * np.stack([np.sin(phi), -np.cos(phi)], axis=-1)


def perp(r: np.ndarray) -> np.ndarray:
    """z x r in the plane."""
    return np.stack([-r[..., 1], r[..., 0]], axis=-1)


def rnea(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    p: np.ndarray,
    *,
    gravity: bool = True,
    friction: bool = True,
) -> np.ndarray:
    """Joint torques by recursive Newton-Euler (N, n); complex inputs pass through (complex step).

    Outward: the absolute rate and acceleration of link i are the sums of the joint rates and
    accelerations up to i; mass i accelerates as mass i-1 plus alpha_i z x r_i - omega_i^2 r_i,
    with the base accelerating at +g (gravity as a fictitious base acceleration). Inward: link i
    carries f_i = m_i a_i + f_(i+1), and joint i supplies the moment n_i = n_(i+1) + r_i x f_i
    about itself, plus the friction b_i qd_i.
    """
    n = q.shape[1]
    m, L, b, g = split(p, n)
    r = link_vectors(q, L)
    omega, alpha = np.cumsum(qd, axis=1), np.cumsum(qdd, axis=1)
    base = np.zeros(q.shape[:1] + (2,), dtype=np.result_type(q, qd, qdd, p))
    if gravity:
        base[:, 1] = g
    accelerations, a = [], base
    for i in range(n):
        a = a + alpha[:, i, None] * perp(r[:, i]) - (omega[:, i] ** 2)[:, None] * r[:, i]
        accelerations.append(a)
    f = np.zeros_like(base)
    moment = np.zeros(q.shape[0], dtype=base.dtype)
    tau = [None] * n
    for i in reversed(range(n)):
        f = f + m[:, i, None] * accelerations[i]
        moment = moment + r[:, i, 0] * f[:, 1] - r[:, i, 1] * f[:, 0]
        tau[i] = moment + (b[:, i] * qd[:, i] if friction else 0.0)
    return np.stack(tau, axis=1)


def ref_mass_matrix(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """M(q) (N, n, n): column j is the torque of unit acceleration of joint j at rest, no gravity."""
    n = q.shape[1]
    zero = np.zeros_like(q)
    columns = [
        rnea(q, zero, np.broadcast_to(np.eye(n)[j], q.shape), p, gravity=False, friction=False)
        for j in range(n)
    ]
    return np.stack(columns, axis=2)


def ref_bias_terms(x: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    """h = C qd + G + F and its three parts, each (N, n)."""
    n = x.shape[1] // 2
    q, qd = x[:, :n], x[:, n:]
    zero = np.zeros_like(q)
    coriolis = rnea(q, qd, zero, p, gravity=False, friction=False)
    gravity = rnea(q, zero, zero, p, friction=False)
    friction = split(p, n)[2] * qd
    return {"h": rnea(q, qd, zero, p), "C": coriolis, "G": gravity, "F": friction}


def ref_forward(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qdd = M^-1 (u - h) by np.linalg.solve, and the largest term of it at each point."""
    n = x.shape[1] // 2
    M = ref_mass_matrix(x[:, :n], p)
    parts = ref_bias_terms(x, p)
    qdd = np.linalg.solve(M, (u - parts["h"])[..., None])[..., 0]
    terms = [qdd, u] + [np.linalg.solve(M, parts[k][..., None])[..., 0] for k in ("C", "G", "F")]
    terms.append(np.linalg.solve(M, u[..., None])[..., 0])
    return qdd, largest(*terms)


def ref_energy(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[K, P, K + P] (N, 3) from the mass positions and velocities; P = 0 hanging straight down."""
    n = x.shape[1] // 2
    m, L, _, g = split(p, n)
    r = link_vectors(x[:, :n], L)
    velocity = np.cumsum(np.cumsum(x[:, n:], axis=1)[..., None] * perp(r), axis=1)
    height = np.cumsum(r[..., 1], axis=1) + np.cumsum(L, axis=1)
    K = 0.5 * np.sum(m * np.sum(velocity**2, axis=-1), axis=1)
    P = g * np.sum(m * height, axis=1)
    return np.stack([K, P, K + P], axis=1), largest(K, P)


def ref_tracking(x: np.ndarray, x_ref: np.ndarray, a_ref: np.ndarray, K: np.ndarray, p: np.ndarray):
    """u = M v + h with v = a_ref + K1 e + K2 e_dot, e = x_ref - x, and its largest term."""
    n = x.shape[1] // 2
    e = x_ref - x
    v = a_ref + K[:, 0::2] * e[:, :n] + K[:, 1::2] * e[:, n:]
    M = ref_mass_matrix(x[:, :n], p)
    Mv = M @ v[..., None]
    parts = ref_bias_terms(x, p)
    u = Mv[..., 0] + parts["h"]
    return u, largest(u, M * v[:, None, :], parts["C"], parts["G"], parts["F"])


def ref_closed_loop(x, x_ref, a_ref, K, p_plant, p_ctrl):
    """The plant's qdd under the controller's torque: xdot, u and their largest terms."""
    n = x.shape[1] // 2
    u, u_scale = ref_tracking(x, x_ref, a_ref, K, p_ctrl)
    qdd, qdd_scale = ref_forward(x, u, p_plant)
    return [np.hstack([x[:, n:], qdd]), u], [largest(qdd_scale, x[:, n:]), u_scale]


def complex_step_jacobian(function, x: np.ndarray, *args: np.ndarray, step: float = 1e-30) -> np.ndarray:
    """d function(x, *args) / dx (N, rows, len(x)) by the complex step: exact to rounding."""
    columns = []
    for k in range(x.shape[1]):
        shifted = x.astype(complex)
        shifted[:, k] += 1j * step
        columns.append(function(shifted, *args).imag / step)
    return np.stack(columns, axis=2)


def largest(*terms: np.ndarray) -> np.ndarray:
    """The largest magnitude among all the terms, at each point (N,)."""
    return np.max(np.hstack([np.abs(np.asarray(t)).reshape(len(t), -1) for t in terms]), axis=1)


def worst(value: np.ndarray, expected: np.ndarray, scale: np.ndarray) -> float:
    """max over the points of max |value - expected| / scale."""
    diff = np.abs(np.asarray(value) - np.asarray(expected)).reshape(len(scale), -1)
    return float(np.max(np.max(diff, axis=1) / scale))


# --- the cases: each generated function with its inputs and the independent route's outputs -------


@dataclass(frozen=True)
class Case:
    inputs: tuple[np.ndarray, ...]
    expected: list[np.ndarray]
    scales: list[np.ndarray]


def cases_for(n: int) -> dict[str, Case]:
    s = sample(n)
    q = s.x[:, :n]
    M = ref_mass_matrix(q, s.p)
    parts = ref_bias_terms(s.x, s.p)
    qdd, qdd_scale = ref_forward(s.x, s.u, s.p)
    tau = (M @ s.qdd[..., None])[..., 0] + parts["h"]
    energy, energy_scale = ref_energy(s.x, s.p)
    closed, closed_scales = ref_closed_loop(s.x, s.x_ref, s.a_ref, s.K, s.p, s.p_ctrl)

    def xdot_of(x: np.ndarray) -> np.ndarray:
        return np.hstack([x[:, n:], ref_forward(x, s.u, s.p)[0]])

    def closed_xdot_of(x: np.ndarray) -> np.ndarray:
        return ref_closed_loop(x, s.x_ref, s.a_ref, s.K, s.p, s.p_ctrl)[0][0]

    jacobian = complex_step_jacobian(xdot_of, s.x)
    closed_jacobian = complex_step_jacobian(closed_xdot_of, s.x)
    xdot = np.hstack([s.x[:, n:], qdd])
    return {
        "forward_dynamics": Case((s.x, s.u, s.p), [qdd], [qdd_scale]),
        "inverse_dynamics": Case(
            (s.x, s.qdd, s.p),
            [tau],
            [largest(tau, M * s.qdd[:, None, :], parts["C"], parts["G"], parts["F"])],
        ),
        "mass_matrix": Case((q, s.p), [M], [largest(M)]),
        "bias_forces": Case((s.x, s.p), [parts["h"]], [largest(parts["C"], parts["G"], parts["F"])]),
        "energy": Case((s.x, s.p), [energy], [energy_scale]),
        "xdot": Case((s.x, s.u, s.p), [xdot], [largest(qdd_scale, s.x[:, n:])]),
        "closed_loop": Case((s.x, s.x_ref, s.a_ref, s.K, s.p, s.p_ctrl), closed, closed_scales),
        "jacobian_x": Case((s.x, s.u, s.p), [jacobian], [largest(jacobian)]),
        "closed_loop_jacobian": Case(
            (s.x, s.x_ref, s.a_ref, s.K, s.p, s.p_ctrl), [closed_jacobian], [largest(closed_jacobian)]
        ),
    }


@pytest.fixture(scope="module")
def cases() -> dict[str, dict[str, Case]]:
    return {name: cases_for(dof_of(name)) for name in ARMS}


FUNCTIONS = (
    "forward_dynamics",
    "inverse_dynamics",
    "mass_matrix",
    "bias_forces",
    "energy",
    "xdot",
    "closed_loop",
    "jacobian_x",
    "closed_loop_jacobian",
)


@pytest.mark.parametrize("function", FUNCTIONS)
@pytest.mark.parametrize("name", ARMS)
def test_c_and_casadi_agree(arms, cases, name, function):
    """Test 3a: the two backends at 1000 seeded points, relative to the largest term."""
    case = cases[name][function]
    c = backend_of(arms, name, "c").evaluate("c", function, *case.inputs)
    cas = arms[name].evaluate("casadi", function, *case.inputs)
    errors = [worst(a, b, scale) for a, b, scale in zip(c, cas, case.scales)]
    print(f"{name}.{function}: C vs CasADi worst relative error {max(errors):.2e}")
    assert max(errors) <= RTOL


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("function", FUNCTIONS)
@pytest.mark.parametrize("name", ARMS)
def test_generated_matches_newton_euler(arms, cases, name, function, backend):
    """Test 3b: each backend against recursive Newton-Euler, np.linalg.solve and complex-step
    Jacobians of them, at 1000 seeded points, relative to the largest term."""
    case = cases[name][function]
    got = backend_of(arms, name, backend).evaluate(backend, function, *case.inputs)
    errors = [worst(a, b, scale) for a, b, scale in zip(got, case.expected, case.scales)]
    print(f"{name}.{function} [{backend}]: vs Newton-Euler worst relative error {max(errors):.2e}")
    assert max(errors) <= RTOL


# --- test 4: inverse and forward dynamics are inverses; M is symmetric positive definite ---------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ARMS)
def test_inverse_dynamics_undoes_forward_dynamics(arms, name, backend):
    """inverse_dynamics(x, forward_dynamics(x, u)) = u, relative to the largest term of
    M qdd + C qd + G + F at each of 1000 seeded points."""
    n = dof_of(name)
    s = sample(n, seed=4)
    model = backend_of(arms, name, backend)
    (qdd,) = model.evaluate(backend, "forward_dynamics", s.x, s.u, s.p)
    (u,) = model.evaluate(backend, "inverse_dynamics", s.x, qdd, s.p)
    M = ref_mass_matrix(s.x[:, :n], s.p)
    parts = ref_bias_terms(s.x, s.p)
    error = worst(u, s.u, largest(s.u, M * qdd[:, None, :], parts["C"], parts["G"], parts["F"]))
    print(f"{name} [{backend}]: inverse(forward(u)) - u worst relative error {error:.2e}")
    assert error <= RTOL


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_is_symmetric_positive_definite(arms, name, backend):
    n = dof_of(name)
    s = sample(n, seed=5)
    (M,) = backend_of(arms, name, backend).evaluate(backend, "mass_matrix", s.x[:, :n], s.p)
    asymmetry = worst(M, np.swapaxes(M, 1, 2), largest(M))
    # every eigenvalue positive: the kinetic energy 1/2 qd^T M qd > 0 for every qd != 0; the
    # smallest is bounded below by det(M) / (largest eigenvalue)^(n-1) > 0, far above rounding
    eigenvalues = np.linalg.eigvalsh(M)
    smallest = np.min(eigenvalues[:, 0] / eigenvalues[:, -1])
    print(f"{name} [{backend}]: asymmetry {asymmetry:.1e}, smallest eigenvalue ratio {smallest:.2e}")
    assert asymmetry <= 1e-15
    assert smallest > 1e-9


# --- test 5: energy balance -----------------------------------------------------------------------


def power_terms(model: GeneratedModel) -> ca.Function:
    """(x, u, p) -> the terms dE/dx_j * xdot_j of dE/dt, by CasADi AD of the generated energy."""
    n = model.dof
    x, u, p = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n), ca.SX.sym("p", 3 * n + 1)
    total = model.casadi_functions["energy"](x, p)[2]
    xdot = model.casadi_functions["xdot"](x, u, p)
    return ca.Function("power_terms", [x, u, p], [ca.gradient(total, x) * xdot])


@pytest.mark.parametrize("driven", [False, True], ids=["unforced", "driven"])
@pytest.mark.parametrize("name", ARMS)
def test_energy_rate_is_input_power_minus_friction_loss(arms, name, driven):
    """dE/dt = sum tau_i qd_i - sum b_i qd_i^2 (tau = 0 unforced) at 1000 seeded points, to 1e-12
    of the largest term of the chain rule sum_j dE/dx_j xdot_j."""
    n = dof_of(name)
    s = sample(n, seed=6)
    u = s.u if driven else np.zeros_like(s.u)
    terms = np.asarray(power_terms(arms[name]).map(N_POINTS)(s.x.T, u.T, s.p.T)).T
    qd, b = s.x[:, n:], split(s.p, n)[2]
    expected = np.sum(u * qd, axis=1) - np.sum(b * qd**2, axis=1)
    error = worst(np.sum(terms, axis=1), expected, largest(terms, u * qd, b * qd**2))
    print(f"{name} ({'driven' if driven else 'unforced'}): dE/dt worst relative error {error:.2e}")
    assert error <= RTOL


def rk4_trajectory(rate, x0: np.ndarray, dt: float, steps: int, *inputs: ca.DM) -> np.ndarray:
    """Classical RK4 of ``x' = rate(x, t)`` from t = 0: the states after each step (steps, len(x0)),
    as one CasADi mapaccum over a step function (the time of each step is its input)."""
    x, t = ca.MX.sym("x", len(x0)), ca.MX.sym("t")
    k1 = rate(x, t)
    k2 = rate(x + dt / 2 * k1, t + dt / 2)
    k3 = rate(x + dt / 2 * k2, t + dt / 2)
    k4 = rate(x + dt * k3, t + dt)
    step = ca.Function("step", [x, t], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    times = dt * np.arange(steps)[None, :]
    return np.asarray(step.mapaccum(steps)(x0, times)).T


@pytest.mark.parametrize("name", ARMS)
def test_rk4_energy_error_falls_as_dt_to_the_fourth(arms, name):
    """With b = 0 and tau = 0 the generated xdot conserves the generated energy, so RK4's energy
    error over 10 s must vanish with the method's order, max_t |E(t) - E(0)| ~ dt^4: halving dt
    divides it by 16 (accepted within [12, 20]). A generated xdot inconsistent with the energy
    would leave an error that does not shrink with dt.

    RK4's energy error is a bounded O(dt^4) oscillation plus a secular drift O(t dt^5) (the dt^4
    term of its modified equation conserves the energy of a Hamiltonian system); over 10 s the
    drift dominates down to dt ~ 2e-3 (ratios near 32 there), so the dts are taken below that.
    """
    model = arms[name]
    n = model.dof
    p = model.defaults.copy()
    p[2 * n : 3 * n] = 0.0
    x0 = np.concatenate([[1.2, -0.8, 0.6][:n], [1.0, -2.0, 0.5][:n]])
    xdot, energy = model.casadi_functions["xdot"], model.casadi_functions["energy"]
    E0 = float(energy(x0, p)[2])
    deviations = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        steps = round(10.0 / dt)
        trajectory = rk4_trajectory(lambda x, t: xdot(x, np.zeros(n), p), x0, dt, steps)
        E = np.asarray(energy.map(steps)(trajectory.T, p))[2]
        deviations.append(np.max(np.abs(E - E0)))
    ratios = [a / b for a, b in zip(deviations, deviations[1:])]
    print(
        f"{name}: E0 = {E0:.4f} J, max |E - E0| = {', '.join(f'{d:.3g}' for d in deviations)} J, "
        f"ratios {', '.join(f'{r:.2f}' for r in ratios)}"
    )
    assert deviations[0] < 1e-6 * E0
    assert all(12.0 <= r <= 20.0 for r in ratios)


# --- test 6: per-joint LQ gains against the Riccati equation of the whole 2n-state system ---------


@functools.cache
def riccati_gains(n: int, count: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Seeded weights [Q1_i, Q2_i, R_i] over four decades (one Q2 in ten zero) and K = R^-1 B^T P
    (count, n, 2n) from scipy.linalg.solve_continuous_are on the 2n-state Brunovsky system."""
    rng = np.random.default_rng([6, n])
    weights = 10.0 ** rng.uniform(-2.0, 2.0, (count, 3 * n))
    weights[:, n : 2 * n][rng.random((count, n)) < 0.1] = 0.0
    A = np.block([[np.zeros((n, n)), np.eye(n)], [np.zeros((n, 2 * n))]])
    B = np.vstack([np.zeros((n, n)), np.eye(n)])
    gains = []
    for w in weights:
        R = np.diag(w[2 * n :])
        P = scipy.linalg.solve_continuous_are(A, B, np.diag(w[: 2 * n]), R)
        gains.append(np.linalg.solve(R, B.T @ P))
    return weights, np.array(gains)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ARMS)
def test_lq_gains_solve_the_coupled_riccati_equation(arms, name, backend):
    """Test 6: lq_gains against scipy's Riccati solution on the 2n-state Brunovsky system with
    Q = diag(Q1_i, Q2_i), R = diag(R_i): K = R^-1 B^T P has K1_i at [i, i], K2_i at [i, n + i]
    (each to 1e-12 of itself) and zeros elsewhere (to 1e-12 of the largest gain), for 100 seeded
    weight sets."""
    n = dof_of(name)
    weights, full = riccati_gains(n)
    (gains,) = backend_of(arms, name, backend).evaluate(backend, "lq_gains", weights)
    expected = np.zeros_like(full)
    expected[:, range(n), range(n)] = gains[:, 0::2]
    expected[:, range(n), range(n, 2 * n)] = gains[:, 1::2]
    on = expected != 0
    assert np.all(on.sum(axis=(1, 2)) == 2 * n)  # every gain is positive
    worst_gain = np.max(np.abs(full[on] - expected[on]) / np.abs(expected[on]))
    worst_zero = np.max(np.abs(np.where(on, 0.0, full)).max(axis=(1, 2)) / np.abs(full).max(axis=(1, 2)))
    print(f"{name} [{backend}]: gains worst relative error {worst_gain:.2e}, off-diagonal {worst_zero:.2e}")
    assert worst_gain <= RTOL
    assert worst_zero <= RTOL


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ARMS)
def test_error_eigenvalues_are_those_of_the_error_matrix(arms, name, backend):
    """error_matrix is eq. (18) joint by joint; error_eigenvalues (rows [re, im], two per joint)
    equal numpy's eigenvalues of each joint's 2x2 block to 1e-12 of the larger one, for gains over
    five decades (real and complex pairs)."""
    n = dof_of(name)
    rng = np.random.default_rng([19, n])
    K = 10.0 ** rng.uniform(-2.0, 3.0, (N_POINTS, 2 * n))
    model = backend_of(arms, name, backend)
    (A_e,) = model.evaluate(backend, "error_matrix", K)
    (eig,) = model.evaluate(backend, "error_eigenvalues", K)
    expected = np.zeros((N_POINTS, 2 * n, 2 * n))
    for i in range(n):
        expected[:, i, n + i] = 1.0
        expected[:, n + i, i] = -K[:, 2 * i]
        expected[:, n + i, n + i] = -K[:, 2 * i + 1]
    assert np.array_equal(A_e, expected)
    worst_error, complex_pairs = 0.0, 0
    for i in range(n):
        block = A_e[:, [i, n + i]][:, :, [i, n + i]]
        exact = np.sort_complex(np.linalg.eigvals(block))
        generated = np.sort_complex(np.stack([eig[:, 2 * i] @ [1, 1j], eig[:, 2 * i + 1] @ [1, 1j]], axis=1))
        worst_error = max(worst_error, worst(generated, exact, np.max(np.abs(exact), axis=1)))
        complex_pairs += int(np.sum(exact[:, 0].imag != 0))
    print(f"{name} [{backend}]: eigenvalues worst relative error {worst_error:.2e}, {complex_pairs} complex")
    assert 0 < complex_pairs < n * N_POINTS  # both kinds were compared
    assert worst_error <= RTOL


# --- test 7: with the exact model the closed loop is the linear error dynamics of eq. (18) --------


@pytest.mark.parametrize("name", ARMS)
def test_closed_loop_error_follows_eq_18(arms, name):
    """Plant = controller = defaults, theta_d = 0.1 cos(pi t / 2) on every joint, gains of a
    different weight set on each joint, nonzero initial error; RK4 with dt = 1e-3 over 10 s of
    the generated closed_loop: each joint's error is expm(A_e t) e(0) with A_e = [[0, 1],
    [-K1, -K2]] (eq. (18)) at every step, to 1e-11 rad (rad/s for the rate): RK4's own error on
    these rates is ~1e-13."""
    model = arms[name]
    f = model.casadi_functions
    n = model.dof
    weights = np.array([(20.0, 20.0, 1.0), (5.0, 5.0, 10.0), (50.0, 1.0, 0.5)][:n])  # (Q1, Q2, R)
    K = np.asarray(f["lq_gains"](weights.T.ravel())).ravel()
    ref = np.tile([0.1, np.pi / 2, 0.0, 0.0], n)
    p = model.defaults
    e0 = np.concatenate([[0.05, -0.08, 0.03][:n], [0.2, 0.1, -0.3][:n]])
    x_ref0 = np.asarray(f["reference_sinusoid"](0.0, ref)[0]).ravel()

    def rate(x, t):
        x_ref, a_ref = f["reference_sinusoid"](t, ref)
        return f["closed_loop"](x, x_ref, a_ref, K, p, p)[0]

    dt, steps = 1e-3, 10_000
    trajectory = rk4_trajectory(rate, x_ref0 - e0, dt, steps)
    times = dt * np.arange(1, steps + 1)
    x_ref = np.asarray(f["reference_sinusoid"].map(steps)(times[None, :], ref)[0]).T
    error = x_ref - trajectory
    worst_error = 0.0
    for i in range(n):
        A_e = np.array([[0.0, 1.0], [-K[2 * i], -K[2 * i + 1]]])
        step = scipy.linalg.expm(A_e * dt)
        exact, e = [], e0[[i, n + i]]
        for _ in range(steps):
            e = step @ e
            exact.append(e)
        worst_error = max(worst_error, np.max(np.abs(error[:, [i, n + i]] - np.array(exact))))
    print(f"{name}: gains {K}, worst |e - expm(A_e t) e0| {worst_error:.2e}")
    assert worst_error <= 1e-11


# --- test 10: the equilibria q = pi k and the instability of each rest configuration -------------


def links_up(angles: tuple[int, ...]) -> int:
    """How many links point straight up in the configuration q = pi * angles."""
    return sum(np.cumsum(angles) % 2 == 1)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ARMS)
def test_equilibria_and_their_unstable_directions(arms, name, backend):
    """equilibrium(k) is q = pi k, qd = 0, and xdot(u = 0) vanishes there (to 1e-12 of g / L, the
    scale of the accelerations) for every k in {-3..3}^n, at defaults and random parameters.

    The linearisation (generated jacobian_x) at each of the 2^n configurations q in {0, pi}^n is
    A = [[0, I], [-M^-1 S, -M^-1 F]] with F = diag(b) and the stiffness S = T^T diag(g L_i mu_i
    cos phi_i) T (P = -g sum L_i mu_i cos phi_i, mu_i = m_i + .. + m_n, phi = T q with T the
    lower-triangular matrix of ones), checked to 1e-12. Its number of eigenvalues in the right
    half plane is the number of negative eigenvalues of S (Kelvin-Tait-Chetaev: M, F positive
    definite, S nonsingular), which by Sylvester's law of inertia is the number of links with
    cos phi_i = -1, i.e. pointing up: 0 hanging (0, 0), 2 fully inverted (pi, 0), 1 for (0, pi)
    (link 2 folded up) and 1 for (pi, pi) (link 1 up, link 2 folded back down).
    """
    n = dof_of(name)
    model = backend_of(arms, name, backend)
    rng = np.random.default_rng([10, n])
    params = np.vstack([defaults(n), random_parameters(rng, n, 4)])
    params[:, 2 * n : 3 * n] = np.maximum(params[:, 2 * n : 3 * n], 1e-3)  # F positive definite
    ks = np.array(list(itertools.product(range(-3, 4), repeat=n)), dtype=float)
    (x_eq,) = model.evaluate(backend, "equilibrium", ks)
    assert np.allclose(x_eq, np.hstack([np.pi * ks, np.zeros_like(ks)]), rtol=1e-15, atol=0)
    T = np.tril(np.ones((n, n)))
    counted: dict[tuple[int, ...], int] = {}
    for p in params:
        m, L, b, g = split(p[None, :], n)
        (xdot,) = model.evaluate(backend, "xdot", x_eq, np.zeros(n), p)
        rest = np.max(np.abs(xdot)) / (g[0] / np.min(L))
        assert rest <= RTOL, rest
        mu = np.cumsum(m[0, ::-1])[::-1]
        for angles in itertools.product((0, 1), repeat=n):
            (A,) = model.evaluate(
                backend, "jacobian_x", np.r_[np.pi * np.array(angles), np.zeros(n)], np.zeros(n), p
            )
            M = ref_mass_matrix(np.pi * np.array(angles, dtype=float)[None, :], p[None, :])[0]
            S = T.T @ np.diag(g[0] * L[0] * mu * np.cos(np.pi * (T @ angles))) @ T
            expected = np.block(
                [[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, S), -np.linalg.solve(M, np.diag(b[0]))]]
            )
            assert worst(A[None], expected[None], largest(expected[None])) <= RTOL
            eigenvalues = np.linalg.eigvals(A)
            assert np.min(np.abs(eigenvalues.real)) > 1e-6 * np.max(np.abs(eigenvalues))  # hyperbolic
            unstable = int(np.sum(eigenvalues.real > 0))
            assert unstable == links_up(angles), (angles, eigenvalues)
            counted[angles] = unstable
    print(f"{name} [{backend}]: unstable directions {counted}")
    if n == 2:
        assert counted == {(0, 0): 0, (1, 0): 2, (0, 1): 1, (1, 1): 1}


# --- tests 1, 2, 8: the symbolic derivation of the arms -------------------------------------------


@pytest.fixture(scope="module")
def arm2_dynamics():
    return euler_lagrange(planar_arm(2))


def test_arm2_equations_of_motion_equal_lagranges_method(arm2_dynamics):
    """Test 1: sympy.physics.mechanics' LagrangesMethod on the same chain built from frames:
    frame A turns by q1 about N.z, frame B by q2 about A.z (relative angles); the masses hang at
    -L1 A.y and -L2 B.y from their joints (zero = straight down). Gravity enters as forces on
    the particles (not as a potential, as derive does), and each joint's torque minus its
    friction acts on the outer link and, as a reaction, on the inner one. tau = M qdd + h from
    derive must equal LagrangesMethod's M qdd - forcing + tau: simplify(difference) == 0."""
    from sympy.physics import mechanics as me

    model = arm2_dynamics.model
    m1, m2, L1, L2, b1, b2, g = model.parameter_symbols
    tau1, tau2 = model.inputs
    q1, q2 = me.dynamicsymbols("q1 q2")
    q1d, q2d = me.dynamicsymbols("q1 q2", 1)
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (q1, N.z))
    B = A.orientnew("B", "Axis", (q2, A.z))
    origin = me.Point("O")
    origin.set_vel(N, 0)
    P1 = origin.locatenew("P1", -L1 * A.y)
    P1.v2pt_theory(origin, N, A)
    P2 = P1.locatenew("P2", -L2 * B.y)
    P2.v2pt_theory(P1, N, B)
    particles = (me.Particle("mass1", P1, m1), me.Particle("mass2", P2, m2))
    joint1, joint2 = tau1 - b1 * q1d, tau2 - b2 * q2d
    loads = [
        (P1, -m1 * g * N.y),
        (P2, -m2 * g * N.y),
        (A, (joint1 - joint2) * N.z),
        (B, joint2 * N.z),
    ]
    method = me.LagrangesMethod(me.Lagrangian(N, *particles), [q1, q2], forcelist=loads, frame=N)
    method.form_lagranges_equations()

    t = me.dynamicsymbols._t
    renames = {}
    for order in (2, 1, 0):  # the highest derivatives first, so that q1 does not replace inside q1''
        for function, c in zip((q1, q2), model.coordinates):
            renames[function.diff(t, order) if order else function] = (c.q, c.qd, c.qdd)[order]

    def plain(expr: sp.Matrix) -> sp.Matrix:
        for old, new in renames.items():
            expr = expr.subs(old, new)
        return expr

    mass_matrix, forcing = plain(method.mass_matrix), plain(method.forcing)
    assert mass_matrix.free_symbols <= {m1, m2, L1, L2, model.q[1]}
    assert (mass_matrix - arm2_dynamics.mass_matrix).applyfunc(sp.simplify) == sp.zeros(2, 2)
    theirs = mass_matrix * model.qdd - forcing + sp.Matrix(model.inputs)
    assert (theirs - arm2_dynamics.generalised_forces).applyfunc(sp.simplify) == sp.zeros(2, 1)


def test_one_link_arm_is_the_papers_pendulum():
    """Test 2: planar_arm(1), its symbols renamed by role, has the pendulum's M, h, K and P."""
    arm, paper = euler_lagrange(planar_arm(1)), euler_lagrange(pendulum.MODEL)
    by_name = {
        s.name: s for s in (*arm.model.parameter_symbols, *arm.model.inputs, *arm.state, *arm.model.qdd)
    }
    role = {
        "m1": pendulum.m,
        "L1": pendulum.L,
        "b1": pendulum.b,
        "g": pendulum.g,
        "q1": pendulum.theta,
        "dq1": pendulum.dtheta,
        "ddq1": pendulum.ddtheta,
        "tau1": pendulum.tau,
    }
    rename = {by_name[name]: symbol for name, symbol in role.items()}
    for ours, theirs in [
        (arm.mass_matrix, paper.mass_matrix),
        (arm.bias, paper.bias),
        (arm.generalised_forces, paper.generalised_forces),
        (sp.Matrix([arm.kinetic, arm.potential]), sp.Matrix([paper.kinetic, paper.potential])),
        (arm.drift, paper.drift),
        (arm.input_field, paper.input_field),
    ]:
        renamed = ours.xreplace(rename)
        assert renamed.free_symbols <= theirs.free_symbols | {pendulum.theta, pendulum.dtheta}
        assert (renamed - theirs).applyfunc(sp.simplify) == sp.zeros(*theirs.shape)


def test_underactuated_acrobot_derives_but_computed_torque_refuses(arm2_dynamics):
    """Test 8: arm2's geometry driven at the elbow only (input map [[0], [1]]): the equations of
    motion are arm2's, M qdd + h = B tau2; computed torque refuses at eq. (12), naming rank 1,
    and derive_all skips that stage (the dynamics and linearisation only)."""
    arm2 = arm2_dynamics.model
    tau2 = arm2.inputs[1]
    # designs=None: the default for its actuation, none (arm2 itself declares computed torque)
    acrobot = replace(
        arm2,
        name="acrobot",
        inputs=(tau2,),
        input_units=("N*m",),
        input_map=sp.Matrix([[0], [1]]),
        designs=None,
    )
    dyn = euler_lagrange(acrobot)
    assert (dyn.mass_matrix - arm2_dynamics.mass_matrix).applyfunc(sp.simplify) == sp.zeros(2, 2)
    assert (dyn.bias - arm2_dynamics.bias).applyfunc(sp.simplify) == sp.zeros(2, 1)
    assert dyn.input_map * dyn.inputs == sp.Matrix([0, tau2])
    assert derive_all(acrobot).computed_torque is None
    # declared all the same, the design refuses before deriving anything
    with pytest.raises(DerivationError, match="acrobot: the computed-torque design needs one independent"):
        derive_all(replace(acrobot, designs=("computed_torque",)))
    with pytest.raises(DerivationError, match=r"eq\. \(12\)") as raised:
        control.computed_torque(dyn, sp.Matrix(sp.symbols("v1 v2", real=True)))
    message = str(raised.value)
    print(message)
    assert "rank 1" in message
    assert "2x1" in message
