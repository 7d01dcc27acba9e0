r"""The two-mass burst plant (:mod:`drake_pio.systems.two_mass`) with PI- and API-Observers, as one Diagram.

::

    u = a sin(2π f t) ──► two-mass plant ──► y = x2 ──► + h(t) ──► y_m ──► PI-Observers (fixed q)
    d = half-sine bursts ──►   │ state                                  API-Observer(s)

The observers are designed on the same model as the plant (no model error) and estimate the
burst force ``d`` in N.  Measurement noise ``h``: white, std ``noise_std`` mm, one value per
``time_period`` (the library's seeded noise helper).  Decisions: ``docs/decisions/predicted_mse.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer

from .._validation import as_real
from ..signals import add_sine
from ..simulation import SharedLogger, SimulatorSettings, add_measurement_noise
from ..systems.two_mass import HalfSineBursts, TwoMassParameters, two_mass_model
from .beam import ApiObserverSettings, add_compared_observers

__all__ = ["TwoMassBurstsConfig", "TwoMassBursts", "make_two_mass_bursts_diagram"]


@dataclass
class TwoMassBurstsConfig:
    """Two masses, three half-sine force bursts between quiet stretches, noisy ``x2``.

    Units: mm, s, N, kg.
    """

    kind: str = "two_mass_bursts"
    description: str = ""
    plant: TwoMassParameters = field(default_factory=TwoMassParameters)
    excitation_amplitude: float = 5.0          # N on m1 (known)
    excitation_frequency: float = 3.0          # Hz
    burst_starts: list[float] = field(default_factory=lambda: [0.5, 1.2, 1.9])        # s
    burst_durations: list[float] = field(default_factory=lambda: [0.02, 0.03, 0.015])  # s
    burst_amplitudes: list[float] = field(default_factory=lambda: [20.0, -15.0, 10.0])  # N
    noise_std: float = 0.1                     # mm, std of h
    q_values: list[float] = field(default_factory=lambda: [1e8, 1e10, 1e12])
    time_period: float = 1e-3                  # s, discrete observers (4.10); 0: continuous
    api: list[ApiObserverSettings] = field(default_factory=list)
    log_period: float = 1e-3                   # s
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(duration=2.5))

    def validate(self) -> "TwoMassBurstsConfig":
        as_real("excitation_amplitude", self.excitation_amplitude)
        as_real("excitation_frequency", self.excitation_frequency, low=0.0)
        as_real("noise_std", self.noise_std, low=0.0)
        as_real("time_period", self.time_period, low=0.0)
        as_real("log_period", self.log_period, low=0.0, low_open=True)
        if not self.q_values and not self.api:
            raise ValueError("TwoMassBurstsConfig: no observers (q_values and api are both empty)")
        self.plant.validate()
        self.simulator.validate()
        HalfSineBursts(self.burst_starts, self.burst_durations, self.burst_amplitudes)  # checks
        return self


@dataclass
class TwoMassBursts:
    """What :func:`make_two_mass_bursts_diagram` built (fields as :class:`~drake_pio.builders.beam.BeamComparison`)."""

    diagram: object
    config: TwoMassBurstsConfig
    model: object
    loggers: dict
    observers: dict
    observer_labels: list


def make_two_mass_bursts_diagram(config: TwoMassBurstsConfig) -> TwoMassBursts:
    """Wire plant, bursts, noise and observers; loggers ``"state"``, ``"burst"`` (true d, N),
    ``"measurement"`` (noisy y) and the observers' (see :func:`~drake_pio.builders.beam.add_compared_observers`).

    Raises
    ------
    TypeError, ValueError
        Bad configuration (before anything is built).
    """
    if not isinstance(config, TwoMassBurstsConfig):
        raise TypeError(f"make_two_mass_bursts_diagram: config must be a TwoMassBurstsConfig, "
                        f"got {type(config).__name__}")
    c = config.validate()
    model = two_mass_model(c.plant)
    b = DiagramBuilder()
    u = add_sine(b, c.excitation_amplitude, c.excitation_frequency, name="excitation_u")
    bursts = b.AddNamedSystem("bursts_d", HalfSineBursts(c.burst_starts, c.burst_durations,
                                                         c.burst_amplitudes))
    mux = b.AddNamedSystem("inputs_u_d", Multiplexer([1, 1]))
    n = model.A.shape[0]
    plant = b.AddNamedSystem("two_mass_plant", LinearSystem(
        model.A, np.hstack([model.B, model.N]), np.eye(n), np.zeros((n, 2))))
    b.Connect(u, mux.get_input_port(0))
    b.Connect(bursts.get_burst_force_output_port(), mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port())
    out = b.AddNamedSystem("measured_x2", MatrixGain(model.C))
    b.Connect(plant.get_output_port(), out.get_input_port())
    y = out.get_output_port()
    T = float(c.time_period)
    if c.noise_std > 0:
        y = add_measurement_noise(b, y, [c.noise_std], T if T > 0 else c.log_period, name="noise_h")
    log = SharedLogger(b, c.log_period)
    loggers = {"state": log.add(plant.get_output_port(), "state"),
               "burst": log.add(bursts.get_burst_force_output_port(), "burst"),
               "measurement": log.add(y, "measurement")}
    observers, labels = add_compared_observers(
        b, (model.A, model.B, model.C, model.N), u, y, c.q_values, c.api, time_period=T,
        adaptation_period=T if T > 0 else c.log_period, loggers=loggers, log=log)
    log.finish()
    diagram = b.Build()
    diagram.set_name("two_mass_bursts_comparison")
    return TwoMassBursts(diagram=diagram, config=c, model=model, loggers=loggers,
                         observers=observers, observer_labels=labels)
