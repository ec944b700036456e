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


def test_model_lq_gains_applies_the_weight_rules():
    m = pendulum.model("c")
    with pytest.raises(ValueError, match="weights: Q1 must be > 0, got -1.0"):
        m.lq_gains([-1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="weights: R must be > 0, got 0.0"):
        m.lq_gains([[1.0, 1.0, 1.0], [1.0, 1.0, 0.0]])


def test_lq_gains_keeps_the_range_of_eq16():
    """K2 = sqrt(2 K1 + Q2/R) stays finite where the Riccati form sqrt(Q2 R + 2 R^1.5 sqrt(Q1))/R
    would overflow."""
    assert pendulum.lq_gains(1.0, 1e160, 1e160).tolist() == pytest.approx([1e-80, 1.0], rel=1e-15)
    assert pendulum.lq_gains(20.0, 20.0, 1e250)[1] == pytest.approx(np.sqrt(2 * np.sqrt(20e-250) + 20e-250))


def test_an_overflowing_result_is_an_error_not_nan():
    with pytest.raises(ValueError, match="trace_det: the result is not finite"):
        pendulum.model().trace_det([0.0, 0.0], [1e-200, 1e-200, 9.81, 1e200])


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (("4", "5"), "K must be an array of real numbers, got <U1 entries"),
        ((4 + 1j, 5), "K must be an array of real numbers, got complex128 entries"),
        ((True, False), "K must be an array of real numbers, got bool entries"),
    ],
)
def test_gains_must_be_real_numbers(value, message):
    with pytest.raises(ValueError, match=message):
        pendulum.Controller(value)


def test_classify_and_eigen_class_refuse_what_they_cannot_classify():
    with pytest.raises(ValueError, match="trace must be finite"):
        pendulum.classify(math.nan, 1.0)
    with pytest.raises(ValueError, match="eigenvalues must be a finite pair"):
        pendulum.eigen_class([])


def test_a_stale_extension_is_refused(monkeypatch):
    """Metadata from one derive and C compiled from another must not be mixed."""
    from pendulum import backends

    monkeypatch.setattr(backends, "MODEL_ID", -1)
    backends.native.cache_clear()
    try:
        with pytest.raises(ImportError, match="rebuild it with `make`"):
            backends.native()
    finally:
        monkeypatch.undo()
        backends.native.cache_clear()
    assert backends.native()[1] is not None


def test_build_info_reports_the_compiled_features():
    from pendulum._engine import build_info

    info = build_info()
    assert set(info) == {"vector_math", "native_isa", "lanes"} and info["lanes"] in (1, 2, 4, 8)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: pendulum.equilibria(ks=["a"]), "ks must be an array of real numbers"),
        (lambda: pendulum.equilibria(ks=[0.5]), "ks must be a non-empty 1-D sequence of integers"),
        (lambda: pendulum.equilibria(ks=[]), "ks must be a non-empty 1-D sequence of integers"),
        (lambda: pendulum.phase_portrait(n=2.5), "n must be an integer"),
        (
            lambda: pendulum.phase_portrait(theta_range=("a", "b")),
            "theta_range must be an array of real numbers",
        ),
        (lambda: pendulum.phase_portrait(omega_range=(1.0, -1.0)), r"omega_range must be \(low, high\)"),
    ],
)
def test_analysis_inputs_are_validated(call, message):
    with pytest.raises(ValueError, match=message):
        call()
