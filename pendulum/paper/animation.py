"""Animations of planar mechanisms: each link drawn from the joint angles and the link lengths.

Any planar serial chain of revolute joints whose coordinates are relative joint angles (the
first measured from straight down, each next one from the link before it) is drawn the same way:
link ``i`` ends at ``p_i = p_(i-1) + L_i (sin phi_i, -cos phi_i)`` with ``phi_i = q_1 + ... + q_i``.
The paper's pendulum (one link, ``L``) and the arms (``L1 .. Ln``) name their link lengths so;
another model is drawn with ``link_lengths=``. Written with Pillow (a dependency of matplotlib)
as a GIF, replaced only once complete (:func:`pendulum.core._outputs.atomic_write`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pendulum.core._outputs import atomic_write
from pendulum.core.mechanism import Mechanism, Trajectory, mechanism
from pendulum.paper.simulate import SimulationResult

if TYPE_CHECKING:
    from matplotlib.animation import FuncAnimation
    from numpy.typing import ArrayLike, NDArray


#: Frames per second of an animation by default: a GIF's frame delay is in hundredths of a
#: second, so 25 fps (4/100 s) plays at exactly the rate asked.
FPS = 25.0
MAX_FPS = 50.0
#: At most this many frames (a minute at 25 fps): every frame is held in memory until the GIF is written.
MAX_FRAMES = 1500
#: At most this many pixels along a side of a frame.
MAX_SIDE = 2000


def link_lengths_of(model: Mechanism | str, params: Mapping[str, float] | None = None) -> NDArray[np.float64]:
    """The link lengths of a planar chain, from the model's parameters.

    Parameters
    ----------
    model : Mechanism or str
        The model; its link lengths are the parameters ``L`` (one link) or ``L1 .. Ln``.
    params : mapping, optional
        Parameter values over the model's defaults.

    Returns
    -------
    numpy.ndarray
        (n,) lengths [m], one per joint.
    """
    model = _mechanism(model)
    names = (
        ["L"] if model.dof == 1 and "L" in model.parameter_names else [f"L{i + 1}" for i in range(model.dof)]
    )
    missing = [name for name in names if name not in model.parameter_names]
    if missing:
        raise ValueError(
            f"model {model.name!r} has no link-length parameters {', '.join(missing)}: give link_lengths= "
            f"({model.dof} values [m])"
        )
    values = model.params(params)
    return np.array([values[model.parameter_names.index(name)] for name in names], dtype=float)


def joint_positions(q: ArrayLike, lengths: ArrayLike) -> NDArray[np.float64]:
    """The base and the end of every link of a planar chain at joint angles ``q``.

    Parameters
    ----------
    q : array_like
        (..., n) relative joint angles [rad], 0 hanging straight down.
    lengths : array_like
        (n,) link lengths [m].

    Returns
    -------
    numpy.ndarray
        (..., n + 1, 2) points (x, y) [m]: the base at the origin, then each link's end; y up.
    """
    angles = np.asarray(q, dtype=float)
    links = np.asarray(lengths, dtype=float)
    if angles.ndim == 0 or angles.shape[-1] != links.shape[-1] or links.ndim != 1:
        raise ValueError(f"q must be (..., n) with n = len(lengths) = {links.size}, got shape {angles.shape}")
    absolute = np.cumsum(angles, axis=-1)
    points = np.zeros((*angles.shape[:-1], links.size + 1, 2))
    points[..., 1:, 0] = np.cumsum(links * np.sin(absolute), axis=-1)
    points[..., 1:, 1] = np.cumsum(-links * np.cos(absolute), axis=-1)
    return points


def _mechanism(model: Mechanism | str) -> Mechanism:
    if isinstance(model, Mechanism):
        return model
    if isinstance(model, str):
        return mechanism(model)
    raise ValueError(f"model must be a Mechanism or a model name, got {type(model).__name__}")


def _angles(run: Trajectory | SimulationResult) -> tuple[NDArray[np.float64], NDArray[np.float64], Any]:
    """(t, q, q_d) of a mechanism's Trajectory or of the paper's SimulationResult (one joint)."""
    if isinstance(run, SimulationResult):  # first: a Trajectory whose columns are 1-D
        return (
            np.asarray(run.t, float),
            np.asarray(run.theta, float)[:, None],
            np.asarray(run.theta_d)[:, None],
        )
    if isinstance(run, Trajectory):
        return np.asarray(run.t, float), np.asarray(run.q, float), np.asarray(run.q_d, float)
    raise ValueError(f"trajectory must be a Trajectory or a SimulationResult, got {type(run).__name__}")


def frame_indices(t: ArrayLike, fps: float = FPS, speed: float = 1.0) -> NDArray[np.intp]:
    """The records shown at ``fps`` frames per second of playback: the record nearest to each
    frame's time t[0] + k speed / fps, k = 0, 1, ... up to t[-1].

    Parameters
    ----------
    t : array_like
        (S,) increasing record times [s].
    fps : float
        Frames per second of playback, 0 < fps <= 50.
    speed : float
        Simulated seconds per second of playback, > 0.

    Returns
    -------
    numpy.ndarray
        The indices into ``t``, at most :data:`MAX_FRAMES` of them.
    """
    times = np.asarray(t, dtype=float)
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ValueError(f"fps must be in (0, {MAX_FPS:g}], got {fps!r}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be finite and > 0, got {speed!r}")
    if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise ValueError("t must be a non-empty 1-D array of finite increasing times")
    step = speed / fps
    # the small slack keeps a horizon of exactly k frames from losing its last one to rounding
    count = math.floor((times[-1] - times[0]) / step + 1e-9) + 1
    if count > MAX_FRAMES:
        raise ValueError(
            f"the animation would have {count} frames, more than {MAX_FRAMES}: shorten the run, lower fps "
            f"or raise speed"
        )
    wanted = times[0] + step * np.arange(count)
    index = np.interp(wanted, times, np.arange(times.size, dtype=float))
    return np.rint(index).astype(np.intp)


class _Drawing:
    """The artists of one mechanism on one Axes, moved to frame ``k`` by :meth:`show`."""

    def __init__(
        self,
        ax: Axes,
        t: NDArray[np.float64],
        points: NDArray[np.float64],
        reference: NDArray[np.float64] | None,
        trace: bool,
        title: str,
    ) -> None:
        self.ax, self.t, self.points, self.reference = ax, t, points, reference
        reach = float(np.abs(points).max(initial=0.0))
        reach = 1.1 * max(reach, float(np.abs(reference).max(initial=0.0)) if reference is not None else 0.0)
        reach = reach if reach > 0 else 1.0
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(title, fontsize="medium")
        ax.grid(alpha=0.3)
        ax.plot([0.0], [0.0], "ks", markersize=7, zorder=4)
        self.ghost = None
        if reference is not None:
            (self.ghost,) = ax.plot([], [], "--", color="grey", linewidth=1.2, label="reference")
        self.trace = None
        if trace:
            (self.trace,) = ax.plot([], [], color="tab:orange", linewidth=1.2, alpha=0.9, label="tip")
        (self.links,) = ax.plot(
            [], [], "-o", color="tab:blue", linewidth=3, markersize=6, markerfacecolor="white", label="links"
        )
        self.clock = ax.text(0.03, 0.95, "", transform=ax.transAxes, va="top", fontsize="small")
        ax.legend(loc="upper right", fontsize="small", framealpha=0.9)

    def show(self, k: int) -> list[Any]:
        self.links.set_data(self.points[k, :, 0], self.points[k, :, 1])
        if self.ghost is not None and self.reference is not None:
            self.ghost.set_data(self.reference[k, :, 0], self.reference[k, :, 1])
        if self.trace is not None:
            self.trace.set_data(self.points[: k + 1, -1, 0], self.points[: k + 1, -1, 1])
        self.clock.set_text(f"t = {self.t[k]:.2f} s")
        return [a for a in (self.links, self.ghost, self.trace, self.clock) if a is not None]


@dataclass(frozen=True)
class _Options:
    """The drawing options that :func:`animate` and :func:`animation` share."""

    params: Mapping[str, float] | None = None
    link_lengths: Sequence[float] | None = None
    fps: float = FPS
    speed: float = 1.0
    size: tuple[float, float] = (4.0, 4.0)
    dpi: int = 80
    reference: bool = True
    trace: bool = True
    title: str | None = None


def _drawing(
    trajectory: Trajectory | SimulationResult, model: Mechanism | str, o: _Options
) -> tuple[Figure, _Drawing, int]:
    """The checked inputs drawn at frame 0 on a Figure of their own: (figure, drawing, frames)."""
    chain = _mechanism(model)
    t, q, q_d = _angles(trajectory)
    if q.ndim != 2 or q.shape[1] != chain.dof or q.shape[0] != t.size:
        raise ValueError(f"trajectory must hold (S, {chain.dof}) joint angles of {chain.name}, got {q.shape}")
    lengths = (
        link_lengths_of(chain, o.params) if o.link_lengths is None else np.asarray(o.link_lengths, float)
    )
    if lengths.shape != (chain.dof,) or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise ValueError(f"link_lengths must be {chain.dof} finite lengths > 0, got {lengths.tolist()}")
    width, height = (float(v) for v in o.size)
    if not isinstance(o.dpi, int) or o.dpi <= 0:
        raise ValueError(f"dpi must be an int > 0, got {o.dpi!r}")
    pixels = (round(width * o.dpi), round(height * o.dpi))
    if not all(1 <= p <= MAX_SIDE for p in pixels):
        raise ValueError(f"size x dpi must be 1 .. {MAX_SIDE} pixels a side, got {pixels[0]} x {pixels[1]}")
    frames = frame_indices(t, o.fps, o.speed)
    fig = Figure(figsize=(width, height), dpi=o.dpi, layout="constrained")
    FigureCanvasAgg(fig)
    drawing = _Drawing(
        fig.add_subplot(),
        t[frames],
        joint_positions(q[frames], lengths),
        joint_positions(q_d[frames], lengths) if o.reference else None,
        o.trace,
        chain.title if o.title is None else o.title,
    )
    return fig, drawing, len(frames)


def animation(
    trajectory: Trajectory | SimulationResult,
    model: Mechanism | str,
    *,
    params: Mapping[str, float] | None = None,
    link_lengths: Sequence[float] | None = None,
    fps: float = FPS,
    speed: float = 1.0,
    size: tuple[float, float] = (4.0, 4.0),
    dpi: int = 80,
    reference: bool = True,
    trace: bool = True,
    title: str | None = None,
) -> FuncAnimation:
    """A planar mechanism's run as a matplotlib animation, for a notebook or a movie writer.

    In a notebook: ``HTML(figures.animation(run, "arm2").to_jshtml())``. The drawing is
    :func:`animate`'s; nothing is written.

    Parameters
    ----------
    trajectory : Trajectory or SimulationResult
        The run, from :meth:`pendulum.Mechanism.simulate` (or :func:`pendulum.simulate` for the
        paper's pendulum).
    model : Mechanism or str
        The model that was simulated; its parameters ``L`` or ``L1 .. Ln`` are the link lengths.
    params : mapping, optional
        The plant's parameters over the model's defaults (its link lengths are drawn).
    link_lengths : sequence of float, optional
        The link lengths [m], for a model that does not name them ``L`` or ``L1 .. Ln``.
    fps : float
        Frames per second of playback, 0 < fps <= 50; the records are subsampled to it.
    speed : float
        Simulated seconds per second of playback (2: twice as fast).
    size : (float, float)
        Frame size in inches; with ``dpi``, the size in pixels (default 320 x 320).
    dpi : int
        Pixels per inch.
    reference : bool
        Draw the reference pose q_d(t) dashed.
    trace : bool
        Draw the path of the chain's tip so far.
    title : str, optional
        The title (default: the model's).

    Returns
    -------
    matplotlib.animation.FuncAnimation
        One frame per 1/fps s of playback.
    """
    from matplotlib.animation import FuncAnimation

    options = _Options(params, link_lengths, fps, speed, size, dpi, reference, trace, title)
    fig, drawing, count = _drawing(trajectory, model, options)
    return FuncAnimation(fig, drawing.show, frames=count, interval=1000 / fps, blit=False)


def animate(
    trajectory: Trajectory | SimulationResult,
    model: Mechanism | str,
    out: str | Path,
    *,
    params: Mapping[str, float] | None = None,
    link_lengths: Sequence[float] | None = None,
    fps: float = FPS,
    speed: float = 1.0,
    size: tuple[float, float] = (4.0, 4.0),
    dpi: int = 80,
    reference: bool = True,
    trace: bool = True,
    title: str | None = None,
) -> Path:
    """Write a planar mechanism's run as a GIF: its links from the joint angles and the link lengths.

    Link i ends at p_(i-1) + L_i (sin phi_i, -cos phi_i), phi_i = q_1 + ... + q_i (relative
    joint angles, 0 hanging straight down); the reference pose is dashed, the tip's path drawn.
    The GIF is written to a temporary file beside ``out`` and renamed over it when complete.

    Parameters
    ----------
    trajectory : Trajectory or SimulationResult
        The run, from :meth:`pendulum.Mechanism.simulate` (or :func:`pendulum.simulate` for the
        paper's pendulum).
    model : Mechanism or str
        The model that was simulated; its parameters ``L`` or ``L1 .. Ln`` are the link lengths.
    out : str or Path
        The GIF to write (``.gif``).
    params : mapping, optional
        The plant's parameters over the model's defaults (its link lengths are drawn).
    link_lengths : sequence of float, optional
        The link lengths [m], for a model that does not name them ``L`` or ``L1 .. Ln``.
    fps : float
        Frames per second of playback, 0 < fps <= 50; the records are subsampled to it.
    speed : float
        Simulated seconds per second of playback (2: twice as fast).
    size : (float, float)
        Frame size in inches; with ``dpi``, the GIF's size in pixels (default 320 x 320).
    dpi : int
        Pixels per inch.
    reference : bool
        Draw the reference pose q_d(t) dashed.
    trace : bool
        Draw the path of the chain's tip so far.
    title : str, optional
        The title (default: the model's).

    Returns
    -------
    Path
        ``out``.
    """
    target = Path(out)
    if target.suffix.lower() != ".gif":
        raise ValueError(f"out must be a .gif file, got {str(out)!r}")
    image_module = _pillow()
    options = _Options(params, link_lengths, fps, speed, size, dpi, reference, trace, title)
    fig, drawing, count = _drawing(trajectory, model, options)
    # the axes, ticks and legend are drawn (and laid out) once; each frame redraws the moving
    # artists over a copy of them: a full draw per frame costs ~50 times more
    canvas = fig.canvas
    moving = drawing.show(0)
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    fig.set_layout_engine("none")
    background = canvas.copy_from_bbox(fig.bbox)  # type: ignore[attr-defined]
    legend = drawing.ax.get_legend()
    images = []
    for k in range(count):
        canvas.restore_region(background)  # type: ignore[attr-defined]
        for artist in drawing.show(k):
            drawing.ax.draw_artist(artist)
        if legend is not None:
            drawing.ax.draw_artist(legend)  # over the links, as in a full draw
        rgb = np.asarray(canvas.buffer_rgba())[..., :3]  # type: ignore[attr-defined]
        # an adaptive palette per frame: GIF holds 256 colours at most
        images.append(image_module.fromarray(rgb).quantize(colors=128, dither=image_module.Dither.NONE))
    with atomic_write(target, "wb") as handle:
        images[0].save(
            handle,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=1000 / fps,
            loop=0,
        )
    return target


def _pillow() -> Any:
    """PIL.Image, or an ImportError that says what to install."""
    try:
        from PIL import Image
    except ImportError:
        raise ImportError("writing a GIF needs Pillow, which is not installed: pip install pillow") from None
    return Image
