"""Torque saturation and measurement noise in the C driver (issue 10, item 4).

Each behaviour is checked against an independent route: a Python RK4 of the saturated, noisy
loop written from the generated point functions (tracking_control, xdot, reference_sinusoid) and
the generator's own draws, so that clipping, what the controller sees, and how the noise is held
over a step are all pinned down; then the invariances (threads, slices, zero std, huge limits).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.core.backends import evaluate, get_backend
from pendulum.core.reference import PAPER_REFERENCE

K = pendulum.lq_gains(20.0, 20.0, 1.0)
P = pendulum.PendulumParams().as_array()
DT = 1e-3
#: Python RK4 against the C driver: the same operations on the same generated expressions, the
#: point functions instead of the lane functions, summed in another order by NumPy: the measured
#: difference is at most 6e-16 (arm2), and 1e-13 still fails a single misplaced draw or clip.
AGREE = 1e-13


def same(a: object, b: object) -> bool:
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


def batch_fields(result: pendulum.BatchResult) -> list[np.ndarray]:
    fields = [
        result.final_state,
        result.rms_error,
        result.max_abs_error_after,
        result.max_abs_torque,
        result.diverged,
        result.diverged_time,
    ]
    return fields + ([] if result.trajectories is None else [result.trajectories])


def assert_bitwise(a: pendulum.BatchResult, b: pendulum.BatchResult) -> None:
    for x, y in zip(batch_fields(a), batch_fields(b), strict=True):
        assert same(x, y)


def python_rk4(
    model: str,
    gains: np.ndarray,
    params: np.ndarray,
    sinusoid: np.ndarray,
    x0: np.ndarray,
    n_steps: int,
    tau_max: np.ndarray,
    std: np.ndarray,
    seed: int,
    hold: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """States (n + 1, 2 NQ) and applied torques (n + 1, NU) of the saturated loop with noise:
    the controller sees x + std z_k (z of step k held over its four stages; with ``hold``, drawn
    at each sample and the torque held), the plant integrates x."""
    backend = get_backend("c", model)
    z = pendulum.measurement_noise(np.arange(n_steps + 1), 0, seed, model)

    def ref(half: int) -> tuple[np.ndarray, np.ndarray]:
        x_ref, a_ref = evaluate(backend, "reference_sinusoid", np.array([0.5 * half * DT]), sinusoid)
        return x_ref, a_ref

    def control(x: np.ndarray, k: int, half: int) -> np.ndarray:
        x_ref, a_ref = ref(half)
        (u,) = evaluate(backend, "tracking_control", x + std * z[k], x_ref, a_ref, gains, params)
        return np.clip(u, -tau_max, tau_max)

    def xdot(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return evaluate(backend, "xdot", x, u, params)[0]

    x = x0.astype(float).copy()
    states, torques = [x.copy()], []
    held = np.zeros_like(tau_max)
    for k in range(n_steps + 1):
        if hold:
            if k % hold == 0:
                held = control(x, k, 2 * k)
            torques.append(held)
            if k == n_steps:
                break
            k1 = xdot(x, held)
            k2 = xdot(x + 0.5 * DT * k1, held)
            k3 = xdot(x + 0.5 * DT * k2, held)
            k4 = xdot(x + DT * k3, held)
        else:
            u = control(x, k, 2 * k)
            torques.append(u)
            if k == n_steps:
                break
            k1 = xdot(x, u)
            xs = x + 0.5 * DT * k1
            k2 = xdot(xs, control(xs, k, 2 * k + 1))
            xs = x + 0.5 * DT * k2
            k3 = xdot(xs, control(xs, k, 2 * k + 1))
            xs = x + DT * k3
            k4 = xdot(xs, control(xs, k, 2 * k + 2))
        x = x + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        states.append(x.copy())
    return np.array(states), np.array(torques)


# ------------------------------------------------------------------ against an independent route


@pytest.mark.parametrize("hold", [0, 10])
def test_the_pendulum_matches_a_python_rk4_of_the_saturated_noisy_loop(hold):
    tau_max, std, seed = 0.01, np.array([0.02, 0.05]), 12345
    run = pendulum.simulate(
        pendulum.Controller(tuple(K)),
        t_final=2.0,
        dt=DT,
        tau_max=tau_max,
        noise_std=std,
        seed=seed,
        control_period=hold * DT if hold else None,
    )
    states, torques = python_rk4(
        "pendulum", K, P, PAPER_REFERENCE.as_array(), np.zeros(2), 2000, np.array([tau_max]), std, seed, hold
    )
    assert np.abs(run.theta - states[:, 0]).max() <= AGREE
    assert np.abs(run.dtheta - states[:, 1]).max() <= AGREE
    assert np.abs(run.tau - torques[:, 0]).max() <= AGREE
    # the limit binds (the run is saturated), and is never exceeded
    assert run.max_abs_torque == tau_max and np.abs(run.tau).max() == tau_max


def test_an_arm_matches_a_python_rk4_per_joint_limits_and_noise():
    arm = pendulum.mechanism("arm2")
    gains = arm.lq_gains(20.0, 20.0, 1.0)
    limits = np.array([0.05, 0.02])
    std = np.array([[0.01, 0.03], [0.002, 0.04]])  # a row [std q_i, std qd_i] per joint
    run = arm.simulate(
        K=gains, t_final=2.0, dt=DT, tau_max=limits, noise_std=std, seed=9, control_period=5 * DT
    )
    params = arm.params()
    sinusoid = np.tile(PAPER_REFERENCE.as_array(), 2)
    state_std = np.concatenate([std[:, 0], std[:, 1]])  # q_1, q_2, qd_1, qd_2
    states, torques = python_rk4(
        "arm2", gains.ravel(), params, sinusoid, np.zeros(4), 2000, limits, state_std, 9, 5
    )
    assert np.abs(np.hstack([run.q, run.qd]) - states).max() <= AGREE
    assert np.abs(run.tau - torques).max() <= AGREE
    assert np.all(np.abs(run.tau) <= limits) and np.any(np.abs(run.tau) == limits)


def test_the_metrics_judge_the_true_state_not_the_measurement():
    """rms_error from the recorded true state, by the trapezoid rule, equals the summary's."""
    run = pendulum.simulate(pendulum.Controller(tuple(K)), t_final=2.0, dt=DT, noise_std=(0.05, 0.1), seed=3)
    e2 = run.error**2
    rms = math.sqrt((e2.sum() - 0.5 * (e2[0] + e2[-1])) / (len(e2) - 1))
    assert run.rms_error == pytest.approx(rms, rel=1e-12)


# ------------------------------------------------------------------ saturation


def test_saturation_is_never_exceeded_per_trajectory():
    limits = np.array([0.004, 0.008, 0.012, 0.5, np.inf])
    for period in (None, 0.01):
        batch = pendulum.simulate_batch(
            K=K, n=5, tau_max=limits, t_final=3.0, record_every=1, control_period=period
        )
        assert batch.trajectories is not None
        tau = np.abs(batch.trajectories[:, :, 2])
        assert np.all(tau.max(axis=1) <= limits) and np.all(batch.max_abs_torque <= limits)
        assert np.array_equal(batch.max_abs_torque[:3], limits[:3])  # binding where small
        assert np.array_equal(batch.max_abs_torque, tau.max(axis=1))


def test_a_limit_that_never_binds_is_bitwise_no_limit():
    """Continuous control: a lane within its limit keeps the fused closed_loop, bit for bit, on
    every model. Sampled-data control: the torque of a lane with effects is a scalar evaluation of
    tracking_control, and the plain loop's is the compiler's inlined _lanes call; the two agree bit
    for bit where that call uses the scalar sin (the pendulum, arm3) and to an ulp where GCC gave it
    the SIMD sin (arm2 in the baseline build): within 1e-14 then, a few ulps of these O(1) values."""
    for period in (None, 0.01):
        plain = pendulum.simulate_batch(K=K, n=6, record_every=7, control_period=period)
        huge = pendulum.simulate_batch(K=K, n=6, record_every=7, control_period=period, tau_max=1e300)
        assert_bitwise(plain, huge)
        for name in ("arm2", "arm3"):
            arm = pendulum.mechanism(name)
            gains = arm.lq_gains(20.0, 20.0, 1.0)
            kw = {"K": gains, "n": 5, "record_every": 9, "t_final": 2.0, "control_period": period}
            plain = arm.simulate_batch(**kw)  # type: ignore[arg-type]
            huge = arm.simulate_batch(**kw, tau_max=1e300)  # type: ignore[arg-type]
            if period is None or name == "arm3":
                assert_bitwise(plain, huge)
            else:
                assert np.array_equal(plain.diverged, huge.diverged)
                for a, b in zip(batch_fields(plain)[:4], batch_fields(huge)[:4]):
                    assert np.abs(a - b).max() <= 1e-14
                assert plain.trajectories is not None and huge.trajectories is not None
                assert np.abs(plain.trajectories - huge.trajectories).max() <= 1e-14


def test_saturation_limits_an_open_loop_torque():
    torque = np.full(1001, 0.3)
    run = pendulum.simulate(torque=torque, t_final=1.0, dt=DT, tau_max=0.1)
    clipped = pendulum.simulate(torque=np.full(1001, 0.1), t_final=1.0, dt=DT)
    assert np.array_equal(run.theta, clipped.theta) and np.all(run.tau == 0.1)


# ------------------------------------------------------------------ noise


def test_the_generator_is_standard_normal_within_stated_bounds():
    """100 000 draws (50 000 steps of the two entries): with N draws the mean, variance,
    correlations and kurtosis are within 5 standard errors (sqrt(1/N), sqrt(2/N), sqrt(1/N),
    sqrt(24/N)), and the Kolmogorov-Smirnov distance within its 0.1 % critical value 1.95/sqrt(N)."""
    z = pendulum.measurement_noise(np.arange(50_000), trajectory=3, seed=11)
    flat = z.ravel()
    n = flat.size
    assert abs(flat.mean()) <= 5 / math.sqrt(n)
    assert abs(flat.var() - 1) <= 5 * math.sqrt(2 / n)
    assert abs(np.mean(flat**4) / flat.var() ** 2 - 3) <= 5 * math.sqrt(24 / n)
    steps = len(z)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) <= 5 / math.sqrt(steps)  # the Box-Muller pair
    assert abs(np.corrcoef(z[:-1, 0], z[1:, 0])[0, 1]) <= 5 / math.sqrt(steps)  # step to step
    other = pendulum.measurement_noise(np.arange(50_000), trajectory=4, seed=11)
    assert abs(np.corrcoef(z[:, 0], other[:, 0])[0, 1]) <= 5 / math.sqrt(steps)  # trajectory to trajectory
    reseeded = pendulum.measurement_noise(np.arange(50_000), trajectory=3, seed=12)
    assert abs(np.corrcoef(z[:, 0], reseeded[:, 0])[0, 1]) <= 5 / math.sqrt(steps)
    ordered = np.sort(flat)
    cdf = 0.5 * (1 + np.vectorize(math.erf)(ordered / math.sqrt(2)))
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks <= 1.95 / math.sqrt(n)


def test_the_noise_is_a_function_of_seed_trajectory_and_step_only():
    steps = np.array([5, 0, 5, 123456789])
    z = pendulum.measurement_noise(steps, trajectory=7, seed=1)
    assert np.array_equal(z[0], z[2]) and not np.array_equal(z[0], z[1])
    assert np.array_equal(z[3], pendulum.measurement_noise(np.array([123456789]), 7, 1)[0])
    assert np.isfinite(z).all() and z.shape == (4, 2)
    assert pendulum.measurement_noise(np.arange(3), 0, 0, "arm3").shape == (3, 6)


def test_zero_std_is_bitwise_no_noise_even_beside_noisy_trajectories():
    plain = pendulum.simulate_batch(K=K, n=9, record_every=5, t_final=2.0)
    zero = pendulum.simulate_batch(K=K, n=9, record_every=5, t_final=2.0, noise_std=(0.0, 0.0), seed=4)
    assert_bitwise(plain, zero)
    # quiet rows (std 0) in the same blocks as noisy rows run the noiseless loop, bit for bit
    std = np.zeros((9, 2))
    std[::2] = (0.01, 0.02)
    mixed = pendulum.simulate_batch(K=K, n=9, record_every=5, t_final=2.0, noise_std=std, seed=4)
    quiet = np.arange(9) % 2 == 1
    for a, b in zip(batch_fields(plain), batch_fields(mixed)):
        assert same(a[quiet], b[quiet])
    assert not np.any(plain.rms_error[~quiet] == mixed.rms_error[~quiet])
    for period in (None, 0.01):  # with saturation too, sampled-data too
        a = pendulum.simulate_batch(K=K, n=5, t_final=2.0, tau_max=0.01, control_period=period)
        b = pendulum.simulate_batch(
            K=K, n=5, t_final=2.0, tau_max=0.01, control_period=period, noise_std=std[:5] * 0
        )
        assert_bitwise(a, b)


def test_noise_changes_the_run_and_the_seed_changes_the_noise():
    kw = {"K": K, "n": 2, "t_final": 2.0, "noise_std": (0.01, 0.01)}
    a, b, c = (pendulum.simulate_batch(**kw, seed=s) for s in (1, 1, 2))  # type: ignore[arg-type]
    assert_bitwise(a, b)
    assert not same(a.rms_error, c.rms_error)
    assert a.rms_error[0] != a.rms_error[1]  # trajectories 0 and 1 see different noise


# ------------------------------------------------------------------ invariances


def _noisy_batch(**kw: object) -> pendulum.BatchResult:
    rng = np.random.default_rng(5)
    n = 37  # not a multiple of any build's lanes
    return pendulum.simulate_batch(
        rng.normal(0.0, 0.05, (n, 2)),
        K=K,
        t_final=2.0,
        record_every=50,
        tau_max=rng.uniform(0.005, 0.03, n),
        noise_std=rng.uniform(0.0, 0.02, (n, 2)),
        seed=2**64 - 1,
        **kw,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("period", [None, 0.004])
def test_bitwise_equal_across_thread_counts(period):
    runs = [_noisy_batch(threads=t, control_period=period) for t in (1, 2, 3)]
    assert_bitwise(runs[0], runs[1])
    assert_bitwise(runs[0], runs[2])


def test_a_slice_run_with_its_offset_is_bitwise_the_batch():
    rng = np.random.default_rng(6)
    n = 37
    x0 = rng.normal(0.0, 0.05, (n, 2))
    limits = rng.uniform(0.005, 0.03, n)
    std = rng.uniform(0.0, 0.02, (n, 2))
    whole = pendulum.simulate_batch(
        x0, K=K, t_final=2.0, record_every=50, tau_max=limits, noise_std=std, seed=8
    )
    for start, stop in [(0, 10), (10, 11), (11, 37)]:
        part = pendulum.simulate_batch(
            x0[start:stop],
            K=K,
            t_final=2.0,
            record_every=50,
            tau_max=limits[start:stop],
            noise_std=std[start:stop],
            seed=8,
            trajectory_offset=start,
        )
        for a, b in zip(batch_fields(whole), batch_fields(part)):
            assert same(a[start:stop], b)
    # without its offset a slice gets other noise
    moved = pendulum.simulate_batch(
        x0[10:20], K=K, t_final=2.0, tau_max=limits[10:20], noise_std=std[10:20], seed=8
    )
    assert not same(moved.rms_error, whole.rms_error[10:20])


def test_simulate_is_trajectory_zero_of_the_batch():
    one = pendulum.simulate(
        pendulum.Controller(tuple(K)), t_final=2.0, tau_max=0.01, noise_std=(0.01, 0.03), seed=5
    )
    batch = pendulum.simulate_batch(
        K=K, n=3, t_final=2.0, tau_max=0.01, noise_std=(0.01, 0.03), seed=5, record_every=1
    )
    assert batch.trajectories is not None
    assert np.array_equal(one.theta, batch.trajectories[0, :, 0]) and np.array_equal(
        one.tau, batch.trajectories[0, :, 2]
    )
    assert one.info["tau_max"] == 0.01 and one.info["noise_std"] == [0.01, 0.03] and one.info["seed"] == 5


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tau_max": -1.0}, "tau_max must be > 0"),
        ({"tau_max": 0.0}, "tau_max must be > 0"),
        ({"tau_max": math.nan}, "tau_max must be finite"),
        ({"tau_max": -math.inf}, "tau_max must be finite"),
        ({"tau_max": True}, "tau_max must be a real number"),
        ({"tau_max": [0.1, True]}, "bool"),
        ({"tau_max": "1"}, "tau_max must be an array of real numbers"),
        ({"tau_max": np.ones((2, 2))}, r"tau_max must be a scalar or \(N,\)"),
        ({"tau_max": np.array([0.1, -np.inf])}, "tau_max must be finite"),
        ({"noise_std": (-0.1, 0.0)}, "noise_std must be >= 0"),
        ({"noise_std": (math.nan, 0.0)}, "noise_std must be finite"),
        ({"noise_std": (0.1,)}, r"noise_std must be \(2,\) or \(N, 2\)"),
        ({"noise_std": (0.1, False)}, "bool"),
        ({"noise_std": (0.1, 0.1), "seed": -1}, "seed must be in 0 .. 2"),
        ({"noise_std": (0.1, 0.1), "seed": 2**64}, "seed must be in 0 .. 2"),
        ({"noise_std": (0.1, 0.1), "seed": 1.0}, "seed must be an integer"),
        ({"noise_std": (0.1, 0.1), "seed": True}, "seed must be an integer"),
        ({"noise_std": (0.1, 0.1), "seed": None}, "seed must be an integer"),
        ({"trajectory_offset": -1}, "trajectory_offset must be >= 0"),
        ({"trajectory_offset": True}, "trajectory_offset must be an integer"),
        ({"trajectory_offset": 2**63 - 2}, r"trajectory_offset \+ N must be <= 2\^63 - 1"),
        ({"tau_max": np.full(3, 0.1)}, "disagrees with the inputs. N = 3"),
    ],
)
def test_bad_inputs_are_refused_before_c(kwargs, message):
    with pytest.raises(ValueError, match=message):
        pendulum.simulate_batch(K=K, n=2, t_final=0.1, **kwargs)


def test_inf_is_no_limit_and_broadcasts():
    plain = pendulum.simulate_batch(K=K, n=2, t_final=0.5)
    assert_bitwise(plain, pendulum.simulate_batch(K=K, n=2, t_final=0.5, tau_max=math.inf))
    assert_bitwise(plain, pendulum.simulate_batch(K=K, n=2, t_final=0.5, tau_max=np.array([np.inf, np.inf])))


def test_noise_and_limits_refused_where_they_mean_nothing():
    with pytest.raises(ValueError, match="an open-loop torque has none"):
        pendulum.simulate(torque=np.zeros(101), t_final=0.1, noise_std=(0.1, 0.1))
    with pytest.raises(ValueError, match="a Python controller"):
        pendulum.simulate(control=lambda t, x, r, a: 0.0, t_final=0.1, tau_max=1.0)
    arm = pendulum.mechanism("arm2")
    with pytest.raises(ValueError, match="a Python control"):
        arm.simulate(control=lambda t, x, r, a: np.zeros(2), t_final=0.1, noise_std=(0.1, 0.1))
    with pytest.raises(ValueError, match=r"noise_std must be \(2,\), \(2, 2\) or \(N, 2, 2\)"):
        arm.simulate_batch(K=arm.lq_gains(1, 1, 1), t_final=0.1, noise_std=np.ones(4))
    with pytest.raises(ValueError, match=r"tau_max must be a scalar, \(2,\) or \(N, 2\)"):
        arm.simulate_batch(K=arm.lq_gains(1, 1, 1), t_final=0.1, tau_max=np.ones(3))


# ------------------------------------------------------------------ CLI


def test_cli_flags_match_the_api(capsys):
    code = main(
        [
            "simulate",
            "--tau-max",
            "0.01",
            "--noise-std",
            "0.01",
            "0.03",
            "--seed",
            "5",
            "--t-final",
            "2",
            "--json",
            "-",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    api = pendulum.simulate(
        pendulum.Controller(tuple(K)), t_final=2.0, tau_max=0.01, noise_std=(0.01, 0.03), seed=5
    )
    assert data["max_abs_torque"] == 0.01 and data["rms_error"] == api.rms_error
    assert data["tau"] == api.tau.tolist() and data["info"]["seed"] == 5


def test_cli_flags_for_an_arm(capsys):
    argv = [
        "simulate",
        "--model",
        "arm2",
        "--tau-max",
        "0.02",
        "--noise-std",
        "0.001",
        "0.002",
        "--t-final",
        "1",
    ]
    assert main([*argv, "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["max_abs_torque"] == 0.02 and data["tau_max"] == 0.02 and data["noise_std"] == [0.001, 0.002]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--tau-max", "-1"], "tau_max must be > 0"),
        (["--tau-max", "nan"], "tau_max must be finite"),
        (["--noise-std", "-0.1", "0"], "noise_std must be >= 0"),
        (["--noise-std", "0.1"], "expected 2 arguments"),
        (["--noise-std", "0.1", "0.1", "--seed", "-1"], "seed must be in 0"),
        (["--seed", "1.5"], "invalid int value"),
    ],
)
def test_cli_bad_flags_are_one_line_and_exit_2(capsys, argv, message):
    assert main(["simulate", "--t-final", "0.1", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and err.startswith("pendulum")


def test_the_driver_leaves_the_floating_point_state_clean():
    """GCC once vectorised the driver's int lane flags with MMX registers and left the x87 state
    dirty (no emms): the first LAPACK call after a saturated arm run then failed ("Eigenvalues did
    not converge"). A fresh interpreter, so that this run is the first use of LAPACK."""
    code = (
        "import numpy as np, pendulum\n"
        "for name in pendulum.mechanisms():\n"
        "    arm = pendulum.mechanism(name)\n"
        "    if arm.unactuated_joints:\n"
        "        continue\n"
        "    gains = arm.lq_gains(20.0, 20.0, 1.0)\n"
        "    for period in (None, 0.005):\n"
        "        arm.simulate_batch(K=gains, n=5, t_final=0.05, tau_max=1e-3, noise_std=(0.01, 0.02),\n"
        "                           control_period=period)\n"
        "print(np.linalg.eigvals(np.array([[0.0, 1.0], [-2.0, -3.0]])).tolist())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert sorted(json.loads(out.stdout)) == [-2.0, -1.0]
