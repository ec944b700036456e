"""pendulum.paper.figures as a public API: every figure draws into the Axes it is given, returns the
Figure that holds them, writes nothing, and the module loads only when first used."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import pendulum
from pendulum.paper import figures


@pytest.fixture(scope="module")
def runs():
    return [
        ("set 1", pendulum.simulate(pendulum.Controller.lq(20, 20, 1), t_final=2.0)),
        ("set 2", pendulum.simulate(pendulum.Controller.lq(5, 5, 10), t_final=2.0)),
    ]


def _grid(rows: int, cols: int) -> tuple[Figure, list]:
    fig = Figure(figsize=(12, 8))
    FigureCanvasAgg(fig)
    return fig, list(fig.subplots(rows, cols, squeeze=False).flat)


def test_import_pendulum_leaves_matplotlib_out_until_figures_is_used():
    code = (
        "import sys, pendulum\n"
        "assert 'matplotlib' not in sys.modules and 'pendulum.paper.figures' not in sys.modules\n"
        "assert callable(pendulum.figures.animate) and 'matplotlib' in sys.modules\n"
        "try:\n    pendulum.no_such_name\nexcept AttributeError as e:\n    print(e)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "module 'pendulum' has no attribute 'no_such_name'"


def test_single_panel_figures_draw_into_the_given_axes(runs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fig, axes = _grid(2, 2)
    drawn = [
        figures.position_tracking_figure(runs, ax=axes[0]),
        figures.velocity_tracking_figure(runs, ax=axes[1]),
        figures.torque_figure(runs, ax=axes[2]),
        figures.phase_portrait_figure(n=11, ax=axes[3]),
    ]
    assert all(d is fig for d in drawn)
    assert len(fig.axes) == 4 and not fig.legends  # no axes of their own, no legend over the user's figure
    assert [len(ax.get_lines()) for ax in axes[:3]] == [3, 3, 3]  # reference + 2 runs; 2 runs + tau = 0
    assert all(ax.get_legend() is not None for ax in axes)
    assert axes[0].get_title() == "Fig. 4: position tracking"
    assert list(tmp_path.iterdir()) == []  # drawing writes nothing


def test_multi_panel_figures_take_their_axes(runs):
    fig, axes = _grid(4, 3)
    column = axes[0::3], axes[1::3], axes[2::3]
    assert figures.simulation_figure(runs[0][1], "one run", axes=column[0]) is fig
    assert figures.error_figure(runs, axes=column[1][:2]) is fig
    arm = pendulum.mechanism("arm2")
    run = arm.simulate(K=arm.lq_gains(20, 20, 1), t_final=1.0)
    assert figures.joint_tracking_figure(run, "arm2", arm.state_names, axes=column[2][:3]) is fig
    assert column[0][0].get_title() == "one run" and not fig.legends and not fig.get_suptitle()
    np.testing.assert_array_equal(column[0][2].get_lines()[0].get_ydata(), runs[0][1].tau)


def test_axes_in_a_subfigure_give_the_top_figure(runs):
    fig = Figure()
    FigureCanvasAgg(fig)
    left, _ = fig.subfigures(1, 2)
    assert figures.torque_figure(runs, ax=left.subplots()) is fig


def test_without_axes_a_figure_of_its_own(runs):
    fig = figures.position_tracking_figure(runs)
    assert isinstance(fig, Figure) and len(fig.axes) == 1 and len(fig.legends) == 1


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda r, a: figures.error_figure(r, axes=a[:3]),
            "axes must be a sequence of 2 matplotlib Axes, got 3",
        ),
        (lambda r, a: figures.simulation_figure(r[0][1], "x", axes=a[:1]), "of 4 matplotlib Axes, got 1"),
        (lambda r, a: figures.torque_figure(r, ax="left"), "ax must be a matplotlib Axes, got str"),
        (lambda r, a: figures.torque_figure([], ax=a[0]), "runs must hold at least one"),
    ],
)
def test_bad_axes_are_refused(runs, call, message):
    _, axes = _grid(2, 2)
    with pytest.raises(ValueError, match=message):
        call(runs, axes)


def test_axes_of_two_figures_are_refused(runs):
    _, first = _grid(1, 1)
    _, second = _grid(1, 1)
    with pytest.raises(ValueError, match="axes must all belong to one Figure"):
        figures.error_figure(runs, axes=[first[0], second[0]])
