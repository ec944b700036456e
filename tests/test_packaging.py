"""The sdist is self-consistent: built from the tracked files alone, it holds what the build
needs and nothing it cannot use (no tests without their conftest), and the wheel built from it
evaluates the C from outside any checkout, and derives and runs a user's model there."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from pendulum._build_native import DRIVER_SOURCES

ROOT = Path(__file__).resolve().parent.parent

pytestmark = [
    pytest.mark.skipif(
        shutil.which("git") is None or shutil.which("cc") is None or not (ROOT / ".git").exists(),
        reason="needs a git checkout and a C compiler",
    ),
    # an sdist, a wheel built from it and a venv: ~75 s on a quiet machine (make test-slow)
    pytest.mark.slow,
]

PROBE = """
import json
import numpy as np, pendulum
from pathlib import Path
assert Path(pendulum.__file__).is_relative_to(Path({site!r})), pendulum.__file__
x = np.random.default_rng(0).uniform(-1, 1, (5, 2))
c, ca = pendulum.model("c").xdot(x, 0.5), pendulum.model("casadi").xdot(x, 0.5)
assert np.allclose(c, ca, rtol=1e-13, atol=1e-13)
print(json.dumps(pendulum.lq_gains(20.0, 20.0, 1.0).tolist()))
"""


def _run(*command: str, cwd: Path, env: dict[str, str] | None = None) -> str:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"{' '.join(command)}:\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[set[str], Path]:
    """The sdist built from a copy of the tracked files (the build must not depend on what lies
    around in a checkout), its file names, and the wheel built from it."""
    tmp_path = tmp_path_factory.mktemp("packaging")
    source = tmp_path / "source"
    for name in _run("git", "ls-files", "-z", cwd=ROOT).split("\0"):
        if name and (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    _run(sys.executable, "setup.py", "-q", "sdist", "-d", str(tmp_path / "dist"), cwd=source)
    (sdist,) = (tmp_path / "dist").glob("*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {name.split("/", 1)[1] for name in tar.getnames() if "/" in name}
    wheels = tmp_path / "wheel"
    _run(
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "-w",
        str(wheels),
        str(sdist),
        cwd=tmp_path,
    )
    (wheel,) = wheels.glob("*.whl")
    return names, wheel


def test_sdist_ships_what_it_builds_from_and_the_wheel_works(built, tmp_path):
    names, wheel = built
    for needed in (
        "setup.py",
        "pyproject.toml",
        "pendulum/_build_native.py",
        "pendulum/_csrc/simulate.c",
        "generated/pendulum/model.c",
        "generated/pendulum/model.h",
        "generated/pendulum/metadata.py",
        "generated/pendulum/casadi_model.py",
        "derive/__main__.py",
        "derive/model_file.py",
        "derive/models/pendulum.py",
        "LICENSE",
    ):
        assert needed in names
    assert not any(n.startswith(("tests/", "bench/")) or n.endswith((".pyc", ".so")) for n in names)

    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
        # the license travels with the wheel (PEP 639: .dist-info/licenses/)
        assert any(n.endswith(".dist-info/licenses/LICENSE") for n in archive.namelist())
        shipped = set(archive.namelist())
    # load_mechanism compiles a user's model with the driver; pendulum derive needs derive/
    for needed in (
        *(f"pendulum/_csrc/{f}" for f in DRIVER_SOURCES),
        "derive/model_file.py",
        "derive/models/__init__.py",
        "derive/designs/computed_torque.py",  # the controller designs a user's model declares
    ):
        assert needed in shipped
    assert not any(n.startswith("generated/") for n in shipped)
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = _run(sys.executable, "-c", PROBE.format(site=str(site)), cwd=Path("/"), env=env)
    k1, k2 = json.loads(out)
    assert k1 == pytest.approx(20**0.5, rel=1e-15) and k2 == pytest.approx(
        (2 * 20**0.5 + 20) ** 0.5, rel=1e-15
    )
    # every model's C and equations travel with the wheel: export-c works without a checkout
    with zipfile.ZipFile(wheel) as archive:
        shipped = set(archive.namelist())
    for model in ("pendulum", "arm2", "arm3"):
        for name in ("model.c", "model.h", "controller.c", "controller.h", "equations.md"):
            assert f"pendulum/_generated/{model}/{name}" in shipped
    export = tmp_path / "export"
    _run(sys.executable, "-m", "pendulum", "export-c", "--model", "arm2", str(export), cwd=Path("/"), env=env)
    assert (export / "controller.c").read_bytes() == (ROOT / "generated/arm2/controller.c").read_bytes()


USER_MODEL = """
import json, sys
from pathlib import Path
import numpy as np, pendulum, derive
for module in (pendulum, derive):
    assert Path(module.__file__).is_relative_to(Path({venv!r})), module.__file__
mech = pendulum.load_mechanism("derived")
run = mech.simulate([0.1, 0.0], K=mech.lq_gains(20, 20, 1), t_final=1.0)
fd = pendulum.load_mechanism("derived", backend="casadi").forward_dynamics([0.5], [0.0], [0.0])
print(json.dumps([mech.name, run.rms_error, float(fd[0])]))
"""


def test_the_wheel_derives_and_runs_a_user_model_outside_the_checkout(built, tmp_path):
    """pip install the wheel into a fresh venv (its dependencies taken from this environment
    through a .pth file, to stay offline and fast), then, in a folder of its own, `pendulum
    derive` the README's example and run it with load_mechanism."""
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", str(venv), cwd=tmp_path)
    python = venv / "bin" / "python"
    site = _run(str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=tmp_path)
    # numpy, casadi, cffi, sympy from here; not this checkout's pendulum (an editable install's
    # finder is a .pth of that folder, which a path in a .pth does not process)
    (Path(site.strip()) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        str(python),
        "install",
        "-q",
        "--no-deps",
        str(built[1]),
        cwd=tmp_path,
    )
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "docs" / "examples" / "my_pendulum.py", work / "my_pendulum.py")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PENDULUM_CACHE_DIR"] = str(tmp_path / "cache")
    _run(str(venv / "bin" / "pendulum"), "derive", "my_pendulum.py", "--out", "derived", cwd=work, env=env)
    assert (work / "derived" / "my_pendulum" / "model.c").is_file()
    out = _run(str(python), "-c", USER_MODEL.format(venv=str(venv)), cwd=work, env=env)
    name, rms, fd = json.loads(out)
    assert name == "my_pendulum" and 0 < rms < 0.1
    assert fd == pytest.approx(-9.81 / 0.2 * math.sin(0.5), rel=1e-12)
