"""Every rule of the public inputs has a test that the error names the argument and the rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pendulum
from pendulum import PendulumParams


def test_params_defaults_are_the_papers():
    p = PendulumParams()
    assert (p.m, p.L, p.g, p.b) == (0.1, 0.15, 9.81, 5e-3)
    assert p.as_array().tolist() == [0.1, 0.15, 9.81, 5e-3]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("m", 0.0, "m must be > 0"),
        ("m", -1.0, "m must be > 0"),
        ("L", 0.0, "L must be > 0"),
        ("g", -9.81, "g must be > 0"),
        ("b", -1e-3, "b must be >= 0"),
        ("m", math.nan, "m must be finite"),
        ("L", math.inf, "L must be finite"),
        ("g", "9.81", "g must be a real number"),
        ("b", True, "b must be a real number"),
    ],
)
def test_params_rules(field, value, message):
    with pytest.raises(ValueError, match=message):
        PendulumParams(**{field: value})


def test_params_zero_friction_is_allowed():
    assert PendulumParams(b=0).b == 0.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((20, 20, 0), "R must be > 0"),
        ((20, 20, -1), "R must be > 0"),
        ((0, 20, 1), "Q1 must be > 0"),
        ((-1, 20, 1), "Q1 must be > 0"),
        ((20, -1, 1), "Q2 must be >= 0"),
        ((math.nan, 20, 1), "Q1 must be finite"),
        ((20, math.inf, 1), "Q2 must be finite"),
        ((20, 20, None), "R must be a real number"),
    ],
)
def test_lq_gains_rules(args, message):
    with pytest.raises(ValueError, match=message):
        pendulum.lq_gains(*args)


def test_lq_gains_q2_zero_is_allowed():
    K = pendulum.lq_gains(4.0, 0.0, 1.0)
    assert K.tolist() == [2.0, 2.0]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda m: m.xdot([0.0], 0.0), "x must have last dimension 2"),
        (lambda m: m.xdot([0.0, np.nan], 0.0), "x must be finite"),
        (lambda m: m.xdot([0.0, 0.0], 0.0, [0.1, 0.0, 9.81, 0.0]), "L must be > 0"),
        (lambda m: m.xdot([0.0, 0.0], 0.0, [0.1, 0.15, 9.81, -1.0]), "b must be >= 0"),
        (lambda m: m.tracking_control([0, 0], [0, 0], 0, [0.0, 1.0]), "K1 and K2 must be > 0"),
        (lambda m: m.equilibrium(0.5), "k must be an integer"),
        (lambda m: m.xdot("abc", 0.0), "x must be an array of real numbers"),
    ],
)
def test_model_inputs_are_validated_before_c(call, message):
    with pytest.raises(ValueError, match=message):
        call(pendulum.model("c"))


def test_controller_rules():
    with pytest.raises(ValueError, match="K1 and K2 must be > 0"):
        pendulum.Controller((0.0, 1.0))
    with pytest.raises(ValueError, match="K must have last dimension 2"):
        pendulum.Controller((1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match=r"K must be \[K1, K2\]"):
        pendulum.Controller([[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="params must be a PendulumParams"):
        pendulum.Controller((1.0, 1.0), params=(0.1, 0.15, 9.81, 0.005))


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend must be 'c' or 'casadi'"):
        pendulum.Model("fortran")
