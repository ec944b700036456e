"""The region of attraction of an LQR design: the sampled level set against known answers (the
one-link pendulum with a torque limit, checked by an independent high-accuracy integration), the
basin on a slice, the figure, the switch of the swing-up controller, and the refusals."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pendulum
from images import png_size
from pendulum.core.linear_design import state_difference
from pendulum.paper import figures
from pendulum.studies.region_of_attraction import BasinSlice, RegionOfAttraction, slice_ellipse
from pendulum.studies.trajopt import SwingUpTrajectory

# the paper's pendulum (m = 0.1 kg, L = 0.15 m, b = 5e-3) held upright by an LQR whose torque is
# limited to 0.1 N m < m g L = 0.147 N m: at rest, gravity beats the motor beyond asin(0.1 / mgL)
P = pendulum.mechanism("pendulum").defaults
MGL = P["m"] * P["g"] * P["L"]
TAU = 0.1
STATIC_LIMIT = math.asin(TAU / MGL)  # 0.747 rad from upright
UP = np.array([math.pi, 0.0])
SETTINGS: dict[str, Any] = {"Q": [10.0, 1.0], "R": 1.0, "tau_max": TAU, "t_final": 4.0, "dt": 1e-3}
MODEL_1_1 = {"Ir": 0.0, "b1": 0.0, "b2": 0.0, "cf1": 0.0, "cf2": 0.0}


@pytest.fixture(scope="module")
def roa() -> RegionOfAttraction:
    return pendulum.region_of_attraction(
        "pendulum", **SETTINGS, samples=2400, levels=12, validation_samples=1000, seed=3
    )


def converges_exactly(K: np.ndarray, x0: np.ndarray, t_final: float = 4.0) -> bool:
    """The saturated LQR on the pendulum by scipy's DOP853 at rtol 1e-10: an integrator that
    shares nothing with the engine; converged as the study says (max |x(T) ⊖ x_eq| < 1e-2)."""
    inertia = P["m"] * P["L"] ** 2

    def f(_t: float, x: np.ndarray) -> list[float]:
        e = state_difference(x, UP, 1)
        u = float(np.clip(-(K @ e)[0], -TAU, TAU))
        return [x[1], (u - MGL * math.sin(x[0]) - P["b"] * x[1]) / inertia]

    end = solve_ivp(f, (0.0, t_final), x0, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]
    return bool(np.max(np.abs(state_difference(end, UP, 1))) < 1e-2)


def test_the_estimate_is_conservative_and_tight_against_an_independent_integration(
    roa: RegionOfAttraction,
) -> None:
    assert roa.bounded and 0 < roa.rho < roa.rho_fail
    assert roa.resolution < 1.1  # two refine rounds of 12 levels
    # conservative: every fresh state inside the ellipsoid converged
    assert roa.validation_failures == 0 and math.isnan(roa.validation_min_failing_level)
    # tight: on the ray of the state that failed, just outside (at rho_fail) fails and just
    # inside (at rho) converges, by DOP853 too
    e = state_difference(roa.failing_state, roa.x_eq, 1)
    assert float(roa.level(roa.failing_state)) == pytest.approx(roa.rho_fail, rel=1e-9)
    assert not converges_exactly(roa.K, roa.failing_state)
    inside = roa.x_eq + e * math.sqrt(roa.rho / roa.rho_fail * (1 - 1e-3))
    assert converges_exactly(roa.K, inside)
    # the energy argument: a state at rest beyond asin(tau / mgL) falls whatever the torque, so
    # the ellipsoid cannot reach it; just inside it, the motor wins
    beyond = np.array([math.pi + STATIC_LIMIT * 1.01, 0.0])
    assert float(roa.level(beyond)) > roa.rho
    assert not converges_exactly(roa.K, beyond)
    assert converges_exactly(roa.K, np.array([math.pi + STATIC_LIMIT * 0.99, 0.0]))


def test_without_a_torque_limit_the_region_is_unbounded() -> None:
    """The unsaturated LQR brings back every wrapped error: no sampled state fails up to the
    level where the ellipsoid reaches an angle error of pi."""
    roa = pendulum.region_of_attraction(
        "pendulum", **{**SETTINGS, "tau_max": np.inf}, samples=480, levels=6, validation_samples=200
    )
    assert not roa.bounded and roa.rho_fail == math.inf and roa.resolution == math.inf
    assert roa.rho == pytest.approx(roa.rho_range[1]) and roa.tau_max is None
    assert roa.rho == pytest.approx(math.pi**2 / np.linalg.inv(roa.S)[0, 0])
    assert roa.validation_failures == 0 and np.isnan(roa.failing_state).all()


def test_the_estimate_is_deterministic_by_seed() -> None:
    runs = [
        pendulum.region_of_attraction(
            "pendulum", **SETTINGS, samples=480, levels=6, validation_samples=100, seed=s
        )
        for s in (7, 7, 8)
    ]
    a, b, c = runs
    assert (a.rho, a.rho_fail, a.validation_failures) == (b.rho, b.rho_fail, b.validation_failures)
    assert np.array_equal(a.failing_state, b.failing_state) and np.array_equal(a.levels, b.levels)
    assert not np.array_equal(a.failing_state, c.failing_state)
    assert a.seed == 7 and c.seed == 8


def test_repr_is_compact_and_to_dict_is_json_ready(roa: RegionOfAttraction) -> None:
    import json

    text = repr(roa)
    assert len(text) <= 200 and text.startswith("RegionOfAttraction(model='pendulum', rho=")
    data = json.loads(json.dumps(roa.to_dict(), allow_nan=False))
    assert data["rho"] == roa.rho and data["validation_failures"] == 0


def test_the_progress_covers_the_whole_estimate() -> None:
    reports: list[tuple[int, int]] = []
    pendulum.region_of_attraction(
        "pendulum",
        **{**SETTINGS, "t_final": 1.0},
        samples=240,
        levels=6,
        validation_samples=60,
        progress=lambda done, total: reports.append((done, total)),
    )
    assert reports and all(done <= total for done, total in reports)
    assert reports[-1][0] == reports[-1][1]  # the last batch ends the whole count


@pytest.fixture(scope="module")
def basin() -> BasinSlice:
    return pendulum.basin_slice(
        "pendulum", **SETTINGS, axes=("theta", "dtheta"), grid=(81, 41), span=((-1.0, 1.0), (-8.0, 8.0))
    )


def test_the_basin_slice_has_the_known_boundary_at_rest(basin: BasinSlice, roa: RegionOfAttraction) -> None:
    assert basin.converged.shape == (41, 81) and basin.axis_names == ("theta", "dtheta")
    at_rest = basin.converged[20]  # dtheta = 0
    assert basin.y_values[20] == pytest.approx(0.0)
    offsets = basin.x_values - math.pi
    spacing = offsets[1] - offsets[0]
    caught = np.abs(offsets[at_rest])
    missed = np.abs(offsets[~at_rest])
    # converged exactly within asin(tau / mgL), to the grid's spacing
    assert caught.max() <= STATIC_LIMIT and caught.max() > STATIC_LIMIT - spacing
    assert missed.min() > STATIC_LIMIT - 1e-12
    # the estimate is conservative on the slice too: every grid state inside the ellipse converged
    X, Y = np.meshgrid(basin.x_values, basin.y_values)
    inside = roa.level(np.stack([X, Y], axis=-1)) < roa.rho
    assert inside.any() and basin.converged[inside].all()
    assert len(repr(basin)) <= 200


def test_the_slice_ellipse_is_the_cut_of_the_level_set() -> None:
    S = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    curve = slice_ellipse(S, (0, 2), 1.5)
    e = np.zeros((len(curve), 3))
    e[:, 0], e[:, 2] = curve[:, 0], curve[:, 1]
    assert np.allclose(np.einsum("ni,ij,nj->n", e, S, e), 1.5, rtol=1e-12)


def test_the_figure_draws_the_basin_and_the_ellipse(
    basin: BasinSlice, roa: RegionOfAttraction, tmp_path: Path
) -> None:
    fig = figures.roa_figure(basin, roa)
    path = figures.save(fig, tmp_path / "roa.png")
    width, height = png_size(path)
    assert width > 500 and height > 400
    ax = fig.axes[0]
    assert ax.get_xlabel() == "theta [rad]" and ax.get_ylabel() == "dtheta [rad/s]"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(label.startswith("V = ρ") for label in labels) and "not converged" in labels


def test_the_figure_refuses_an_estimate_of_another_design(basin: BasinSlice) -> None:
    other = pendulum.region_of_attraction(
        "pendulum", **{**SETTINGS, "Q": [1.0, 1.0]}, samples=48, levels=4, validation_samples=10
    )
    with pytest.raises(ValueError, match="roa must be of the slice's model"):
        figures.roa_figure(basin, other)
    with pytest.raises(ValueError, match="slice must be a BasinSlice"):
        figures.roa_figure(other, other)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ax must be a matplotlib Axes"):
        figures.roa_figure(basin, ax="left")  # type: ignore[arg-type]


def test_rho_feeds_the_swing_up_switch() -> None:
    """The estimate's rho is the switch of swingup_controller: at the same design its S is the
    estimate's, and a state inside the ellipsoid hands over to the LQR at once."""
    acrobot = pendulum.mechanism("acrobot")
    Q, R = (10.0, 10.0, 1.0, 1.0), 100.0
    roa = pendulum.region_of_attraction(
        acrobot,
        Q=np.diag(Q),
        R=R,
        params=MODEL_1_1,
        samples=480,
        levels=6,
        validation_samples=50,
        t_final=5.0,
    )
    goal = np.array([math.pi, 0.0, 0.0, 0.0])
    # a trajectory that already sits at the goal: the controller's tables are cheap to make
    still = SwingUpTrajectory(
        model="acrobot",
        t=np.array([0.0, 1.0]),
        x=np.tile(goal, (2, 1)),
        u=np.zeros((2, 1)),
        params=acrobot.params(MODEL_1_1),
        cost=0.0,
        iterations=0,
        seconds=0.0,
        substeps=1,
    )
    c = pendulum.swingup_controller("acrobot", trajectory=still, Q=Q, R=R, rho=roa.rho)
    assert np.allclose(c.S_eq, roa.S, rtol=1e-9) and c.rho == roa.rho
    e = state_difference(roa.failing_state, goal, 2) * math.sqrt(0.9 * roa.rho / roa.rho_fail)
    c.reset()
    u = c(0.0, goal + e)
    assert c.mode == "lqr" and np.allclose(u, np.clip(-roa.K @ e, -6.0, 6.0))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"samples": 0}, "samples must be >= 1"),
        ({"samples": 5}, "samples must be >= 2 levels"),
        ({"levels": 1}, "levels must be >= 2"),
        ({"validation_samples": 1.5}, "validation_samples must be an integer"),
        ({"tolerance": -1.0}, "tolerance must be > 0"),
        ({"rho_range": (1.0, 0.5)}, "rho_range must be"),
        ({"rho_range": (0.0, 1.0)}, "rho_range must be .* 0 < low"),
        ({"rho_range": (100.0, 1000.0)}, "rho_range: a state at the lowest level"),
        ({"tau_max": -1.0}, "tau_max must be > 0"),
        ({"tau_max": [1.0, 2.0]}, r"tau_max must be a scalar or \(1,\)"),
        ({"tau_max": "big"}, "tau_max must be a number"),
        ({"seed": -1}, "seed must be in"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"x_eq": [1.0, 0.0]}, r"tau_max = \[0.1\] cannot hold x_eq"),
        ({"x_eq": [math.pi, 1.0]}, "x_eq must be at rest"),
        ({"x_eq": [math.pi, 0.0, 0.0]}, "x_eq"),
        ({"t_final": 0.0}, "t_final must be > 0"),
        ({"dt": -1e-3}, "dt must be > 0"),
        ({"progress": 3}, "progress must be callable"),
    ],
)
def test_bad_inputs_are_refused_naming_the_argument(change: dict[str, Any], message: str) -> None:
    settings = {**SETTINGS, "samples": 48, "levels": 4, "validation_samples": 10, **change}
    with pytest.raises(ValueError, match=message):
        pendulum.region_of_attraction("pendulum", **settings)  # type: ignore[arg-type]


def test_a_bad_model_is_refused() -> None:
    with pytest.raises(ValueError, match="model must be a model name or a Mechanism"):
        pendulum.region_of_attraction(3, Q=1.0, R=1.0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"axes": (0, 0)}, "two different coordinates"),
        ({"axes": ("theta", "omega")}, "has no state 'omega'"),
        ({"axes": (0, 5)}, r"axes\[1\] must be a state index"),
        ({"axes": "theta"}, "axes must be two state coordinates"),
        ({"grid": (1, 5)}, "grid must have >= 2 points"),
        ({"grid": (5, 5000)}, r"grid\[1\] must be <= 2048"),
        ({"span": (-1.0, 1.0)}, "span must be"),
        ({"span": ((1.0, -1.0), (0.0, 1.0))}, r"span\[0\] must be \(low, high\)"),
    ],
)
def test_bad_slices_are_refused(change: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        pendulum.basin_slice("pendulum", **{**SETTINGS, "grid": (3, 3), **change})  # type: ignore[arg-type]


def test_the_default_range_extends_down_when_its_lowest_level_fails() -> None:
    """A horizon too short for the tolerance: the lowest levels fail until the states start
    within the tolerance; the ladder is rerun 10^3 lower each time, and its runs are counted."""
    settings = {**SETTINGS, "t_final": 0.005, "tolerance": 1e-6}
    first = pendulum.region_of_attraction("pendulum", **settings, samples=96, levels=6, validation_samples=20)
    default_low = pendulum.region_of_attraction(
        "pendulum", **SETTINGS, samples=96, levels=6, validation_samples=20
    ).rho_range[0]
    assert first.rho_range[0] == pytest.approx(default_low * 1e-6, rel=1e-12)
    assert first.samples == 96 + 2 * 8 * 6  # two more explore ladders of 8 directions x 6 levels
    assert first.rho < first.rho_fail <= default_low * 1e-3
