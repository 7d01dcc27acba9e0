"""drake_pio — the Proportional-Integral-Observer technique (Liu) as Drake systems.

Layers, each importing only those below it (docs/decisions/layout.md, checked by
tests/test_layers.py): ``design`` / ``efl`` (math) → ``systems`` (Drake systems) →
``builders`` (diagrams) → ``sweep`` (the engine) → ``scenarios`` → ``export`` → the commands
(``reproduce``, ``bench``, ``sweep_cli``) → ``cli``.

The design math is imported eagerly (numpy only); the Drake systems are loaded on first
use (``dp.PIObserver``), so ``import drake_pio`` stays light.
"""

import importlib

from .design import (Q_MAX, Q_MIN, CriterionPoint, DiscreteObserver, ExtendedModel,  # noqa: F401
                     ObserverGainGrid, PIObserverGain, api_cost, check_pi_observability,
                     convergence_condition, discrete_pi_observer, discretize_observer,
                     extended_model, luenberger_gain_lqr, luenberger_gain_place,
                     performance_criterion, pi_observer_gain, q_lattice, q_triple,
                     select_design_parameter, solve_observer_riccati, zoh)
from .errors import (DimensionError, NonFiniteError, ObservabilityError, RiccatiError,  # noqa: F401
                     SingularDecouplingError)

from ._version import __version__  # noqa: F401

#: Public names loaded on first access: name -> module.
_LAZY = {
    # observers
    "PIObserver": "drake_pio.systems.observers",
    "LuenbergerObserver": "drake_pio.systems.observers",
    "make_pi_observer_from_q": "drake_pio.systems.observers",
    "AdvancedPIObserver": "drake_pio.systems.advanced_observer",
    "DiscreteAdvancedPIObserver": "drake_pio.systems.advanced_observer",
    "ContinuousAdvancedPIObserver": "drake_pio.systems.advanced_observer",
    "ContinuousAdvancedPIObserverNative": "drake_pio.systems.advanced_native",
    "pi_observer_from_system": "drake_pio.systems.from_system",
    "NonlinearPIObserver": "drake_pio.systems.from_system",
    "eso_gain": "drake_pio.design.eso",
    "advanced_pi_observer_from_system": "drake_pio.systems.advanced_from_system",
    "NonlinearAdvancedPIObserver": "drake_pio.systems.advanced_from_system",
    # exact feedback linearization (Chapter 3)
    "exact_feedback_linearization": "drake_pio.efl",
    "exact_feedback_linearization_from_system": "drake_pio.efl",
    "FeedbackLinearization": "drake_pio.efl",
    "RelativeDegreeError": "drake_pio.efl",
    "chain_feedback_gain": "drake_pio.efl",
    "chain_observer_gain": "drake_pio.efl",
    "matched_luenberger_poles": "drake_pio.design.placement",
    "ExactLinearizingFeedback": "drake_pio.systems.efl_feedback",
    "add_efl_controller": "drake_pio.builders.efl",
    # plants and the virtual sensor
    "ElasticBeam": "drake_pio.systems.beam",
    "ElasticBeamNative": "drake_pio.systems.beam",
    "beam_model": "drake_pio.systems.beam",
    "FlexibleJointArm": "drake_pio.systems.flexible_joint_arm",
    "SpringChain": "drake_pio.systems.spring_chain",
    "HydraulicCylinder": "drake_pio.systems.hydraulic",
    "HydraulicCylinderParameters": "drake_pio.systems.hydraulic",
    "VirtualPositionSensor": "drake_pio.systems.hydraulic",
    # diagrams, simulation, sweeps
    "make_beam_comparison_diagram": "drake_pio.builders.beam",
    "make_hydraulic_diagram": "drake_pio.builders.hydraulic",
    "make_virtual_sensor_diagram": "drake_pio.builders.virtual_sensor",
    "make_chain_diagram": "drake_pio.builders.chain",
    "make_arm_diagram": "drake_pio.builders.arm",
    "make_demo_diagram": "drake_pio.builders.demo",
    "SimulatorSettings": "drake_pio.simulation",
    "run_simulation": "drake_pio.simulation",
    "sweep": "drake_pio.sweep",
    "SweepResult": "drake_pio.sweep",
    "load_results": "drake_pio.sweep",
    "local_process_pool": "drake_pio.sweep",
    "dask_executor": "drake_pio.sweep",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'drake_pio' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
