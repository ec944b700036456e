"""Batches on a dask.distributed cluster (issue 10, item 6): bitwise the local run.

One LocalCluster of two worker processes (one thread each) serves the module; its start takes a
few seconds. Skipped only when dask.distributed is not importable.
"""

from __future__ import annotations

import json
import re
import socket
import time

import numpy as np
import pytest

import pendulum
from pendulum.cli import main
from pendulum.core import distributed as pd

distributed = pytest.importorskip("distributed")

K = pendulum.lq_gains(20.0, 20.0, 1.0)


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


def fields(result: pendulum.BatchResult) -> list[np.ndarray]:
    out = [
        result.final_state,
        result.rms_error,
        result.max_abs_error_after,
        result.max_abs_torque,
        result.diverged,
        result.diverged_time,
        result.unstable_step,
        result.t,
    ]
    return out + ([] if result.trajectories is None else [result.trajectories])


def assert_bitwise(a: pendulum.BatchResult, b: pendulum.BatchResult) -> None:
    assert a.columns == b.columns
    for x, y in zip(fields(a), fields(b), strict=True):
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True)


def _inputs(n: int) -> dict[str, object]:
    rng = np.random.default_rng(21)
    plant = pendulum.PendulumParams().as_array() * rng.uniform(0.8, 1.2, (n, 4))
    return {
        "x0": rng.normal(0.0, 0.1, (n, 2)),
        "K": K,
        "plant": plant,
        "t_final": 1.0,
        "tau_max": rng.uniform(0.005, 0.05, n),
        "noise_std": rng.uniform(0.0, 0.02, (n, 2)),
        "seed": 77,
    }


@pytest.mark.parametrize("chunk_size", [7, None])
def test_the_cluster_run_is_bitwise_the_local_run(client, chunk_size):
    kw = _inputs(45)
    local = pendulum.simulate_batch(**kw, record_every=25)  # type: ignore[arg-type]
    reports: list[tuple[int, int]] = []
    remote = pendulum.simulate_batch(
        **kw,  # type: ignore[arg-type]
        record_every=25,
        client=client,
        chunk_size=chunk_size,
        progress=lambda done, total: reports.append((done, total)),
    )
    assert_bitwise(local, remote)
    total = 45 * 1000
    assert reports[-1] == (total, total) and all(t == total for _, t in reports)
    assert [d for d, _ in reports] == sorted(d for d, _ in reports)
    if chunk_size == 7:
        assert len(reports) == 7  # one report per chunk of 7 (the last is the final one)


def test_an_offset_and_sampled_data_on_the_cluster(client):
    kw = _inputs(20)
    local = pendulum.simulate_batch(**kw, control_period=0.01, trajectory_offset=1000)  # type: ignore[arg-type]
    remote = pendulum.simulate_batch(
        **kw,
        control_period=0.01,
        trajectory_offset=1000,
        client=client,
        chunk_size=6,  # type: ignore[arg-type]
    )
    assert_bitwise(local, remote)


def test_a_mechanism_batch_on_the_cluster(client):
    arm = pendulum.mechanism("arm2")
    gains = arm.lq_gains(20.0, 20.0, 1.0)
    kw = {"K": gains, "n": 11, "t_final": 0.5, "tau_max": (0.05, 0.02), "noise_std": (0.01, 0.02), "seed": 3}
    local = arm.simulate_batch(**kw, record_every=10)  # type: ignore[arg-type]
    remote = arm.simulate_batch(**kw, record_every=10, client=client, chunk_size=4)  # type: ignore[arg-type]
    assert_bitwise(local, remote)


def test_refusals_come_before_anything_is_sent(client, monkeypatch):
    with pytest.raises(ValueError, match="threads is for the local run"):
        pendulum.simulate_batch(K=K, n=2, t_final=0.1, client=client, threads=2)
    with pytest.raises(ValueError, match="chunk_size must be >= 1"):
        pendulum.simulate_batch(K=K, n=2, t_final=0.1, client=client, chunk_size=0)
    with pytest.raises(ValueError, match="chunk_size is for a run on a client"):
        pendulum.simulate_batch(K=K, n=2, t_final=0.1, chunk_size=2)
    with pytest.raises(ValueError, match="client must be a connected dask.distributed Client"):
        pendulum.simulate_batch(K=K, n=2, t_final=0.1, client="tcp://127.0.0.1:1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outside RK4's stability region"):
        pendulum.simulate_batch(K=K, n=2, t_final=1.6, dt=0.8, client=client)
    monkeypatch.setattr(pd, "MAX_GATHER_BYTES", 10_000)
    with pytest.raises(ValueError, match="to gather from the cluster"):
        pendulum.simulate_batch(K=K, n=20, t_final=1.0, record_every=1, client=client)


def test_ctrl_c_cancels_the_chunks(client):
    def interrupt(done: int, total: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        pendulum.simulate_batch(K=K, n=4000, t_final=2.0, client=client, chunk_size=100, progress=interrupt)
    deadline = time.monotonic() + 10.0
    while (
        client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
        and time.monotonic() < deadline
    ):
        time.sleep(0.05)
    assert client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) == 0


def test_a_running_chunk_stops_when_its_run_is_cancelled(client, monkeypatch):
    monkeypatch.setattr(pd, "CANCEL_POLL_SECONDS", 0.0)
    name = "pendulum-cancel-test"
    watch = pd._cancel_watch(name)
    watch(1, 10)  # not set: goes on
    distributed.Event(name, client=client).set()
    with pytest.raises(pd.ChunkCancelled):
        watch(2, 10)
    distributed.Event(name, client=client).clear()


def test_the_cli_runs_simulate_on_a_scheduler(client, capsys):
    argv = ["simulate", "--t-final", "1", "--tau-max", "0.01", "--noise-std", "0.01", "0.02", "--json", "-"]
    assert main(argv) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*argv, "--scheduler", client.scheduler.address]) == 0
    assert json.loads(capsys.readouterr().out) == local


def test_the_cli_refuses_an_unreachable_scheduler(capsys, monkeypatch):
    monkeypatch.setattr(pd, "CONNECT_TIMEOUT", 0.5)
    assert main(["simulate", "--t-final", "0.1", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the Dask scheduler" in err


def test_chunks_cover_the_batch_in_order():
    assert pd.chunks(10, 2, 3) == [(0, 3), (3, 6), (6, 9), (9, 10)]
    assert pd.chunks(10**6, 2) == [(i, i + 125_000) for i in range(0, 10**6, 125_000)]
    assert pd.chunks(100, 8) == [(0, 100)]  # at least MIN_CHUNK, at most N


def test_monte_carlo_and_the_robustness_map_on_the_cluster(client) -> None:
    """The studies built on the batch engine take the same client, with the same results."""
    from pendulum.studies.robustness import robustness_map

    spread = {"m": "uniform:0.08:0.12", "b": "normal:5e-3:1e-3"}
    local = pendulum.monte_carlo(3000, spread, seed=4, t_final=0.5, threads=2)
    remote = pendulum.monte_carlo(3000, spread, seed=4, t_final=0.5, client=client)
    for name in ("rms_error", "max_abs_torque", "max_abs_error_after", "lost"):
        assert np.array_equal(getattr(local, name), getattr(remote, name), equal_nan=True), name
    ratios = {"x_ratios": np.linspace(0.9, 1.2, 40), "y_ratios": np.linspace(0.0, 4.0, 30)}
    here = robustness_map(K, t_final=1.0, **ratios)
    there = robustness_map(K, t_final=1.0, client=client, **ratios)
    assert np.array_equal(here.rms_error, there.rms_error, equal_nan=True)
    assert np.array_equal(here.diverged, there.diverged)


# ----------------------------------------------------------------------------- issue 14, items 5 and 8


def test_a_closed_client_is_refused_by_every_front_end(client) -> None:
    """A closed Client was an AttributeError ('NoneType' object has no attribute 'ncores') from
    deep in dask; it is refused first, by name, as is anything that is not a Client."""
    from pendulum.studies.robustness import robustness_map

    closed = distributed.Client(client.scheduler.address)
    closed.close()
    arm = pendulum.mechanism("arm2")
    calls = {
        "simulate_batch": lambda c: pendulum.simulate_batch(K=K, n=2, t_final=0.1, client=c),
        "Mechanism.simulate_batch": lambda c: arm.simulate_batch(
            K=arm.lq_gains(20.0, 20.0, 1.0), n=2, t_final=0.1, client=c
        ),
        "monte_carlo": lambda c: pendulum.monte_carlo(4, {"m": "uniform:0.08:0.12"}, t_final=0.1, client=c),
        "robustness_map": lambda c: robustness_map(K, t_final=0.1, x_ratios=[1.0], y_ratios=[1.0], client=c),
        "run_task": lambda c: pd.run_task(c, abs, -1),
    }
    rule = "^client must be a connected dask.distributed Client, got "
    for name, call in calls.items():
        for wrong, shown in ((closed, "a closed one"), (object(), "object"), ("tcp://127.0.0.1:8786", "str")):
            with pytest.raises(ValueError, match=rule + shown + "$"):
                call(wrong)
            print(name, "refuses", shown)


@pytest.mark.parametrize(
    ("address", "expected"),
    [
        ("tcp://127.0.0.1:8786", ("tcp", "127.0.0.1", 8786)),
        ("  TLS://scheduler.example:1 ", ("tls", "scheduler.example", 1)),
        ("host:65535", ("tcp", "host", 65535)),  # dask's default scheme
        ("tcp://[::1]:8786", ("tcp", "::1", 8786)),
        ("ws://h:3", ("ws", "h", 3)),
    ],
)
def test_a_scheduler_address_is_read_from_its_text(address, expected) -> None:
    assert pd.check_address(address) == expected


@pytest.mark.parametrize(
    ("address", "rule"),
    [
        ("tcp://127.0.0.1:99999", "port in 1..65535, got '99999'"),
        ("tcp://127.0.0.1:0", "port in 1..65535, got '0'"),
        ("tcp://127.0.0.1:-1", "port in 1..65535"),
        ("tcp://127.0.0.1:８７", "port in 1..65535"),  # full-width digits: isdigit() but not a port
        ("inproc://x", "inproc:// is inside one process"),
        ("http://host:8786", "SCHEME one of tcp, tls, ws, wss, ucx"),
        ("tcp://host", "HOST:PORT"),
        ("tcp://:8786", "HOST:PORT"),
        ("tcp://host:8786/path", "port in 1..65535"),
        ("tcp://[::1:8786", "HOST:PORT"),
        ("", "non-empty string"),
        (8786, "non-empty string"),
    ],
)
def test_a_malformed_scheduler_address_is_refused_before_dask(address, rule, monkeypatch) -> None:
    monkeypatch.setattr(pd, "_distributed", lambda: pytest.fail("dask was reached"))
    with pytest.raises(ValueError, match=re.escape(rule)):
        pd.connect(address)  # type: ignore[arg-type]


def _free_port() -> int:
    """A port nobody listens on (bound, then released): connecting to it is refused."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_a_refused_connection_fails_at_once_not_after_the_timeout() -> None:
    """Dask's Client retries a refused port until its timeout (11.5 s before); the probe reports
    the refusal itself, so with a long timeout the message is the refusal, not a timeout."""
    with pytest.raises(ValueError, match="connection refused") as error:
        pd.connect(f"tcp://127.0.0.1:{_free_port()}", timeout=60.0)
    assert "Timed out" not in str(error.value)
    with pytest.raises(ValueError, match="unknown host 'nosuchhost.invalid'"):
        pd.connect("tcp://nosuchhost.invalid:8786", timeout=60.0)


def test_a_port_that_never_answers_fails_after_the_timeout() -> None:
    """A listening port that never speaks (dask's Client waits on its handshake forever)."""
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen()  # the kernel accepts; nothing is ever sent
        port = silent.getsockname()[1]
        with pytest.raises(ValueError, match=r"no answer within 0.2 s"):
            pd.connect(f"tcp://127.0.0.1:{port}", timeout=0.2)


def test_a_port_that_hangs_up_at_once_is_not_a_scheduler() -> None:
    import threading

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()

        def hang_up() -> None:
            connection, _ = server.accept()
            connection.close()

        thread = threading.Thread(target=hang_up, daemon=True)
        thread.start()
        with pytest.raises(ValueError, match=r"closed at once \(not a scheduler\?\)"):
            pd.connect(f"tcp://127.0.0.1:{server.getsockname()[1]}", timeout=30.0)
        thread.join(5.0)


@pytest.mark.parametrize("timeout", [0, -1.0, float("nan"), float("inf"), "1"])
def test_the_connect_timeout_is_positive_seconds(timeout) -> None:
    with pytest.raises(ValueError, match="timeout must be"):
        pd.connect("tcp://127.0.0.1:8786", timeout=timeout)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--scheduler", "tcp://127.0.0.1:99999"],
            "argument --scheduler: the address must have a port in 1..65535",
        ),
        (["--scheduler", "inproc://x"], "argument --scheduler: the address must be [SCHEME://]HOST:PORT"),
        (
            ["--scheduler-timeout", "0"],
            "argument --scheduler-timeout: the timeout must be a number of seconds > 0",
        ),
        (["--scheduler-timeout", "nan"], "argument --scheduler-timeout: the timeout must be"),
    ],
)
def test_the_cli_refuses_a_bad_scheduler_option_in_one_line(argv, message, capsys) -> None:
    for command in (["simulate", "--t-final", "0.1"], ["montecarlo", "--n", "4"], ["robustness"]):
        assert main([*command, *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err


def test_the_cli_reports_a_refused_scheduler_at_once(capsys) -> None:
    argv = ["simulate", "--t-final", "0.1", "--scheduler", f"tcp://127.0.0.1:{_free_port()}"]
    assert main([*argv, "--scheduler-timeout", "60"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "connection refused" in err, err


def test_a_state_feedback_batch_with_disturbances_on_the_cluster(client):
    """The controller's rows and the disturbances travel with every chunk: bitwise the local run."""
    mech = pendulum.mechanism("pendubot")
    K = np.array([[-60.0, -55.0, -10.0, -8.0]])
    x_eq = np.array([np.pi, 0.0, 0.0, 0.0])
    x0 = x_eq + np.outer(np.linspace(0.0, 0.04, 9), [1.0, 0.0, 0.0, 0.0])
    kwargs = dict(
        control=pendulum.LQRController(K * np.linspace(0.9, 1.1, 9)[:, None, None], x_eq),
        t_final=0.4,
        dt=2e-3,
        control_period=4e-3,
        record_every=20,
        noise_std=[0.0, 0.05],
        torque_noise_std=0.2,
        torque_factor=np.linspace(0.5, 1.5, 9),
        delay=0.006,
        pulses=[[0.1, 0.05, 1.0, 1]],
        seed=3,
    )
    local = mech.simulate_batch(x0, **kwargs)
    remote = mech.simulate_batch(x0, client=client, chunk_size=2, **kwargs)
    np.testing.assert_array_equal(remote.trajectories, local.trajectories)
    np.testing.assert_array_equal(remote.final_state, local.final_state)
