"""State feedback (LQR, TVLQR, the switch) and the benchmark's disturbances in the C driver, for
the underactuated rigs, against a Python RK4 reference over the point API (forward_dynamics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pendulum
from pendulum.core.backends import native
from pendulum.core.state_feedback import Feedback, feedback_rows

PI = 3.141592653589793
TWO_PI = 6.283185307179586
UPRIGHT = np.array([PI, 0.0, 0.0, 0.0])
#: the leaderboards' simulation model 1.1: no friction, no rotor inertia. The reference-equality
#: tests use it where the trajectory crosses dq = 0: the friction's atan(100 dq) turns the ulp
#: between the driver's vector atan and the point function's scalar one into 1e-11.
MODEL_1_1 = {"b1": 0.0, "b2": 0.0, "cf1": 0.0, "cf2": 0.0, "Ir": 0.0}


def lqr_gain(
    mech: pendulum.Mechanism, x_eq: np.ndarray, Q: np.ndarray, R: np.ndarray, params: dict | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """K (NU, NX) and S of the continuous-time LQR at x_eq (Mechanism.lqr: scipy's CARE)."""
    K, S, _ = mech.lqr(Q, R, x_eq=x_eq, params=params)
    return K, S


def wrap(d: float) -> float:
    return d - TWO_PI * math.ceil((d - PI) / TWO_PI)


class Reference:
    """The driver's loop (simulate_general.h) in Python floats: one trajectory."""

    def __init__(self, mech: pendulum.Mechanism, fb: Feedback | None, params: dict | None = None) -> None:
        self.mech, self.fb = mech, fb
        self.p = params
        self.nq, self.nu = mech.dof, len(mech.input_names)
        self.nx = 2 * self.nq
        self.mode = 0 if fb is not None and fb.table is not None else 1
        self.cursor = 0

    def law(self, t: float) -> list[float]:
        fb, nx, nu = self.fb, self.nx, self.nu
        assert fb is not None
        width = nx + nu + nu * nx
        if self.mode:
            return list(fb.lqr[0])
        rows = fb.table[0].reshape(fb.knots, 1 + width)
        if fb.knots == 1 or t <= rows[0, 0]:
            return list(rows[0, 1:])
        if t >= rows[-1, 0]:
            return list(rows[-1, 1:])
        i = int(np.searchsorted(rows[:, 0], t, side="right")) - 1
        a, b = rows[i], rows[i + 1]
        w = (t - a[0]) / (b[0] - a[0])
        return [float(a[1 + m] + w * (b[1 + m] - a[1 + m])) for m in range(width)]

    def error(self, y: list[float], x_r: list[float]) -> list[float]:
        dx = [y[i] - x_r[i] for i in range(self.nx)]
        for i in range(self.nq):
            if self.fb.wrap[i]:
                dx[i] = wrap(dx[i])
        return dx

    def torque(self, law: list[float], y: list[float]) -> list[float]:
        nx, nu = self.nx, self.nu
        dx = self.error(y, law)
        out = []
        for m in range(nu):
            s = 0.0
            for i in range(nx):
                s += law[nx + nu + m * nx + i] * dx[i]
            out.append(law[nx + m] - s)
        return out

    def choose(self, t: float, y: list[float]) -> None:
        fb = self.fb
        if fb.table is None:
            self.mode = 1
        elif fb.lqr is None:
            self.mode = 0
        elif fb.lqr_after_table and t >= fb.table[0][(fb.knots - 1) * (len(fb.table[0]) // fb.knots)]:
            self.mode = 1
        elif fb.S is not None:
            dx = self.error(y, list(fb.lqr[0]))
            S = fb.S[0]
            V = 0.0
            for i in range(self.nx):
                s = 0.0
                for j in range(self.nx):
                    s += S[i * self.nx + j] * dx[j]
                V += dx[i] * s
            if not self.mode and fb.rho > V:
                self.mode = 1
            elif self.mode and fb.rho_out < V:
                self.mode = 0

    def run(
        self,
        x0: np.ndarray,
        dt: float,
        n: int,
        hold: int = 0,
        tau_max: float | None = None,
        noise_std: np.ndarray | None = None,
        torque_noise_std: float = 0.0,
        factor: float | None = None,
        delay: int = 0,
        pulses: np.ndarray | None = None,
        seed: int = 0,
        torque_table: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, list[int]]:
        mech, nq, nx, nu = self.mech, self.nq, self.nx, self.nu
        ffi, lib = native(mech.name)
        h = dt
        continuous = hold == 0 and torque_table is None
        x = [float(v) for v in x0]
        noise = [0.0] * nx
        history: dict[int, list[float]] = {}
        states, torques, modes = [], [], []
        cmd = [0.0] * nu
        y = list(x)

        def measurement_noise(k: int) -> list[float]:
            z = pendulum.measurement_noise(np.array([k]), 0, seed, mech.name)[0]
            return [float(noise_std[i] * z[i]) for i in range(nx)]

        def torque_noise(k: int) -> list[float]:
            out = ffi.new("double[]", nu + 1)
            lib.sim_torque_noise(seed, 0, k, out)
            return [torque_noise_std * out[i] for i in range(nu)]

        def applied(command: list[float], z: list[float]) -> list[float]:
            u = []
            for m in range(nu):
                v = command[m]
                if factor is not None:
                    v = factor * v
                if torque_noise_std:
                    v = v + z[m]
                if tau_max is not None:
                    v = min(max(v, -tau_max), tau_max)
                u.append(v)
            return u

        def f(xs: list[float], u: list[float], t: float) -> list[float]:
            q, qd = np.array(xs[:nq]), np.array(xs[nq:])
            qdd = mech.forward_dynamics(q, qd, np.array(u), self.p)
            if pulses is not None:
                force = np.zeros(nq)
                for tc, width, amplitude, joint in pulses:
                    d = (t - tc) / width
                    force[int(joint)] += amplitude * math.exp(-0.5 * d * d)
                qdd = qdd + np.linalg.solve(mech.mass_matrix(q, self.p), force)
            return [*xs[nq:], *(float(v) for v in qdd)]

        def stage(xs: list[float], t: float, z: list[float]) -> tuple[list[float], list[float]]:
            command = cmd
            if continuous:
                ys = y if delay else [xs[i] + noise[i] for i in range(nx)]
                command = self.torque(self.law(t), ys)
            u = applied(command, z)
            return f(xs, u, t), u

        for k in range(n + 1):
            t0, th, t1 = 0.5 * (2 * k) * h, 0.5 * (2 * k + 1) * h, 0.5 * (2 * k + 2) * h
            update = torque_table is None and (continuous or k % hold == 0)
            if noise_std is not None and (update or delay):
                noise = measurement_noise(k)
            if delay:
                history[k] = [x[i] + noise[i] for i in range(nx)]
                y = history[max(k - delay, 0)]
            if update:
                if not delay:
                    y = [x[i] + noise[i] for i in range(nx)]
                self.choose(t0, y)
                if not continuous:
                    cmd = self.torque(self.law(t0), y)
            elif torque_table is not None:
                cmd = [float(v) for v in torque_table[k]]
            z = torque_noise(k) if torque_noise_std else [0.0] * nu
            modes.append(self.mode)
            k1, u = stage(x, t0, z)
            states.append(list(x))
            torques.append(u)
            if k == n:
                break
            xs = [x[i] + 0.5 * h * k1[i] for i in range(nx)]
            k2, _ = stage(xs, th, z)
            xs = [x[i] + 0.5 * h * k2[i] for i in range(nx)]
            k3, _ = stage(xs, th, z)
            xs = [x[i] + h * k3[i] for i in range(nx)]
            k4, _ = stage(xs, t1, z)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(nx)]
        return np.array(states), np.array(torques), modes


@pytest.fixture(scope="module")
def pendubot() -> pendulum.Mechanism:
    return pendulum.mechanism("pendubot")


@pytest.fixture(scope="module")
def upright_lqr(pendubot: pendulum.Mechanism) -> tuple[np.ndarray, np.ndarray]:
    return lqr_gain(pendubot, UPRIGHT, np.diag([10.0, 10.0, 1.0, 1.0]), np.array([[1.0]]))


def _close(run_x: np.ndarray, ref_x: np.ndarray) -> None:
    """Equal to 1e-12 of the trajectory's scale: the reference evaluates forward_dynamics (and
    NumPy's solve for the pulses), the driver xdot, different roundings of the same dynamics."""
    np.testing.assert_allclose(run_x, ref_x, rtol=0, atol=1e-12 * max(1.0, float(np.abs(ref_x).max())))


@pytest.mark.parametrize("name", ["acrobot", "pendubot"])
def test_open_loop_torque_and_python_control_run_for_the_underactuated_rigs(name: str) -> None:
    mech = pendulum.mechanism(name)
    n, dt = 200, 2e-3
    table = 0.5 * np.sin(np.arange(n + 1) * dt * 7.0)
    run = mech.simulate([0.1, 0.0, 0.0, 0.0], torque=table, t_final=n * dt, dt=dt)
    states, torques, _ = Reference(mech, None).run(
        np.array([0.1, 0, 0, 0]), dt, n, torque_table=table.reshape(-1, 1)
    )
    _close(np.hstack([run.q, run.qd]), states)
    np.testing.assert_array_equal(run.tau[:, 0], torques[:, 0])
    # the same torque from a Python controller: the same trajectory to rounding
    user = mech.simulate(
        [0.1, 0.0, 0.0, 0.0],
        control=lambda t, x, xr, ar: 0.5 * math.sin(round(t / dt) * dt * 7.0),
        t_final=n * dt,
        dt=dt,
    )
    _close(np.hstack([user.q, user.qd]), states)
    assert run.tau.shape == (n + 1, 1)


@pytest.mark.parametrize("hold", [0, 1, 5])
def test_lqr_stabilises_the_pendubot_upright_and_equals_the_python_reference(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray], hold: int
) -> None:
    K, _ = upright_lqr
    dt, n = 2e-3, 500
    x0 = UPRIGHT + [0.05, 0.0, 0.0, 0.0]
    ctrl = pendulum.LQRController(K, UPRIGHT)
    run = pendubot.simulate(
        x0, control=ctrl, t_final=n * dt, dt=dt, control_period=None if hold == 0 else hold * dt
    )
    fb = feedback_rows(ctrl, 2, 1)
    states, torques, _ = Reference(pendubot, fb).run(x0, dt, n, hold=hold, tau_max=6.0)
    _close(np.hstack([run.q, run.qd]), states)
    np.testing.assert_allclose(run.tau, torques, rtol=0, atol=1e-10)
    # the rig's Coulomb friction (model 1.0) holds the arm near, not at, upright; without it
    # (the leaderboard's model 1.1) the offset decays
    assert np.abs(run.q[-1] - UPRIGHT[:2]).max() < 0.05
    np.testing.assert_array_equal(run.q_d, np.broadcast_to(UPRIGHT[:2], run.q.shape))  # the law's reference
    frictionless = MODEL_1_1
    K11, _ = lqr_gain(pendubot, UPRIGHT, np.diag([10.0, 10.0, 1.0, 1.0]), np.array([[1.0]]), frictionless)
    settled = pendubot.simulate(
        x0,
        control=pendulum.LQRController(K11, UPRIGHT),
        plant=frictionless,
        t_final=4.0,
        dt=dt,
        control_period=None if hold == 0 else hold * dt,
    )
    assert np.abs(np.hstack([settled.q, settled.qd])[-1] - UPRIGHT).max() < 1e-3


def test_lqr_wraps_the_angles(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray]
) -> None:
    """Upright one turn away is the same equilibrium: the same torques, q shifted by 2 pi."""
    K, _ = upright_lqr
    x0 = UPRIGHT + [0.05, 0.0, 0.0, 0.0]
    shifted = x0 + [TWO_PI, -TWO_PI, 0, 0]
    a = pendubot.simulate(x0, control=pendulum.LQRController(K, UPRIGHT), t_final=0.5, dt=2e-3)
    b = pendubot.simulate(shifted, control=pendulum.LQRController(K, UPRIGHT), t_final=0.5, dt=2e-3)
    np.testing.assert_allclose(b.tau, a.tau, atol=1e-9)
    off = pendubot.simulate(
        shifted, control=pendulum.LQRController(K, UPRIGHT, wrap=False), t_final=0.02, dt=2e-3
    )
    assert abs(off.tau[0, 0]) == 6.0  # the unwrapped error is a turn: saturated


def _table(n_knots: int = 7) -> pendulum.TVLQRController:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 0.6, n_knots))
    t[0] = 0.0
    x_ref = UPRIGHT + 0.05 * rng.standard_normal((n_knots, 4))
    u_ref = 0.2 * rng.standard_normal(n_knots)
    K = np.array([-30.0, -25.0, -6.0, -4.0]) * (1 + 0.1 * rng.standard_normal((n_knots, 1)))
    return pendulum.TVLQRController(t, x_ref, u_ref, K)


@pytest.mark.parametrize("hold", [0, 3])
def test_tvlqr_equals_the_python_reference(pendubot: pendulum.Mechanism, hold: int) -> None:
    ctrl = _table()
    dt, n = 2e-3, 400  # past the table's end: its last knot held
    x0 = UPRIGHT + [0.02, -0.01, 0.0, 0.0]
    run = pendubot.simulate(
        x0,
        control=ctrl,
        t_final=n * dt,
        dt=dt,
        control_period=None if hold == 0 else hold * dt,
        plant=MODEL_1_1,
    )
    states, torques, _ = Reference(pendubot, feedback_rows(ctrl, 2, 1), MODEL_1_1).run(
        x0, dt, n, hold=hold, tau_max=6.0
    )
    _close(np.hstack([run.q, run.qd]), states)
    np.testing.assert_allclose(run.tau, torques, rtol=0, atol=1e-10)


def test_switch_fires_at_the_right_step(pendubot: pendulum.Mechanism) -> None:
    """A swing-up table that leads towards a point 0.02 rad off upright hands over to the LQR at
    the first sample with V < rho; with hysteresis a pulse pushes V above rho_out and the table
    takes over again (the recorded reference tells which law acted)."""
    K, S = lqr_gain(pendubot, UPRIGHT, np.diag([10.0, 10.0, 1.0, 1.0]), np.array([[1.0]]), MODEL_1_1)
    target = UPRIGHT + [0.02, 0.0, 0.0, 0.0]
    swing = pendulum.TVLQRController([0.0, 5.0], [target, target], [0.0, 0.0], [K[0], K[0]])
    x0 = UPRIGHT + [0.15, 0.0, 0.0, 0.0]
    dx0, dx1 = x0 - UPRIGHT, target - UPRIGHT
    rho = math.sqrt((dx0 @ S @ dx0) * (dx1 @ S @ dx1))
    dt, n = 2e-3, 720
    # the pulse on the passive elbow pushes V over rho_out (and the arm down: the table holds a
    # point that is no equilibrium) at step 688
    for rho_out, pulses in ((None, None), (2 * rho, [[1.4, 0.03, 1.0, 1]])):
        ctrl = pendulum.SwitchedController(
            swing, pendulum.LQRController(K, UPRIGHT), S, rho=rho, rho_out=rho_out
        )
        run = pendubot.simulate(
            x0, control=ctrl, t_final=n * dt, dt=dt, control_period=dt, plant=MODEL_1_1, pulses=pulses
        )
        states, _, modes = Reference(pendubot, feedback_rows(ctrl, 2, 1), MODEL_1_1).run(
            x0, dt, n, hold=1, tau_max=6.0, pulses=None if pulses is None else np.array(pulses)
        )
        _close(np.hstack([run.q, run.qd]), states)
        c_modes = (run.q_d[:, 0] == PI).astype(int)
        np.testing.assert_array_equal(c_modes, modes)
        first = modes.index(1)
        assert 0 < first < n
        V = np.einsum("ki,ij,kj->k", states - UPRIGHT, S, states - UPRIGHT)
        assert V[first] < rho <= V[first - 1]  # the first sample below rho
        if rho_out is None:
            assert all(modes[first:])  # latched
        else:
            back = first + modes[first:].index(0)
            assert V[back] > rho_out >= V[back - 1]  # back to the swing-up above rho_out


def test_batch_rows_per_trajectory_equal_single_runs(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray]
) -> None:
    K, _ = upright_lqr
    gains = np.stack([K * s for s in (0.8, 1.0, 1.2, 1.5, 2.0)])
    x0 = UPRIGHT + np.outer(np.linspace(0.01, 0.05, 5), [1, 0, 0, 0])
    plant = {"m2": np.linspace(0.55, 0.7, 5)}
    batch = pendubot.simulate_batch(
        x0,
        control=pendulum.LQRController(gains, UPRIGHT),
        plant=plant,
        t_final=1.0,
        dt=2e-3,
        noise_std=[0.0, 0.05],
        seed=7,
        threads=2,
        record_every=10,
    )
    for i in range(5):
        one = pendubot.simulate_batch(
            x0[i],
            control=pendulum.LQRController(gains[i], UPRIGHT),
            plant={"m2": plant["m2"][i]},
            t_final=1.0,
            dt=2e-3,
            noise_std=[0.0, 0.05],
            seed=7,
            trajectory_offset=i,
            record_every=10,
        )
        np.testing.assert_array_equal(batch.trajectories[i], one.trajectories[0])


@pytest.mark.parametrize(
    "effect",
    [
        {"torque_noise_std": 0.3},
        {"torque_factor": 1.7},
        {"delay": 0.01},
        {"pulses": [[0.2, 0.05, 2.0, 1], [0.5, 0.08, -1.5, 0]]},
        {"noise_std": [0.0, 0.1], "delay": 0.006, "torque_noise_std": 0.2, "torque_factor": 0.6},
    ],
)
@pytest.mark.parametrize("hold", [0, 2])
def test_disturbances_equal_the_python_reference(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray], effect: dict, hold: int
) -> None:
    K, _ = upright_lqr
    dt, n = 2e-3, 400
    x0 = UPRIGHT + [0.04, 0.0, 0.0, 0.0]
    ctrl = pendulum.LQRController(K, UPRIGHT)
    run = pendubot.simulate(
        x0,
        control=ctrl,
        t_final=n * dt,
        dt=dt,
        control_period=None if hold == 0 else hold * dt,
        seed=11,
        **effect,
    )
    plain = pendubot.simulate(
        x0, control=ctrl, t_final=n * dt, dt=dt, control_period=None if hold == 0 else hold * dt
    )
    states, torques, _ = Reference(pendubot, feedback_rows(ctrl, 2, 1)).run(
        x0,
        dt,
        n,
        hold=hold,
        tau_max=6.0,
        seed=11,
        noise_std=None if "noise_std" not in effect else np.array([0.0, 0.0, 0.1, 0.1]),
        torque_noise_std=effect.get("torque_noise_std", 0.0),
        factor=effect.get("torque_factor"),
        delay=round(effect.get("delay", 0.0) / dt),
        pulses=None if "pulses" not in effect else np.array(effect["pulses"]),
    )
    _close(np.hstack([run.q, run.qd]), states)
    np.testing.assert_allclose(run.tau, torques, rtol=0, atol=1e-10)
    assert not np.array_equal(run.q, plain.q)  # the effect acted


def test_disturbances_off_are_bitwise_the_plain_run(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray]
) -> None:
    K, _ = upright_lqr
    x0 = UPRIGHT + [0.04, 0.0, 0.0, 0.0]
    ctrl = pendulum.LQRController(K, UPRIGHT)
    plain = pendubot.simulate(x0, control=ctrl, t_final=0.5, dt=2e-3)
    off = pendubot.simulate(
        x0,
        control=ctrl,
        t_final=0.5,
        dt=2e-3,
        torque_noise_std=0.0,
        torque_factor=1.0,
        delay=0.0,
        pulses=np.zeros((0, 4)),
    )
    np.testing.assert_array_equal(off.q, plain.q)
    np.testing.assert_array_equal(off.tau, plain.tau)
    # a pulse of zero amplitude goes through M^-1 and adds zero: still bitwise
    zero = pendubot.simulate(x0, control=ctrl, t_final=0.5, dt=2e-3, pulses=[[0.2, 0.05, 0.0, 1]])
    np.testing.assert_array_equal(zero.q, plain.q)


def test_arm2_open_loop_with_a_unit_factor_is_bitwise_the_plain_open_loop() -> None:
    """The general loop's open loop is the computed-torque driver's, operation for operation."""
    arm = pendulum.mechanism("arm2")
    table = np.column_stack([np.sin(np.arange(501) * 0.01), np.cos(np.arange(501) * 0.02)])
    plain = arm.simulate(torque=table, t_final=0.5, dt=1e-3)
    general = arm.simulate(torque=table, t_final=0.5, dt=1e-3, torque_factor=[1.0, 1.0 + 1e-300])
    np.testing.assert_array_equal(general.q, plain.q)
    np.testing.assert_array_equal(general.q_d, plain.q_d)
    assert general.rms_error == plain.rms_error


def test_input_errors_name_the_argument(
    pendubot: pendulum.Mechanism, upright_lqr: tuple[np.ndarray, np.ndarray]
) -> None:
    K, S = upright_lqr
    ctrl = pendulum.LQRController(K, UPRIGHT)
    with pytest.raises(ValueError, match="replaces K, torque and reference"):
        pendubot.simulate(control=ctrl, K=np.ones((2, 2)))
    with pytest.raises(ValueError, match=r"LQRController.K must have shape \(1, 4\)"):
        pendubot.simulate(control=pendulum.LQRController(np.ones(3), UPRIGHT))
    with pytest.raises(ValueError, match="rho_out must be >= rho"):
        pendubot.simulate(control=pendulum.SwitchedController(_table(), ctrl, S, rho=1.0, rho_out=0.5))
    with pytest.raises(ValueError, match="pulses: every joint must be an index 0 .. 1"):
        pendubot.simulate(control=ctrl, pulses=[[0.1, 0.1, 1.0, 2]])
    with pytest.raises(ValueError, match="delay delays what a controller measures"):
        pendubot.simulate(torque=np.zeros(101), t_final=0.1, delay=0.01)
    with pytest.raises(ValueError, match="not with computed torque"):
        arm = pendulum.mechanism("arm2")
        arm.simulate(K=arm.lq_gains(1, 1, 1), torque_factor=2.0)
