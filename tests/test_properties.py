"""Property-based: any value of a wrong type or range into the public API is a ValueError or a
TypeError, never a crash, an OverflowError or a MemoryError (issue 7).

Short and seeded (``derandomize``): the same examples on every run. Valid draws are kept cheap
(t_final = 0.01 s, at most a few trajectories) so that a run of this file takes a few seconds.
"""

from __future__ import annotations

from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import pendulum
from pendulum import Controller, PendulumParams, SimulationDiverged

SETTINGS = settings(max_examples=150, derandomize=True, deadline=None, database=None)
#: What a refused input may raise; a valid input may also diverge (reported, not returned as NaN).
REFUSED = (ValueError, TypeError)

# Numbers of every kind and size, and things that are not numbers at all.
numbers = st.one_of(
    st.floats(),  # nan, inf, subnormals, +-1.8e308
    st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.decimals(),  # with NaN, sNaN, Infinity and 1E+400
    st.fractions(),
    st.just(Fraction(10**400, 3)),
    st.complex_numbers(),
    st.booleans(),
)
junk = st.one_of(st.none(), st.text(max_size=4), st.binary(max_size=2), st.just(object()), st.just({}))
scalars = st.one_of(numbers, junk)
shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3)
arrays = st.one_of(
    st.sampled_from(
        [np.float64, np.int64, np.uint64, np.bool_, np.complex128, np.float16, "<U2", "m8[s]"]
    ).flatmap(
        lambda dtype: hnp.arrays(dtype, shapes)  # every value of the dtype: nan, inf, extremes
    ),
    hnp.arrays(object, shapes, elements=scalars),
)
# Nested lists of anything, ragged ones included, and numpy arrays of any dtype and shape.
values = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=3) | st.tuples(inner, inner), max_leaves=6
)
anything = st.one_of(values, arrays)
# Mostly wrong, but valid often enough that the run itself is exercised too.
pairs = st.one_of(st.tuples(st.floats(1e-3, 1e3), st.floats(1e-3, 1e3)), anything)


def refused_or_ok(call: Any, *allowed: type[BaseException]) -> None:
    """``call()`` returns, or raises one of REFUSED or ``allowed``; anything else fails the test."""
    try:
        call()
    except (*REFUSED, *allowed):
        pass


@SETTINGS
@given(m=scalars, L=scalars, g=scalars, b=scalars)
def test_params(m: Any, L: Any, g: Any, b: Any) -> None:
    refused_or_ok(lambda: PendulumParams(m=m, L=L, g=g, b=b))


@SETTINGS
@given(Q1=scalars, Q2=scalars, R=scalars)
def test_lq_gains(Q1: Any, Q2: Any, R: Any) -> None:
    refused_or_ok(lambda: pendulum.lq_gains(Q1, Q2, R))


@SETTINGS
@given(K=pairs, x0=pairs, m=st.one_of(st.just(0.1), scalars))
def test_simulate_inputs(K: Any, x0: Any, m: Any) -> None:
    def call() -> None:
        controller = Controller(K, PendulumParams(m=m))
        pendulum.simulate(controller, x0=x0, t_final=0.01, dt=1e-3)

    refused_or_ok(call, SimulationDiverged)


# Timing: the steps of a valid draw are bounded (assume below) so that it stays cheap; the others
# span every way of being wrong, including t_final / dt = inf and counts beyond a C int64.
extremes = st.sampled_from([5e-324, 2.2250738585072014e-308, 1e-300, 1e300, 1.7976931348623157e308])
times = st.one_of(
    st.sampled_from([0.01, 1e-3, Decimal("0.001"), Fraction(1, 1000)]), extremes, st.floats(), scalars
)
MAX_DRAWN_STEPS = 10**5


def _cheap(t_final: Any, dt: Any) -> bool:
    """False for a valid-looking grid of more than MAX_DRAWN_STEPS steps (slow, not wrong)."""
    try:
        ratio = float(t_final) / float(dt)
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return True
    return not MAX_DRAWN_STEPS < ratio <= 10**9 or not float(dt) > 0


@SETTINGS
@given(t_final=times, dt=times)
def test_simulate_step_count(t_final: Any, dt: Any) -> None:
    assume(_cheap(t_final, dt))
    refused_or_ok(lambda: pendulum.simulate(t_final=t_final, dt=dt), SimulationDiverged)


@SETTINGS
@given(
    control_period=st.one_of(st.none(), times),
    record_every=st.one_of(st.integers(), scalars),
    metric_after=st.one_of(st.none(), times),
)
def test_simulate_timing(control_period: Any, record_every: Any, metric_after: Any) -> None:
    refused_or_ok(
        lambda: pendulum.simulate(
            t_final=0.01,
            dt=1e-3,
            control_period=control_period,
            record_every=record_every,
            metric_after=metric_after,
        ),
        SimulationDiverged,
    )


counts = st.one_of(
    st.none(), st.sampled_from([1, 3]), st.integers(max_value=0), st.integers(min_value=10**8 + 1), scalars
)


@SETTINGS
@given(
    x0=pairs,
    K=pairs,
    plant=st.one_of(st.none(), anything),
    controller=st.one_of(st.none(), anything),
    n=counts,
    threads=st.one_of(
        st.none(), st.sampled_from([1, 2]), st.integers(max_value=0), st.integers(min_value=257), scalars
    ),
    record_every=st.one_of(st.none(), st.sampled_from([1, 5]), st.integers(max_value=0), scalars),
)
def test_simulate_batch(
    x0: Any, K: Any, plant: Any, controller: Any, n: Any, threads: Any, record_every: Any
) -> None:
    refused_or_ok(
        lambda: pendulum.simulate_batch(
            x0,
            K=K,
            plant=plant,
            controller=controller,
            n=n,
            threads=threads,
            record_every=record_every,
            t_final=0.01,
            dt=1e-3,
        )
    )


@pytest.mark.parametrize(
    "value",
    [10**400, -(10**5000), Fraction(10**400, 3), Decimal("1e400"), Decimal("sNaN"), float("inf")],
    ids=["1e400", "-1e5000", "fraction", "decimal", "snan", "inf"],  # str(-10**5000) itself raises
)
def test_huge_numbers_name_the_argument(value: Any) -> None:
    """The draws above only check the kind of error; the message names the argument and the rule."""
    with pytest.raises(ValueError, match="^m must be finite"):
        PendulumParams(m=value)
