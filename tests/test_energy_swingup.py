"""Collocated PFL (derive/designs/collocated_pfl.py) on the rig's acrobot and pendubot, and the
energy-based swing-up over it (pendulum/studies/energy_swingup.py).

The identity qdd_a = v is checked on both generated backends against the generated forward
dynamics; the torque against the PFL formula typed here from the rig's published M and h
(rigs/double_pendulum/README.md), independently of derive/; the energy law's closed loop for what
it is designed to do (Ẽ to 0), and the swing-up on the leaderboard's model 1.1 within its 10 s
and 6 N m.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import pendulum
from derive.analysis import DerivationError
from derive.designs import REGISTRY
from derive.designs.collocated_pfl import COLLOCATED_PFL
from derive.euler_lagrange import Dynamics
from derive.models.double_pendulum import rig_model
from pendulum.studies.benchmark_scores import MODEL_1_1, performance
from pendulum.studies.swing_up import joint_torques, simulate_controller
from tests.rig_reference import MODEL_1_0

RIGS = ("acrobot", "pendubot")
DRIVEN = {"acrobot": 1, "pendubot": 0}  # the index of the joint the motor drives


def _states(run: pendulum.Trajectory) -> np.ndarray:
    """The run's states [q, qd] per sample (simulate_controller records q and dq)."""
    return np.concatenate([run.q, run.dq], axis=1)


def _random_points(seed: int, count: int = 50) -> tuple[np.ndarray, np.ndarray, list[dict[str, float]]]:
    """States over every angle and brisk rates, commanded accelerations, and parameter sets around
    the identified ones (each scaled by 0.7 .. 1.3)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-math.pi, math.pi, (count, 2)), rng.uniform(-8.0, 8.0, (count, 2))])
    v = rng.uniform(-50.0, 50.0, (count, 1))
    params = [{k: val * rng.uniform(0.7, 1.3) for k, val in MODEL_1_0.items()} for _ in range(count)]
    return x, v, params


def _pfl_by_hand(name: str, x: np.ndarray, v: float, p: dict[str, float]) -> float:
    """tau = (M_aa - M_au M_ua / M_uu) v + h_a - M_au h_u / M_uu from the makers' hand model:
    M q'' + C q' - G + F = B tau (their G, the negative gradient of the potential)."""
    q1, q2, dq1, dq2 = x
    m1, m2, l1, r1, r2, I1, I2 = (p[k] for k in ("m1", "m2", "l1", "r1", "r2", "I1", "I2"))
    Ir, gr, g = p["Ir"], p["gr"], p["g"]
    c2, s2 = math.cos(q2), math.sin(q2)
    M11 = I1 + I2 + m2 * l1**2 + 2 * m2 * l1 * r2 * c2 + gr**2 * Ir + Ir
    M12 = I2 + m2 * l1 * r2 * c2 - gr * Ir
    M22 = I2 + gr**2 * Ir
    coriolis = (-2 * m2 * l1 * r2 * s2 * dq1 * dq2 - m2 * l1 * r2 * s2 * dq2**2, m2 * l1 * r2 * s2 * dq1**2)
    s1, s12 = math.sin(q1), math.sin(q1 + q2)
    their_g = (-m1 * g * r1 * s1 - m2 * g * (l1 * s1 + r2 * s12), -m2 * g * r2 * s12)
    friction = (
        p["b1"] * dq1 + p["cf1"] * math.atan(100 * dq1),
        p["b2"] * dq2 + p["cf2"] * math.atan(100 * dq2),
    )
    h1, h2 = (coriolis[i] - their_g[i] + friction[i] for i in range(2))
    if name == "acrobot":  # the elbow driven, the shoulder free
        return (M22 - M12 * M12 / M11) * v + h2 - M12 * h1 / M11
    return (M11 - M12 * M12 / M22) * v + h1 - M12 * h2 / M22


# ----------------------------------------------------------------------------- the derived design


def test_the_rig_s_underactuated_models_declare_the_design():
    assert "collocated_pfl" in REGISTRY
    assert rig_model("acrobot", (2,)).controller_designs == ("collocated_pfl",)
    assert rig_model("pendubot", (1,)).controller_designs == ("collocated_pfl",)


@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize("name", RIGS)
def test_pfl_torque_gives_the_commanded_acceleration(name, backend):
    """Forward dynamics under the generated PFL torque: qdd_a = v to 1e-12 relative, and qdd as
    ``pfl_acceleration`` states it; the torque equals the hand formula."""
    mech = pendulum.mechanism(name, backend)
    x, v, params = _random_points(17)
    a = DRIVEN[name]
    for xi, vi, pi_ in zip(x, v, params):
        p = mech.params(pi_)
        tau = mech._eval("pfl_torque", xi, vi, p)[0].reshape(1)
        qdd = mech.forward_dynamics(xi[:2], xi[2:], tau, params=pi_)
        stated = mech._eval("pfl_acceleration", xi, vi, p)[0].reshape(2)
        scale = max(1.0, abs(vi[0]))
        assert abs(qdd[a] - vi[0]) <= 1e-12 * scale
        assert np.allclose(qdd, stated, rtol=1e-12, atol=1e-12 * scale)
        by_hand = _pfl_by_hand(name, xi, float(vi[0]), pi_)
        assert tau[0] == pytest.approx(by_hand, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", RIGS)
def test_goal_energy_is_the_upright_potential(name):
    mech = pendulum.mechanism(name)
    p = MODEL_1_0
    expected = 2 * p["g"] * (p["m1"] * p["r1"] + p["m2"] * (p["l1"] + p["r2"]))
    assert mech._eval("goal_energy", mech.params(p))[0][0] == pytest.approx(expected, rel=1e-14)
    upright = mech.energy([math.pi, 0.0], [0.0, 0.0], params=p)
    assert np.ravel(upright)[-1] == pytest.approx(expected, rel=1e-12)


def test_the_design_refuses_a_fully_actuated_model():
    with pytest.raises(
        DerivationError, match="double_pendulum: collocated PFL needs two coordinates, one motor"
    ):
        COLLOCATED_PFL.check(rig_model("double_pendulum", (1, 2)))
    with pytest.raises(ValueError, match="model: the energy swing-up needs two joints, one of them free"):
        pendulum.energy_swingup_controller("double_pendulum")


def _toy_acrobot(mass_11: sp.Expr) -> Dynamics:
    """The acrobot's shape with a given M_11 (the free joint's inertia), built directly."""
    model = rig_model("acrobot", (2,))
    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2", real=True)
    c = sp.Symbol("c", positive=True)
    return Dynamics(
        model=model,
        velocities=(),
        kinetic=sp.S.Zero,
        potential=sp.S.Zero,
        lagrangian=sp.S.Zero,
        mass_matrix=sp.Matrix([[mass_11, c], [c, 2 * c]]),
        coriolis=sp.zeros(2, 1),
        gravity=sp.Matrix([sp.sin(q1), 0]),
        friction=sp.zeros(2, 1),
        input_map=sp.Matrix([0, 1]),
        state=sp.Matrix([q1, q2, dq1, dq2]),
        inputs=sp.Matrix([sp.Symbol("tau2", real=True)]),
        drift=None,
        input_field=None,
    )


def test_the_design_refuses_a_free_joint_of_unproven_inertia():
    """a - b cos(q2) may vanish for positive a, b: its row cannot be solved for qdd_1."""
    a, b = sp.symbols("a b", positive=True)
    with pytest.raises(DerivationError, match="M_uu of the free joint q1 is not provably positive"):
        COLLOCATED_PFL.derive(_toy_acrobot(a - b * sp.cos(sp.Symbol("q2", real=True))))


# ----------------------------------------------------------------------------- the energy law


def test_the_controller_refuses_bad_gains():
    with pytest.raises(ValueError, match="rho must be > 0"):
        pendulum.energy_swingup_controller("acrobot", rho=0.0)
    with pytest.raises(ValueError, match="kd must be >= 0"):
        pendulum.energy_swingup_controller("acrobot", kd=-1.0)
    with pytest.raises(ValueError, match="pump must be 'driven' or 'free'"):
        pendulum.energy_swingup_controller("pendubot", pump="both")


@pytest.mark.parametrize("name", RIGS)
def test_the_energy_law_drives_the_energy_error_to_zero(name):
    """The property the law is designed for, along the swing-up while it is active (model 1.1,
    6 N m): |Ẽ| falls from E_goal at rest, its mean over each third of the phase smaller than over
    the one before, to under a tenth of E_goal when the LQR takes over (measured: acrobot
    6.6, 1.5, 0.86 J and 0.24 J at the switch; pendubot 2.9, 0.65, 0.11 J and 0.06 J; E_goal 7.65 J)."""
    params = {**pendulum.mechanism(name).defaults, **MODEL_1_1}
    c = pendulum.energy_swingup_controller(name, params=params)
    run = simulate_controller(name, c, t_final=1.6, params=params)
    assert c.switched_at is not None
    active = run.t <= c.switched_at
    error = np.abs([c.energy_error(x) for x in _states(run)[active]])
    t = run.t[active]
    assert error[0] == pytest.approx(c.goal_energy, rel=1e-12)
    thirds = [
        np.mean(error[(t >= c.switched_at * k / 3) & (t < c.switched_at * (k + 1) / 3)]) for k in range(3)
    ]
    assert thirds[0] > thirds[1] > thirds[2]
    assert error[-1] < 0.1 * c.goal_energy


@pytest.mark.parametrize("name", RIGS)
def test_the_swing_up_reaches_the_top_of_model_1_1(name):
    """From hanging to upright within the benchmark's limit 6 N m, held by the LQR; the Python RK4
    loop and the run API's callable path agree."""
    params = {**pendulum.mechanism(name).defaults, **MODEL_1_1}
    c = pendulum.energy_swingup_controller(name, params=params)
    run = simulate_controller(name, c, t_final=4.0, params=params)
    assert c.mode == "lqr" and c.switched_at is not None and c.switched_at < 3.0
    assert np.max(np.abs(run.tau)) <= 6.0
    error = _states(run)[-1] - np.array([math.pi, 0.0, 0.0, 0.0])
    error[:2] = (error[:2] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(error)) < 1e-2
    c.reset()
    assert c.mode == "energy"
    traj = pendulum.mechanism(name).simulate(
        np.zeros(4), control=c, plant=params, control_period=0.002, dt=0.002, t_final=4.0
    )
    final = np.concatenate([traj.q[-1], traj.dq[-1]])
    assert np.max(np.abs(final - _states(run)[-1])) < 1e-11  # measured 6e-14


@pytest.mark.parametrize("name", RIGS)
def test_the_benchmark_run_succeeds_and_scores(name):
    """The leaderboard's run: 10 s from hanging, scored (the TVLQR swing-up: 0.687 / 0.691)."""
    params = {**pendulum.mechanism(name).defaults, **MODEL_1_1}
    c = pendulum.energy_swingup_controller(name, params=params)
    run = simulate_controller(name, c, t_final=10.0, params=params)
    score = performance(run.t, _states(run), joint_torques(name, run.tau), params["l1"], params["l2"])
    assert score.success and score.swingup_time < 3.0
    # measured: acrobot t_s 1.69 s, score 0.454; pendubot t_s 0.72 s, score 0.527 (the torque's
    # smoothness and the velocity cost take most of it)
    assert score.score == pytest.approx({"acrobot": 0.454, "pendubot": 0.527}[name], abs=0.005)


def test_the_metadata_lists_the_design_without_gains_or_reference():
    from pendulum._generated.acrobot import metadata

    assert metadata.CONTROLLER_DESIGNS == {
        "collocated_pfl": {
            "functions": ("pfl_torque", "pfl_acceleration", "goal_energy"),
            "gains": None,
            "reference": None,
        }
    }
