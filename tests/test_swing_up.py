"""The worked example docs/swing_up.py (issue 9, item 1): a multiple-shooting swing-up whose
torque, replayed through the generated C, lands on the upright equilibrium."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import pendulum

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "swing_up.py"


@pytest.fixture(scope="module")
def example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("swing_up", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


def test_the_swing_up_lands_upright_through_the_generated_c(example: ModuleType) -> None:
    result = example.solve()
    assert (example.N, example.T, example.TAU_MAX) == (100, 3.0, 0.1)
    assert result.tau.shape == (100,) and result.states.shape == (101, 2)
    # the requirement is 1e-4 rad; measured 5e-11 rad and 4e-10 rad/s
    assert result.angle_error <= 1e-4
    assert abs(result.replayed[1]) <= 1e-4
    # the C replay and the CasADi shooting nodes are one trajectory (measured ~4e-10)
    assert np.max(np.abs(result.replayed - result.states[-1])) <= 1e-8
    assert np.max(np.abs(result.states[0])) <= 1e-12
    # the bound holds and binds: 0.1 N m < m g L, so the pendulum must swing to get up
    assert np.max(np.abs(result.tau)) <= 0.1 + 1e-8
    assert np.max(np.abs(result.tau)) >= 0.1 - 1e-6
    assert np.min(result.states[:, 0]) < -0.5  # it swings back before it goes over
    assert result.cost == pytest.approx(float(np.sum(result.tau**2)) * 3.0 / 100, rel=1e-12)


def test_the_replay_is_rk4_on_the_generated_c(example: ModuleType) -> None:
    """Zero torque from rest at the bottom stays at rest; a constant torque follows the CasADi step."""
    assert np.array_equal(example.replay(np.zeros(100)), [0.0, 0.0])
    tau = np.full(100, 0.05)
    step = pendulum.mechanism("pendulum").casadi.open_loop_step(example.T / example.N, example.SUBSTEPS)
    x = np.array(example.START)
    for u in tau:
        x = np.array(step(x, u, pendulum.mechanism("pendulum").params())).ravel()
    assert np.max(np.abs(example.replay(tau) - x)) <= 1e-12
    assert abs(x[0]) > 0.1 and math.isfinite(x[1])
