"""Every rule of the public inputs has a test that the error names the argument and the rule."""

from __future__ import annotations

import math
from decimal import Decimal
from fractions import Fraction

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
    from pendulum.core import backends

    monkeypatch.setattr(backends.metadata("pendulum"), "MODEL_ID", -1)
    backends.native.cache_clear()
    try:
        with pytest.raises(ImportError, match="rebuild it with `make`"):
            backends.native("pendulum")
    finally:
        monkeypatch.undo()
        backends.native.cache_clear()
    assert backends.native("pendulum")[1] is not None


def test_build_info_reports_the_compiled_features():
    from pendulum.core._engine import build_info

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
        (lambda: pendulum.phase_portrait(dtheta_range=(1.0, -1.0)), r"dtheta_range must be \(low, high\)"),
    ],
)
def test_analysis_inputs_are_validated(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ----------------------------------------------------------------------------- issue 7: hardening


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        (10**400, "an integer of about 10^400"),
        (-(10**5000), "an integer of about -10^5000"),  # str() of it would itself raise
        (Fraction(10**400, 3), "Fraction("),
        (Decimal("1e400"), "Decimal('1E+400')"),
    ],
    ids=["int", "int-5000-digits", "fraction", "decimal"],
)
def test_huge_numbers_are_a_value_error_naming_the_argument(value, shown):
    """Issue 7.5: PendulumParams(m=10**400) raised OverflowError from float()."""
    with pytest.raises(ValueError, match=r"^m must be finite") as error:
        PendulumParams(m=value)
    assert shown in str(error.value)


def test_huge_numbers_in_arrays_and_counts():
    with pytest.raises(
        ValueError, match=r"^x0 must be finite \(\|x0\| <= 1.8e308\), got an integer of about 10\^400"
    ):
        pendulum.simulate(x0=[10**400, 0])
    with pytest.raises(ValueError, match=r"^record_every must be <= \d+, got an integer of about"):
        pendulum.simulate(t_final=0.01, record_every=10**30)
    with pytest.raises(ValueError, match=r"^n must be <= 100000000, got an integer of about 10\^5000"):
        pendulum.simulate_batch(K=[1.0, 1.0], n=10**5000)


def test_decimal_and_fraction_are_real_numbers():
    """Issue 7.12: they are reals, converted exactly as float() rounds them."""
    assert (
        PendulumParams(m=Decimal("0.1"), L=Fraction(3, 20), g=Decimal("9.81"), b=Fraction(1, 200))
        == PendulumParams()
    )
    assert (
        pendulum.lq_gains(Fraction(20), Decimal(20), 1).tolist()
        == pendulum.lq_gains(20.0, 20.0, 1.0).tolist()
    )
    assert pendulum.Controller([Decimal("4"), Fraction(5, 2)]).K == (4.0, 2.5)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("9.81", r"g must be a real number \(int, float, Decimal or Fraction\), got '9.81'"),
        (1 + 2j, r"g must be a real number \(int, float, Decimal or Fraction\), got \(1\+2j\)"),
        (Decimal("sNaN"), r"g must be finite, got Decimal\('sNaN'\)"),
        (Decimal("-Infinity"), r"g must be finite, got Decimal\('-Infinity'\)"),
    ],
)
def test_scalar_messages_name_the_accepted_types(value, message):
    with pytest.raises(ValueError, match=message):
        PendulumParams(g=value)


@pytest.mark.parametrize("K", [(True, 1), [1.0, np.True_], [[2.0, 3.0], [False, 1.0]]])
def test_a_bool_among_numbers_is_not_read_as_0_or_1(K):
    """numpy turns [True, 1.5] into [1.0, 1.5]; a bool is refused wherever it hides."""
    with pytest.raises(ValueError, match="^K must be an array of real numbers, got a bool entry"):
        pendulum.model().error_eigenvalues(K)


def test_controller_refuses_a_bool_gain():
    """Issue 7.8: Controller((True, 1)) was accepted as K = (1, 1)."""
    with pytest.raises(ValueError, match="^K must be an array of real numbers, got a bool entry"):
        pendulum.Controller((True, 1))


@pytest.mark.parametrize("params", [0, [], False, (), ""])
def test_lq_params_only_none_means_default(params):
    """Issue 7.8: Controller.lq(..., params=0) used the defaults."""
    with pytest.raises(ValueError, match="^params must be a PendulumParams, got "):
        pendulum.Controller.lq(20, 20, 1, params=params)
    assert pendulum.Controller.lq(20, 20, 1, params=None).params == PendulumParams()


def test_controller_weights_are_checked():
    with pytest.raises(ValueError, match=r"^weights must be None or \(Q1, Q2, R\)"):
        pendulum.Controller((1.0, 2.0), weights=(1.0, 2.0))
    with pytest.raises(ValueError, match="^R must be > 0"):
        pendulum.Controller((1.0, 2.0), weights=(1.0, 2.0, 0.0))


@pytest.mark.parametrize("value", ["ab", ["1", "2"], [True, False], [1.0], [[1, 2], [3]], [10**400, 0]])
def test_eigen_class_names_its_argument(value):
    """Issue 7.12: eigen_class('ab') leaked complex()'s 'malformed string'."""
    with pytest.raises(ValueError, match=r"^eigenvalues must be a finite pair of \(complex\) numbers, got "):
        pendulum.eigen_class(value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"theta_range": (-1e308, 1e308)}, r"^theta_range must have a finite width high - low"),
        ({"dtheta_range": (-1e308, 1e308)}, r"^dtheta_range must have a finite width high - low"),
        (
            {"theta_range": [[0.0, 1.0], [2.0, 3.0]]},
            r"^theta_range must be \(low, high\), got shape \(2, 2\)",
        ),
        ({"theta_range": (Decimal(1), 10**400)}, r"^theta_range must be finite"),
    ],
)
def test_phase_portrait_names_the_users_argument(kwargs, message):
    """Issue 7.12: the grid overflowed and the error named the internal ``x``."""
    with pytest.raises(ValueError, match=message):
        pendulum.phase_portrait(**kwargs)
