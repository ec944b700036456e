"""The ``pendulum`` command: ``reproduce`` the paper, ``simulate``, ``analyze``, draw the
``phase-portrait``, ``tune`` the LQ weights, map the ``robustness`` to model error, run a
Monte Carlo over plant parameters (``montecarlo``), ``derive`` a model file of your own, write a
model's C model and controller as a self-contained folder (``export-c``), ``animate`` a mechanism
as a GIF, ``identify`` a model's parameters from measured runs and design an excitation trajectory
for that (``excite``), and run the double-pendulum rig's ``benchmark`` of the swing-up controller.

Bad input (a rule broken, a bad number, an unknown name, an unknown extension, a diverging run, an
unwritable path, a command line argparse refuses) prints one line ``pendulum: error: ...`` on stderr and
exits with 2, without a traceback. A disk (or quota) that fills up while writing prints
``pendulum: error: cannot write 'FILE': No space left on device`` and exits with 1: the command
was right and runs once there is room. Every output file is written whole or not at all (see
``pendulum.core._outputs``): the old file, or none, stays. Ctrl-C prints ``pendulum: interrupted`` and
exits with 130; SIGTERM stops the work the same way, prints ``pendulum: terminated`` and exits
with 143.
Matplotlib is imported when a figure is first drawn, inside ``main``: a Ctrl-C while it loads is
an interruption too, not a traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from types import FrameType, ModuleType

from pendulum._version import __version__
from pendulum.cli import (
    analyze,
    animate,
    benchmark,
    derive,
    excite,
    export_c,
    identify,
    montecarlo,
    phase_portrait,
    reproduce,
    robustness,
    simulate,
    tune,
)
from pendulum.cli._shared import PROG, Parser, Progress, UsageError
from pendulum.core._outputs import out_of_space
from pendulum.paper.simulate import SimulationDiverged

__all__ = ["COMMANDS", "Progress", "UsageError", "build_parser", "main"]

EXIT_USAGE = 2
EXIT_FAILED = 1  # the command was right but the machine failed it: a full disk (or quota)
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM

#: The commands in the order of ``pendulum --help``: each module has ``add_parser(subparsers)``,
#: which sets ``run`` (``run(args) -> int``) and ``parser`` as the subcommand's defaults.
COMMANDS: tuple[ModuleType, ...] = (
    reproduce,
    simulate,
    analyze,
    phase_portrait,
    tune,
    robustness,
    montecarlo,
    identify,
    excite,
    derive,
    export_c,
    animate,
    benchmark,
)

Command = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    """The ``pendulum`` argument parser with its subcommands ``reproduce``, ``simulate``,
    ``analyze``, ``phase-portrait``, ``tune``, ``robustness``, ``montecarlo``, ``derive``,
    ``export-c``, ``animate``, ``identify``, ``excite`` and ``benchmark``."""
    parser = Parser(
        prog=PROG,
        description="LQ computed-torque control of an actuated pendulum with friction: reproduce the "
        "paper's section IV, simulate the closed loop, analyse equilibria, draw the phase portrait, tune "
        "the LQ weights, map the robustness to model error, run a Monte Carlo over plant parameters.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for command in COMMANDS:
        command.add_parser(commands)
    return parser


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def _message(error: BaseException) -> str:
    if isinstance(error, OSError) and error.filename is not None:
        return f"cannot write {str(error.filename)!r}: {error.strerror or error}"
    if isinstance(error, KeyError) and len(error.args) == 1 and isinstance(error.args[0], str):
        return " ".join(error.args[0].splitlines())  # its message, not str()'s quoted repr of it
    return " ".join(str(error).splitlines())  # one line, whatever the message holds


@contextmanager
def _sigterm_as_sigint() -> Iterator[list[bool]]:
    """SIGTERM handled as Ctrl-C: passed on to whatever handles SIGINT at that moment (the
    engine's, the tuner's, Python's KeyboardInterrupt), so that the work stops, and its
    incomplete files go, the same way; the flag yielded says that it was SIGTERM. Off the main
    thread (main() called from a thread: no handler can be set) the flag stays False."""
    received = [False]
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def on_sigterm(signum: int, frame: FrameType | None) -> None:
        received[0] = True
        handler = signal.getsignal(signal.SIGINT)
        if not callable(handler):  # SIGINT ignored (a background job of a script): stop all the same
            raise KeyboardInterrupt
        handler(signal.SIGINT, frame)

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``pendulum`` command; returns the exit code (0 ok, 1 a full disk, 2 bad input,
    130 interrupted by SIGINT, 143 by SIGTERM)."""
    with _sigterm_as_sigint() as terminated:
        try:
            # in the try: building the parser loads matplotlib (figures.FORMATS), which Ctrl-C may interrupt
            args = build_parser().parse_args(argv)
            command: Command = args.run
            return command(args)
        except SystemExit as exit_:  # argparse: --help
            return _exit_code(exit_.code)
        # KeyError: the library's unknown name (a model, a function), its message listing the known ones
        except (UsageError, ValueError, KeyError, SimulationDiverged, OSError) as error:
            print(f"{PROG}: error: {_message(error)}", file=sys.stderr)
            return EXIT_FAILED if out_of_space(error) else EXIT_USAGE
        except KeyboardInterrupt:
            if terminated[0]:
                print(f"{PROG}: terminated", file=sys.stderr)
                return EXIT_TERMINATED
            print(f"{PROG}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
