"""The demonstration every control engineer recognises: a mass-spring-damper with an unknown load.

The load (a step plus a sinusoid, in N) is unknown to the observers.  A PI-Observer
(2.9) estimates state and load; a Luenberger observer as fast as it (by default its poles are
the PI-Observer's fastest, ``luenberger_shape``) but without the load model estimates the state
only — its state estimate is biased by the load it does not know.  The loop is
:func:`drake_pio.builders.demo.make_demo_diagram`.  Run: ``drake-pio run demo_pi_observer``.
"""


from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..builders.demo import PIObserverDemo, make_demo_diagram
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from .base import ScenarioResult, register_scenario, rms, save_arrays


@dataclass
class PIObserverDemoScenario(PIObserverDemo):
    """The demonstration (:class:`~drake_pio.builders.demo.PIObserverDemo`) and its report."""

    settle_time: float = 1.0           # s, metrics are taken after this time


@register_scenario("pi_observer_demo", PIObserverDemoScenario)
def run_demo(config: PIObserverDemoScenario, out_dir: Path) -> ScenarioResult:
    """Mass-spring-damper with an unknown step + sine load: PI-Observer against Luenberger."""
    built = make_demo_diagram(config)
    diagram, logs, gain = built.diagram, built.loggers, built.gain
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
                       d_pio=arrays["d_pio"][:, 0], x_lue=arrays["x_lue"],
                       units={"t": "s", "x": ["m", "m/s"], "d": "N", "x_pio": ["m", "m/s"],
                              "d_pio": "N", "x_lue": ["m", "m/s"]})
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
