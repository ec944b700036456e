"""LQ computed-torque control of an actuated pendulum with friction, on generated code.

The functions here call C and CasADi code generated from a symbolic (SymPy) derivation of each
model; the derivation and the equations it prints (``derive/`` and ``generated/pendulum/equations.md``
in the source checkout, run again with ``make derive`` there) are in the repository, not in a wheel.
The figures and animations are in :mod:`pendulum.paper.figures`, imported on first use (it imports
matplotlib, which ``import pendulum`` does not).
"""

import importlib
from typing import TYPE_CHECKING, Any

from pendulum._version import __version__
from pendulum.core._saturation_noise import measurement_noise
from pendulum.core.batch import BatchResult
from pendulum.core.mechanism import Mechanism, RestConfiguration, mechanism, mechanisms
from pendulum.core.parameter_files import load_parameters, save_parameters
from pendulum.core.reference import PAPER_REFERENCE, CallableReference, SampledReference, Sinusoid
from pendulum.core.results import SimulationDiverged, Trajectory
from pendulum.core.scenario import Scenario
from pendulum.core.state_feedback import LQRController, SwitchedController, TVLQRController
from pendulum.core.user_model import CompilerNotFound, load_mechanism
from pendulum.paper.analysis import (
    Equilibrium,
    PhasePortrait,
    classify,
    closed_loop_eigenvalues,
    eigen_class,
    eigenvalues_text,
    equilibria,
    phase_portrait,
)
from pendulum.paper.control import Controller, lq_gains
from pendulum.paper.model import Model, model
from pendulum.paper.params import PendulumParams
from pendulum.paper.simulate import SampledTorque, SimulationResult, simulate, simulate_batch
from pendulum.studies.benchmark import BenchmarkResult, RobustnessResult, run_benchmark
from pendulum.studies.benchmark_tuning import BenchmarkTuning, load_benchmark_tuning, tune_benchmark
from pendulum.studies.energy_swingup import EnergySwingUpController, energy_swingup_controller
from pendulum.studies.identification import Identification, identify
from pendulum.studies.margins import RatioInterval, StabilityMargins, stability_margins
from pendulum.studies.montecarlo import MonteCarloResult, monte_carlo
from pendulum.studies.region_of_attraction import (
    BasinSlice,
    RegionOfAttraction,
    basin_slice,
    region_of_attraction,
)
from pendulum.studies.robustness import RobustnessMap, robustness_map
from pendulum.studies.swing_up import SwingUpController, simulate_controller, swingup_controller
from pendulum.studies.tuning import TuningFailed, TuningResult, tune_weights

if TYPE_CHECKING:
    from pendulum.core import control_export as control_export
    from pendulum.paper import figures as figures

#: submodules imported when first asked for, not with the package: ``pendulum.paper.figures`` imports
#: matplotlib (~0.3 s), and ``pendulum.core.control_export`` is not needed by ``import pendulum`` either
#: (its python-control systems are imported only when one is built).
_LAZY_SUBMODULES = {"control_export": "pendulum.core.control_export", "figures": "pendulum.paper.figures"}


def __getattr__(name: str) -> Any:
    if name in _LAZY_SUBMODULES:
        return importlib.import_module(_LAZY_SUBMODULES[name])
    raise AttributeError(f"module 'pendulum' has no attribute {name!r}")


__all__ = [
    "__version__",
    "PAPER_REFERENCE",
    "BasinSlice",
    "BatchResult",
    "BenchmarkResult",
    "BenchmarkTuning",
    "CallableReference",
    "CompilerNotFound",
    "Controller",
    "EnergySwingUpController",
    "Equilibrium",
    "Identification",
    "LQRController",
    "Mechanism",
    "Model",
    "MonteCarloResult",
    "PendulumParams",
    "PhasePortrait",
    "RatioInterval",
    "RegionOfAttraction",
    "RestConfiguration",
    "RobustnessMap",
    "RobustnessResult",
    "SampledReference",
    "SampledTorque",
    "Scenario",
    "SimulationDiverged",
    "SimulationResult",
    "Sinusoid",
    "StabilityMargins",
    "SwingUpController",
    "SwitchedController",
    "TVLQRController",
    "Trajectory",
    "TuningFailed",
    "TuningResult",
    "basin_slice",
    "classify",
    "closed_loop_eigenvalues",
    "eigen_class",
    "eigenvalues_text",
    "energy_swingup_controller",
    "equilibria",
    "identify",
    "load_benchmark_tuning",
    "load_mechanism",
    "load_parameters",
    "lq_gains",
    "mechanism",
    "measurement_noise",
    "mechanisms",
    "model",
    "monte_carlo",
    "phase_portrait",
    "region_of_attraction",
    "robustness_map",
    "run_benchmark",
    "save_parameters",
    "simulate",
    "simulate_batch",
    "simulate_controller",
    "stability_margins",
    "swingup_controller",
    "tune_benchmark",
    "tune_weights",
]
