"""Identification: the generated regressor, synthetic recovery with calibrated errors, the bounds,
the file layouts, bad input, and the rig's two measured runs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum import _generated
from pendulum.cli import main
from pendulum.core.backends import evaluate, get_backend, metadata
from pendulum.studies.identification import _filtered_regressor, _structure_of_entries, identify, structure
from pendulum.studies.measured_data import (
    Filtering,
    MeasuredRun,
    checked_run,
    lowpass_rows,
    prepare,
    read_run,
)

# the rig's measured runs: in the project's shared folder beside the checkout (CI lays it there too);
# PENDULUM_RIG_DATA names another folder (a worktree's checkout lies deeper than the shared folder)
MEASURED = Path(
    os.environ.get(
        "PENDULUM_RIG_DATA",
        Path(__file__).resolve().parents[2] / "shared" / "rigs" / "double_pendulum" / "measured",
    )
)
RUNS = sorted(MEASURED.glob("sysid_a0_*.csv")) if MEASURED.is_dir() else []
RIG_FIXED = {"l1": 0.3, "l2": 0.2, "gr": 6.0, "g": 9.81}
MODELS_WITH_REGRESSOR = [m for m in _generated.models() if hasattr(metadata(m), "REGRESSOR")]


def _base_values(model: str, params: dict[str, float]) -> np.ndarray:
    st = structure(model)
    C = evaluate(get_backend("c", model), "base_coefficients", np.array([params[n] for n in st.fixed]))[0]
    mu = np.array([np.prod([params[n] ** e for n, e in m]) for m in st.monomials])
    return np.asarray(C @ mu)


def _synthetic(
    model: str, params: dict[str, float], seed: int, duration: float = 10.0, noise: float = 0.01
) -> MeasuredRun:
    """Sums of sinusoids on each joint, their exact torques plus white noise."""
    rng = np.random.default_rng(seed)
    mech = pendulum.mechanism(model)
    n = structure(model).dof
    t = np.arange(0.0, duration, 0.002)
    q, dq, ddq = (np.zeros((t.size, n)) for _ in range(3))
    for j in range(n):
        for k in range(1, 5):
            a, w = rng.uniform(0.2, 0.6) / k, 2 * np.pi * 0.2 * k * rng.uniform(0.8, 1.2)
            phase = rng.uniform(0, 2 * np.pi)
            q[:, j] += a * np.sin(w * t + phase)
            dq[:, j] += a * w * np.cos(w * t + phase)
            ddq[:, j] -= a * w * w * np.sin(w * t + phase)
    tau = mech.inverse_dynamics(q, dq, ddq, params)
    return checked_run(f"synthetic {seed}", t, q, dq, tau + noise * rng.standard_normal(tau.shape))


@pytest.mark.parametrize("model", MODELS_WITH_REGRESSOR)
@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_regressor_times_base_parameters_is_the_inverse_dynamics(model: str, backend: str) -> None:
    rng = np.random.default_rng(3)
    mech = pendulum.mechanism(model)
    st = structure(model)
    params = {k: v * rng.uniform(0.5, 1.5) for k, v in mech.defaults.items()}
    q, dq, ddq = (rng.uniform(-3, 3, (50, st.dof)) for _ in range(3))
    engine = get_backend(backend, model)
    x = np.hstack([q, dq])
    p = [params[name] for name, *_ in metadata(model).PARAMETERS]
    Y = evaluate(engine, "regressor", x, ddq, [params[n] for n in st.fixed])[0]
    M = evaluate(engine, "mass_matrix", q, p)[0]
    h = evaluate(engine, "bias_forces", x, p)[0]
    forces = np.einsum("tij,tj->ti", M.reshape(-1, st.dof, st.dof), ddq) + h
    np.testing.assert_allclose(Y @ _base_values(model, params), forces, rtol=1e-10, atol=1e-10)
    del mech


def test_the_rig_groups_m2_into_the_first_links_parameters() -> None:
    if "double_pendulum" not in MODELS_WITH_REGRESSOR:
        pytest.skip("no double_pendulum model")
    st = structure("double_pendulum")
    assert st.fixed == ("l1", "gr", "g")
    assert "I1 + l1**2*m2" in st.base and "l1*m2 + m1*r1" in st.base
    assert {"I2", "m2*r2", "Ir", "b1", "b2", "cf1", "cf2"} <= set(st.base)
    assert len(st.base) == 9


@pytest.mark.parametrize("model", ["arm2", "double_pendulum"])
def test_synthetic_base_parameters_are_recovered_within_calibrated_errors(model: str) -> None:
    if model not in MODELS_WITH_REGRESSOR:
        pytest.skip(f"no {model} model")
    params = pendulum.mechanism(model).defaults
    true = _base_values(model, params)
    covered = []
    for seed in range(12):
        result = identify([_synthetic(model, params, seed)], model=model)
        covered.append(np.abs(result.estimate - true) <= 2 * result.standard_error)
        assert np.all(np.abs(result.estimate - true) <= 5 * result.standard_error)
    coverage = float(np.mean(covered))
    assert 0.8 <= coverage <= 1.0, coverage
    # the errors are not absurdly wide either: what they call precise is within 10 %
    precise = true > 20 * result.standard_error
    assert precise.sum() >= len(true) // 2
    np.testing.assert_allclose(result.estimate[precise], true[precise], rtol=0.1)


def test_lowpass_rows_is_scipys_zero_phase_filter_and_contiguous() -> None:
    # sosfiltfilt returns a reversed view; a regressor held in one is no BLAS operand and made every
    # product over it a slow loop (0.4 s of the 10^6-sample benchmark): the rows come back contiguous
    from scipy.signal import butter, sosfiltfilt

    rng = np.random.default_rng(1)
    rows = rng.standard_normal((3, 2000))
    filtering = Filtering(cutoff=8.0, order=4)
    out = lowpass_rows(rows, 0.002, filtering)
    assert out.flags["C_CONTIGUOUS"] and out.strides[-1] == 8
    sos = butter(4, 8.0 / 250.0, output="sos")
    np.testing.assert_allclose(out, sosfiltfilt(sos, rows, axis=-1, padlen=15), rtol=0, atol=1e-13)
    assert lowpass_rows(rows, 0.002, Filtering(cutoff=None)) is rows
    with pytest.raises(ValueError, match="Nyquist"):
        lowpass_rows(rows, 0.002, Filtering(cutoff=300.0))


@pytest.mark.parametrize("model", MODELS_WITH_REGRESSOR)
def test_the_filtered_regressor_rows_are_the_filtered_dense_regressor(model: str) -> None:
    # the fit's products over the nonzero entries held as rows equal those of the filtered
    # (samples, joints, base) regressor the fit used to build: normal equations, predictions,
    # batch-means scores
    from scipy.signal import butter, sosfiltfilt

    params = pendulum.mechanism(model).defaults
    st = structure(model)
    run = _synthetic(model, params, 5, duration=3.0)
    filtering = Filtering()
    engine = get_backend("c", model)
    p_fixed = np.array([params[n] for n in st.fixed])
    prep, reg = _filtered_regressor(engine, run, p_fixed, filtering)
    whole = prepare(run, filtering, trim=False)
    raw = evaluate(engine, "regressor", whole.state, whole.ddq, p_fixed)[0]
    sos = butter(filtering.order, filtering.cutoff / 250.0, output="sos")
    cut = int(round(filtering.trim / 0.002))
    dense = sosfiltfilt(sos, raw, axis=0, padlen=15)[cut:-cut]
    np.testing.assert_allclose(reg.dense(), dense, rtol=0, atol=1e-12 * max(1.0, np.abs(dense).max()))
    np.testing.assert_array_equal(prep.tau, prepare(run, filtering).tau)
    grams, rhss = reg.normal_equations(prep.tau)
    scale = max(1.0, np.abs(dense).max()) ** 2 * dense.shape[0]
    np.testing.assert_allclose(grams, np.einsum("tjk,tjl->jkl", dense, dense), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(rhss, np.einsum("tjk,tj->jk", dense, prep.tau), rtol=1e-10, atol=1e-9)
    estimate = np.random.default_rng(2).uniform(0.5, 1.5, len(st.base))
    np.testing.assert_allclose(reg.predict(estimate), dense @ estimate, rtol=1e-12, atol=1e-12)
    error = np.random.default_rng(3).standard_normal(prep.tau.shape)
    blocks = np.add.reduceat(np.einsum("tjk,tj->tk", dense, error), np.arange(0, dense.shape[0], 100), axis=0)
    np.testing.assert_allclose(reg.block_scores(error, 100), blocks, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("model", MODELS_WITH_REGRESSOR)
def test_only_the_regressor_entries_others_are_not_combinations_of_are_filtered(model: str) -> None:
    # the combinations found at the seeded probes hold at states they were not found at
    st = structure(model)
    params = pendulum.mechanism(model).defaults
    p_fixed = tuple(float(params[n]) for n in st.fixed)
    used, kept, mix = _structure_of_entries(model, "c", p_fixed)
    rng = np.random.default_rng(11)
    x, qdd = rng.uniform(-4, 4, (200, 2 * st.dof)), rng.uniform(-4, 4, (200, st.dof))
    values = evaluate(get_backend("c", model), "regressor", x, qdd, np.array(p_fixed))[0].reshape(200, -1)
    assert not np.any(np.delete(values, used, axis=1))
    np.testing.assert_allclose(values[:, used[kept]] @ mix.T, values[:, used], rtol=1e-12, atol=1e-12)
    if model == "double_pendulum":
        # I2's entries (qdd1 + qdd2 at both joints) and the shoulder's Ir entry are combinations of
        # the shoulder's I1 + l1^2 m2 entry (qdd1) and the elbow's Ir entry (gr^2 qdd2 - gr qdd1)
        assert (used.size, kept.size) == (12, 9)


def test_prepare_filters_every_signal_as_a_column_filter_would() -> None:
    from scipy.signal import butter, savgol_filter, sosfiltfilt

    run = _synthetic("arm2", pendulum.mechanism("arm2").defaults, 4, duration=2.0)
    prep = prepare(run, Filtering(), trim=False)
    sos = butter(4, 8.0 / 250.0, output="sos")
    for got, raw in ((prep.q, run.q), (prep.dq, run.dq), (prep.tau, run.tau)):
        assert got.flags["C_CONTIGUOUS"]
        np.testing.assert_allclose(got, sosfiltfilt(sos, raw, axis=0, padlen=15), rtol=0, atol=1e-12)
    expected = savgol_filter(prep.dq, 25, 3, deriv=1, delta=0.002, axis=0)
    np.testing.assert_allclose(prep.ddq, expected, rtol=0, atol=1e-12)  # measured 5.6e-14, |ddq| ~ 6


def test_bounds_keep_a_friction_nonnegative_and_say_so() -> None:
    params = pendulum.mechanism("arm2").defaults | {"b1": 0.0}
    for seed in range(20):
        run = _synthetic("arm2", params, seed, duration=4.0, noise=0.05)
        free = identify([run], model="arm2", bounds=False)
        if free.estimate[0] < 0:
            break
    else:
        pytest.fail("no seed gives a negative b1 without bounds")
    bounded = identify([run], model="arm2")
    assert bounded.estimate[0] == 0.0 and bounded.active[0]
    assert bounded.lower_bounds[0] == 0.0
    assert bounded.parameters["b1"] == 0.0


def _write(path: Path, run: MeasuredRun, layout: str) -> Path:
    n = run.dof
    pattern = {"rig": ("pos_meas{}", "vel_meas{}", "tau_meas{}"), "generic": ("q{}", "dq{}", "tau{}")}[layout]
    names = ["time"] + [p.format(j + 1) for p in pattern for j in range(n)]
    data = np.column_stack([run.time, run.q, run.dq, run.tau])
    if layout == "rig":  # the rig's files carry more columns, in their own order
        names.insert(1, "pos_filt1")
        data = np.insert(data, 1, 0.0, axis=1)
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="")
    return path


def test_both_layouts_read_the_same(tmp_path: Path) -> None:
    run = _synthetic("arm2", pendulum.mechanism("arm2").defaults, 1, duration=3.0)
    rig = read_run(_write(tmp_path / "rig.csv", run, "rig"), 2)
    generic = read_run(_write(tmp_path / "generic.csv", run, "generic"), 2)
    assert (rig.layout, generic.layout) == ("rig", "generic")
    for a, b in ((rig.q, generic.q), (rig.dq, generic.dq), (rig.tau, generic.tau)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(rig.tau, run.tau, rtol=1e-15)


def _lines(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,q1,dq1,dq2,tau1,tau2\n0,0,0,0,0,0\n", "lacks the columns q2"),
        (
            "time,q1,q2,dq1,dq2,tau1,tau2\n0,0,0,0,0,0,0\n0.002,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n",
            "increase strictly",
        ),
        ("time,q1,q2,dq1,dq2,tau1,tau2\n0,0,0,0,0,0,0\n0.002,0,nan,0,0,0,0\n", "row 2 holds a NaN"),
        ("time,q1,q2,dq1,dq2,tau1,tau2\n0,0,0,0,0,0,0\n", "1 sample"),
        ("time,q1,q2,q3,dq1,dq2,tau1,tau2\n0,0,0,0,0,0,0,0\n", "more joints"),
        ("t,x\n0,0\n", "no 'time' column"),
    ],
)
def test_bad_files_are_one_clear_error(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        identify([_lines(tmp_path, text)], model="arm2")


def test_runs_of_different_rigs_are_refused(tmp_path: Path) -> None:
    params = pendulum.mechanism("arm2").defaults
    a = _synthetic("arm2", params, 1, duration=2.0)
    b = checked_run("other", a.time * 2.0, a.q, a.dq, a.tau)
    with pytest.raises(ValueError, match="different rigs"):
        identify([a, b], model="arm2")


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _lines(tmp_path, "time,q1,q2\n0,0,0\n")
    assert main(["identify", str(bad), "--model", "arm2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lacks the columns" in err
    assert main(["identify", str(bad), "--model", "arm2", "--fixed", "m1=1", "--out", str(tmp_path)]) == 2
    assert "is identified from the data" in capsys.readouterr().err
    # an unknown model is a KeyError in the API, and one line and exit 2 in the CLI
    with pytest.raises(KeyError, match=r"model must be one of \[.*'arm2'.*\], got 'arm9'"):
        identify([bad], model="arm9")
    assert main(["identify", str(bad), "--model", "arm9", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "model must be one of" in err and "'arm9'" in err


@pytest.mark.skipif(len(RUNS) < 2 or "double_pendulum" not in MODELS_WITH_REGRESSOR, reason="no rig data")
def test_the_rig_runs_predict_each_other(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # trained on run 01, run 00's torques within the targets (0.15 and 0.06 N m RMS); trained on
    # run 00, whose shoulder swings only +-0.4 rad, run 01's are not (0.25, 0.11): still well under
    # what plain least squares gives (0.37, 0.12). The two runs' friction and torque offset differ by
    # more than their errors allow (the README's identification section): no setting chosen on run 00
    # alone reaches the targets, so this is the guard that nothing got worse
    limits = {(RUNS[1], RUNS[0]): (0.15, 0.06), (RUNS[0], RUNS[1]): (0.26, 0.12)}
    for (train, check), (limit1, limit2) in limits.items():
        result = identify([train], model="double_pendulum", fixed=RIG_FIXED, validate=[check])
        rms = result.validation[0]["torque_rms"]
        assert rms[0] <= limit1 and rms[1] <= limit2, rms
        assert result.reconstruction["exact"]
        careless = identify([train], model="double_pendulum", fixed=RIG_FIXED, validate=[check], bounds=False)
        assert careless.validation[0]["torque_rms"][0] >= rms[0] - 1e-9
    out = tmp_path / "ident"
    argv = ["identify", str(RUNS[0]), "--model", "double_pendulum", "--fixed", "l1=0.3", "l2=0.2", "gr=6"]
    assert main([*argv, "g=9.81", "--validate", str(RUNS[1]), "--out", str(out)]) == 0
    report = json.loads((out / "identification.json").read_text())
    assert report["fixed"]["l1"] == {"value": 0.3, "source": "given"}
    for name in ("torque_fit.png", "residuals.png", "validation_torque.png", "replay.png"):
        assert (out / name).stat().st_size > 1000
    params = pendulum.load_parameters(out / "parameters.yaml", "double_pendulum")
    assert params["l1"] == 0.3 and params["I2"] >= params["m2"] * params["r2"] ** 2
    capsys.readouterr()
    assert main(["simulate", "--model", "double_pendulum", "--params", str(out / "parameters.yaml")]) == 0


@pytest.mark.parametrize("model", MODELS_WITH_REGRESSOR)
def test_the_repr_is_compact_for_every_model(model: str) -> None:
    params = pendulum.mechanism(model).defaults
    result = identify([_synthetic(model, params, 0, duration=2.0)], model=model)
    text = repr(result)
    assert len(text) <= 200, text
    assert text.startswith(f"Identification({model!r}, samples={result.samples}, files=1, condition_number=")


def test_the_figures_are_the_presentations_and_written_with_the_set(tmp_path: Path) -> None:
    from pendulum.paper import figures
    from pendulum.studies import identification

    assert not hasattr(identification, "_figures")  # studies compute; the presentation draws
    model = MODELS_WITH_REGRESSOR[0]
    result = identify([_synthetic(model, pendulum.mechanism(model).defaults, 1, duration=2.0)], model=model)
    bare = identification.write_identification(result, tmp_path / "bare")
    assert [p.name for p in bare] == ["identification.json", "parameters.yaml"]
    files = figures.identification_files(result)
    assert sorted(files) == sorted(identification.OUTPUT_FILES[2:])
    written = identification.write_identification(result, tmp_path / "full", files=files)
    assert [p.name for p in written] == list(identification.OUTPUT_FILES)
    with pytest.raises(ValueError, match=r"files: \['notes.txt'\] are not figures of the set"):
        identification.write_identification(result, tmp_path / "x", files={"notes.txt": lambda path: None})


def _loop_eigenvalues(model: str, K: np.ndarray, plant: np.ndarray, controller: np.ndarray) -> np.ndarray:
    """The computed-torque loop linearised at rest, straight from the generated Jacobian."""
    n = K.shape[0]
    zeros = (np.zeros(2 * n), np.zeros(2 * n), np.zeros(n))
    (A,) = evaluate(get_backend("c", model), "closed_loop_jacobian", *zeros, K.ravel(), plant, controller)
    return np.asarray(np.linalg.eigvals(A.reshape(2 * n, 2 * n)))


@pytest.mark.skipif("double_pendulum" not in MODELS_WITH_REGRESSOR, reason="no double_pendulum model")
def test_the_margin_verdict_agrees_with_the_loops_eigenvalues_at_the_interval_ends() -> None:
    from pendulum.studies.identification import CONFIDENCE_Z, physical_covariance

    model = "double_pendulum"
    mech = pendulum.mechanism(model)
    good = identify([_synthetic(model, mech.defaults, 1, duration=4.0, noise=0.002)], model=model)
    poor = identify([_synthetic(model, mech.defaults, 1, duration=2.0, noise=1.0)], model=model)
    assert good.margin_verdict is not None and poor.margin_verdict is not None
    assert good.margin_verdict["verdict"] == "inside" and not good.margin_verdict["outside"]
    assert poor.margin_verdict["verdict"] == "outside" and len(poor.margin_verdict["outside"]) >= 3
    K = mech.lq_gains(20.0, 20.0, 1.0)
    np.testing.assert_allclose(good.margin_verdict["K"], K)
    for result in (good, poor):
        names, cov = physical_covariance(result)
        ctrl = np.array([result.parameters[n] for n in mech.parameter_names])
        for name, row in result.margin_verdict["parameters"].items():
            j = mech.parameter_names.index(name)
            est, sigma = result.parameters[name], float(np.sqrt(cov[names.index(name), names.index(name)]))
            assert row["sigma"] == pytest.approx(sigma)
            low, high = est - CONFIDENCE_Z * sigma, est + CONFIDENCE_Z * sigma
            assert row["ratio_range"][0] == pytest.approx(est / high)
            assert row["ratio_range"][1] == (None if low <= 0 else pytest.approx(est / low))
            # the independent route: the plant at each end of the interval, the controller at the estimate
            stable = []
            for edge in (max(low, 0.0), high):
                if edge <= 0 and mech.rules[name] == "positive":
                    stable.append(False)  # a mass the data do not bound away from 0
                    continue
                plant = ctrl.copy()
                plant[j] = edge
                lam = _loop_eigenvalues(model, K, plant, ctrl)
                stable.append(bool(np.all(np.isfinite(lam)) and lam.real.max() < 0))
            assert (row["verdict"] == "inside") == all(stable), (name, row)
    worst = good.margin_verdict["worst"]
    assert 0 < worst["margin_use"] < 1


@pytest.mark.slow  # the CLI draws the figures
def test_the_margin_verdict_takes_the_design_and_says_which(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = "double_pendulum"
    if model not in MODELS_WITH_REGRESSOR:
        pytest.skip("no double_pendulum model")
    run = _synthetic(model, pendulum.mechanism(model).defaults, 2, duration=2.0, noise=0.002)
    result = identify([run], model=model, design_weights=(5.0, 5.0, 10.0))
    verdict = result.margin_verdict
    assert verdict is not None and verdict["design"]["weights"] == {"Q1": 5.0, "Q2": 5.0, "R": 10.0}
    with pytest.raises(ValueError, match="not both"):
        identify([run], model=model, design_K=[[1, 2], [1, 2]], design_weights=(1, 1, 1))
    with pytest.raises(ValueError, match="design_K must have shape"):
        identify([run], model=model, design_K=[1, 2])
    # a model without a motor at every joint has no design, and says so when one is asked for
    if "acrobot" in MODELS_WITH_REGRESSOR:
        arun = _synthetic("acrobot", pendulum.mechanism("acrobot").defaults, 2, duration=2.0)
        assert identify([arun], model="acrobot").margin_verdict is None
        with pytest.raises(ValueError, match="no motor at every joint"):
            identify([arun], model="acrobot", design_weights=(1, 1, 1))
    path = _write(tmp_path / "run.csv", run, "generic")
    argv = ["identify", str(path), "--model", model, "--out", str(tmp_path / "o")]
    argv += ["--design-K", "4", "5", "4", "5"]
    assert main(argv) == 0
    line = [text for text in capsys.readouterr().out.splitlines() if "margins (" in text]
    assert len(line) == 1 and "K=[[4.0, 5.0], [4.0, 5.0]]" in line[0] and "stability margins" in line[0]
    report = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert report["margin_verdict"]["K"] == [[4.0, 5.0], [4.0, 5.0]]
    assert report["margin_verdict"]["verdict"] in ("inside", "outside")
    assert main([*argv[:-5], "--design-K", "4", "5", "4"]) == 2
    assert "two gains per joint" in capsys.readouterr().err
