r"""Second test plant of the Advanced PI-Observer: two masses, three half-sine force bursts, noisy x2.

Scenario file ``diagrams/two_mass_bursts.yaml`` (kind ``two_mass_bursts``): fixed-q discrete
PI-Observers (4.10) and the thesis's API (2.41), Fig. 2.3, side by side on
:mod:`drake_pio.builders.two_mass`.  The predicted-MSE criterion is compared on the same plant
by replay (:mod:`drake_pio.scenarios.api_replay`, ``examples/predicted_mse_study.py``); the
numbers are in ``docs/decisions/predicted_mse.md``.

Metrics per observer (``d`` in N; "burst" = samples with true ``d ≠ 0``):
``rel_event`` (RMS of ``d̂ − d`` in bursts over the bursts' RMS; ``d̂ ≡ 0`` scores 1),
``event_rms``, ``quiet_rms`` (RMS of ``d̂`` between bursts), and for API rows the mean
``log10 q`` in and between bursts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..builders.two_mass import TwoMassBurstsConfig, make_two_mass_bursts_diagram
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from .api_replay import event_metrics, save_signals
from .base import ScenarioResult, register_scenario, save_arrays

__all__ = ["TwoMassBurstsScenario", "run", "replay_signals"]


@dataclass
class TwoMassBurstsScenario(TwoMassBurstsConfig):
    """Two-mass burst plant: fixed-q PI-Observers against API-Observers."""

    kind: str = "two_mass_bursts"


def replay_signals(config: TwoMassBurstsConfig, path) -> Path:
    """Simulate ``config`` once without noise (observers dropped) and store it for replay."""
    c = replace(config, noise_std=0.0, api=[], q_values=[1e8], log_period=config.time_period)
    built = make_two_mass_bursts_diagram(c)
    sim = run_simulation(built.diagram, c.simulator)
    ctx = sim.get_context()
    t, X = log_arrays(built.loggers["state"], ctx)
    _, D = log_arrays(built.loggers["burst"], ctx)
    m = built.model
    u = c.excitation_amplitude * np.sin(2 * np.pi * c.excitation_frequency * t)
    return save_signals(path, t=t, u=u, y=X @ m.C.T, d=D[:, 0], A=m.A, B=m.B, C=m.C, N=m.N,
                        period=c.time_period, noise_gains=[1.0])


def run(config: TwoMassBurstsScenario, out_dir: Path) -> ScenarioResult:
    """Simulate the comparison; metrics table and one figure (estimates, zoom, q(t))."""
    if not isinstance(config, TwoMassBurstsScenario):
        raise TypeError(f"two_mass_bursts scenario: config must be a TwoMassBurstsScenario, "
                        f"got {type(config).__name__}")
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    built = make_two_mass_bursts_diagram(config)
    sim = run_simulation(built.diagram, config.simulator)
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
    t, _ = log_arrays(built.loggers["state"], ctx)
    _, D = log_arrays(built.loggers["burst"], ctx)
    d = D[:, 0]
    rows, est, qs = [], {}, {}
    for label in built.observer_labels:
        _, Dh = log_arrays(built.loggers[f"{label}/disturbance"], ctx)
        q = None
        if f"{label}/q" in built.loggers:
            q = log_arrays(built.loggers[f"{label}/q"], ctx)[1][:, 0]
            qs[label] = q
        rows.append({"observer": label, **event_metrics(d, Dh[:, 0], q)})
        est[label] = Dh[:, 0]
    rows.append({"observer": "reference: d_hat = 0", **event_metrics(d, np.zeros_like(d))})
    fig, axes = new_figure(3 if qs else 2, 1, figsize=(9.0, 8.0 if qs else 6.0))
    i0 = int(np.argmax(np.abs(d)))
    a, b = config.burst_starts[0], config.burst_starts[0] + config.burst_durations[0]
    zoom = (a - 0.03, b + 0.05)
    for ax, window in zip(axes[:2, 0], (None, zoom)):
        sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
        ax.plot(t[sel], d[sel], "k-", lw=1.8, label="true d", zorder=10)
        for label, v in est.items():
            ax.plot(t[sel], v[sel], lw=0.9, label=label)
        ax.set_ylabel("d [N]")
        ax.set_ylim(-1.6 * np.abs(d).max(), 1.6 * np.abs(d).max())
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(f"two masses, half-sine bursts, noise {config.noise_std:g} mm "
                         f"(axes clipped to 1.6x the largest burst)")
    axes[1, 0].set_xlabel(f"t [s]  (zoom on the first burst, peak at {t[i0]:.3g} s)")
    axes[0, 0].legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if qs:
        for label, q in qs.items():
            axes[2, 0].semilogy(t, q, lw=1.0, label=label)
        for s0, tau in zip(config.burst_starts, config.burst_durations):
            axes[2, 0].axvspan(s0, s0 + tau, color="0.8", zorder=0)
        axes[2, 0].set_ylabel("q (design units)")
        axes[2, 0].set_xlabel("t [s]  (bursts shaded)")
        axes[2, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        axes[2, 0].grid(True, alpha=0.3)
    figs = [save_figure(fig, out_dir, "two_mass_bursts")]
    data = save_arrays(out_dir, "two_mass_bursts", t=t, d_true=d,
                       **{f"d_hat_{''.join(ch if ch.isalnum() else '_' for ch in k)}": v
                          for k, v in est.items()})
    notes = [f"simulated {config.simulator.duration:g} s in {wall:.1f} s wall (build included)",
             f"{len(config.burst_starts)} bursts; peak |d| = {np.abs(d).max():.4g} N; noise std "
             f"{config.noise_std:g} mm; observers {'discrete, T = ' + format(config.time_period, 'g') + ' s' if config.time_period > 0 else 'continuous'}"]
    return ScenarioResult(name="", metrics=rows, figures=figs, data=data, notes=notes)


register_scenario("two_mass_bursts", TwoMassBurstsScenario)(run)
