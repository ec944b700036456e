"""The point API: one call of the generated ``_points`` C over all points, broadcasting, sizing.

Every function's C and CasADi agreement through this path is in test_generated_vs_paper.py;
here: that one row given for all points (stride 0), one row per point and a general broadcast
all give what the same points evaluated one by one give, and that bad shapes and oversized work
are refused, naming the arguments, before anything is allocated.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import pendulum
from pendulum._generated.metadata import SIGNATURES
from pendulum.core.backends import MAX_EVALUATE_BYTES, evaluate, function_info, plan
from pendulum.paper.model import params_array

PAPER_P = np.array([0.1, 0.15, 9.81, 5e-3])


def _same(got: np.ndarray, want: np.ndarray) -> None:
    """Equal to rounding: the same C statements at every point, but where the extension has SIMD
    sin/cos (libmvec), the compiler runs pairs of points in vector registers and the last odd
    point with the scalar sin, which may differ in the last bits."""
    assert got.shape == want.shape
    np.testing.assert_allclose(
        got, want, rtol=1e-14, atol=1e-14 * max(1.0, float(np.abs(want).max(initial=0)))
    )


def _one_by_one(model: pendulum.Model, function: str, inputs: list[np.ndarray]) -> list[np.ndarray]:
    """``function`` evaluated point by point, each input materialised to the broadcast shape."""
    sizes = [a.shape[-1] for a in inputs]
    points = np.broadcast_shapes(*(a.shape[:-1] for a in inputs))
    rows = [np.broadcast_to(a, (*points, s)).reshape(-1, s) for a, s in zip(inputs, sizes)]
    per_point = [evaluate(model.backend, function, *(r[i] for r in rows)) for i in range(rows[0].shape[0])]
    return [
        np.stack([p[k] for p in per_point]).reshape(*points, *per_point[0][k].shape)
        for k in range(len(per_point[0]))
    ]


def _inputs(function: str, leading: list[tuple[int, ...]], rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    for (name, (rows, cols)), shape in zip(SIGNATURES[function]["inputs"], leading):
        size = rows * cols
        if name.startswith("p"):
            out.append(PAPER_P * rng.uniform(0.5, 2.0, (*shape, size)))
        elif name in ("K", "weights"):
            out.append(rng.uniform(0.5, 20.0, (*shape, size)))
        else:
            out.append(rng.uniform(-2.0, 2.0, (*shape, size)))
    return out


@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize(
    "leading",
    [
        [(5,), (), ()],  # one row for all points: stride 0
        [(), (5,), (1,)],
        [(5,), (5,), (5,)],  # a row per point
        [(3, 1), (1, 4), ()],  # a general broadcast: copied out before the call
        [(2, 3), (3,), (1, 1)],
    ],
)
def test_xdot_broadcasts_like_point_by_point(backend, leading):
    m = pendulum.model(backend)
    inputs = _inputs("xdot", leading, np.random.default_rng(3))
    (together,) = evaluate(m.backend, "xdot", *inputs)
    (alone,) = _one_by_one(m, "xdot", inputs)
    assert together.shape == alone.shape == (*np.broadcast_shapes(*leading), 2)
    _same(together, alone)


def test_closed_loop_with_shared_gains_and_parameters_per_point():
    """The bench's case: states and references per point, gains and parameters shared."""
    rng = np.random.default_rng(5)
    leading = [(7,), (7,), (7,), (), (7,), ()]
    inputs = _inputs("closed_loop", leading, rng)
    c, ca = pendulum.model("c"), pendulum.model("casadi")
    together = evaluate(c.backend, "closed_loop", *inputs)
    for got, want in zip(together, _one_by_one(c, "closed_loop", inputs)):
        _same(got, want)
    for got, want in zip(together, evaluate(ca.backend, "closed_loop", *inputs)):
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_matrix_outputs_keep_their_rows_and_columns():
    x = np.random.default_rng(2).uniform(-1, 1, (3, 4, 2))
    A = pendulum.model("c").jacobian_x(x, 0.0)
    assert A.shape == (3, 4, 2, 2)
    _same(A[..., 1, 0], -9.81 / 0.15 * np.cos(x[..., 0]))
    np.testing.assert_array_equal(A[..., 0, 1], 1.0)


def test_zero_points_and_read_only_or_strided_inputs():
    m = pendulum.model("c")
    assert m.xdot(np.zeros((0, 2)), np.zeros(0)).shape == (0, 2)
    assert m.closed_loop(np.zeros((0, 2)), np.zeros(2), 0.0, [1.0, 2.0])[1].shape == (0,)
    x = np.random.default_rng(1).uniform(-1, 1, (10, 2))
    shared = np.broadcast_to(np.array([0.3]), (10, 1))  # read-only, stride 0 in numpy
    got = evaluate(m.backend, "xdot", x[::2], shared[::2], PAPER_P)[0]
    _same(got, m.xdot(x[::2], 0.3))
    # the default parameter row, shared by every call without parameters, cannot be written
    with pytest.raises(ValueError, match="read-only"):
        params_array(None)[0] = 1.0


def test_single_call_equals_the_same_point_in_a_batch():
    m = pendulum.model("c")
    x = np.random.default_rng(9).uniform(-2, 2, (50, 2))
    batch = m.xdot(x, 0.25)
    for i in (0, 17, 49):
        _same(m.xdot(x[i], 0.25), batch[i])
    assert m.xdot(x[0], 0.25).shape == (2,)


def test_oversized_broadcast_is_refused_before_allocating():
    """Issue 7, defect 4: (100000, 1, 2) against (1, 100000) would be 1e10 points, 149 GiB."""
    m = pendulum.model("c")
    x, u = np.zeros((100000, 1, 2)), np.zeros((1, 100000))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as error:
            m.xdot(x, u)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(error.value)
    assert message.startswith("xdot: x (100000, 1, 2), u (1, 100000), params (4,) broadcast to 10000000000")
    assert "372.5 GiB (149.0 GiB of outputs, 223.5 GiB of copies of x, u)" in message
    assert "x (100000, 1, 2)" in message and "u (1, 100000)" in message
    assert "fewer points per call" in message
    # validation copies the inputs (a few MB); nothing of the 149 GiB was asked for
    assert peak < 20 * 2**20


def test_size_bound_counts_broadcast_copies_of_inputs():
    """A general broadcast is copied out to a row per point: the copies count with the outputs."""
    side = int(np.sqrt(MAX_EVALUATE_BYTES / 8 / (2 + 2 + 1))) + 1  # outputs + copies of x and u
    with pytest.raises(ValueError, match="over the limit of 1 GiB per call"):
        pendulum.model("c").xdot(np.zeros((side, 1, 2)), np.zeros((1, side)))
    # the same points with x given per point (a zero-stride view: no memory) and u shared need
    # only the outputs, and pass x and u by stride
    info = function_info("xdot", "pendulum")
    shapes = [(side, side, 2), (1, 1), (4,)]
    work = plan(info, info.input_names, shapes)
    assert work.count == side * side and work.copied == (False, False, False)
    assert work.strides == (2, 0, 0) and work.output_shapes == ((side, side, 2),)
    copied = plan(info, info.input_names, [(10, 1, 2), (1, 10, 1), (4,)])
    assert copied.copied == (True, True, False) and copied.strides == (2, 1, 0)


def test_bad_broadcast_names_the_arguments_and_their_shapes():
    with pytest.raises(ValueError) as error:
        pendulum.model("c").xdot(np.zeros((3, 2)), np.zeros(4))
    message = str(error.value)
    assert message.startswith("xdot: the arguments do not broadcast together")
    assert "x (3, 2), u (4,), params (4,)" in message
    with pytest.raises(ValueError, match=r"plant \(2, 4\), controller \(3, 4\)"):
        pendulum.model("c").closed_loop(
            np.zeros(2), np.zeros(2), 0.0, [1.0, 1.0], np.ones((2, 4)), np.ones((3, 4))
        )


@pytest.mark.parametrize("bad", [["c"], None, "C", 3, ("c",)])
def test_bad_backend_names_backend_and_the_choices(bad):
    with pytest.raises(ValueError, match=r"backend must be 'c' or 'casadi', got "):
        pendulum.model(bad)
    with pytest.raises(ValueError, match=r"backend must be 'c' or 'casadi'"):
        pendulum.Model(bad)


def test_evaluate_checks_arity_and_last_dimensions():
    c = pendulum.model("c").backend
    with pytest.raises(ValueError, match=r"xdot takes 3 arguments \(x, u, p\), got 2"):
        evaluate(c, "xdot", np.zeros(2), np.zeros(1))
    with pytest.raises(ValueError, match=r"p must have last dimension 4, got shape \(3,\)"):
        evaluate(c, "xdot", np.zeros(2), np.zeros(1), np.zeros(3))
    with pytest.raises(KeyError, match=r"function must be one of \[.*'xdot'.*\], got 'nope'"):
        evaluate(c, "nope", np.zeros(2))
