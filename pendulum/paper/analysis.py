"""Open- and closed-loop analysis on the generated functions (section II.B and eq. (19))."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pendulum.core._checks import finite_array, finite_scalar, low_high, positive_int, shown
from pendulum.core.backends import evaluate, get_backend
from pendulum.paper.model import ParamsLike, gains_array, model, params_array

#: The largest |k| of an equilibrium (k pi, 0). The double theta = k * pi misses k pi by up to
#: |k| |pi - fl(pi)| + ulp(k pi) / 2, 3.6e-10 rad at |k| = 10^6, so f(theta, 0) = -(g/L) sin(theta) is
#: zero to 4e-10 g/L there; at |k| = 10^15 it misses by 0.4 rad and the linearisation at the point
#: is not that of an equilibrium (a saddle called a spiral). Refused, rather than answered wrongly.
MAX_EQUILIBRIUM_INDEX = 10**6


@dataclass(frozen=True)
class Equilibrium:
    """An equilibrium (k pi, 0) with the eigenvalues and class of its linearisation.

    Attributes
    ----------
    k : int
        The index: theta = k pi.
    theta, dtheta : float
        The state [rad, rad/s] (``omega`` is an alias of ``dtheta``).
    trace, determinant : float
        T and D of the Jacobian there (eq. (10)-(11)).
    eigenvalues : tuple of complex
        The Jacobian's two eigenvalues.
    kind : str
        The phase-portrait class, as :func:`classify` names it.
    """

    k: int
    theta: float
    dtheta: float
    trace: float
    determinant: float
    eigenvalues: tuple[complex, complex]
    kind: str

    @property
    def omega(self) -> float:
        """Alias of ``dtheta``, kept for compatibility."""
        return self.dtheta

    def to_dict(self) -> dict[str, object]:
        """The equilibrium as JSON-ready values (eigenvalues as [re, im] rows, ``kind`` as ``"class"``).

        Returns
        -------
        dict
        """
        return {
            "k": self.k,
            "theta": self.theta,
            "dtheta": self.dtheta,
            "trace": self.trace,
            "determinant": self.determinant,
            "eigenvalues": [[e.real, e.imag] for e in self.eigenvalues],
            "class": self.kind,
        }


def classify(trace: float, determinant: float, rtol: float = 1e-12) -> str:
    """Phase-portrait class from trace T and determinant D (the list under eq. (11)).

    Saddle if D < 0; node if 0 < D < T^2/4; spiral if D > T^2/4; stable when T < 0. The boundary
    cases the paper leaves out are named too: degenerate (D = 0), center (T = 0), degenerate node
    (D = T^2/4), each within ``rtol`` of the scale of T^2 and D.

    Parameters
    ----------
    trace, determinant : float
        T and D of a 2-by-2 Jacobian.
    rtol : float, optional
        The relative tolerance of the boundary cases.

    Returns
    -------
    str
        E.g. ``"saddle"``, ``"stable spiral"``, ``"unstable node"``, ``"center"``.

    Raises
    ------
    ValueError
        A value that is not a finite real number.

    Examples
    --------
    >>> import pendulum
    >>> pendulum.classify(-1.0, 10.0)
    'stable spiral'
    """
    trace, determinant = finite_scalar("trace", trace), finite_scalar("determinant", determinant)
    scale = max(abs(determinant), trace * trace, 1e-300)
    disc = trace * trace / 4 - determinant
    if abs(determinant) <= rtol * scale:
        return "degenerate (non-isolated equilibria)"
    if determinant < 0:
        return "saddle"
    if abs(trace) <= rtol * np.sqrt(scale):
        return "center"
    stability = "stable" if trace < 0 else "unstable"
    if abs(disc) <= rtol * scale:
        return f"{stability} degenerate node"
    return f"{stability} node" if disc > 0 else f"{stability} spiral"


def equilibria(params: ParamsLike = None, ks: ArrayLike = (-1, 0, 1, 2)) -> list[Equilibrium]:
    """The equilibria (k pi, 0) (eq. (8)) for the integers ``ks``, linearised (eq. (10)-(11)).

    Parameters
    ----------
    params : PendulumParams or array_like, optional
        The pendulum's parameters (m, L, g, b); default the paper's.
    ks : sequence of int, optional
        The indices k, |k| <= MAX_EQUILIBRIUM_INDEX (10^6), where the double theta = k pi is still
        an equilibrium to |f(x)| <= 4e-10 g/L.

    Returns
    -------
    list of Equilibrium
        One per k, in the order of ``ks``.

    Raises
    ------
    ValueError
        ``ks`` empty, not 1-D, not integers or too large; invalid parameters.

    Examples
    --------
    >>> import pendulum
    >>> [e.kind for e in pendulum.equilibria(ks=[0, 1])]
    ['stable spiral', 'saddle']
    """
    index = finite_array("ks", ks)
    if index.ndim != 1 or index.size == 0 or not np.all(index == np.round(index)):
        raise ValueError("ks must be a non-empty 1-D sequence of integers")
    largest = float(np.max(np.abs(index)))
    if largest > MAX_EQUILIBRIUM_INDEX:
        raise ValueError(
            f"ks must be integers with |k| <= {MAX_EQUILIBRIUM_INDEX}, got |k| = {largest:.17g}: "
            "beyond, the double theta = k pi is too far from k pi to be an equilibrium (f(theta, 0) != 0)"
        )
    m, p = model(), params_array(params)
    states = m.equilibrium(index.astype(np.float64))
    td = m.trace_det(states, p)
    eig = m.jacobian_eigenvalues(states, p)
    return [
        Equilibrium(
            int(k),
            float(x[0]),
            float(x[1]),
            float(t[0]),
            float(t[1]),
            (complex(e[0]), complex(e[1])),
            classify(float(t[0]), float(t[1])),
        )
        for k, x, t, e in zip(index, states, td, eig)
    ]


def eigen_class(eigenvalues: ArrayLike, rtol: float = 1e-12) -> str:
    """Whether a conjugate pair of eigenvalues is real and distinct, real and repeated, or complex.

    Parameters
    ----------
    eigenvalues : array_like (2,)
        A finite pair of (complex) numbers.
    rtol : float, optional
        The relative tolerance of "repeated" and of a zero imaginary part.

    Returns
    -------
    str
        ``"real distinct"``, ``"real repeated"`` or ``"complex"``.

    Raises
    ------
    ValueError
        Not a finite pair of numbers.
    """
    try:
        raw = np.asarray(eigenvalues)
    except (TypeError, ValueError):  # ragged
        raw = np.asarray(None)
    # kind "iufc": numbers only; np.asarray(..., complex) would parse the string "1+2j"
    if raw.dtype.kind not in "iufc" or raw.shape != (2,) or not np.all(np.isfinite(raw)):
        raise ValueError(f"eigenvalues must be a finite pair of (complex) numbers, got {shown(eigenvalues)}")
    lam = raw.astype(np.complex128)
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    if np.max(np.abs(lam.imag)) > rtol * scale:
        return "complex"
    return "real repeated" if abs(lam[0] - lam[1]) <= rtol * scale else "real distinct"


def eigenvalues_text(values: ArrayLike) -> str:
    """Eigenvalues for people, e.g. ``"-1.1111 + 8.0103j, -1.1111 - 8.0103j"``.

    Parameters
    ----------
    values : array_like
        Complex numbers, or rows [re, im].

    Returns
    -------
    str
        Each to 4 decimals, joined by ", ".
    """
    lam = np.asarray(values)
    if lam.dtype.kind != "c":
        lam = lam[..., 0] + 1j * lam[..., 1]
    parts = []
    for value in np.ravel(lam):
        re, im = value.real + 0.0, value.imag + 0.0  # + 0.0 prints -0.0 as 0.0
        parts.append(f"{re:.4f}" if im == 0 else f"{re:.4f} {'+' if im > 0 else '-'} {abs(im):.4f}j")
    return ", ".join(parts)


def closed_loop_eigenvalues(K: ArrayLike) -> NDArray[np.complex128]:
    """The error eigenvalues -K2/2 +- sqrt(K2^2/4 - K1) of eq. (19), computed without cancellation.

    Parameters
    ----------
    K : array_like (..., 2)
        Gains [K1, K2], both > 0.

    Returns
    -------
    ndarray of complex (..., 2)

    Raises
    ------
    ValueError
        Gains that are not finite or not > 0.
    """
    return model().error_eigenvalues(gains_array(K))


@dataclass(frozen=True)
class LinearisedLoop:
    """A closed loop linearised at rest with zero reference: x' = A x near x = 0."""

    jacobian: NDArray[np.float64]  # A, (2, 2)
    trace: float
    determinant: float
    eigenvalues: tuple[complex, complex]
    kind: str  # as classify() names it
    stable: bool  # asymptotically: both eigenvalues in the open left half-plane


def mismatched_loop(K: ArrayLike, plant: ParamsLike = None, controller: ParamsLike = None) -> LinearisedLoop:
    """The loop of eq. (12), (17) whose controller believes ``controller`` while the plant is
    ``plant``, linearised at x = 0 with x_ref = 0, a_ref = 0.

    Unlike eq. (19), which holds only for an exact model, this is the loop that runs: with
    a1 = (m^ L^^2 K2 + b - b^) / (m L^2) and a0 = (m^ L^^2 K1 + m g L - m^ g^ L^) / (m L^2) its
    characteristic polynomial is s^2 + a1 s + a0 (^: the controller's parameters). It is unstable
    when a0 < 0, the controller over-compensating gravity (m^ g^ L^ - m g L > m^ L^^2 K1), or a1 < 0.
    """
    A = model().closed_loop_jacobian(np.zeros(2), np.zeros(2), 0.0, K, plant, controller)
    if A.shape != (2, 2):
        raise ValueError(
            f"K, plant and controller must each be a single set, not a batch (got {A.shape[:-2]})"
        )
    # the derived a1, a0 (equations.md, M.a1, M.a0) rather than A's trace and determinant: the
    # same polynomial, without the cancellation of a product difference of A's entries
    (coefficients,) = evaluate(
        get_backend("c", "pendulum"),
        "mismatch_coefficients",
        gains_array(K),
        params_array(plant, "plant"),
        params_array(controller, "controller"),
    )
    a1, a0 = float(coefficients[0]), float(coefficients[1])
    trace, determinant = -a1 + 0.0, a0  # + 0.0: a1 = 0 gives trace 0.0, not -0.0
    # the roots of s^2 + a1 s + a0 are the generated, cancellation-free ones of eq. (19) with
    # K1 = a0, K2 = a1: one piece of code for the roots of a monic quadratic
    roots = model().error_eigenvalues([a0, a1])
    return LinearisedLoop(
        A,
        trace,
        determinant,
        (complex(roots[0]), complex(roots[1])),
        classify(trace, determinant),
        a1 > 0 and a0 > 0,
    )


@dataclass(frozen=True)
class PhasePortrait:
    """The open-loop vector field f(x) (eq. (7)) on a grid, for Fig. 2.

    The field at x = (theta, dtheta) is f(x) = (dtheta, ddtheta): its first component is the
    state's own ``dtheta`` (theta' = dtheta).

    Attributes
    ----------
    theta, dtheta : ndarray (n, n)
        The grid of states [rad, rad/s] (``omega`` is an alias of ``dtheta``).
    ddtheta : ndarray (n, n)
        The acceleration there [rad/s^2] (``domega`` is an alias).
    """

    theta: NDArray[np.float64]  # (n_dtheta, n_theta)
    dtheta: NDArray[np.float64]
    ddtheta: NDArray[np.float64]

    @property
    def omega(self) -> NDArray[np.float64]:
        """Alias of ``dtheta``, kept for compatibility."""
        return self.dtheta

    @property
    def domega(self) -> NDArray[np.float64]:
        """Alias of ``ddtheta``, kept for compatibility."""
        return self.ddtheta


def phase_portrait(
    params: ParamsLike = None,
    theta_range: tuple[float, float] = (-2 * np.pi, 2 * np.pi),
    dtheta_range: tuple[float, float] | None = None,
    n: int = 41,
    *,
    omega_range: tuple[float, float] | None = None,
) -> PhasePortrait:
    """The open-loop vector field f(x) with u = 0 on an n-by-n grid over the given ranges.

    Parameters
    ----------
    params : PendulumParams or array_like, optional
        The pendulum's parameters; default the paper's.
    theta_range : (float, float), optional
        (low, high) of theta [rad].
    dtheta_range : (float, float), optional
        (low, high) of dtheta [rad/s]; default (-15, 15).
    n : int, optional
        Grid points per axis, 2 to 2000.
    omega_range : (float, float), optional
        The old name of ``dtheta_range``, kept for compatibility (giving both is refused).

    Returns
    -------
    PhasePortrait

    Raises
    ------
    ValueError
        A range that is not (low, high) with low < high, n out of range, both range names given.
    """
    if omega_range is not None:
        if dtheta_range is not None:
            raise ValueError("give dtheta_range or its old name omega_range, not both")
        dtheta_name, dtheta_range = "omega_range", omega_range
    else:
        dtheta_name = "dtheta_range"
        dtheta_range = (-15.0, 15.0) if dtheta_range is None else dtheta_range
    if positive_int("n", n, maximum=2000) < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    axes = [
        low_high(name, bounds) for name, bounds in (("theta_range", theta_range), (dtheta_name, dtheta_range))
    ]
    th, dth = np.meshgrid(*(np.linspace(lo, hi, n) for lo, hi in axes))
    field = model().f(np.stack([th, dth], axis=-1), params_array(params))
    # field[..., 0] is dth itself (theta' = dtheta)
    return PhasePortrait(th, dth, field[..., 1])
