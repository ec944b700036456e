"""``pendulum simulate``: one closed loop of --model, its summary, and --csv/--json/--plot."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from pendulum.cli._shared import (
    PAPER,
    add_effects,
    add_gains,
    add_model,
    add_params,
    add_run,
    effects_options,
    figures,
    gains_json,
    mechanism_run,
    paper_controller,
    pendulum_params,
    refuse_generic_params,
    refuse_pendulum_options,
    run_simulation,
    scenario_from_args,
    weights_json,
    write_output,
)
from pendulum.core._engine import METRIC_AFTER
from pendulum.core.mechanism import Mechanism, mechanism
from pendulum.paper.analysis import (
    eigen_class,
    eigenvalues_text,
    mismatched_loop,
)
from pendulum.paper.control import DEFAULT_WEIGHTS, Controller  # section IV's first gain set
from pendulum.paper.params import PendulumParams
from pendulum.paper.simulate import SimulationResult, simulate

#: The usual 5 % settling band: an overshoot is quoted only for a run whose |e| stayed within
#: this fraction of |e(0)| after --metric-after; otherwise the run did not track.
SETTLED_FRACTION = 0.05


def trajectory_names(model: Mechanism) -> list[str]:
    """The columns of a run of ``model`` in --csv and in --json's "trajectory": t, the state, the
    inputs, the reference and its acceleration (the pendulum's: t, theta, dtheta, tau, theta_d,
    dtheta_d, ddtheta_d)."""
    return [
        "t",
        *model.state_names,
        *model.input_names,
        *(f"{x}_d" for x in model.state_names),
        *(f"dd{q}_d" for q in model.state_names[: model.dof]),
    ]


def run_json(
    model: Mechanism,
    columns: Sequence[Any],
    K: Any,
    plant: dict[str, float],
    ctrl: dict[str, float],
    metrics: tuple[float, float, float, float],
    args: argparse.Namespace,
) -> dict[str, Any]:
    """The keys of ``simulate --json`` every model writes alike: "model", "plant", "controller_model",
    "gains" (K and the closed-loop error eigenvalues of each joint), "metrics", "settings" and
    "trajectory" ({name: column} with the model's names, see trajectory_names).

    ``columns`` are t, q, dq, tau, q_d, dq_d, ddq_d, each (S,) or (S, k); ``metrics`` the rms error,
    max |e| after metric_after, max |tau| and metric_after.
    """
    rows = len(columns[0])
    t, q, qd, tau, q_d, qd_d, qdd_d = (np.asarray(c, dtype=float).reshape(rows, -1) for c in columns)
    table = np.hstack((t, q, qd, tau, q_d, qd_d, qdd_d))
    rms, after, torque, metric_after = metrics
    return {
        "model": model.name,
        "plant": {**model.defaults, **plant},
        "controller_model": {**model.defaults, **ctrl},
        "gains": gains_json(model, K),
        "metrics": {
            "rms_error": rms,
            "max_abs_error_after": after,
            "max_abs_torque": torque,
            "metric_after": metric_after,
            "final_state": [*q[-1].tolist(), *qd[-1].tolist()],
            "final_error": (q_d[-1] - q[-1]).tolist(),
        },
        "settings": {
            "x0": [*q[0].tolist(), *qd[0].tolist()],
            "t_final": args.t_final,
            "dt": args.dt,
            "control_period": args.control_period,
            "record_every": args.record_every,
            "reference": {
                "amplitude": args.ref_amplitude,
                "angular_frequency": args.ref_frequency,
                "phase": args.ref_phase,
                "offset": args.ref_offset,
            },
            **effects_options(args),
        },
        "trajectory": dict(zip(trajectory_names(model), table.T.tolist())),
    }


def _settled(result: SimulationResult) -> bool:
    """|e| stayed within the settling band of |e(0)| from --metric-after on: the run tracked."""
    return result.max_abs_error_after <= SETTLED_FRACTION * abs(float(result.error[0]))


def _simulation_json(
    result: SimulationResult, controller: Controller, plant: PendulumParams, args: argparse.Namespace
) -> dict[str, Any]:
    """The pendulum's --json: its own keys (theta names, the eq. (19) loop, the overshoot) and those
    of every model (run_json)."""
    eigenvalues = controller.error_eigenvalues()
    data: dict[str, Any] = {
        "K": list(controller.K),
        "weights": weights_json(controller),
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
    # the top-level keys every model writes (see _simulate_mechanism), the pendulum's scalar
    # final_error kept as the paper's JSON had it
    data["final_state"] = [float(result.theta[-1]), float(result.dtheta[-1])]
    data.update(effects_options(args))
    data["final_error"] = float(result.error[-1])
    data["settled"] = settled
    data["overshoot"] = result.overshoot() if settled else None  # not a figure of a run that did not track
    pendulum = mechanism(PAPER)
    columns = (
        result.t,
        result.theta,
        result.dtheta,
        result.tau,
        result.theta_d,
        result.dtheta_d,
        result.ddtheta_d,
    )
    metrics = (result.rms_error, result.max_abs_error_after, result.max_abs_torque, result.metric_after)
    common = run_json(
        pendulum, columns, controller.K, plant.as_dict(), controller.params.as_dict(), metrics, args
    )
    return {**data, **result.to_dict(), **common}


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


def run(args: argparse.Namespace) -> int:
    if args.csv == "-" and args.json == "-":
        args.parser.error("argument --json: only one of --csv and --json can be '-' (stdout)")
    if args.model != PAPER:
        return _simulate_mechanism(args)
    refuse_generic_params(args)
    plant = pendulum_params(args, "", "plant")
    model = pendulum_params(args, "ctrl_", "controller model")
    controller = paper_controller(args, model) or Controller.lq(*DEFAULT_WEIGHTS, model)
    if args.plot is not None:
        figures.figure_format(args.plot)  # before the run, not after it
    result = run_simulation(args, simulate, controller, plant=plant, scenario=scenario_from_args(args))
    written = []
    if args.csv is not None:
        if args.csv == "-":
            result.to_csv(sys.stdout)
        else:
            result.to_csv(args.csv)
            written.append(args.csv)
    if args.json is not None:
        write_output(
            args.json, json.dumps(_simulation_json(result, controller, plant, args), allow_nan=False) + "\n"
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


def _plot_title(controller: Controller, plant: PendulumParams) -> str:
    title = controller.describe()
    if controller.params != plant:

        def show(p: PendulumParams) -> str:
            return ", ".join(f"{k}={v:g}" for k, v in p.as_dict().items())

        title += f"\nplant: {show(plant)}\ncontroller model: {show(controller.params)}"
    return title


def _simulate_mechanism(args: argparse.Namespace) -> int:
    model = mechanism(args.model)
    refuse_pendulum_options(args, model)
    if args.plot is not None:
        figures.figure_format(args.plot)
    result, K, plant, ctrl = mechanism_run(args, model)
    columns = (result.t, result.q, result.qd, result.tau, result.q_d, result.qd_d, result.qdd_d)
    if args.csv is not None:
        header = trajectory_names(model)
        rows = [
            [t, *q, *qd, *tau, *q_d, *qd_d, *qdd_d]
            for t, q, qd, tau, q_d, qd_d, qdd_d in zip(
                result.t.tolist(),
                result.q.tolist(),
                result.qd.tolist(),
                result.tau.tolist(),
                result.q_d.tolist(),
                result.qd_d.tolist(),
                result.qdd_d.tolist(),
            )
        ]
        text = ",".join(header) + "\n" + "".join(",".join(repr(v) for v in row) + "\n" for row in rows)
        write_output(args.csv, text)
    summary = {
        "model": model.name,
        "K": K.tolist(),
        "plant": {**model.defaults, **plant},
        "controller_model": {**model.defaults, **ctrl},
        "closed_loop_eigenvalues": [
            [[float(e.real), float(e.imag)] for e in row] for row in model.error_eigenvalues(K)
        ],
        "rms_error": result.rms_error,
        "max_abs_error_after": result.max_abs_error_after,
        "max_abs_torque": result.max_abs_torque,
        "final_state": [*result.q[-1].tolist(), *result.qd[-1].tolist()],
        "final_error": result.error[-1].tolist(),
        **effects_options(args),
    }
    metric_after = args.metric_after if args.metric_after is not None else min(METRIC_AFTER, args.t_final)
    metrics = (result.rms_error, result.max_abs_error_after, result.max_abs_torque, metric_after)
    if args.json is not None:
        summary.update(run_json(model, columns, K, plant, ctrl, metrics, args))
        write_output(args.json, json.dumps(summary, allow_nan=False) + "\n")
    if args.plot is not None:
        title = f"{model.title}: K = {K.round(4).tolist()}"
        figures.save(figures.joint_tracking_figure(result, title, list(model.state_names)), args.plot)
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
            f"Over t = 0 .. {result.t[-1]:g} s: rms error {result.rms_error:.4g} rad, max |e| after "
            f"{metric_after:g} s "
            f"{result.max_abs_error_after:.4g} rad, max |tau| {result.max_abs_torque:.4g} N*m, final error "
            f"{', '.join(f'{e:.3g}' for e in result.error[-1])} rad."
        )
        written = [f for f in (args.csv, args.json, args.plot) if f is not None]
        if written:
            print(f"wrote {', '.join(written)}")
    return 0


def add_parser(subparsers: Any) -> None:
    """``simulate`` on the ``pendulum`` subparsers."""
    sim = subparsers.add_parser(
        "simulate",
        help="simulate one closed loop",
        description="Simulate the LQ computed-torque loop (eq. (12), (17)) with fixed-step RK4 and print a "
        "summary. The plant and the controller's model have separate parameters (mismatch studies); both "
        "default to the paper's values.",
    )
    add_model(sim)
    add_params(sim, "", "plant")
    add_params(sim, "ctrl-", "controller model")
    add_gains(sim, optional=False)
    add_run(sim)
    out = sim.add_argument_group("output")
    out.add_argument("--csv", metavar="FILE", help="write the trajectory as CSV ('-': stdout)")
    out.add_argument("--json", metavar="FILE", help="write the trajectory and metrics as JSON ('-': stdout)")
    out.add_argument("--plot", metavar="FILE", help="plot the run (.png or .svg)")
    add_effects(sim)
    sim.set_defaults(run=run, parser=sim)  # parser: usage errors name the subcommand
