"""The paper's reproduction: section IV simulated, its figures drawn, ``report.md`` and ``report.json``.

``report.json`` has this schema (extra keys allowed)::

    {"params": {"m", "L", "g", "b"}, "x0": [theta, dtheta], "t_final", "dt",
     "equilibria": [{"theta", "omega", "eigenvalues": [[re, im], ..], "class"}, ..],
     "gain_sets": [{"Q1", "Q2", "R", "K", "paper_K", "closed_loop_eigenvalues", "eigen_class",
                    "rms_error", "max_abs_error_after_5s", "overshoot", "max_abs_torque",
                    "theta_final"}, ..],
     "discrepancies": [str, ..],
     "robustness": [{"Q1", "Q2", "R", "K", "m": [lo, hi], "L": [[lo, hi], ..], "b": [lo, hi],
                     "g": [lo, hi], "open": {name: [lower open, upper open] (the same shape)}}, ..],
     "tuning": {"front": [{"w", "Q1/R", "Q2/R", "K", "J", "tracking_cost", "torque_cost", ..}, ..],
                "paper_sets": [..], ..}}  (see pendulum.paper.tuning_report)

"robustness" has one row per gain set: for each parameter alone, the interval of the ratio p^/p
(controller's over plant's) over which the mismatched loop linearised at rest is asymptotically
stable (pendulum.stability_margins; null for an unbounded end). "L" lists every stable piece of
the ratio, in increasing order (for the paper's sets: the margin around 1 and a second piece far
above it), and so does any other parameter whose stable set has several pieces; "open" has the
shape of the intervals (a pair per piece where there are pieces).

The keys "omega" and "omega_final" are this schema's and stay; each has its model-vocabulary twin
alongside ("dtheta", "dtheta_final": the same number), as the rest of the package names it.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pendulum._generated.metadata import PARAMETERS
from pendulum.core._checks import finite_array, finite_scalar
from pendulum.core._engine import METRIC_AFTER, time_grid
from pendulum.core._outputs import replaced_set, write_text
from pendulum.paper import figures, tuning_report
from pendulum.paper import section4 as paper
from pendulum.paper.analysis import Equilibrium, eigen_class, eigenvalues_text, equilibria
from pendulum.paper.simulate import SimulationResult, simulate
from pendulum.studies.margins import RatioInterval, stability_margins

Log = Callable[[str], None]

#: Every file name a report set may hold: what :func:`reproduce` replaces (or removes) in its folder.
REPORT_FILES = frozenset(
    {f"{name}{suffix}" for name in (*figures.PAPER_FIGURES, "pareto_front") for suffix in figures.FORMATS}
    | {"report.md", "report.json"}
)


def _stderr(line: str) -> None:
    # sys.stderr is looked up per call so that a redirected or captured stream is honoured
    print(line, file=sys.stderr, flush=True)


def _pairs(values: Sequence[complex] | np.ndarray) -> list[list[float]]:
    return [[float(complex(v).real), float(complex(v).imag)] for v in values]


def gain_set_entry(
    gain_set: paper.GainSet, result: SimulationResult, x0: ArrayLike
) -> tuple[dict[str, Any], list[paper.Check]]:
    """One ``gain_sets`` row of report.json and the paper's claims checked for it."""
    K = gain_set.gains()
    eigenvalues = gain_set.controller().error_eigenvalues()
    overshoot = result.overshoot()
    checks = paper.claim_checks(gain_set, eigenvalues, overshoot, x0)
    entry = {
        "Q1": gain_set.Q1,
        "Q2": gain_set.Q2,
        "R": gain_set.R,
        "K": [float(k) for k in K],
        "paper_K": list(gain_set.printed_K),
        "K_agrees_with_paper": [c.agrees for c in paper.gain_checks(gain_set)],
        "closed_loop_eigenvalues": _pairs(eigenvalues),
        "eigen_class": eigen_class(eigenvalues),
        "paper_eigen_class": gain_set.printed_eigen_class,
        "paper_overshoot": gain_set.printed_overshoot,
        "rms_error": result.rms_error,
        "max_abs_error_after_5s": result.max_abs_error_after,
        "metric_after": result.metric_after,
        "overshoot": overshoot,
        "max_abs_torque": result.max_abs_torque,
        "theta_final": float(result.theta[-1]),
        "omega_final": float(result.dtheta[-1]),  # the schema's key; "dtheta_final" is the same
        "dtheta_final": float(result.dtheta[-1]),
        "error_final": float(result.error[-1]),
        "label": gain_set.label(),
    }
    return entry, checks


def _equilibrium_entry(eq: Equilibrium) -> dict[str, Any]:
    entry: dict[str, Any] = {}
    for key, value in eq.to_dict().items():
        entry[key] = value
        if key == "dtheta":
            # "omega" is the schema's key, next to the model's "dtheta"; -0.0 would print as "-0"
            entry["dtheta"] = entry["omega"] = eq.dtheta + 0.0
    return entry


def build_report(
    runs: Sequence[tuple[paper.GainSet, SimulationResult]],
    x0: ArrayLike,
    t_final: float,
    dt: float,
) -> tuple[dict[str, Any], list[paper.Check]]:
    """The report.json content for simulated gain sets, and every check of the paper made."""
    checks = paper.equation_checks(paper.PARAMS)
    rows = []
    for gain_set, result in runs:
        entry, claim_checks = gain_set_entry(gain_set, result, x0)
        rows.append(entry)
        checks.extend(claim_checks)
    start = np.asarray(x0, dtype=np.float64)
    report: dict[str, Any] = {
        "params": paper.PARAMS.as_dict(),
        "x0": [float(start[0]), float(start[1])],
        "t_final": t_final,
        "dt": dt,
        "reference": {
            "theta_d": "offset + amplitude cos(angular_frequency t + phase) [rad]",
            **dict(
                zip(
                    ("amplitude", "angular_frequency", "phase", "offset"), paper.REFERENCE.as_array().tolist()
                )
            ),
        },
        "equilibria": [_equilibrium_entry(eq) for eq in equilibria(paper.PARAMS, paper.EQUILIBRIUM_KS)],
        "gain_sets": rows,
        "robustness": [robustness_entry(gain_set) for gain_set, _ in runs],
        "discrepancies": [c.discrepancy for c in checks if not c.agrees],
        "checks": [
            {"subject": c.subject, "paper": c.printed, "computed": c.computed, "agrees": c.agrees}
            for c in checks
        ],
        "notes": [paper.x0_note(start), _duration_note(t_final, dt)],
    }
    return report, checks


def robustness_entry(gain_set: paper.GainSet) -> dict[str, Any]:
    """One ``robustness`` row: the stable ratio interval of each parameter alone (derived)."""
    margins = stability_margins(gain_set.gains(), paper.PARAMS)
    pieces = {name: parts for name, parts in margins.pieces.items() if parts is not None}
    listed = {name for name, parts in pieces.items() if name == "L" or len(parts) > 1}
    entry: dict[str, Any] = {
        "Q1": gain_set.Q1,
        "Q2": gain_set.Q2,
        "R": gain_set.R,
        "K": margins.K.tolist(),
        "label": gain_set.label(),
        "method": margins.method,
        **{
            name: [iv.as_list() for iv in parts] if name in listed else parts[0].as_list()
            for name, parts in pieces.items()
        },
        "open": {
            name: [[iv.lower_open, iv.upper_open] for iv in parts]
            if name in listed
            else [parts[0].lower_open, parts[0].upper_open]
            for name, parts in pieces.items()
        },
    }
    return entry


#: ``pendulum simulate --K 4.47 5.38 --ctrl-m 0.12``: the controller believes the mass 20 % larger.
ISSUE_EXAMPLE_MASS_RATIO = 1.2


def _pieces(row: dict[str, Any], name: str) -> list[RatioInterval]:
    """A row's stable pieces of ``name``, one or several (see the schema)."""
    value, opens = row[name], row["open"][name]
    if not isinstance(value[0], list):
        value, opens = [value], [opens]
    return [RatioInterval(name, lower, upper, *o) for (lower, upper), o in zip(value, opens)]


def _margin(row: dict[str, Any], name: str) -> RatioInterval:
    """The piece containing 1 (the exact model)."""
    return next(iv for iv in _pieces(row, name) if 1.0 in iv)


def _bounds(row: dict[str, Any], name: str) -> tuple[float, float | None]:
    margin = _margin(row, name)
    return margin.lower, margin.upper


def _percent_words(row: dict[str, Any], name: str) -> str:
    """ "m^ any amount too small and less than 7.34 % too large", from a row's ratio interval."""
    lower, upper = _bounds(row, name)
    if lower == 0:
        below = "anything from 0 (ignored)" if not row["open"][name][0] else "any amount too small"
    else:
        below = f"at most {100 * (1 - lower):.3g} % too small"
    above = "any amount too large" if upper is None else f"less than {100 * (upper - 1):.3g} % too large"
    return f"{name}^ {below} and {above}"


def _robustness_lines(report: dict[str, Any]) -> list[str]:
    """report.md's robustness section: the margins in a table and in words."""
    rows = report.get("robustness", [])
    if not rows:
        return []
    names = [name for name in ("m", "L", "b", "g") if name in rows[0]]

    def shown(row: dict[str, Any], name: str) -> str:
        return " ∪ ".join(iv.text() for iv in _pieces(row, name))

    lines = [
        "## Robustness to model error (linearised at rest)",
        "",
        "Each parameter of the controller's model alone wrong, p^ = r p, every other exact: the ratios "
        "r over which the loop of eq. (12), (17) linearised at rest with zero reference is "
        "asymptotically stable, from the derived conditions a1(r) > 0 and a0(r) > 0 of its "
        "characteristic polynomial s² + a1 s + a0 (equations.md, M.a1, M.a0; Routh–Hurwitz). "
        "( ) excludes an end, [ ] includes it.",
        "",
    ]
    lines += _table(
        ("gain set", *(f"{n}^/{n}" for n in names)),
        [(r["label"], *(shown(r, n) for n in names)) for r in rows],
    )
    for number, row in enumerate(rows, 1):
        words = "; ".join(_percent_words(row, n) for n in names)
        lines.append(f"- Set {number} ({row['label']}) stays stable with {words}.")
        for name in names:
            far = [iv for iv in _pieces(row, name) if 1.0 not in iv]
            if far:
                where = " and ".join(
                    f"{name}^/{name} > {iv.lower:.4g}"
                    if iv.upper is None
                    else f"{name}^/{name} in {iv.text()}"
                    for iv in far
                )
                lines.append(
                    f"  It is stable again, at rest, for {where}: a piece cut off from the exact model by "
                    "unstable ratios, so not a margin."
                )
    mass = ", ".join(
        f"by {100 * (upper - 1):.3g} % or more with set {i}"
        for i, row in enumerate(rows, 1)
        if (upper := _bounds(row, "m")[1]) is not None
    )
    example = _bounds(rows[0], "m")[1]
    verdict = "outside" if example is not None and example <= ISSUE_EXAMPLE_MASS_RATIO else "inside"
    lines += [
        "",
        "For the paper's claim that the controller is efficient 'with considerations of different "
        "parameters': section IV tests only the exact model, and the margins are narrow where it "
        f"matters. Overestimating the mass destabilises the loop at rest ({mass}): computed torque "
        "then over-compensates gravity, a0 = (m^ L^² K1 + m g L − m^ g^ L^)/(m L²) turns negative, "
        f"and only the position gain K1 carries the difference against g/L = "
        f"{paper.PARAMS.g / paper.PARAMS.L:.4g} s⁻²; L and g behave alike, friction (only in a1) "
        f"much less. The issue's example, m^ = {ISSUE_EXAMPLE_MASS_RATIO:g} m with set 1, lies {verdict}. "
        "These are local margins of the linearisation at rest; `pendulum robustness` simulates "
        "the tracking over a map of two ratios.",
        "",
    ]
    return lines


def _duration_note(t_final: float, dt: float) -> str:
    return (
        "The paper's text states neither the duration nor the solver of its simulations ('dedicated "
        f"simulation software'); this reproduction runs t_final = {t_final:g} s with fixed-step RK4, "
        f"dt = {dt:g} s, the controller evaluated at every stage (continuous control)."
    )


def reproduce(
    out_dir: str | Path,
    *,
    x0: ArrayLike = paper.X0,
    t_final: float = paper.T_FINAL,
    dt: float = 1e-3,
    formats: Sequence[str] = ("png", "svg"),
    log: Log | None = _stderr,
) -> dict[str, Any]:
    """Simulate section IV's two gain sets, write the figures, ``report.md`` and ``report.json``.

    The set is written into a hidden staging folder inside ``out_dir`` and swapped in only when
    complete (:func:`pendulum.core._outputs.replaced_set`): an error, a full disk or an interrupt leaves
    ``out_dir`` with its old set, and two runs into the same folder never mix. Only the report's
    own files (:data:`REPORT_FILES`) are replaced or, when the new set lacks them (another
    ``formats``), removed; other files in ``out_dir`` are left alone.

    Parameters
    ----------
    out_dir : str or Path
        The folder to write into (created if missing).
    x0 : array_like (2,), optional
        Initial state [theta, dtheta] (the paper states none; rest by default).
    t_final, dt : float, optional
        Duration and RK4 step [s].
    formats : sequence of str, optional
        The figure formats, "png" and/or "svg".
    log : callable, optional
        Called with each progress line; default prints to stderr; None is silent.

    Returns
    -------
    dict
        The report.json content, with ``files``: the written paths relative to ``out_dir``.

    Raises
    ------
    ValueError
        Bad x0, t_final, dt or formats.
    SimulationDiverged
        A run diverged.
    OSError
        ``out_dir`` cannot be created or written.
    """
    say = log or (lambda _line: None)
    start = finite_array("x0", x0)
    if start.shape != (2,):
        raise ValueError(f"x0 must be [theta, dtheta], got shape {start.shape}")
    # every argument is checked before the first progress line or file
    t_final, dt = finite_scalar("t_final", t_final), finite_scalar("dt", dt)
    time_grid(t_final, dt, None, 1, None)
    if not formats:
        raise ValueError("formats must name at least one of png, svg")
    for fmt in formats:
        figures.figure_format(f"figure.{fmt}")
    directory = Path(out_dir)

    runs = []
    for number, gain_set in enumerate(paper.GAIN_SETS, 1):
        say(f"simulating set {number}: {gain_set.weights_label()} ...")
        result = simulate(
            gain_set.controller(paper.PARAMS),
            paper.REFERENCE,
            plant=paper.PARAMS,
            x0=start,
            t_final=t_final,
            dt=dt,
        )
        runs.append((gain_set, result))
    report, checks = build_report(runs, start, t_final, dt)
    report["tuning"] = tuning_report.tuning_section(tuple(start), t_final, dt, say)

    # the whole set is staged, then swapped in: out_dir holds the old complete set or the new one
    with replaced_set(directory, REPORT_FILES) as staging:
        say(f"writing figures ({', '.join(formats)}) ...")
        written = figures.write_figures([(g.label(), r) for g, r in runs], staging, paper.PARAMS, formats)
        front = tuning_report.pareto_figure(report["tuning"])
        written["pareto_front"] = [
            figures.save(front, staging / f"pareto_front.{fmt.lower().lstrip('.')}") for fmt in formats
        ]
        report["files"] = {
            "figures": {name: [p.name for p in paths] for name, paths in written.items()},
            "report_md": "report.md",
            "report_json": "report.json",
        }
        say("writing report.md and report.json ...")
        write_text(staging / "report.md", render_markdown(report, checks))
        write_text(staging / "report.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    say(f"figures: {', '.join(str(directory / p.name) for paths in written.values() for p in paths)}")
    say(f"report: {directory / 'report.md'} and {directory / 'report.json'}")
    return report


# ----------------------------------------------------------------------------- report.md


def _fmt(value: float, digits: int = 4) -> str:
    """Fixed decimals for values of order one (eigenvalues, T, D), else significant digits."""
    if value == 0:
        return "0"
    if 1e-2 <= abs(value) < 1e5:
        return f"{value:.{digits}f}"
    return f"{value:.{digits}g}"


def _sig(value: float) -> str:
    return "0" if value == 0 else f"{value:.4g}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    def line(cells: Sequence[str]) -> str:
        # a bare "|" inside a cell (|e|, |tau|) would end the cell
        return "| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |"

    lines = [line(header), "|" + "|".join("---" for _ in header) + "|", *(line(row) for row in rows)]
    return lines + [""]


def _pi_multiple(theta: float) -> str:
    k = theta / math.pi
    if abs(k - round(k)) < 1e-12:
        k_int = round(k)
        return "0" if k_int == 0 else f"{'-' if k_int < 0 else ''}{'' if abs(k_int) == 1 else abs(k_int)}π"
    return _fmt(theta)


def render_markdown(report: dict[str, Any], checks: Sequence[paper.Check]) -> str:
    """report.md: the tables a person reads, from the report.json content and the checks."""
    lines = [
        "# Reproduction of section IV: LQ computed-torque control of an actuated pendulum with friction",
        "",
        "Generated by `pendulum reproduce`. Equation numbers are the paper's.",
        "",
        "## Parameters (section II.B and IV)",
        "",
    ]
    params = report["params"]
    lines += _table(
        ("name", "value", "unit", "meaning"),
        [(name, f"{params[name]:g}", unit, meaning) for name, unit, _, _, meaning in PARAMETERS],
    )
    ref = report["reference"]
    lines += [
        f"Reference (section IV): θd(t) = {ref['amplitude']:g} cos({ref['angular_frequency']:.6g} t) rad "
        "(= cos(πt/2)/10).",
        f"Simulation: x0 = ({report['x0'][0]:g} rad, {report['x0'][1]:g} rad/s), t_final = "
        f"{report['t_final']:g} s, fixed-step RK4 with dt = {report['dt']:g} s.",
        "",
        "## Open-loop equilibria (eq. (8)-(11))",
        "",
    ]
    lines += _table(
        ("k", "θ [rad]", "dθ/dt [rad/s]", "trace T", "determinant D", "eigenvalues", "class"),
        [
            (
                str(e["k"]),
                _pi_multiple(e["theta"]),
                f"{e['omega']:g}",  # the schema's key: a report.json of any version has it
                _fmt(e["trace"]),
                _fmt(e["determinant"]),
                eigenvalues_text(e["eigenvalues"]),
                e["class"],
            )
            for e in report["equilibria"]
        ],
    )
    sets = report["gain_sets"]
    lines += ["## Gain sets (eq. (16)) and closed-loop error dynamics (eq. (19))", ""]
    lines += _table(
        (
            "Q1",
            "Q2",
            "R",
            "K (eq. (16))",
            "K printed",
            "printed K agrees",
            "eigenvalues (eq. (19))",
            "class",
            "paper's class",
        ),
        [
            (
                f"{s['Q1']:g}",
                f"{s['Q2']:g}",
                f"{s['R']:g}",
                f"[{s['K'][0]:.4f}, {s['K'][1]:.4f}]",
                f"[{s['paper_K'][0]:g}, {s['paper_K'][1]:g}]",
                ", ".join("yes" if a else "**no**" for a in s["K_agrees_with_paper"]),
                eigenvalues_text(s["closed_loop_eigenvalues"]),
                s["eigen_class"],
                s["paper_eigen_class"],
            )
            for s in sets
        ],
    )
    lines += ["## Tracking metrics (simulated)", ""]
    after = sets[0]["metric_after"] if sets else METRIC_AFTER
    lines += _table(
        (
            "gain set",
            "rms e [rad]",
            f"max |e|, t ≥ {after:g} s [rad]",
            "overshoot [% of |e(0)|]",
            "max |τ| [N·m]",
            "θ(t_final) [rad]",
            "e(t_final) [rad]",
        ),
        [
            (
                s["label"],
                _sig(s["rms_error"]),
                _sig(s["max_abs_error_after_5s"]),
                _sig(s["overshoot"]),
                _sig(s["max_abs_torque"]),
                _sig(s["theta_final"]),
                _sig(s["error_final"]),
            )
            for s in sets
        ],
    )
    lines += [
        "Overshoot: the largest excursion of e = θd − θ past zero, opposite in sign to e(0), in percent "
        "of |e(0)|; 0 when e never crosses zero. rms e is the time-integral RMS, √((1/T) ∫ e² dt), "
        "by the trapezoid rule on the step grid.",
        "",
        "## The paper's printed values against its equations",
        "",
    ]
    lines += _table(
        ("statement", "paper", "computed", "agrees"),
        [(c.subject, c.printed, c.computed, "yes" if c.agrees else "**no**") for c in checks],
    )
    lines += _robustness_lines(report)
    lines += ["## Discrepancies", ""]
    lines += [f"- {d}" for d in report["discrepancies"]] or ["- none"]
    lines += ["", "## Notes", ""]
    lines += [f"- {n}" for n in report["notes"]]
    if "tuning" in report:
        lines += ["", *tuning_report.markdown(report["tuning"])]
    lines += ["", "## Figures", ""]
    titles = {
        "fig2_phase_portrait": "Fig. 2: phase portrait of the open loop",
        "fig4_position_tracking": "Fig. 4: position tracking",
        "fig5_velocity_tracking": "Fig. 5: velocity tracking",
        "torque": "Applied torque (not in the paper)",
        "tracking_error": "Tracking error (not in the paper)",
        "pareto_front": "Pareto front: tracking against torque over the torque weight w (not in the paper)",
    }
    for name, files in report.get("files", {}).get("figures", {}).items():
        png = next((f for f in files if f.endswith(".png")), files[0])
        lines += [f"### {titles.get(name, name)}", "", f"![{titles.get(name, name)}]({png})", ""]
    return "\n".join(lines).rstrip() + "\n"
