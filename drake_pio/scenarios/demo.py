"""The demonstration every control engineer recognises: a mass-spring-damper with an unknown load.

The load (a step plus a sinusoid, in N) is unknown to the observers.  A PI-Observer
(2.9) estimates state and load; a Luenberger observer as fast as it (its poles are the
PI-Observer's fastest) but without the load model estimates the state only — its state estimate is biased by the
load it does not know.  Run: ``drake-pio run demo_pi_observer``.
"""


from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer

from ..design import luenberger_gain_place, pi_observer_gain
from ..plotting import new_figure, save_figure
from ..simulation import SimulatorSettings, add_logger, add_measurement_noise, log_arrays, run_simulation
from ..signals import add_piecewise_constant, add_sine, add_sum
from ..systems.observers import LuenbergerObserver, PIObserver
from .base import ScenarioResult, register_scenario, rms, save_arrays


@dataclass
class PIObserverDemo:
    """A mass-spring-damper with an unknown step + sine load: PI-Observer against Luenberger."""

    kind: str = "pi_observer_demo"
    description: str = ""
    mass: float = 1.0                  # kg
    stiffness: float = 40.0            # N/m
    damping: float = 0.8               # N s/m
    input_amplitude: float = 1.0       # N, known excitation u = a sin(2π f t)
    input_frequency: float = 0.3       # Hz
    load_step: float = 2.0             # N, unknown load step ...
    load_step_time: float = 2.0        # s  ... applied at this time
    load_sine_amplitude: float = 1.0   # N, unknown sinusoidal load
    load_sine_frequency: float = 0.5   # Hz
    q: float = 1.0e8                   # PI-Observer design parameter (2.22)
    noise_std: float = 1.0e-5          # m, position measurement noise
    noise_period: float = 1.0e-3       # s, noise sample hold
    time_period: float = 0.0           # s, 0: continuous observers; > 0: discrete (4.10)
    settle_time: float = 1.0           # s, metrics are taken after this time
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(duration=10.0))


def _plant_matrices(c: PIObserverDemo):
    A = np.array([[0.0, 1.0], [-c.stiffness / c.mass, -c.damping / c.mass]])
    B = np.array([[0.0], [1.0 / c.mass]])
    C = np.array([[1.0, 0.0]])
    N = B.copy()                       # the load acts like the input: d in N
    return A, B, C, N


def fastest_poles(poles, count: int) -> np.ndarray:
    """The ``count`` poles of largest magnitude; a conjugate pair split at the end is made real."""
    chosen = np.array(sorted(poles, key=lambda p: -abs(p))[:count])
    if abs(chosen.imag.sum()) > 1e-9 * abs(chosen).max():
        chosen[-1] = chosen[-1].real
    return chosen


def build_demo_diagram(c: PIObserverDemo):
    """Plant (C++ LinearSystem), noise, PI-Observer and Luenberger observer; returns (diagram, loggers)."""
    A, B, C, N = _plant_matrices(c)
    gain = pi_observer_gain(A, C, N, c.q)
    # The Luenberger baseline is as fast as the PI-Observer: its poles are the PI-Observer's
    # n fastest poles (conjugate pairs kept together), so only the load model differs.
    L_lue = luenberger_gain_place(A, C, fastest_poles(gain.observer_poles, A.shape[0]))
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
    pio = b.AddSystem(PIObserver(A, B, C, N, gain.L, time_period=c.time_period, name="pi_observer"))
    lue = b.AddSystem(LuenbergerObserver(A, B, C, L_lue, time_period=c.time_period,
                                         name="luenberger_observer"))
    for obs in (pio, lue):
        b.Connect(u, obs.get_observed_system_input_input_port())
        b.Connect(y, obs.get_observed_system_output_input_port())
    period = 1e-3
    logs = {
        "x": add_logger(b, split.get_output_port(1), "log_x", period),
        "d": add_logger(b, load, "log_d", period),
        "x_pio": add_logger(b, pio.get_estimated_state_output_port(), "log_x_pio", period),
        "d_pio": add_logger(b, pio.get_estimated_disturbance_output_port(), "log_d_pio", period),
        "x_lue": add_logger(b, lue.get_estimated_state_output_port(), "log_x_lue", period),
    }
    diagram = b.Build()
    diagram.set_name("pi_observer_demo")
    return diagram, logs, gain


@register_scenario("pi_observer_demo", PIObserverDemo)
def run_demo(config: PIObserverDemo, out_dir: Path) -> ScenarioResult:
    """Mass-spring-damper with an unknown step + sine load: PI-Observer against Luenberger."""
    diagram, logs, gain = build_demo_diagram(config)
    sim = run_simulation(diagram, config.simulator)
    ctx = sim.get_context()
    t, x = log_arrays(logs["x"], ctx)
    arrays = {k: log_arrays(v, ctx)[1] for k, v in logs.items()}
    d = arrays["d"][:, 0]
    late = t >= config.settle_time
    rows = []
    for label, xh, dh in (("PI-Observer q=%g" % config.q, arrays["x_pio"], arrays["d_pio"][:, 0]),
                          ("Luenberger", arrays["x_lue"], None)):
        e = xh - x
        rows.append({
            "observer": label,
            "rms position error [m]": rms(e[late, 0]),
            "rms velocity error [m/s]": rms(e[late, 1]),
            "rms load error [N]": rms(dh[late] - d[late]) if dh is not None else None,
            "peak load error [N]": float(np.abs(dh[late] - d[late]).max()) if dh is not None else None,
        })
    stem = "demo_pi_observer" + ("_discrete" if config.time_period > 0 else "")
    data = save_arrays(out_dir, stem, t=t, x=x, d=d, x_pio=arrays["x_pio"],
                       d_pio=arrays["d_pio"][:, 0], x_lue=arrays["x_lue"])
    fig, ax = new_figure(3, 1, sharex=True)
    ax[0, 0].plot(t, d, "k", lw=2, label="true load d")
    ax[0, 0].plot(t, arrays["d_pio"][:, 0], "C0--", label="PI-Observer d̂")
    ax[0, 0].set_ylabel("load [N]")
    ax[1, 0].plot(t, x[:, 0], "k", lw=2, label="true x1")
    ax[1, 0].plot(t, arrays["x_pio"][:, 0], "C0--", label="PI-Observer")
    ax[1, 0].plot(t, arrays["x_lue"][:, 0], "C3:", label="Luenberger")
    ax[1, 0].set_ylabel("position [m]")
    ax[2, 0].plot(t, arrays["x_pio"][:, 1] - x[:, 1], "C0", label="PI-Observer")
    ax[2, 0].plot(t, arrays["x_lue"][:, 1] - x[:, 1], "C3", label="Luenberger")
    ax[2, 0].set_ylabel("velocity error [m/s]")
    ax[2, 0].set_xlabel("t [s]")
    for a in ax[:, 0]:
        a.legend(loc="upper right", fontsize=8)
        a.grid(True, alpha=0.3)
    ax[0, 0].set_title(f"PI-Observer (q = {config.q:g}) vs Luenberger, unknown step + sine load")
    figs = [save_figure(fig, out_dir, stem)]
    notes = [f"PI-Observer gain: ||L2||_F = {np.linalg.norm(gain.L2):.6g} = sqrt(r q) to "
             f"{gain.identity_error:.1e}; observer poles {np.round(gain.observer_poles, 3)}"]
    return ScenarioResult(name=stem, metrics=rows, figures=figs, data=data, notes=notes)
