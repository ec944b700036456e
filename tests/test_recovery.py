"""The switched controller's third law: the energy-based swing-up through the generated PFL that
recovers a run the LQR has lost (V > rho_exit) or the TVLQR table has missed, in the C driver and
in the Python SwingUpController, with the same arithmetic; off, the two-law switch unchanged."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

import pendulum
from pendulum.core._saturation_noise import HeldPulses
from pendulum.core.state_feedback import EnergySwingUpLaw, LQRController, SwitchedController
from pendulum.studies import benchmark as bm
from pendulum.studies import benchmark_scores as bs
from pendulum.studies.energy_swingup import energy_swingup_controller
from pendulum.studies.swing_up import SwingUpController, simulate_controller, swingup_controller

DURATION = {"acrobot": 2.5, "pendubot": 2.0}
#: the recovery's gains these tests were measured with (the tuned defaults may move)
GAINS = {
    "acrobot": {
        "energy_kp": 14.49,
        "energy_kd": 8.0,
        "energy_ke": 172.3,
        "energy_pump_limit": 0.879,
        "energy_rho": 517.5,
        "rho_exit": 2498.0,
    },
    "pendubot": {
        "energy_kp": 27.62,
        "energy_kd": 5.703,
        "energy_ke": -16.0,
        "energy_pump_limit": 1.07,
        "energy_rho": 131.2,
        "rho_exit": 267.7,
    },
}


@functools.cache
def _trajectory(model: str):  # type: ignore[no-untyped-def]
    """A coarse swing-up (50 intervals, 2 RK4 sub-steps; < 1 s), once per model."""
    from pendulum.studies.trajopt import SwingUpCost, optimise_swingup

    cost = SwingUpCost(torque=1.0, velocity=0.3, smoothness=10.0)
    return optimise_swingup(
        model, duration=DURATION[model], intervals=50, substeps=2, params=bs.MODEL_1_1, cost=cost
    )


def _controller(model: str, **settings: object) -> SwingUpController:
    return swingup_controller(model, trajectory=_trajectory(model), params=bs.MODEL_1_1, **settings)  # type: ignore[arg-type]


def _c_run(
    model: str, law: object, limit: np.ndarray, x0: object, t_final: float, **settings: object
) -> pendulum.Trajectory:
    mech = pendulum.Mechanism(model)
    return mech.simulate(
        np.asarray(x0, dtype=np.float64),
        control=law,
        plant=bm.nominal_plant(mech),
        t_final=t_final,
        dt=bm.DT,
        control_period=bm.DT,
        tau_max=limit,
        record_every=1,
        **settings,
    )


def _modes(controller: SwingUpController, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The controller's torques on the given states, and the sequence of its modes."""
    controller.reset()
    torques, modes = [], []
    for tk, xk in zip(t, x):
        torques.append(controller(tk, xk))
        if not modes or modes[-1] != controller.mode:
            modes.append(controller.mode)
    return np.array(torques), modes


def test_the_python_recovery_is_the_drivers_arithmetic_to_the_bit() -> None:
    """A start the table cannot swing up (3 rad/s on the shoulder): the table ends outside the
    ellipsoid (energy law), the LQR catches it (V < energy_rho) and loses it (V > rho_exit)."""
    gains = {"energy_kp": 8.99, "energy_kd": 11.44, "energy_ke": 154.9, "energy_pump_limit": 1.2}
    controller = _controller("acrobot", recover=True, energy_rho=621.0, rho_exit=1638.0, **gains)
    x0 = [0.0, 0.0, 3.0, 0.0]
    c = _c_run("acrobot", controller.as_state_feedback(), controller.torque_limit, x0, 3.2)
    x = np.concatenate([c.q, c.dq], axis=1)
    torques, modes = _modes(controller, c.t, x)
    assert modes == ["tvlqr", "energy", "lqr", "energy"]  # every switch of the three laws
    # on the driver's states the object gives the driver's torques, every bit
    assert np.array_equal(torques, c.tau)
    controller.reset()
    python = simulate_controller("acrobot", controller, x0=x0, t_final=3.2, dt=bm.DT, params=bs.MODEL_1_1)
    # the runs: the driver's vector sin/cos (libmvec) differ from libm's by an ulp now and then,
    # grown to 1e-11 along this run, 1e-13 over its first second
    first = c.t <= 1.0
    assert np.max(np.abs(python.q[first] - c.q[first])) <= 1e-12
    assert np.max(np.abs(python.dq - c.dq)) <= 1e-9


def test_the_energy_swing_up_as_a_driver_law_is_the_python_one() -> None:
    """The pendubot's energy law from rest (no blend): the energy law, then the LQR; the same run."""
    controller = energy_swingup_controller("pendubot", params=bs.MODEL_1_1, blend=0.0)
    law = controller.as_state_feedback()
    assert law.swing_up is None and law.recover is not None
    c = _c_run("pendubot", law, controller.torque_limit, np.zeros(4), 2.0)
    controller.reset()
    x = np.concatenate([c.q, c.dq], axis=1)
    assert np.array_equal(np.array([controller(t, xk) for t, xk in zip(c.t, x)]), c.tau)
    assert controller.mode == "lqr" and 0.5 < controller.switched_at < 1.5  # measured 1.024 s
    controller.reset()
    python = simulate_controller("pendubot", controller, t_final=2.0, dt=bm.DT, params=bs.MODEL_1_1)
    # the plants differ by libmvec's ulps (the torques of one state are the same bits, above):
    # measured 3e-13 on the angles, 4e-12 on the velocities
    assert np.max(np.abs(python.q - c.q)) <= 1e-12
    for a, b in ((python.dq, c.dq), (python.tau, c.tau)):
        assert np.max(np.abs(a - b)) <= 1e-11


def test_a_recovery_never_taken_is_bitwise_the_two_law_run() -> None:
    """The nominal swing-up never leaves the LQR: with the recovery it is the same run, bit for
    bit, and so is the switch with recover=None (the driver's two-law path)."""
    plain = _controller("acrobot", recover=False)
    recovering = _controller("acrobot", recover=True, **GAINS["acrobot"])
    runs = [
        _c_run("acrobot", law, plain.torque_limit, np.zeros(4), bm.T_FINAL)
        for law in (plain.as_state_feedback(), recovering.as_state_feedback())
    ]
    assert plain.as_state_feedback().recover is None
    for name in ("q", "dq", "tau", "q_d"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name))
    assert bm.performance_of("acrobot", runs[0]).success


@pytest.mark.parametrize(("model", "joint", "amplitude"), [("acrobot", 0, 3.0), ("pendubot", 1, 4.0)])
def test_the_recovery_brings_the_rig_back_up_after_a_pulse(model: str, joint: int, amplitude: float) -> None:
    """A pulse at 4 s on the free joint knocks the rig out of the LQR's basin: without the
    recovery it never comes back, with it the rig is upright again by 7 s."""
    rows = np.array([[[4.0, 0.08, amplitude, float(joint)]]])
    finals = []
    for recover in (False, True):
        settings = {"recover": True, **GAINS[model]} if recover else {"recover": False}
        controller = _controller(model, **settings)
        mech = pendulum.Mechanism(model)
        batch = mech.simulate_batch(
            np.zeros((1, 4)),
            control=controller.as_state_feedback(),
            plant=bm.nominal_plant(mech),
            t_final=7.0,
            dt=bm.DT,
            control_period=bm.DT,
            tau_max=controller.torque_limit,
            pulses=HeldPulses(rows),
        )
        finals.append(batch.final_state[0])
    assert not bs.robust_success(finals[0]) and bs.robust_success(finals[1])


def _law(**changes: object) -> SwitchedController:
    mech = pendulum.Mechanism("acrobot")
    recover = EnergySwingUpLaw(
        params=mech.params(bs.MODEL_1_1), driven=1, kp=5.0, kd=5.0, ke=50.0, pump_rate=2, rho=10.0
    )
    recover = dataclasses.replace(recover, **{k: v for k, v in changes.items() if k != "rho_out"})
    K, S, _ = mech.lqr(np.eye(4), np.eye(1), x_eq=np.array([np.pi, 0, 0, 0]), params=bs.MODEL_1_1)
    return SwitchedController(
        swing_up=None,
        stabilise=LQRController(K=K, x_eq=[np.pi, 0, 0, 0]),
        S=S,
        rho=1.0,
        rho_out=changes.get("rho_out", 20.0),  # type: ignore[arg-type]
        recover=recover,
    )


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"kp": -1.0}, "recover.kp must be >= 0"),
        ({"pump_limit": 0.0}, "recover.pump_limit must be > 0"),
        ({"driven": 2}, "recover.driven must be an integer index 0 .. 1"),
        ({"pump_rate": True}, "recover.pump_rate must be an integer index"),
        ({"rho": 30.0}, r"recover.rho must be > 0 and <= rho_out = 20"),
        ({"params": np.ones(3)}, "recover.params must have 17 entries"),
        ({"ke": np.nan}, "recover.ke"),
    ],
)
def test_bad_energy_laws_are_refused_before_the_driver(changes: dict[str, object], message: str) -> None:
    mech = pendulum.Mechanism("acrobot")
    with pytest.raises(ValueError, match=message):
        mech.simulate(np.zeros(4), control=_law(**changes), t_final=0.1, dt=bm.DT)


def test_the_energy_law_is_refused_for_a_model_without_the_pfl() -> None:
    """arm2 (both joints driven) generated no collocated PFL: its driver has no energy law."""
    arm = pendulum.Mechanism("arm2")
    recover = EnergySwingUpLaw(params=arm.params(None), driven=1, kp=1.0, kd=1.0, ke=1.0, pump_rate=2)
    law = SwitchedController(
        swing_up=None,
        stabilise=LQRController(K=np.ones((2, 4)), x_eq=np.zeros(4)),
        S=np.eye(4),
        rho=1.0,
        recover=recover,
    )
    with pytest.raises(ValueError, match="recover: the energy law needs the generated pfl_torque"):
        arm.simulate(np.zeros(4), control=law, t_final=0.1, dt=0.001)
    with pytest.raises(ValueError, match="swing_up must be a TVLQRController"):
        arm.simulate(np.zeros(4), control=dataclasses.replace(law, recover=None), t_final=0.1, dt=0.001)


def test_swingup_controllers_recovery_arguments() -> None:
    assert _controller("acrobot").recover is not None  # on by default for the rigs
    with pytest.raises(ValueError, match="give recover=True"):
        _controller("acrobot", recover=False, energy_kp=1.0)
    with pytest.raises(ValueError, match="energy_rho must be > 0 and <= rho_exit"):
        _controller("acrobot", recover=True, rho_exit=10.0, energy_rho=20.0)
    assert _controller("acrobot", rho_exit=10.0).recover.rho == 10.0  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="energy_pump must be"):
        _controller("acrobot", recover=True, energy_pump="both")
    controller = _controller("pendubot", recover=True, energy_kp=3.0, rho_exit=400.0)
    assert controller.recover is not None and controller.recover.kp == 3.0 and controller.rho_exit == 400.0
    assert controller.as_state_feedback().recover == controller.recover.as_law()
