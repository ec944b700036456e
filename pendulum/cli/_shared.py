"""What the commands of ``pendulum`` share: the parser class, the common options and their readers
(model, parameters, gains, run, saturation and noise, cluster), progress on stderr and the output to a
file or stdout."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import re
import sys
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any, NoReturn, TextIO, TypeVar

import numpy as np

from pendulum._generated.metadata import PARAMETERS
from pendulum.core._outputs import write_text
from pendulum.core.mechanism import Mechanism, mechanisms
from pendulum.core.reference import Sinusoid
from pendulum.core.scenario import Scenario
from pendulum.paper import section4 as paper
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller  # section IV's first gain set
from pendulum.paper.params import PendulumParams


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


#: Show progress for runs of more steps than this (~2 s at the ~200 ns per step of bench/results.json).
PROGRESS_MIN_STEPS = 10**7


PARAM_HELP = {name: (unit, default, meaning) for name, unit, default, _, meaning in PARAMETERS}


# Any number with a leading minus, "-1e-3", "-.5", "-inf" included: argparse's own pattern
# (r"^-\d+$|^-\d*\.\d+$") misses exponents, so "--x0 -1e-3 0" was read as an unknown option.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class UsageError(Exception):
    """A command line argparse refuses; main prints it as one line."""


class Parser(argparse.ArgumentParser):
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


def add_params(parser: argparse.ArgumentParser, prefix: str = "", whose: str = "plant") -> None:
    """--m --L --g --b (or --ctrl-m ...): each defaults to the paper's value (or to --params FILE's),
    not to another option; None when not given, so that a flag given overrides the file."""
    group = parser.add_argument_group(f"{whose} parameters (default: the paper's, section II.B)")
    for name, (unit, default, meaning) in PARAM_HELP.items():
        group.add_argument(
            f"--{prefix}{name}",
            dest=f"{prefix.replace('-', '_')}{name}",
            type=float,
            metavar="X",
            help=f"{whose} {meaning} [{unit}] (default {default:g})",
        )


def pendulum_params(args: argparse.Namespace, prefix: str, whose: str) -> PendulumParams:
    """The paper's parameters, over them those of --params FILE (--ctrl-params), over those the flags."""
    values = {name: default for name, (_, default, _) in PARAM_HELP.items()}
    values.update(file_values(args, PAPER, bool(prefix)))
    for name in PARAM_HELP:
        flag = getattr(args, f"{prefix}{name}")
        if flag is not None:
            values[name] = flag
    try:
        return PendulumParams(**values)
    except ValueError as error:
        raise ValueError(f"{whose}: {error}") from None


def add_gains(parser: argparse.ArgumentParser, optional: bool) -> None:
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


def gain_options(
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


def paper_controller(args: argparse.Namespace, params: PendulumParams) -> Controller | None:
    """The controller the gain options ask for; None when no gain option is given."""
    K, weights = gain_options(args)
    if K is not None:
        return Controller(K, params)
    return None if weights is None else Controller.lq(*weights, params)


def write_output(path: str, text: str) -> None:
    """``text`` to stdout for "-", else to the file ``path``, replaced only once it is complete."""
    if path == "-":
        sys.stdout.write(text)
    else:
        write_text(path, text)


def weights_json(controller: Controller) -> dict[str, float] | None:
    return None if controller.weights is None else dict(zip(("Q1", "Q2", "R"), controller.weights))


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


#: The run options read into a Scenario under their field's name (an option whose dest is a field
#: name: --t-final is t_final, ...); x0 (per joint) and the reference (--ref-*) are read apart.
SCENARIO_OPTIONS = tuple(
    f.name for f in dataclasses.fields(Scenario) if f.name not in ("x0", "reference", "progress", "client")
)


def scenario_from_args(args: argparse.Namespace, dof: int = 1) -> Scenario:
    """The one :class:`pendulum.Scenario` of a command's run options: every option whose dest is a
    Scenario field and that the command has (--t-final, --dt, --control-period, --record-every,
    --metric-after, --tau-max, --noise-std, --seed, --threads, ...), --x0 (2 values per joint of a
    model of ``dof`` joints) and the reference of the --ref-* options. Progress and the cluster's
    client are the caller's (:func:`run_simulation`). A new run setting is one option here whose
    dest is the new field."""
    options = vars(args)
    settings: dict[str, Any] = {name: options[name] for name in SCENARIO_OPTIONS if name in options}
    if options.get("x0") is not None:
        settings["x0"] = initial_state(args.x0, dof)
    if "ref_amplitude" in options:
        settings["reference"] = Sinusoid(
            args.ref_amplitude, args.ref_frequency, args.ref_phase, args.ref_offset
        )
    return Scenario(**settings)


def effects_options(args: argparse.Namespace) -> dict[str, Any]:
    """simulate's tau_max, noise_std and seed as its --json "settings" record them."""
    return {"tau_max": args.tau_max, "noise_std": args.noise_std, "seed": args.seed}


def run_simulation(args: argparse.Namespace, function: Callable[..., Any], *call: Any, **options: Any) -> Any:
    """``function(*call, **options)`` here with progress on stderr, or with --scheduler as one task
    on that Dask cluster (the same code, so the same result bit for bit)."""
    from pendulum.core.distributed import run_task, scheduler_client

    with scheduler_client(args.scheduler, args.scheduler_timeout) as client:
        if client is None:
            return function(*call, progress=Progress(sys.stderr, "simulating"), **options)
        return run_task(client, function, *call, **options)


def add_effects(parser: argparse.ArgumentParser) -> None:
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
    add_scheduler(group)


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


def add_scheduler(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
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


PAPER = "pendulum"


def initial_state(values: Sequence[float], dof: int) -> tuple[float, ...]:
    if len(values) != 2 * dof:
        raise ValueError(f"--x0 takes {2 * dof} values (q and dq/dt of each joint), got {len(values)}")
    return tuple(values)


_Value = TypeVar("_Value")


def _number(option: str, name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{option} {name}: {text!r} is not a number") from None


def name_values(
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


def assignments(option: str, items: Sequence[str] | None, names: Sequence[str]) -> dict[str, float]:
    """``--param m1=0.2`` items as {name: number} (see name_values)."""
    return name_values(option, items, names, _number, "VALUE")


def file_values(args: argparse.Namespace, model: str, controller: bool) -> dict[str, float]:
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


def param_values(args: argparse.Namespace, model: Mechanism, controller: bool = False) -> dict[str, float]:
    """--params FILE with --param NAME=VALUE over it (--ctrl-params, --ctrl-param for the controller)."""
    option, items = ("--ctrl-param", args.ctrl_param) if controller else ("--param", args.param)
    return {
        **file_values(args, model.name, controller),
        **assignments(option, items, model.parameter_names),
    }


def refuse_generic_params(args: argparse.Namespace) -> None:
    if args.param or args.ctrl_param:
        raise ValueError(
            "--param and --ctrl-param are for --model other than pendulum; use --m, --L, --g, --b"
        )


def refuse_pendulum_options(args: argparse.Namespace, model: Mechanism) -> None:
    """The pendulum's own flags mean nothing for another model: say what to use instead."""
    for prefix in ("", "ctrl_"):
        for name in PARAM_HELP:
            if getattr(args, f"{prefix}{name}", None) is not None:
                flag = f"--{prefix.replace('_', '-')}{name}"
                generic = "--ctrl-param" if prefix else "--param"
                raise ValueError(
                    f"{flag} is the pendulum's; {model.name} has {', '.join(model.parameter_names)}: "
                    f"use {generic} NAME=VALUE"
                )


def mechanism_gains(args: argparse.Namespace, model: Mechanism) -> Any:
    """K (n, 2): --K K1 K2 on every joint, or eq. (16) of --Q1/--Q2/--R on every joint."""
    K, weights = gain_options(args)
    if K is not None:
        return np.array([list(K)] * model.dof)
    return model.lq_gains(*(weights or DEFAULT_WEIGHTS))


def gains_json(model: Mechanism, K: Any) -> dict[str, Any]:
    """--json's "gains" for every model: K, one [K1, K2] row per joint (the pendulum's one row), and
    each joint's closed-loop error eigenvalues [[re, im], ...] (eq. (19))."""
    rows = np.asarray(K, dtype=float).reshape(model.dof, 2)
    return {
        "K": rows.tolist(),
        "closed_loop_eigenvalues": [
            [[float(e.real), float(e.imag)] for e in joint] for joint in model.error_eigenvalues(rows)
        ],
    }


def mechanism_run(
    args: argparse.Namespace, model: Mechanism
) -> tuple[Any, Any, dict[str, float], dict[str, float]]:
    """The run that ``simulate --model`` and ``animate`` ask for: (trajectory, K, plant, the
    controller's model)."""
    plant = param_values(args, model)
    ctrl = param_values(args, model, controller=True)
    K = mechanism_gains(args, model)
    run = run_simulation(
        args, model.simulate, scenario_from_args(args, model.dof), K=K, plant=plant, controller=ctrl
    )
    return run, K, plant, ctrl


def add_model(parser: argparse.ArgumentParser) -> None:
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
    add_param_files(parser)


def add_model_choice(parser: argparse.ArgumentParser, applies: str) -> None:
    """--model of a command that applies to some models only: any generated model is a choice (so
    that a misspelt name is argparse's one line listing them), and ``applies`` says which it takes."""
    parser.add_argument(
        "--model",
        default=PAPER,
        choices=mechanisms(),
        help=f"the generated model (default pendulum); {applies}",
    )


def refuse_model(args: argparse.Namespace, reason: str) -> None:
    """--model other than the pendulum for a command that is the pendulum's: a ValueError naming the
    command and the reason (one line, exit 2)."""
    if args.model != PAPER:
        raise ValueError(f"{args.parser.prog.removeprefix(PROG + ' ')}: {reason}")


def add_param_files(parser: argparse.ArgumentParser) -> None:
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


def add_run(parser: argparse.ArgumentParser) -> None:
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
