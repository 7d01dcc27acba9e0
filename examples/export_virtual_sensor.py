"""The virtual position sensor on a PLC: export it to C, compile it, replay a logged hydraulic run.

Thesis §4.2: the discrete PI-Observer (4.10) on the simplified cylinder model (4.8)–(4.9)
estimates the piston velocity from the two chamber pressures; its integral, corrected by the
reset rules of §4.2.2 at the end stops, is the virtual position.  The scenario
``diagrams/virtual_sensor.yaml`` (P position control of the full cylinder (4.1), driven twice
into an end stop) is simulated in Drake; the sensor's inputs are rebuilt at the 10 ms samples
of the logged run (:func:`drake_pio.export.scenario.virtual_sensor_samples`) and replayed
through the Drake ``VirtualPositionSensor``'s own discrete update and through its export
(:func:`drake_pio.export.export_c`, compiled with the system C compiler under ``-std=c99
-Wall -Wextra -Werror -pedantic``).  The C virtual position is plotted over Drake's and the
measured one; the maximum relative difference C vs Drake is printed.

    PYTHONPATH=. python examples/export_virtual_sensor.py --out out/export_virtual_sensor [--duration 24]
"""

import argparse
from pathlib import Path

import numpy as np

from drake_pio.export import describe
from drake_pio.export.build import replay_export
from drake_pio.export.scenario import scenario_observers, virtual_sensor_samples
from drake_pio.plotting import new_figure, save_figure
from drake_pio.scenarios.base import load_scenario
from drake_pio.scenarios.virtual_sensor import simulate_virtual_sensor

LOOP = "virtual"            # the loop closed on the virtual position


def logged_run(duration: float):
    """Simulate the scenario; return (t, U, Y, measured position) of the virtual loop, and the
    scenario's own sensor of that loop."""
    _, c = load_scenario("virtual_sensor")
    c.simulator.duration = duration
    t, data, _ = simulate_virtual_sensor(c)
    U, Y = virtual_sensor_samples(data[LOOP])
    sensor = scenario_observers("virtual_sensor")[f"{LOOP}_virtual_sensor"]
    return t, U, Y, data[LOOP]["x"][:, 0], sensor


def relative_difference(a, b) -> float:
    """max |a - b| / max |b| per column, the worst column."""
    a, b = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T
    return float((np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)).max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/export_virtual_sensor")
    ap.add_argument("--duration", type=float, default=24.0, help="simulated time, s")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t, U, Y, x_measured, sensor = logged_run(args.duration)
    prog = describe(sensor)
    (Zc, _, oc), (Zd, _, od) = replay_export(sensor, U, Y, prefix="virtual_sensor")
    # both: the values after the update with sample k, held on (t_k, t_k+1]
    diff_pos = relative_difference(oc["position"], od["position"])
    diff_est = relative_difference(Zc, Zd)
    diff = max(diff_pos, diff_est)
    print(f"{len(t)} samples of {args.duration:g} s; max relative difference C vs Drake: "
          f"position {diff_pos:.3g}, estimate [v, p_A, p_B, f] {diff_est:.3g}")
    fig, ax = new_figure(2, 1, sharex=True)
    a = ax[0, 0]
    a.plot(t, 1e3 * x_measured, "k", lw=2.5, label="piston position (measured, simulation)")
    a.step(t, 1e3 * od["position"], "C0", where="post", lw=2.0, label="virtual position, Drake")
    a.step(t, 1e3 * oc["position"], "C1--", where="post", lw=1.0, label="virtual position, exported C")
    a.set_ylabel("position (mm)")
    a.set_title(f"virtual sensor (4.10) + reset rules (4.2.2), T = {sensor.period * 1e3:g} ms: "
                "exported C over Drake")
    a.legend()
    b = ax[1, 0]
    b.step(t, Zd[:, prog.n], "C0", where="post", lw=2.0, label="f_hat, Drake")
    b.step(t, Zc[:, prog.n], "C1--", where="post", lw=1.0, label="f_hat, exported C")
    b.set_xlabel("t (s)")
    b.set_ylabel("force estimate (N)")
    b.legend()
    path = save_figure(fig, out, "export_virtual_sensor")
    np.savez(out / "export_virtual_sensor.npz", t=t, u=U, y=Y, x_measured=x_measured,
             position_drake=od["position"], position_c=oc["position"], estimate_drake=Zd,
             estimate_c=Zc)
    print(f"figure: {path}")
    return diff


if __name__ == "__main__":
    main()
