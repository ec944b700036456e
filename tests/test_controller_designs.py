"""The controller-design stage interface (derive/designs), the generic dynamics stage's shared
factorisation, and the unit algebra the generated functions' units are derived with.

The toy design below is registered by monkeypatching the registry alone: it adds its function,
its hoisted inner-loop variants and its layout (gain and reference widths) to the metadata
without any other file knowing it. That is what a new design costs: its module, its tests and
one line in ``derive.designs.REGISTRY``.
"""

from __future__ import annotations

import ast
import dataclasses
from fractions import Fraction
from typing import Any

import pytest
import sympy as sp

from derive import designs, dynamics, units
from derive.analysis import DerivationError
from derive.codegen import Function, lower, vector_argument
from derive.designs.computed_torque import COMPUTED_TORQUE
from derive.dynamics import Signals, Solver, out_vector
from derive.emit_metadata import emit_metadata
from derive.euler_lagrange import Dynamics, euler_lagrange
from derive.models.double_pendulum import rig_model
from derive.models.pendulum import MODEL as PENDULUM
from derive.models.planar_arm import planar_arm
from derive.pipeline import Built, Derivation, build, derive_all

# ----------------------------------------------------------------------------- units


@pytest.mark.parametrize(
    "text", ["rad", "rad/s", "rad/s^2", "N*m", "N*m*s/rad", "kg*m^2", "m/s^2", "1/s", "1/s^2", "1", "kg"]
)
def test_declared_units_print_back_as_written(text):
    assert units.parse(text).text == text


def test_derived_units_are_today_s_strings():
    """The strings the generated files carry, now derived rather than typed."""
    rad, rate, torque = units.parse("rad"), units.parse("rad/s"), units.parse("N*m")
    accel = rad / units.SECOND**2
    assert accel.text == "rad/s^2"
    assert accel.per(torque).text == "rad/s^2/(N*m)"  # d xdot / d u
    assert (torque / accel).base().text == "kg*m^2"  # M
    assert (torque / rad).text == "N*m/rad"  # stiffness
    assert (torque / rate).text == "N*m*s/rad"  # damping
    assert ((accel / rad).text, (accel / rate).text) == ("1/s^2", "1/s")  # K1, K2
    assert units.generalised_force(rad).text == "N*m"
    assert units.generalised_force(units.parse("m")).text == "N"
    assert units.parse("rad/s^2/(N*m)").same_dimension(units.parse("1/(kg*m^2)"))
    assert units.parse("m^-2").powers == (("m", Fraction(-2)),)


@pytest.mark.parametrize("text", ["2*m", "m**", "(m", "m)", "m+s", ""])
def test_malformed_unit_is_a_value_error_naming_it(text):
    with pytest.raises(ValueError, match="unit"):
        units.parse(text)


# ----------------------------------------------------------------------------- the registry


def test_models_declare_their_designs():
    """Fully actuated models declare the paper's design, the rig's underactuated ones its collocated
    counterpart; a model written before designs existed (designs=None) gets the default for its
    actuation (none without a motor at every joint)."""
    assert PENDULUM.controller_designs == ("computed_torque",)
    assert planar_arm(2).controller_designs == ("computed_torque",)
    assert rig_model("acrobot", (2,)).controller_designs == ("collocated_pfl",)
    assert dataclasses.replace(PENDULUM, designs=None).controller_designs == ("computed_torque",)
    assert dataclasses.replace(rig_model("pendubot", (1,)), designs=None).controller_designs == ()


def test_unknown_design_is_refused_with_the_known_ones():
    known = "computed_torque, collocated_pfl"
    with pytest.raises(ValueError, match=f"'nope' is not registered; designs: {known}"):
        designs.design("nope")


def test_computed_torque_refuses_an_underactuated_model():
    with pytest.raises(
        DerivationError, match="acrobot: the computed-torque design needs one independent input"
    ):
        COMPUTED_TORQUE.check(rig_model("acrobot", (2,)))


# ----------------------------------------------------------------------------- a toy design


@dataclasses.dataclass(frozen=True)
class ToyDesign:
    """u = -K_toy (q - q_goal) per joint: the least a design declares."""

    name: str = "toy"
    gains: str = "K_toy"
    reference: str = "q_goal"
    inner_loop: tuple[tuple[str, tuple[str, ...]], ...] = (("toy_control", ("K_toy",)),)
    reference_loop: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def check(self, model: Any) -> None:
        if not model.fully_actuated:
            raise DerivationError(f"{model.name}: the toy design needs every joint driven")

    def derive(self, dyn: Any) -> sp.Matrix:
        return sp.Matrix([sp.Symbol(f"K_toy{i + 1}", positive=True) for i in range(dyn.dof)])

    def functions(self, d: Derivation, stage: sp.Matrix, s: Signals, solve: Solver) -> list[Function]:
        q = d.model.q
        goal = sp.Matrix([sp.Symbol(f"{c.q.name}_goal", real=True) for c in d.model.coordinates])
        gain_units = [(f / c).text for f, c in zip(s.force, s.coordinate)]
        K = vector_argument("K_toy", "stiffness of each joint", list(zip(map(str, stage), stage, gain_units)))
        ref = vector_argument(
            self.reference, "goal", [(str(g), g, c.unit) for g, c in zip(goal, d.model.coordinates)]
        )
        torque = -sp.matrix_multiply_elementwise(stage, q - goal)
        return [
            Function(
                "toy_control",
                "a joint spring",
                "none",
                (s.x, ref, K),
                (out_vector("u", "u", torque, gain_units),),
            )
        ]


@pytest.fixture(scope="module")
def toy_built() -> Built:
    """The pendulum with the toy design only (no computed torque), built once; the seeded check of
    eq. (11)'s real/imaginary split, which is not under test here and takes seconds, is skipped."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(designs.REGISTRY, "toy", ToyDesign())
        patch.setattr(dynamics, "check_parts", lambda *args: None)
        return build(derive_all(dataclasses.replace(PENDULUM, designs=("toy",))))


def test_a_registered_design_adds_its_functions_and_layout(toy_built):
    built = toy_built
    names = [fn.name for fn in built.functions]
    # the toy's function and its hoisted pair, and nothing of the computed-torque design
    assert {"toy_control", "toy_control_prepare", "toy_control_prepared", "xdot_prepared"} <= set(names)
    assert "tracking_control" not in names
    assert names.index("toy_control_prepare") < names.index("xdot_prepare")  # the loops, then the plant
    (toy,) = [fn for fn in built.functions if fn.name == "toy_control"]
    assert [slot.unit for slot in toy.outputs[0].slots] == ["N*m/rad"]
    assert built.layouts == (designs.Layout("toy", ("toy_control",), ("K_toy", 1), ("q_goal", 1)),)

    text = emit_metadata(
        PENDULUM, [lower(fn) for fn in built.functions], "pendulum", "test", 1, built.layouts
    )
    tree = ast.parse(text)
    values = {
        node.targets[0].id: ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name)
    }
    assert values["CONTROLLER_DESIGNS"] == {
        "toy": {"functions": ("toy_control",), "gains": ("K_toy", 1), "reference": ("q_goal", 1)}
    }
    assert values["SLOTS"]["K_toy"] == ("K_toy1",)


def test_a_design_whose_functions_lack_its_gains_is_refused(toy_built):
    broken = dataclasses.replace(ToyDesign(), gains="K_missing")
    own = [fn for fn in toy_built.functions if fn.name == "toy_control"]
    with pytest.raises(ValueError, match=r"design toy: no function of it takes \['K_missing'\]"):
        designs.layout(broken, own)


# ----------------------------------------------------------------------------- one factorisation


def _two_link() -> Dynamics:
    """Dynamics of the arm2's shape with a small M(q), built directly (the engine is not under test)."""
    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2", real=True)
    a, b, c, g = sp.symbols("a b c g", positive=True)
    tau = sp.Matrix(sp.symbols("tau1 tau2", real=True))
    mass = sp.Matrix([[a + 2 * b * sp.cos(q2), b * sp.cos(q2)], [b * sp.cos(q2), c]])
    return Dynamics(
        model=planar_arm(2),
        velocities=(),
        kinetic=sp.S.Zero,
        potential=sp.S.Zero,
        lagrangian=sp.S.Zero,
        mass_matrix=mass,
        coriolis=sp.Matrix([-b * sp.sin(q2) * dq2**2, b * sp.sin(q2) * dq1**2]),
        gravity=sp.Matrix([g * sp.sin(q1), 0]),
        friction=sp.zeros(2, 1),
        input_map=sp.eye(2),
        state=sp.Matrix([q1, q2, dq1, dq2]),
        inputs=tau,
        drift=None,
        input_field=None,
    )


def test_mass_matrix_is_factorised_once_and_shared(monkeypatch):
    """The generic stage factorises M once per model; each solve starts from the same factors and
    leaves them as they were (no solve's definitions leak into another function's)."""
    calls = []
    real = dynamics.factorise

    def counting(matrix: sp.Matrix, prefix: str) -> Any:
        calls.append(prefix)
        return real(matrix, prefix)

    monkeypatch.setattr(dynamics, "factorise", counting)
    solve = dynamics.solver(_two_link())
    assert isinstance(solve, dynamics.Factorised)
    factors = list(solve.factors.definitions)
    forces = solve.dyn.input_map * solve.dyn.inputs
    first = solve.forward(forces).definitions
    jacobian, _ = solve.state_jacobian(forces)
    inputs, _ = solve.input_jacobian()
    assert calls == ["ldl_"]
    assert solve.factors.definitions == factors  # untouched by the solves
    for definitions in (first, jacobian, inputs):
        assert definitions[: len(factors)] == factors
    assert solve.forward(forces).definitions == first


def test_one_coordinate_is_solved_in_closed_form():
    solve = dynamics.solver(euler_lagrange(PENDULUM))
    assert isinstance(solve, dynamics.ClosedForm)
    f, g = solve.vector_fields(dynamics.signals(PENDULUM))
    assert (f.name, g.name) == ("f", "g")
    # g(x) = [0, 1/(m L^2)]: a rate per torque, then an acceleration per torque (before the
    # units were derived, both rows were typed rad/s/(N*m))
    assert [slot.unit for slot in g.outputs[0].slots] == ["rad/s/(N*m)", "rad/s^2/(N*m)"]
