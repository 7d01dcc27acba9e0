"""The discrete PI-Observer on a controller: export it to C, compile, replay a logged run.

The demo plant of ``diagrams/demo_pi_observer_discrete.yaml`` (a mass-spring-damper with an
unknown step + sine load, position measured with noise, observer at 1 ms, (4.10)) is simulated
in Drake; the known input ``u`` and the measurement ``y`` are logged at the samples.  The
logged samples are replayed through the Drake ``PIObserver``'s own discrete update and through
its export (:func:`drake_pio.export.export_c`, compiled with the system C compiler under
``-std=c99 -Wall -Wextra -Werror -pedantic``); the C estimate of the load is plotted over
Drake's.

    PYTHONPATH=. python examples/export_pi_observer.py --out out/export_pi_observer [--duration 10]
"""

import argparse
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Multiplexer

from drake_pio.export import describe
from drake_pio.export.build import replay_export
from drake_pio.plotting import new_figure, save_figure
from drake_pio.scenarios.base import load_scenario
from drake_pio.builders.demo import _plant_matrices
from drake_pio.signals import add_piecewise_constant, add_sine, add_sum
from drake_pio.simulation import add_logger, add_measurement_noise, log_arrays, run_simulation
from drake_pio.systems.observers import make_pi_observer_from_q


def logged_run(duration: float):
    """Simulate the demo plant; return (t, u, y, d) at the samples and the PI-Observer."""
    _, c = load_scenario("demo_pi_observer_discrete")
    c.simulator.duration = duration
    A, B, C, N = _plant_matrices(c)
    T = c.time_period
    b = DiagramBuilder()
    u = add_sine(b, c.input_amplitude, c.input_frequency, name="known_input")
    load = add_sum(b, [add_piecewise_constant(b, [0.0, c.load_step_time], [[0.0, c.load_step]],
                                              "load_step"),
                       add_sine(b, c.load_sine_amplitude, c.load_sine_frequency, name="load_sine")],
                   "unknown_load")
    plant = b.AddNamedSystem("mass_spring_damper",
                             LinearSystem(A, np.hstack([B, N]), C, np.zeros((1, 2))))
    mux = b.AddNamedSystem("stack_u_d", Multiplexer([1, 1]))
    b.Connect(u, mux.get_input_port(0))
    b.Connect(load, mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port())
    y = add_measurement_noise(b, plant.get_output_port(), c.noise_std, c.noise_period)
    obs = make_pi_observer_from_q(A, B, C, N, c.q, time_period=T, name="pi_observer")
    logs = {"u": add_logger(b, u, "log_u", T), "y": add_logger(b, y, "log_y", T),
            "d": add_logger(b, load, "log_d", T)}
    sim = run_simulation(b.Build(), c.simulator)
    ctx = sim.get_context()
    t, U = log_arrays(logs["u"], ctx)
    arrays = {k: log_arrays(v, ctx)[1] for k, v in logs.items()}
    return t, U, arrays["y"], arrays["d"][:, 0], obs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/export_pi_observer")
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    t, U, Y, d, obs = logged_run(args.duration)
    prog = describe(obs)
    (Z, _, _), (Zd, _, _) = replay_export(obs, U, Y)
    # both: the estimate after the update with sample k, valid on (t_k, t_k+1]
    d_c, d_drake = Z[:, prog.n], Zd[:, prog.n]
    diff = np.abs(d_c - d_drake).max() / np.abs(d_drake).max()
    print(f"{len(t)} samples; max |d_hat C - d_hat Drake| / max |d_hat Drake| = {diff:.3g}")
    fig, ax = new_figure(1, 1)
    a = ax[0, 0]
    a.plot(t, d, "k", lw=2.5, label="load d (true)")
    a.step(t, d_drake, "C0", where="post", lw=2.0, label="d_hat, Drake PIObserver")
    a.step(t, d_c, "C1--", where="post", lw=1.0, label="d_hat, exported C")
    a.set_xlabel("t (s)")
    a.set_ylabel("load (N)")
    a.set_title("discrete PI-Observer (4.10), T = 1 ms: exported C over Drake")
    a.legend()
    path = save_figure(fig, out, "export_pi_observer")
    np.savez(out / "export_pi_observer.npz", t=t, u=U, y=Y, d=d, d_hat_drake=d_drake,
             d_hat_c=d_c)
    print(f"figure: {path}")
    return diff


if __name__ == "__main__":
    main()
