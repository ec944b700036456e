"""The sections of ``equations.md``: every checked result with the paper's equation number."""

from __future__ import annotations

import sympy as sp

from derive import analysis
from derive.document import Entry, Section
from derive.pipeline import Derivation


def latex_names(d: Derivation) -> dict[sp.Symbol, str]:
    """Dots for time derivatives and subscripts for the controller's and the reference's symbols."""
    names: dict[sp.Symbol, str] = {}
    for c in d.model.coordinates:
        base = sp.latex(c.q)
        names[c.qd], names[c.qdd] = rf"\dot{{{base}}}", rf"\ddot{{{base}}}"
    ref, acc = d.tracking.reference, d.tracking.reference_acceleration
    base = sp.latex(d.model.coordinates[0].q)
    names[ref[0]], names[ref[1]], names[acc[0]] = rf"{base}_d", rf"\dot{{{base}}}_d", rf"\ddot{{{base}}}_d"
    for p, pc in zip(d.model.parameters, d.controller_parameters):
        names[pc] = rf"\hat{{{sp.latex(p.symbol)}}}"
    names[d.tracking.error[1]] = r"\dot{e}"
    names.update(zip(d.reference.parameters, ("A", r"\omega", r"\varphi", "c")))
    return names


def _classification_notes(d: Derivation) -> tuple[str, ...]:
    """Classify the equilibria at the model's default parameters (eq. (11)'s list)."""
    at = d.model.defaults
    rest = dict(zip(d.dynamics.state, d.family.state))
    k = d.family.index
    notes = []
    for parity, value in (("even", 0), ("odd", 1)):
        T = sp.nsimplify(d.linear.trace.subs(rest).subs({k: value}).subs(at), rational=True)
        D = sp.nsimplify(d.linear.determinant.subs(rest).subs({k: value}).subs(at), rational=True)
        eig = [complex(e.subs(rest).subs({k: value}).subs(at).evalf(30)) for e in d.linear.eigenvalues]
        shown = ", ".join(f"{e.real:.4f}{e.imag:+.4f}j" for e in eig)
        notes.append(
            f"{parity} k at the default parameters: T = {float(T):.6g}, D = {float(D):.6g}: "
            f"{analysis.classify(T, D)} (eigenvalues {shown})."
        )
    return tuple(notes)


def sections(d: Derivation) -> list[Section]:
    dyn, lin, ct, track = d.dynamics, d.linear, d.computed_torque, d.tracking
    model = d.model
    q = model.coordinates[0]
    rest = dict(zip(dyn.state, d.family.state))
    defaults = ", ".join(f"{p.name} = {p.default} {p.unit}" for p in model.parameters)
    return [
        Section(
            "Model",
            f"{model.title}. Parameters and defaults: {defaults}. Coordinates: "
            + ", ".join(f"{c.q.name} [{c.unit}] ({c.description})" for c in model.coordinates)
            + ".",
        ),
        Section(
            "Dynamics (section II.A)",
            "Euler–Lagrange with a Rayleigh dissipation function for the viscous friction.",
            (
                Entry(
                    "1",
                    "position of the point mass",
                    r"\begin{bmatrix}x\\y\end{bmatrix}",
                    "r",
                    model.bodies[0].position,
                ),
                Entry(
                    "2", "velocity", r"\begin{bmatrix}\dot x\\\dot y\end{bmatrix}", "rdot", dyn.velocities[0]
                ),
                Entry("3", "kinetic energy", r"\mathcal{K}", "K", dyn.kinetic),
                Entry("4", "potential energy", r"\mathcal{P}", "P", dyn.potential),
                Entry("4.R", "Rayleigh dissipation function", r"\mathcal{R}", "R_diss", model.dissipation),
                Entry(
                    "5",
                    "equation of motion",
                    r"\tau",
                    "tau",
                    (dyn.input_map.inv() * dyn.generalised_forces)[0],
                ),
                Entry("5.M", "mass matrix", "M", "M", dyn.mass_matrix),
                Entry("5.C", "Coriolis and centrifugal terms", r"C\dot q", "C_qd", dyn.coriolis),
                Entry("5.G", "gravity", "G", "G", dyn.gravity),
                Entry("5.F", "friction", "F", "F", dyn.friction),
                Entry("7.f", "drift", "f(x)", "f", dyn.drift),
                Entry("7.g", "input vector field", "g(x)", "g", dyn.input_field),
            ),
        ),
        Section(
            "Stability (section II.B)",
            "Equilibria solve f(x) = 0 with u = 0; the index k is any integer.",
            (
                Entry("8", "equilibria", r"\bar x", "xbar", d.family.state),
                Entry("9", "Jacobian of f", "J", "J", lin.jacobian),
                Entry("10", "linearisation at the equilibria", "A", "A", lin.at_equilibrium),
                Entry("10.T", "trace", "T", "T", sp.simplify(lin.trace.subs(rest))),
                Entry("10.D", "determinant", "D", "D", sp.simplify(lin.determinant.subs(rest))),
                Entry("11", "eigenvalues", r"\lambda_{1,2}", "lambda", lin.eigenvalues.subs(rest)),
            ),
            _classification_notes(d),
        ),
        Section(
            "Computed torque and LQ (section III)",
            "u = alpha(x) + beta(x) v cancels the dynamics; the Riccati equation of the double "
            "integrator with Q = diag(Q1, Q2) and R is solved symbolically and its positive-definite "
            "solution P kept.",
            (
                Entry("12", "computed torque", "u", "u", ct.law[0]),
                Entry("12.a", "alpha(x)", r"\alpha(x)", "alpha", ct.alpha[0]),
                Entry("12.b", "beta(x)", r"\beta(x)", "beta", ct.beta[0]),
                Entry("13.A", "Brunovsky A", "A", "A_brunovsky", ct.A),
                Entry("13.B", "Brunovsky B", "B", "B_brunovsky", ct.B),
                Entry(
                    "14",
                    f"controllability matrix (rank {d.controllability.rank()})",
                    r"\begin{bmatrix}B & AB\end{bmatrix}",
                    "ctrb",
                    d.controllability,
                ),
                Entry("16.P", "Riccati solution", "P", "P", d.lq.riccati),
                Entry("16", "LQ gains", "K", "K", d.lq.gains),
                Entry("17", "outer-loop tracking law", "v", "v", track.outer_law[0]),
                Entry("17.u", "applied torque", "u", "u_track", track.law[0]),
                Entry(
                    "18",
                    "closed-loop error dynamics",
                    r"\begin{bmatrix}\dot e\\\ddot e\end{bmatrix}",
                    "edot",
                    track.error_matrix * track.error,
                ),
                Entry(
                    "19", "closed-loop eigenvalues", r"\lambda_{1,2}", "lambda_cl", track.error_eigenvalues
                ),
            ),
        ),
        Section(
            "Reference (section IV)",
            "The sinusoid family with amplitude A, angular frequency omega, phase phi and offset c; "
            "the paper's reference is A = 1/10, omega = pi/2, phi = c = 0 (checked while deriving).",
            (
                Entry("IV.1", f"reference {q.q.name}", r"\theta_d", f"{q.q.name}_d", d.reference.position),
                Entry("IV.2", "reference rate", r"\dot\theta_d", f"d{q.q.name}_d", d.reference.velocity),
                Entry(
                    "IV.3",
                    "reference acceleration",
                    r"\ddot\theta_d",
                    f"dd{q.q.name}_d",
                    d.reference.acceleration,
                ),
            ),
        ),
        Section(
            "Misprints in the paper",
            "The derivation follows the physics where the paper's print disagrees with it.",
            (),
            model.misprints,
        ),
    ]
