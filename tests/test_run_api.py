"""One run API (issue 15, item 2): the paper's names over Mechanism("pendulum"), one Scenario of
run settings, one spelling per concept (K=, controller=, control=), one result type."""

from __future__ import annotations

import ast
import csv
import io
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import pendulum
from pendulum.core.results import Trajectory

CORE = Path(pendulum.__file__).parent / "core"
SHORT = dict(t_final=0.5, dt=1e-3)


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_the_core_never_imports_the_paper_layer() -> None:
    """Not even inside a function: core/batch.py, mechanism.py and reference.py used to."""
    offenders = {
        path.name: sorted(m for m in _imports(path) if m.startswith(("pendulum.paper", "pendulum.studies")))
        for path in CORE.glob("*.py")
    }
    assert {name: mods for name, mods in offenders.items() if mods} == {}


# ---------------------------------------------------------------- the paper layer is the mechanism's


def test_paper_simulate_is_the_mechanisms_run_bit_for_bit() -> None:
    controller = pendulum.Controller.lq(20, 20, 1)
    paper = pendulum.simulate(controller, x0=[0.2, -0.1], **SHORT)
    run = pendulum.mechanism("pendulum").simulate([0.2, -0.1], K=controller.gains[np.newaxis], **SHORT)
    assert np.array_equal(paper.theta, run.q[:, 0]) and np.array_equal(paper.tau, run.tau[:, 0])
    assert paper.rms_error == run.rms_error and paper.metric_after == run.metric_after
    assert paper.info["K"] == list(controller.K) and run.info["K"] == [list(controller.K)]


def test_the_mechanism_takes_a_tabulated_reference_for_one_coordinate() -> None:
    t = np.linspace(0.0, 1.0, 101)
    sampled = pendulum.SampledReference(t, 0.1 * np.sin(t))
    paper = pendulum.simulate(reference=sampled, **SHORT)
    run = pendulum.mechanism("pendulum").simulate(
        K=pendulum.Controller.lq(20, 20, 1).gains[np.newaxis], reference=sampled, **SHORT
    )
    assert np.array_equal(paper.theta, run.q[:, 0]) and np.array_equal(paper.theta_d, run.q_d[:, 0])
    batch = pendulum.mechanism("pendulum").simulate_batch(K=[[20.0, 10.0]], reference=sampled, n=3, **SHORT)
    assert len(batch) == 3 and np.all(np.isfinite(batch.rms_error))
    arm = pendulum.mechanism("arm2")
    with pytest.raises(ValueError, match="a tabulated reference .* is for a one-coordinate model"):
        arm.simulate(K=arm.lq_gains(20, 20, 1), reference=sampled, **SHORT)


# ---------------------------------------------------------------- one options object


def test_a_scenario_is_the_keywords_and_keywords_override_it() -> None:
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1)
    x0 = [0.1, -0.2, 0.0, 0.3]
    scenario = pendulum.Scenario(t_final=0.5, dt=1e-3, x0=x0, tau_max=5.0, record_every=10)
    by_scenario = arm.simulate(scenario, K=K)
    by_keywords = arm.simulate(x0, K=K, t_final=0.5, dt=1e-3, tau_max=5.0, record_every=10)
    assert np.array_equal(by_scenario.q, by_keywords.q) and by_scenario.t.size == 51
    longer = arm.simulate(scenario, K=K, t_final=1.0)  # a keyword over the scenario's
    assert longer.t[-1] == 1.0 and scenario.t_final == 0.5  # the scenario is not changed
    batch = arm.simulate_batch(scenario, K=K, n=2)
    assert np.array_equal(batch.trajectories[0], batch.trajectories[1])
    assert np.array_equal(batch.final_state[0], by_scenario.q[-1].tolist() + by_scenario.dq[-1].tolist())
    paper = pendulum.simulate(scenario=pendulum.Scenario(**SHORT, x0=[0.1, 0.0]))
    assert np.array_equal(paper.theta, pendulum.simulate(x0=[0.1, 0.0], **SHORT).theta)
    assert len(pendulum.simulate_batch(pendulum.Scenario(**SHORT), K=[20.0, 10.0], n=4)) == 4


def test_x0_given_first_goes_with_a_scenario_keyword_and_a_scenario_given_first_is_taken() -> None:
    arm = pendulum.mechanism("arm2")
    K = arm.lq_gains(20, 20, 1)
    x0 = [0.1, -0.2, 0.0, 0.3]
    scenario = pendulum.Scenario(t_final=0.2, record_every=10)
    first = arm.simulate(x0, K=K, scenario=scenario)  # was: multiple values for 'scenario'
    assert np.array_equal(first.q, arm.simulate(scenario.with_(x0=x0), K=K).q)
    batch = arm.simulate_batch(np.array([x0, x0]), K=K, scenario=scenario)
    assert np.array_equal(batch.final_state[0], first.q[-1].tolist() + first.dq[-1].tolist())
    with pytest.raises(TypeError, match="scenario given twice"):
        arm.simulate(scenario, K=K, scenario=scenario)
    with pytest.raises(TypeError, match="x0 given twice"):
        arm.simulate(x0, K=K, x0=x0)
    paper = pendulum.Scenario(**SHORT, x0=[0.1, 0.0])
    # was: "controller must be a pendulum.Controller ..."
    assert np.array_equal(pendulum.simulate(paper).theta, pendulum.simulate(scenario=paper).theta)
    rows = pendulum.simulate_batch(np.zeros((3, 2)), K=[20.0, 10.0], scenario=pendulum.Scenario(**SHORT))
    assert len(rows) == 3


def test_a_scenario_repr_is_compact_and_shows_what_differs_from_the_defaults() -> None:
    assert repr(pendulum.Scenario()) == "Scenario()"
    assert repr(pendulum.Scenario(t_final=2.0, x0=[0.1, 0.0])) == "Scenario(t_final=2.0, x0=[0.1, 0.0])"
    big = pendulum.Scenario(x0=np.zeros((10**5, 4)), tau_max=np.ones((10**5, 2)), pulses=np.zeros((9, 4)))
    text = repr(big)
    assert len(text) <= 200 and "x0=array(100000, 4)" in text  # was ~1,400 characters


def test_an_unknown_setting_is_a_type_error_naming_it() -> None:
    arm = pendulum.mechanism("arm2")
    with pytest.raises(TypeError, match="'t_finale'"):
        arm.simulate(K=arm.lq_gains(20, 20, 1), t_finale=1.0)
    with pytest.raises(TypeError, match="'dtt'"):
        pendulum.simulate(dtt=1e-3)
    with pytest.raises(TypeError, match="'thread'"):
        pendulum.simulate_batch(K=[20.0, 10.0], thread=2)
    with pytest.raises(TypeError, match="'nope'"):
        pendulum.Scenario().with_(nope=1)
    with pytest.raises(ValueError, match="threads, client and chunk_size are for simulate_batch"):
        arm.simulate(K=arm.lq_gains(20, 20, 1), threads=2)


# ---------------------------------------------------------------- one spelling per concept


def test_K_is_accepted_by_the_paper_simulate() -> None:
    controller = pendulum.Controller.lq(20, 20, 1)
    by_K = pendulum.simulate(K=controller.K, **SHORT)
    assert np.array_equal(by_K.theta, pendulum.simulate(controller, **SHORT).theta)
    model = pendulum.PendulumParams(m=0.12)
    mismatched = pendulum.simulate(model, K=controller.K, **SHORT)  # controller= is its model
    assert np.array_equal(
        mismatched.theta, pendulum.simulate(pendulum.Controller(controller.K, model), **SHORT).theta
    )
    assert mismatched.info["controller_params"]["m"] == 0.12
    with pytest.raises(ValueError, match="give the gains once"):
        pendulum.simulate(controller, K=controller.K, **SHORT)


def test_a_python_control_is_control_and_the_positional_callable_is_deprecated() -> None:
    def zero(t: float, x: np.ndarray, x_ref: np.ndarray, a_ref: np.ndarray) -> float:
        return 0.0

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = pendulum.simulate(control=zero, **SHORT)
    with pytest.warns(DeprecationWarning, match="control="):
        old = pendulum.simulate(zero, **SHORT)
    assert np.array_equal(new.theta, old.theta) and new.info["control"] == "user"


def test_a_state_feedback_law_is_control_and_controller_equals_it_is_deprecated() -> None:
    pendubot = pendulum.mechanism("pendubot")
    x_eq = np.array([math.pi, 0.0, 0.0, 0.0])
    K, _, _ = pendubot.lqr(np.diag([10.0, 10.0, 1.0, 1.0]), np.array([[1.0]]), x_eq=x_eq)
    law = pendulum.LQRController(K, x_eq)
    x0 = x_eq + [0.02, 0.0, 0.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = pendubot.simulate_batch(x0, control=law, t_final=0.2, dt=2e-3, record_every=10)
        one = pendubot.simulate(x0, control=law, t_final=0.2, dt=2e-3)
    with pytest.warns(DeprecationWarning, match="control="):
        old = pendubot.simulate_batch(x0, controller=law, t_final=0.2, dt=2e-3, record_every=10)
    assert np.array_equal(new.trajectories, old.trajectories)
    assert np.array_equal(one.q[::10], new.trajectories[0][:, :2]) and one.info["control"] == "state feedback"


# ---------------------------------------------------------------- one result type


@pytest.mark.parametrize("name", pendulum.mechanisms())
def test_every_models_trajectory_has_a_compact_repr(name: str) -> None:
    mech = pendulum.mechanism(name)
    if mech.unactuated_joints:
        run = mech.simulate(torque=lambda t: np.zeros(len(mech.input_names)), t_final=0.2, dt=1e-3)
    else:
        run = mech.simulate(K=mech.lq_gains(20, 20, 1), t_final=0.2, dt=1e-3)
    text = repr(run)
    assert len(text) <= 200 and text.startswith(f"Trajectory(model={name!r}, samples=201")
    assert isinstance(run, Trajectory) and run.q.shape == (201, mech.dof) and run.dq is run.qd
    batch = mech.simulate_batch(
        K=None if mech.unactuated_joints else mech.lq_gains(20, 20, 1),
        torque=(lambda t: np.zeros(len(mech.input_names))) if mech.unactuated_joints else None,
        n=1000,
        t_final=0.01,
        dt=1e-3,
    )
    assert len(repr(batch)) <= 200 and repr(batch).startswith("BatchResult(trajectories=1000")


def test_the_paper_result_is_a_trajectory_with_its_names_as_aliases() -> None:
    result = pendulum.simulate(**SHORT)
    assert isinstance(result, Trajectory) and len(repr(result)) <= 200
    assert repr(result).startswith("SimulationResult(model='pendulum', samples=501, t=0..0.5 s")
    assert result.theta is result.q and result.dtheta is result.dq and result.omega is result.dq
    assert result.theta_d is result.q_d and result.dtheta_d is result.dq_d is result.qd_d
    assert result.ddtheta_d is result.ddq_d is result.qdd_d and result.theta.ndim == 1


def _read_csv(text: str) -> dict[str, np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    return {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in enumerate(rows[0])}


def test_arm2_and_pendulum_round_trip_through_csv_and_dict(tmp_path: Path) -> None:
    arm = pendulum.mechanism("arm2")
    run = arm.simulate([0.1, 0.0, 0.0, 0.2], K=arm.lq_gains(20, 20, 1), record_every=7, **SHORT)
    path = tmp_path / "arm2.csv"
    run.to_csv(path)
    table = _read_csv(path.read_text())
    assert list(table)[:5] == ["t", "q_1", "q_2", "dq_1", "dq_2"] and "tau_2" in table and "e_2" in table
    assert np.array_equal(table["q_2"], run.q[:, 1]) and np.array_equal(table["e_1"], run.error[:, 0])
    data = json.loads(json.dumps(run.to_dict()))
    assert data["model"] == "arm2" and data["rms_error"] == run.rms_error == run.metrics["rms_error"]
    assert np.array_equal(data["dq_d_2"], run.dq_d[:, 1]) and data["info"]["K"] == run.info["K"]
    paper = pendulum.simulate(record_every=7, **SHORT)
    stream = io.StringIO()
    paper.to_csv(stream)
    table = _read_csv(stream.getvalue())
    assert list(table) == [
        "t",
        "theta",
        "dtheta",
        "tau",
        "theta_d",
        "dtheta_d",
        "ddtheta_d",
        "error",
        "error_rate",
    ]
    assert np.array_equal(table["theta"], paper.theta)
    data = json.loads(json.dumps(paper.to_dict()))
    assert np.array_equal(data["tau"], paper.tau) and data["info"]["control"] == "lq" and "model" not in data
    batch = arm.simulate_batch(K=arm.lq_gains(20, 20, 1), n=3, record_every=100, **SHORT)
    data = json.loads(json.dumps(batch.to_dict(records=True)))
    assert np.array_equal(data["final_state"], batch.final_state) and len(data["trajectories"]) == 3


def test_a_trajectory_gives_its_state_as_one_array() -> None:
    # the state-feedback laws and the benchmark read x = [q, dq]; a wrong column order would pass q twice
    run = pendulum.mechanism("arm2").simulate(
        np.array([0.1, -0.2, 0.3, 0.4]), K=[[20.0, 9.0]] * 2, t_final=0.01
    )
    assert run.x.shape == (len(run.t), 4)
    np.testing.assert_array_equal(run.x[:, :2], run.q)
    np.testing.assert_array_equal(run.x[:, 2:], run.dq)
    np.testing.assert_array_equal(run.x[0], [0.1, -0.2, 0.3, 0.4])
