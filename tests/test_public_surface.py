"""The package's public surface outside its functions: version, console entry points, release files."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pendulum
from pendulum.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_version_is_one_pep440_string_everywhere(capsys):
    assert re.fullmatch(r"\d+\.\d+\.\d+((a|b|rc)\d+)?(\.post\d+)?(\.dev\d+)?", pendulum.__version__)
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"pendulum {pendulum.__version__}"
    # the metadata reads the version from the package rather than typing it again
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" in project["dynamic"] and "version" not in project
    citation = (ROOT / "CITATION.cff").read_text()
    assert f"version: {pendulum.__version__}\n" in citation


def test_python_dash_m_runs_the_console_script():
    result = subprocess.run(
        [sys.executable, "-m", "pendulum", "--version"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"pendulum {pendulum.__version__}"
    bad = subprocess.run(
        [sys.executable, "-m", "pendulum", "nope"], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_license_matches_the_metadata_and_the_changelog_names_this_version():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog or f"## [{pendulum.__version__}]" in changelog


def test_a_missing_compiler_at_install_is_one_clear_line():
    # what setup.py's cffi_modules run: before the probes and the build, the compiler is looked for
    build = ROOT / "pendulum" / "_build_native.py"
    result = subprocess.run(
        [sys.executable, "-c", f"import runpy; runpy.run_path({str(build)!r}, run_name='__cffi__')"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "CC": "/nonexistent/cc"},
    )
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "lq-pendulum: no C compiler to build the extension: /nonexistent/cc (from CC) was not found; "
        "install one (Debian: apt-get install gcc) or set CC to one"
    ]


def test_the_public_module_names_are_the_layer_modules_themselves():
    code = (
        "import sys, pendulum\n"
        "assert 'pendulum.paper.figures' not in sys.modules\n"
        "import pendulum.figures, pendulum.control_export\n"
        "from pendulum.figures import save\n"
        "from pendulum.control_export import to_statespace\n"
        "from pendulum.paper import figures\n"
        "from pendulum.core import control_export\n"
        "assert pendulum.figures is figures and save is figures.save\n"
        "assert pendulum.control_export is control_export and to_statespace is control_export.to_statespace\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
