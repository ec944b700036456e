"""The paper's formulas typed by hand in NumPy, to hold the generated code against.

Equation numbers are the paper's. Nothing here calls the package or derive/.
"""

from __future__ import annotations

import numpy as np


def torque_eq5(theta, dtheta, ddtheta, m, L, g, b):
    """tau = m L^2 theta'' + b theta' + m g L sin(theta)  (eq. 5)."""
    return m * L**2 * ddtheta + b * dtheta + m * g * L * np.sin(theta)


def drift_eq7(theta, dtheta, m, L, g, b):
    """f(x) = [theta', -(g/L) sin(theta) - b/(m L^2) theta']  (eq. 7)."""
    return np.stack([dtheta, -g / L * np.sin(theta) - b / (m * L**2) * dtheta], axis=-1)


def input_field_eq7(m, L):
    """g(x) = [0, 1/(m L^2)]  (eq. 7)."""
    return np.stack([np.zeros_like(m), 1 / (m * L**2)], axis=-1)


def jacobian_eq9(theta, m, L, g, b):
    """J = [[0, 1], [-(g/L) cos(theta), -b/(m L^2)]]  (eq. 9)."""
    row0 = np.stack([np.zeros_like(theta), np.ones_like(theta)], axis=-1)
    row1 = np.stack([-g / L * np.cos(theta), -b / (m * L**2) * np.ones_like(theta)], axis=-1)
    return np.stack([row0, row1], axis=-2)


def eigenvalues_eq11(T, D):
    """lambda = T/2 ± sqrt(T^2/4 - D)  (eq. 11)."""
    root = np.sqrt(np.asarray(T**2 / 4 - D, dtype=complex))
    return np.stack([T / 2 + root, T / 2 - root], axis=-1)


def computed_torque_eq12(theta, dtheta, v, m, L, g, b):
    """u = m g L sin(theta) + b theta' + m L^2 v  (eq. 12)."""
    return m * g * L * np.sin(theta) + b * dtheta + m * L**2 * v


def gains_eq16(Q1, Q2, R):
    """K1 = sqrt(Q1/R), K2 = sqrt(2 K1 + Q2/R)  (eq. 16)."""
    K1 = np.sqrt(Q1 / R)
    return np.stack([K1, np.sqrt(2 * K1 + Q2 / R)], axis=-1)


def outer_law_eq17(theta, dtheta, theta_d, dtheta_d, ddtheta_d, K1, K2):
    """v = theta_d'' + K1 e + K2 e'  (eq. 17), e = theta_d - theta."""
    return ddtheta_d + K1 * (theta_d - theta) + K2 * (dtheta_d - dtheta)


def error_eigenvalues_eq19(K1, K2):
    """lambda = -K2/2 ± sqrt(K2^2/4 - K1)  (eq. 19)."""
    root = np.sqrt(np.asarray(K2**2 / 4 - K1, dtype=complex))
    return np.stack([-K2 / 2 + root, -K2 / 2 - root], axis=-1)


def paper_reference(t):
    """Section IV: theta_d = cos(pi t/2)/10, then -(pi/20) sin(pi t/2) and -(pi^2/4) theta_d."""
    theta_d = 0.1 * np.cos(np.pi / 2 * t)
    return theta_d, -np.pi / 20 * np.sin(np.pi / 2 * t), -(np.pi**2) / 4 * theta_d
