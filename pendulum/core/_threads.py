"""The C workers in threads that the calling thread watches: it reports progress, and on Ctrl-C
stops them and waits for them before raising."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

Progress = Callable[[int, int], None]

POLL_SECONDS = 0.05  # how often the calling thread looks at the workers
#: Runs of at most this many block-steps (a block is the build's lanes of trajectories, ~170 ns a
#: step in the baseline build, ~20 ms in all) are run in the calling thread: they end before a
#: Ctrl-C would be noticed anyway, and handing them to a thread costs 10-30% of a 10 s simulate().
INLINE_BLOCK_STEPS = 1 << 17
PROGRESS_SECONDS = 0.25  # at most four progress reports a second


def progress_callback(value: object) -> Progress | None:
    if value is not None and not callable(value):
        raise ValueError(f"progress must be callable as progress(done, total) or None, got {value!r}")
    return value  # type: ignore[return-value]


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 64))


def _supervise(
    workers: list[threading.Thread],
    cancel: Any,
    done: Callable[[], int],
    total: int,
    progress: Progress | None,
) -> None:
    """Start the workers and wait for all of them, reporting progress; stop them on Ctrl-C.

    Whatever ends the wait (Ctrl-C, an exception from ``progress``), the workers are told to stop
    and joined before it propagates: nothing they write may be freed while they run. In the main
    thread with Python's default SIGINT handler, Ctrl-C only sets the cancel flag (a second one
    cannot interrupt the joining) and KeyboardInterrupt is raised once all workers have stopped.
    """
    interrupted = False

    def on_sigint(signum: int, frame: object) -> None:
        nonlocal interrupted
        interrupted = True
        cancel[0] = 1

    own_sigint = (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    )
    previous = signal.signal(signal.SIGINT, on_sigint) if own_sigint else None
    try:
        try:
            for worker in workers:
                worker.start()
            reported = time.monotonic()
            while any(worker.is_alive() for worker in workers):
                next(worker for worker in workers if worker.is_alive()).join(POLL_SECONDS)
                if progress is not None and not cancel[0] and time.monotonic() - reported >= PROGRESS_SECONDS:
                    progress(int(done()), total)
                    reported = time.monotonic()
        except BaseException:
            cancel[0] = 1
            raise
        finally:
            _join_all(workers)
    finally:
        if own_sigint:
            signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt


def _join_all(workers: list[threading.Thread]) -> None:
    """Join every started worker; a KeyboardInterrupt meanwhile (a custom SIGINT handler's) waits too."""
    for worker in workers:
        while worker.ident is not None and worker.is_alive():
            try:
                worker.join(POLL_SECONDS)
            except KeyboardInterrupt:
                continue


def run_calls(
    run: Callable[..., object],
    calls: Sequence[tuple[object, ...]],
    block_steps: int,
    cancel: Any,
    done: Any,
    total: int,
    progress: Progress | None,
    held: list[object],
) -> None:
    """``run(*call)`` for every call: in the calling thread when the run is short (at most
    INLINE_BLOCK_STEPS ``block_steps``), else each call in a worker thread watched by
    :func:`_supervise` (``cancel``: the C flag it sets; ``done[i]``: call i's trajectory-steps so far).

    ``held``: every buffer the calls read or write, referenced by each worker for as long as it
    runs. An exception of a worker is raised here once all have stopped; the last progress report
    has done == total.
    """
    errors: list[BaseException] = []

    def work(args: tuple[object, ...], held: list[object]) -> None:
        # held: this thread's own reference to every buffer, for as long as it runs
        if hasattr(signal, "pthread_sigmask"):
            # Ctrl-C goes to the waiting thread, whose wait it ends at once, not to a worker
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            run(*args)  # cffi releases the GIL: the workers run in parallel
        except BaseException as error:
            errors.append(error)  # raised in the calling thread

    if block_steps <= INLINE_BLOCK_STEPS:
        for call in calls:  # short: Python raises a KeyboardInterrupt as soon as the call returns
            run(*call)
    else:
        workers = [threading.Thread(target=work, args=(c, held), name="pendulum-simulate") for c in calls]
        _supervise(workers, cancel, lambda: sum(done[i] for i in range(len(calls))), total, progress)
    if errors:
        raise errors[0]
    if progress is not None:
        progress(total, total)
