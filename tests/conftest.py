"""Shared fixtures: seeded random points over wide ranges of states and parameters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import pendulum

N_POINTS = 2000


@dataclass(frozen=True)
class Points:
    theta: np.ndarray
    dtheta: np.ndarray
    m: np.ndarray
    L: np.ndarray
    g: np.ndarray
    b: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return np.stack([self.theta, self.dtheta], axis=-1)

    @property
    def p(self) -> np.ndarray:
        return np.stack([self.m, self.L, self.g, self.b], axis=-1)


@pytest.fixture(scope="session")
def points() -> Points:
    """States over several turns and fast spins; parameters over decades (log-uniform)."""
    rng = np.random.default_rng(20261213)

    def log_uniform(lo: float, hi: float) -> np.ndarray:
        return np.exp(rng.uniform(np.log(lo), np.log(hi), N_POINTS))

    return Points(
        theta=rng.uniform(-20.0, 20.0, N_POINTS),
        dtheta=rng.uniform(-50.0, 50.0, N_POINTS),
        m=log_uniform(1e-3, 1e2),
        L=log_uniform(1e-2, 1e1),
        g=log_uniform(0.1, 30.0),
        b=np.where(rng.random(N_POINTS) < 0.1, 0.0, log_uniform(1e-5, 1.0)),
    )


@pytest.fixture(scope="session", params=["c", "casadi"])
def backend(request: pytest.FixtureRequest) -> pendulum.Model:
    return pendulum.model(request.param)
