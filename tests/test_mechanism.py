"""pendulum.mechanism: one API over every generated model, driven by its metadata alone."""

from __future__ import annotations

import numpy as np
import pytest

import pendulum
from pendulum import _generated

MODELS = ["pendulum", "arm2", "arm3"]


def test_mechanisms_lists_every_generated_model() -> None:
    # the installed models, and beside them only what load_mechanism registered in this process (a
    # user-model test may have run first in this worker)
    installed = ["acrobot", "arm2", "arm3", "double_pendulum", "pendubot", "pendulum"]
    assert _generated.installed() == installed
    listed = pendulum.mechanisms()
    assert listed == sorted({*installed, *(m for m in listed if _generated.loaded(m) is not None)})
    arm = pendulum.mechanism("arm2")
    assert arm.parameter_names == ("m1", "m2", "L1", "L2", "b1", "b2", "g")
    assert arm.defaults == {"m1": 0.1, "m2": 0.1, "L1": 0.15, "L2": 0.15, "b1": 5e-3, "b2": 5e-3, "g": 9.81}
    assert arm.state_names == ("q1", "q2", "dq1", "dq2") and arm.input_names == ("tau1", "tau2")


@pytest.mark.parametrize("name", MODELS)
def test_backends_agree_and_dynamics_invert(name: str) -> None:
    """C and CasADi to 1e-12 of the largest term; inverse(forward(tau)) = tau to 1e-12."""
    rng = np.random.default_rng(8)
    c, ca = pendulum.mechanism(name, "c"), pendulum.mechanism(name, "casadi")
    n = c.dof
    q, qd = rng.uniform(-6, 6, (500, n)), rng.uniform(-10, 10, (500, n))
    tau = rng.normal(0, 0.05, (500, n))
    params = {p: v * np.exp(rng.uniform(-0.5, 0.5, 500)) for p, v in c.defaults.items()}
    qdd = c.forward_dynamics(q, qd, tau, params)
    scale = np.abs(qdd).max(axis=-1, keepdims=True) + 1.0
    assert np.max(np.abs(ca.forward_dynamics(q, qd, tau, params) - qdd) / scale) <= 1e-12
    back = c.inverse_dynamics(q, qd, qdd, params)
    assert np.max(np.abs(back - tau)) <= 1e-12 * max(1.0, float(np.abs(tau).max()))
    M = c.mass_matrix(q, params)
    assert M.shape == (500, n, n) and np.array_equal(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.allclose(ca.energy(q, qd, params), c.energy(q, qd, params), rtol=1e-12, atol=1e-15)


def test_the_pendulum_mechanism_is_the_papers_model() -> None:
    """Through the generic API the pendulum gives what the paper's API gives."""
    mech, model = pendulum.mechanism("pendulum"), pendulum.model()
    x = np.array([[0.3, -1.2], [2.0, 0.5]])
    qdd = mech.forward_dynamics(x[:, :1], x[:, 1:], [[0.01], [0.0]])
    assert np.allclose(qdd[:, 0], model.xdot(x, [0.01, 0.0])[:, 1], rtol=1e-15, atol=0)
    assert np.array_equal(mech.lq_gains(20, 20, 1)[0], pendulum.lq_gains(20, 20, 1))
    kinds = [e.kind for e in mech.equilibria()]
    assert kinds == ["stable", "unstable (1 unstable direction)"]


def test_equilibria_count_the_links_pointing_up() -> None:
    """At q in {0, pi}^2 the unstable directions are the links pointing straight up (the absolute
    angle of link i is q1 + .. + qi): (0, 0) none, (0, pi) one, (pi, 0) two, (pi, pi) one."""
    found = {e.q: e.unstable_directions for e in pendulum.mechanism("arm2").equilibria()}
    pi = np.pi
    assert found == {(0.0, 0.0): 0, (0.0, pi): 1, (pi, 0.0): 2, (pi, pi): 1}


def test_per_joint_gains_are_eq_16_for_each_joint() -> None:
    K = pendulum.mechanism("arm3").lq_gains([20, 5, 1], [20, 5, 0], [1, 10, 1])
    expected = np.array(
        [pendulum.lq_gains(20, 20, 1), pendulum.lq_gains(5, 5, 10), pendulum.lq_gains(1, 0, 1)]
    )
    assert K.shape == (3, 2) and np.allclose(K, expected, rtol=1e-15, atol=0)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: pendulum.mechanism("arm2", "fortran"), "backend must be one of"),
        (lambda: pendulum.mechanism("arm2").lq_gains(np.eye(2), [1, 1], [1, 1]), "not a matrix"),
        (lambda: pendulum.mechanism("arm2").lq_gains([1, 1, 1], [1, 1], [1, 1]), "Q1 must be a scalar or 2"),
        (lambda: pendulum.mechanism("arm2").lq_gains([0, 1], [1, 1], [1, 1]), "Q1 must be > 0"),
        (lambda: pendulum.mechanism("arm2").mass_matrix([0, 0], {"m3": 1.0}), "has no parameters ['m3']"),
        (lambda: pendulum.mechanism("arm2").mass_matrix([0, 0], {"m1": -1.0}), "m1 must be > 0"),
        (lambda: pendulum.mechanism("arm2").mass_matrix([0, 0], {"g": np.nan}), "g must be finite"),
        (lambda: pendulum.mechanism("arm2").mass_matrix([0, 0], [0.1] * 7), "must be a mapping"),
        (lambda: pendulum.mechanism("arm2").mass_matrix([0, 0, 0]), "q must have last dimension 2"),
        (
            lambda: pendulum.mechanism("arm2").forward_dynamics([0, 0], np.zeros((3, 2)), np.zeros((4, 2))),
            "broadcast",
        ),
    ],
)
def test_bad_input_names_the_argument(call, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        call()


@pytest.mark.parametrize("name", ["arm9", ["arm2"]])
def test_an_unknown_mechanism_is_a_key_error_listing_the_models(name: object) -> None:
    with pytest.raises(KeyError) as error:
        pendulum.mechanism(name)  # type: ignore[arg-type]
    assert not isinstance(error.value, ValueError)
    # readable: not the quoted repr a plain KeyError's str() gives
    assert str(error.value) == f"mechanism must be one of {pendulum.mechanisms()}, got {name!r}"
