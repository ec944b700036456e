"""The ``pendulum`` command: reproduce the paper, simulate, analyse, draw the phase portrait, tune.

Bad input (a rule broken, a bad number, an unknown extension, a diverging run, an unwritable
path, a command line argparse refuses) prints one line ``pendulum: error: ...`` on stderr and
exits with 2, without a traceback; Ctrl-C prints ``pendulum: interrupted`` and exits with 130.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn, TextIO

import numpy as np

from pendulum import figures, paper
from pendulum._engine import METRIC_AFTER
from pendulum._generated.metadata import PARAMETERS
from pendulum.analysis import (
    MAX_EQUILIBRIUM_INDEX,
    eigen_class,
    eigenvalues_text,
    equilibria,
    mismatched_loop,
)
from pendulum.control import Controller
from pendulum.mechanism import Mechanism, mechanism, mechanisms
from pendulum.params import PendulumParams
from pendulum.reference import Sinusoid
from pendulum.report import reproduce
from pendulum.simulate import SimulationDiverged, SimulationResult, simulate

PROG = "pendulum"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
MAX_EQUILIBRIA = 10_000
#: The usual 5 % settling band: an overshoot is quoted only for a run whose |e| stayed within
#: this fraction of |e(0)| after --metric-after; otherwise the run did not track.
SETTLED_FRACTION = 0.05
#: Show progress for runs of more steps than this (~2 s at the ~200 ns per step of bench/results.json).
PROGRESS_MIN_STEPS = 10**7
DEFAULT_WEIGHTS = (20.0, 20.0, 1.0)  # section IV's first gain set
_PARAM_HELP = {name: (unit, default, meaning) for name, unit, default, _, meaning in PARAMETERS}

Command = Callable[[argparse.Namespace], int]

# Any number with a leading minus, "-1e-3", "-.5", "-inf" included: argparse's own pattern
# (r"^-\d+$|^-\d*\.\d+$") misses exponents, so "--x0 -1e-3 0" was read as an unknown option.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class UsageError(Exception):
    """A command line argparse refuses; main prints it as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with negative numbers as option values and usage errors as one line (the usage
    block is for --help); the subcommand parsers are of this class too."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse reads an argument matching this as a value, as long as no option of the
        # parser looks like a negative number (none does)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _add_params(parser: argparse.ArgumentParser, prefix: str = "", whose: str = "plant") -> None:
    """--m --L --g --b (or --ctrl-m ...): each defaults to the paper's value, not to another option."""
    group = parser.add_argument_group(f"{whose} parameters (default: the paper's, section II.B)")
    for name, (unit, default, meaning) in _PARAM_HELP.items():
        group.add_argument(
            f"--{prefix}{name}",
            dest=f"{prefix.replace('-', '_')}{name}",
            type=float,
            default=default,
            metavar="X",
            help=f"{whose} {meaning} [{unit}] (default {default:g})",
        )


def _params(args: argparse.Namespace, prefix: str, whose: str) -> PendulumParams:
    values = {name: getattr(args, f"{prefix}{name}") for name in _PARAM_HELP}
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


def _controller(args: argparse.Namespace, params: PendulumParams) -> Controller | None:
    """The controller the gain options ask for; None when no gain option is given."""
    weights = (args.Q1, args.Q2, args.R)
    if args.K is not None:
        if any(w is not None for w in weights):
            args.parser.error("argument --K: not allowed with --Q1/--Q2/--R")
        return Controller((args.K[0], args.K[1]), params)
    if all(w is None for w in weights):
        return None
    q1, q2, r = (default if w is None else w for w, default in zip(weights, DEFAULT_WEIGHTS))
    return Controller.lq(q1, q2, r, params)


def _open_output(path: str) -> TextIO:
    return sys.stdout if path == "-" else open(path, "w", encoding="utf-8")  # noqa: SIM115


def _write_text(path: str, text: str) -> None:
    handle = _open_output(path)
    try:
        handle.write(text)
    finally:
        if handle is not sys.stdout:
            handle.close()


def _weights(controller: Controller) -> dict[str, float] | None:
    return None if controller.weights is None else dict(zip(("Q1", "Q2", "R"), controller.weights))


# ----------------------------------------------------------------------------- reproduce


def _cmd_reproduce(args: argparse.Namespace) -> int:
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
    from pendulum.distributed import run_task, scheduler_client

    with scheduler_client(args.scheduler) as client:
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


def _add_scheduler(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """--scheduler ADDRESS of a command that can run on a Dask cluster (pendulum.distributed)."""
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster of this scheduler (tcp://host:8786; needs the [dask] extra)",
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


def _assignments(option: str, items: Sequence[str] | None, names: Sequence[str]) -> dict[str, float]:
    """``--param m1=0.2`` items as {name: value}; the name must be one of the model's."""
    values: dict[str, float] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or name not in names:
            raise ValueError(f"{option} takes NAME=VALUE with NAME one of {', '.join(names)}, got {item!r}")
        try:
            values[name] = float(text)
        except ValueError:
            raise ValueError(f"{option} {name}: {text!r} is not a number") from None
    return values


def _refuse_generic_params(args: argparse.Namespace) -> None:
    if args.param or args.ctrl_param:
        raise ValueError(
            "--param and --ctrl-param are for --model other than pendulum; use --m, --L, --g, --b"
        )


def _refuse_pendulum_options(args: argparse.Namespace, model: Mechanism) -> None:
    """The pendulum's own flags mean nothing for another model: say what to use instead."""
    for prefix in ("", "ctrl_"):
        for name, (_, default, _) in _PARAM_HELP.items():
            if getattr(args, f"{prefix}{name}", default) != default:
                flag = f"--{prefix.replace('_', '-')}{name}"
                generic = "--ctrl-param" if prefix else "--param"
                raise ValueError(
                    f"{flag} is the pendulum's; {model.name} has {', '.join(model.parameter_names)}: "
                    f"use {generic} NAME=VALUE"
                )


def _mechanism_gains(args: argparse.Namespace, model: Mechanism) -> Any:
    """K (n, 2): --K K1 K2 on every joint, or eq. (16) of --Q1/--Q2/--R on every joint."""
    weights = (args.Q1, args.Q2, args.R)
    if args.K is not None:
        if any(w is not None for w in weights):
            args.parser.error("argument --K: not allowed with --Q1/--Q2/--R")
        return np.array([list(args.K)] * model.dof)
    q1, q2, r = (default if w is None else w for w, default in zip(weights, DEFAULT_WEIGHTS))
    return model.lq_gains(q1, q2, r)


def _simulate_mechanism(args: argparse.Namespace) -> int:
    model = mechanism(args.model)
    _refuse_pendulum_options(args, model)
    if args.plot is not None:
        figures.figure_format(args.plot)
    plant = _assignments("--param", args.param, model.parameter_names)
    ctrl = _assignments("--ctrl-param", args.ctrl_param, model.parameter_names)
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
    params = _assignments("--param", args.param, model.parameter_names)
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
    if any(v is not None for v in (args.K, args.Q1, args.Q2, args.R)):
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


def _cmd_tune(args: argparse.Namespace) -> int:
    from pendulum.tuning import torque_weight_value, tune_weights

    w = torque_weight_value(args.torque_weight)
    result = tune_weights(w, model=args.model, t_final=args.t_final, dt=args.dt)
    s = result.scenario
    lines = [
        f"scenario: {s.model}, x0 = 0, T = {s.t_final:g} s, dt = {s.dt:g} s, the paper's reference, "
        f"nominal model; J = (1/T) int e^2 dt + w (1/T) int tau^2 dt, w = {w:g}",
        f"optimum: {_weights_text(result)}",
        f"  {_cost_text(result, w)}",
        f"  IPOPT {result.status}, {result.iterations} iterations, {result.seconds:.2f} s"
        + (" (K2 dt bound active)" if result.step_bound_active else ""),
    ]
    for i, (cost, gain_set) in enumerate(zip(result.paper, paper.GAIN_SETS), start=1):
        lines.append(f"paper set {i} ({gain_set.weights_label()}): {_weights_text(cost)}")
        lines.append(f"  {_cost_text(cost, w)}")
    if args.json:
        _write_text(args.json, json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n")
    if args.json != "-":  # stdout holds the JSON alone, as for simulate and analyze
        print("\n".join(lines))
    return 0


# ----------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The ``pendulum`` argument parser with its five subcommands."""
    parser = _Parser(
        prog=PROG,
        description="LQ computed-torque control of an actuated pendulum with friction: reproduce the "
        "paper's section IV, simulate the closed loop, analyse equilibria, draw the phase portrait.",
    )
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
    timing = sim.add_argument_group("run")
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
    ref = sim.add_argument_group(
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
        "gain sets on the same scenario.",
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
    tune.add_argument("--json", metavar="FILE", help="write the result as JSON ('-': stdout)")
    tune.set_defaults(run=_cmd_tune, parser=tune)  # parser: usage errors name the subcommand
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``pendulum`` command; returns the exit code (0 ok, 2 bad input, 130 interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        command: Command = args.run
        return command(args)
    except SystemExit as exit_:  # argparse: --help
        return _exit_code(exit_.code)
    except (UsageError, ValueError, SimulationDiverged, OSError) as error:
        print(f"{PROG}: error: {_message(error)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
