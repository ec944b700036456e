"""Run every stage on a model, assert the paper's claims, and render the files of ``generated/``."""

from __future__ import annotations

import random
from dataclasses import dataclass

import sympy as sp

from derive import analysis, control
from derive.analysis import DerivationError
from derive.codegen import Function, hoisted, matrix_argument, vector_argument
from derive.euler_lagrange import Dynamics, euler_lagrange
from derive.model import LagrangianModel
from derive.reference import SinusoidReference, sinusoid_reference


@dataclass(frozen=True)
class Derivation:
    """Every symbolic result for one model; the paper's claims are checked by claim_failures."""

    model: LagrangianModel
    dynamics: Dynamics
    family: analysis.EquilibriumFamily
    linear: analysis.Linearisation
    computed_torque: control.ComputedTorque
    controllability: sp.Matrix
    lq: control.LQDesign
    tracking: control.Tracking
    reference: SinusoidReference
    controller_parameters: tuple[sp.Symbol, ...]  # the controller's own copy of the model parameters

    def results(self) -> dict[str, sp.Basic]:
        """The results a model's claims can name, by the paper's equation label."""
        dyn, lin = self.dynamics, self.linear
        at_rest = dict(zip(dyn.state, self.family.state))
        return {
            "1": self.model.bodies[0].position,
            "2": dyn.velocities[0],
            "3": dyn.kinetic,
            "4": dyn.potential,
            "5": (dyn.input_map.inv() * dyn.generalised_forces)[0],
            "7.f": dyn.drift,
            "7.g": dyn.input_field,
            "8": self.family.state,
            "9": lin.jacobian,
            "10": lin.at_equilibrium,
            "10.T": sp.simplify(lin.trace.subs(at_rest)),
            "10.D": sp.simplify(lin.determinant.subs(at_rest)),
            "11": lin.eigenvalues.subs(at_rest),
            "12": self.computed_torque.law[0],
            "13.A": self.computed_torque.A,
            "13.B": self.computed_torque.B,
            "14": self.controllability,
            "16": self.lq.gains,
            "18": self.tracking.error_matrix,
            "19": self.tracking.error_eigenvalues,
        }


def _unify_by_name(expected: sp.Basic, derived: sp.Basic) -> sp.Basic:
    """Rename the symbols of a hand-typed expression to the derived ones of the same name."""
    by_name = {s.name: s for s in derived.free_symbols if isinstance(s, sp.Symbol)}
    return expected.xreplace({s: by_name[s.name] for s in expected.free_symbols if s.name in by_name})


def _is_zero(expr: sp.Basic) -> bool:
    if isinstance(expr, sp.MatrixBase):
        return all(_is_zero(e) for e in expr)
    return sp.simplify(expr) == 0


def _equal(a: sp.Expr, b: sp.Expr) -> bool:
    """a == b, also for nested radicals simplify cannot denest: equal squares and the same sign."""
    if sp.simplify(a - b) == 0:
        return True
    same_sign = (a.is_nonnegative and b.is_nonnegative) or (a.is_nonpositive and b.is_nonpositive)
    return bool(same_sign) and sp.simplify(a**2 - b**2) == 0


def claim_failures(derivation: Derivation) -> list[str]:
    """Every claim of the model that the derivation does not reproduce, one line each naming
    the equation; empty when the algebra agrees with the paper."""
    results = derivation.results()
    failures = []
    for claim in derivation.model.claims:
        derived = results.get(claim.equation)
        if derived is None:
            failures.append(f"eq. ({claim.equation}): {claim.what}: nothing derived carries this label")
            continue
        expected = _unify_by_name(sp.sympify(claim.expected), derived)
        pairs = zip(expected, derived) if isinstance(derived, sp.MatrixBase) else [(expected, derived)]
        same_shape = getattr(expected, "shape", None) == getattr(derived, "shape", None)
        if not same_shape or not all(_equal(a, b) for a, b in pairs):
            failures.append(
                f"eq. ({claim.equation}): {claim.what}: derived {derived}, but the paper has {expected}"
            )
    return failures


def eigenvalue_parts(center: sp.Expr, discriminant: sp.Expr, product: sp.Expr) -> sp.Matrix:
    """Rows ``[re, im]`` of the roots ``center ± sqrt(discriminant)``, whose product is ``product``,
    for real center and discriminant, in a form without cancellation.

    ``center + sqrt(discriminant)`` loses every digit of the small root when the two roots differ
    in scale (``K = [0.317, 1.04e5]`` in eq. (19): relative error 6e-7). The root of larger
    magnitude, ``center + copysign(sqrt(discriminant), center)``, is an addition of like signs;
    the other is ``product / larger`` (Vieta). Complex roots have real part ``center`` exactly.
    Row 0 holds the larger real part, as ``center + sqrt(discriminant)`` does.
    """
    real_root = sp.sqrt(sp.Max(discriminant, 0))
    imag_root = sp.sqrt(sp.Max(-discriminant, 0))
    complex_pair, negative = discriminant < 0, center < 0
    larger = sp.Piecewise((center - real_root, negative), (center + real_root, True))
    smaller = sp.Piecewise((product / larger, sp.Ne(larger, 0)), (0, True))
    upper = sp.Piecewise((center, complex_pair), (smaller, negative), (larger, True))
    lower = sp.Piecewise((center, complex_pair), (larger, negative), (smaller, True))
    return sp.Matrix([[upper, imag_root], [lower, -imag_root]])


def _check_parts(label: str, parts: sp.Matrix, eigenvalues: sp.Matrix, symbols: list[sp.Symbol]) -> None:
    """The real/imaginary split equals the complex eigenvalues, at seeded points of both signs."""
    rng = random.Random(label)
    for _ in range(20):
        point = {s: rng.uniform(0.01, 30.0) if s.is_positive else rng.uniform(-30.0, 30.0) for s in symbols}
        for row in range(2):
            split = complex(parts[row, 0].subs(point)) + 1j * complex(parts[row, 1].subs(point))
            exact = complex(eigenvalues[row].subs(point).evalf(30))
            if abs(split - exact) > 1e-12 * max(1.0, abs(exact)):
                raise DerivationError(f"eq. ({label}): real/imaginary parts {split} differ from {exact}")


def derive_all(model: LagrangianModel) -> Derivation:
    """Run every stage on ``model``; a step whose algebra fails raises DerivationError."""
    dyn = euler_lagrange(model)

    k = sp.Symbol("k", integer=True)
    family = analysis.equilibria(dyn, k)
    if not _is_zero(dyn.drift.subs(dict(zip(dyn.state, family.state)))):
        raise DerivationError("eq. (8): f does not vanish on the equilibrium family")
    linear = analysis.linearise(dyn, family)

    v = sp.Matrix([sp.Symbol("v", real=True)])
    ct = control.computed_torque(dyn, v)
    ctrb = control.controllability_matrix(ct.A, ct.B)
    if ctrb.rank() != ct.A.shape[0]:
        raise DerivationError(f"eq. (14): controllability matrix {ctrb} is rank deficient")

    Q1, R = sp.symbols("Q1 R", positive=True)
    Q2 = sp.Symbol("Q2", nonnegative=True)
    lq = control.lq_design(ct, (Q1, Q2), R)

    reference = sinusoid_reference()
    names = [c.q.name for c in model.coordinates]
    x_ref = sp.Matrix(sp.symbols(f"{names[0]}_d d{names[0]}_d", real=True))
    a_ref = sp.Matrix([sp.Symbol(f"dd{names[0]}_d", real=True)])
    gains = sp.Matrix(sp.symbols("K1 K2", positive=True))
    track = control.tracking(dyn, ct, x_ref, a_ref, gains)

    controller_parameters = tuple(sp.Symbol(f"{p.name}_c", **p.symbol.assumptions0) for p in model.parameters)
    return Derivation(model, dyn, family, linear, ct, ctrb, lq, track, reference, controller_parameters)


def _paper_reference_check(ref: SinusoidReference) -> None:
    """Section IV: theta_d = cos(pi t/2)/10 has theta_d' = -pi/20 sin(pi t/2), theta_d'' = -pi^2/4 theta_d."""
    amplitude, angular_frequency, phase, offset = ref.parameters
    paper = {amplitude: sp.Rational(1, 10), angular_frequency: sp.pi / 2, phase: 0, offset: 0}
    t = ref.time
    if not _is_zero(ref.velocity.subs(paper) + sp.pi / 20 * sp.sin(sp.pi * t / 2)) or not _is_zero(
        ref.acceleration.subs(paper) + sp.pi**2 / 4 * ref.position.subs(paper)
    ):
        raise DerivationError("section IV: the derivatives of the paper's reference do not match")


def build_functions(d: Derivation) -> list[Function]:
    """The generated functions, each with named vector arguments and units."""
    model, dyn = d.model, d.dynamics
    coord = model.coordinates[0]
    x = vector_argument(
        "x",
        "state [q, dq/dt]",
        [(coord.q.name, coord.q, coord.unit), (coord.qd.name, coord.qd, coord.rate_unit)],
    )
    u = vector_argument("u", "input", [(s.name, s, unit) for s, unit in zip(model.inputs, model.input_units)])

    def params(name: str, description: str, symbols: list[sp.Symbol]):
        return vector_argument(
            name, description, [(s.name, s, p.unit) for s, p in zip(symbols, model.parameters)]
        )

    p = params("p", "model parameters", model.parameter_symbols)
    p_plant = params("p_plant", "plant parameters", model.parameter_symbols)
    p_ctrl = params("p_ctrl", "controller's model parameters", list(d.controller_parameters))
    input_unit = model.input_units[0]
    accel_unit = f"{coord.unit}/s^2"
    v = vector_argument(
        "v_cmd",
        "outer-loop input v (commanded acceleration)",
        [("v", d.computed_torque.outer_input[0], accel_unit)],
    )
    track = d.tracking
    x_ref = vector_argument(
        "x_ref",
        "reference state",
        [
            (track.reference[0].name, track.reference[0], coord.unit),
            (track.reference[1].name, track.reference[1], coord.rate_unit),
        ],
    )
    a_ref = vector_argument(
        "a_ref",
        "reference acceleration",
        [(track.reference_acceleration[0].name, track.reference_acceleration[0], accel_unit)],
    )
    K = vector_argument(
        "K", "feedback gains [K1, K2]", [("K1", track.gains[0], "1/s^2"), ("K2", track.gains[1], "1/s")]
    )
    xdot_units = [coord.rate_unit, accel_unit]

    def out_vector(name: str, description: str, exprs: sp.Matrix, units: list[str]):
        return vector_argument(
            name, description, [(f"{name}[{i}]", e, units[i]) for i, e in enumerate(exprs)]
        )

    tau_out = lambda expr: vector_argument("u", "input torque", [("tau", expr, input_unit)])  # noqa: E731
    eig_parts_x = eigenvalue_parts(
        d.linear.trace / 2, d.linear.trace**2 / 4 - d.linear.determinant, d.linear.determinant
    )
    k1, k2 = track.gains
    eig_parts_e = eigenvalue_parts(-k2 / 2, k2**2 / 4 - k1, k1)
    _check_parts(
        "11",
        eig_parts_x,
        d.linear.eigenvalues,
        sorted(dyn.state.free_symbols | set(model.parameter_symbols), key=str),
    )
    _check_parts("19", eig_parts_e, track.error_eigenvalues, list(track.gains))

    to_ctrl = dict(zip(model.parameter_symbols, d.controller_parameters))
    law_ctrl = track.law[0].xreplace(to_ctrl)
    closed_xdot = dyn.xdot.subs(dict(zip(dyn.inputs, [law_ctrl])))

    ref = d.reference
    _paper_reference_check(ref)
    ref_args = vector_argument(
        "ref",
        "sinusoid: offset + amplitude cos(angular_frequency t + phase)",
        [(s.name, s, unit) for s, unit in zip(ref.parameters, [coord.unit, "rad/s", "rad", coord.unit])],
    )
    t_arg = vector_argument("time", "time", [("t", ref.time, "s")])
    Q1, Q2 = d.lq.state_weights
    R = d.lq.input_weight
    energy_unit = "J"
    k_arg = vector_argument("index", "equilibrium index k (an integer)", [("k", d.family.index, "1")])
    functions = [
        Function(
            "xdot",
            "state derivative f(x) + g(x) u",
            "eq. (6)-(7)",
            (x, u, p),
            (out_vector("xdot", "dx/dt", dyn.xdot, xdot_units),),
        ),
        Function(
            "f",
            "drift vector field f(x)",
            "eq. (7)",
            (x, p),
            (out_vector("f_x", "f(x)", dyn.drift, xdot_units),),
        ),
        Function(
            "g",
            "input vector field g(x)",
            "eq. (7)",
            (x, p),
            (out_vector("g_x", "g(x)", dyn.input_field, ["rad/s/(N*m)"] * 2),),
        ),
        Function(
            "jacobian_x",
            "Jacobian of f(x) + g(x) u in x",
            "eq. (9)",
            (x, u, p),
            (matrix_argument("A", "d xdot / d x", dyn.xdot.jacobian(dyn.state), "1/s, 1/s^2"),),
        ),
        Function(
            "jacobian_u",
            "Jacobian of f(x) + g(x) u in u",
            "eq. (7)",
            (x, u, p),
            (matrix_argument("B", "d xdot / d u", dyn.xdot.jacobian(dyn.inputs), "rad/s^2/(N*m)"),),
        ),
        Function(
            "inverse_dynamics",
            "torque for a given acceleration, M qdd + C qd + G + F",
            "eq. (5)",
            (x, vector_argument("qdd", "acceleration", [(coord.qdd.name, coord.qdd, accel_unit)]), p),
            (tau_out((dyn.input_map.inv() * dyn.generalised_forces)[0]),),
        ),
        Function(
            "energy",
            "kinetic, potential and total energy",
            "eq. (3)-(4)",
            (x, p),
            (
                out_vector(
                    "energy",
                    "[K, P, K + P]",
                    sp.Matrix([dyn.kinetic, dyn.potential, dyn.kinetic + dyn.potential]),
                    [energy_unit] * 3,
                ),
            ),
        ),
        Function(
            "equilibrium",
            "the equilibrium x(k) of the family",
            "eq. (8)",
            (k_arg,),
            (out_vector("x", "equilibrium state", d.family.state, [coord.unit, coord.rate_unit]),),
        ),
        Function(
            "trace_det",
            "trace T and determinant D of the Jacobian of f",
            "eq. (10)-(11)",
            (x, p),
            (
                out_vector(
                    "TD", "[T, D]", sp.Matrix([d.linear.trace, d.linear.determinant]), ["1/s", "1/s^2"]
                ),
            ),
        ),
        Function(
            "jacobian_eigenvalues",
            "eigenvalues of the Jacobian of f, rows [re, im]",
            "eq. (11)",
            (x, p),
            (matrix_argument("eig", "eigenvalues", eig_parts_x, "1/s"),),
        ),
        Function(
            "computed_torque",
            "computed torque alpha(x) + beta(x) v",
            "eq. (12)",
            (x, v, p),
            (tau_out(d.computed_torque.law[0]),),
        ),
        Function(
            "tracking_control",
            "LQ computed-torque tracking law",
            "eq. (12), (17)",
            (x, x_ref, a_ref, K, p),
            (tau_out(track.law[0]),),
        ),
        Function(
            "closed_loop",
            "plant driven by the tracking law of the controller's model",
            "eq. (6), (12), (17)",
            (x, x_ref, a_ref, K, p_plant, p_ctrl),
            (out_vector("xdot", "dx/dt", closed_xdot, xdot_units), tau_out(law_ctrl)),
        ),
        Function(
            "closed_loop_jacobian",
            "Jacobian in x of the plant driven by the tracking law of the controller's model",
            "eq. (6), (12), (17)",
            (x, x_ref, a_ref, K, p_plant, p_ctrl),
            (matrix_argument("A", "d xdot / d x", closed_xdot.jacobian(dyn.state), "1/s, 1/s^2"),),
        ),
        Function(
            "lq_gains",
            "LQ gains of the Brunovsky form for Q = diag(Q1, Q2), R",
            "eq. (16)",
            (
                vector_argument(
                    "weights", "LQ weights [Q1, Q2, R] of eq. (15)", [(s.name, s, "1") for s in (Q1, Q2, R)]
                ),
            ),
            (out_vector("K", "[K1, K2]", d.lq.gains.T, ["1/s^2", "1/s"]),),
        ),
        Function(
            "error_matrix",
            "closed-loop error dynamics matrix",
            "eq. (18)",
            (K,),
            (matrix_argument("A_e", "d[e, de]/dt = A_e [e, de]", track.error_matrix, "1/s, 1/s^2"),),
        ),
        Function(
            "error_eigenvalues",
            "closed-loop error eigenvalues, rows [re, im]",
            "eq. (19)",
            (K,),
            (matrix_argument("eig", "eigenvalues", eig_parts_e, "1/s"),),
        ),
        Function(
            "reference_sinusoid",
            "sinusoidal reference and its exact derivatives",
            "section IV",
            (t_arg, ref_args),
            (
                out_vector(
                    "x_ref",
                    "[q_d, dq_d/dt]",
                    sp.Matrix([ref.position, ref.velocity]),
                    [coord.unit, coord.rate_unit],
                ),
                out_vector("a_ref", "[d2q_d/dt2]", sp.Matrix([ref.acceleration]), [accel_unit]),
            ),
        ),
    ]
    return functions + _inner_loop_variants(functions)


# What the simulation loop evaluates at every RK4 stage, and which inputs stay fixed over a run.
INNER_LOOP = {
    "closed_loop": ("K", "p_plant", "p_ctrl"),
    "tracking_control": ("K", "p"),
    "xdot": ("p",),
    "reference_sinusoid": ("ref",),
}


def _inner_loop_variants(functions: list[Function]) -> list[Function]:
    """``_prepare``/``_prepared`` pairs of the functions a simulation evaluates every stage."""
    by_name = {fn.name: fn for fn in functions}
    return [part for name, fixed in INNER_LOOP.items() for part in hoisted(by_name[name], fixed)]
