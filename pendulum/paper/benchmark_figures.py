"""The double-pendulum benchmark's figures: the nominal swing-up's time series, its animation,
and the robustness sets' successes (matplotlib here only; the runs are
:mod:`pendulum.studies.benchmark`'s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pendulum.paper.animation import animate
from pendulum.paper.figures import save
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.benchmark import CRITERIA, BenchmarkResult, RobustnessResult, nominal_plant
from pendulum.studies.swing_up import joint_torques

#: the GIF's frame rate and size: small enough for a README (about 250 frames of 240 px)
GIF_FPS = 25.0
GIF_DPI = 60


def swingup_figure(result: BenchmarkResult, path: str | Path) -> Path:
    """Angles, velocities, joint torques and the end-effector height of the nominal run.

    Parameters
    ----------
    result : BenchmarkResult
        The benchmark.
    path : str or Path
        ``.png`` or ``.svg``.

    Returns
    -------
    Path
        The file written.
    """
    run = result.nominal
    plant = nominal_plant(result.model)
    l1, l2 = plant["l1"], plant["l2"]
    fig = Figure(figsize=(7.0, 8.0), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    for j in range(2):
        axes[0].plot(run.t, run.q[:, j], label=f"q{j + 1}")
        axes[1].plot(run.t, run.dq[:, j], label=f"dq{j + 1}")
    torques = joint_torques(result.model, run.tau)
    for j in range(2):
        axes[2].plot(run.t, torques[:, j], label=f"tau{j + 1}")
    height = bs.end_effector_height(run.q, l1, l2)
    axes[3].plot(run.t, height, label="y_ee")
    axes[3].axhline(
        bs.HEIGHT_FRACTION * (l1 + l2), color="k", ls="--", lw=0.8, label=f"{bs.HEIGHT_FRACTION:g} (l1 + l2)"
    )
    perf = result.performance
    if perf.success:
        for ax in axes:
            ax.axvline(perf.swingup_time, color="0.5", ls=":", lw=0.8)
    labels = ("angle [rad]", "velocity [rad/s]", "torque [N m]", "height [m]")
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize="small")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(
        f"{result.model}: swing-up time {perf.swingup_time:.2f} s, RealAI score {perf.score:.3f}"
    )
    return save(fig, path)


def robustness_figure(result: RobustnessResult, model: str, path: str | Path) -> Path:
    """The success of each robustness set over the value it varies (a panel per set).

    Parameters
    ----------
    result : RobustnessResult
        The six sets.
    model : str
        The rig (the title).
    path : str or Path
        ``.png`` or ``.svg``.

    Returns
    -------
    Path
        The file written.
    """
    fig = Figure(figsize=(10.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, criterion in zip(axes, CRITERIA):
        if criterion not in result.runs:
            ax.set_visible(False)
            continue
        runs, ok = result.runs[criterion], result.successes[criterion]
        if criterion == "model":
            names = list(dict.fromkeys(r.label for r in runs))
            grid = np.array([[ok[i] for i, r in enumerate(runs) if r.label == name] for name in names])
            ax.imshow(
                grid, aspect="auto", cmap="RdYlGn", vmin=0, vmax=1, extent=(-1, 1, len(names) - 0.5, -0.5)
            )
            ax.set_yticks(range(len(names)), names)
            ax.set_xlabel("variation, low .. high")
        else:
            values = np.array([r.value for r in runs])
            levels = np.unique(values)
            rate = np.array([np.mean(ok[values == v]) for v in levels])
            ax.plot(levels, rate, "o-", ms=3)
            ax.set_ylim(-0.05, 1.05)
            ax.set_xlabel(runs[0].label)
            ax.set_ylabel("success")
        ax.set_title(f"{criterion}: {result.fractions[criterion]:.2f}")
    fig.suptitle(f"{model}: robustness score {result.score:.3f}")
    return save(fig, path)


def swingup_animation(result: BenchmarkResult, path: str | Path, *, fps: float = GIF_FPS) -> Path:
    """The nominal swing-up as a GIF (subsampled to ``fps``).

    Parameters
    ----------
    result : BenchmarkResult
        The benchmark.
    path : str or Path
        The ``.gif`` to write.
    fps : float, optional
        Frames per second (0 < fps <= 50).

    Returns
    -------
    Path
        The file written.
    """
    plant = nominal_plant(result.model)
    return animate(
        result.nominal,
        result.model,
        path,
        link_lengths=(plant["l1"], plant["l2"]),
        fps=fps,
        size=(4.0, 4.0),
        dpi=GIF_DPI,
        reference=False,
        title=f"{result.model}: RealAI score {result.performance.score:.3f}",
    )
