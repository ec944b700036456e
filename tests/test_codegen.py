"""The generated files: deterministic, fresh, and the C builds under the strict flags."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from derive.models import registry

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"


def _derive_command(*args: str, seed: str) -> tuple[list[str], dict[str, str]]:
    return [sys.executable, "-m", "derive", *args], {**os.environ, "PYTHONHASHSEED": seed}


def _derive(*args: str, seed: str = "0") -> subprocess.CompletedProcess[str]:
    command, env = _derive_command(*args, seed=seed)
    return subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _two_halves(models: list[str]) -> tuple[list[str], list[str]]:
    """The models in two groups of about equal derive time, largest first, each to the lighter
    group. The proxy is the square of the committed model.c's size: the time grows faster than
    the code (arm3, 258 kB: 47 s; arm2, 117 kB: 11 s; the pendulum, 62 kB: 7 s)."""
    groups: tuple[list[str], list[str]] = ([], [])
    weights = [0, 0]
    cost = {model: (GENERATED / model / "model.c").stat().st_size ** 2 for model in models}
    for model in sorted(models, key=lambda m: -cost[m]):
        lighter = weights.index(min(weights))
        groups[lighter].append(model)
        weights[lighter] += cost[model]
    return groups


# ~80 s of CPU (every model derived once), in two processes at once: ~45 s on two quiet cores
@pytest.mark.slow
def test_derive_is_byte_deterministic_across_hash_seeds(tmp_path):
    """Every model derived under a fixed hash seed gives the bytes of generated/, which `make derive`
    wrote under another (Python's default seed is random): one derive of every model, not two. The
    models are split in two halves derived at once, in two processes under two more hash seeds."""
    halves = _two_halves(list(registry()))
    assert all(halves), halves
    runs = []
    for index, (half, seed) in enumerate(zip(halves, ("4242", "17"))):
        out = tmp_path / f"half{index}"
        command, env = _derive_command("--out", str(out), *(f"--model={m}" for m in half), seed=seed)
        process = subprocess.Popen(
            command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        runs.append((out, process))
    fresh: dict[str, bytes] = {}
    for out, process in runs:
        _, err = process.communicate(timeout=600)
        assert process.returncode == 0, err
        fresh.update(_tree(out))
    committed = {name: data for name, data in _tree(GENERATED).items() if "__pycache__" not in name}
    assert fresh == committed
    # five files per model, and the controller's two for a model with the computed-torque design
    base = {"equations.md", "casadi_model.py", "metadata.py", "model.h", "model.c"}
    for model in registry():
        names = {name.split("/", 1)[1] for name in fresh if name.startswith(f"{model}/")}
        assert names in (base, base | {"controller.h", "controller.c"}), (model, names)
    assert {name.split("/", 1)[0] for name in fresh} == set(registry())  # nothing else


@pytest.mark.slow  # derive --check of the pendulum in a process of its own, ~5 s each
def test_check_derive_fails_with_a_diff_naming_the_equation(tmp_path):
    stale = tmp_path / "generated"
    shutil.copytree(GENERATED, stale, ignore=shutil.ignore_patterns("__pycache__"))
    doc = stale / "pendulum" / "equations.md"
    doc.write_text(doc.read_text().replace("(5) tau = L**2*ddtheta*m", "(5) tau = 2*L**2*ddtheta*m"))
    source = stale / "pendulum" / "model.c"
    source.write_text(source.read_text().replace("+ b*dtheta;", "+ 2*b*dtheta;", 1))
    result = _derive("--check", "--model", "pendulum", "--out", str(stale))
    assert result.returncode == 1
    assert "run make derive" in result.stderr
    assert "-(5) tau = 2*L**2*ddtheta*m" in result.stdout and "+(5) tau = L**2*ddtheta*m" in result.stdout
    assert "--- generated/pendulum/model.c" in result.stdout
    # a fresh copy passes
    shutil.rmtree(stale)
    shutil.copytree(GENERATED, stale, ignore=shutil.ignore_patterns("__pycache__"))
    assert _derive("--check", "--model", "pendulum", "--out", str(stale)).returncode == 0


@pytest.mark.slow  # derive --check of the pendulum in a process of its own, ~5 s each
def test_check_derive_flags_a_file_that_should_not_be_there(tmp_path):
    stale = tmp_path / "generated"
    shutil.copytree(GENERATED, stale, ignore=shutil.ignore_patterns("__pycache__"))
    (stale / "pendulum" / "old_model.c").write_text("int x;\n")
    result = _derive("--check", "--model", "pendulum", "--out", str(stale))
    assert result.returncode == 1 and "old_model.c" in result.stdout


STRICT_C = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
# calls one plain function and its _points variant (rows per point, and a row shared at stride 0)
DRIVER = r"""
#include <stdio.h>
#include "model.h"
int main(void) {
    const double w[3] = {20.0, 20.0, 1.0};
    const double ws[6] = {20.0, 20.0, 1.0, 2.0, 0.0, 1.0};
    const double x[4] = {0.5, -1.0, 0.5, -1.0}, u[1] = {0.25}, p[4] = {0.1, 0.15, 9.81, 0.005};
    double K[2], Ks[4], xdot[2], xdots[4];
    pendulum_lq_gains(w, K);
    pendulum_lq_gains_points(2, ws, 3, Ks);
    pendulum_xdot(x, u, p, xdot);
    pendulum_xdot_points(2, x, 2, u, 0, p, 0, xdots);
    printf("%.17g %.17g %.17g %.17g\n", K[0], K[1], Ks[2], Ks[3]);
    return !(Ks[0] == K[0] && Ks[1] == K[1] && xdots[2] == xdot[0] && xdots[3] == xdot[1]);
}
"""


def _compile_and_run(tmp_path: Path, driver: str, compiler: list[str], objects: list[Path]) -> list[float]:
    exe = tmp_path / "driver"
    include = GENERATED / "pendulum"
    subprocess.run(
        [*compiler, f"-I{include}", driver, *map(str, objects), "-lm", "-o", str(exe)],
        check=True,
        capture_output=True,
        text=True,
    )
    result = subprocess.run([str(exe)], capture_output=True, text=True)
    assert result.returncode == 0, "a _points function disagrees with its plain function"
    return [float(v) for v in result.stdout.split()]


def _check_gains(values: list[float]) -> None:
    k1, k2, k1_second, k2_second = values
    assert k1 == pytest.approx(20**0.5, rel=1e-15)
    assert k2 == pytest.approx((2 * 20**0.5 + 20) ** 0.5, rel=1e-15)
    # Q1 = 2, Q2 = 0, R = 1: K1 = sqrt(2), K2 = sqrt(2 sqrt(2))
    assert k1_second == pytest.approx(2**0.5, rel=1e-15)
    assert k2_second == pytest.approx((2 * 2**0.5) ** 0.5, rel=1e-15)


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_generated_c_compiles_strictly_and_runs(tmp_path):
    """-std=c99 -Wall -Wextra -Werror -pedantic, linked against a small driver that calls it."""
    main = tmp_path / "main.c"
    main.write_text(DRIVER)
    source = GENERATED / "pendulum" / "model.c"
    _check_gains(_compile_and_run(tmp_path, str(main), ["cc", *STRICT_C], [source]))


@pytest.mark.skipif(shutil.which("g++") is None or shutil.which("cc") is None, reason="needs g++ and cc")
def test_header_is_valid_cpp(tmp_path):
    """model.h from C++ (extern "C", no restrict), linked against model.c compiled as C."""
    obj = tmp_path / "model.o"
    source = GENERATED / "pendulum" / "model.c"
    subprocess.run(
        ["cc", *STRICT_C, "-c", str(source), "-o", str(obj)], check=True, capture_output=True, text=True
    )
    main = tmp_path / "main.cpp"
    main.write_text(DRIVER.replace("#include <stdio.h>", "#include <cstdio>\nusing std::printf;"))
    flags = ["g++", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    _check_gains(_compile_and_run(tmp_path, str(main), flags, [obj]))


# every model, in both precisions, from C and C++: tests/test_c_deliverable.py


def test_c_follows_the_rules():
    source = (GENERATED / "pendulum" / "model.c").read_text()
    header = (GENERATED / "pendulum" / "model.h").read_text()
    includes = re.findall(r"#include\s*(\S+)", source)
    assert includes == ["<math.h>", '"model.h"']
    assert not re.search(r"\b(malloc|calloc|free|static)\b", source)
    # every definition is declared, after a comment naming inputs, outputs and units
    defined = re.findall(r"^void (\w+)\(", source, re.M)
    declared = re.findall(r"^void (\w+)\(", header, re.M)
    assert defined == declared and len(defined) >= 15
    # the comment right above each declaration (one comment: it does not cross a "*/")
    blocks = re.findall(r"/\* (\w+): (?:(?!\*/).)*\*/\nvoid (\w+)", header, re.S)
    assert len(blocks) == len(declared) and all(named == name for named, name in blocks)
    # every function has its _points variant, declared after its own comment
    plain = [name for name in declared if not name.endswith(("_points", "_lanes"))]
    assert [n for n in declared if n.endswith("_points")] == [f"{n}_points" for n in plain]
    assert header.count("(stride 0: one row for all points)") == len(plain)
    # C++ can include the header: no restrict (only the definitions have it), extern "C"
    assert "restrict" not in header and 'extern "C" {' in header and "restrict" in source
    assert header.count(" * in  ") >= len(declared) and "[rad]" in header and "[N*m]" in header
    # one text for both precisions: no double type, literal or function outside the switch
    assert not re.search(r"\bdouble\b", source) and "typedef double pendulum_real;" in header
    assert not re.search(r"\d\.\d", source.replace("(pendulum_real)3.14159265358979323846", ""))
    macros = re.findall(r"^#define (PENDULUM_\w+) (\w+)$", source, re.M)
    single, double = macros[: len(macros) // 2], macros[len(macros) // 2 :]
    assert [(m, f + "f") for m, f in double] == single and ("PENDULUM_SIN", "sin") in double
    assert not re.search(r"(?<![\w])(sin|cos|sqrt|fmax)f?\(", source)
    # and its macros end with it (a file that includes model.c, as the cffi build does)
    assert re.findall(r"^#undef (\w+)$", source, re.M) == [m for m, _ in double]


def test_every_generated_file_has_the_fixed_header():
    for path in (GENERATED / "pendulum").iterdir():
        if path.is_file():
            assert (
                "Generated by `make derive` from derive/models/pendulum.py. Do not edit." in path.read_text()
            )


@pytest.mark.slow  # derive --check of the pendulum in a process of its own, ~5 s each
def test_a_changed_coefficient_in_derive_fails_check_derive_with_the_equation(tmp_path):
    """Issue 2's acceptance check, on a copy: friction 2b in the model gives a diff of eq. (5)."""
    shutil.copytree(ROOT / "derive", tmp_path / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(GENERATED, tmp_path / "generated", ignore=shutil.ignore_patterns("__pycache__"))
    model = tmp_path / "derive" / "models" / "pendulum.py"
    text = model.read_text()
    assert "dissipation=sp.Rational(1, 2) * b * dtheta**2," in text
    model.write_text(
        text.replace("dissipation=sp.Rational(1, 2) * b * dtheta**2,", "dissipation=b * dtheta**2,")
    )
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    result = subprocess.run(
        [sys.executable, "-m", "derive", "--check", "--model", "pendulum"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 1
    assert "+(5) tau = L**2*ddtheta*m + L*g*m*sin(theta) + 2*b*dtheta" in result.stdout
    assert "eq. (5): equation of motion" in result.stderr and "run make derive" in result.stderr
    # and make derive refuses to write it
    written = subprocess.run(
        [sys.executable, "-m", "derive", "--model", "pendulum"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert written.returncode == 1 and "left as it was" in written.stderr
    assert (tmp_path / "generated" / "pendulum" / "model.c").read_bytes() == (
        GENERATED / "pendulum" / "model.c"
    ).read_bytes()
