"""Excitation design: the optimised condition number, the limits between the grid points, better
identification along it than along a random trajectory, the CSV read back by identify, the CLI."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.core.backends import metadata
from pendulum.studies.excitation import _random_start, design_excitation, fourier_trajectory, write_excitation
from pendulum.studies.identification import identify
from pendulum.studies.measured_data import checked_run, read_run

MODEL = "double_pendulum"
pytestmark = pytest.mark.skipif(
    not hasattr(metadata(MODEL), "REGRESSOR"), reason="no double_pendulum regressor"
)
SMALL = {"harmonics": 3, "samples": 60, "starts": 2, "seed": 1, "max_iterations": 150}


@pytest.fixture(scope="module")
def designed() -> object:
    return design_excitation(MODEL, **SMALL)


def test_the_condition_number_falls_from_the_start(designed: object) -> None:
    pure = design_excitation(MODEL, **SMALL, precision_weight=0.0)  # the condition number alone
    assert pure.condition_number < 0.8 * pure.start_condition_number
    for row in pure.starts:
        assert row["status"] == "Solve_Succeeded"
        assert row["condition_number"] < row["start_condition_number"]
    assert pure.condition_number == min(row["condition_number"] for row in pure.starts)
    # with the variance term (the default) the condition number still falls from the best's start
    assert designed.condition_number < designed.start_condition_number
    # the default adds the variances: a little less well conditioned, larger signals
    assert pure.condition_number < designed.condition_number
    assert np.abs(pure.dq).max() < np.abs(designed.dq).max()


def test_the_limits_hold_between_the_grid_points(designed: object) -> None:
    # the optimisation sees 60 points and the limits shrunk by 5 %; a grid 20 times finer, with the
    # torque from the model's inverse dynamics (not the regressor), stays within the limits themselves
    e = designed
    mech = pendulum.mechanism(MODEL)
    t = np.linspace(0.0, 10.0, 20 * 60, endpoint=False)
    q, dq, ddq = e.evaluate(t)
    tau = mech.inverse_dynamics(q, dq, ddq)
    assert np.all(np.abs(q) <= 1.5) and np.all(np.abs(dq) <= 6.0)
    assert np.all(np.abs(tau) <= mech.torque_limits())
    # and they are used: the angle limit is reached up to the margin
    assert np.abs(q).max() > 0.9 * 1.5
    # it starts at rest at q_start = 0
    q0, dq0, ddq0 = e.evaluate([0.0])
    np.testing.assert_allclose(np.concatenate([q0, dq0, ddq0]).ravel(), 0.0, atol=1e-9)


def _run_along(
    mech: object, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, t: np.ndarray, seed: int
) -> object:
    tau = mech.inverse_dynamics(q, dq, ddq)
    noise = 0.05 * np.random.default_rng(seed).standard_normal(tau.shape)
    return checked_run(f"synthetic {seed}", t, q, dq, tau + noise)


@pytest.mark.slow  # four identifications of 10 s runs: ~5 s
def test_identification_along_the_design_is_more_precise_than_along_a_random_start(designed: object) -> None:
    e = designed
    mech = pendulum.mechanism(MODEL)
    t = np.arange(0.0, 10.0, 0.004)
    optimal = identify([_run_along(mech, *e.evaluate(t), t, 1)], model=MODEL)
    kw = 2 * np.pi * 0.1 * np.arange(1, 4)
    for seed in (7, 9):
        # a random trajectory of the same kind (3 harmonics, at rest at 0) over the same angles
        a, b, q0 = _random_start(np.random.default_rng(seed), 2, 3, kw, np.array([6.0, 6.0]), np.zeros(2))
        scale = 1.5 / np.abs(fourier_trajectory(a, b, q0, 0.1, t)[0]).max(axis=0)
        a, b, q0 = a * scale[:, None], b * scale[:, None], q0 * scale
        random = identify([_run_along(mech, *fourier_trajectory(a, b, q0, 0.1, t), t, 1)], model=MODEL)
        assert optimal.condition_number < random.condition_number
        ratio = optimal.standard_error / random.standard_error
        # the gravity terms m r depend on the angles, which both share: the rest gain
        assert np.median(ratio) < 0.9 and (ratio < 1).sum() >= 5, ratio


def test_the_csv_is_the_rigs_and_identify_reads_it_back(designed: object, tmp_path: Path) -> None:
    e = designed
    path = write_excitation(e, tmp_path / "excitation.csv", rate=500.0)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:5] == ["time", "pos_meas1", "pos_meas2", "vel_meas1", "vel_meas2"]
    assert {"tau_con1", "tau_con2", "tau_meas1", "acc1"} <= set(header)
    run = read_run(path, 2)
    assert run.layout == "rig" and run.time.shape == (5000,)
    q, dq, _ = e.evaluate(run.time)
    np.testing.assert_allclose(run.q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.dq, dq, rtol=0, atol=1e-12)
    mech = pendulum.mechanism(MODEL)
    np.testing.assert_allclose(run.tau, mech.inverse_dynamics(*e.evaluate(run.time)), atol=1e-9)
    # the torque of the model itself: identify recovers the model's base parameters from it
    result = identify([path], model=MODEL)
    np.testing.assert_allclose(result.estimate, e.base_values, rtol=0.05, atol=2e-3)
    # written whole or not at all: a failing write leaves the old file
    before = path.read_bytes()
    with pytest.raises(ValueError, match="rate must be > 0"):
        write_excitation(e, path, rate=-1.0)
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"harmonics": 0}, "harmonics"),
        ({"base_frequency": -1.0}, "base_frequency must be > 0"),
        ({"limit_margin": 0.7}, r"limit_margin must be in \[0, 0.5\)"),
        ({"angle_limit": [1.0, -1.0]}, "angle_limit must be a value > 0"),
        ({"seed": 1.5}, "seed must be an integer"),
    ],
)
def test_bad_arguments_are_one_clear_error(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        design_excitation(MODEL, **kwargs)


def test_an_underactuated_model_is_refused() -> None:
    if "acrobot" not in pendulum.mechanisms():
        pytest.skip("no acrobot")
    with pytest.raises(ValueError, match="needs a motor at every joint"):
        design_excitation("acrobot", harmonics=2, samples=20)


def test_cli_writes_the_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "e.csv"
    argv = ["excite", "--model", MODEL, "--out", str(out), "--harmonics", "2", "--samples", "40"]
    assert main([*argv, "--starts", "1", "--rate", "100", "--fixed", "l1=0.3", "l2=0.2", "gr=6"]) == 0
    text = capsys.readouterr().out
    assert "condition number" in text and f"wrote {out}" in text
    assert read_run(out, 2).time.shape == (1000,)
    assert main([*argv, "--limit-margin", "0.9"]) == 2
    assert "limit_margin must be in [0, 0.5)" in capsys.readouterr().err


def test_ctrl_c_stops_the_design_and_the_cli_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # CasADi catches the KeyboardInterrupt raised inside IPOPT's callbacks: without the flag the
    # design would go on (or end with some other status) instead of stopping
    calls = []

    def interrupt(done: int, total: int) -> None:
        calls.append(done)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        design_excitation(MODEL, harmonics=2, samples=30, starts=3, progress=interrupt)
    assert len(calls) < 20  # it stopped at once, not after the three starts
    monkeypatch.setattr(
        "pendulum.cli._shared.Progress.__call__", lambda self, done, total: interrupt(done, total)
    )
    calls.clear()
    out = tmp_path / "e.csv"
    assert main(["excite", "--out", str(out), "--harmonics", "2", "--samples", "30"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_limits_that_admit_no_excitation_are_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    from pendulum.studies.excitation import ExcitationDesignFailed

    small = {"harmonics": 2, "samples": 30, "starts": 1, "max_iterations": 40}
    with pytest.raises(ExcitationDesignFailed, match="no excitation of double_pendulum within the limits"):
        design_excitation(MODEL, torque_limit=1e-3, **small)
    argv = ["excite", "--out", "x.csv", "--harmonics", "2", "--samples", "30", "--starts", "1"]
    assert main([*argv, "--max-iterations", "40", "--torque-limit", "0.001"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "within the limits" in err
