"""Output files are written whole or not at all (issue 14, defects 3 and 9).

A full disk is simulated by a file whose writes fail with ENOSPC part-way (``full_disk``), and, where
unprivileged user namespaces allow a small tmpfs, by a real one. SIGTERM and SIGINT reach a
``pendulum reproduce`` subprocess while it writes its figures (it waits on a marker file, so no
timing decides the outcome).
"""

from __future__ import annotations

import errno
import io
import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from pendulum.cli import main
from pendulum.core import _outputs
from pendulum.core._outputs import atomic_write, replaced_set, write_text
from pendulum.paper import figures, report
from pendulum.paper.simulate import simulate

Captured = pytest.CaptureFixture[str]
ENOSPC_TEXT = os.strerror(errno.ENOSPC)  # "No space left on device"


class _FullDiskFile:
    """A file whose writes fail with ENOSPC once ``room`` bytes (or characters) are written; the
    bytes before are written, as on a disk that fills up mid-file."""

    def __init__(self, handle: Any, room: int) -> None:
        self._handle, self._room = handle, room

    def write(self, data: Any) -> int:
        if len(data) > self._room:
            self._handle.write(data[: self._room])
            self._handle.flush()
            self._room = 0
            raise OSError(errno.ENOSPC, ENOSPC_TEXT)
        self._room -= len(data)
        return int(self._handle.write(data))

    def fileno(self) -> int:
        # writers that find a file descriptor (Pillow) write to it directly, past write()
        raise io.UnsupportedOperation("fileno")

    def __enter__(self) -> _FullDiskFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self._handle.close()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._handle, name)


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> Callable[..., None]:
    """``full_disk(*suffixes, room=100)``: files whose name ends with one of ``suffixes`` (all
    files without any) fill the disk after ``room`` bytes."""

    def install(*suffixes: str, room: int = 100) -> None:
        def fake_open(path: Any, mode: str, **kwargs: Any) -> Any:
            handle = open(path, mode, **kwargs)  # noqa: SIM115
            # a temporary file is named .<target>.<token>.tmp
            target = Path(path).name.rsplit(".", 2)[0]
            if not suffixes or target.endswith(suffixes):
                return _FullDiskFile(handle, room)
            return handle

        monkeypatch.setattr(_outputs, "open", fake_open, raising=False)

    return install


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) by relative path, with its bytes."""
    return {
        str(path.relative_to(folder)): path.read_bytes() if path.is_file() else b"<folder>"
        for path in sorted(folder.rglob("*"))
    }


# ----------------------------------------------------------------------------- atomic_write


@pytest.mark.parametrize("mode", ["w", "wb"])
def test_a_full_disk_leaves_no_file_and_names_it(
    tmp_path: Path, full_disk: Callable[..., None], mode: str
) -> None:
    full_disk()
    target = tmp_path / "run.csv"
    with pytest.raises(OSError) as caught, atomic_write(target, mode) as handle:
        for _ in range(100):
            handle.write("x" * 10 if mode == "w" else b"x" * 10)
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(target)
    assert listing(tmp_path) == {}  # no target, no temporary file


def test_a_full_disk_keeps_the_old_content(tmp_path: Path, full_disk: Callable[..., None]) -> None:
    target = tmp_path / "run.json"
    target.write_text('{"old": true}\n')
    full_disk()
    with pytest.raises(OSError, match="No space left"):
        write_text(target, "[" + "1, " * 1000 + "1]\n")
    assert listing(tmp_path) == {"run.json": b'{"old": true}\n'}


def test_an_error_of_the_writer_removes_the_temporary_file(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    with pytest.raises(KeyboardInterrupt), atomic_write(target) as handle:
        handle.write("half")
        raise KeyboardInterrupt
    assert listing(tmp_path) == {}


def test_atomic_write_replaces_as_open_would(tmp_path: Path) -> None:
    old = tmp_path / "old.txt"
    old.write_text("old")
    old.chmod(0o640)
    write_text(old, "new")
    assert old.read_text() == "new" and stat.S_IMODE(old.stat().st_mode) == 0o640

    umask = os.umask(0o022)
    try:
        new = write_text(tmp_path / "new.txt", "x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o644  # not mkstemp's 0o600

    link = tmp_path / "link.txt"
    link.symlink_to(old)
    write_text(link, "through the link")
    assert link.is_symlink() and old.read_text() == "through the link"

    write_text(os.devnull, "a device is written directly, never renamed over")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.txt", "new.txt", "old.txt"]


def test_atomic_write_refuses_what_open_refuses(tmp_path: Path) -> None:
    with pytest.raises(IsADirectoryError) as caught:
        write_text(tmp_path, "x")
    assert caught.value.filename == str(tmp_path)
    with pytest.raises(FileNotFoundError) as missing:
        write_text(tmp_path / "no" / "such.txt", "x")
    assert missing.value.filename == str(tmp_path / "no" / "such.txt")  # the target, not the temporary
    with pytest.raises(ValueError, match="mode"):
        atomic_write(tmp_path / "x", "a").__enter__()
    read_only = tmp_path / "read_only.txt"
    read_only.write_text("keep")
    read_only.chmod(0o444)
    if os.access(read_only, os.W_OK):
        pytest.skip("running as root: every file is writable")
    with pytest.raises(PermissionError):
        write_text(read_only, "x")  # os.replace would replace it; open(path, "w") would not
    assert read_only.read_text() == "keep"


# ----------------------------------------------------------------------------- every writer


def test_the_api_writers_leave_no_partial_file(tmp_path: Path, full_disk: Callable[..., None]) -> None:
    from pendulum.studies.montecarlo import monte_carlo, parse_distribution
    from pendulum.studies.robustness import robustness_map

    result = simulate(t_final=0.5)
    (tmp_path / "run.csv").write_text("old")
    mc = monte_carlo(8, {"m": parse_distribution("uniform:0.09:0.11", "m")}, t_final=0.2)
    rob = robustness_map((4.472, 5.38), x_ratios=[0.9, 1.1], y_ratios=[0.9, 1.1], t_final=0.2)
    fig = figures.simulation_figure(result, "title")
    full_disk()
    for write, name in [
        (result.to_csv, "run.csv"),
        (mc.save_npz, "mc.npz"),
        (rob.save, "rob.npz"),
        (rob.save, "rob.json"),
        (lambda path: figures.save(fig, path), "fig.png"),
        (lambda path: figures.save(fig, path), "fig.svg"),
    ]:
        with pytest.raises(OSError) as caught:
            write(tmp_path / name)
        assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(tmp_path / name)
    assert listing(tmp_path) == {"run.csv": b"old"}


def single_file_commands(tmp_path: Path) -> list[tuple[list[str], str]]:
    """(argv, the file it writes) for every command that writes one file to a given path."""
    d = str(tmp_path)
    sim = ["simulate", "--t-final", "0.5"]
    return [
        ([*sim, "--csv", f"{d}/run.csv"], "run.csv"),
        ([*sim, "--json", f"{d}/run.json"], "run.json"),
        ([*sim, "--plot", f"{d}/run.png"], "run.png"),
        ([*sim, "--plot", f"{d}/run.svg"], "run.svg"),
        ([*sim, "--model", "arm2", "--csv", f"{d}/arm.csv"], "arm.csv"),
        ([*sim, "--model", "arm2", "--json", f"{d}/arm.json"], "arm.json"),
        (["analyze", "--json", f"{d}/eq.json"], "eq.json"),
        (["phase-portrait", "--out", f"{d}/fig2.svg"], "fig2.svg"),
        (["robustness", "--n", "2", "2", "--t-final", "0.2", "--out", f"{d}/map.png"], "map.png"),
        (
            [
                "robustness",
                "--n",
                "2",
                "2",
                "--t-final",
                "0.2",
                "--out",
                f"{d}/map.png",
                "--data",
                f"{d}/m.npz",
            ],
            "m.npz",
        ),
    ]


def test_every_cli_output_on_a_full_disk_is_one_line_exit_1(
    capsys: Captured, tmp_path: Path, full_disk: Callable[..., None]
) -> None:
    for argv, name in single_file_commands(tmp_path):
        full_disk(name)
        before = listing(tmp_path)
        code = main(argv)
        out, err = capsys.readouterr()
        assert code == 1, (argv, err)
        assert err == f"pendulum: error: cannot write {str(tmp_path / name)!r}: {ENOSPC_TEXT}\n", argv
        assert name not in listing(tmp_path) and not any(n.startswith(".") for n in listing(tmp_path))
        # what was written before the failure (robustness --out before --data) is whole
        assert set(listing(tmp_path)) - set(before) <= {"map.png"}


def test_an_unwritable_output_stays_exit_2(capsys: Captured, tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    code = main(["simulate", "--t-final", "0.1", "--csv", str(tmp_path / "file" / "run.csv")])
    assert code == 2
    target = str(tmp_path / "file" / "run.csv")
    assert capsys.readouterr().err == f"pendulum: error: cannot write {target!r}: Not a directory\n"


def test_montecarlo_keeps_its_old_set_on_a_full_disk(
    capsys: Captured, tmp_path: Path, full_disk: Callable[..., None]
) -> None:
    out = tmp_path / "mc"
    argv = ["montecarlo", "--n", "8", "--t-final", "0.2", "--param", "m=uniform:0.09:0.11", "--out", str(out)]
    assert main([*argv, "--npz"]) == 0
    (out / "notes.txt").write_text("mine")
    old = listing(out)
    full_disk("montecarlo.npz")
    assert main([*argv, "--seed", "1", "--npz"]) == 1
    err = capsys.readouterr().err.splitlines()[-1]
    assert err == f"pendulum: error: cannot write {str(out / 'montecarlo.npz')!r}: {ENOSPC_TEXT}"
    assert listing(out) == old  # the json and png of the failed run were not swapped in
    full_disk("nothing")
    assert main([*argv, "--seed", "1"]) == 0
    # the old npz described other samples: one set, so it goes; the user's file stays
    assert sorted(listing(out)) == ["montecarlo.json", "montecarlo.png", "notes.txt"]


@pytest.mark.skipif(
    shutil.which("unshare") is None or not sys.platform.startswith("linux"), reason="needs unshare (Linux)"
)
def test_a_real_full_tmpfs(tmp_path: Path) -> None:
    """A 64 KiB tmpfs in a user namespace; the CSV of a 10 s run (~1 MB) cannot fit."""
    disk = tmp_path / "disk"
    disk.mkdir()
    run_cli = f"{sys.executable} -c 'import sys; from pendulum.cli import main; sys.exit(main())'"
    script = (
        f"mount -t tmpfs -o size=64k tmpfs {disk} || exit 99; cd {disk}; "
        f"echo old > run.csv; {run_cli} simulate --csv run.csv; echo rc=$?; ls -A; cat run.csv"
    )
    done = subprocess.run(
        ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", script],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if done.returncode == 99 or "unshare failed" in done.stderr or "Operation not permitted" in done.stderr:
        pytest.skip(f"no unprivileged tmpfs here: {done.stderr.strip()}")
    assert done.stdout.splitlines() == ["rc=1", "run.csv", "old"], done.stdout + done.stderr
    assert f"pendulum: error: cannot write 'run.csv': {ENOSPC_TEXT}" in done.stderr


# ----------------------------------------------------------------------------- sets of files


def stage(folder: Path, files: dict[str, str]) -> None:
    with replaced_set(folder, {"a.png", "a.svg", "report.json"}) as staging:
        for name, text in files.items():
            write_text(staging / name, text)


def test_a_set_replaces_only_its_own_files(tmp_path: Path) -> None:
    stage(tmp_path, {"a.png": "1", "a.svg": "1", "report.json": "1"})
    (tmp_path / "notes.txt").write_text("mine")
    stage(tmp_path, {"a.png": "2", "report.json": "2"})  # another formats: a.svg is stale, so it goes
    assert listing(tmp_path) == {"a.png": b"2", "notes.txt": b"mine", "report.json": b"2"}


def test_a_failed_set_leaves_the_old_one(tmp_path: Path, full_disk: Callable[..., None]) -> None:
    stage(tmp_path, {"a.png": "1", "report.json": "1"})
    full_disk("report.json")
    with pytest.raises(OSError) as caught:
        stage(tmp_path, {"a.png": "2", "report.json": "2" * 1000})
    assert caught.value.filename == str(tmp_path / "report.json")  # not the staging folder's
    assert listing(tmp_path) == {"a.png": b"1", "report.json": b"1"}
    new = tmp_path / "new" / "out"
    with pytest.raises(OSError):
        stage(new, {"report.json": "2" * 1000})
    assert not new.exists()  # created for the set, so removed with it


def test_a_signal_during_the_swap_waits_for_the_whole_set(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stage(tmp_path, {"a.png": "1", "a.svg": "1", "report.json": "1"})
    real_replace = os.replace

    def interrupted_replace(source: Any, target: Any) -> None:
        if Path(target).parent == tmp_path:  # a rename of the swap, not of a staged write
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C between two renames of the set
        real_replace(source, target)

    monkeypatch.setattr(os, "replace", interrupted_replace)
    with pytest.raises(KeyboardInterrupt):
        stage(tmp_path, {"a.png": "2", "a.svg": "2", "report.json": "2"})
    monkeypatch.undo()
    assert listing(tmp_path) == {"a.png": b"2", "a.svg": b"2", "report.json": b"2"}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.skipif(_outputs.fcntl is None, reason="no advisory locks")
def test_two_sets_into_one_folder_take_turns(tmp_path: Path) -> None:
    stage(tmp_path, {"a.png": "1", "report.json": "1"})
    errors: list[BaseException] = []

    def other_writer() -> None:
        try:
            stage(tmp_path, {"a.png": "2", "report.json": "2"})
        except BaseException as error:
            errors.append(error)

    with _outputs._locked(tmp_path):  # a swap of another process in progress
        writer = threading.Thread(target=other_writer)
        writer.start()
        writer.join(0.5)
        # it has staged its set but waits for the lock: nothing of it is in the folder yet
        assert writer.is_alive()
        assert {k: v for k, v in listing(tmp_path).items() if not k.startswith(".")} == {
            "a.png": b"1",
            "report.json": b"1",
        }
    writer.join()
    assert not errors and listing(tmp_path) == {"a.png": b"2", "report.json": b"2"}


def test_report_files_are_every_name_reproduce_writes() -> None:
    names = {f"{n}{s}" for n in (*figures.PAPER_FIGURES, "pareto_front") for s in (".png", ".svg")}
    assert names | {"report.md", "report.json"} == report.REPORT_FILES


# ----------------------------------------------------------------------------- SIGTERM


def test_sigterm_is_handled_like_ctrl_c(capsys: Captured, monkeypatch: pytest.MonkeyPatch) -> None:
    from pendulum import cli

    def terminated(*args: object, **kwargs: object) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(60)  # the handler raises in here
        raise AssertionError("SIGTERM was not handled")

    monkeypatch.setattr(cli.simulate, "simulate", terminated)
    previous = signal.getsignal(signal.SIGTERM)
    assert main(["simulate"]) == 143
    assert capsys.readouterr() == ("", "pendulum: terminated\n")
    assert signal.getsignal(signal.SIGTERM) is previous  # main() restores the handler


# A reproduce that writes three figures, then waits (on the marker) to be stopped
_CHILD = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from pendulum import cli
    from pendulum.paper import figures
    from pendulum.paper import tuning_report
    marker, out = Path(sys.argv[1]), sys.argv[2]
    section = tuning_report.tuning_section
    # one tuning instead of the front's 17: this test is about the files
    tuning_report.tuning_section = lambda x0, t, dt, say: section(x0, t, dt, say, weights=(1.0,))
    save, saved = figures.save, []

    def slow_save(fig, path):
        saved.append(save(fig, path))
        if len(saved) == 3:
            marker.write_text("3 figures written")
            time.sleep(600)
        return saved[-1]

    figures.save = slow_save
    sys.exit(cli.main(["reproduce", "--out", out, "--t-final", "2", "--formats", "png", "svg"]))
    """
)


def _stop_reproduce(tmp_path: Path, out: Path, signum: int) -> subprocess.CompletedProcess[str]:
    marker = tmp_path / "marker"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(marker), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 300  # a safety net for a broken child, not a measurement
        while not marker.exists():
            assert child.poll() is None, child.communicate()
            assert time.monotonic() < deadline, "the child never reached its third figure"
            time.sleep(0.05)
        child.send_signal(signum)
        stdout, stderr = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    return subprocess.CompletedProcess(child.args, child.returncode, stdout, stderr)


@pytest.fixture
def old_set(tmp_path: Path) -> Path:
    """An out folder with a complete (stand-in) report set and a file of the user's."""
    out = tmp_path / "out"
    out.mkdir()
    for name in report.REPORT_FILES:
        (out / name).write_text(f"old {name}")
    (out / "notes.txt").write_text("mine")
    return out


@pytest.mark.parametrize(
    ("signum", "code", "line"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_a_stopped_reproduce_leaves_the_old_set(
    tmp_path: Path, old_set: Path, signum: int, code: int, line: str
) -> None:
    before = listing(old_set)
    done = _stop_reproduce(tmp_path, old_set, signum)
    assert done.returncode == code, done.stderr
    assert done.stderr.splitlines()[-1] == f"pendulum: {line}" and "Traceback" not in done.stderr
    assert listing(old_set) == before  # no new figure, no staging folder


def test_a_stopped_first_reproduce_leaves_no_folder(tmp_path: Path) -> None:
    out = tmp_path / "new"
    done = _stop_reproduce(tmp_path, out, signal.SIGTERM)
    assert done.returncode == 143, done.stderr
    assert not out.exists()


def test_reproduce_keeps_the_other_files_of_its_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pendulum.paper import tuning_report

    section = tuning_report.tuning_section
    monkeypatch.setattr(
        tuning_report, "tuning_section", lambda x0, t, dt, say: section(x0, t, dt, say, weights=(1.0,))
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "fig4_position_tracking.svg").write_text("an older set's svg")
    report.reproduce(out, t_final=1, formats=["png"], log=None)
    names = set(listing(out))
    assert names == {"notes.txt", *(n for n in report.REPORT_FILES if not n.endswith(".svg"))}
