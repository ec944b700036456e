"""simulate(): RK4 on the generated C against an independent high-accuracy integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import paper_formulas as paper
import pendulum
from pendulum import Controller, PendulumParams


def closed_loop_rhs(K, plant, ctrl):
    """The paper's closed loop typed by hand: eq. (7) driven by eq. (12) with eq. (17)."""

    def rhs(t, x):
        theta_d, dtheta_d, ddtheta_d = paper.paper_reference(t)
        v = paper.outer_law_eq17(x[0], x[1], theta_d, dtheta_d, ddtheta_d, *K)
        tau = paper.computed_torque_eq12(x[0], x[1], v, *ctrl)
        f = paper.drift_eq7(x[0], x[1], *plant)
        return f + paper.input_field_eq7(plant[0], plant[1]) * tau

    return rhs


def dop853(K, plant, ctrl, x0, t_eval):
    sol = solve_ivp(
        closed_loop_rhs(K, plant, ctrl),
        (0.0, t_eval[-1]),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t_eval,
    )
    assert sol.success
    return sol.y


@pytest.mark.parametrize(("weights", "x0"), [((20, 20, 1), (0.0, 0.0)), ((5, 5, 10), (0.4, -1.0))])
def test_rk4_matches_dop853_to_1e_9_over_10_s(weights, x0):
    controller = Controller.lq(*weights)
    result = pendulum.simulate(controller, x0=x0, t_final=10.0, dt=1e-3)
    p = PendulumParams().as_array()
    reference = dop853(controller.K, p, p, list(x0), result.t[::100])
    assert np.abs(result.theta[::100] - reference[0]).max() <= 1e-9
    assert np.abs(result.dtheta[::100] - reference[1]).max() <= 1e-8


def test_rk4_with_a_mismatched_controller_model_matches_dop853():
    plant = PendulumParams(m=0.12, L=0.14, b=8e-3)
    controller = Controller.lq(20, 20, 1)  # believes the paper's values
    result = pendulum.simulate(controller, plant=plant, t_final=10.0, dt=1e-3)
    reference = dop853(
        controller.K, plant.as_array(), controller.params.as_array(), [0.0, 0.0], result.t[::100]
    )
    assert np.abs(result.theta[::100] - reference[0]).max() <= 1e-9


def test_recorded_columns_and_metrics_are_consistent():
    result = pendulum.simulate(t_final=10.0, dt=1e-3)
    assert result.t.shape == (10001,) and result.t[-1] == pytest.approx(10.0, abs=1e-12)
    theta_d, dtheta_d, ddtheta_d = paper.paper_reference(result.t)
    assert np.allclose(result.theta_d, theta_d, rtol=0, atol=1e-15)
    assert np.allclose(result.ddtheta_d, ddtheta_d, rtol=0, atol=1e-14)
    e = result.error
    assert e[0] == pytest.approx(0.1)
    # the time-integral rms by the trapezoid rule on the step grid
    assert result.rms_error == pytest.approx(np.sqrt(np.trapezoid(e**2, result.t) / 10.0), rel=1e-12)
    assert result.max_abs_error_after == pytest.approx(np.abs(e[result.t >= 5.0]).max(), rel=1e-15)
    assert result.max_abs_torque == pytest.approx(np.abs(result.tau).max(), rel=1e-15)
    # the recorded torque is the tracking law at the recorded state (eq. 12, 17)
    K = pendulum.lq_gains(20, 20, 1)
    x = np.stack([result.theta, result.dtheta], axis=-1)
    x_ref = np.stack([result.theta_d, result.dtheta_d], axis=-1)
    expected = pendulum.model().tracking_control(x, x_ref, result.ddtheta_d, K)
    # the driver evaluates the same law from constants prepared once: equal to rounding
    assert np.abs(result.tau - expected).max() <= 1e-15


def test_record_every_keeps_the_last_sample():
    full = pendulum.simulate(t_final=1.0, dt=1e-3)
    sparse = pendulum.simulate(t_final=1.0, dt=1e-3, record_every=300)
    assert sparse.t.tolist() == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0])
    assert np.array_equal(sparse.theta, full.theta[[0, 300, 600, 900, 1000]])
    assert sparse.rms_error == full.rms_error  # metrics use every step


def test_sampled_data_converges_to_the_continuous_loop():
    continuous = pendulum.simulate(t_final=10.0, dt=1e-3)
    errors = []
    for period in (0.016, 0.008, 0.004, 0.002):
        held = pendulum.simulate(t_final=10.0, dt=1e-3, control_period=period)
        errors.append(np.abs(held.theta - continuous.theta).max())
    assert errors[-1] < 2e-3
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.7) & (ratios < 2.3)), ratios  # first order in the period, as a hold is


def test_sampled_torque_is_held_over_each_period():
    result = pendulum.simulate(t_final=1.0, dt=1e-3, control_period=0.01)
    tau = result.tau[:-1].reshape(100, 10)
    assert np.all(tau == tau[:, :1])
    assert np.all(np.diff(tau[:, 0]) != 0)
    # t_final = 1 s is a sampling instant: the controller samples there too
    assert result.tau[-1] != tau[-1, 0]


def test_the_last_sample_holds_when_t_final_is_between_samples():
    result = pendulum.simulate(t_final=1.0, dt=0.1, control_period=0.3)
    # samples at steps 0, 3, 6, 9; step 10 (t_final) still holds the sample of step 9
    assert result.tau[-1] == result.tau[-2] != result.tau[-3]
    assert result.max_abs_torque == np.abs(result.tau).max()


def test_callable_and_sampled_references_agree_with_the_sinusoid():
    sinusoid = pendulum.simulate(t_final=2.0, dt=1e-3)
    callable_ref = pendulum.CallableReference(lambda t: tuple(float(v) for v in paper.paper_reference(t)))
    by_callable = pendulum.simulate(reference=callable_ref, t_final=2.0, dt=1e-3)
    assert np.abs(by_callable.theta - sinusoid.theta).max() < 1e-14
    t = np.linspace(0, 2.0, 4001)
    sampled = pendulum.SampledReference(t, *paper.paper_reference(t))
    by_samples = pendulum.simulate(reference=sampled, t_final=2.0, dt=1e-3)
    assert np.abs(by_samples.theta - sinusoid.theta).max() < 1e-8


def test_general_sinusoid_reference():
    ref = pendulum.Sinusoid(amplitude=0.3, angular_frequency=2.0, phase=0.5, offset=0.2)
    start = (0.2 + 0.3 * math.cos(0.5), -0.3 * 2.0 * math.sin(0.5))
    result = pendulum.simulate(reference=ref, x0=start, t_final=10.0, dt=1e-3)
    assert result.theta_d[0] == pytest.approx(start[0], rel=1e-15)
    # started on the reference with an exact model, the error dynamics (eq. 18) keep e = 0
    assert np.abs(result.error).max() < 1e-12  # measured 1.4e-13: rounding, not truncation


def test_divergence_names_the_time():
    # a controller that believes the bob 20 % heavier leaves the loop unstable at rest (issue 7):
    # the state grows as exp(1.03 t) and leaves |theta| <= 1 rad after about 3 s
    heavy = Controller((4.47, 5.38), PendulumParams(m=0.12))
    with pytest.raises(pendulum.SimulationDiverged, match=r"diverged at t = [0-9.]+ s") as info:
        pendulum.simulate(heavy, t_final=10.0, dt=1e-3, divergence_bound=1.0)
    assert 2.0 < info.value.time < 5.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, "dt must be > 0"),
        ({"dt": -1e-3}, "dt must be > 0"),
        ({"dt": math.nan}, "dt must be finite"),
        ({"t_final": 0.0}, "t_final must be > 0"),
        ({"t_final": math.inf}, "t_final must be finite"),
        ({"t_final": 1.0, "dt": 2.0}, "dt must be <= t_final"),
        ({"t_final": 1.0005, "dt": 1e-3}, "t_final must be a whole multiple of dt"),
        ({"x0": (0.0,)}, r"x0 must be \[theta, dtheta\]"),
        ({"x0": (0.0, math.nan)}, "x0 must be finite"),
        ({"control_period": 0.0015}, "control_period must be a whole multiple of dt"),
        ({"control_period": -0.01}, "control_period must be > 0"),
        ({"record_every": 0}, "record_every must be >= 1"),
        ({"metric_after": 20.0}, r"metric_after must be in \[0, t_final\]"),
        ({"divergence_bound": 0.0}, "divergence_bound must be > 0"),
        ({"plant": (0.1, 0.15, 9.81, 0.005)}, "plant must be a PendulumParams"),
        ({"reference": 3.0}, "reference must be a Sinusoid"),
        ({"record_every": None}, "record_every must be an integer"),
        ({"control_period": 20.0}, r"control_period must be <= t_final"),
        ({"controller": np.array([4.0, 5.0])}, "controller must be a pendulum.Controller"),
    ],
)
def test_simulate_validates_its_inputs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        pendulum.simulate(**kwargs)


def test_result_exports(tmp_path):
    result = pendulum.simulate(t_final=0.01, dt=1e-3)
    path = tmp_path / "run.csv"
    result.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == "t,theta,dtheta,tau,theta_d,dtheta_d,ddtheta_d,error,error_rate"
    assert len(lines) == 12
    data = result.to_dict()
    assert data["info"]["K"] == pytest.approx([4.47213595499958, 5.379988])
    assert len(data["theta"]) == 11
