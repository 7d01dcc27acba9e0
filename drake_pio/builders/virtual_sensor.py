"""The position loops of thesis §4.2.3 (Figs. 4.7–4.10): P control on the measured and on the virtual position.

Two closed loops on the full nonlinear cylinder (4.1), side by side in one diagram:

* ``"measured"`` — a P position controller on the *measured* position; a virtual sensor watches it;
* ``"virtual"`` — the same P controller closed on the *virtual* position.

Each loop is a PLC at ``T`` (the observer's period, 10 ms): ``u(k) = sat(K_p (r(k) - x_fb(k)), ±1)``
held over the period, through the dead-zone inverse
(:class:`~drake_pio.systems.hydraulic.ValveInverse`) to the valve
(:class:`~drake_pio.systems.hydraulic.ProportionalValve`).  The virtual sensor
(:class:`~drake_pio.systems.hydraulic.VirtualPositionSensor`) gets the measured pressures and the
flows of :class:`~drake_pio.systems.hydraulic.ValveFlowModel`.  Because Drake updates all discrete
systems of one sample together, the virtual loop's controller reads the sensor's estimate of the
previous sample (one period of extra delay; the measured loop samples the plant directly).
Plant, valve and dead-zone inverse are the C++ realisations of those systems
(:mod:`drake_pio.systems.hydraulic.native`, docs/decisions/hydraulic-speed.md).  Config split: docs/decisions/hydraulic-loops.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, Saturation, ZeroOrderHold
from pydrake.systems.analysis import SimulatorConfig

from .._validation import as_real, as_vector
from ..signals import add_piecewise_constant
from ..simulation import SharedLogger, SimulatorSettings, add_measurement_noise
from ..systems.hydraulic import (EndStopParameters, FrictionParameters,
                                 HydraulicCylinderParameters, PassiveCylinderParameters,
                                 ProportionalValve, ResetRules, ValveFlowModel, ValveInverse,
                                 VirtualPositionSensor, VirtualSensorDesign, design_virtual_sensor)
from ..systems.hydraulic.native import HydraulicCylinderNative, _native_static_map
from .base import BuiltDiagram

__all__ = ["LOOPS", "VirtualSensorLoopConfig", "VirtualSensorDiagram", "make_virtual_sensor_diagram"]

LOOPS = ("measured", "virtual")
"""The two loops, by the position their P controller is closed on."""


@dataclass
class VirtualSensorLoopConfig:
    """P position control on the virtual position beside the same loop on the measured position (§4.2.3).

    ``sensor_flow_scale = [s_+, s_-]``: the sensor's valve model passes ``s_±`` times the plant's
    flow while extending / retracting (:class:`~drake_pio.systems.hydraulic.ValveFlowModel`);
    ``[1, 1]`` (default) is the plant's own law, which the thesis's lookup tables only approximate.
    """

    design: VirtualSensorDesign = field(default_factory=VirtualSensorDesign)
    reference_times: list[float] = field(default_factory=lambda: [0.0, 4.0, 8.0, 12.0, 16.0, 20.0])
    reference_positions: list[float] = field(default_factory=lambda: [0.25, 0.52, 0.15, 0.35, -0.02, 0.30])
    proportional_gain: float = 20.0        # valve opening per metre of position error (1/m)
    initial_position: float = 0.0          # m, the plant starts at rest here; the sensor knows it
    pressure_noise_std: float = 0.0        # Pa, on both measured pressures (held per sample)
    position_noise_std: float = 0.0        # m, on the measured position (held per sample)
    friction: bool = True                  # FrictionParameters() of the full model
    passive_cylinder: bool = False         # the opposing cylinder f_syn
    added_mass: float = 0.0                # kg, mass uncertainty of the real cart
    resets_enabled: bool = True            # the reset rules of §4.2.2
    reset_persistence_samples: int = 1     # rule 1 after this many samples in a row (thesis: 1)
    log_period: float = 0.01               # s
    sensor_flow_scale: list[float] = field(default_factory=lambda: [1.0, 1.0])  # sensor's valve model / plant's,
    #                                        [extending, retracting] (ValveFlowModel flow_scale)
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(
        duration=24.0,
        config=SimulatorConfig(integration_scheme="radau3", accuracy=1e-5, max_step_size=1e-2)))

    def validate(self):
        self.design.validate()
        t = as_vector("reference_times", self.reference_times)
        r = as_vector("reference_positions", self.reference_positions)
        if t.size != r.size or t.size == 0:
            raise ValueError(f"reference_times and reference_positions must have the same, non-zero "
                             f"length, got {t.size} and {r.size}")
        as_real("proportional_gain", self.proportional_gain, low=0.0, low_open=True)
        as_real("initial_position", self.initial_position, low=0.0, high=HydraulicCylinderParameters().stroke)
        as_real("pressure_noise_std", self.pressure_noise_std, low=0.0)
        as_real("position_noise_std", self.position_noise_std, low=0.0)
        as_real("added_mass", self.added_mass, low=0.0)
        as_real("log_period", self.log_period, low=0.0, low_open=True)
        scale = as_vector("sensor_flow_scale", self.sensor_flow_scale, 2, meaning="[extending, retracting]")
        if not np.all(scale > 0.0):
            raise ValueError(f"sensor_flow_scale must be > 0 in both directions, got {scale.tolist()}")
        return self


@dataclass
class VirtualSensorDiagram(BuiltDiagram):
    """What :func:`make_virtual_sensor_diagram` built.

    Attributes
    ----------
    loggers : dict
        ``"r"`` (the reference) and, per loop of :data:`LOOPS`, ``"<loop>/<signal>"`` with the
        signals ``x``, ``f_d``, ``u``, ``x_virtual``, ``xhat``, ``fhat``, ``resets``.
    parts : dict
        ``"<loop>/plant"`` (:class:`~drake_pio.systems.hydraulic.native.HydraulicCylinderNative`) and ``"<loop>/sensor"`` (VirtualPositionSensor).
    observer : VirtualSensorObserver
        The designed observer (4.9)–(4.10), shared by both sensors.
    loops : tuple[str, ...]
    """

    observer: object = None
    loops: tuple = LOOPS

    def loop_loggers(self, label: str) -> dict:
        """The loggers of loop ``label`` by signal name."""
        if label not in self.loops:
            raise ValueError(f"VirtualSensorDiagram: loop must be one of {self.loops}, got {label!r}")
        prefix = f"{label}/"
        return {k[len(prefix):]: v for k, v in self.loggers.items() if k.startswith(prefix)}


def _add_loop(b, c: VirtualSensorLoopConfig, cylinder, observer, reference, label: str, log,
              feedback: str):
    """One closed loop: plant, valve, noise, flow model, virtual sensor and the P controller,
    its signals logged by ``log`` (a :class:`~drake_pio.simulation.SharedLogger`)."""
    plant = b.AddSystem(HydraulicCylinderNative(
        cylinder, friction=FrictionParameters() if c.friction else None,
        passive_cylinder=PassiveCylinderParameters() if c.passive_cylinder else None,
        end_stops=EndStopParameters(), added_mass=c.added_mass))
    plant.set_name(f"{label}_cylinder")
    valve = b.AddSystem(_native_static_map(ProportionalValve(cylinder)))
    valve.set_name(f"{label}_valve")
    inverse = b.AddSystem(_native_static_map(ValveInverse(cylinder)))
    inverse.set_name(f"{label}_valve_inverse")
    b.Connect(inverse.get_output_port(0), valve.get_input_port(0))
    b.Connect(valve.get_output_port(0), plant.get_valve_opening_input_port())

    T = c.design.period
    measured = add_measurement_noise(b, plant.get_measured_output_port(),
                                     [c.position_noise_std, c.pressure_noise_std, c.pressure_noise_std],
                                     T, name=f"{label}_sensor_noise")
    pick_p = b.AddNamedSystem(f"{label}_pick_pressures", MatrixGain(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])))
    pick_x = b.AddNamedSystem(f"{label}_pick_position", MatrixGain(np.array([[1.0, 0.0, 0.0]])))
    b.Connect(measured, pick_p.get_input_port())
    b.Connect(measured, pick_x.get_input_port())

    flows = b.AddSystem(ValveFlowModel(cylinder, name=f"{label}_valve_flow_model",
                                       flow_scale=c.sensor_flow_scale))
    sensor = b.AddSystem(VirtualPositionSensor(
        observer, ResetRules.for_cylinder(cylinder, enabled=c.resets_enabled,
                                          persistence_samples=c.reset_persistence_samples),
        initial_position=c.initial_position, name=f"{label}_virtual_sensor"))
    b.Connect(pick_p.get_output_port(), flows.get_measured_pressures_input_port())
    b.Connect(inverse.get_output_port(0), flows.get_valve_voltage_input_port())
    b.Connect(pick_p.get_output_port(), sensor.get_measured_pressures_input_port())
    b.Connect(flows.get_valve_flows_output_port(), sensor.get_valve_flows_input_port())
    b.Connect(inverse.get_output_port(0), sensor.get_valve_command_input_port())

    # The P controller of the PLC: u(k) = sat(Kp (r - x_fb)), held over the period.
    fb = pick_x.get_output_port() if feedback == "measured" else sensor.get_estimated_position_output_port()
    mux = b.AddNamedSystem(f"{label}_error_mux", Multiplexer([1, 1]))
    b.Connect(reference, mux.get_input_port(0))
    b.Connect(fb, mux.get_input_port(1))
    kp = b.AddNamedSystem(f"{label}_p_controller", MatrixGain(np.array([[c.proportional_gain, -c.proportional_gain]])))
    sat = b.AddNamedSystem(f"{label}_saturation", Saturation([-1.0], [1.0]))
    hold = b.AddNamedSystem(f"{label}_plc_hold", ZeroOrderHold(T, 1))
    b.Connect(mux.get_output_port(0), kp.get_input_port())
    b.Connect(kp.get_output_port(), sat.get_input_port())
    b.Connect(sat.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), inverse.get_input_port(0))

    ports = {"x": plant.get_state_output_port(), "f_d": plant.get_disturbance_force_output_port(),
             "u": hold.get_output_port(), "x_virtual": sensor.get_estimated_position_output_port(),
             "xhat": sensor.get_estimated_state_output_port(),
             "fhat": sensor.get_estimated_disturbance_output_port(),
             "resets": sensor.get_reset_flags_output_port()}
    logs = {k: log.add(port, f"{label}/{k}") for k, port in ports.items()}
    return plant, sensor, logs


def make_virtual_sensor_diagram(config: VirtualSensorLoopConfig) -> VirtualSensorDiagram:
    """Both loops of :data:`LOOPS` in one diagram (see :class:`VirtualSensorDiagram`).

    Raises
    ------
    TypeError, ValueError
        Bad configuration (before anything is built).
    """
    if not isinstance(config, VirtualSensorLoopConfig):
        raise TypeError(f"make_virtual_sensor_diagram: config must be a VirtualSensorLoopConfig, "
                        f"got {type(config).__name__}")
    c = config.validate()
    cylinder = HydraulicCylinderParameters()
    observer = design_virtual_sensor(design=c.design)
    b = DiagramBuilder()
    reference = add_piecewise_constant(b, c.reference_times, [[v] for v in c.reference_positions],
                                       "position_reference")
    log = SharedLogger(b, c.log_period)
    loggers, parts = {"r": log.add(reference, "r")}, {}
    for label in LOOPS:
        plant, sensor, logs = _add_loop(b, c, cylinder, observer, reference, label, log,
                                        feedback=label)
        parts[f"{label}/plant"], parts[f"{label}/sensor"] = plant, sensor
        loggers.update({f"{label}/{k}": v for k, v in logs.items()})
    log.finish()
    diagram = b.Build()
    diagram.set_name("virtual_sensor_position_control")
    return VirtualSensorDiagram(diagram=diagram, config=c, loggers=loggers, parts=parts, observer=observer)
