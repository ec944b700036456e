"""The symbolic derivation, checked by independent routes.

- the equation of motion against sympy.physics.mechanics (LagrangesMethod, particle + forces);
- the LQ gains against scipy's Riccati solver and the Riccati residual;
- each claim of the paper: a changed coefficient makes derive fail, naming the equation.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import sympy as sp
from sympy.physics.mechanics import (
    LagrangesMethod,
    Lagrangian,
    Particle,
    Point,
    ReferenceFrame,
    dynamicsymbols,
)

import pendulum
from derive import SYMPY_VERSION
from derive.analysis import classify
from derive.model import Claim
from derive.models.pendulum import MODEL
from derive.pipeline import derive_all
from derive.sections import claim_failures


@pytest.fixture(scope="module")
def derivation():
    return derive_all(MODEL)


def test_equation_of_motion_matches_lagranges_method(derivation):
    """An independent route: a particle on a rod in a frame, friction and the input as a force."""
    m, L, g, b = (p.symbol for p in MODEL.parameters)
    tau = MODEL.inputs[0]
    q = dynamicsymbols("q")
    N = ReferenceFrame("N")
    pivot = Point("O")
    pivot.set_vel(N, 0)
    P = pivot.locatenew("P", L * sp.sin(q) * N.x - L * sp.cos(q) * N.y)
    P.set_vel(N, P.pos_from(pivot).dt(N))
    bob = Particle("bob", P, m)
    bob.potential_energy = m * g * (L + P.pos_from(pivot).dot(N.y))  # height above the lowest point
    # The input torque and the friction torque about O act on the bob as a tangential force.
    tangent = sp.cos(q) * N.x + sp.sin(q) * N.y
    force = (tau - b * q.diff()) / L * tangent
    lm = LagrangesMethod(Lagrangian(N, bob), [q], forcelist=[(P, force)], frame=N)
    eom = sp.simplify(lm.form_lagranges_equations()[0])
    expected_tau = sp.solve(eom, tau)[0]

    dyn = derivation.dynamics
    c = MODEL.coordinates[0]
    t = dynamicsymbols._t
    plain = {q.diff(t, 2): c.qdd, q.diff(t): c.qd, q: c.q}
    expected = expected_tau.subs(plain)
    derived = (dyn.input_map.inv() * dyn.generalised_forces)[0]
    assert sp.simplify(expected - derived) == 0
    # the mass matrix and forcing of the same route give f(x) and g(x) (eq. 7)
    accel = sp.solve(eom, q.diff(t, 2))[0].subs(plain)
    state_space = dyn.xdot[1]
    assert sp.simplify(accel - state_space) == 0


def test_euler_lagrange_parts(derivation):
    m, L, g, b = (p.symbol for p in MODEL.parameters)
    c = MODEL.coordinates[0]
    dyn = derivation.dynamics
    assert dyn.mass_matrix == sp.Matrix([[m * L**2]])
    assert dyn.coriolis == sp.Matrix([[0]])
    assert sp.simplify(dyn.gravity[0] - m * g * L * sp.sin(c.q)) == 0
    assert dyn.friction == sp.Matrix([[b * c.qd]])


def test_brunovsky_form_and_controllability(derivation):
    ct = derivation.computed_torque
    assert sp.Matrix([[0, 1], [0, 0]]) == ct.A and sp.Matrix([0, 1]) == ct.B
    assert derivation.controllability == sp.Matrix([[0, 1], [1, 0]])
    assert derivation.controllability.rank() == 2


@pytest.mark.parametrize(
    ("Q1", "Q2", "R", "paper_K"),
    [(20.0, 20.0, 1.0, (4.4721, 5.3800)), (5.0, 5.0, 10.0, (0.7071, 1.3836))],
)
def test_lq_gains_paper_sets_riccati_and_scipy(Q1, Q2, R, paper_K):
    K = pendulum.lq_gains(Q1, Q2, R)
    assert np.round(K, 4).tolist() == list(paper_K)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q, Rm = np.diag([Q1, Q2]), np.array([[R]])
    P = scipy.linalg.solve_continuous_are(A, B, Q, Rm)
    assert np.allclose(K, (np.linalg.solve(Rm, B.T @ P)).ravel(), rtol=1e-12, atol=0)
    # the Riccati residual of the P that our K implies (P = [[K1 K2 R, K1 R], [K1 R, K2 R]])
    K1, K2 = K
    ours = np.array([[K1 * K2 * R, K1 * R], [K1 * R, K2 * R]])
    residual = A.T @ ours + ours @ A - ours @ B @ np.linalg.solve(Rm, B.T) @ ours + Q
    assert np.abs(residual).max() <= 1e-12 * max(Q1, Q2, 1.0)


def test_paper_gain_sets_eigen_classes():
    set1 = pendulum.closed_loop_eigenvalues(pendulum.lq_gains(20, 20, 1))
    set2 = pendulum.closed_loop_eigenvalues(pendulum.lq_gains(5, 5, 10))
    assert pendulum.eigen_class(set1) == "real distinct" and np.all(set1.real < 0)
    assert pendulum.eigen_class(set2) == "complex" and np.all(set2.real < 0)


def test_paper_equilibria_classes_and_eigenvalues():
    rest, upright = pendulum.equilibria(ks=[0, 1])
    assert rest.kind == "stable spiral"
    assert np.round(sorted(rest.eigenvalues, key=lambda e: e.imag), 3).tolist() == [
        -1.111 - 8.010j,
        -1.111 + 8.010j,
    ]
    assert upright.kind == "saddle" and upright.theta == pytest.approx(np.pi, rel=1e-15)
    assert np.round(sorted(e.real for e in upright.eigenvalues), 3).tolist() == [-9.274, 7.052]


def test_symbolic_and_numeric_classification_agree(derivation):
    """derive classifies with exact arithmetic; the runtime with floats: same answers."""
    cases = [(-2, 65), (-2, -65), (-2, 0.5), (2, 65), (2, 0.5), (0, 3), (-2, 1), (1, 0)]
    for T, D in cases:
        exact = classify(sp.nsimplify(T), sp.nsimplify(D))
        assert exact == pendulum.classify(float(T), float(D)), (T, D)


def _with_claim(equation: str, expected: sp.Basic):
    claims = tuple(
        dataclasses.replace(c, expected=expected) if c.equation == equation else c for c in MODEL.claims
    )
    return dataclasses.replace(MODEL, claims=claims)


@pytest.mark.parametrize(
    ("equation", "wrong"),
    [
        ("5", lambda m, L, g, b, th, dth, ddth: m * L**2 * ddth + 2 * b * dth + m * g * L * sp.sin(th)),
        ("4", lambda m, L, g, b, th, dth, ddth: m * g * L * (1 + sp.cos(th))),  # the paper's misprint
        ("9", lambda m, L, g, b, th, dth, ddth: sp.Matrix([[0, 1], [g / L * sp.cos(th), -b / (m * L**2)]])),
    ],
)
def test_a_wrong_claim_fails_naming_the_equation(equation, wrong):
    m, L, g, b = (p.symbol for p in MODEL.parameters)
    c = MODEL.coordinates[0]
    failures = claim_failures(derive_all(_with_claim(equation, wrong(m, L, g, b, c.q, c.qd, c.qdd))))
    assert len(failures) == 1 and failures[0].startswith(f"eq. ({equation}):")


def test_the_papers_claims_all_hold(derivation):
    assert claim_failures(derivation) == []


def test_a_changed_model_fails_against_the_paper():
    """Friction 2b instead of b in the model: eq. (5) and what follows no longer hold."""
    c = MODEL.coordinates[0]
    b = MODEL.parameters[3].symbol
    changed = dataclasses.replace(MODEL, dissipation=b * c.qd**2)
    failures = claim_failures(derive_all(changed))
    labels = [f.split(":")[0] for f in failures]
    assert labels[:3] == ["eq. (5)", "eq. (7.f)", "eq. (9)"] and "eq. (16)" not in labels


def test_wrong_gain_claim_fails_eq16():
    Q1, R = sp.symbols("Q1 R", positive=True)
    Q2 = sp.Symbol("Q2")
    wrong = sp.Matrix([[sp.sqrt(Q1 / R), sp.sqrt(sp.sqrt(Q1 / R) + Q2 / R)]])
    assert [f.split(":")[0] for f in claim_failures(derive_all(_with_claim("16", wrong)))] == ["eq. (16)"]


def test_a_claim_with_no_derived_result_is_reported():
    extra = dataclasses.replace(MODEL, claims=(*MODEL.claims, Claim("99", "nothing", sp.S.Zero)))
    assert claim_failures(derive_all(extra)) == ["eq. (99): nothing: nothing derived carries this label"]


def test_sympy_is_the_pinned_release():
    import tomllib

    pyproject = tomllib.loads((Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())
    assert f"sympy=={SYMPY_VERSION}" in pyproject["project"]["optional-dependencies"]["derive"]
    assert sp.__version__ == SYMPY_VERSION


def test_claims_cover_the_papers_equations():
    assert {c.equation.split(".")[0] for c in MODEL.claims} >= {
        "1",
        "2",
        "3",
        "4",
        "5",
        "7",
        "8",
        "9",
        "10",
        "11",
        "12",
        "13",
        "14",
        "16",
        "18",
        "19",
    }
    assert all(isinstance(c, Claim) for c in MODEL.claims)


def test_a_single_equilibrium_is_a_list_of_one():
    (rest,) = pendulum.equilibria(ks=[0])
    assert rest.kind == "stable spiral" and rest.theta == 0.0


def test_eigenvalues_text_takes_complex_numbers_or_rows():
    assert pendulum.eigenvalues_text([-1 + 2j, -1 - 2j]) == "-1.0000 + 2.0000j, -1.0000 - 2.0000j"
    assert pendulum.eigenvalues_text([[7.05189, 0.0], [-9.27411, -0.0]]) == "7.0519, -9.2741"
