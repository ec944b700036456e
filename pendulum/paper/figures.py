"""The paper's figures (Fig. 2, 4, 5) and more (torque, tracking error, a mechanism's joints,
Monte Carlo histograms), and animations of any planar mechanism.

Every figure function draws into the Axes it is given (``ax=``, or ``axes=`` for the figures of
several panels), so that the figures can be placed in a user's own subplots, and returns the
Figure that holds them; without ``ax=`` it makes a Figure of its own. Nothing is written unless
asked: :func:`save` writes a Figure as PNG or SVG, :func:`animate` a GIF.

Built on matplotlib's object-oriented API (``Figure`` + the Agg canvas), never ``pyplot``: no
global figure state, no GUI backend, safe to call from threads and from a headless CLI.
``import pendulum`` does not import this module (matplotlib costs ~0.3 s): ``pendulum.paper.figures``
is imported on its first use.

Examples
--------
>>> import matplotlib.pyplot as plt
>>> import pendulum
>>> from pendulum import figures
>>> run = pendulum.simulate(pendulum.Controller.lq(20, 20, 1))
>>> fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
>>> figures.position_tracking_figure([("set 1", run)], ax=left)  # doctest: +SKIP
>>> figures.phase_portrait_figure(ax=right)  # doctest: +SKIP
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MultipleLocator

from pendulum.core._outputs import atomic_write
from pendulum.paper.analysis import MAX_EQUILIBRIUM_INDEX, equilibria, phase_portrait
from pendulum.paper.animation import animate, animation, joint_positions, link_lengths_of
from pendulum.paper.model import ParamsLike
from pendulum.paper.roa_figures import roa_figure
from pendulum.paper.simulate import SimulationResult
from pendulum.studies.identification import REPLAY_WINDOW
from pendulum.studies.robustness import COLOUR_CAP, boundary_coefficients

if TYPE_CHECKING:
    from pendulum.core.mechanism import Trajectory
    from pendulum.studies.identification import Identification
    from pendulum.studies.montecarlo import MonteCarloResult
    from pendulum.studies.robustness import RobustnessMap

__all__ = [
    "FORMATS",
    "PAPER_FIGURES",
    "animate",
    "animation",
    "error_figure",
    "identification_figures",
    "identification_files",
    "figure_format",
    "joint_positions",
    "joint_tracking_figure",
    "link_lengths_of",
    "montecarlo_figure",
    "phase_portrait_figure",
    "position_tracking_figure",
    "roa_figure",
    "robustness_figure",
    "save",
    "simulation_figure",
    "torque_figure",
    "velocity_tracking_figure",
    "write_figures",
]

#: The extensions :func:`save` writes, mapped to matplotlib's format names.
FORMATS: dict[str, str] = {".png": "png", ".svg": "svg"}
DPI = 150

#: A simulated run with the legend label that names its gains, e.g. "Q1=Q2=20, R=1, K=[4.472, 5.380]".
LabelledRun = tuple[str, SimulationResult]

_RUN_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
# One marker and colour per phase-portrait class; "stable"/"unstable" share the shape of the class.
_CLASS_STYLE: dict[str, tuple[str, str]] = {
    "stable spiral": ("o", "tab:green"),
    "unstable spiral": ("o", "tab:red"),
    "stable node": ("s", "tab:green"),
    "unstable node": ("s", "tab:red"),
    "saddle": ("X", "tab:red"),
    "center": ("D", "tab:blue"),
}


def figure_format(path: str | Path) -> str:
    """The matplotlib format for ``path``, chosen by its extension.

    Parameters
    ----------
    path : str or Path
        A file name ending in ``.png`` or ``.svg``.

    Returns
    -------
    str
        ``"png"`` or ``"svg"``.

    Raises
    ------
    ValueError
        Any other extension.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        shown = suffix or "(none)"
        raise ValueError(f"unknown figure extension {shown!r} in {str(path)!r}: use .png or .svg")
    return FORMATS[suffix]


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` as PNG or SVG, chosen by the extension.

    The files carry no date, tool version or random ids, so the same data gives the same bytes.
    ``path`` is replaced only once the whole file is written: a full disk leaves the old file, or
    none, and an OSError naming the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        ``.png`` or ``.svg``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        Another extension.
    OSError
        The file cannot be written.
    """
    fmt = figure_format(path)
    target = Path(path)
    metadata: dict[str, str | None] = {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}
    # svg.hashsalt replaces the uuid matplotlib otherwise puts in SVG element ids
    with matplotlib.rc_context({"svg.hashsalt": "pendulum"}), atomic_write(target, "wb") as handle:
        fig.savefig(handle, format=fmt, dpi=DPI, metadata=metadata)
    return target


def _new_figure(width: float, height: float, rows: int = 1) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _root_figure(ax: Axes) -> Figure:
    """The top-level Figure that holds ``ax`` (through any SubFigure)."""
    holder: Any = ax.figure
    while not isinstance(holder, Figure):  # a SubFigure: its parent, up to the Figure
        holder = holder._parent
    return holder


def _axes_of(ax: Axes | None, width: float, height: float) -> tuple[Figure, Axes, bool]:
    """``ax`` and its Figure, or a new Figure of ``width`` x ``height`` inches with one Axes; the
    flag says whether the Figure is the function's own (its legend may then go under the axes)."""
    if ax is None:
        fig, (new,) = _new_figure(width, height)
        return fig, new, True
    if not isinstance(ax, Axes):
        raise ValueError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
    return _root_figure(ax), ax, False


def _panels_of(
    axes: Sequence[Axes] | None, rows: int, width: float, height: float, sharex: bool = True
) -> tuple[Figure, list[Axes], bool]:
    """``axes`` (exactly ``rows`` Axes of one Figure) and their Figure, or a new Figure with
    ``rows`` Axes one above the other; the flag as for :func:`_axes_of`."""
    if axes is None:
        if sharex:
            fig, panels = _new_figure(width, height, rows)
        else:
            fig = Figure(figsize=(width, height), layout="constrained")
            FigureCanvasAgg(fig)
            panels = list(fig.subplots(rows, 1, squeeze=False)[:, 0])
        return fig, panels, True
    panels = list(axes)
    if len(panels) != rows or not all(isinstance(a, Axes) for a in panels):
        raise ValueError(f"axes must be a sequence of {rows} matplotlib Axes, got {len(panels)} items")
    fig = _root_figure(panels[0])
    if any(_root_figure(a) is not fig for a in panels):
        raise ValueError("axes must all belong to one Figure")
    return fig, panels, False


def _check_runs(runs: Sequence[LabelledRun]) -> None:
    if not runs:
        raise ValueError("runs must hold at least one (label, SimulationResult)")


def _pi_label(value: float, _position: float) -> str:
    """Tick labels in multiples of pi/2: "−π", "π/2", "2π"."""
    halves = round(value / (math.pi / 2))
    if halves == 0:
        return "0"
    sign = "−" if halves < 0 else ""
    halves = abs(halves)
    if halves % 2:
        return f"{sign}{'' if halves == 1 else halves}π/2"
    whole = halves // 2
    return f"{sign}{'' if whole == 1 else whole}π"


MAX_PORTRAIT_SPAN = 40 * math.pi


def phase_portrait_figure(
    params: ParamsLike = None,
    theta_range: tuple[float, float] = (-2.25 * math.pi, 2.25 * math.pi),
    dtheta_range: tuple[float, float] | None = None,
    n: int = 81,
    *,
    omega_range: tuple[float, float] | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Fig. 2: streamlines of the open-loop drift f(x) (eq. (7), u = 0), equilibria (eq. (8)) by class.

    Every equilibrium (k pi, 0) inside ``theta_range`` is marked with the class of its
    linearisation (eq. (10)-(11)).

    Parameters
    ----------
    params : PendulumParams or mapping, optional
        The pendulum's parameters (default: the paper's).
    theta_range : (float, float)
        The theta axis [rad]; at most 40 pi wide.
    dtheta_range : (float, float), optional
        The dtheta axis [rad/s], default (-20, 20).
    n : int
        Grid points per axis of the vector field.
    omega_range : (float, float), optional
        The old name of ``dtheta_range``, kept for compatibility (giving both is refused).
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    if omega_range is None and dtheta_range is None:
        dtheta_range = (-20.0, 20.0)
    field = phase_portrait(params, theta_range, dtheta_range, n, omega_range=omega_range)
    if theta_range[1] - theta_range[0] > MAX_PORTRAIT_SPAN:
        # one marker per equilibrium and a tick every pi/2: wider is unreadable, and slow
        raise ValueError(f"theta_range may span at most {MAX_PORTRAIT_SPAN / math.pi:g} pi rad")
    if max(abs(field.theta[0, 0]), abs(field.theta[0, -1])) > MAX_EQUILIBRIUM_INDEX * math.pi:
        # the equilibria drawn must be equilibria (see MAX_EQUILIBRIUM_INDEX)
        raise ValueError(f"theta_range must lie within +-{MAX_EQUILIBRIUM_INDEX:g} pi rad")
    fig, ax, own = _axes_of(ax, 7.5, 4.8)
    ax.streamplot(
        field.theta[0],
        field.dtheta[:, 0],
        field.dtheta,
        field.ddtheta,
        density=1.6,
        linewidth=0.7,
        arrowsize=0.8,
        color="tab:blue",
    )
    ks = np.arange(math.ceil(theta_range[0] / math.pi), math.floor(theta_range[1] / math.pi) + 1)
    seen: set[str] = set()
    for eq in equilibria(params, ks):
        marker, colour = _CLASS_STYLE.get(eq.kind, ("P", "black"))
        label = None if eq.kind in seen else eq.kind
        seen.add(eq.kind)
        ax.plot(
            eq.theta,
            eq.dtheta,
            marker,
            color=colour,
            markersize=9,
            markeredgecolor="black",
            label=label,
            zorder=3,
            linestyle="none",
        )
    ax.set_xlim(theta_range)
    ax.set_ylim(field.dtheta[0, 0], field.dtheta[-1, 0])
    ax.xaxis.set_major_locator(MultipleLocator(math.pi / 2))
    ax.xaxis.set_major_formatter(FuncFormatter(_pi_label))
    ax.set_xlabel(r"$\theta$ [rad]")
    ax.set_ylabel(r"$\dot{\theta}$ [rad/s]")
    ax.set_title(r"Fig. 2: phase portrait of the open loop $\dot{x} = f(x)$, $u = 0$")
    title = r"equilibria $(k\pi, 0)$ by class"
    if own:  # outside the axes: inside, any corner hides streamlines
        fig.legend(title=title, loc="outside lower center", ncols=len(seen), frameon=False)
    else:
        ax.legend(title=title, fontsize="small", title_fontsize="small", framealpha=0.9)
    ax.grid(alpha=0.3)
    return fig


def _tracking(
    runs: Sequence[LabelledRun],
    desired: str,
    actual: str,
    symbol: str,
    unit: str,
    title: str,
    ax: Axes | None,
) -> Figure:
    _check_runs(runs)
    fig, ax, own = _axes_of(ax, 7.5, 4.8)
    _, first = runs[0]
    ax.plot(first.t, getattr(first, desired), "k--", linewidth=1.4, label=f"reference ${symbol}_d$")
    for (label, run), colour in zip(runs, _RUN_COLOURS):
        ax.plot(run.t, getattr(run, actual), color=colour, linewidth=1.3, label=f"${symbol}$: {label}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"${symbol}$ [{unit}]")
    ax.set_title(title)
    ax.set_xlim(first.t[0], first.t[-1])
    ax.grid(alpha=0.3)
    _legend(fig, ax, own)
    return fig


def _legend_below(fig: Figure, ncols: int = 1) -> None:
    # every corner of these axes holds a curve at some time: the legend goes under them
    fig.legend(loc="outside lower center", ncols=ncols, fontsize="small", frameon=False)


def _legend(fig: Figure, ax: Axes, own: bool, ncols: int = 1) -> None:
    """Under the axes on a Figure of the function's own; in the axes on a user's (whose Figure
    may hold other axes, which a Figure legend would collect)."""
    if own:
        _legend_below(fig, ncols)
    else:
        ax.legend(ncols=ncols, fontsize="small", framealpha=0.9)


def position_tracking_figure(runs: Sequence[LabelledRun], *, ax: Axes | None = None) -> Figure:
    """Fig. 4: theta_d(t) (section IV) and theta(t) of each run.

    Parameters
    ----------
    runs : sequence of (str, SimulationResult)
        The runs with their legend labels, e.g. ``[("set 1", pendulum.simulate(...))]``.
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    return _tracking(runs, "theta_d", "theta", r"\theta", "rad", "Fig. 4: position tracking", ax)


def velocity_tracking_figure(runs: Sequence[LabelledRun], *, ax: Axes | None = None) -> Figure:
    """Fig. 5: dtheta_d(t) (section IV) and dtheta(t) of each run.

    Parameters
    ----------
    runs : sequence of (str, SimulationResult)
        The runs with their legend labels.
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    return _tracking(runs, "dtheta_d", "dtheta", r"\dot{\theta}", "rad/s", "Fig. 5: velocity tracking", ax)


def torque_figure(runs: Sequence[LabelledRun], *, ax: Axes | None = None) -> Figure:
    """The applied torque tau(t) of eq. (12) with v from eq. (17), for each run.

    Parameters
    ----------
    runs : sequence of (str, SimulationResult)
        The runs with their legend labels.
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    _check_runs(runs)
    fig, ax, own = _axes_of(ax, 7.5, 4.6)
    for (label, run), colour in zip(runs, _RUN_COLOURS):
        ax.plot(
            run.t,
            run.tau,
            color=colour,
            linewidth=1.3,
            label=f"{label}, max $|\\tau|$ = {run.max_abs_torque:.4f} N·m",
        )
    ax.axhline(0.0, color="grey", linewidth=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\tau$ [N·m]")
    ax.set_title(r"Applied torque $\tau(t)$: eq. (12) with $v$ from eq. (17)")
    ax.set_xlim(runs[0][1].t[0], runs[0][1].t[-1])
    ax.grid(alpha=0.3)
    _legend(fig, ax, own)
    return fig


def error_figure(runs: Sequence[LabelledRun], *, axes: Sequence[Axes] | None = None) -> Figure:
    """Position error e = theta_d - theta (section III): linear, and |e| on a log scale.

    Parameters
    ----------
    runs : sequence of (str, SimulationResult)
        The runs with their legend labels.
    axes : sequence of two matplotlib.axes.Axes, optional
        Draw e into the first and |e| into the second (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    _check_runs(runs)
    fig, (top, bottom), _ = _panels_of(axes, 2, 7.5, 5.6)
    for (label, run), colour in zip(runs, _RUN_COLOURS):
        top.plot(
            run.t,
            run.error,
            color=colour,
            linewidth=1.3,
            label=f"{label}, overshoot {run.overshoot():.3g} % of $|e(0)|$",
        )
        magnitude = np.abs(run.error)
        # log axes cannot show 0; an exact zero crossing is left as a gap
        bottom.semilogy(run.t, np.where(magnitude > 0, magnitude, np.nan), color=colour, linewidth=1.3)
    top.axhline(0.0, color="grey", linewidth=0.8)
    top.set_ylabel(r"$e$ [rad]")
    top.set_title(r"Tracking error $e = \theta_d - \theta$ (linear, and $|e|$ on a log scale)")
    top.legend(loc="upper right", fontsize="small", framealpha=0.95)
    bottom.set_ylabel(r"$|e|$ [rad]")
    bottom.set_xlabel("t [s]")
    low, high = bottom.get_ylim()
    # near a zero crossing |e| dips without bound; 1e-8 rad is far below anything that matters
    bottom.set_ylim(max(low, 1e-8), high)
    bottom.set_xlim(runs[0][1].t[0], runs[0][1].t[-1])
    for ax in (top, bottom):
        ax.grid(alpha=0.3, which="both")
    return fig


def simulation_figure(result: SimulationResult, label: str, *, axes: Sequence[Axes] | None = None) -> Figure:
    """One run on four panels: theta and theta_d, dtheta and dtheta_d, tau, e (for ``pendulum simulate``).

    Parameters
    ----------
    result : SimulationResult
        The run.
    label : str
        The title.
    axes : sequence of four matplotlib.axes.Axes, optional
        The panels, top to bottom (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    fig, axes, own = _panels_of(axes, 4, 7.5, 8.0)
    panels = (
        ("theta_d", "theta", r"$\theta$ [rad]"),
        ("dtheta_d", "dtheta", r"$\dot{\theta}$ [rad/s]"),
        (None, "tau", r"$\tau$ [N·m]"),
        (None, "error", r"$e = \theta_d - \theta$ [rad]"),
    )
    for ax, (desired, actual, ylabel) in zip(axes, panels):
        if desired is not None:
            ax.plot(result.t, getattr(result, desired), "k--", linewidth=1.2, label="reference")
        ax.plot(result.t, getattr(result, actual), color=_RUN_COLOURS[0], linewidth=1.3, label="simulated")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    _panel_titles(fig, axes, own, label)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(result.t[0], result.t[-1])
    return fig


def _panel_titles(fig: Figure, axes: Sequence[Axes], own: bool, label: str) -> None:
    """The title and the reference/simulated legend of a figure of panels: over and under the
    Figure when it is the function's own, on the first panel when it is a user's."""
    if not own:
        axes[0].set_title(label, fontsize="medium")
        axes[0].legend(ncols=2, fontsize="small", framealpha=0.9)
        return
    fig.suptitle(label, fontsize="medium")
    # upper panels are full of curves wherever the run goes: the legend goes under the last one
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize="small", frameon=False)


def joint_tracking_figure(
    run: Trajectory, label: str, names: Sequence[str], *, axes: Sequence[Axes] | None = None
) -> Figure:
    """Each joint's angle against its reference, and each joint's error, for a mechanism's run.

    Parameters
    ----------
    run : Trajectory
        The run, from :meth:`pendulum.Mechanism.simulate`.
    label : str
        The title.
    names : sequence of str
        The joint angles' names (``Mechanism.state_names``; the first n are used).
    axes : sequence of n + 1 matplotlib.axes.Axes, optional
        One panel per joint and one for the errors (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    n = run.q.shape[1]
    fig, axes, own = _panels_of(axes, n + 1, 7.5, 2.2 * (n + 1))
    for i, ax in enumerate(axes[:n]):
        ax.plot(run.t, run.q_d[:, i], "k--", linewidth=1.2, label="reference")
        ax.plot(run.t, run.q[:, i], color=_RUN_COLOURS[0], linewidth=1.3, label="simulated")
        ax.set_ylabel(f"${names[i]}$ [rad]")
        ax.grid(alpha=0.3)
    for i in range(n):
        axes[n].plot(
            run.t, run.error[:, i], color=_RUN_COLOURS[i % len(_RUN_COLOURS)], label=f"joint {i + 1}"
        )
    axes[n].set_ylabel("e = q_d - q [rad]")
    axes[n].grid(alpha=0.3)
    axes[n].legend(fontsize="small", frameon=False, ncols=n)
    _panel_titles(fig, axes, own, label)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(run.t[0], run.t[-1])
    return fig


#: The figures :func:`write_figures` writes, by file name without the extension.
PAPER_FIGURES = (
    "fig2_phase_portrait",
    "fig4_position_tracking",
    "fig5_velocity_tracking",
    "torque",
    "tracking_error",
)


def write_figures(
    runs: Sequence[LabelledRun],
    out_dir: str | Path,
    params: ParamsLike = None,
    formats: Sequence[str] = ("png", "svg"),
) -> dict[str, list[Path]]:
    """Write Fig. 2, 4, 5, the torque and the error figure into ``out_dir``, once per format.

    Parameters
    ----------
    runs : sequence of (str, SimulationResult)
        The runs with their legend labels, at least one.
    out_dir : str or Path
        The folder (created if missing).
    params : PendulumParams or mapping, optional
        The pendulum's parameters of Fig. 2 (default: the paper's).
    formats : sequence of str, optional
        ``"png"`` and/or ``"svg"``.

    Returns
    -------
    dict of str to list of Path
        The written paths by figure name (``fig2_phase_portrait``, ``fig4_position_tracking``,
        ``fig5_velocity_tracking``, ``torque``, ``tracking_error``).

    Raises
    ------
    ValueError
        No runs, or an unknown format.
    """
    if not runs:
        raise ValueError("runs must hold at least one (label, SimulationResult)")
    suffixes = [f".{fmt.lower().lstrip('.')}" for fmt in formats]
    for suffix in suffixes:
        figure_format(f"figure{suffix}")
    builders = {
        "fig2_phase_portrait": lambda: phase_portrait_figure(params),
        "fig4_position_tracking": lambda: position_tracking_figure(runs),
        "fig5_velocity_tracking": lambda: velocity_tracking_figure(runs),
        "torque": lambda: torque_figure(runs),
        "tracking_error": lambda: error_figure(runs),
    }
    assert tuple(builders) == PAPER_FIGURES
    directory = Path(out_dir)
    written: dict[str, list[Path]] = {}
    for name, build in builders.items():
        fig = build()
        written[name] = [save(fig, directory / f"{name}{suffix}") for suffix in suffixes]
    return written


# ----------------------------------------------------------------------------- Monte Carlo

#: Bins of a Monte Carlo histogram; the axis is logarithmic when the values span more than this ratio.
MONTE_CARLO_BINS = 60
LOG_AXIS_SPAN = 30.0
_MONTE_CARLO_PANELS = (
    ("rms_error", r"rms error $\sqrt{(1/T)\int e^2 dt}$ [rad]"),
    ("max_abs_torque", r"max $|\tau|$ [N·m]"),
    ("max_abs_error_after", r"max $|e|$ for $t \geq$ metric_after = METRIC_AFTER s [rad]"),
)


def _histogram_edges(values: np.ndarray, marked: float | None = None) -> tuple[np.ndarray, bool]:
    """Shared bin edges of a panel, spanning the values and ``marked`` (a line drawn on the panel),
    and whether they are logarithmic (values spanning decades)."""
    low, high = float(values.min()), float(values.max())
    if marked is not None:
        low, high = min(low, marked), max(high, marked)
    if low > 0 and high / low > LOG_AXIS_SPAN:
        return np.geomspace(low, high, MONTE_CARLO_BINS + 1), True
    if low == high:  # one value (a degenerate distribution): one bin around it
        half = max(abs(low) * 0.05, 1e-12)
        return np.array([low - half, high + half]), False
    return np.linspace(low, high, MONTE_CARLO_BINS + 1), False


def montecarlo_figure(result: MonteCarloResult, *, axes: Sequence[Axes] | None = None) -> Figure:
    """Histograms of the rms error, max |tau| and max |e| after metric_after of a Monte Carlo run.

    The samples that kept tracking and those that lost it are stacked; the median and the 95th
    percentile dashed, the loss threshold on the last panel. Diverged samples have no metrics:
    the title counts them.

    Parameters
    ----------
    result : MonteCarloResult
        From :func:`pendulum.monte_carlo`.
    axes : sequence of three matplotlib.axes.Axes, optional
        The three histograms' panels (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    fig, axes, own = _panels_of(axes, len(_MONTE_CARLO_PANELS), 7.5, 8.4, sharex=False)
    kept = ~result.diverged
    for ax, (name, text) in zip(axes, _MONTE_CARLO_PANELS):
        label = text.replace("METRIC_AFTER", f"{result.metric_after:g}")
        values = result.metric(name)
        if not kept.any():
            ax.text(0.5, 0.5, "every sample diverged", ha="center", va="center", transform=ax.transAxes)
            ax.set_xlabel(label)
            continue
        threshold = result.tolerance if name == "max_abs_error_after" else None
        edges, log = _histogram_edges(values[kept], threshold)
        tracking, _ = np.histogram(values[kept & ~result.lost], edges)
        lost, _ = np.histogram(values[kept & result.lost], edges)
        ax.stairs(tracking, edges, fill=True, color=_RUN_COLOURS[0], label="kept tracking")
        ax.stairs(
            tracking + lost, edges, baseline=tracking, fill=True, color="tab:red", label="lost tracking"
        )
        p50, p95 = np.percentile(values[kept], [50, 95])
        ax.axvline(p50, color="black", linestyle="--", linewidth=1.0, label=f"median {p50:.3g}")
        ax.axvline(p95, color="grey", linestyle="--", linewidth=1.0, label=f"95th percentile {p95:.3g}")
        if threshold is not None:
            ax.axvline(threshold, color="tab:red", linewidth=1.2, label=f"tolerance {threshold:g}")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", frameon=False)
    varied = ", ".join(f"{name} ~ {dist.text()}" for name, dist in result.distributions.items()) or "none"
    title = (
        f"Monte Carlo, {result.model}: N = {len(result)}, seed {result.seed}; varied: {varied}\n"
        f"lost tracking {result.fraction_lost:.1%} ({np.count_nonzero(result.diverged)} diverged; "
        f"max |e| after {result.metric_after:g} s > {result.tolerance:g} rad)"
    )
    if own:
        fig.suptitle(title, fontsize="medium")
    else:
        axes[0].set_title(title, fontsize="medium")
    return fig


# ----------------------------------------------------------------------------- robustness maps


def _cell_edges(values: np.ndarray) -> np.ndarray:
    """The edges of the cells centred on sorted ``values``: halfway between neighbours, as far out
    at the ends, never below ratio 0; a single value gets a cell of width 0.1 (a ratio's tenth)."""
    if values.size == 1:
        edges = np.array([values[0] - 0.05, values[0] + 0.05])
    else:
        middle = 0.5 * (values[1:] + values[:-1])
        edges = np.concatenate(([2 * values[0] - middle[0]], middle, [2 * values[-1] - middle[-1]]))
    return np.maximum(edges, 0.0)


def robustness_figure(result: RobustnessMap, title: str = "", *, ax: Axes | None = None) -> Figure:
    """A robustness map: the rms tracking error over the grid of parameter ratios.

    The error on a log colour scale, diverged points black, lost tracking hatched, and the
    derived boundary a0 = 0 (red) and a1 = 0 (orange, dashed) over it.

    Parameters
    ----------
    result : RobustnessMap
        From :func:`pendulum.robustness_map`.
    title : str
        The title (default: the gains and the horizon).
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.
    """
    fig, ax, own = _axes_of(ax, 7.5, 6.0)
    xs, ys = result.x_ratios, result.y_ratios
    # explicit cell edges: matplotlib's shading="nearest" draws nothing for an axis of one point
    x_edges, y_edges = _cell_edges(xs), _cell_edges(ys)
    rms = result.rms_error
    finite = rms[np.isfinite(rms) & (rms > 0)]
    # beyond a revolution the colour says nothing more: a spinning pendulum's rms only grows
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (1e-6, 1.0)
    vmax = min(vmax, COLOUR_CAP)
    if not vmin < vmax:
        vmin, vmax = vmax / 10, vmax
    mesh = ax.pcolormesh(
        x_edges,
        y_edges,
        np.ma.masked_invalid(np.clip(rms, vmin, vmax)),
        norm=LogNorm(vmin, vmax),
        cmap="viridis",
        shading="flat",
    )
    fig.colorbar(
        mesh,
        ax=ax,
        label="rms tracking error [rad]",
        extend="max" if finite.max(initial=0) > vmax else "neither",
    )
    if result.diverged.any():
        ax.pcolormesh(
            x_edges,
            y_edges,
            np.ma.masked_where(~result.diverged, np.ones(rms.shape)),
            cmap=ListedColormap(["black"]),
            shading="flat",
        )
    if result.lost_tracking.any() and len(xs) > 1 and len(ys) > 1:
        ax.contourf(
            xs, ys, result.lost_tracking.astype(float), levels=[0.5, 1.5], colors="none", hatches=["///"]
        )
        ax.contour(xs, ys, result.lost_tracking.astype(float), levels=[0.5], colors="white", linewidths=0.8)
    span = ((float(x_edges[0]), float(x_edges[-1])), (float(y_edges[0]), float(y_edges[-1])))
    fx, fy, a1, a0 = boundary_coefficients(result, span=span)
    after, tolerance = result.scenario["metric_after"], result.scenario["tolerance"]
    handles: list[Any] = [
        Patch(color="black", label="diverged"),
        Patch(
            fill=False, hatch="///", label=f"lost tracking (max |e| after {after:g} s > {tolerance:g} rad)"
        ),
    ]
    for name, values, colour in (("a0", a0, "tab:red"), ("a1", a1, "tab:orange")):
        style: Literal["solid", "dashed"] = "solid" if name == "a0" else "dashed"
        if values.min() < 0 < values.max():
            ax.contour(fx, fy, values, levels=[0.0], colors=colour, linestyles=style, linewidths=1.6)
        handles.append(Line2D([], [], color=colour, linestyle=style, label=f"derived boundary {name} = 0"))
    ax.plot([1.0], [1.0], marker="*", color="white", markeredgecolor="black", markersize=12, linestyle="none")
    handles.append(
        Line2D(
            [],
            [],
            marker="*",
            color="white",
            markeredgecolor="black",
            linestyle="none",
            markersize=10,
            label="exact model",
        )
    )
    x_name, y_name = result.x_parameter, result.y_parameter
    ax.set_xlabel(f"{x_name}^/{x_name} (controller's {x_name} over the plant's)")
    ax.set_ylabel(f"{y_name}^/{y_name} (controller's {y_name} over the plant's)")
    ax.set_xlim(*span[0])
    ax.set_ylim(*span[1])
    K1, K2 = result.K
    ax.set_title(
        title or f"K = [{K1:.4f}, {K2:.4f}]: rms tracking error over {result.scenario['t_final']:g} s"
    )
    if own:
        fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    else:
        ax.legend(handles=handles, fontsize="small", framealpha=0.9)
    return fig


# ----------------------------------------------------------------------------- identification


def identification_figures(result: Identification) -> dict[str, Figure]:
    """The figures of an identification, by the file name :func:`identification_files` gives each.

    Parameters
    ----------
    result : Identification
        From :func:`pendulum.identify`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``torque_fit.png`` and ``residuals.png`` (the fitted runs: measured and predicted torque,
        and their difference), ``validation_torque.png`` and ``replay.png`` (the validation runs:
        torque, and q replayed open loop over windows of ``REPLAY_WINDOW`` s).
    """

    def new(rows: int) -> tuple[Any, Any]:
        fig = Figure(figsize=(8, 2.2 * rows + 0.6), layout="constrained")
        FigureCanvasAgg(fig)
        return fig, fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]

    n = result.fit_runs[0][0].q.shape[1]
    out: dict[str, Any] = {}
    fig, axes = new(n)
    res_fig, res_axes = new(n)
    offset = 0.0
    for run, predicted in result.fit_runs:
        t = run.time - run.time[0] + offset
        for j in range(n):
            axes[j].plot(t, run.tau[:, j], color="black", lw=0.8, label="measured" if offset == 0 else None)
            axes[j].plot(
                t, predicted[:, j], color="tab:red", lw=0.8, label="predicted" if offset == 0 else None
            )
            res_axes[j].plot(t, run.tau[:, j] - predicted[:, j], color="tab:blue", lw=0.6)
        offset = t[-1] + 0.5
    for j in range(n):
        axes[j].set_ylabel(f"tau{j + 1} [N m]")
        res_axes[j].set_ylabel(f"residual {j + 1} [N m]")
    axes[0].legend(loc="upper right")
    axes[0].set_title("fitted runs (filtered, trimmed, one after another)")
    res_axes[0].set_title("residuals of the fit")
    axes[-1].set_xlabel("time [s]")
    res_axes[-1].set_xlabel("time [s]")
    out["torque_fit.png"], out["residuals.png"] = fig, res_fig
    fig, axes = new(n)
    replay_fig, replay_axes = new(n)
    for run, predicted, _, traces in result.validation_runs:
        for j in range(n):
            axes[j].plot(run.time, run.tau[:, j], color="black", lw=0.8)
            axes[j].plot(run.time, predicted[:, j], color="tab:red", lw=0.8)
            replay_axes[j].plot(run.time, run.q[:, j], color="black", lw=0.8)
            for t, q in traces:
                replay_axes[j].plot(t, q[:, j], color="tab:red", lw=0.8)
    for j in range(n):
        axes[j].set_ylabel(f"tau{j + 1} [N m]")
        replay_axes[j].set_ylabel(f"q{j + 1} [rad]")
    axes[0].set_title("validation: measured (black) and predicted (red) torque")
    replay_axes[0].set_title(
        f"validation: measured q (black), open-loop replay over {REPLAY_WINDOW} s windows (red)"
    )
    axes[-1].set_xlabel("time [s]")
    replay_axes[-1].set_xlabel("time [s]")
    out["validation_torque.png"], out["replay.png"] = fig, replay_fig
    return out


def identification_files(result: Identification) -> dict[str, Callable[[Path], Path]]:
    """The figures of an identification as files: name -> a writer given its path.

    What :func:`pendulum.studies.identification.write_identification` takes.

    Parameters
    ----------
    result : Identification
        From :func:`pendulum.identify`.

    Returns
    -------
    dict of str to callable
        Each writes its figure with :func:`save` at the path it is given.
    """
    return {name: functools.partial(save, fig) for name, fig in identification_figures(result).items()}
