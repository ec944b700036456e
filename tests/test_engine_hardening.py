"""Issue 7 (hardening), the engine's part: cancellation, bounded and pre-sized work, refused steps.

Every test here failed before its fix; the defect it covers is named in its docstring.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import textwrap
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum.core import _engine

ROOT = Path(__file__).resolve().parents[1]
K_SET1 = pendulum.lq_gains(20, 20, 1)  # eigenvalues -1.0275, -4.3525 (eq. (19))
K_SET2 = pendulum.lq_gains(5, 5, 10)


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """RK4's stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, typed from its definition."""
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


# ------------------------------------------------------------------ defects 1, 2: Ctrl-C

CTRL_C_SCRIPT = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import pendulum

    def progress(done, total):
        if not progress.said:  # the C workers are running: the parent may interrupt now
            progress.said = True
            print("running", flush=True)
    progress.said = False

    model = pendulum.mechanism(sys.argv[2])  # its own extension, pendulum._native_<model>
    # computed torque, or (an underactuated model) the general loop's state feedback at rest
    nx, nu = 2 * model.dof, len(model.input_names)
    law = (
        dict(control=pendulum.LQRController(np.zeros((nu, nx)), np.zeros(nx)))
        if model.unactuated_joints
        else dict(K=model.lq_gains(20, 20, 1))
    )
    x0 = np.random.default_rng(0).uniform(-0.1, 0.1, (4000, 2 * model.dof))  # a buffer the workers read
    try:
        if sys.argv[1] == "batch":  # 4000 x 2e5 steps: about 15 s on 2 cores (the pendulum)
            model.simulate_batch(x0, t_final=200.0, threads=2, progress=progress, **law)
        else:  # one trajectory of 2e7 steps: about 4 s
            pendulum.simulate(t_final=2e4, record_every=1000, progress=progress)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    else:
        sys.exit("the run was not interrupted")
    try:
        time.sleep(5)  # the second Ctrl-C lands here, after the run has been stopped
    except KeyboardInterrupt:
        print("second", flush=True)
    # freed memory the workers still wrote would show here: fill new arrays and read them back
    junk = [np.full(1 << 16, float(i)) for i in range(200)]
    assert all((j == i).all() for i, j in enumerate(junk))
    print("done", flush=True)
    """
)


def _interrupt(
    mode: str, tmp_path: Path, model: str = "pendulum"
) -> tuple[subprocess.CompletedProcess[str], float]:
    """Run the script, Ctrl-C it once it is in C and again 0.3 s later; seconds from the first to exit."""
    script = tmp_path / "ctrl_c.py"
    script.write_text(CTRL_C_SCRIPT)
    child = subprocess.Popen(
        [sys.executable, "-u", str(script), mode, model],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        first_line = child.stdout.readline()
        assert first_line == "running\n", first_line + child.communicate(timeout=60)[1]
        first = time.monotonic()
        child.send_signal(signal.SIGINT)
        time.sleep(0.3)
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=30)
        elapsed = time.monotonic() - first
    finally:
        child.kill()
        child.wait()
    return subprocess.CompletedProcess(child.args, child.returncode, first_line + out, err), elapsed


@pytest.mark.parametrize(
    ("mode", "model"),
    [("simulate", "pendulum")]
    # every model whose driver runs the computed-torque batch (acrobot and pendubot have no such loop)
    + [("batch", name) for name in pendulum.mechanisms() if not pendulum.mechanism(name).unactuated_joints],
)
def test_ctrl_c_twice_stops_the_run_promptly_and_cleanly(mode, model, tmp_path):
    """Defects 1 and 2: a second Ctrl-C while the workers were still writing freed their buffers
    (heap-use-after-free in run_block); the first one waited for the whole batch. The batch runs
    for every model, each its own extension (issue 14, item 10: tests/asan_ctrl_c.sh runs this
    against ASan builds of them all).

    The only timing in the suite, and a functional bound: the run stops within the 0.3 s between
    the two signals ("interrupted" before "second"), and the process exits well under 2 s after
    the first (measured 0.5 s: 0.3 s of it is the wait for the second signal)."""
    result, elapsed = _interrupt(mode, tmp_path, model)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["running", "interrupted", "second", "done"]
    assert result.stderr == ""
    assert elapsed < 2.0


def test_progress_is_reported_from_the_calling_thread_and_ends_at_the_total():
    """The progress contract: progress(done, total) in trajectory-steps, from the calling thread,
    never decreasing, the last call done == total. The batch (three threads, ~0.6 s) is long enough
    to run in worker threads; the simulate() is short enough to run in the calling thread."""
    calls: list[tuple[int, int, bool]] = []

    def progress(done: int, total: int) -> None:
        calls.append((done, total, threading.current_thread() is threading.main_thread()))

    batch = pendulum.simulate_batch(K=K_SET1, n=10, t_final=1000.0, threads=3, progress=progress)
    assert not batch.diverged.any()
    assert calls[-1] == (10 * 1_000_000, 10 * 1_000_000, True)
    assert all(isinstance(d, int) and isinstance(t, int) and main for d, t, main in calls)
    assert [d for d, _, _ in calls] == sorted(d for d, _, _ in calls)
    single: list[tuple[int, int]] = []
    pendulum.simulate(t_final=0.5, progress=lambda d, t: single.append((d, t)))
    assert single[-1] == (500, 500)


def test_an_error_in_progress_stops_the_workers_before_it_propagates():
    """Defect 1: no worker may outlive the call, whatever ends it. The progress callback raises on
    its first call, about 0.25 s into a batch of several seconds."""

    class Stop(Exception):
        pass

    def progress(done: int, total: int) -> None:
        raise Stop

    before = set(threading.enumerate())
    with pytest.raises(Stop):
        pendulum.simulate_batch(K=K_SET1, n=64, t_final=2000.0, threads=2, progress=progress)
    assert set(threading.enumerate()) <= before


@pytest.mark.parametrize("value", [3, "bar"])
def test_progress_must_be_callable(value):
    with pytest.raises(ValueError, match="progress must be callable"):
        pendulum.simulate_batch(K=K_SET1, progress=value)
    with pytest.raises(ValueError, match="progress must be callable"):
        pendulum.simulate(progress=value)


# ------------------------------------------------------------------ defect 3: bounded work


def test_the_product_of_trajectories_and_steps_is_bounded():
    """Defect 3: 1000 trajectories x 1e9 steps (1e12 trajectory-steps) was accepted, either factor
    alone being within its limit."""
    with pytest.raises(ValueError, match=r"1000 trajectories x 1000000000 steps = 1e\+12") as info:
        pendulum.simulate_batch(K=K_SET1, n=1000, t_final=1e6)
    assert "fewer trajectories (n), a shorter t_final or a larger dt" in str(info.value)
    # the bound itself is accepted: sized, not run (the size check comes after it)
    with pytest.raises(ValueError, match="GiB"):
        pendulum.simulate_batch(K=K_SET1, n=100, t_final=1e6, record_every=1)


# ------------------------------------------------------------------ defect 4: sized before allocated


def _peak_bytes_of(call) -> int:
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="GiB"):
            call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_records_are_sized_before_the_time_array_is_allocated():
    """Defect 4: the time array (here 80 MB, 7.45 GiB in the issue) was allocated before the check
    of the records it goes with. numpy reports its buffers to tracemalloc."""
    peak = _peak_bytes_of(
        lambda: pendulum.simulate_batch(K=K_SET1, n=200, t_final=1e4, record_every=1)  # 89 GiB
    )
    assert peak < 4 * 2**20


def test_a_sampled_reference_table_is_sized_before_it_is_built():
    """Defect 4: the half-step table of a non-sinusoid reference was built with no limit."""
    t = np.linspace(0.0, 10.0, 11)
    sampled = pendulum.SampledReference(t, 0.1 * np.sin(t))
    peak = _peak_bytes_of(
        lambda: pendulum.simulate_batch(K=K_SET1, n=200, reference=sampled, t_final=2e3, record_every=1)
    )
    assert peak < 4 * 2**20
    # the issue's case: the table alone, 2e9 + 1 rows, is 44.7 GiB; nothing else is recorded
    with pytest.raises(ValueError, match=r"half-step reference table 44\.7 GiB") as info:
        pendulum.simulate_batch(K=K_SET1, reference=sampled, t_final=1e6)
    assert "a Sinusoid reference (evaluated in C, no table)" in str(info.value)


def test_the_issue_sizes_are_refused_with_what_to_shrink():
    """Defect 4 at the issue's sizes: t_final = 1e6 s, dt = 1e-3, every step recorded."""
    messages: list[str] = []

    def call() -> None:
        try:
            pendulum.simulate(t_final=1e6, dt=1e-3, record_every=1)
        except ValueError as error:
            messages.append(str(error))
            raise

    assert _peak_bytes_of(call) < 4 * 2**20
    message = messages[0]
    assert "records 44.7 GiB" in message and "time 7.5 GiB" in message and "limit 8 GiB" in message
    assert "record_every >= 7" in message  # the smallest stride that fits


def test_a_table_within_the_budget_is_built_in_pieces_equal_to_one_piece():
    """The table is filled in chunks (its peak is the table, not seven arrays of its length);
    the values are those of sampling every time at once."""
    t = np.linspace(0.0, 3.0, 301)
    sampled = pendulum.SampledReference(t, np.cos(t), -np.sin(t), -np.cos(t))
    n_steps = 150_000  # 300_001 rows: more than one chunk
    table = pendulum.core.reference.half_step_table(sampled, 2e-5, n_steps)
    whole = np.stack(sampled.sample(0.5 * 2e-5 * np.arange(2 * n_steps + 1)), axis=-1)
    assert np.array_equal(table, whole)


# ------------------------------------------------------------------ defect 5: overflow


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 5e-324}, r"dt must be >= 2\.2e-308"),
        ({"dt": 1e-310}, r"dt must be >= 2\.2e-308"),
        ({"t_final": 1e300, "dt": 1e-10}, r"t_final / dt must be <= 1000000000"),
        ({"t_final": 1e300, "dt": 1e290}, r"t_final / dt must be <= 1000000000"),  # finite: as before
        ({"record_every": 10**30}, "record_every must be <= 9223372036854775807"),
    ],
)
def test_overflowing_timing_arguments_are_value_errors(kwargs, message):
    """Defect 5: these raised OverflowError (round(inf), cffi's long) instead of naming the argument."""
    with pytest.raises(ValueError, match=message):
        pendulum.simulate(**kwargs)
    with pytest.raises(ValueError, match=message):
        pendulum.simulate_batch(K=K_SET1, **kwargs)


# ------------------------------------------------------------------ defect 6: unstable steps


def test_rk4_step_limit_is_the_stability_boundary_with_the_margin():
    """The largest dt along each eigenvalue: |R(dt lambda / 0.9)| = 1 on the boundary of RK4's region
    for decaying modes (real axis 2.7853, imaginary 2.8284), |dt lambda| = 1 for growing ones."""
    lam = np.array([-1.0, -4.3525, 1j, -0.5 + 8j, -3 - 3j, 7.05, 2 + 1j, 0.0])
    limit = _engine.rk4_step_limit(lam)
    decaying = lam.real <= 0
    edge = rk4_amplification(limit[decaying][:-1] / 0.9 * lam[decaying][:-1])
    assert np.abs(np.abs(edge) - 1).max() < 1e-9
    assert limit[0] == pytest.approx(0.9 * 2.785293563405, rel=1e-9)
    assert limit[2] == pytest.approx(0.9 * math.sqrt(8), rel=1e-9)
    assert limit[~decaying] == pytest.approx(1 / np.abs(lam[~decaying]), rel=1e-15)
    assert limit[-1] == math.inf
    # inside the limit the amplification is at most 1 all along the ray
    fractions = np.linspace(0, 1, 1001)[:, np.newaxis]
    z = fractions * limit[decaying][:-1] / 0.9 * lam[decaying][:-1]
    assert np.abs(rk4_amplification(z)).max() <= 1 + 1e-12


@pytest.mark.parametrize(("dt", "t_final"), [(2.0, 4.0), (0.7, 7.0)])
def test_a_step_outside_rk4s_region_is_refused(dt, t_final):
    """Defect 6: dt = 2 returned theta = 761 rad, dt = 0.7 returned 1.165 rad, as results."""
    message = (
        rf"dt = {dt:g} s is outside RK4's stability region for the closed loop: its eigenvalue "
        r"-4\.3525 \(linearised at rest\) needs dt <= 0\.5759 s"
    )
    with pytest.raises(ValueError, match=message):
        pendulum.simulate(t_final=t_final, dt=dt)
    with pytest.raises(ValueError, match=message):
        pendulum.simulate_batch(K=K_SET1, n=3, t_final=t_final, dt=dt)


@pytest.mark.parametrize("K", [K_SET1, K_SET2])
def test_the_papers_steps_are_accepted(K):
    """dt = 1e-3 (the default), 0.01 and 0.05 s run, continuous and sampled-data. Continuous RK4 at
    0.05 s is within 3e-7 rad of the 1e-3 s run (measured 2.8e-7, error O(dt^4)); a hold of 0.05 s
    lags the reference by up to 0.043 rad at 10 s (measured), physics rather than numerics."""
    controller = pendulum.Controller(tuple(K))
    fine = pendulum.simulate(controller, t_final=10.0, dt=1e-3)
    for dt, tolerance in ((0.01, 1e-9), (0.05, 3e-7)):
        coarse = pendulum.simulate(controller, t_final=10.0, dt=dt)
        assert np.abs(coarse.theta - fine.theta[:: round(dt / 1e-3)]).max() < tolerance
        held = pendulum.simulate(controller, t_final=10.0, dt=dt, control_period=dt)
        assert abs(held.error[-1]) < 0.05


def test_the_closed_loop_limit_is_sharp_and_uses_the_plant_and_controller_run():
    # 0.9 * 2.785293563405 / 4.352501: the faster eigenvalue of gain set 1
    pendulum.simulate(t_final=100 * 0.575, dt=0.575)  # just inside
    with pytest.raises(ValueError, match="needs dt <= 0.5759"):
        pendulum.simulate(t_final=100 * 0.577, dt=0.577)
    # a controller that believes the bob 1000x heavier: a stiff closed loop (eigenvalue near -5391)
    heavy = pendulum.Controller.lq(20, 20, 1, pendulum.PendulumParams(m=100.0))
    with pytest.raises(ValueError, match=r"eigenvalue -539\d\.\d+ .* needs dt <= 0\.000465 s"):
        pendulum.simulate(heavy, t_final=10.0, dt=1e-3)


def test_sampled_data_checks_the_open_loop_plant_at_both_equilibria():
    """During a hold RK4 integrates the plant alone: at theta = pi it is a saddle, eigenvalue +7.05
    (growing: |dt lambda| <= 1), at theta = 0 a spiral -1.11 +- 8.01i."""
    growing = r"its eigenvalue 7\.05\d+ \(at theta = pi; a growing mode: the open-loop plant itself"
    with pytest.raises(ValueError, match=rf"too large for RK4 on the open-loop plant .* {growing}"):
        pendulum.simulate(t_final=2.0, dt=0.2, control_period=0.2)
    with pytest.raises(ValueError, match=r"is unstable there\) needs dt <= 0\.1418 s \(\|dt lambda\| <= 1"):
        pendulum.simulate(t_final=2.0, dt=0.2, control_period=0.2)
    pendulum.simulate(t_final=1.4, dt=0.14, control_period=0.14)  # inside


def test_a_batch_flags_the_trajectories_whose_step_is_unstable():
    """Defect 6 in a batch: a stiff closed loop (double eigenvalue -100) at dt = 0.03, where
    |R(-3)| = 1.375, grew past 1e5 rad in 20 steps, stayed under the divergence bound (1e6) and
    was returned with diverged = False."""
    K = np.array([K_SET1, [1e4, 200.0]])
    batch = pendulum.simulate_batch(K=K, t_final=0.6, dt=0.03, record_every=1)
    assert batch.unstable_step.tolist() == [False, True]
    assert batch.diverged.tolist() == [False, True]
    assert np.isnan(batch.rms_error[1]) and np.isnan(batch.final_state[1]).all()
    assert np.isnan(batch.trajectories[1]).all() and np.isnan(batch.diverged_time[1])
    single = pendulum.simulate(t_final=0.6, dt=0.03)
    assert np.array_equal(batch.trajectories[0][:, 0], single.theta)


def test_step_checks_of_many_rows_are_done_in_pieces_and_name_the_trajectory():
    """More distinct rows than one evaluation takes (CHECK_ROWS): each keeps its own verdict."""
    n = _engine.CHECK_ROWS + 3000
    K = np.tile(K_SET1, (n, 1))
    stiff = [5, _engine.CHECK_ROWS + 2000]  # one in each piece
    K[stiff] = [1e4, 200.0]  # double eigenvalue -100: dt <= 0.0251
    batch = pendulum.simulate_batch(K=K, t_final=0.06, dt=0.03)
    assert np.flatnonzero(batch.unstable_step).tolist() == stiff
    assert np.flatnonzero(batch.diverged).tolist() == stiff
    K[:] = [1e4, 200.0]
    K[_engine.CHECK_ROWS + 7] = [4e4, 400.0]  # eigenvalue -200: the smallest limit, 0.0125 s
    with pytest.raises(
        ValueError, match=rf"closed loop \(trajectory {_engine.CHECK_ROWS + 7}\): its eigenvalue -200"
    ):
        pendulum.simulate_batch(K=K, t_final=0.06, dt=0.03)


def test_a_non_finite_metric_is_divergence():
    """Defect 6: with the bound at 1e300, x0 = 1e200 kept the state in bounds while e^2 overflowed:
    rms_error = inf, not flagged."""
    batch = pendulum.simulate_batch((1e200, 0.0), K=K_SET1, divergence_bound=1e300, t_final=1.0)
    assert batch.diverged.tolist() == [True] and batch.diverged_time.tolist() == [0.0]
    assert np.isnan(batch.rms_error).all()
    with pytest.raises(pendulum.SimulationDiverged, match="t = 0 s"):
        pendulum.simulate(x0=(1e200, 0.0), divergence_bound=1e300, t_final=1.0)


# ------------------------------------------------------------------ defect 11: rms by the trapezoid


@pytest.mark.parametrize("control_period", [None, 0.01])
def test_rms_error_is_the_time_integral_rms_by_the_trapezoid_rule(control_period):
    """Defect 11: rms was the mean over samples, both ends counted fully. Now sqrt((1/T) int e^2 dt)
    by the trapezoid rule on the step grid; the sum orders differ: 1e-13 relative."""
    result = pendulum.simulate(t_final=10.0, dt=1e-3, control_period=control_period)
    expected = math.sqrt(np.trapezoid(result.error**2, result.t) / 10.0)
    assert result.rms_error == pytest.approx(expected, rel=1e-13, abs=0)
    assert abs(result.rms_error - math.sqrt(np.mean(result.error**2))) > 1e-6  # not the old mean
    batch = pendulum.simulate_batch(K=K_SET1, t_final=10.0, control_period=control_period)
    assert batch.rms_error[0] == result.rms_error


# ------------------------------------------------------------------ defect 12: SampledReference


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"theta": [0.0, 1.0]}, r"SampledReference: theta must have the shape of t \(3,\), got \(2,\)"),
        ({"dtheta": [0.0]}, r"SampledReference: dtheta must have the shape of t \(3,\), got \(1,\)"),
        ({"ddtheta": np.zeros((3, 1))}, r"ddtheta must have the shape of t \(3,\), got \(3, 1\)"),
        ({"t": [0.0, 2.0, 1.0]}, "SampledReference: t must be strictly increasing"),
        (
            {"t": [[0.0, 1.0, 2.0]]},
            r"SampledReference: t must be 1-D with at least 2 samples, got shape \(1, 3\)",
        ),
        ({"t": [0.0], "theta": [0.0]}, "SampledReference: t must be 1-D with at least 2 samples"),
        ({"theta": [0.0, np.nan, 1.0]}, "SampledReference: theta must be finite"),
    ],
)
def test_sampled_reference_errors_name_the_argument_and_the_rule(kwargs, message):
    """Defect 12: a length mismatch gave numpy's message from np.gradient, at the first run."""
    arguments = {"t": [0.0, 1.0, 2.0], "theta": [0.0, 1.0, 0.0], **kwargs}
    with pytest.raises(ValueError, match=message):
        pendulum.SampledReference(**arguments)


# ------------------------------------------------------------------ the driver compiles cleanly


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
@pytest.mark.parametrize("lanes", [1, 4, 8])
@pytest.mark.parametrize("model", ["pendulum", "pendubot"])
def test_the_driver_compiles_without_warnings(lanes, model, tmp_path):
    """gcc -O3 -Wall -Wextra flagged alive[count - 1] (array subscript -1) in run_block; the
    pendubot's driver is the one without computed torque (the general loop alone)."""
    source = tmp_path / "unit.c"
    macros = (
        ""
        if model == "pendulum"
        else "#define SIM_MODEL(name) pendubot_##name\n#define SIM_CONSTS(name) PENDUBOT_##name\n"
        "#define SIM_NQ PENDUBOT_NQ\n#define SIM_NU PENDUBOT_NU\n"
    )
    source.write_text(macros + '#include "vector_math.h"\n#include "model.c"\n#include "simulate.c"\n')
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    # the extension's flags (pendulum/_build_native.py), warnings as errors
    flags = [
        "-O3",
        "-std=c99",
        "-fopenmp-simd",
        "-fno-builtin-cos",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
    ]
    includes = [f"-I{ROOT / 'generated' / model}", f"-I{ROOT / 'pendulum' / '_csrc'}"]
    subprocess.run(
        [compiler, *flags, f"-DSIM_LANES={lanes}", "-DPENDULUM_VECTOR_MATH=1", *includes]
        + ["-c", str(source), "-o", os.devnull],
        check=True,
        capture_output=True,
        text=True,
    )
