"""The generated CasADi functions of a model, public, and integrators built from them.

``casadi_model(name).functions`` are the ``casadi.Function`` objects generated with the model
(SX functions with named inputs and outputs, callable on SX, MX and DM). Built from them:

- :meth:`CasadiModel.rk4_step`: one closed-loop RK4 step of LQ computed torque, the step of the
  C driver (``pendulum/_csrc/simulate.c``): the reference at t, t + dt/2 and t + dt;
- :meth:`CasadiModel.rollout`: that step over a whole horizon (``mapaccum``);
- :meth:`CasadiModel.open_loop_step`: x+ = F(x, u, p), RK4 on ``xdot`` with u held, for optimal
  control (multiple shooting; see ``docs/swing_up.py``);
- :meth:`CasadiModel.open_loop_ramp_step`: x+ = F(x, u, u_next, p), the same with u linear in time
  from u to u_next (a first-order hold, :func:`pendulum.studies.trajopt.optimise_swingup`).

Nothing here re-derives dynamics: every right-hand side is a generated function.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from functools import cache
from types import MappingProxyType
from typing import Any

import casadi as ca

from pendulum.core._checks import finite_scalar, positive_int
from pendulum.core.backends import UnknownName, check_model

#: The most steps a rollout or sub-steps an open-loop step unrolls: the graph grows with both.
MAX_ROLLOUT_STEPS = 10**6
MAX_SUBSTEPS = 1000
_MAX_BUILT = 64  # steps and rollouts kept per model, by kind, dt and count


def _time_step(dt: Any) -> float:
    step = finite_scalar("dt", dt)
    if not step > 0:
        raise ValueError(f"dt must be > 0, got {step}")
    return step


def _rk4(rhs: Callable[[Any, int], Any], x: Any, dt: float) -> Any:
    """x + dt/6 (k1 + 2 k2 + 2 k3 + k4), with the arithmetic of the C driver's RK4: stage
    ``rhs(x, half)`` is evaluated at the time t + half * dt / 2 (half = 0, 1, 1, 2)."""
    k1 = rhs(x, 0)
    k2 = rhs(x + (0.5 * dt) * k1, 1)
    k3 = rhs(x + (0.5 * dt) * k2, 1)
    k4 = rhs(x + dt * k3, 2)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class CasadiModel:
    """The generated CasADi functions of one model (see :func:`pendulum.mechanisms`)."""

    def __init__(self, name: str) -> None:
        check_model(name, "mechanism")  # a KeyError (UnknownName) listing the models
        module = importlib.import_module(f"pendulum._generated.{name}.casadi_model")
        meta = importlib.import_module(f"pendulum._generated.{name}.metadata")
        self.name: str = name
        self.dof: int = meta.DOF
        self.n_params: int = len(meta.PARAMETERS)
        self.functions: Mapping[str, ca.Function] = MappingProxyType(dict(module.FUNCTIONS))
        self._steps: dict[tuple[str, float, int], ca.Function] = {}

    def __repr__(self) -> str:
        return f"CasadiModel({self.name!r})"

    def __getitem__(self, function: str) -> ca.Function:
        if function not in self.functions:
            raise UnknownName("function", function, self.functions)
        return self.functions[function]

    def _built(self, key: tuple[str, float, int], build: Callable[[], ca.Function]) -> ca.Function:
        """The function ``build()`` makes, built once per key (a bounded cache: dt is a float)."""
        if key not in self._steps:
            if len(self._steps) >= _MAX_BUILT:
                self._steps.clear()
            self._steps[key] = build()
        return self._steps[key]

    def _symbols(self, names: dict[str, int]) -> dict[str, ca.SX]:
        return {name: ca.SX.sym(name, size) for name, size in names.items()}

    def rk4_step(self, dt: float) -> ca.Function:
        """One closed-loop RK4 step (x, t, K, p_plant, p_ctrl, ref) -> (x_next, u).

        The plant (``p_plant``) driven by the LQ computed-torque law of the controller's model
        (``p_ctrl``), eq. (12), (17), tracking the per-joint sinusoids ``ref`` evaluated exactly at
        the stage times t, t + dt/2, t + dt, as the C driver does. ``u`` is the torque at (x, t).
        Shapes: x (2n), t (1), K (2n: [K1_i, K2_i] per joint), p_plant and p_ctrl (P), ref (4n).
        """
        step = _time_step(dt)
        return self._built(("closed", step, 1), lambda: self._build_rk4_step(step))

    def rollout(self, dt: float, n_steps: int) -> ca.Function:
        """``n_steps`` closed-loop steps (x0, t0, K, p_plant, p_ctrl, ref) -> (x, u) by ``mapaccum``.

        ``x`` (2n, n_steps + 1) are the states at t0 + k dt, k = 0 .. n_steps (x0 first), ``u``
        (n, n_steps + 1) the torques there: the records of the C driver with ``record_every=1``.
        """
        step = _time_step(dt)
        steps = positive_int("n_steps", n_steps, MAX_ROLLOUT_STEPS)
        return self._built(("rollout", step, steps), lambda: self._build_rollout(step, steps))

    def open_loop_step(self, dt: float, substeps: int = 1) -> ca.Function:
        """x_next = F(x, u, p): ``substeps`` RK4 steps of dt / substeps on ``xdot`` (eq. (6)) with the
        torque u held, for direct multiple shooting. Shapes: x (2n), u (n), p (P)."""
        step = _time_step(dt)
        count = positive_int("substeps", substeps, MAX_SUBSTEPS)
        return self._built(("open", step, count), lambda: self._build_open_loop_step(step, count))

    def open_loop_ramp_step(self, dt: float, substeps: int = 1) -> ca.Function:
        """x_next = F(x, u, u_next, p): ``substeps`` RK4 steps of dt / substeps on ``xdot`` with the
        torque linear in time from u (at the start) to u_next (at dt), each RK4 stage taking the
        torque at its own time, for multiple shooting with a piecewise-linear input.
        Shapes: x (2n), u and u_next (m), p (P)."""
        step = _time_step(dt)
        count = positive_int("substeps", substeps, MAX_SUBSTEPS)
        return self._built(("ramp", step, count), lambda: self._build_ramp_step(step, count))

    def _build_rk4_step(self, step: float) -> ca.Function:
        n, nx = self.dof, 2 * self.dof
        s = self._symbols(
            {"x": nx, "t": 1, "K": nx, "p_plant": self.n_params, "p_ctrl": self.n_params, "ref": 4 * n}
        )
        loop, reference = self["closed_loop"], self["reference_sinusoid"]

        def rhs(x: ca.SX, half: int) -> ca.SX:
            x_ref, a_ref = reference(s["t"] + (0.5 * half) * step, s["ref"])
            return loop(x, x_ref, a_ref, s["K"], s["p_plant"], s["p_ctrl"])[0]

        x_ref, a_ref = reference(s["t"], s["ref"])
        u = loop(s["x"], x_ref, a_ref, s["K"], s["p_plant"], s["p_ctrl"])[1]
        return ca.Function(
            f"{self.name}_rk4_step", list(s.values()), [_rk4(rhs, s["x"], step), u], list(s), ["x_next", "u"]
        )

    def _build_rollout(self, step: float, steps: int) -> ca.Function:
        step_fn = self.rk4_step(step)
        nx = 2 * self.dof
        sizes = {"x0": nx, "t0": 1, "K": nx, "p_plant": self.n_params, "p_ctrl": self.n_params}
        s = {name: ca.MX.sym(name, size) for name, size in {**sizes, "ref": 4 * self.dof}.items()}
        # t_k = t0 + k dt, the C driver's times (k dt, exact for t0 = 0), not a running sum
        times = s["t0"] + ca.DM(range(steps)).T * step
        fixed = [ca.repmat(s[name], 1, steps) for name in ("K", "p_plant", "p_ctrl", "ref")]
        x_next, u = step_fn.mapaccum(steps)(s["x0"], times, *fixed)
        # the torque at the final state too, as the driver records it
        _, u_last = step_fn(
            x_next[:, -1], s["t0"] + steps * step, s["K"], s["p_plant"], s["p_ctrl"], s["ref"]
        )
        return ca.Function(
            f"{self.name}_rollout",
            list(s.values()),
            [ca.horzcat(s["x0"], x_next), ca.horzcat(u, u_last)],
            list(s),
            ["x", "u"],
        )

    def _build_open_loop_step(self, step: float, count: int) -> ca.Function:
        # u has the model's inputs, fewer than dof on an underactuated model
        s = self._symbols({"x": 2 * self.dof, "u": self["xdot"].size1_in(1), "p": self.n_params})
        xdot, h = self["xdot"], step / count
        x = s["x"]
        for _ in range(count):
            x = _rk4(lambda z, _half: xdot(z, s["u"], s["p"]), x, h)
        return ca.Function(f"{self.name}_open_loop_step", list(s.values()), [x], list(s), ["x_next"])

    def _build_ramp_step(self, step: float, count: int) -> ca.Function:
        m = self["xdot"].size1_in(1)
        s = self._symbols({"x": 2 * self.dof, "u": m, "u_next": m, "p": self.n_params})
        xdot, h = self["xdot"], step / count
        x = s["x"]
        for k in range(count):

            def rhs(z: ca.SX, half: int, k: int = k) -> ca.SX:
                # the torque at the stage time (k + half / 2) h into the interval
                fraction = (k + 0.5 * half) / count
                return xdot(z, s["u"] + fraction * (s["u_next"] - s["u"]), s["p"])

            x = _rk4(rhs, x, h)
        return ca.Function(f"{self.name}_open_loop_ramp_step", list(s.values()), [x], list(s), ["x_next"])


def casadi_model(name: str) -> CasadiModel:
    """The generated CasADi functions of the model ``name``, one object per model.

    Raises
    ------
    UnknownName
        A KeyError listing the models, when ``name`` is not one.
    """
    return _casadi_model(check_model(name, "mechanism"))


@cache
def _casadi_model(name: str) -> CasadiModel:
    return CasadiModel(name)
