"""The ``tuning`` section of ``pendulum reproduce``: the Pareto front of tracking against torque.

For each w of :data:`pendulum.studies.tuning.FRONT_WEIGHTS` the weights minimising
J(w) = (1/T) int e^2 dt + w (1/T) int tau^2 dt on the reproduction's own scenario (its x0, T, dt,
the paper's reference and model), each tuning warm-started from the previous optimum; with the
paper's two gain sets' terms on the same scenario. Its report.json schema::

    "tuning": {"J", "R", "sweep", "scenario", "seconds",
               "front": [{"w", "Q1/R", "Q2/R", "K", "J", "tracking_cost", "torque_cost",
                          "paper_J", "iterations", "seconds", "active_bounds", "status"}, ..],
               "paper_sets": [{"label", "weights": [Q1, Q2, R], "Q1/R", "Q2/R", "K",
                               "tracking_cost", "torque_cost"}, ..]}
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pendulum.paper import figures
from pendulum.paper import section4 as paper
from pendulum.studies.tuning import FRONT_WEIGHTS, TuningResult, pareto_front

Log = Callable[[str], None]


def tuning_section(
    x0: Sequence[float], t_final: float, dt: float, say: Log, weights: Sequence[float] = FRONT_WEIGHTS
) -> dict[str, Any]:
    """Sweep w on the reproduction's scenario, a progress line per tuning; the report section."""
    say(
        f"tuning: Pareto front of tracking against torque, {len(weights)} log-spaced w in "
        f"[{weights[0]:g}, {weights[-1]:g}] ..."
    )

    def progress(done: int, total: int, r: TuningResult) -> None:
        say(
            f"  {done}/{total} w = {r.torque_weight:.4g}: J = {r.J:.6g} (tracking {r.tracking_cost:.4g}, "
            f"torque {r.torque_cost:.4g}), K = [{r.K[0][0]:.4g}, {r.K[0][1]:.4g}], {r.seconds:.2f} s"
        )

    front = pareto_front(weights, x0=x0, t_final=t_final, dt=dt, progress=progress)
    return build_section(front)


def build_section(front: Sequence[TuningResult]) -> dict[str, Any]:
    """The report.json ``tuning`` section of a swept front (one scenario, increasing w)."""
    first = front[0]
    points = [
        {
            "w": r.torque_weight,
            "Q1/R": list(r.Q1),
            "Q2/R": list(r.Q2),
            "K": [list(k) for k in r.K],
            "J": r.J,
            "tracking_cost": r.tracking_cost,
            "torque_cost": r.torque_cost,
            "paper_J": [p.J for p in r.paper],
            "iterations": r.iterations,
            "seconds": r.seconds,
            "active_bounds": list(r.active_bounds),
            "status": r.status,
        }
        for r in front
    ]
    sets = [
        {
            "label": g.label(),
            "weights": list(g.weights),
            "Q1/R": list(cost.Q1),
            "Q2/R": list(cost.Q2),
            "K": [list(k) for k in cost.K],
            "tracking_cost": cost.tracking_cost,
            "torque_cost": cost.torque_cost,
        }
        for g, cost in zip(paper.GAIN_SETS, first.paper)
    ]
    return {
        "J": "(1/T) int e^2 dt + w (1/T) int tau^2 dt, trapezoid rule on the RK4 step grid",
        "R": 1.0,
        "sweep": f"{len(front)} log-spaced w in [{front[0].torque_weight:g}, {front[-1].torque_weight:g}], "
        "each tuning started from the previous optimum",
        "scenario": first.scenario.as_dict(),
        "seconds": sum(r.seconds for r in front),
        "front": points,
        "paper_sets": sets,
    }


def pareto_figure(section: dict[str, Any]) -> Figure:
    """Tracking cost against torque cost over the sweep (log-log), the paper's sets marked."""
    fig, (ax,) = figures._new_figure(7.5, 5.0)
    front = section["front"]
    torque = np.array([p["torque_cost"] for p in front])
    tracking = np.array([p["tracking_cost"] for p in front])
    ax.plot(torque, tracking, "o-", color="tab:blue", markersize=4, linewidth=1.3, label="optimum of J(w)")
    for p in front:
        if abs(np.log10(p["w"]) - round(np.log10(p["w"]))) < 1e-9:  # label the decades
            ax.annotate(
                f"w = {p['w']:g}",
                (p["torque_cost"], p["tracking_cost"]),
                textcoords="offset points",
                xytext=(6, 4),
                fontsize="small",
            )
    for s, (marker, colour) in zip(section["paper_sets"], (("*", "tab:orange"), ("D", "tab:green"))):
        ax.plot(
            s["torque_cost"],
            s["tracking_cost"],
            marker,
            color=colour,
            markersize=11 if marker == "*" else 7,
            linestyle="none",
            label=f"paper: {s['label']}",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"torque cost $(1/T)\int \tau^2\,dt$ [N²·m²]")
    ax.set_ylabel(r"tracking cost $(1/T)\int e^2\,dt$ [rad²]")
    ax.set_title("Pareto front: the LQ weights minimising tracking + w · torque")
    ax.grid(alpha=0.3, which="both")
    figures._legend_below(fig)
    return fig


def markdown(section: dict[str, Any]) -> list[str]:
    """report.md lines: the front as a table, then the paper's sets."""

    def g(value: float) -> str:
        return f"{value:.4g}"

    lines = [
        "## Tuning the weights: the Pareto front (the paper's future work)",
        "",
        f"J(w) = {section['J']}; minimised over Q1/R and Q2/R (R = 1: K depends on the ratios only) by "
        f"IPOPT with exact gradients, {section['sweep']} ({section['seconds']:.1f} s in all). "
        "J of the paper's sets at the same w for comparison.",
        "",
        "| w | Q1/R | Q2/R | K | tracking | torque | J | J, paper set 1 | J, paper set 2 | bound active |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in section["front"]:
        K = ", ".join(f"[{k1:.4g}, {k2:.4g}]" for k1, k2 in p["K"])
        active = "; ".join(p["active_bounds"]) or "none"
        cells = [
            f"{p['w']:g}",
            ", ".join(g(v) for v in p["Q1/R"]),
            ", ".join(g(v) for v in p["Q2/R"]),
            K,
            g(p["tracking_cost"]),
            g(p["torque_cost"]),
            g(p["J"]),
            *(g(v) for v in p["paper_J"]),
            active,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| paper set | K | tracking | torque |", "|---|---|---|---|"]
    for s in section["paper_sets"]:
        K = ", ".join(f"[{k1:.4g}, {k2:.4g}]" for k1, k2 in s["K"])
        lines.append(f"| {s['label']} | {K} | {g(s['tracking_cost'])} | {g(s['torque_cost'])} |")
    return lines + [""]
