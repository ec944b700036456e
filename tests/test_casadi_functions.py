"""The public CasADi functions and the integrators built from them (issue 9, item 1)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import pendulum
from pendulum.core.casadi_functions import CasadiModel, casadi_model

# the models the paper's computed-torque LQ applies to (not the underactuated acrobot, pendubot)
COMPUTED_TORQUE_MODELS = [n for n in pendulum.mechanisms() if not pendulum.mechanism(n).unactuated_joints]

DT = 1e-3


def _loop(name: str) -> tuple[pendulum.Mechanism, dict[str, float], np.ndarray, np.ndarray, np.ndarray]:
    """A mismatched closed loop: the plant's first parameter 20 % off the controller's model."""
    mech = pendulum.mechanism(name)
    n = mech.dof
    K = mech.lq_gains(np.linspace(5, 20, n), np.linspace(20, 5, n), np.linspace(1, 10, n))
    x0 = np.r_[np.linspace(-0.2, 0.3, n), np.linspace(0.5, -0.5, n)]
    first = mech.parameter_names[0]
    plant = {first: 1.2 * mech.defaults[first]}
    ref = np.tile(pendulum.PAPER_REFERENCE.as_array(), n)
    return mech, plant, K, x0, ref


@pytest.mark.parametrize("name", COMPUTED_TORQUE_MODELS)
@pytest.mark.parametrize(("steps", "tolerance"), [(1, 1e-14), (1000, 1e-13)])
def test_rollout_is_the_c_drivers_rk4(name: str, steps: int, tolerance: float) -> None:
    """The C driver records x and u at k dt; the rollout gives the same columns. Measured: 0 to
    6e-17 after one step, <= 1.1e-15 after 1000 (the C uses the prepared functions and libmvec)."""
    mech, plant, K, x0, ref = _loop(name)
    run = mech.simulate(x0, K=K, plant=plant, t_final=steps * DT, dt=DT, record_every=1)
    x, u = casadi_model(name).rollout(DT, steps)(x0, 0.0, K.ravel(), mech.params(plant), mech.params(), ref)
    assert x.shape == (2 * mech.dof, steps + 1) and u.shape == (mech.dof, steps + 1)
    assert np.max(np.abs(np.array(x).T - np.c_[run.q, run.qd])) <= tolerance
    assert np.max(np.abs(np.array(u).T - run.tau)) <= tolerance
    # the loop moved: a comparison of two resting states would prove nothing
    assert np.max(np.abs(np.array(x)[:, -1] - x0)) > 1e-4 * steps


@pytest.mark.parametrize("name", ["pendulum", "arm2"])
def test_rollout_equals_repeated_steps(name: str) -> None:
    mech, plant, K, x0, ref = _loop(name)
    pp, pc = mech.params(plant), mech.params()
    model = casadi_model(name)
    step = model.rk4_step(DT)
    x_roll, u_roll = model.rollout(DT, 50)(x0, 0.0, K.ravel(), pp, pc, ref)
    x = ca.DM(x0)
    for k in range(50):
        assert np.array_equal(np.array(x_roll[:, k]), np.array(x))
        x, u = step(x, k * DT, K.ravel(), pp, pc, ref)
        assert np.array_equal(np.array(u_roll[:, k]), np.array(u))
    assert np.array_equal(np.array(x_roll[:, 50]), np.array(x))


def test_functions_take_sx_mx_and_named_arguments() -> None:
    model = pendulum.mechanism("pendulum").casadi
    assert model is casadi_model("pendulum") and isinstance(model, CasadiModel)
    assert model["xdot"] is model.functions["xdot"]
    p = pendulum.mechanism("pendulum").params()
    # named inputs and outputs, on DM
    out = model["xdot"](x=[0.3, 0.1], u=0.02, p=p)
    m, L, g, b = p
    expected = [0.1, -g / L * math.sin(0.3) - b / (m * L**2) * 0.1 + 0.02 / (m * L**2)]  # eq. (7)
    assert np.allclose(np.array(out["xdot"]).ravel(), expected, rtol=1e-15, atol=0)
    # symbolic: SX gives an expression, differentiable by CasADi
    x = ca.SX.sym("x", 2)
    A = ca.Function("A", [x], [ca.jacobian(model["xdot"](x, 0, p), x)])(ca.DM([0.3, 0.1]))
    jacobian = model["jacobian_x"](x=[0.3, 0.1], u=0, p=p)["A"]
    assert np.allclose(np.array(A), np.array(jacobian), rtol=1e-15, atol=1e-15)
    # MX: the steps too
    xm, um = ca.MX.sym("x", 2), ca.MX.sym("u")
    F = model.open_loop_step(0.03, substeps=3)
    G = ca.Function("G", [xm, um], [F(x=xm, u=um, p=p)["x_next"]])
    assert np.array_equal(np.array(G([0.3, 0.1], 0.02)), np.array(F([0.3, 0.1], 0.02, p)))


def test_open_loop_step_substeps_are_repeated_steps() -> None:
    model = casadi_model("arm2")
    p = pendulum.mechanism("arm2").params()
    x, u = ca.DM([0.1, -0.2, 0.3, 0.0]), ca.DM([0.05, -0.01])
    once = model.open_loop_step(0.01)
    twice = once(once(x, u, p), u, p)
    assert np.array_equal(np.array(model.open_loop_step(0.02, substeps=2)(x, u, p)), np.array(twice))
    # and RK4 converges to the flow at fourth order: halving h divides the error by ~16
    # (measured 16.8 and 16.4 for 10 -> 20 -> 40 sub-steps over 0.1 s)
    fine, reference = x, model.open_loop_step(0.01, substeps=100)
    for _ in range(10):
        fine = reference(fine, u, p)
    errors = [float(ca.norm_inf(model.open_loop_step(0.1, substeps=s)(x, u, p) - fine)) for s in (10, 20, 40)]
    assert 15 < errors[0] / errors[1] < 18 and 15 < errors[1] / errors[2] < 18


def test_open_loop_step_rests_at_the_upright_equilibrium() -> None:
    """u held at 0 from rest at the upright equilibrium stays there (eq. (8))."""
    model = casadi_model("pendulum")
    p = pendulum.mechanism("pendulum").params()
    x = model.open_loop_step(0.05, 10)([math.pi, 0.0], 0.0, p)
    assert np.max(np.abs(np.array(x).ravel() - [math.pi, 0.0])) <= 1e-14


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.inf, math.nan, "0.1", None])
def test_bad_time_steps_are_refused(dt: object) -> None:
    model = casadi_model("pendulum")
    for build in (model.rk4_step, model.open_loop_step, lambda d: model.rollout(d, 10)):
        with pytest.raises(ValueError, match="dt"):
            build(dt)  # type: ignore[arg-type]


@pytest.mark.parametrize("n_steps", [0, -1, 1.5, True, 10**7])
def test_bad_step_counts_are_refused(n_steps: object) -> None:
    with pytest.raises(ValueError, match="n_steps"):
        casadi_model("pendulum").rollout(1e-3, n_steps)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="substeps"):
        casadi_model("pendulum").open_loop_step(1e-3, n_steps)  # type: ignore[arg-type]


def test_unknown_names_are_key_errors_listing_the_known_ones() -> None:
    with pytest.raises(KeyError, match="mechanism must be one of"):
        casadi_model("arm9")
    with pytest.raises(KeyError, match="mechanism must be one of"):
        casadi_model(["pendulum"])  # type: ignore[arg-type]
    with pytest.raises(KeyError) as error:
        casadi_model("pendulum")["xdott"]
    known = sorted(casadi_model("pendulum").functions)
    assert str(error.value) == f"function must be one of {known}, got 'xdott'"
    with pytest.raises(KeyError, match="function must be one of"):
        pendulum.mechanism("arm2").casadi["nope"]


def test_steps_are_built_once() -> None:
    model = casadi_model("pendulum")
    assert model.rk4_step(1e-3) is model.rk4_step(1e-3)
    assert model.rollout(1e-3, 7) is model.rollout(1e-3, 7)
    assert model.open_loop_step(1e-2, 2) is not model.open_loop_step(1e-2, 3)
