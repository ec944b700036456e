"""Stages of derive/ on their own: the unrolled LDL^T solve, the code lowering's symbol check,
the writing of generated/, and the command line's refusal of an unknown model."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derive.__main__ import write_tree
from derive.codegen import Function, UnknownSymbol, lower, vector_argument
from derive.linear_solve import factorise
from derive.models import registry

ROOT = Path(__file__).resolve().parent.parent


def substituted(definitions: list[tuple[sp.Symbol, sp.Expr]], values: dict) -> dict:
    """Each definition's value in terms of the inputs (or numbers), in order."""
    values = dict(values)
    for symbol, expr in definitions:
        values[symbol] = expr.xreplace(values)
    return values


def symmetric(name: str, n: int) -> sp.Matrix:
    entries = {}
    for i in range(n):
        for j in range(i + 1):
            entries[i, j] = entries[j, i] = sp.Symbol(f"{name}{j}{i}", real=True)
    return sp.Matrix(n, n, lambda i, j: entries[i, j])


def test_ldlt_solve_is_the_inverse_symbolically():
    """factorise + solve of a general symmetric 3x3 matrix, its definitions substituted in order,
    is M^-1 rhs identically (simplify of the difference is 0)."""
    M = symmetric("a", 3)
    rhs = sp.Matrix(sp.symbols("r0:3", real=True))
    fact = factorise(M, "ldl_")
    x = fact.solve(rhs, "x")
    values = substituted(fact.definitions, {})
    solution = x.xreplace(values)
    assert solution.free_symbols <= M.free_symbols | rhs.free_symbols
    assert (solution - M.inv() * rhs).applyfunc(sp.simplify) == sp.zeros(3, 1)


def test_ldlt_solve_matches_numpy_at_random_spd_matrices():
    """5x5 SPD matrices (condition number below 1e3) and two right-hand sides with one
    factorisation: the definitions evaluated in floating point equal np.linalg.solve to 1e-12
    relative to the largest component of the solution."""
    n = 5
    M = symmetric("a", n)
    fact = factorise(M, "ldl_")
    rhs = [sp.Matrix(sp.symbols(f"r{k}_0:{n}", real=True)) for k in range(2)]
    solutions = [fact.solve(b, f"x{k}_") for k, b in enumerate(rhs)]
    rng = np.random.default_rng(9)
    worst = 0.0
    for _ in range(20):
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        matrix = Q @ np.diag(10.0 ** rng.uniform(-1.5, 1.5, n)) @ Q.T
        matrix = (matrix + matrix.T) / 2
        vectors = rng.normal(size=(2, n))
        point = {M[i, j]: sp.Float(matrix[i, j]) for i in range(n) for j in range(i + 1)}
        for b, v in zip(rhs, vectors):
            point.update({s: sp.Float(value) for s, value in zip(b, v)})
        values = substituted(fact.definitions, point)
        for x, v in zip(solutions, vectors):
            got = np.array([float(values[s]) for s in x])
            expected = np.linalg.solve(matrix, v)
            worst = max(worst, np.max(np.abs(got - expected)) / np.max(np.abs(expected)))
    print(f"LDL^T vs np.linalg.solve worst relative error {worst:.2e}")
    assert worst <= 1e-12


def test_factorise_refuses_an_unsymmetric_matrix():
    a, b = sp.symbols("a b", real=True)
    with pytest.raises(ValueError, match="symmetric"):
        factorise(sp.Matrix([[a, b], [2 * b, a]]), "ldl_")


def test_lower_refuses_an_output_with_an_unknown_symbol():
    """An output that uses a symbol that is not among the inputs cannot compile: UnknownSymbol,
    naming the symbol; the same function without it lowers."""
    a, b, c = sp.symbols("a b c", real=True)
    inputs = (vector_argument("v", "inputs", [("a", a, "1"), ("b", b, "1")]),)

    def function(expr: sp.Expr) -> Function:
        return Function("f", "test", "none", inputs, (vector_argument("y", "out", [("y0", expr, "1")]),))

    lowered = lower(function(a * b + sp.sin(a)))
    assert [name for name, *_ in lowered.results] == ["y"]
    with pytest.raises(UnknownSymbol, match=r"\['c'\]"):
        lower(function(a * b + c))


def test_write_tree_deletes_what_no_model_produces(tmp_path):
    """write_tree writes the files, deletes those no model produces (and folders left empty),
    keeps bytecode caches; with ``models`` it only touches those models' folders."""
    root = tmp_path / "generated"
    for relative, text in {
        "arm2/model.c": "old",
        "arm2/stale.h": "stale",
        "gone/model.c": "removed model",
        "arm2/__pycache__/casadi_model.cpython-311.pyc": "cache",
    }.items():
        (root / relative).parent.mkdir(parents=True, exist_ok=True)
        (root / relative).write_text(text)
    deleted = write_tree({"arm2/model.c": "new", "arm3/model.h": "h"}, root)
    assert deleted == [Path("arm2/stale.h"), Path("gone/model.c")]
    assert (root / "arm2/model.c").read_text() == "new"
    assert (root / "arm3/model.h").read_text() == "h"
    assert not (root / "arm2/stale.h").exists()
    assert not (root / "gone").exists()
    assert (root / "arm2/__pycache__/casadi_model.cpython-311.pyc").exists()

    (root / "arm3/stale.c").write_text("stale")
    (root / "other").mkdir()
    (root / "other/model.c").write_text("another model's")
    deleted = write_tree({"arm3/model.h": "h2"}, root, models=["arm3"])
    assert deleted == [Path("arm3/stale.c")]
    assert (root / "other/model.c").exists() and (root / "arm2/model.c").exists()


def test_unknown_model_exits_2_naming_the_models():
    run = subprocess.run(
        [sys.executable, "-m", "derive", "--model", "nosuch", "--out", "unused"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    assert run.stdout == ""
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert "nosuch" in lines[0]
    assert all(name in lines[0] for name in registry())
    assert not (ROOT / "unused").exists()
