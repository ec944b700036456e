"""The ``pendulum`` command: ``reproduce`` the paper, ``simulate``, ``analyze``, draw the
``phase-portrait``, ``tune`` the LQ weights, map the ``robustness`` to model error, run a
Monte Carlo over plant parameters (``montecarlo``), ``derive`` a model file of your own, write a
model's C model and controller as a self-contained folder (``export-c``), ``animate`` a mechanism
as a GIF and ``identify`` a model's parameters from measured runs.

Bad input (a rule broken, a bad number, an unknown extension, a diverging run, an unwritable
path, a command line argparse refuses) prints one line ``pendulum: error: ...`` on stderr and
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
import importlib.util
import json
import math
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from types import FrameType, ModuleType
from typing import TYPE_CHECKING, Any, NoReturn, TextIO, TypeVar

import numpy as np

from pendulum._generated.metadata import PARAMETERS
from pendulum._version import __version__
from pendulum.cli.identify import add_identify
from pendulum.core._engine import METRIC_AFTER
from pendulum.core._outputs import out_of_space, write_text
from pendulum.core.backends import UnknownName
from pendulum.core.mechanism import Mechanism, mechanism, mechanisms
from pendulum.core.reference import Sinusoid
from pendulum.paper import section4 as paper
from pendulum.paper.analysis import (
    MAX_EQUILIBRIUM_INDEX,
    eigen_class,
    eigenvalues_text,
    equilibria,
    mismatched_loop,
)
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller  # section IV's first gain set
from pendulum.paper.params import PendulumParams
from pendulum.paper.simulate import SimulationDiverged, SimulationResult, simulate


def _lazy_module(name: str) -> ModuleType:
    """The module ``name``, executed on its first attribute access (the standard library's
    LazyLoader): ``pendulum.paper.figures`` imports matplotlib, ~0.3 s, that only figures need."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    assert spec is not None and spec.loader is not None
    spec.loader = importlib.util.LazyLoader(spec.loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    package, _, attribute = name.rpartition(".")
    setattr(sys.modules[package], attribute, module)  # as an import would
    spec.loader.exec_module(module)
    return module


if TYPE_CHECKING:
    from pendulum.paper import figures
else:
    figures = _lazy_module("pendulum.paper.figures")

PROG = "pendulum"
EXIT_USAGE = 2
EXIT_FAILED = 1  # the command was right but the machine failed it: a full disk (or quota)
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM
#: The files of one ``montecarlo`` run in its --out folder: replaced as one set.
MONTE_CARLO_FILES = frozenset({"montecarlo.json", "montecarlo.png", "montecarlo.npz"})
MAX_EQUILIBRIA = 10_000
#: The usual 5 % settling band: an overshoot is quoted only for a run whose |e| stayed within
#: this fraction of |e(0)| after --metric-after; otherwise the run did not track.
SETTLED_FRACTION = 0.05
#: Show progress for runs of more steps than this (~2 s at the ~200 ns per step of bench/results.json).
PROGRESS_MIN_STEPS = 10**7
_PARAM_HELP = {name: (unit, default, meaning) for name, unit, default, _, meaning in PARAMETERS}

Command = Callable[[argparse.Namespace], int]

# Any number with a leading minus, "-1e-3", "-.5", "-inf" included: argparse's own pattern
# (r"^-\d+$|^-\d*\.\d+$") misses exponents, so "--x0 -1e-3 0" was read as an unknown option.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class UsageError(Exception):
    """A command line argparse refuses; main prints it as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with negative numbers as option values, usage errors as one line (the usage
    block is for --help) and no abbreviations (``--m`` is not read as ``--model`` where there is no
    --m); the subcommand parsers are of this class too."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        # argparse reads an argument matching this as a value, as long as no option of the
        # parser looks like a negative number (none does)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _add_params(parser: argparse.ArgumentParser, prefix: str = "", whose: str = "plant") -> None:
    """--m --L --g --b (or --ctrl-m ...): each defaults to the paper's value (or to --params FILE's),
    not to another option; None when not given, so that a flag given overrides the file."""
    group = parser.add_argument_group(f"{whose} parameters (default: the paper's, section II.B)")
    for name, (unit, default, meaning) in _PARAM_HELP.items():
        group.add_argument(
            f"--{prefix}{name}",
            dest=f"{prefix.replace('-', '_')}{name}",
            type=float,
            metavar="X",
            help=f"{whose} {meaning} [{unit}] (default {default:g})",
        )


def _params(args: argparse.Namespace, prefix: str, whose: str) -> PendulumParams:
    """The paper's parameters, over them those of --params FILE (--ctrl-params), over those the flags."""
    values = {name: default for name, (_, default, _) in _PARAM_HELP.items()}
    values.update(_file_values(args, PAPER, bool(prefix)))
    for name in _PARAM_HELP:
        flag = getattr(args, f"{prefix}{name}")
        if flag is not None:
            values[name] = flag
    try:
        return PendulumParams(**values)
    except ValueError as error:
        raise ValueError(f"{whose}: {error}") from None


def _add_gains(parser: argparse.ArgumentParser, optional: bool) -> None:
    defaults = "Q1={:g}, Q2={:g}, R={:g}".format(*DEFAULT_WEIGHTS)
    group = parser.add_argument_group(
        "gains",
        "LQ weights of eq. (15) giving K by eq. (16), or K itself (not both); a missing weight "
        f"defaults to section IV's first set, {defaults}"
        + ("; without any gain option no closed loop is analysed" if optional else ""),
    )
    group.add_argument("--Q1", type=float, metavar="X", help="weight of theta^2 in eq. (15), > 0")
    group.add_argument("--Q2", type=float, metavar="X", help="weight of dtheta^2 in eq. (15), >= 0")
    group.add_argument("--R", type=float, metavar="X", help="weight of v^2 in eq. (15), > 0")
    group.add_argument("--K", type=float, nargs=2, metavar=("K1", "K2"), help="gains of eq. (17), both > 0")


def _gain_options(
    args: argparse.Namespace,
) -> tuple[tuple[float, float] | None, tuple[float, float, float] | None]:
    """(K, None) for --K K1 K2, (None, (Q1, Q2, R)) for any of --Q1/--Q2/--R, a missing weight
    section IV's first set; (None, None) without a gain option. --K with a weight is a usage error."""
    weights = (args.Q1, args.Q2, args.R)
    if args.K is not None:
        if any(w is not None for w in weights):
            args.parser.error("argument --K: not allowed with --Q1/--Q2/--R")
        return (args.K[0], args.K[1]), None
    if all(w is None for w in weights):
        return None, None
    q1, q2, r = (default if w is None else w for w, default in zip(weights, DEFAULT_WEIGHTS))
    return None, (q1, q2, r)


def _controller(args: argparse.Namespace, params: PendulumParams) -> Controller | None:
    """The controller the gain options ask for; None when no gain option is given."""
    K, weights = _gain_options(args)
    if K is not None:
        return Controller(K, params)
    return None if weights is None else Controller.lq(*weights, params)


def _write_text(path: str, text: str) -> None:
    """``text`` to stdout for "-", else to the file ``path``, replaced only once it is complete."""
    if path == "-":
        sys.stdout.write(text)
    else:
        write_text(path, text)


def _weights(controller: Controller) -> dict[str, float] | None:
    return None if controller.weights is None else dict(zip(("Q1", "Q2", "R"), controller.weights))


# ----------------------------------------------------------------------------- reproduce


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pendulum.paper.report import reproduce

    reproduce(args.out, x0=tuple(args.x0), t_final=args.t_final, dt=args.dt, formats=args.formats)
    return 0


# ----------------------------------------------------------------------------- simulate


def _settled(result: SimulationResult) -> bool:
    """|e| stayed within the settling band of |e(0)| from --metric-after on: the run tracked."""
    return result.max_abs_error_after <= SETTLED_FRACTION * abs(float(result.error[0]))


def _simulation_json(
    result: SimulationResult, controller: Controller, plant: PendulumParams
) -> dict[str, Any]:
    eigenvalues = controller.error_eigenvalues()
    data: dict[str, Any] = {
        "K": list(controller.K),
        "weights": _weights(controller),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in eigenvalues],
        "eigen_class": eigen_class(eigenvalues),
        "model_mismatch": controller.params != plant,
    }
    if controller.params != plant:
        # eq. (19) is the exact-model loop; these describe the loop that ran
        loop = mismatched_loop(controller.K, plant, controller.params)
        data["mismatched_loop_eigenvalues"] = [[e.real, e.imag] for e in loop.eigenvalues]
        data["mismatched_loop_class"] = loop.kind
        data["mismatched_loop_stable"] = loop.stable
    settled = _settled(result)
    data["final_error"] = float(result.error[-1])
    data["settled"] = settled
    data["overshoot"] = result.overshoot() if settled else None  # not a figure of a run that did not track
    return {**data, **result.to_dict()}


def _loop_text(controller: Controller, plant: PendulumParams) -> str:
    """The closed loop that runs: eq. (19) for an exact model, else the mismatched loop at rest."""
    if controller.params == plant:
        eigenvalues = controller.error_eigenvalues()
        return (
            f"closed-loop eigenvalues (eq. (19)) {eigenvalues_text(eigenvalues)} ({eigen_class(eigenvalues)})"
        )
    loop = mismatched_loop(controller.K, plant, controller.params)
    differ = ", ".join(
        f"{name} {value:g} vs {plant.as_dict()[name]:g}"
        for name, value in controller.params.as_dict().items()
        if value != plant.as_dict()[name]
    )
    verdict = "stable" if loop.stable else "UNSTABLE: the controller cannot hold the plant at rest"
    return (
        f"the controller's model differs from the plant ({differ}), so eq. (19) does not hold; "
        f"linearised at rest the loop has eigenvalues {eigenvalues_text(loop.eigenvalues)} "
        f"({loop.kind}): {verdict}"
    )


def _overshoot_text(result: SimulationResult) -> str:
    e0 = abs(float(result.error[0]))
    if e0 == 0:
        return "no overshoot figure (e(0) = 0)"
    if not _settled(result):
        return (
            f"did not track: max |e| after {result.metric_after:g} s is more than "
            f"{SETTLED_FRACTION:.0%} of |e(0)| = {e0:.4g} rad, so no overshoot figure"
        )
    return f"overshoot {result.overshoot():.4g} % of |e(0)|"


def _summary(result: SimulationResult, controller: Controller, plant: PendulumParams) -> str:
    return (
        f"{controller.describe()}; {_loop_text(controller, plant)}. Over t = 0 .. {result.t[-1]:g} s: "
        f"rms error {result.rms_error:.4g} rad, "
        f"max |e| after {result.metric_after:g} s {result.max_abs_error_after:.4g} rad, "
        f"final error {float(result.error[-1]):.4g} rad, "
        f"max |tau| {result.max_abs_torque:.4g} N*m, {_overshoot_text(result)}, "
        f"final state theta = {result.theta[-1]:.6g} rad, dtheta = {result.dtheta[-1]:.6g} rad/s."
    )


class Progress:
    """``progress(done, total)`` for long runs: one line on stderr, rewritten in place with a
    carriage return, and cleared at the end; nothing when stderr is not a terminal (a log or a
    pipe) or when the work is too short to need it."""

    def __init__(self, stream: TextIO, label: str, min_total: int = PROGRESS_MIN_STEPS) -> None:
        self._stream, self._label, self._min_total = stream, label, min_total
        self._enabled = stream.isatty()
        self._width = 0

    def __call__(self, done: int, total: int) -> None:
        if not self._enabled or total < self._min_total:
            return
        if done >= total:
            if self._width:
                self._stream.write("\r" + " " * self._width + "\r")
                self._stream.flush()
            return
        text = f"{self._label}: {100 * done / total:3.0f} % of {total:,} steps"
        self._stream.write("\r" + text.ljust(self._width))
        self._stream.flush()
        self._width = max(self._width, len(text))


def _cmd_simulate(args: argparse.Namespace) -> int:
    if args.csv == "-" and args.json == "-":
        args.parser.error("argument --json: only one of --csv and --json can be '-' (stdout)")
    if args.model != PAPER:
        return _simulate_mechanism(args)
    _refuse_generic_params(args)
    plant = _params(args, "", "plant")
    model = _params(args, "ctrl_", "controller model")
    controller = _controller(args, model) or Controller.lq(*DEFAULT_WEIGHTS, model)
    reference = Sinusoid(args.ref_amplitude, args.ref_frequency, args.ref_phase, args.ref_offset)
    if args.plot is not None:
        figures.figure_format(args.plot)  # before the run, not after it
    result = _run_simulation(
        args,
        simulate,
        controller,
        reference,
        plant=plant,
        x0=(0.0, 0.0) if args.x0 is None else _x0(args.x0, 1),
        t_final=args.t_final,
        dt=args.dt,
        control_period=args.control_period,
        record_every=args.record_every,
        metric_after=args.metric_after,
        **_effects_options(args),
    )
    written = []
    if args.csv is not None:
        if args.csv == "-":
            result.to_csv(sys.stdout)
        else:
            result.to_csv(args.csv)
            written.append(args.csv)
    if args.json is not None:
        _write_text(
            args.json, json.dumps(_simulation_json(result, controller, plant), allow_nan=False) + "\n"
        )
        if args.json != "-":
            written.append(args.json)
    if args.plot is not None:
        figures.save(figures.simulation_figure(result, _plot_title(controller, plant)), args.plot)
        written.append(args.plot)
    if "-" not in (args.csv, args.json):
        print(_summary(result, controller, plant))
        if written:
            print(f"wrote {', '.join(written)}")
    return 0


def _effects_options(args: argparse.Namespace) -> dict[str, Any]:
    """simulate's tau_max, noise_std and seed from --tau-max, --noise-std and --seed."""
    return {"tau_max": args.tau_max, "noise_std": args.noise_std, "seed": args.seed}


def _run_simulation(
    args: argparse.Namespace, function: Callable[..., Any], *call: Any, **options: Any
) -> Any:
    """``function(*call, **options)`` here with progress on stderr, or with --scheduler as one task
    on that Dask cluster (the same code, so the same result bit for bit)."""
    from pendulum.core.distributed import run_task, scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        if client is None:
            return function(*call, progress=Progress(sys.stderr, "simulating"), **options)
        return run_task(client, function, *call, **options)


def _add_effects(parser: argparse.ArgumentParser) -> None:
    """--tau-max, --noise-std, --seed and --scheduler of ``simulate``."""
    group = parser.add_argument_group("saturation, noise and cluster")
    group.add_argument(
        "--tau-max",
        type=float,
        metavar="N_M",
        help="torque saturation |tau| <= N_M on every joint [N m] (default: none)",
    )
    group.add_argument(
        "--noise-std",
        type=float,
        nargs=2,
        metavar=("THETA", "DTHETA"),
        help="std of Gaussian measurement noise on q [rad] and dq/dt [rad/s] of every joint, seen by "
        "the controller only (default: none)",
    )
    group.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the noise, 0 .. 2^64 - 1 (default 0)"
    )
    _add_scheduler(group)


def _scheduler_address(text: str) -> str:
    """--scheduler checked from its text before anything runs (pendulum.core.distributed.check_address)."""
    from pendulum.core.distributed import check_address

    try:
        check_address(text, "the address")
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


def _scheduler_timeout(text: str) -> float:
    """--scheduler-timeout: seconds, finite and > 0."""
    from pendulum.core.distributed import check_timeout

    try:
        return check_timeout(float(text), "the timeout")
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"the timeout must be a number of seconds > 0, got {text!r}"
        ) from None


def _add_scheduler(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """--scheduler ADDRESS and --scheduler-timeout SECONDS of a command that can run on a Dask
    cluster (pendulum.core.distributed)."""
    from pendulum.core.distributed import CONNECT_TIMEOUT, SCHEMES

    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        type=_scheduler_address,
        help="run on the Dask cluster of this scheduler, [SCHEME://]HOST:PORT with SCHEME "
        f"{', '.join(SCHEMES)} (default tcp), e.g. tcp://host:8786; needs the [dask] extra. An address "
        "that is malformed, refused or does not answer is an error (exit 2)",
    )
    parser.add_argument(
        "--scheduler-timeout",
        type=_scheduler_timeout,
        default=CONNECT_TIMEOUT,
        metavar="SECONDS",
        help="how long to wait for the scheduler to answer; a refused connection fails at once "
        f"(default {CONNECT_TIMEOUT:g})",
    )


def _plot_title(controller: Controller, plant: PendulumParams) -> str:
    title = controller.describe()
    if controller.params != plant:

        def show(p: PendulumParams) -> str:
            return ", ".join(f"{k}={v:g}" for k, v in p.as_dict().items())

        title += f"\nplant: {show(plant)}\ncontroller model: {show(controller.params)}"
    return title


# ----------------------------------------------------------------------------- analyze


def _cmd_analyze(args: argparse.Namespace) -> int:
    if args.ctrl_param or args.ctrl_params:  # analyze has no controller: they would be ignored
        raise ValueError("--ctrl-param and --ctrl-params are for simulate: analyze has no controller's model")
    if args.model != PAPER:
        return _analyze_mechanism(args)
    _refuse_generic_params(args)
    params = _params(args, "", "params")
    if args.k_max < args.k_min:
        raise ValueError(f"--k-max must be >= --k-min, got k-min = {args.k_min}, k-max = {args.k_max}")
    if max(abs(args.k_min), abs(args.k_max)) > MAX_EQUILIBRIUM_INDEX:
        raise ValueError(
            f"--k-min and --k-max must be within +-{MAX_EQUILIBRIUM_INDEX} "
            "(beyond, k pi as a double is not an equilibrium)"
        )
    if args.k_max - args.k_min + 1 > MAX_EQUILIBRIA:
        raise ValueError(f"--k-min .. --k-max must span at most {MAX_EQUILIBRIA} equilibria")
    ks = list(range(args.k_min, args.k_max + 1))
    eqs = equilibria(params, ks)
    controller = _controller(args, params)
    data: dict[str, Any] = {"params": params.as_dict(), "equilibria": [e.to_dict() for e in eqs]}
    if controller is not None:
        eigenvalues = controller.error_eigenvalues()
        data["closed_loop"] = {
            "weights": _weights(controller),
            "K": list(controller.K),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in eigenvalues],
            "eigen_class": eigen_class(eigenvalues),
        }
    if args.json is not None:
        _write_text(args.json, json.dumps(data, indent=2, allow_nan=False) + "\n")
        if args.json == "-":
            return 0
    print(", ".join(f"{name} = {value:g}" for name, value in params.as_dict().items()))
    print(f"{'k':>4}  {'theta [rad]':>12}  {'trace T':>10}  {'det D':>10}  eigenvalues (eq. (11)) -> class")
    for e in eqs:
        # + 0.0 turns the -0.0 of b = 0 into 0.0
        print(
            f"{e.k:>4}  {e.theta:>12.6f}  {e.trace + 0.0:>10.4f}  {e.determinant:>10.4f}  "
            f"{eigenvalues_text(e.eigenvalues)} -> {e.kind}"
        )
    if controller is not None:
        closed = data["closed_loop"]
        print(
            f"closed loop: {controller.describe()}; eigenvalues (eq. (19)) "
            f"{eigenvalues_text(controller.error_eigenvalues())} ({closed['eigen_class']})"
        )
    return 0


# ----------------------------------------------------------------------------- other models

PAPER = "pendulum"


def _x0(values: Sequence[float], dof: int) -> tuple[float, ...]:
    if len(values) != 2 * dof:
        raise ValueError(f"--x0 takes {2 * dof} values (q and dq/dt of each joint), got {len(values)}")
    return tuple(values)


_Value = TypeVar("_Value")


def _number(option: str, name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{option} {name}: {text!r} is not a number") from None


def _name_values(
    option: str,
    items: Sequence[str] | None,
    names: Sequence[str],
    value: Callable[[str, str, str], _Value],
    metavar: str,
) -> dict[str, _Value]:
    """``--param m1=0.2`` items (every NAME=VALUE option) as {name: value(option, name, text)};
    each name one of the model's, and given once (the last of two would silently win)."""
    values: dict[str, _Value] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or name not in names:
            raise ValueError(
                f"{option} takes NAME={metavar} with NAME one of {', '.join(names)}, got {item!r}"
            )
        if name in values:
            raise ValueError(f"{option} {name} is given twice")
        values[name] = value(option, name, text)
    return values


def _assignments(option: str, items: Sequence[str] | None, names: Sequence[str]) -> dict[str, float]:
    """``--param m1=0.2`` items as {name: number} (see _name_values)."""
    return _name_values(option, items, names, _number, "VALUE")


def _file_values(args: argparse.Namespace, model: str, controller: bool) -> dict[str, float]:
    """The parameters of ``--params FILE`` (``--ctrl-params FILE`` for the controller's model) for
    ``model``; {} without the option. A file that cannot be read is a ValueError (one line, exit 2)."""
    from pendulum.core.parameter_files import ignored_text, read_parameter_file

    option = "--ctrl-params" if controller else "--params"
    file = getattr(args, option[2:].replace("-", "_"), None)
    if file is None:
        return {}
    try:
        read = read_parameter_file(file, model)
    except OSError as error:
        raise ValueError(f"{option}: cannot read {file!r}: {error.strerror or error}") from None
    except ValueError as error:
        raise ValueError(f"{option} {error}") from None
    if read.ignored:
        print(f"{PROG}: note: {ignored_text(file, read)}", file=sys.stderr)
    return read.values


def _param_values(args: argparse.Namespace, model: Mechanism, controller: bool = False) -> dict[str, float]:
    """--params FILE with --param NAME=VALUE over it (--ctrl-params, --ctrl-param for the controller)."""
    option, items = ("--ctrl-param", args.ctrl_param) if controller else ("--param", args.param)
    return {
        **_file_values(args, model.name, controller),
        **_assignments(option, items, model.parameter_names),
    }


def _refuse_generic_params(args: argparse.Namespace) -> None:
    if args.param or args.ctrl_param:
        raise ValueError(
            "--param and --ctrl-param are for --model other than pendulum; use --m, --L, --g, --b"
        )


def _refuse_pendulum_options(args: argparse.Namespace, model: Mechanism) -> None:
    """The pendulum's own flags mean nothing for another model: say what to use instead."""
    for prefix in ("", "ctrl_"):
        for name in _PARAM_HELP:
            if getattr(args, f"{prefix}{name}", None) is not None:
                flag = f"--{prefix.replace('_', '-')}{name}"
                generic = "--ctrl-param" if prefix else "--param"
                raise ValueError(
                    f"{flag} is the pendulum's; {model.name} has {', '.join(model.parameter_names)}: "
                    f"use {generic} NAME=VALUE"
                )


def _mechanism_gains(args: argparse.Namespace, model: Mechanism) -> Any:
    """K (n, 2): --K K1 K2 on every joint, or eq. (16) of --Q1/--Q2/--R on every joint."""
    K, weights = _gain_options(args)
    if K is not None:
        return np.array([list(K)] * model.dof)
    return model.lq_gains(*(weights or DEFAULT_WEIGHTS))


def _mechanism_run(
    args: argparse.Namespace, model: Mechanism
) -> tuple[Any, Any, dict[str, float], dict[str, float]]:
    """The run that ``simulate --model`` and ``animate`` ask for: (trajectory, K, plant, the
    controller's model)."""
    plant = _param_values(args, model)
    ctrl = _param_values(args, model, controller=True)
    K = _mechanism_gains(args, model)
    reference = [[args.ref_amplitude, args.ref_frequency, args.ref_phase, args.ref_offset]] * model.dof
    run = _run_simulation(
        args,
        model.simulate,
        None if args.x0 is None else _x0(args.x0, model.dof),
        K=K,
        plant=plant,
        controller=ctrl,
        reference=reference,
        t_final=args.t_final,
        dt=args.dt,
        control_period=args.control_period,
        record_every=args.record_every,
        metric_after=args.metric_after,
        **_effects_options(args),
    )
    return run, K, plant, ctrl


def _simulate_mechanism(args: argparse.Namespace) -> int:
    model = mechanism(args.model)
    _refuse_pendulum_options(args, model)
    if args.plot is not None:
        figures.figure_format(args.plot)
    run, K, plant, ctrl = _mechanism_run(args, model)
    names = [*model.state_names, *model.input_names]
    if args.csv is not None:
        header = [
            "t",
            *names,
            *(f"{q}_d" for q in model.state_names),
            *(f"dd{q}_d" for q in model.state_names[: model.dof]),
        ]
        rows = [
            [t, *q, *qd, *tau, *q_d, *qd_d, *qdd_d]
            for t, q, qd, tau, q_d, qd_d, qdd_d in zip(
                run.t.tolist(),
                run.q.tolist(),
                run.qd.tolist(),
                run.tau.tolist(),
                run.q_d.tolist(),
                run.qd_d.tolist(),
                run.qdd_d.tolist(),
            )
        ]
        text = ",".join(header) + "\n" + "".join(",".join(repr(v) for v in row) + "\n" for row in rows)
        _write_text(args.csv, text)
    summary = {
        "model": model.name,
        "K": K.tolist(),
        "plant": {**model.defaults, **plant},
        "controller_model": {**model.defaults, **ctrl},
        "closed_loop_eigenvalues": [
            [[float(e.real), float(e.imag)] for e in row] for row in model.error_eigenvalues(K)
        ],
        "rms_error": run.rms_error,
        "max_abs_error_after": run.max_abs_error_after,
        "max_abs_torque": run.max_abs_torque,
        "final_state": [*run.q[-1].tolist(), *run.qd[-1].tolist()],
        "final_error": run.error[-1].tolist(),
        **_effects_options(args),
    }
    if args.json is not None:
        _write_text(args.json, json.dumps(summary, allow_nan=False) + "\n")
    if args.plot is not None:
        title = f"{model.title}: K = {K.round(4).tolist()}"
        figures.save(figures.joint_tracking_figure(run, title, list(model.state_names)), args.plot)
    if "-" not in (args.csv, args.json):
        eig = "; ".join(
            f"joint {i + 1}: {eigenvalues_text(row)}" for i, row in enumerate(model.error_eigenvalues(K))
        )
        mismatch = (
            " (the controller's model differs from the plant: the eigenvalues are the nominal loop's)"
            if not np.array_equal(model.params(ctrl), model.params(plant))
            else ""
        )
        print(
            f"{model.name}: K = {K.round(4).tolist()}; closed-loop eigenvalues (eq. (19)) {eig}{mismatch}. "
            f"Over t = 0 .. {run.t[-1]:g} s: rms error {run.rms_error:.4g} rad, max |e| after "
            f"{args.metric_after if args.metric_after is not None else min(METRIC_AFTER, args.t_final):g} s "
            f"{run.max_abs_error_after:.4g} rad, max |tau| {run.max_abs_torque:.4g} N*m, final error "
            f"{', '.join(f'{e:.3g}' for e in run.error[-1])} rad."
        )
        written = [f for f in (args.csv, args.json, args.plot) if f is not None]
        if written:
            print(f"wrote {', '.join(written)}")
    return 0


def _analyze_mechanism(args: argparse.Namespace) -> int:
    model = mechanism(args.model)
    _refuse_pendulum_options(args, model)
    if (args.k_min, args.k_max) != (-1, 2):
        raise ValueError(
            f"--k-min/--k-max are the pendulum's; {model.name}'s equilibria are its 2^n rest configurations"
        )
    params = _param_values(args, model)
    rows = model.equilibria(params)
    data: dict[str, Any] = {
        "model": model.name,
        "params": {**model.defaults, **params},
        "equilibria": [
            {"q": list(e.q), "eigenvalues": [[z.real, z.imag] for z in e.eigenvalues], "class": e.kind}
            for e in rows
        ],
    }
    gains = None
    if _gain_options(args) != (None, None):
        gains = _mechanism_gains(args, model)
        data["closed_loop"] = {
            "K": gains.tolist(),
            "eigenvalues": [
                [[float(e.real), float(e.imag)] for e in row] for row in model.error_eigenvalues(gains)
            ],
        }
    if args.json is not None:
        _write_text(args.json, json.dumps(data, indent=2, allow_nan=False) + "\n")
        if args.json == "-":
            return 0
    print(f"{model.title}: " + ", ".join(f"{k} = {v:g}" for k, v in data["params"].items()))
    for e in rows:
        angles = ", ".join("0" if q == 0 else "pi" for q in e.q)
        print(f"q = ({angles}): {eigenvalues_text(np.array(e.eigenvalues))} -> {e.kind}")
    if gains is not None:
        for i, row in enumerate(model.error_eigenvalues(gains)):
            print(
                f"closed loop, joint {i + 1}: K = [{gains[i, 0]:.4f}, {gains[i, 1]:.4f}]; "
                f"eigenvalues (eq. (19)) {eigenvalues_text(row)}"
            )
    return 0


def _add_model(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model",
        default=PAPER,
        choices=mechanisms(),
        help="the generated model (default pendulum, the paper's); the others take --param NAME=VALUE",
    )
    parser.add_argument(
        "--param", action="append", metavar="NAME=VALUE", help="a parameter of --model (repeatable)"
    )
    parser.add_argument(
        "--ctrl-param",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter of the controller's model of --model (repeatable)",
    )
    _add_param_files(parser)


def _add_param_files(parser: argparse.ArgumentParser) -> None:
    """--params FILE and --ctrl-params FILE; --param/--ctrl-param override them."""
    files = "a parameter file, .yaml/.yml/.toml: the rig's flat NAME: VALUE or pendulum.save_parameters'"
    parser.add_argument(
        "--params", metavar="FILE", help=f"the plant's parameters from {files} (--param overrides)"
    )
    parser.add_argument(
        "--ctrl-params",
        metavar="FILE",
        help=f"the controller model's parameters from {files} (--ctrl-param overrides)",
    )


# ----------------------------------------------------------------------------- phase-portrait


def _cmd_phase_portrait(args: argparse.Namespace) -> int:
    figures.figure_format(args.out)
    params = _params(args, "", "params")
    fig = figures.phase_portrait_figure(params, tuple(args.theta_range), tuple(args.dtheta_range))
    figures.save(fig, args.out)
    print(f"wrote {args.out}")
    return 0


# ----------------------------------------------------------------------------- tune


def _weights_text(cost: Any) -> str:
    q1 = ", ".join(f"{v:.6g}" for v in cost.Q1)
    q2 = ", ".join(f"{v:.6g}" for v in cost.Q2)
    K = "; ".join(f"{k1:.6g}, {k2:.6g}" for k1, k2 in cost.K)
    return f"Q1/R = [{q1}], Q2/R = [{q2}] (R = 1), K = [{K}]"


def _cost_text(cost: Any, w: float) -> str:
    return f"J = {cost.J:.9g} = tracking {cost.tracking_cost:.9g} + {w:g} * torque {cost.torque_cost:.9g}"


def _tune_plants(args: argparse.Namespace) -> list[dict[str, float]] | None:
    """``--plant m=0.12,b=0.01`` (repeatable): the robust set, each plant its own --plant."""
    if not args.plant:
        return None
    names = mechanism(args.model).parameter_names
    return [_assignments("--plant", item.split(","), names) for item in args.plant]


def _plant_text(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


def _cmd_tune(args: argparse.Namespace) -> int:
    from pendulum.studies.tuning import TuningFailed, torque_weight_value, tune_weights

    w = torque_weight_value(args.torque_weight)
    plants = _tune_plants(args)
    # a line on a terminal when the tuning is long (10^5 steps and more: ~1.5 s and up)
    shown = sys.stderr.isatty() and args.t_final >= 1e5 * args.dt

    def progress(done: int) -> None:
        sys.stderr.write(f"\rtune: IPOPT iteration {done}")
        sys.stderr.flush()

    try:
        result = tune_weights(
            w,
            model=args.model,
            t_final=args.t_final,
            dt=args.dt,
            plants=plants,
            progress=progress if shown else None,
        )
    except TuningFailed as failure:  # not a usage error: 1, the run's failure
        print(f"{PROG}: error: {failure}", file=sys.stderr)
        return 1
    finally:
        if shown:
            sys.stderr.write("\r" + " " * 40 + "\r")
    s = result.scenario
    robust = len(s.plants) > 1
    plant_text = (
        f"the mean J over {len(s.plants)} plants ({'; '.join(args.plant)}), the controller's model nominal"
        if robust
        else "nominal model"
        if plants is None
        else f"plant {args.plant[0]}, the controller's model nominal"
    )
    bounds = f"; bound active: {'; '.join(result.active_bounds)}" if result.active_bounds else ""
    lines = [
        f"scenario: {s.model}, x0 = 0, T = {s.t_final:g} s, dt = {s.dt:g} s, the paper's reference, "
        f"{plant_text}; J = (1/T) int e^2 dt + w (1/T) int tau^2 dt, w = {w:g}",
        f"optimum: {_weights_text(result)}",
        f"  {_cost_text(result, w)}",
        f"  IPOPT {result.status}, {result.iterations} iterations, {result.seconds:.2f} s{bounds}",
    ]
    if robust:
        lines.append(f"  J on each plant: [{_plant_text(result.optimum.plant_J)}]")
    for i, (cost, gain_set) in enumerate(zip(result.paper, paper.GAIN_SETS), start=1):
        lines.append(f"paper set {i} ({gain_set.weights_label()}): {_weights_text(cost)}")
        lines.append(f"  {_cost_text(cost, w)}")
        if robust:
            lines.append(f"  J on each plant: [{_plant_text(cost.plant_J)}]")
    if args.json:
        _write_text(args.json, json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n")
    if args.json != "-":  # stdout holds the JSON alone, as for simulate and analyze
        print("\n".join(lines))
    return 0


# ----------------------------------------------------------------------------- robustness


def _cmd_robustness(args: argparse.Namespace) -> int:
    from pendulum.core._checks import positive_int
    from pendulum.core._outputs import check_file
    from pendulum.paper.figures import robustness_figure
    from pendulum.studies.robustness import MAX_AXIS, data_format, ratio_axis, robustness_map

    figures.figure_format(args.out)  # every output is checked before the run
    outputs = [check_file("--out", args.out)]
    if args.data is not None:
        data_format(args.data)
        outputs.append(check_file("--data", args.data))
    plant = _params(args, "", "plant")
    controller = _controller(args, plant) or Controller.lq(*DEFAULT_WEIGHTS, plant)
    nx, ny = (positive_int(f"--n {axis}", value, MAX_AXIS) for axis, value in zip(("NX", "NY"), args.n))
    xs = ratio_axis(args.x, args.x_range, nx, "--x-range")
    ys = ratio_axis(args.y, args.y_range, ny, "--y-range")
    from pendulum.core.distributed import scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        result = robustness_map(
            controller.K,
            x=args.x,
            y=args.y,
            x_ratios=xs,
            y_ratios=ys,
            plant=plant,
            t_final=args.t_final,
            dt=args.dt,
            metric_after=args.metric_after,
            tolerance=args.tolerance,
            threads=args.threads,
            progress=Progress(sys.stderr, f"robustness map ({nx} x {ny})"),
            client=client,
        )
    for output in outputs:  # check_file allows a folder that does not exist yet
        output.parent.mkdir(parents=True, exist_ok=True)
    figures.save(robustness_figure(result, f"{controller.describe()}: rms tracking error"), args.out)
    written = [args.out]
    if args.data is not None:
        result.save(args.data)
        written.append(args.data)
    total = result.diverged.size
    stable = result.derived_stable
    tracked = ~result.diverged & ~result.lost_tracking
    print(
        f"{controller.describe()}: {nx} x {ny} map of {args.x}^/{args.x} in [{xs[0]:g}, {xs[-1]:g}] and "
        f"{args.y}^/{args.y} in [{ys[0]:g}, {ys[-1]:g}] over {result.scenario['t_final']:g} s: "
        f"{int(result.diverged.sum())} diverged, {int(result.lost_tracking.sum())} lost tracking "
        f"(max |e| after {result.scenario['metric_after']:g} s > {result.scenario['tolerance']:g} rad), "
        f"{int(tracked.sum())} tracked, of {total}; derived stable at rest (a1 > 0, a0 > 0): "
        f"{int(stable.sum())}, of which {int((stable & tracked).sum())} tracked; derived unstable: "
        f"{int((~stable).sum())}, of which {int((~stable & tracked).sum())} tracked."
    )
    print(f"wrote {', '.join(written)}")
    return 0


def _add_robustness(commands: Any) -> None:
    from pendulum.studies.robustness import DEFAULT_RANGES, DEFAULT_SIZE, NAMES

    rob = commands.add_parser(
        "robustness",
        help="map the tracking error over two model-error ratios, with the derived stability boundary",
        description="Simulate the closed loop on the batch engine over a grid of two ratios p^/p of the "
        "controller's model to the plant (default m^/m and b^/b, 256 x 256) over the paper's scenario "
        "(x0 = 0, the paper's reference, 10 s, dt = 1 ms); draw the rms tracking error (log scale), mark "
        "diverged runs and lost tracking (max |e| after --metric-after above --tolerance, default the "
        "reference's amplitude 0.1 rad), and draw the derived boundary a1 = 0, a0 = 0 of the loop "
        "linearised at rest over it.",
    )
    _add_gains(rob, optional=False)
    _add_params(rob, "", "plant")
    axes = rob.add_argument_group("map")
    ranges = ", ".join(f"{n}: {lo:g} .. {hi:g}" for n, (lo, hi) in DEFAULT_RANGES.items())
    axes.add_argument("--x", choices=NAMES, default="m", help="the parameter of the x axis (default m)")
    axes.add_argument("--y", choices=NAMES, default="b", help="the parameter of the y axis (default b)")
    for axis in ("x", "y"):
        axes.add_argument(
            f"--{axis}-range",
            type=float,
            nargs=2,
            metavar=("LO", "HI"),
            help=f"ratios p^/p of the {axis} axis (default by parameter: {ranges})",
        )
    axes.add_argument(
        "--n",
        type=int,
        nargs=2,
        default=list(DEFAULT_SIZE),
        metavar=("NX", "NY"),
        help="points along x and y (default 256 256)",
    )
    run = rob.add_argument_group("run")
    run.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="duration [s] (default 10)"
    )
    run.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    run.add_argument(
        "--metric-after",
        type=float,
        metavar="S",
        help=f"max |e| counts from this time [s] (default min({METRIC_AFTER:g}, --t-final))",
    )
    run.add_argument(
        "--tolerance",
        type=float,
        metavar="RAD",
        help="lost tracking: max |e| after --metric-after above this [rad] "
        "(default the reference's amplitude)",
    )
    run.add_argument("--threads", type=int, metavar="N", help="worker threads (default: all cores)")
    _add_scheduler(run)
    out = rob.add_argument_group("output")
    out.add_argument(
        "--out",
        default="robustness.png",
        metavar="FILE",
        help="the map, .png or .svg (default robustness.png)",
    )
    out.add_argument("--data", metavar="FILE", help="the map's data, .json or .npz")
    rob.set_defaults(run=_cmd_robustness, parser=rob)  # parser: usage errors name the subcommand


# ----------------------------------------------------------------------------- montecarlo


def _sample_count(text: str) -> int:
    """--n as an integer; 1e6 and 1_000_000 are read too (a whole number written as a float)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid sample count: {text!r}") from None
    if not (math.isfinite(value) and value.is_integer()):
        raise argparse.ArgumentTypeError(f"the sample count must be a whole number, got {text!r}")
    return int(value)


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_folder, replaced_set
    from pendulum.studies.montecarlo import Distribution, monte_carlo, parse_distribution

    def distribution(option: str, name: str, text: str) -> Distribution:
        return parse_distribution(text, f"{option} {name}")

    model = mechanism(args.model)
    names = model.parameter_names
    dists = _name_values("--param", args.param, names, distribution, "DIST")
    ctrl = _param_values(args, model, controller=True)
    fixed, weights = _gain_options(args)
    gains: dict[str, Any] = (
        {"K": [list(fixed)] * model.dof}
        if fixed is not None
        else dict(zip(("Q1", "Q2", "R"), weights or DEFAULT_WEIGHTS))
    )
    out = check_folder("--out", args.out)  # before the run, not after it
    from pendulum.core.distributed import scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        result = monte_carlo(
            args.n,
            dists,
            seed=args.seed,
            model=model.name,
            controller=ctrl,
            plant=_file_values(args, model.name, controller=False),
            x0=None if args.x0 is None else _x0(args.x0, model.dof),
            t_final=args.t_final,
            dt=args.dt,
            metric_after=args.metric_after,
            tolerance=args.tolerance,
            threads=args.threads,
            progress=Progress(sys.stderr, "monte carlo"),
            client=client,
            **gains,
        )
    data = result.to_dict()
    files = ["montecarlo.json", "montecarlo.png", *(["montecarlo.npz"] if args.npz else [])]
    # one set: a montecarlo.npz of an earlier run would not describe these samples, so it goes
    with replaced_set(out, MONTE_CARLO_FILES) as staging:
        write_text(staging / files[0], json.dumps(data, indent=2, allow_nan=False) + "\n")
        figures.save(figures.montecarlo_figure(result), staging / files[1])
        if args.npz:
            result.save_npz(staging / files[2])
    written = [out / name for name in files]
    varied = ", ".join(f"{name} ~ {d.text()}" for name, d in result.distributions.items()) or "none"
    K = "; ".join(f"{k1:.4g}, {k2:.4g}" for k1, k2 in result.K)
    print(
        f"monte carlo: {len(result)} samples of {result.model}, seed {result.seed}; varied: {varied}; "
        f"K = [{K}]; T = {args.t_final:g} s, dt = {args.dt:g} s"
    )
    for name, stats in data["metrics"].items():
        p = stats["percentiles"]
        if stats["count"] == 0:
            print(f"  {name}: no sample without divergence")
            continue
        print(
            f"  {name} [{stats['unit']}] over {stats['count']} samples: mean {stats['mean']:.4g}, "
            f"p5 {p['5']:.4g}, p50 {p['50']:.4g}, p95 {p['95']:.4g}, p99 {p['99']:.4g}"
        )
    counts = data["counts"]
    print(
        f"  lost tracking: {result.fraction_lost:.2%} ({counts['lost']} of {counts['samples']}: "
        f"{counts['diverged']} diverged, {counts['lost'] - counts['diverged']} with max |e| after "
        f"{result.metric_after:g} s > {result.tolerance:g} rad)"
    )
    print(f"wrote {', '.join(str(path) for path in written)}")
    return 0


def _add_montecarlo(commands: Any) -> None:
    from pendulum.studies import montecarlo

    mc = commands.add_parser(
        "montecarlo",
        help="Monte Carlo over plant parameters, the controller fixed",
        description="Draw N plant parameter sets (--param NAME=uniform:LO:HI or NAME=normal:MEAN:STD; "
        "a normal is truncated to the parameter's physical range by rejection; parameters not given stay "
        "nominal), simulate each under one controller whose model is nominal (or --ctrl-param) on the "
        "paper's scenario (x0 = 0, its reference, 5 s), and write the distributions of the rms error, "
        "max |tau| and the fraction that lost tracking (diverged, or max |e| after --metric-after above "
        "--tolerance) to DIR/montecarlo.json and DIR/montecarlo.png.",
    )
    mc.add_argument(
        "--n",
        required=True,
        type=_sample_count,
        metavar="N",
        help=f"samples, 1 .. {montecarlo.MAX_SAMPLES:.0e} (1e6 is read as 1000000)",
    )
    mc.add_argument(
        "--model", default=PAPER, choices=mechanisms(), help="the generated model (default pendulum)"
    )
    mc.add_argument(
        "--param",
        action="append",
        metavar="NAME=DIST",
        help="a plant parameter's distribution, uniform:LO:HI or normal:MEAN:STD (repeatable)",
    )
    mc.add_argument(
        "--ctrl-param",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter of the controller's model (default nominal; repeatable)",
    )
    _add_param_files(mc)  # --params: the nominal plant, whose parameters not drawn keep their value
    mc.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the samples (default 0)")
    _add_gains(mc, optional=False)
    run = mc.add_argument_group("run")
    run.add_argument(
        "--x0", type=float, nargs="+", metavar="X", help="initial state, 2 values per joint (default rest)"
    )
    run.add_argument(
        "--t-final", type=float, default=montecarlo.T_FINAL, metavar="S", help="horizon [s] (default 5)"
    )
    run.add_argument(
        "--dt", type=float, default=montecarlo.DT, metavar="S", help="RK4 step [s] (default 0.001)"
    )
    run.add_argument(
        "--metric-after",
        type=float,
        metavar="S",
        help="max |e| counts from this time [s] (default --t-final / 2)",
    )
    run.add_argument(
        "--tolerance",
        type=float,
        default=montecarlo.TOLERANCE,
        metavar="RAD",
        help="lost tracking: max |e| after --metric-after above this [rad] (default "
        f"{montecarlo.TOLERANCE:g}, half the reference's amplitude)",
    )
    run.add_argument("--threads", type=int, metavar="T", help="worker threads (default: all cores)")
    _add_scheduler(run)
    out = mc.add_argument_group("output")
    out.add_argument(
        "--out", default="out", metavar="DIR", help="output folder, created if missing (default out)"
    )
    out.add_argument(
        "--npz",
        action="store_true",
        help="also write every sample to DIR/montecarlo.npz (without it, an earlier run's "
        "montecarlo.npz is removed: DIR's montecarlo files are replaced as one set)",
    )
    mc.set_defaults(run=_cmd_montecarlo, parser=mc)  # parser: usage errors name the subcommand


# ----------------------------------------------------------------------------- derive

DERIVE_EXTRA = "pip install 'lq-pendulum[derive]'"


def _cmd_derive(args: argparse.Namespace) -> int:
    """``python -m derive --model-file``: derive/ and SymPy come with the [derive] extra only."""
    try:
        import sympy  # noqa: F401  (imported here only: the runtime never imports it)

        from derive.__main__ import main as derive_main
    except ImportError:
        raise UsageError(f"deriving a model needs SymPy: {DERIVE_EXTRA}") from None

    chosen = [item for name in args.model or () for item in ("--model", name)]
    return derive_main(["--model-file", args.model_file, "--out", args.out, *chosen])


def _add_derive(commands: Any) -> None:
    der = commands.add_parser(
        "derive",
        help="derive your own model file into generated C and CasADi code",
        description="Derive the models of a Python file that defines MODELS (a tuple of "
        "derive.model.LagrangianModel, as the package's derive/models do) and write DIR/<model>/ "
        "(equations.md, casadi_model.py, metadata.py, model.c, model.h), the files `make derive` "
        f"writes; then run it with pendulum.load_mechanism(DIR). Needs SymPy: {DERIVE_EXTRA}.",
    )
    der.add_argument("model_file", metavar="MODEL_FILE", help="the Python file defining MODELS")
    der.add_argument(
        "--out", required=True, metavar="DIR", help="output folder; only DIR/<model>/ is written"
    )
    der.add_argument(
        "--model", action="append", metavar="NAME", help="derive only this model of the file (repeatable)"
    )
    der.set_defaults(run=_cmd_derive, parser=der)  # parser: usage errors name the subcommand


# ----------------------------------------------------------------------------- parser


def _cmd_export_c(args: argparse.Namespace) -> int:
    from pendulum.core.export_c import export_c

    written = export_c(args.model, args.dir, force=args.force)
    print(f"wrote {len(written)} files to {args.dir}: make builds the example closed loop", file=sys.stderr)
    return 0


def _add_export_c(commands: Any) -> None:
    exp = commands.add_parser(
        "export-c",
        help="write a model's C model and controller as a self-contained folder",
        description="Write DIR with the generated model.c/.h and controller.c/.h of --model (the "
        "sampled-data LQ computed-torque controller with its nominal parameters and section IV's first "
        "gain set), equations.md, an example main.c running the closed loop and printing its final "
        "state, and a Makefile (make: C99 double build; make FLOAT=1: float build).",
    )
    exp.add_argument("--model", required=True, choices=mechanisms(), help="the generated model")
    exp.add_argument("dir", metavar="DIR", help="output folder: missing or empty (or see --force)")
    exp.add_argument(
        "--force", action="store_true", help="write into a folder that is not empty (other files are kept)"
    )
    exp.set_defaults(run=_cmd_export_c, parser=exp)  # parser: usage errors name the subcommand


# ----------------------------------------------------------------------------- animate


def _cmd_animate(args: argparse.Namespace) -> int:
    from pendulum.core._outputs import check_file
    from pendulum.paper.animation import frame_indices

    model = mechanism(args.model)
    _refuse_pendulum_options(args, model)
    if not args.out.lower().endswith(".gif"):
        raise ValueError(f"--out must be a .gif file, got {args.out!r}")
    check_file("--out", args.out)
    if (
        math.isfinite(args.t_final) and args.t_final > 0
    ):  # frames sized before the run; simulate checks t_final
        frame_indices(np.array([0.0, args.t_final]), args.fps, args.speed)
    try:
        import PIL  # noqa: F401  (a dependency of matplotlib, so normally there)
    except ImportError:
        raise ValueError(
            "animate writes the GIF with Pillow, which is not installed: pip install pillow"
        ) from None
    run, K, plant, _ = _mechanism_run(args, model)
    title = f"{model.title}\nK = {K.round(3).tolist()}"
    path = figures.animate(
        run, model, args.out, params=plant, fps=args.fps, speed=args.speed, dpi=args.dpi, title=title
    )
    frames = len(frame_indices(run.t, args.fps, args.speed))
    print(f"{model.name}: {frames} frames at {args.fps:g} fps over t = 0 .. {run.t[-1]:g} s; wrote {path}")
    return 0


def _add_animate(commands: Any) -> None:
    """``animate``: simulate --model's run options, and the GIF's."""
    anim = commands.add_parser(
        "animate",
        help="animate a planar mechanism's closed loop as a GIF",
        description="Simulate the closed loop as 'simulate --model' does and draw each link from the joint "
        "angles and the link lengths (L, or L1 .. Ln), the reference pose dashed, into a GIF.",
    )
    _add_model(anim)
    _add_gains(anim, optional=False)
    _add_run(anim)
    gif = anim.add_argument_group("animation")
    gif.add_argument("--out", required=True, metavar="FILE", help="the GIF to write (.gif)")
    gif.add_argument(
        "--fps", type=float, default=25.0, metavar="N", help="frames per second, 0 < N <= 50 (default 25)"
    )
    gif.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="simulated seconds per second shown (default 1)"
    )
    gif.add_argument(
        "--dpi", type=int, default=80, metavar="N", help="pixels per inch of the 4 in frame (default 80)"
    )
    _add_effects(anim)
    anim.set_defaults(run=_cmd_animate, parser=anim)  # parser: usage errors name the subcommand


def _add_run(parser: argparse.ArgumentParser) -> None:
    """The run options of ``simulate`` (and ``animate``): --x0, --t-final, --dt, --control-period,
    --record-every, --metric-after and the reference's --ref-*."""
    timing = parser.add_argument_group("run")
    timing.add_argument(
        "--x0",
        type=float,
        nargs="+",
        metavar="X",
        help="initial state [q, dq/dt] [rad, rad/s], 2 values per joint (default rest)",
    )
    timing.add_argument("--t-final", type=float, default=10.0, metavar="S", help="duration [s] (default 10)")
    timing.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    timing.add_argument(
        "--control-period",
        type=float,
        metavar="S",
        help="hold the torque for this period [s], a multiple of --dt (default: continuous)",
    )
    timing.add_argument(
        "--record-every",
        type=int,
        default=1,
        metavar="N",
        help="keep every N-th step in --csv/--json/--plot (default 1)",
    )
    timing.add_argument(
        "--metric-after",
        type=float,
        metavar="S",
        help="max |e| counts from this time [s] (default min(5, --t-final))",
    )
    ref = parser.add_argument_group(
        "reference theta_d = offset + amplitude cos(frequency t + phase)",
        "default: the paper's cos(pi t / 2) / 10",
    )
    ref.add_argument(
        "--ref-amplitude",
        type=float,
        default=paper.REFERENCE.amplitude,
        metavar="RAD",
        help="amplitude [rad] (default 0.1)",
    )
    ref.add_argument(
        "--ref-frequency",
        type=float,
        default=paper.REFERENCE.angular_frequency,
        metavar="RAD_S",
        help="ANGULAR frequency [rad/s], not Hz (default pi/2 = 1.5708)",
    )
    ref.add_argument("--ref-phase", type=float, default=0.0, metavar="RAD", help="phase [rad] (default 0)")
    ref.add_argument("--ref-offset", type=float, default=0.0, metavar="RAD", help="offset [rad] (default 0)")


def build_parser() -> argparse.ArgumentParser:
    """The ``pendulum`` argument parser with its subcommands ``reproduce``, ``simulate``,
    ``analyze``, ``phase-portrait``, ``tune``, ``robustness``, ``montecarlo``, ``derive``,
    ``export-c``, ``animate`` and ``identify``."""
    parser = _Parser(
        prog=PROG,
        description="LQ computed-torque control of an actuated pendulum with friction: reproduce the "
        "paper's section IV, simulate the closed loop, analyse equilibria, draw the phase portrait, tune "
        "the LQ weights, map the robustness to model error, run a Monte Carlo over plant parameters.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    rep = commands.add_parser(
        "reproduce",
        help="simulate section IV, write its figures, report.md and report.json",
        description="Simulate the paper's two gain sets (Q1=Q2=20, R=1 and Q1=Q2=5, R=10) on the paper's "
        "parameters and reference, write Fig. 2, 4, 5, torque and error figures, report.md and report.json.",
    )
    rep.add_argument(
        "--out", default="out", metavar="DIR", help="output folder, created if missing (default out)"
    )
    rep.add_argument(
        "--x0",
        type=float,
        nargs=2,
        default=paper.X0,
        metavar=("THETA", "DTHETA"),
        help="initial state [rad, rad/s]; the paper states none (default 0 0)",
    )
    rep.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="duration [s] (default 10)"
    )
    rep.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    rep.add_argument(
        "--formats",
        nargs="+",
        choices=sorted(figures.FORMATS.values()),
        default=["png", "svg"],
        help="figure formats (default png svg)",
    )
    rep.set_defaults(run=_cmd_reproduce, parser=rep)  # parser: usage errors name the subcommand

    sim = commands.add_parser(
        "simulate",
        help="simulate one closed loop",
        description="Simulate the LQ computed-torque loop (eq. (12), (17)) with fixed-step RK4 and print a "
        "summary. The plant and the controller's model have separate parameters (mismatch studies); both "
        "default to the paper's values.",
    )
    _add_model(sim)
    _add_params(sim, "", "plant")
    _add_params(sim, "ctrl-", "controller model")
    _add_gains(sim, optional=False)
    _add_run(sim)
    out = sim.add_argument_group("output")
    out.add_argument("--csv", metavar="FILE", help="write the trajectory as CSV ('-': stdout)")
    out.add_argument("--json", metavar="FILE", help="write the trajectory and metrics as JSON ('-': stdout)")
    out.add_argument("--plot", metavar="FILE", help="plot the run (.png or .svg)")
    _add_effects(sim)
    sim.set_defaults(run=_cmd_simulate, parser=sim)  # parser: usage errors name the subcommand

    ana = commands.add_parser(
        "analyze",
        help="equilibria, eigenvalues, classes; closed-loop eigenvalues",
        description="Equilibria (k pi, 0) (eq. (8)), the eigenvalues of their linearisation (eq. (10)-(11)) "
        "and their class; with gains, the closed-loop error eigenvalues (eq. (19)).",
    )
    _add_model(ana)
    _add_params(ana, "", "plant")
    ana.add_argument("--k-min", type=int, default=-1, metavar="K", help="first k (default -1)")
    ana.add_argument("--k-max", type=int, default=2, metavar="K", help="last k (default 2)")
    _add_gains(ana, optional=True)
    ana.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="write JSON to FILE, or to stdout when FILE is omitted or '-'",
    )
    ana.set_defaults(run=_cmd_analyze, parser=ana)  # parser: usage errors name the subcommand

    pp = commands.add_parser(
        "phase-portrait",
        help="draw Fig. 2, the open-loop phase portrait",
        description="Streamlines of the open-loop drift f(x) (eq. (7), u = 0) with the equilibria by class.",
    )
    pp.add_argument("--out", required=True, metavar="FILE", help="output file, .png or .svg")
    _add_params(pp, "", "plant")
    pp.add_argument(
        "--theta-range",
        type=float,
        nargs=2,
        default=(-2.25 * math.pi, 2.25 * math.pi),
        metavar=("LO", "HI"),
        help="theta axis [rad] (default -2.25 pi .. 2.25 pi)",
    )
    pp.add_argument(
        "--dtheta-range",
        "--omega-range",  # the old name, kept for compatibility
        dest="dtheta_range",
        type=float,
        nargs=2,
        default=(-20.0, 20.0),
        metavar=("LO", "HI"),
        help="dtheta axis [rad/s] (default -20 .. 20; --omega-range is its old name)",
    )
    pp.set_defaults(run=_cmd_phase_portrait, parser=pp)  # parser: usage errors name the subcommand

    tune = commands.add_parser(
        "tune",
        help="tune the LQ weights for tracking error against torque",
        description="Minimise J = (1/T) int e^2 dt + w (1/T) int tau^2 dt over Q1/R and Q2/R per joint "
        "(R = 1: K depends on the ratios only) by IPOPT with exact gradients through the CasADi rollout, "
        "on x0 = 0, the paper's reference and the nominal model; print the optimum and the paper's two "
        "gain sets on the same scenario. T / dt is at most 10^6 steps; exit code 1 when IPOPT finds no "
        "optimum.",
    )
    tune.add_argument(
        "--torque-weight", required=True, type=float, metavar="W", help="w > 0, the weight of the torque term"
    )
    tune.add_argument(
        "--model", default=PAPER, choices=mechanisms(), help="the generated model (default pendulum)"
    )
    tune.add_argument(
        "--t-final", type=float, default=paper.T_FINAL, metavar="S", help="horizon T [s] (default 10)"
    )
    tune.add_argument("--dt", type=float, default=1e-3, metavar="S", help="RK4 step [s] (default 0.001)")
    tune.add_argument(
        "--plant",
        action="append",
        metavar="NAME=VALUE[,NAME=VALUE]",
        help="a plant of the robust set (repeat for each; missing names nominal): minimise the mean J "
        "over them, the controller's model staying nominal (e.g. --plant m=0.12 --plant m=0.08)",
    )
    tune.add_argument("--json", metavar="FILE", help="write the result as JSON ('-': stdout)")
    tune.set_defaults(run=_cmd_tune, parser=tune)  # parser: usage errors name the subcommand
    _add_robustness(commands)
    _add_montecarlo(commands)
    add_identify(commands)
    _add_derive(commands)
    _add_export_c(commands)
    _add_animate(commands)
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
        except (UsageError, ValueError, UnknownName, SimulationDiverged, OSError) as error:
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
