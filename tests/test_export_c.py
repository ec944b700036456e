"""``pendulum export-c``: the exported folder builds with its Makefile and matches Python.

The example main.c runs the closed loop (RK4 on the model's xdot, the controller every sample
h = 1e-3 s) for 10 s from rest on the nominal configuration; the runtime's
``Mechanism.simulate(K=lq_gains(20, 20, 1), dt=h, control_period=h)`` is the same run. The two
differ by rounding only (main.c calls xdot, the engine its prepared form): measured 3e-17 on
pendulum, 6e-17 on arm2, held to 1e-9. The float build, measured 3e-7 and 5.5e-6 of the state's
largest element, is held to 1e-4 of it.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pendulum import mechanism
from pendulum.cli import main
from pendulum.core import export_c
from pendulum.paper.control import DEFAULT_WEIGHTS

Captured = pytest.CaptureFixture[str]
FILES = sorted(export_c.GENERATED_FILES + export_c.WRITTEN_FILES)
needs_make = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and a C compiler"
)


def _cli(capsys: Captured, *argv: str) -> tuple[int, str, str]:
    code = main(["export-c", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _user_error(capsys: Captured, argv: list[str], message: str) -> None:
    code, out, err = _cli(capsys, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith("pendulum: error: ") and message in err, err


def _final_state(folder: Path, precision: str) -> np.ndarray:
    flag = ["FLOAT=1"] if precision == "float" else []
    build = subprocess.run(["make", "-s", *flag], cwd=folder, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0 and not build.stderr, build.stderr
    exe = folder / ("closed_loop_float" if precision == "float" else "closed_loop")
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, check=True).stdout
    return np.array([float(line.split()[1]) for line in out.splitlines()])


@needs_make
@pytest.mark.parametrize("model", ["pendulum", "arm2"])
def test_exported_folder_builds_and_matches_python(tmp_path, capsys, model):
    folder = tmp_path / "out"
    code, out, err = _cli(capsys, "--model", model, str(folder))
    assert code == 0 and out == "" and "wrote 7 files" in err
    assert sorted(p.name for p in folder.iterdir()) == FILES
    mech = mechanism(model)
    run = mech.simulate(K=mech.lq_gains(*DEFAULT_WEIGHTS), t_final=10.0, dt=1e-3, control_period=1e-3)
    expected = np.concatenate([run.q[-1], run.qd[-1]])
    np.testing.assert_allclose(_final_state(folder, "double"), expected, rtol=0, atol=1e-9)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(_final_state(folder, "float"), expected, rtol=0, atol=1e-4 * scale)


def test_export_copies_the_generated_sources_unchanged(tmp_path):
    written = export_c.export_c("arm3", tmp_path / "arm3")
    source = export_c.generated_folder("arm3")
    for name in export_c.GENERATED_FILES:
        assert (tmp_path / "arm3" / name).read_bytes() == (source / name).read_bytes()
    assert sorted(p.name for p in written) == FILES


def test_a_folder_that_is_not_empty_needs_force(tmp_path, capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    _user_error(capsys, ["--model", "pendulum", str(folder)], "is not empty: give --force")
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    code, _, _ = _cli(capsys, "--model", "pendulum", "--force", str(folder))
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == sorted([*FILES, "notes.txt"])
    assert (folder / "notes.txt").read_text() == "mine"  # --force replaces only the export's files


def test_an_empty_folder_is_written_without_force(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert _cli(capsys, "--model", "pendulum", str(tmp_path / "empty"))[0] == 0


def test_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    _user_error(capsys, ["--model", "pendulum", str(tmp_path / "file")], "must be a folder")


def test_an_unknown_model_is_a_usage_error(tmp_path, capsys):
    _user_error(capsys, ["--model", "arm9", str(tmp_path / "out")], "invalid choice: 'arm9'")
    with pytest.raises(ValueError, match="model must be one of"):
        export_c.export_c("arm9", tmp_path / "out")


def test_a_model_without_a_controller_design_is_refused(tmp_path, capsys, monkeypatch):
    # a model whose generated folder has no controller (an underactuated rig has no
    # computed-torque design): its model.c alone
    bare = tmp_path / "generated" / "arm2"
    bare.mkdir(parents=True)
    (bare / "model.c").write_text("")
    monkeypatch.setattr(export_c, "generated_folder", lambda model: bare)
    _user_error(capsys, ["--model", "arm2", str(tmp_path / "out")], "'arm2' has no controller design")
    assert not (tmp_path / "out").exists()


def test_an_error_while_writing_leaves_no_folder(tmp_path, monkeypatch):
    written: list[Path] = []

    def fail_on_the_third(path, text):
        if len(written) == 2:
            raise OSError(28, "No space left on device", str(path))
        written.append(Path(path))
        Path(path).write_text(text)

    monkeypatch.setattr(export_c, "write_text", fail_on_the_third)
    with pytest.raises(OSError, match="No space left"):
        export_c.export_c("pendulum", tmp_path / "out")
    assert not (tmp_path / "out").exists()  # no partial export
    assert len(written) == 2
