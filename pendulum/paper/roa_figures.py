"""The region-of-attraction figure: the simulated basin on a slice and the estimated ellipse.

Drawn with matplotlib's object-oriented API (``Figure`` + the Agg canvas, never ``pyplot``), as
every figure of :mod:`pendulum.paper.figures`, which exposes :func:`roa_figure` under
``pendulum.figures``; written by :func:`pendulum.figures.save` (PNG or SVG).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pendulum.studies.region_of_attraction import BasinSlice, RegionOfAttraction, slice_ellipse

__all__ = ["roa_figure"]

_BASIN = ListedColormap(["#f4c7c3", "#b7dfb9"])  # failed, converged


def _unit(name: str) -> str:
    """The unit of a state coordinate by derive's naming: d<q> is a rate."""
    return "rad/s" if name.startswith("d") else "rad"


def _edges(values: np.ndarray) -> np.ndarray:
    middle = 0.5 * (values[1:] + values[:-1])
    return np.concatenate(([2 * values[0] - middle[0]], middle, [2 * values[-1] - middle[-1]]))


def roa_figure(slice: BasinSlice, roa: RegionOfAttraction | None = None, *, ax: Axes | None = None) -> Figure:
    """The simulated basin on a 2-D slice with the cut of the level set V = rho by the slice plane.

    Converged initial states green, the others red; the ellipse S_ii a^2 + 2 S_ij a b + S_jj b^2
    = rho (the ellipsoid cut by the slice, black), and the failing state the estimate found when
    it lies on the slice (it usually does not: it is marked only then).

    Parameters
    ----------
    slice : BasinSlice
        From :func:`pendulum.studies.region_of_attraction.basin_slice`.
    roa : RegionOfAttraction, optional
        From :func:`pendulum.region_of_attraction`, of the same model, equilibrium and S; without
        it only the basin is drawn.
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes (default: a new Figure).

    Returns
    -------
    matplotlib.figure.Figure
        The Figure that holds the drawing.

    Raises
    ------
    ValueError
        ``roa`` of another model, equilibrium or design than ``slice``; ``ax`` not an Axes.
    """
    if not isinstance(slice, BasinSlice):
        raise ValueError(f"slice must be a BasinSlice, got {type(slice).__name__}")
    if roa is not None:
        if not isinstance(roa, RegionOfAttraction):
            raise ValueError(f"roa must be a RegionOfAttraction, got {type(roa).__name__}")
        if (
            roa.model != slice.model
            or not np.allclose(roa.x_eq, slice.x_eq)
            or not np.allclose(roa.S, slice.S, rtol=1e-9, atol=0.0)
        ):
            raise ValueError(
                "roa must be of the slice's model, equilibrium and LQR design (x_eq and S differ)"
            )
    if ax is None:
        fig = Figure(figsize=(6.5, 5.5), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        own = True
    elif isinstance(ax, Axes):
        holder: Any = ax.figure
        while not isinstance(holder, Figure):  # a SubFigure: up to the Figure
            holder = holder._parent
        fig, own = holder, False
    else:
        raise ValueError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
    xs, ys = slice.x_values, slice.y_values
    ax.pcolormesh(_edges(xs), _edges(ys), slice.converged.astype(float), cmap=_BASIN, vmin=0, vmax=1)
    handles: list[Any] = [
        Patch(color=_BASIN(1.0), label=f"converged (|x(T) ⊖ x_eq| < {slice.tolerance:g})"),
        Patch(color=_BASIN(0.0), label="not converged"),
    ]
    i, j = slice.axes
    ax.plot([slice.x_eq[i]], [slice.x_eq[j]], marker="+", color="black", markersize=10, linestyle="none")
    if roa is not None and np.isfinite(roa.rho):
        curve = slice_ellipse(roa.S, (i, j), roa.rho)
        ax.plot(slice.x_eq[i] + curve[:, 0], slice.x_eq[j] + curve[:, 1], color="black", linewidth=1.6)
        handles.append(Line2D([], [], color="black", label=f"V = ρ = {roa.rho:.4g} (cut by the slice)"))
        others = [k for k in range(len(roa.x_eq)) if k not in (i, j)]
        if roa.bounded and np.allclose(roa.failing_state[others], roa.x_eq[others], atol=1e-9):
            ax.plot(
                [roa.failing_state[i]], [roa.failing_state[j]], marker="x", color="black", linestyle="none"
            )
    x_name, y_name = slice.axis_names
    ax.set_xlabel(f"{x_name} [{_unit(x_name)}]")
    ax.set_ylabel(f"{y_name} [{_unit(y_name)}]")
    ax.set_xlim(_edges(xs)[0], _edges(xs)[-1])
    ax.set_ylim(_edges(ys)[0], _edges(ys)[-1])
    limit = (
        "no torque limit"
        if slice.tau_max is None
        else f"|u| ≤ {', '.join(f'{t:g}' for t in slice.tau_max)} N m"
    )
    ax.set_title(
        f"{slice.model}: basin of the saturated LQR ({limit}, {slice.t_final:g} s)", fontsize="medium"
    )
    if own:
        fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize="small")
    else:
        ax.legend(handles=handles, fontsize="small", framealpha=0.9)
    return fig
