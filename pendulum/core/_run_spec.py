"""What the engine runs: the per-trajectory input rows of a run and what it returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pendulum._generated import DEFAULT_MODEL
from pendulum.core._saturation_noise import NO_EFFECTS, Effects
from pendulum.core._torque_sources import TorqueSource
from pendulum.core.reference import Reference
from pendulum.core.state_feedback import Feedback

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RunSpec:
    """Per-trajectory input rows (one row broadcasts to all) and the reference."""

    x0: Array  # (n or 1, 2 NQ)
    p_plant: Array  # (n or 1, NP)
    p_ctrl: Array  # (n or 1, NP)
    K: Array  # (n or 1, 2 NQ): K1, K2 of each joint
    sinusoids: Array | None  # (n or 1, 4 NQ) sinusoid rows evaluated in C, or None with reference
    reference: Reference | None  # tabulated on the half-step grid when sinusoids is None
    count: int
    model: str = DEFAULT_MODEL
    #: open loop: the torque, tabulated on the step grid once the run is sized (K, p_ctrl unused)
    torque: TorqueSource | None = None
    #: torque saturation and measurement noise (pendulum/core/_saturation_noise.py); none by default
    effects: Effects = NO_EFFECTS
    #: the global index of trajectory 0, which keys its noise: a slice of a batch run with its
    #: offset gives bitwise the batch's results
    trajectory_offset: int = 0
    #: full-state feedback (pendulum/core/state_feedback.py) instead of computed torque; None: not
    feedback: Feedback | None = None


@dataclass(frozen=True)
class RunOutput:
    summaries: Array  # (count, 2 NQ + 5), columns Layout.summary_columns
    records: Array | None  # (count, samples, columns), columns Layout.record_columns
    t: Array  # (samples,)
    unstable_step: NDArray[np.bool_]  # (count,): refused for its step; reported as diverged
