"""The labelled results of a derivation: the sections of ``equations.md`` and what claims check.

One table feeds both: every entry carries the paper's equation number (or a sub-label of it,
"5.M"), a model's claims name those labels, and the document prints the same entries. A model
with several coordinates gets the generalised entries; the closed forms of one coordinate
(eq. (7), (9)-(11)) appear only where they exist.
"""

from __future__ import annotations

import sympy as sp

from derive import analysis
from derive.designs import collocated_pfl
from derive.designs.collocated_pfl import COLLOCATED_PFL, CollocatedPFLStage
from derive.document import Entry, Section
from derive.dynamics import equal_expressions
from derive.model import LagrangianModel
from derive.pipeline import Derivation


def latex_names(d: Derivation) -> dict[sp.Symbol, str]:
    """Dots for time derivatives and subscripts for the controller's and the reference's symbols."""
    names: dict[sp.Symbol, str] = {}
    n = d.dof
    for i, c in enumerate(d.model.coordinates):
        base = sp.latex(c.q)
        names[c.qd], names[c.qdd] = rf"\dot{{{base}}}", rf"\ddot{{{base}}}"
        if d.tracking is None:
            continue
        ref, acc = d.tracking.reference, d.tracking.reference_acceleration
        names[ref[i]], names[ref[n + i]], names[acc[i]] = (
            rf"{base}_d",
            rf"\dot{{{base}}}_d",
            rf"\ddot{{{base}}}_d",
        )
        names[d.tracking.error[n + i]] = r"\dot{e}" if n == 1 else rf"\dot{{e}}_{{{i + 1}}}"
    for p, pc in zip(d.model.parameters, d.controller_parameters):
        names[pc] = rf"\hat{{{sp.latex(p.symbol)}}}"
    for i, ref in enumerate(d.references):
        tail = "" if n == 1 else f"_{{{i + 1}}}"
        names.update(zip(ref.parameters, (f"A{tail}", rf"\omega{tail}", rf"\varphi{tail}", f"c{tail}")))
    return names


def _classification_notes(d: Derivation) -> tuple[str, ...]:
    """Classify the equilibria at the model's default parameters (eq. (11)'s list)."""
    at = d.model.defaults
    if d.linear is None:
        notes = []
        for config in d.configurations:
            eig = analysis.numeric_eigenvalues(config.state_matrix(), at)
            shown = ", ".join(f"{e.real:.4f}{e.imag:+.4f}j" for e in eig)
            angles = ", ".join("0" if a == 0 else "pi" for a in config.angles)
            notes.append(
                f"q = ({angles}) at the default parameters: {analysis.stability_class(eig)} "
                f"(eigenvalues {shown})."
            )
        return tuple(notes)
    lin = d.linear
    rest = dict(zip(d.dynamics.state, d.family.state))
    k = d.family.index
    notes = []
    for parity, value in (("even", 0), ("odd", 1)):
        T = sp.nsimplify(lin.trace.subs(rest).subs({k: value}).subs(at), rational=True)
        D = sp.nsimplify(lin.determinant.subs(rest).subs({k: value}).subs(at), rational=True)
        eig = [complex(e.subs(rest).subs({k: value}).subs(at).evalf(30)) for e in lin.eigenvalues]
        shown = ", ".join(f"{e.real:.4f}{e.imag:+.4f}j" for e in eig)
        notes.append(
            f"{parity} k at the default parameters: T = {float(T):.6g}, D = {float(D):.6g}: "
            f"{analysis.classify(T, D)} (eigenvalues {shown})."
        )
    return tuple(notes)


def _dynamics_entries(d: Derivation) -> tuple[Entry, ...]:
    dyn, model = d.dynamics, d.model
    single = len(model.bodies) == 1
    entries = []
    for i, (body, velocity) in enumerate(zip(model.bodies, dyn.velocities)):
        tail = "" if single else f".{i + 1}"
        entries += [
            Entry(
                f"1{tail}",
                f"position of {body.name}",
                r"\begin{bmatrix}x\\y\end{bmatrix}",
                f"r{tail}",
                body.position,
            ),
            Entry(
                f"2{tail}",
                f"velocity of {body.name}",
                r"\begin{bmatrix}\dot x\\\dot y\end{bmatrix}",
                f"rdot{tail}",
                velocity,
            ),
        ]
    inverse = dyn.input_torques
    entries += [
        Entry("3", "kinetic energy", r"\mathcal{K}", "K", dyn.kinetic),
        Entry("4", "potential energy", r"\mathcal{P}", "P", dyn.potential),
        Entry("4.R", "Rayleigh dissipation function", r"\mathcal{R}", "R_diss", model.dissipation),
        Entry("5", "equation of motion", r"\tau", "tau", inverse[0] if dyn.dof == 1 else inverse),
        Entry("5.M", "mass matrix", "M", "M", dyn.mass_matrix),
        *_rotor_entries(d),
        Entry("5.C", "Coriolis and centrifugal terms", r"C\dot q", "C_qd", dyn.coriolis),
        Entry("5.G", "gravity", "G", "G", dyn.gravity),
        Entry("5.F", "friction", "F", "F", dyn.friction),
    ]
    if dyn.drift is not None and dyn.input_field is not None:
        entries += [
            Entry("7.f", "drift", "f(x)", "f", dyn.drift),
            Entry("7.g", "input vector field", "g(x)", "g", dyn.input_field),
        ]
    return tuple(entries)


def _rotor_entries(d: Derivation) -> tuple[Entry, ...]:
    """What the motor rotors add to M: M minus M with every rotor inertia 0 (none without rotors)."""
    rotors = d.model.rotors
    if not rotors:
        return ()
    M = d.dynamics.mass_matrix
    without = M.subs({r.inertia: 0 for r in rotors})
    return (
        Entry("5.M.rotors", "rotor terms of the mass matrix", "M_r", "M_rotors", sp.simplify(M - without)),
    )


def _stability_entries(d: Derivation) -> tuple[Entry, ...]:
    entries = [Entry("8", "equilibria", r"\bar x", "xbar", d.family.state)]
    if d.linear is not None:
        lin = d.linear
        rest = dict(zip(d.dynamics.state, d.family.state))
        return (
            *entries,
            Entry("9", "Jacobian of f", "J", "J", lin.jacobian),
            Entry("10", "linearisation at the equilibria", "A", "A", lin.at_equilibrium),
            Entry("10.T", "trace", "T", "T", sp.simplify(lin.trace.subs(rest))),
            Entry("10.D", "determinant", "D", "D", sp.simplify(lin.determinant.subs(rest))),
            Entry("11", "eigenvalues", r"\lambda_{1,2}", "lambda", lin.eigenvalues.subs(rest)),
        )
    entries.append(
        Entry("10.F", "damping dF/dqd at rest", "F_{\\dot q}", "F_qd", d.configurations[0].damping)
    )
    for config in d.configurations:
        tag = "".join("0" if a == 0 else "p" for a in config.angles)
        angles = ", ".join("0" if a == 0 else "\\pi" for a in config.angles)
        entries += [
            Entry(
                f"10.M.{tag}", f"mass matrix at q = ({angles})", r"M(\bar q)", f"M_{tag}", config.mass_matrix
            ),
            Entry(
                f"10.S.{tag}",
                f"stiffness dG/dq at q = ({angles})",
                r"S(\bar q)",
                f"S_{tag}",
                config.stiffness,
            ),
        ]
    return tuple(entries)


def sections(d: Derivation) -> list[Section]:
    """The document's sections; every entry is a labelled result the model's claims may name."""
    ct, track, model = d.computed_torque, d.tracking, d.model
    n = d.dof
    defaults = ", ".join(f"{p.name} = {p.default} {p.unit}" for p in model.parameters)
    friction_text = (
        "Euler–Lagrange with a Rayleigh dissipation function for the viscous friction"
        + (
            "; the smoothed Coulomb friction is a generalised force of its own"
            if model.friction_forces is not None
            else ""
        )
        + "."
    )
    one = n == 1
    stability_intro = (
        "Equilibria solve f(x) = 0 with u = 0; the index k is any integer."
        if one
        else "Equilibria solve f(x) = 0 with u = 0: q = pi k for integers k (2^n configurations and their "
        "2 pi copies). The linearisation at each is A = [[0, I], [-M^-1 S, -M^-1 F]]; its eigenvalues "
        "are computed numerically (the runtime does the same from the generated Jacobian)."
    )
    control_intro = (
        "u = alpha(x) + beta(x) v cancels the dynamics; the Riccati equation of the double "
        "integrator with Q = diag(Q1, Q2) and R is solved symbolically and its positive-definite "
        "solution P kept."
        if one
        else "u = alpha(x) + beta(x) v = M(q) v + h(q, qd) cancels the dynamics and leaves n double "
        "integrators; with per-joint weights Q = diag(Q1_i, Q2_i), R = diag(R_i) the Riccati equation "
        "decouples, each joint's is solved symbolically, and the block-diagonal P is checked against "
        "the whole 2n-state equation. Off-diagonal weights would couple the joints: not offered."
    )
    reference_entries = []
    for i, (ref, c) in enumerate(zip(d.references, model.coordinates)):
        tail = "" if one else f".{i + 1}"
        base = sp.latex(c.q)
        reference_entries += [
            Entry(f"IV.1{tail}", f"reference {c.q.name}", f"{base}_d", f"{c.q.name}_d", ref.position),
            Entry(
                f"IV.2{tail}",
                f"reference rate of {c.q.name}",
                rf"\dot{{{base}}}_d",
                f"d{c.q.name}_d",
                ref.velocity,
            ),
            Entry(
                f"IV.3{tail}",
                f"reference acceleration of {c.q.name}",
                rf"\ddot{{{base}}}_d",
                f"dd{c.q.name}_d",
                ref.acceleration,
            ),
        ]
    section_list = [
        Section(
            "Model",
            f"{model.title}. Parameters and defaults: {defaults}. Coordinates: "
            + ", ".join(f"{c.q.name} [{c.unit}] ({c.description})" for c in model.coordinates)
            + ".",
        ),
        Section(
            "Dynamics (section II.A)",
            friction_text
            + ("" if one else " Forward dynamics solve M qdd = tau - h in the generated code (LDL^T)."),
            _dynamics_entries(d),
        ),
        Section("Stability (section II.B)", stability_intro, _stability_entries(d), _classification_notes(d)),
    ]
    if ct is None or track is None or d.lq is None or d.controllability is None:
        section_list.append(
            Section(
                "Computed torque (section III)",
                "Not applicable: the input map B is not invertible (a joint without a motor), so "
                "u = alpha(x) + beta(x) v cannot impose qdd = v; this model's controller is not the paper's.",
            )
        )
        pfl = d.stages.get(COLLOCATED_PFL.name)
        if isinstance(pfl, CollocatedPFLStage):
            section_list.append(collocated_pfl.section(d, pfl))
        return section_list + _misprint_sections(model)
    section_list += [
        Section(
            "Computed torque and LQ (section III)",
            control_intro,
            (
                Entry("12", "computed torque", "u", "u", ct.law[0] if one else ct.law),
                Entry("12.a", "alpha(x)", r"\alpha(x)", "alpha", ct.alpha[0] if one else ct.alpha),
                Entry("12.b", "beta(x)", r"\beta(x)", "beta", ct.beta[0] if one else ct.beta),
                Entry("13.A", "Brunovsky A", "A", "A_brunovsky", ct.A),
                Entry("13.B", "Brunovsky B", "B", "B_brunovsky", ct.B),
                Entry(
                    "14",
                    f"controllability matrix (rank {d.controllability.rank()})",
                    r"\begin{bmatrix}B & AB & \cdots\end{bmatrix}"
                    if not one
                    else r"\begin{bmatrix}B & AB\end{bmatrix}",
                    "ctrb",
                    d.controllability,
                ),
                Entry("16.P", "Riccati solution", "P", "P", d.lq.riccati),
                Entry(
                    "16", "LQ gains" + ("" if one else ", a row [K1_i, K2_i] per joint"), "K", "K", d.lq.gains
                ),
                Entry(
                    "17", "outer-loop tracking law", "v", "v", track.outer_law[0] if one else track.outer_law
                ),
                Entry("17.u", "applied torque", "u", "u_track", track.law[0] if one else track.law),
                Entry("18", "closed-loop error matrix", "A_e", "A_e", track.error_matrix),
                Entry(
                    "18.e",
                    "closed-loop error dynamics",
                    r"\frac{d}{dt}\begin{bmatrix}e\\\dot e\end{bmatrix}",
                    "edot",
                    track.error_matrix * track.error,
                ),
                Entry(
                    "19",
                    "closed-loop eigenvalues" + ("" if one else ", a row per joint"),
                    r"\lambda_{1,2}",
                    "lambda_cl",
                    track.error_eigenvalues,
                ),
            ),
        ),
        Section(
            "Reference (section IV)",
            "The sinusoid family with amplitude A, angular frequency omega, phase phi and offset c"
            + ("" if one else ", one per joint")
            + "; the paper's reference is A = 1/10, omega = pi/2, phi = c = 0 (checked while deriving).",
            tuple(reference_entries),
        ),
    ]
    section_list.append(_mismatch_section(d))
    return section_list + _misprint_sections(model)


def _misprint_sections(model: LagrangianModel) -> list[Section]:
    if not model.misprints:
        return []
    return [
        Section(
            "Misprints in the paper",
            "The derivation follows the physics where the paper's print disagrees with it.",
            (),
            model.misprints,
        )
    ]


def _mismatch_section(d: Derivation) -> Section:
    """The loop whose controller believes p^ (eq. (12), (17) on p^) driving the plant p, at rest."""
    mis = d.mismatch
    assert mis is not None
    one = d.dof == 1
    entries = [
        Entry("M.M", "the plant's mass matrix at rest", "M(0)", "M0", mis.inertia[0] if one else mis.inertia),
        Entry(
            "M.S",
            "stiffness of the mismatched loop at rest",
            "S",
            "S",
            mis.stiffness[0] if one else mis.stiffness,
        ),
        Entry(
            "M.D", "damping of the mismatched loop at rest", "D", "D", mis.damping[0] if one else mis.damping
        ),
    ]
    intro = (
        "Beyond the paper: the tracking law of eq. (12), (17) computed on the controller's parameters "
        "(hatted) while the plant has its own. Rest with zero reference stays an equilibrium; there "
        "the loop linearises to M(0) dq'' + D dq' + S dq = 0 with S = d(h - u^)/dq and "
        "D = d(h - u^)/dqd (h the plant's bias forces, u^ the controller's torque), checked against "
        "S = M^(0) K1 + dG/dq - dG^/dq and D = M^(0) K2 + dF/dqd - dF^/dqd. With an exact model "
        "S = M K1 and D = M K2: eq. (18)."
    )
    if not one:
        intro += (
            " Its state matrix [[0, I], [-M(0)^-1 S, -M(0)^-1 D]] is the generated closed_loop_jacobian "
            "at rest with p_plant != p_ctrl; its eigenvalues are found numerically."
        )
        return Section("Model mismatch (beyond the paper)", intro, tuple(entries))
    assert mis.state_matrix is not None and mis.coefficients is not None
    assert mis.hurwitz is not None and mis.ratio_polynomials is not None
    intro += (
        " With one coordinate the characteristic polynomial is s^2 + a1 s + a0 (a1 = D/M, a0 = S/M, "
        "checked against det(sI - A) of the Jacobian of the closed-form closed loop); by Routh-Hurwitz "
        "(Hurwitz determinants a1 > 0, a1 a0 > 0) the loop is asymptotically stable iff a1 > 0 and "
        "a0 > 0. With one parameter wrong alone, p^ = r p and every other exact, a1 and a0 are "
        "polynomials in the ratio r (M.r.*): the runtime's stability margins solve them exactly."
    )
    r = mis.ratio
    entries += [
        Entry("M.A", "state matrix of the mismatched loop at rest", "A", "A_mis", mis.state_matrix),
        Entry("M.p", "characteristic polynomial", r"\det(sI - A)", "char", mis.characteristic),
        Entry("M.a1", "coefficient a1", "a_1", "a1", mis.coefficients[0]),
        Entry("M.a0", "coefficient a0", "a_0", "a0", mis.coefficients[1]),
        Entry("M.H", "Hurwitz determinants (stable iff both > 0)", r"\Delta_{1,2}", "Delta", mis.hurwitz),
    ]
    degree = mis.ratio_polynomials.shape[1] // 2
    for row, (p, pc) in enumerate(zip(d.model.parameters, d.controller_parameters)):
        coeffs = mis.ratio_polynomials[row, :]
        polys = [sum((coeffs[half * degree + k] * r**k for k in range(degree)), sp.S.Zero) for half in (0, 1)]
        name = sp.latex(p.symbol)
        entries.append(
            Entry(
                f"M.r.{p.name}",
                f"[a1, a0] with {pc.name} = r {p.name}, every other parameter exact",
                rf"\begin{{bmatrix}}a_1\\a_0\end{{bmatrix}}_{{\hat{{{name}}} = r {name}}}",
                f"a_r_{p.name}",
                sp.Matrix(polys),
            )
        )
    return Section("Model mismatch (beyond the paper)", intro, tuple(entries))


def results(section_list: list[Section]) -> dict[str, sp.Basic]:
    """The entries by label: what a model's claims are checked against."""
    table: dict[str, sp.Basic] = {}
    for section in section_list:
        for entry in section.entries:
            if entry.label in table:
                raise ValueError(f"two results are labelled {entry.label!r}")
            table[entry.label] = entry.rhs
    return table


def _unify_by_name(expected: sp.Basic, derived: sp.Basic) -> sp.Basic:
    """Rename the symbols of a hand-typed expression to the derived ones of the same name."""
    by_name = {s.name: s for s in derived.free_symbols if isinstance(s, sp.Symbol)}
    return expected.xreplace({s: by_name[s.name] for s in expected.free_symbols if s.name in by_name})


def claim_failures(d: Derivation, section_list: list[Section] | None = None) -> list[str]:
    """Every claim of the model that the derivation does not reproduce, one line each naming
    the equation; empty when the algebra agrees with the paper."""
    table = results(sections(d) if section_list is None else section_list)
    failures = []
    for claim in d.model.claims:
        derived = table.get(claim.equation)
        if derived is None:
            failures.append(f"eq. ({claim.equation}): {claim.what}: nothing derived carries this label")
            continue
        expected = _unify_by_name(sp.sympify(claim.expected), derived)
        pairs = zip(expected, derived) if isinstance(derived, sp.MatrixBase) else [(expected, derived)]
        same_shape = getattr(expected, "shape", None) == getattr(derived, "shape", None)
        if not same_shape or not all(equal_expressions(a, b) for a, b in pairs):
            failures.append(
                f"eq. ({claim.equation}): {claim.what}: derived {derived}, but the paper has {expected}"
            )
    return failures
