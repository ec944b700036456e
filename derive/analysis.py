"""Open-loop analysis of any Dynamics: equilibria, Jacobian, linearisation, eigenvalues, class.

Section II.B of the paper: equilibria solve f(x) = 0 with u = 0 (eq. (8)), the Jacobian of f
(eq. (9)) evaluated there is the linearisation (eq. (10)), whose trace T and determinant D give
the eigenvalues (eq. (11)) and the phase-portrait class.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import mpmath
import sympy as sp

from derive.euler_lagrange import Dynamics


class DerivationError(RuntimeError):
    """The algebra did not give what a step requires; the message names the equation."""


@dataclass(frozen=True)
class EquilibriumFamily:
    """Equilibria ``state`` as a function of the integer ``index`` k (for the pendulum (k pi, 0))."""

    index: sp.Basic  # k, integer (a column of them for several coordinates)
    state: sp.Matrix  # x(k)


@dataclass(frozen=True)
class Linearisation:
    """The Jacobian of f, and at the equilibria its trace, determinant and eigenvalues."""

    jacobian: sp.Matrix  # eq. (9), a function of x
    at_equilibrium: sp.Matrix  # eq. (10), a function of k
    trace: sp.Expr  # T
    determinant: sp.Expr  # D
    eigenvalues: sp.Matrix  # eq. (11), a function of x through T and D


def _affine_family(solutions: sp.Set, index: sp.Symbol) -> sp.Expr:
    """Write a union of sets ``{c_i + P n}`` as one family ``c_0 + s k`` when the c_i are evenly spaced."""
    parts = solutions.args if isinstance(solutions, sp.Union) else (solutions,)
    offsets, periods = [], set()
    for part in parts:
        if not (isinstance(part, sp.ImageSet) and part.base_sets == (sp.Integers,)):
            raise DerivationError(f"eq. (8): equilibria {solutions} are not integer families")
        (n,) = part.lamda.variables
        expr = sp.expand(part.lamda.expr)
        period = sp.diff(expr, n)
        if sp.diff(period, n) != 0:
            raise DerivationError(f"eq. (8): equilibria {part} are not affine in the integer index")
        periods.add(period)
        offsets.append(expr.subs(n, 0))
    if len(periods) != 1:
        raise DerivationError(f"eq. (8): equilibrium families {solutions} have different periods")
    (period,) = periods
    offsets = sorted(offsets, key=lambda c: float(c))
    step = period / len(offsets)
    if any(sp.simplify(c - offsets[0] - i * step) != 0 for i, c in enumerate(offsets)):
        raise DerivationError(f"eq. (8): equilibria {solutions} are not evenly spaced")
    return offsets[0] + step * index


def equilibria(dyn: Dynamics, index: sp.Symbol) -> EquilibriumFamily:
    """Solve f(x) = 0 with u = 0 over the reals (eq. (8)) for one coordinate, from the closed-form
    f (several coordinates: :func:`lattice_equilibria`)."""
    model = dyn.model
    if dyn.drift is None:
        raise DerivationError("eq. (8): solveset needs the closed-form f of one coordinate")
    q, qd = model.q[0], model.qd[0]
    rest = dyn.drift.subs(qd, 0)
    if rest[0] != 0:
        raise DerivationError("eq. (8): the velocity row of f does not vanish at zero velocity")
    solutions = sp.solveset(rest[1], q, sp.S.Reals)
    return EquilibriumFamily(index, sp.Matrix([_affine_family(solutions, index), 0]))


def linearise(dyn: Dynamics, family: EquilibriumFamily) -> Linearisation:
    """The Jacobian of f (eq. (9)), at the equilibria (eq. (10)), with T, D and eq. (11)."""
    if dyn.drift is None:
        raise DerivationError("eq. (9): the closed-form Jacobian needs the closed-form f of one coordinate")
    jacobian = sp.simplify(dyn.drift.jacobian(dyn.state))
    at_equilibrium = sp.simplify(jacobian.subs(dict(zip(dyn.state, family.state))))
    trace, determinant = sp.simplify(jacobian.trace()), sp.simplify(jacobian.det())
    root = sp.sqrt(trace**2 / 4 - determinant)
    eigenvalues = sp.Matrix([trace / 2 + root, trace / 2 - root])
    lam = sp.Dummy("lambda")
    charpoly = (lam * sp.eye(jacobian.shape[0]) - jacobian).det()
    for root_value in eigenvalues:
        if sp.simplify(charpoly.subs(lam, root_value)) != 0:
            raise DerivationError("eq. (11): the eigenvalues do not solve the characteristic polynomial")
    return Linearisation(jacobian, at_equilibrium, trace, determinant, eigenvalues)


def classify(trace: sp.Expr, determinant: sp.Expr) -> str:
    """The phase-portrait class of a planar linear system from its trace and determinant (eq. (11)).

    The paper lists saddle, node and spiral; the boundary cases (D = 0, T = 0, D = T^2/4) are named
    too. Works on numbers and on expressions whose signs the assumptions decide.
    """
    T, D = sp.sympify(trace), sp.sympify(determinant)
    disc = sp.simplify(T**2 / 4 - D)
    stability = "stable" if T.is_negative else "unstable" if T.is_positive else None
    if D.is_negative:
        return "saddle"
    if D.is_zero:
        return "degenerate (non-isolated equilibria)"
    if D.is_positive and T.is_zero:
        return "center"
    if D.is_positive and stability is not None:
        if disc.is_positive:
            return f"{stability} node"
        if disc.is_zero:
            return f"{stability} degenerate node"
        if disc.is_negative:
            return f"{stability} spiral"
    raise DerivationError(f"eq. (11): cannot decide the class for T = {T}, D = {D}")


@dataclass(frozen=True)
class Configuration:
    """An equilibrium configuration q̄ (u = 0, qd = 0) and the matrices of its linearisation,
    ``M(q̄) dq'' + F dq' + S dq = 0``, i.e. ``A = [[0, I], [-M^-1 S, -M^-1 F]]`` (eq. (10))."""

    angles: tuple[sp.Expr, ...]
    mass_matrix: sp.Matrix  # M(q̄)
    stiffness: sp.Matrix  # dG/dq at q̄
    damping: sp.Matrix  # dF/dqd

    def state_matrix(self) -> sp.Matrix:
        n = len(self.angles)
        m_inv = self.mass_matrix.inv()
        return sp.Matrix.vstack(
            sp.Matrix.hstack(sp.zeros(n), sp.eye(n)),
            sp.Matrix.hstack(-m_inv * self.stiffness, -m_inv * self.damping),
        )


def lattice_equilibria(
    dyn: Dynamics, index: list[sp.Symbol]
) -> tuple[EquilibriumFamily, list[Configuration]]:
    """Equilibria ``q = pi k``, k in Z^n, of a chain of revolute joints (eq. (8) for n coordinates).

    Checked, not assumed: the velocity terms vanish at rest, G vanishes at each of the 2^n
    configurations in {0, pi}^n and is 2 pi-periodic in every coordinate, so every q = pi k is an
    equilibrium. (That there are no others follows from the model's geometry; for the planar arm
    its docstring gives the argument.)
    """
    model = dyn.model
    rest = {v: 0 for v in model.qd}
    if (dyn.bias.subs(rest) - dyn.gravity).applyfunc(sp.simplify) != sp.zeros(dyn.dof, 1):
        raise DerivationError("eq. (8): the velocity terms do not vanish at rest")
    for qi in model.q:
        shifted = dyn.gravity.subs(qi, qi + 2 * sp.pi)
        if (shifted - dyn.gravity).applyfunc(sp.simplify) != sp.zeros(dyn.dof, 1):
            raise DerivationError(f"eq. (8): G is not 2 pi-periodic in {qi}")
    stiffness = dyn.gravity.jacobian(model.q)
    damping = dyn.friction.jacobian(model.qd).subs(rest)
    configurations = []
    for angles in itertools.product((sp.S.Zero, sp.pi), repeat=dyn.dof):
        at = dict(zip(model.q, angles))
        if dyn.gravity.subs(at).applyfunc(sp.simplify) != sp.zeros(dyn.dof, 1):
            raise DerivationError(f"eq. (8): q = {angles} is not an equilibrium")
        configurations.append(
            Configuration(
                angles,
                dyn.mass_matrix.subs(at).applyfunc(sp.simplify),
                stiffness.subs(at).applyfunc(sp.simplify),
                damping,
            )
        )
    state = sp.Matrix([*(sp.pi * k for k in index), *([0] * dyn.dof)])
    return EquilibriumFamily(sp.Matrix(index), state), configurations


def numeric_eigenvalues(matrix: sp.Matrix, at: dict[sp.Symbol, float]) -> list[complex]:
    """Eigenvalues of ``matrix`` at numeric parameters, to double precision (30-digit arithmetic)."""
    with mpmath.workdps(30):
        values = mpmath.eig(mpmath.matrix(matrix.subs(at).evalf(30).tolist()), left=False, right=False)
    return sorted((complex(v) for v in values), key=lambda z: (-z.real, -z.imag))


def stability_class(eigenvalues: list[complex], tol: float = 1e-12) -> str:
    """'stable' when every eigenvalue has a negative real part, else 'unstable (k unstable
    directions)'; a zero real part (within ``tol`` of the largest magnitude) is 'marginal'."""
    scale = max((abs(z) for z in eigenvalues), default=1.0) or 1.0
    unstable = sum(z.real > tol * scale for z in eigenvalues)
    marginal = sum(abs(z.real) <= tol * scale for z in eigenvalues)
    if unstable:
        return f"unstable ({unstable} unstable direction{'s' if unstable > 1 else ''})"
    return "marginal" if marginal else "stable"
