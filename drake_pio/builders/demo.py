"""The demonstration loop: a mass-spring-damper with an unknown load and two observers.

The load (a step plus a sinusoid, in N) is unknown to the observers.  A PI-Observer (2.9)
estimates state and load; the Luenberger observer matched to it
(:func:`~drake_pio.design.placement.matched_luenberger_poles`) estimates the state only.
The run and its metrics are in :mod:`drake_pio.scenarios.demo`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer

from .._validation import check_fields, param
from ..design import pi_observer_gain
from ..design.placement import LUENBERGER_SHAPES, luenberger_gain_place, matched_luenberger_poles
from ..design.discrete import DISCRETE_DESIGNS
from ..design.riccati import Q_MAX, Q_MIN
from ..signals import add_piecewise_constant, add_sine, add_sum
from ..simulation import SharedLogger, SimulatorSettings, add_measurement_noise
from ..systems.observers import LuenbergerObserver, PIObserver
from .base import BuiltDiagram

__all__ = ["DemoDiagram", "PIObserverDemo", "make_demo_diagram"]


@dataclass
class PIObserverDemo:
    """A mass-spring-damper with an unknown step + sine load: PI-Observer against Luenberger.

    Units: kg, N, m, s; each field declares its unit and range (:meth:`validate`).
    ``luenberger_shape`` is the ``shape`` of
    :func:`~drake_pio.design.placement.matched_luenberger_poles` (default ``"fastest"``: the
    PI-Observer's ``n`` fastest poles; docs/decisions/luenberger-baseline.md).
    """

    kind: str = "pi_observer_demo"
    description: str = ""
    mass: float = param(1.0, "kg", "assumed (demonstration plant)", low=0.0, low_open=True)
    stiffness: float = param(40.0, "N/m", "assumed (demonstration plant)", low=0.0)
    damping: float = param(0.8, "N*s/m", "assumed (demonstration plant)", low=0.0)
    input_amplitude: float = param(1.0, "N", "assumed", doc="known excitation u = a sin(2π f t)")
    input_frequency: float = param(0.3, "Hz", "assumed", low=0.0)
    load_step: float = param(2.0, "N", "assumed", doc="unknown load step ...")
    load_step_time: float = param(2.0, "s", "assumed", low=0.0, doc="... applied at this time")
    load_sine_amplitude: float = param(1.0, "N", "assumed", doc="unknown sinusoidal load")
    load_sine_frequency: float = param(0.5, "Hz", "assumed", low=0.0)
    q: float = param(1.0e8, "-", "design parameter q of (2.22)", low=Q_MIN, high=Q_MAX)
    luenberger_shape: str = param("fastest", "", "docs/decisions/luenberger-baseline.md", kind=str,
                                  choices=LUENBERGER_SHAPES,
                                  doc="matched_luenberger_poles shape of the Luenberger baseline")
    noise_std: float = param(1.0e-5, "m", "assumed", low=0.0, doc="position measurement noise")
    noise_period: float = param(1.0e-3, "s", "assumed", low=0.0, low_open=True,
                                doc="noise sample hold")
    time_period: float = param(0.0, "s", "T of (4.10)", low=0.0,
                               doc="0: continuous observers; > 0: discrete (4.10)")
    discrete_design: str = param("zoh", "", "(4.10) or the discrete Riccati design "
                                 "(docs/decisions/observers.md)", kind=str, choices=DISCRETE_DESIGNS,
                                 doc="the PI-Observer's design when time_period > 0")
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(duration=10.0))

    def validate(self) -> "PIObserverDemo":
        """Check every field against its declaration (:func:`~drake_pio._validation.check_fields`,
        docs/decisions/parameters.md) and the simulator settings; return ``self``."""
        return check_fields(self)


def _plant_matrices(c: PIObserverDemo):
    A = np.array([[0.0, 1.0], [-c.stiffness / c.mass, -c.damping / c.mass]])
    B = np.array([[0.0], [1.0 / c.mass]])
    C = np.array([[1.0, 0.0]])
    N = B.copy()                       # the load acts like the input: d in N
    return A, B, C, N


@dataclass
class DemoDiagram(BuiltDiagram):
    """:class:`~drake_pio.builders.base.BuiltDiagram` plus the PI-Observer's design ``gain``
    (:class:`~drake_pio.design.riccati.PIObserverGain`)."""

    gain: object = None


def make_demo_diagram(c: PIObserverDemo) -> DemoDiagram:
    """Plant (C++ LinearSystem), noise, PI-Observer and the matched Luenberger observer.

    Returns
    -------
    DemoDiagram
        ``loggers``: ``"x"`` (true state), ``"d"`` (true load), ``"x_pio"``, ``"d_pio"``,
        ``"x_lue"``; ``parts``: ``"plant"``, ``"pi_observer"``, ``"luenberger_observer"``;
        ``gain``: the PI-Observer's design.
    """
    c.validate()
    A, B, C, N = _plant_matrices(c)
    gain = pi_observer_gain(A, C, N, c.q)
    # The Luenberger baseline is as fast as the PI-Observer, so only the load model differs.
    L_lue = luenberger_gain_place(A, C, matched_luenberger_poles(gain, A.shape[0],
                                                                 shape=c.luenberger_shape))
    b = DiagramBuilder()
    u = add_sine(b, c.input_amplitude, c.input_frequency, name="known_input")
    load = add_sum(b, [add_piecewise_constant(b, [0.0, c.load_step_time], [[0.0, c.load_step]], "load_step"),
                       add_sine(b, c.load_sine_amplitude, c.load_sine_frequency, name="load_sine")],
                   "unknown_load")
    plant = b.AddNamedSystem("mass_spring_damper", LinearSystem(
        A, np.hstack([B, N]), np.vstack([C, np.eye(2)]), np.zeros((3, 2))))
    mux = b.AddNamedSystem("stack_u_d", Multiplexer([1, 1]))
    b.Connect(u, mux.get_input_port(0))
    b.Connect(load, mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port())
    split = b.AddNamedSystem("split_y_x", Demultiplexer([1, 2]))
    b.Connect(plant.get_output_port(), split.get_input_port(0))
    y = add_measurement_noise(b, split.get_output_port(0), c.noise_std, c.noise_period)
    pio = b.AddSystem(PIObserver(A, B, C, N, gain.L, time_period=c.time_period,
                                 discrete_design=c.discrete_design, q=c.q, name="pi_observer"))
    lue = b.AddSystem(LuenbergerObserver(A, B, C, L_lue, time_period=c.time_period,
                                         name="luenberger_observer"))
    for obs in (pio, lue):
        b.Connect(u, obs.get_observed_system_input_input_port())
        b.Connect(y, obs.get_observed_system_output_input_port())
    log = SharedLogger(b, 1e-3)
    logs = {
        "x": log.add(split.get_output_port(1), "x"),
        "d": log.add(load, "d"),
        "x_pio": log.add(pio.get_estimated_state_output_port(), "x_pio"),
        "d_pio": log.add(pio.get_estimated_disturbance_output_port(), "d_pio"),
        "x_lue": log.add(lue.get_estimated_state_output_port(), "x_lue"),
    }
    log.finish()
    diagram = b.Build()
    diagram.set_name("pi_observer_demo")
    return DemoDiagram(diagram=diagram, config=c, loggers=logs,
                       parts={"plant": plant, "pi_observer": pio, "luenberger_observer": lue},
                       gain=gain)
