"""Batches on a ``dask.distributed`` cluster: chunks of trajectories, each on the same C engine.

:func:`run_distributed` is the one path of every batch run on a cluster (``simulate_batch(...,
client=client)``, ``Mechanism.simulate_batch(..., client=...)``, and any command that sweeps a
batch): it validates and sizes the whole batch here, cuts it into chunks of consecutive
trajectories, runs each chunk on a worker as :func:`pendulum.core.batch.run_rows` of its row slice
with its global ``trajectory_offset`` (so that its noise is the batch's), and gathers the
summaries, and the records when asked, in order. Every trajectory is computed by the same code
as in a local run, so the result is bitwise the local one.

Workers need this package installed (the same version: the chunk is the function
``pendulum.core.distributed._run_chunk``). Dask is an optional dependency: ``pip install
'lq-pendulum[dask]'``.
"""

from __future__ import annotations

import math
import socket
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from pendulum import _generated
from pendulum.core import _engine
from pendulum.core._checks import one_row, positive_int, scalar_with_rule
from pendulum.core._saturation_noise import Effects, check_offset
from pendulum.core._user_folders import register_folder
from pendulum.core.batch import BatchResult, Plan, batch_count, check_open_loop_effects, run_rows
from pendulum.core.reference import Reference
from pendulum.core.state_feedback import Feedback

if TYPE_CHECKING:
    from distributed import Client

    from pendulum.core.scenario import Scenario

Array = np.ndarray
T = TypeVar("T")

#: Chunks per worker thread: enough for the cluster to balance uneven chunks and to report
#: progress, few enough that a chunk's fixed cost (~10 ms of scheduling and transfer) stays small.
CHUNKS_PER_THREAD = 4
#: The smallest default chunk: below ~1000 trajectories a chunk's fixed cost outweighs its work.
MIN_CHUNK = 1024
#: Records gathered from a cluster travel through the scheduler's network: refused above this.
MAX_GATHER_BYTES = 2 * 2**30
CANCEL_POLL_SECONDS = 1.0  # how often a running chunk asks whether the run was cancelled
#: Seconds to connect to a scheduler (``--scheduler-timeout``): a refused connection fails at once,
#: this is for a slow network or a busy scheduler.
CONNECT_TIMEOUT = 10.0
#: The schemes of dask.distributed's comm backends that reach another process; inproc:// reaches
#: a scheduler inside this process only, which a Client given as client= already is.
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_ADDRESS_RULE = (
    f"[SCHEME://]HOST:PORT with SCHEME one of {', '.join(SCHEMES)} (default tcp) and PORT 1..65535"
)


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ValueError(
            "running on a cluster needs dask.distributed: pip install 'lq-pendulum[dask]'"
        ) from None
    return distributed


def check_address(address: Any, name: str = "the scheduler address") -> tuple[str, str, int]:
    """The scheme, host and port of a scheduler ``address`` (``tcp://host:8786``, ``tls://...``,
    ``tcp://[::1]:8786``; without a scheme, tcp as in dask); ValueError naming ``name`` and the
    rule otherwise. Read from the text alone, before dask is imported or anything is sent."""
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"{name} must be a non-empty string {_ADDRESS_RULE}, got {address!r}")
    text = address.strip()
    scheme, separator, rest = text.partition("://")
    if not separator:
        scheme, rest = "tcp", text
    scheme = scheme.lower()
    if scheme not in SCHEMES:
        hint = " (inproc:// is inside one process: pass that Client as client=)" if scheme == "inproc" else ""
        raise ValueError(f"{name} must be {_ADDRESS_RULE}, got {address!r}{hint}")
    if rest.startswith("["):  # an IPv6 host: [::1]:8786
        host, bracket, port_text = rest[1:].partition("]")
        if not bracket or not port_text.startswith(":"):
            raise ValueError(f"{name} must be {_ADDRESS_RULE}, got {address!r}")
        port_text = port_text[1:]
    else:
        host, _, port_text = rest.rpartition(":")
    if not host or any(c in host for c in "/[]@ \t") or not port_text:
        raise ValueError(f"{name} must be {_ADDRESS_RULE}, got {address!r}")
    if not port_text.isascii() or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"{name} must have a port in 1..65535, got {port_text!r} in {address!r}")
    return scheme, host, int(port_text)


def check_timeout(timeout: Any, name: str = "timeout") -> float:
    """A connection timeout in seconds: finite and > 0 (``None``: CONNECT_TIMEOUT)."""
    if timeout is None:
        return CONNECT_TIMEOUT
    return scalar_with_rule(name, timeout, "positive")


def _probe(address: str, scheme: str, host: str, port: int, timeout: float) -> None:
    """A plain TCP connection to the scheduler's port, closed at once: a refused or unresolvable
    address fails here in milliseconds, where dask's Client retries until its timeout. Over tcp://
    a scheduler speaks first (its handshake, as soon as it accepts), so a port that accepts and
    stays silent fails after ``timeout`` too, where dask's Client would wait for it forever."""
    unreachable = f"cannot reach the Dask scheduler at {address!r}"
    try:
        with socket.create_connection((host, port), timeout=timeout) as probe:
            if scheme == "tcp":
                probe.settimeout(timeout)
                if not probe.recv(1):
                    raise ValueError(f"{unreachable}: the connection was closed at once (not a scheduler?)")
    except ConnectionRefusedError:
        raise ValueError(f"{unreachable}: connection refused (is a scheduler listening there?)") from None
    except socket.gaierror:
        raise ValueError(f"{unreachable}: unknown host {host!r}") from None
    except TimeoutError:
        raise ValueError(f"{unreachable}: no answer within {timeout:g} s") from None
    except OSError as error:
        raise ValueError(f"{unreachable}: {error.strerror or error}") from None


def connect(address: str, timeout: float | None = None, name: str = "the scheduler address") -> Client:
    """A Client of the scheduler at ``address`` (``tcp://host:8786``).

    The address is checked first (:func:`check_address`, ValueError naming ``name``), then, for
    the schemes over TCP, its port is probed: a refused connection or an unknown host fails at
    once. ValueError too when the scheduler does not answer within ``timeout`` seconds (default
    CONNECT_TIMEOUT), probe and dask's handshake together.
    """
    scheme, host, port = check_address(address, name)
    wait = check_timeout(timeout)
    start = time.monotonic()
    if scheme != "ucx":  # UCX does not listen on a TCP port
        _probe(address, scheme, host, port, wait)
    distributed = _distributed()
    left = max(wait - (time.monotonic() - start), 0.1)
    try:
        return distributed.Client(address.strip(), timeout=left)  # type: ignore[no-any-return]
    except (OSError, TimeoutError, ValueError) as error:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {error}") from None
    except Exception as error:  # noqa: BLE001 - something else listens there: dask reads its bytes as a frame
        raise ValueError(
            f"no Dask scheduler at {address!r} (the port answers, but not dask's handshake: "
            f"{type(error).__name__})"
        ) from None


def check_client(client: Any) -> Client:
    """``client`` if it is a connected, synchronous dask.distributed Client; ValueError naming
    ``client`` and the rule otherwise (a closed Client has no scheduler to send to)."""
    distributed = _distributed()
    if not isinstance(client, distributed.Client):
        raise ValueError(f"client must be a connected dask.distributed Client, got {type(client).__name__}")
    if client.asynchronous:
        raise ValueError("client must be a synchronous dask.distributed Client, got an asynchronous one")
    status = str(getattr(client.status, "value", client.status))  # a Status enum in some versions
    if status != "running":
        state = "a closed one" if status in ("closing", "closed") else f"one whose status is {status!r}"
        raise ValueError(f"client must be a connected dask.distributed Client, got {state}")
    return client


def chunks(count: int, threads: int, chunk_size: int | None = None) -> list[tuple[int, int]]:
    """[start, stop) of consecutive chunks covering ``count`` trajectories.

    Default size: count / (CHUNKS_PER_THREAD x threads), at least MIN_CHUNK (and at most count).
    """
    if chunk_size is None:
        size = max(MIN_CHUNK, math.ceil(count / (CHUNKS_PER_THREAD * max(1, threads))))
    else:
        size = positive_int("chunk_size", chunk_size)
    size = min(size, count)
    return [(start, min(start + size, count)) for start in range(0, count, size)]


def _cut(rows: dict[str, Array], piece: slice) -> dict[str, Array]:
    return {name: array if len(array) == 1 else array[piece] for name, array in rows.items()}


class ChunkCancelled(RuntimeError):
    """Raised in a chunk on its worker when its run was cancelled by the client."""


def _cancel_watch(event_name: str) -> _engine.Progress:
    """A progress callback for a chunk on a worker: raises once the run's cancel event is set,
    which stops the chunk's C workers (an exception from progress does, see _engine._supervise)."""
    state: dict[str, Any] = {"last": time.monotonic(), "event": None}

    def watch(done: int, total: int) -> None:
        now = time.monotonic()
        if done >= total or now - state["last"] < CANCEL_POLL_SECONDS:
            return
        state["last"] = now
        if state["event"] is None:
            state["event"] = _distributed().Event(event_name)
        if state["event"].is_set():
            raise ChunkCancelled("the run was cancelled by its client")

    return watch


def _run_chunk(
    model: str,
    rows: dict[str, Array],
    tabulated: Reference | None,
    grid: _engine.TimeGrid,
    count: int,
    bound: float,
    torque: _engine.TorqueSource | None,
    effects: Effects,
    offset: int,
    event_name: str,
    folder: str | None = None,
    feedback: Feedback | None = None,
) -> BatchResult:
    """One chunk on a worker: the local engine on one thread (the worker's threads run chunks).
    ``folder``: a model the client loaded from a folder (load_mechanism), which the worker then
    loads too (the same path: a local cluster, or a filesystem shared with the workers)."""
    if folder is not None and _generated.loaded(model) is None:
        register_folder(folder, name=model)
    return run_rows(
        model,
        rows,
        tabulated,
        grid,
        count,
        1,
        bound,
        _cancel_watch(event_name),
        torque,
        effects=effects,
        trajectory_offset=offset,
        refuse_unstable=False,  # the batch was checked as a whole: its trajectories are flagged
        feedback=feedback,
    )


def _concatenate(parts: list[BatchResult]) -> BatchResult:
    def join(name: str) -> Any:
        return np.concatenate([getattr(part, name) for part in parts])

    first = parts[0]
    return replace(
        first,
        final_state=join("final_state"),
        rms_error=join("rms_error"),
        max_abs_error_after=join("max_abs_error_after"),
        max_abs_torque=join("max_abs_torque"),
        rms_torque=join("rms_torque"),
        diverged=join("diverged"),
        diverged_time=join("diverged_time"),
        trajectories=None if first.trajectories is None else join("trajectories"),
        unstable_step=join("unstable_step"),
    )


def run_distributed(client: Client, plan: Plan, scenario: Scenario, n: int | None = None) -> BatchResult:
    """:func:`pendulum.core.batch.run_rows` of validated rows on the cluster of ``client``.

    Everything is checked here before anything is sent: the inputs, the size of the batch (as a
    local run's, and records at most MAX_GATHER_BYTES), dt against RK4's region (refused when no
    trajectory can take it). ``progress(done, total)`` is called in trajectory-steps as chunks
    complete. On Ctrl-C (or any error) the chunks are cancelled: queued ones are dropped and
    running ones stop within about a second; then the exception propagates.
    """
    distributed = _distributed()
    check_client(client)
    model, rows, tabulated, grid = plan.model, plan.rows, plan.tabulated, plan.grid
    torque, effects, feedback = plan.torque, plan.effects, plan.feedback
    count = batch_count(rows, effects, n, feedback)
    offset = check_offset(scenario.trajectory_offset, count)
    bound = _engine.divergence_bound(scenario.divergence_bound)
    report = _engine.progress_callback(scenario.progress)
    shape = _engine.layout(model)
    check_open_loop_effects(effects, torque)
    if tabulated is not None and shape.dof != 1:
        raise ValueError("a tabulated reference is for one coordinate; give sinusoid rows of each joint")
    _engine.check_size(
        count,
        grid,
        tabulated=tabulated is not None,
        shape=shape,
        torque_tables=0 if torque is None else 1,
        ring=_engine.delay_ring(effects, 1, shape),
    )
    gathered = 8 * count * grid.samples * len(shape.record_columns)
    if gathered > MAX_GATHER_BYTES:
        raise ValueError(
            f"the records of {count} trajectories are {gathered / 2**30:.1f} GiB to gather from the cluster "
            f"(limit {MAX_GATHER_BYTES / 2**30:.0f} GiB): a larger record_every, or summaries only "
            "(record_every=None)"
        )
    steps = _engine.check_steps(
        grid,
        rows["K"],
        rows["plant"],
        rows["controller"],
        shape,
        open_loop=torque is not None or feedback is not None,
    )
    if steps.unstable.all():
        raise ValueError(steps.message(grid.dt))
    held = _engine.check_period(grid, rows["K"], shape, open_loop=torque is not None)
    if held is not None and (held.unstable | steps.unstable).all():
        raise ValueError(held.message())
    if torque is not None and torque.samples is None:
        # tabulated once here, not on every chunk: the same table, so the same result
        torque = _engine.TorqueSource(samples=torque.table(grid, shape.inputs))
    user = _generated.loaded(model)
    source = None if user is None else str(user.folder)
    pieces = chunks(count, sum(client.nthreads().values()), scenario.chunk_size)
    token = uuid.uuid4().hex
    event_name = f"pendulum-cancel-{token}"
    cancel = distributed.Event(event_name, client=client)

    futures = []
    for i, (start, stop) in enumerate(pieces):
        piece = slice(start, stop)
        futures.append(
            client.submit(
                _run_chunk,
                model,
                _cut(rows, piece),
                tabulated,
                grid,
                stop - start,
                bound,
                torque,
                effects.rows(piece),
                offset + start,
                event_name,
                source,
                None if feedback is None else feedback.rows(piece),
                key=f"pendulum-chunk-{i}-{token}",
                pure=False,
            )
        )
    return _gather(client, futures, pieces, grid.n_steps, report, cancel)


def run_batch(plan: Plan, scenario: Scenario, n: int | None = None) -> BatchResult:
    """``plan`` on local threads (:func:`pendulum.core.batch.run_rows`), or on the cluster of
    ``scenario.client`` in chunks (:func:`run_distributed`): the one choice of every batch front
    end, reading the scenario's execution settings. ``n``: the number of trajectories when every
    input is one row."""
    # N from the shapes first; then the broadcast rows are read as one row, never copied out
    count = batch_count(plan.rows, plan.effects, n, plan.feedback)
    plan = replace(
        plan,
        rows={name: one_row(array) for name, array in plan.rows.items()},
        effects=plan.effects.one_rows(),
        feedback=None if plan.feedback is None else plan.feedback.one_rows(),
    )
    if scenario.client is not None:
        if scenario.threads is not None:
            raise ValueError("threads is for the local run: with a client the cluster's worker threads run")
        return run_distributed(scenario.client, plan, scenario, count)
    if scenario.chunk_size is not None:
        raise ValueError("chunk_size is for a run on a client (client=...)")
    return run_rows(
        plan.model,
        plan.rows,
        plan.tabulated,
        plan.grid,
        count,
        scenario.threads,
        scenario.divergence_bound,
        scenario.progress,
        plan.torque,
        effects=plan.effects,
        trajectory_offset=scenario.trajectory_offset,
        feedback=plan.feedback,
    )


def _gather(
    client: Client,
    futures: list[Any],
    pieces: list[tuple[int, int]],
    n_steps: int,
    progress: _engine.Progress | None,
    cancel: Any,
) -> BatchResult:
    """The chunks' results in order, reporting progress as they complete; cancels on any exit
    but success."""
    distributed = _distributed()
    index = {future.key: i for i, future in enumerate(futures)}
    results: list[BatchResult | None] = [None] * len(futures)
    total = pieces[-1][1] * n_steps
    done = 0
    try:
        for future in distributed.as_completed(futures):
            i = index[future.key]
            results[i] = future.result()
            done += (pieces[i][1] - pieces[i][0]) * n_steps
            if progress is not None and done < total:
                progress(done, total)
    except BaseException:
        cancel.set()  # running chunks stop at their next look
        client.cancel(futures)
        raise
    if progress is not None:
        progress(total, total)
    cancel.clear()  # frees it on the scheduler
    return _concatenate([r for r in results if r is not None])


def run_task(client: Client, function: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``function(*args, **kwargs)`` run once on the cluster (a single simulation, say), its result
    returned; Ctrl-C cancels it (a running C simulation then finishes on its worker)."""
    check_client(client)
    future = client.submit(function, *args, pure=False, **kwargs)
    try:
        return future.result()  # type: ignore[no-any-return]
    except BaseException:
        client.cancel([future])
        raise


@contextmanager
def scheduler_client(address: str | None, timeout: float | None = None) -> Iterator[Client | None]:
    """For a command's ``--scheduler ADDRESS`` and ``--scheduler-timeout SECONDS``: a connected
    Client, closed on exit; None (run locally) without an address."""
    if address is None:
        yield None
        return
    client = connect(address, timeout, "--scheduler")
    try:
        yield client
    finally:
        client.close()
