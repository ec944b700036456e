"""Sines and cosines of sums by the angle-addition formulas (derive/trig_sums.py), and the AVX2
copy of the C driver that the baseline build dispatches to (pendulum/_csrc/isa_dispatch.h).

The rewrite is checked symbolically (the definitions substituted back equal the direct form,
expanded by SymPy's own expand_trig), numerically against 50-digit mpmath at seeded random
angles to a stated absolute bound, and in the generated arm3 code (2 n library calls for n joints).
"""

from __future__ import annotations

import ctypes
import importlib
import re
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy as sp

import pendulum
from derive.trig_sums import sums_of_angles
from pendulum.core import _engine

ROOT = Path(__file__).resolve().parent.parent
q1, q2, q3, q4, w, t, phi = sp.symbols("q1 q2 q3 q4 w t phi", real=True)

# sin and cos of every partial sum of a 3-joint chain, as in arm3's closed loop: 9 direct calls
ARM3_LIKE = [
    sp.sin(q1) * sp.cos(q2 + q3),
    sp.sin(q1 + q2) + sp.sin(q1 + q2 + q3),
    sp.cos(q2) * sp.sin(q2 + q3) + sp.cos(q3) * sp.sin(q3) + sp.sin(q2),
]
# 4 ulp of 1: the largest absolute error allowed for a sine or cosine of a sum of up to four
# angles computed through the formulas in double precision (measured: 3.3e-16; the direct
# double route, whose argument is rounded first: 2.6e-15)
ABSOLUTE_BOUND = 2.0**-50


def substituted(definitions: list[tuple[sp.Symbol, sp.Expr]], expr: sp.Basic) -> sp.Basic:
    """``expr`` with every defined symbol replaced by its value, last definition first."""
    for symbol, value in reversed(definitions):
        expr = expr.xreplace({symbol: value})
    return expr


def test_a_chain_needs_two_calls_per_angle() -> None:
    definitions, rewritten, calls = sums_of_angles(ARM3_LIKE, {"q1", "q2", "q3"})
    assert calls == {"before": 9, "after": 6}
    direct = [e for _, e in definitions if e.atoms(sp.sin, sp.cos) and isinstance(e, (sp.sin, sp.cos))]
    assert sorted(map(str, direct)) == sorted(f"{f}(q{i})" for f in ("sin", "cos") for i in (1, 2, 3))
    for expr in rewritten:  # no call left in the rewritten expressions themselves
        assert not expr.atoms(sp.sin, sp.cos)
    for before, after in zip(ARM3_LIKE, rewritten):
        assert sp.simplify(sp.expand_trig(before) - substituted(definitions, after)) == 0


def test_every_partial_sum_of_four_joints_from_eight_calls() -> None:
    q = [q1, q2, q3, q4]
    sums = [sum(q[i : j + 1]) for i in range(4) for j in range(i, 4)]
    exprs = [f(s) for s in sums for f in (sp.sin, sp.cos)]
    definitions, rewritten, calls = sums_of_angles(exprs, set())
    assert calls == {"before": 20, "after": 8}
    for before, after in zip(exprs, rewritten):
        assert sp.simplify(sp.expand_trig(before) - substituted(definitions, after)) == 0


def test_a_lone_sum_stays_direct() -> None:
    """sin and cos of w t + phi: the formulas would need four calls instead of two."""
    exprs = [sp.sin(w * t + phi), 3 * sp.cos(w * t + phi), sp.sin(q1)]
    definitions, rewritten, calls = sums_of_angles(exprs, set())
    assert (definitions, rewritten) == ([], exprs)
    assert calls == {"before": 3, "after": 3}


def test_the_rewrite_is_deterministic_and_refuses_a_taken_name() -> None:
    first = sums_of_angles(ARM3_LIKE, set())
    assert sums_of_angles(list(ARM3_LIKE), set()) == first
    assert "sin_q1_q2" in {str(s) for s, _ in first[0]}
    with pytest.raises(ValueError, match="sin_q1_q2"):
        sums_of_angles(ARM3_LIKE, {"sin_q1_q2"})


def test_the_formulas_are_accurate_to_four_ulp_of_one() -> None:
    """At 10^4 seeded angles in [-2 pi, 2 pi]^4, every rewritten sine and cosine of a partial
    sum, evaluated in double with NumPy, against the exact value of the same doubles (mpmath,
    50 digits). The direct double route is no more accurate: its rounded argument alone is off
    by up to half an ulp of |q1 + ... + q4| (up to 8 pi)."""
    q = [q1, q2, q3, q4]
    sums = [sum(q[i : j + 1]) for i in range(4) for j in range(i, 4) if j > i]
    exprs = [f(s) for s in sums for f in (sp.sin, sp.cos)]
    definitions, rewritten, _ = sums_of_angles(exprs, set())
    angles = np.random.default_rng(8).uniform(-2 * np.pi, 2 * np.pi, size=(4, 10_000))
    values: dict[sp.Symbol, np.ndarray] = dict(zip(q, angles))
    for symbol, value in definitions:  # in dependency order
        values[symbol] = sp.lambdify(list(values), value, "numpy")(*values.values())
    mpmath.mp.dps = 50
    worst, worst_direct = 0.0, 0.0
    for expr, out in zip(exprs, rewritten):
        got = values[out] if isinstance(out, sp.Symbol) else sp.lambdify(list(values), out)(*values.values())
        function = mpmath.sin if isinstance(expr, sp.sin) else mpmath.cos
        terms = [q.index(s) for s in expr.args[0].free_symbols]
        exact = np.array(
            [
                float(function(sum(mpmath.mpf(float(angles[i, k])) for i in terms)))
                for k in range(0, 10_000, 7)
            ]
        )
        direct = (np.sin if isinstance(expr, sp.sin) else np.cos)(angles[terms].sum(axis=0)[::7])
        worst = max(worst, float(np.abs(got[::7] - exact).max()))
        worst_direct = max(worst_direct, float(np.abs(direct - exact).max()))
    assert worst <= ABSOLUTE_BOUND
    assert worst <= 2 * worst_direct  # the same order as the direct route


def _generated_body(model: str, function: str) -> str:
    text = (ROOT / "generated" / model / "model.c").read_text(encoding="utf-8")
    start = text.index(f"void {model}_{function}(")
    return text[start : text.index("\n}\n", start)]


@pytest.mark.parametrize(("model", "calls"), [("arm3", 6), ("arm2", 4)])
def test_generated_closed_loop_calls_sin_and_cos_twice_per_joint(model: str, calls: int) -> None:
    """arm3 had 9 calls per closed-loop evaluation (sin of q1, q1 + q2, q1 + q2 + q3, ...);
    arm2 keeps its 4 (sin q1, sin(q1 + q2), sin q2, cos q2: the formulas would not save one)."""
    body = _generated_body(model, "closed_loop_prepared")
    prefix = model.upper()
    assert len(re.findall(rf"\b{prefix}_(?:SIN|COS)\(", body)) == calls


# --- the AVX2 copy of the driver ------------------------------------------------------------------


class _Driver:
    """A model's extension with sim_run_batch replaced by one of its two copies."""

    def __init__(self, lib: object, run: object) -> None:
        self._lib, self.sim_run_batch = lib, run

    def __getattr__(self, name: str) -> object:
        return getattr(self._lib, name)


def _copy(model: str, suffix: str) -> object | None:
    """``sim_run_batch_<suffix>`` of the model's extension as a cffi function, or None."""
    ffi, _ = _engine.native(model)
    module = importlib.import_module("pendulum._native" + ("" if model == "pendulum" else f"_{model}"))
    try:
        address = ctypes.cast(
            getattr(ctypes.CDLL(module.__file__), f"sim_run_batch_{suffix}"), ctypes.c_void_p
        )
    except AttributeError:
        return None
    signature = ffi.typeof(
        "long(*)(const sim_config *, const sim_inputs *, long, long, double *, double *, const sim_control *)"
    )
    return ffi.cast(signature, address.value)


@pytest.mark.parametrize("model", ["arm3", "pendulum"])
def test_the_avx2_copy_agrees_with_the_baseline_copy(model: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same closed loop through each copy: equal to 1e-13 (only libmvec's sin/cos differ),
    and the dispatched call is the AVX2 copy on a CPU that has AVX2."""
    copies = {suffix: _copy(model, suffix) for suffix in ("baseline", "avx2")}
    if None in copies.values():
        pytest.skip("this build has no AVX2 copy (not x86-64, or PENDULUM_NO_DISPATCH)")
    mech = pendulum.mechanism(model)
    n = mech.dof
    x0 = np.random.default_rng(3).uniform(-0.5, 0.5, size=(9, 2 * n))  # 9: a padded block too
    gains = np.tile([20.0**0.5, 20.0**0.5 + 1.0], (n, 1))

    def run() -> np.ndarray:
        return mech.simulate_batch(x0, K=gains, t_final=0.5, dt=1e-3, threads=1).final_state

    dispatched = run()
    finals = {}
    real_native = _engine.native
    for suffix, copy in copies.items():
        monkeypatch.setattr(
            _engine, "native", lambda m, c=copy: (real_native(m)[0], _Driver(real_native(m)[1], c))
        )
        finals[suffix] = run()
        monkeypatch.undo()
    scale = np.abs(finals["baseline"]).max()
    assert np.abs(finals["avx2"] - finals["baseline"]).max() <= 1e-13 * scale
    cpu_has_avx2 = "avx2" in Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else False
    if cpu_has_avx2:
        np.testing.assert_array_equal(dispatched, finals["avx2"])
    else:
        np.testing.assert_array_equal(dispatched, finals["baseline"])
