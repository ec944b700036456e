"""The generic dynamics stage: for any model, the plant's generated functions with derived units.

:func:`dynamics_functions` prints the state derivative, its Jacobians in x and u, inverse and
forward dynamics, M, h, the energies and the equilibria of every model; the units of every
argument come from the model's coordinate, input and parameter units (:mod:`derive.units`).
How ``M qdd = B u - h`` is solved is a :class:`Solver`, chosen once per model by :func:`solver`:
:class:`ClosedForm` for one coordinate, where the paper's closed forms exist (f(x), g(x) of
eq. (7), the trace, determinant and eigenvalues of eq. (10)-(11)) and are printed as they are;
:class:`Factorised` otherwise, whose one LDL^T factorisation of M (:mod:`derive.linear_solve`)
every function that solves with M shares. This module is the one place that tells the two apart:
a controller design solves through the solver it is given.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import sympy as sp

from derive import units
from derive.analysis import DerivationError
from derive.codegen import Argument, Function, matrix_argument, vector_argument
from derive.euler_lagrange import Dynamics
from derive.linear_solve import Definitions, Factorisation, factorise
from derive.model import LagrangianModel
from derive.units import Unit

if TYPE_CHECKING:
    from derive.pipeline import Derivation


def equal_expressions(a: sp.Expr, b: sp.Expr) -> bool:
    """a == b, also for nested radicals simplify cannot denest: equal squares and the same sign."""
    if sp.simplify(a - b) == 0:
        return True
    same_sign = (a.is_nonnegative and b.is_nonnegative) or (a.is_nonpositive and b.is_nonpositive)
    return bool(same_sign) and sp.simplify(a**2 - b**2) == 0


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


def check_parts(label: str, parts: sp.Matrix, eigenvalues: sp.Matrix, symbols: list[sp.Symbol]) -> None:
    """The real/imaginary split equals the complex eigenvalues, at seeded points of both signs."""
    rng = random.Random(label)
    for _ in range(20):
        point = {s: rng.uniform(0.01, 30.0) if s.is_positive else rng.uniform(-30.0, 30.0) for s in symbols}
        for row in range(2):
            split = complex(parts[row, 0].subs(point)) + 1j * complex(parts[row, 1].subs(point))
            exact = complex(eigenvalues[row].subs(point).evalf(30))
            if abs(split - exact) > 1e-12 * max(1.0, abs(exact)):
                raise DerivationError(f"eq. ({label}): real/imaginary parts {split} differ from {exact}")


# ----------------------------------------------------------------------------- units and arguments


@dataclass(frozen=True)
class Signals:
    """The model's vectors as generated-function arguments, and the units derived for them."""

    x: Argument
    q: Argument
    u: Argument
    p: Argument
    qdd: Argument
    coordinate: tuple[Unit, ...]  # of each q_i, as the model declares it
    rate: tuple[Unit, ...]  # of each dq_i/dt
    acceleration: tuple[Unit, ...]  # of each d2q_i/dt2: coordinate / s^2
    input: tuple[Unit, ...]  # of each u_j, as the model declares it
    force: tuple[Unit, ...]  # of each generalised force (dL/dq_i): energy per coordinate unit

    @property
    def state(self) -> list[Unit]:
        return [*self.coordinate, *self.rate]

    @property
    def xdot(self) -> list[Unit]:
        return [*self.rate, *self.acceleration]

    def texts(self, which: list[Unit] | tuple[Unit, ...]) -> list[str]:
        return [u.text for u in which]

    def state_jacobian(self) -> str:
        """The unit of d xdot / d x: those of its acceleration rows (the others are 0 and I)."""
        return units.summary([a / s for a in self.acceleration for s in self.state])

    def inertia(self) -> str:
        """The unit of M(q): generalised force per acceleration, in SI base units (``kg*m^2``)."""
        return units.summary([(f / a).base() for f in self.force for a in self.acceleration])

    def input_jacobian(self) -> str:
        """The unit of d xdot / d u: those of its acceleration rows (the others are 0)."""
        return units.summary([a.per(u) for a in self.acceleration for u in self.input])


def parameter_argument(
    model: LagrangianModel, name: str, description: str, symbols: list[sp.Symbol]
) -> Argument:
    """The parameter vector (the model's, or the controller's copy ``symbols``) with its units."""
    return vector_argument(
        name, description, [(s.name, s, p.unit) for s, p in zip(symbols, model.parameters)]
    )


def out_vector(name: str, description: str, exprs: sp.Matrix, unit_texts: list[str]) -> Argument:
    """An output vector whose elements are ``name[i]``."""
    return vector_argument(
        name, description, [(f"{name}[{i}]", e, unit_texts[i]) for i, e in enumerate(exprs)]
    )


def torque_out(model: LagrangianModel, exprs: sp.Matrix) -> Argument:
    """An output in the model's inputs, named and united as they are."""
    return vector_argument(
        "u",
        "input torque",
        [(s.name, e, unit) for s, e, unit in zip(model.inputs, exprs, model.input_units)],
    )


def signals(model: LagrangianModel) -> Signals:
    """The arguments of the generated functions, with units derived from the model's own."""
    coords = model.coordinates
    coordinate = tuple(units.parse(c.unit) for c in coords)
    rate = tuple(units.parse(c.rate_unit) for c in coords)
    for c, q, r in zip(coords, coordinate, rate):
        if not r.same_dimension(q / units.SECOND):
            raise DerivationError(f"coordinate {c.q}: rate unit {c.rate_unit!r} is not {c.unit!r} per second")
    acceleration = tuple(q / units.SECOND**2 for q in coordinate)
    inputs = tuple(units.parse(u) for u in model.input_units)
    force = tuple(units.generalised_force(q) for q in coordinate)
    for j, unit in enumerate(inputs):
        for i in range(len(coords)):
            entry = model.input_map[i, j]
            if entry.is_number and entry != 0 and not unit.same_dimension(force[i]):
                raise DerivationError(
                    f"input {model.inputs[j]} [{unit}] drives coordinate {coords[i].q}, whose "
                    f"generalised force is in {force[i]}"
                )
    return Signals(
        x=vector_argument(
            "x",
            "state [q, dq/dt]",
            [(c.q.name, c.q, c.unit) for c in coords] + [(c.qd.name, c.qd, c.rate_unit) for c in coords],
        ),
        q=vector_argument("q", "coordinates", [(c.q.name, c.q, c.unit) for c in coords]),
        u=vector_argument(
            "u", "input", [(s.name, s, unit) for s, unit in zip(model.inputs, model.input_units)]
        ),
        p=parameter_argument(model, "p", "model parameters", model.parameter_symbols),
        qdd=vector_argument(
            "qdd", "acceleration", [(c.qdd.name, c.qdd, a.text) for c, a in zip(coords, acceleration)]
        ),
        coordinate=coordinate,
        rate=rate,
        acceleration=acceleration,
        input=inputs,
        force=force,
    )


# ----------------------------------------------------------------------------- solving M qdd = B u - h


@dataclass(frozen=True)
class Solved:
    """Accelerations, and the definitions they are printed from (none in closed form)."""

    definitions: Definitions
    qdd: sp.Matrix


class Solver(Protocol):
    """How the generated functions solve ``M qdd = forces - h``."""

    def forward(self, forces: sp.Matrix) -> Solved:
        """qdd for the generalised forces ``forces`` (B u)."""
        ...

    def driven(self, torque: sp.Matrix) -> tuple[Definitions, sp.Matrix, sp.Matrix]:
        """The plant driven by the input expression ``torque``: definitions, qdd, and the torque as
        the outputs print it."""
        ...

    def state_jacobian(self, forces: sp.Matrix) -> tuple[Definitions, sp.Matrix]:
        """d xdot / d x for ``M qdd = forces(x) - h(x)``."""
        ...

    def input_jacobian(self) -> tuple[Definitions, sp.Matrix]:
        """d xdot / d u of the plant."""
        ...

    def vector_fields(self, s: Signals) -> list[Function]:
        """The functions of eq. (7), f(x) and g(x), where they exist in closed form."""
        ...

    def linearisation(self, d: Derivation, s: Signals) -> list[Function]:
        """The functions of eq. (10)-(11), where they exist in closed form."""
        ...


def _state_matrix(dyn: Dynamics, acceleration_jacobian: sp.Matrix) -> sp.Matrix:
    n = dyn.dof
    return sp.Matrix.vstack(sp.Matrix.hstack(sp.zeros(n), sp.eye(n)), acceleration_jacobian)


@dataclass(frozen=True)
class ClosedForm:
    """One coordinate: M^-1 is 1/M, so f(x) and g(x) of eq. (7) are expressions and every solve
    is printed inline; the paper's closed forms of eq. (7), (10)-(11) are generated too."""

    dyn: Dynamics

    def _fields(self) -> tuple[sp.Matrix, sp.Matrix]:
        assert self.dyn.drift is not None and self.dyn.input_field is not None
        return self.dyn.drift, self.dyn.input_field

    def forward(self, forces: sp.Matrix) -> Solved:
        drift, field = self._fields()
        inputs = self.dyn.input_map.inv() * forces  # eq. (7) is written in u
        return Solved([], (drift + field * inputs)[self.dyn.dof :, :])

    def driven(self, torque: sp.Matrix) -> tuple[Definitions, sp.Matrix, sp.Matrix]:
        return [], self.forward(self.dyn.input_map * torque).qdd, torque

    def state_jacobian(self, forces: sp.Matrix) -> tuple[Definitions, sp.Matrix]:
        xdot = sp.Matrix.vstack(self.dyn.model.qd, self.forward(forces).qdd)
        return [], xdot.jacobian(self.dyn.state)

    def input_jacobian(self) -> tuple[Definitions, sp.Matrix]:
        return [], self.dyn.xdot.jacobian(self.dyn.inputs)

    def vector_fields(self, s: Signals) -> list[Function]:
        drift, field = self._fields()
        return [
            Function(
                "f",
                "drift vector field f(x)",
                "eq. (7)",
                (s.x, s.p),
                (out_vector("f_x", "f(x)", drift, s.texts(s.xdot)),),
            ),
            Function(
                "g",
                "input vector field g(x)",
                "eq. (7)",
                (s.x, s.p),
                (out_vector("g_x", "g(x)", field, [r.per(s.input[0]).text for r in s.xdot]),),
            ),
        ]

    def linearisation(self, d: Derivation, s: Signals) -> list[Function]:
        lin = d.linear
        if lin is None:
            return []
        parts = eigenvalue_parts(lin.trace / 2, lin.trace**2 / 4 - lin.determinant, lin.determinant)
        check_parts(
            "11",
            parts,
            lin.eigenvalues,
            sorted(self.dyn.state.free_symbols | set(d.model.parameter_symbols), key=str),
        )
        trace = s.acceleration[0] / s.rate[0]  # the diagonal of the Jacobian: d qdd / d qd
        eigenvalue = units.SECOND**-1
        return [
            Function(
                "trace_det",
                "trace T and determinant D of the Jacobian of f",
                "eq. (10)-(11)",
                (s.x, s.p),
                (
                    out_vector(
                        "TD", "[T, D]", sp.Matrix([lin.trace, lin.determinant]), [trace.text, (trace**2).text]
                    ),
                ),
            ),
            Function(
                "jacobian_eigenvalues",
                "eigenvalues of the Jacobian of f, rows [re, im]",
                "eq. (11)",
                (s.x, s.p),
                (matrix_argument("eig", "eigenvalues", parts, eigenvalue.text),),
            ),
        ]


@dataclass(frozen=True)
class Factorised:
    """Several coordinates: ``M qdd = rhs`` by the unrolled LDL^T of M, factorised once here and
    shared by every solve (each function prints the factors, then its own solves)."""

    dyn: Dynamics
    factors: Factorisation

    def forward(self, forces: sp.Matrix) -> Solved:
        fact = self.factors.fork()
        qdd = fact.solve(forces - self.dyn.bias, "qdd")
        return Solved(fact.definitions, qdd)

    def driven(self, torque: sp.Matrix) -> tuple[Definitions, sp.Matrix, sp.Matrix]:
        # the torque once, by name, then the plant's solve
        commanded = [sp.Symbol(f"{s.name}_cmd", real=True) for s in self.dyn.model.inputs]
        solved = self.forward(self.dyn.input_map * sp.Matrix(commanded))
        return list(zip(commanded, torque)) + solved.definitions, solved.qdd, sp.Matrix(commanded)

    def state_jacobian(self, forces: sp.Matrix) -> tuple[Definitions, sp.Matrix]:
        # M dqdd/dx_k = d(forces - h)/dx_k - (dM/dx_k) qdd, each column with the same factors
        dyn, fact = self.dyn, self.factors.fork()
        rhs = forces - dyn.bias
        qdd = fact.solve(rhs, "qdd")
        columns = [
            fact.solve(rhs.diff(xk) - dyn.mass_matrix.diff(xk) * qdd, f"d{k}_")
            for k, xk in enumerate(dyn.state)
        ]
        return fact.definitions, _state_matrix(dyn, sp.Matrix.hstack(*columns))

    def input_jacobian(self) -> tuple[Definitions, sp.Matrix]:
        dyn, fact = self.dyn, self.factors.fork()
        columns = [fact.solve(dyn.input_map[:, j], f"b{j}_") for j in range(dyn.input_map.shape[1])]
        return fact.definitions, sp.Matrix.vstack(
            sp.zeros(dyn.dof, dyn.inputs.shape[0]), sp.Matrix.hstack(*columns)
        )

    def vector_fields(self, s: Signals) -> list[Function]:
        return []

    def linearisation(self, d: Derivation, s: Signals) -> list[Function]:
        return []


def solver(dyn: Dynamics) -> Solver:
    """The closed form where the engine has f(x) and g(x) (one coordinate), else the factorisation."""
    if dyn.drift is not None and dyn.input_field is not None:
        return ClosedForm(dyn)
    return Factorised(dyn, factorise(dyn.mass_matrix, "ldl_"))


# ----------------------------------------------------------------------------- the functions


def dynamics_functions(d: Derivation, s: Signals, solve: Solver) -> list[Function]:
    """The plant of any model: state derivative, Jacobians, inverse and forward dynamics, M, h,
    energy, equilibria, and the closed forms of eq. (7), (10)-(11) where the solver has them."""
    model, dyn = d.model, d.dynamics
    open_loop = solve.forward(dyn.input_map * sp.Matrix(model.inputs))
    jacobian_x = solve.state_jacobian(dyn.input_map * sp.Matrix(model.inputs))
    jacobian_u = solve.input_jacobian()
    indices = list(d.family.index) if isinstance(d.family.index, sp.MatrixBase) else [d.family.index]
    k_arg = vector_argument(
        "index", "equilibrium index k of each coordinate (integers)", [(k.name, k, "1") for k in indices]
    )
    if model.fully_actuated:
        inverse = torque_out(model, dyn.input_torques)
        inverse_text = "torque for a given acceleration, M qdd + C qd + G + F"
    else:  # B u cannot be solved for u: the generalised forces the inputs would have to supply
        inverse = out_vector(
            "Q", "generalised forces M qdd + h (= B u)", dyn.generalised_forces, s.texts(s.force)
        )
        inverse_text = "generalised forces for a given acceleration, M qdd + C qd + G + F"
    bias_units = list(model.input_units) if model.fully_actuated else s.texts(s.force)
    energy = sp.Matrix([dyn.kinetic, dyn.potential, dyn.kinetic + dyn.potential])
    return [
        Function(
            "xdot",
            "state derivative f(x) + g(x) u",
            "eq. (6)-(7)",
            (s.x, s.u, s.p),
            (out_vector("xdot", "dx/dt", sp.Matrix.vstack(model.qd, open_loop.qdd), s.texts(s.xdot)),),
            definitions=tuple(open_loop.definitions),
        ),
        *solve.vector_fields(s),
        Function(
            "jacobian_x",
            "Jacobian of f(x) + g(x) u in x",
            "eq. (9)",
            (s.x, s.u, s.p),
            (matrix_argument("A", "d xdot / d x", jacobian_x[1], s.state_jacobian()),),
            definitions=tuple(jacobian_x[0]),
        ),
        Function(
            "jacobian_u",
            "Jacobian of f(x) + g(x) u in u",
            "eq. (7)",
            (s.x, s.u, s.p),
            (matrix_argument("B", "d xdot / d u", jacobian_u[1], s.input_jacobian()),),
            definitions=tuple(jacobian_u[0]),
        ),
        Function("inverse_dynamics", inverse_text, "eq. (5)", (s.x, s.qdd, s.p), (inverse,)),
        Function(
            "forward_dynamics",
            "acceleration for a given torque: the solution of M qdd = B u - h",
            "eq. (5)",
            (s.x, s.u, s.p),
            (out_vector("qdd", "d2q/dt2", open_loop.qdd, s.texts(s.acceleration)),),
            definitions=tuple(open_loop.definitions),
        ),
        Function(
            "mass_matrix",
            "mass matrix M(q)",
            "eq. (5)",
            (s.q, s.p),
            (matrix_argument("M", "M(q), symmetric positive definite", dyn.mass_matrix, s.inertia()),),
        ),
        Function(
            "bias_forces",
            "Coriolis, centrifugal, gravity and friction forces h = C qd + G + F",
            "eq. (5)",
            (s.x, s.p),
            (out_vector("h", "h(q, qd)", dyn.bias, bias_units),),
        ),
        Function(
            "energy",
            "kinetic, potential and total energy",
            "eq. (3)-(4)",
            (s.x, s.p),
            (out_vector("energy", "[K, P, K + P]", energy, [units.JOULE.text] * 3),),
        ),
        Function(
            "equilibrium",
            "the equilibrium x(k) of the family",
            "eq. (8)",
            (k_arg,),
            (out_vector("x", "equilibrium state", d.family.state, s.texts(s.state)),),
        ),
        *solve.linearisation(d, s),
    ]
