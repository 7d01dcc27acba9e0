"""The hydraulic differential cylinder of thesis Chapter 4 and its PI-Observer virtual position sensor.

* :mod:`.model` — parameters (Table 4.1), the model (4.1) on every scalar type, the valve law;
* :mod:`.plant` — :class:`HydraulicCylinder`, :class:`PassiveCylinder`, :class:`ProportionalValve`,
  :class:`ValveInverse`;
* :mod:`.native` — :class:`HydraulicCylinderNative`, the plant (4.1) evaluated in C++ (and the
  C++ valve, dead-zone inverse and linearizing feedback the builders use);
* :mod:`.feedback` — the linearizing feedback (4.2)–(4.3): :class:`HydraulicLinearizingFeedback`,
  :func:`cylinder_feedback_linearizations`;
* :mod:`.simplified` — the simplified model (4.8), the observer design (4.9)–(4.10), the printed
  (4.10) and its comparison;
* :mod:`.virtual_sensor` — the reset rules of §4.2.2, :class:`VirtualPositionSensor`,
  :class:`ValveFlowModel`.

Every public name of the six modules is importable from here.  :mod:`.analysis` (numpy/scipy
design math: the LQ argument, the ``99/64`` bound, ``Δm`` in ``L_f³h / L_g L_f²h``) is imported by
its module path.
"""

from .feedback import PRESSURE_MARGIN, HydraulicLinearizingFeedback, cylinder_feedback_linearizations
from .model import (LAMINAR_PRESSURE, LN10, NUM_STATES, PRESSURE_STATE_SCALE, ROOTS, EndStopParameters,
                    FrictionParameters, HydraulicCylinderParameters, PassiveCylinderDynamics,
                    PassiveCylinderParameters, bulk_modulus, passive_cylinder_rates,
                    chamber_volumes, cylinder_vector_fields, disturbance_force, hydraulic_symbolic, moving_mass,
                    rest_state, steady_motion, thesis_lie_derivatives, validate_cylinder_state, valve_flow_gains,
                    valve_flows, valve_opening, valve_voltage_for_opening)
from .plant import (HydraulicCylinder, HydraulicCylinder_, PassiveCylinder, PassiveCylinder_, ProportionalValve,
                    ProportionalValve_, ValveInverse, ValveInverse_)
from .native import HydraulicCylinderNative
from .simplified import (NUM_OBSERVER_STATES, PASCAL_PER_BAR, PRINTED_4_10, SimplifiedCylinderParameters,
                         VirtualSensorDesign, VirtualSensorObserver, compare_with_printed,
                         deadbeat_flow_map_areas, design_virtual_sensor, simplified_cylinder_model,
                         simplified_parameters)
from .virtual_sensor import ResetRules, ValveFlowModel, VirtualPositionSensor

__all__ = [
    # model
    "NUM_STATES", "LN10", "PRESSURE_STATE_SCALE", "HydraulicCylinderParameters", "FrictionParameters",
    "PassiveCylinderParameters", "PassiveCylinderDynamics", "passive_cylinder_rates", "EndStopParameters", "chamber_volumes", "moving_mass", "bulk_modulus",
    "LAMINAR_PRESSURE", "ROOTS", "valve_flow_gains", "valve_flows", "cylinder_vector_fields",
    "disturbance_force", "valve_opening", "valve_voltage_for_opening", "steady_motion",
    "thesis_lie_derivatives", "hydraulic_symbolic", "validate_cylinder_state", "rest_state",
    # plant
    "HydraulicCylinder_", "HydraulicCylinder", "PassiveCylinder_", "PassiveCylinder", "ProportionalValve_", "ProportionalValve", "ValveInverse_",
    "ValveInverse",
    # native
    "HydraulicCylinderNative",
    # feedback
    "cylinder_feedback_linearizations", "PRESSURE_MARGIN", "HydraulicLinearizingFeedback",
    # simplified
    "NUM_OBSERVER_STATES", "PASCAL_PER_BAR", "SimplifiedCylinderParameters", "simplified_parameters",
    "simplified_cylinder_model", "VirtualSensorDesign", "VirtualSensorObserver", "design_virtual_sensor",
    "PRINTED_4_10", "deadbeat_flow_map_areas", "compare_with_printed",
    # virtual sensor
    "ResetRules", "VirtualPositionSensor", "ValveFlowModel",
]
