"""The paper's section IV as data, and checks of what it prints against its own equations.

Nothing here is taken on trust: each printed number is compared with the value its equation
gives (the generated functions compute those), so a misprint is found, not listed by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core.reference import PAPER_REFERENCE, Sinusoid
from pendulum.paper.analysis import eigen_class, eigenvalues_text
from pendulum.paper.control import Controller, lq_gains
from pendulum.paper.model import model
from pendulum.paper.params import PendulumParams
from pendulum.studies._parameters import SECTION_IV_WEIGHTS

#: Section II.B and IV: m = 0.1 kg, L = 0.15 m, g = 9.81 m/s^2, b = 5e-3 N m s/rad.
PARAMS: Final = PendulumParams()
#: Section IV: theta_d = cos(pi t / 2) / 10 [rad].
REFERENCE: Final[Sinusoid] = PAPER_REFERENCE
#: The equilibria (k pi, 0) of eq. (8) the report tabulates.
EQUILIBRIUM_KS: Final = (-1, 0, 1, 2)
#: The paper's text states neither the duration nor x0 of its simulations: these are our choices.
T_FINAL: Final = 10.0
X0: Final = (0.0, 0.0)
#: K is printed with 2 decimals: a printed value disagrees when it is further than this from eq. (16).
PRINTED_PRECISION: Final = 0.005
#: Our reading of the paper's "small overshooting", in percent of |e(0)|.
SMALL_OVERSHOOT_PERCENT: Final = 10.0


@dataclass(frozen=True)
class GainSet:
    """One of section IV's LQ weight choices with what the paper prints about it."""

    Q1: float
    Q2: float
    R: float
    printed_K: tuple[float, float]
    printed_eigen_class: str  # as eigen_class() names it
    printed_overshoot: bool  # False: "no overshooting"; True: "a small overshooting"

    @property
    def weights(self) -> tuple[float, float, float]:
        return (self.Q1, self.Q2, self.R)

    def gains(self) -> NDArray[np.float64]:
        """K = [K1, K2] from eq. (16)."""
        return lq_gains(self.Q1, self.Q2, self.R)

    def controller(self, params: PendulumParams = PARAMS) -> Controller:
        """The LQ computed-torque controller (eq. (12), (17)) of these weights."""
        return Controller.lq(self.Q1, self.Q2, self.R, params)

    def weights_label(self) -> str:
        """ "Q1=Q2=20, R=1" (Q1 and Q2 merged when equal, as section IV writes them)."""
        q = f"Q1=Q2={self.Q1:g}" if self.Q1 == self.Q2 else f"Q1={self.Q1:g}, Q2={self.Q2:g}"
        return f"{q}, R={self.R:g}"

    def label(self) -> str:
        """ "Q1=Q2=20, R=1, K=[4.472, 5.380]": a legend entry naming the weights and the gains."""
        K = self.gains()
        return f"{self.weights_label()}, K=[{K[0]:.3f}, {K[1]:.3f}]"


#: Section IV's two gain sets, with the printed K and the printed claims about each.
# the weights are the studies' (SECTION_IV_WEIGHTS: Monte Carlo's default, tuning's comparison), typed once
GAIN_SETS: Final = (
    GainSet(*SECTION_IV_WEIGHTS[0], (4.72, 5.38), "real distinct", printed_overshoot=False),
    GainSet(*SECTION_IV_WEIGHTS[1], (0.71, 1.38), "complex", printed_overshoot=True),
)


@dataclass(frozen=True)
class Check:
    """One printed statement of the paper against the value computed from its equations."""

    subject: str
    printed: str
    computed: str
    agrees: bool
    discrepancy: str = ""  # a sentence with both values; empty when the print agrees


_GAIN_FORMULA = ("K1 = sqrt(Q1/R)", "K2 = sqrt(2 K1 + Q2/R)")


def gain_checks(gain_set: GainSet) -> list[Check]:
    """Each printed K_i of section IV against eq. (16), to the 2 printed decimals."""
    checks = []
    for index, (printed, computed) in enumerate(zip(gain_set.printed_K, gain_set.gains())):
        difference = abs(printed - float(computed))
        agrees = difference <= PRINTED_PRECISION
        name = f"K{index + 1}"
        discrepancy = (
            ""
            if agrees
            else (
                f"Section IV prints {name} = {printed:g} for {gain_set.weights_label()}, but eq. (16) "
                f"{_GAIN_FORMULA[index]} gives {name} = {computed:.4f} (they differ by {difference:.4f}, "
                f"more than the {PRINTED_PRECISION:g} of 2 printed decimals); the reproduction uses "
                f"{computed:.4f}."
            )
        )
        checks.append(
            Check(
                f"{name} for {gain_set.weights_label()} (section IV vs eq. (16))",
                f"{printed:g}",
                f"{computed:.4f}",
                agrees,
                discrepancy,
            )
        )
    return checks


def potential_energy_check(params: PendulumParams = PARAMS) -> Check:
    """Both printed sides of eq. (4) on theta in [-pi, pi], and the derived potential energy.

    The left side mg(L - y) is evaluated with y = -L cos(theta) from eq. (1); the right side is
    mgL(1 - cos(theta)); the derived one is the generated ``energy`` (eq. (3)-(4)).
    """
    weight = params.m * params.g

    def left(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        return weight * (params.L - (-params.L * np.cos(theta)))  # y = -L cos(theta), eq. (1)

    def right(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        return weight * params.L * (1.0 - np.cos(theta))

    def derived(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        return model().energy(np.stack([theta, np.zeros_like(theta)], axis=-1), params)[..., 1]

    theta = np.linspace(-math.pi, math.pi, 721)
    tolerance = 1e-12 * weight * params.L
    gap = float(np.abs(left(theta) - right(theta)).max())
    agrees = gap <= tolerance
    derived_side = next(
        (
            name
            for name, side in (("right", right), ("left", left))
            if np.abs(derived(theta) - side(theta)).max() <= tolerance
        ),
        "neither",
    )
    rest, top = np.array([0.0]), np.array([math.pi])
    discrepancy = (
        ""
        if agrees
        else (
            "eq. (4) prints P = mg(L - y) = mgL[1 - cos(theta)], but with y = -L cos(theta) from eq. (1) the "
            "left side is mg(L - y) = mgL[1 + cos(theta)]: at the hanging rest theta = 0 it gives "
            f"{left(rest)[0]:.4f} J and the right side {right(rest)[0]:.4f} J; at theta = pi, "
            f"{left(top)[0]:.4f} J and {right(top)[0]:.4f} J. The right side is the physics (P least at the "
            "hanging rest) and the left side should read mg(L + y). The derived model agrees with the "
            f"{derived_side} side (P(0) = {derived(rest)[0]:.4f} J, P(pi) = {derived(top)[0]:.4f} J)."
        )
    )
    return Check(
        "eq. (4) potential energy: left side mg(L - y) vs right side mgL[1 - cos(theta)]",
        "mg(L - y) = mgL[1 - cos(theta)]",
        f"mg(L - y) = mgL[1 + cos(theta)]; max |left - right| = {gap:.4f} J",
        agrees,
        discrepancy,
    )


def equation_checks(params: PendulumParams = PARAMS) -> list[Check]:
    """Every check that needs no simulation: eq. (4) and the printed K of both gain sets."""
    return [potential_energy_check(params), *(c for s in GAIN_SETS for c in gain_checks(s))]


def claim_checks(
    gain_set: GainSet, eigenvalues: ArrayLike, overshoot_percent: float, x0: ArrayLike = X0
) -> list[Check]:
    """Section IV's sentences on a gain set against its eq. (19) eigenvalues and simulated overshoot.

    The paper says set 1 has real, distinct, negative eigenvalues and no overshoot; set 2 complex
    eigenvalues with negative real parts and a small overshoot. The overshoot depends on x0, which
    the paper does not state, so the discrepancy sentence names the x0 used.
    """
    lam = np.asarray(eigenvalues, dtype=np.complex128)
    kind = eigen_class(lam)
    negative = bool(np.all(lam.real < 0))
    shown = eigenvalues_text(lam)
    name = gain_set.weights_label()
    printed_kind = f"{gain_set.printed_eigen_class}, negative real parts"
    kind_agrees = kind == gain_set.printed_eigen_class and negative
    checks = [
        Check(
            f"closed-loop eigenvalues for {name} (section IV vs eq. (19))",
            printed_kind,
            f"{kind}, {'negative' if negative else 'not all negative'} real parts: {shown}",
            kind_agrees,
            ""
            if kind_agrees
            else (
                f"Section IV says the closed-loop eigenvalues for {name} are {printed_kind}, but eq. (19) "
                f"gives {shown} ({kind})."
            ),
        )
    ]
    if gain_set.printed_overshoot:
        printed = f"a small overshoot (read as 0 < overshoot < {SMALL_OVERSHOOT_PERCENT:g} %)"
        overshoot_agrees = 0.0 < overshoot_percent < SMALL_OVERSHOOT_PERCENT
    else:
        printed = "no overshoot"
        overshoot_agrees = overshoot_percent == 0.0
    start = np.asarray(x0, dtype=np.float64)
    checks.append(
        Check(
            f"overshoot of e for {name} (section IV vs simulation)",
            printed,
            f"{overshoot_percent:.4g} % of |e(0)|",
            overshoot_agrees,
            ""
            if overshoot_agrees
            else (
                f"Section IV says {name} gives {printed}, but the simulation from x0 = "
                f"({start[0]:g}, {start[1]:g}) gives an overshoot of {overshoot_percent:.4g} % of |e(0)|."
            ),
        )
    )
    return checks


def x0_note(x0: ArrayLike = X0) -> str:
    """The sentence that says the paper gives no initial state and which one is used."""
    start = np.asarray(x0, dtype=np.float64)
    e0 = REFERENCE.amplitude * math.cos(REFERENCE.phase) + REFERENCE.offset - start[0]
    return (
        "The paper does not state the initial state x0 of its simulations; this reproduction uses "
        f"x0 = (theta, dtheta) = ({start[0]:g} rad, {start[1]:g} rad/s), so e(0) = theta_d(0) - theta(0) = "
        f"{e0:g} rad. The overshoot depends on this choice."
    )
