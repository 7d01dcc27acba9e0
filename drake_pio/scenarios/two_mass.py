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
from .api_replay import event_metrics, record_signals
from .beam import (_by_prefix, _plot, _shade_contacts, _swamping, claim_values, contact_pulses,
                   observer_color)
from .base import ScenarioResult, register_scenario, save_arrays

__all__ = ["TwoMassBurstsScenario", "run", "replay_signals", "claims", "PREDICTED_MSE_STUDY"]


@dataclass
class TwoMassBurstsScenario(TwoMassBurstsConfig):
    """Two-mass burst plant: fixed-q PI-Observers against API-Observers."""

    kind: str = "two_mass_bursts"


def replay_signals(config: TwoMassBurstsConfig, path) -> Path:
    """Simulate ``config`` once without noise (observers dropped) and store it for replay."""
    c = replace(config, noise_std=0.0, api=[], q_values=[1e8], log_period=config.time_period)
    built = make_two_mass_bursts_diagram(c)
    return record_signals(
        built, c.simulator, path, disturbance="burst", model=built.model,
        excitation=lambda t: c.excitation_amplitude * np.sin(2 * np.pi * c.excitation_frequency * t),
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
    # the beam's figure layout: estimates that would swamp the plot get a panel of their own
    labels = list(est)
    pulses = contact_pulses(d)
    big = float(np.abs(d).max())
    i0 = int(np.argmax(np.abs(d)))
    zoom = (float(t[i0]) - 0.04, float(t[i0]) + 0.06)
    figs = [_plot(out_dir, "two_mass_bursts_force", t, d, [est[k] for k in labels], labels,
                  [_swamping(d, est[k]) for k in labels], "d [N] (force on m2)",
                  f"two masses, half-sine bursts, noise {config.noise_std:g} mm: true vs estimated d",
                  zoom, "true d", pulses, ylim=(-1.6 * big, 1.6 * big))]
    if qs:
        fig, axes = new_figure(len(qs), 1, figsize=(11.0, 1.8 * len(qs) + 1.2), sharex=True)
        for i, (label, q) in enumerate(qs.items()):
            ax = axes[i, 0]
            _shade_contacts(ax, t, pulses)
            ax.semilogy(t, q, lw=1.0, color=observer_color(labels.index(label)), label=label)
            ax.set_ylabel("q (design units)")
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_title("online adapted q of the API-Observers; bursts shaded "
                             "(q in design units: y in mm, d in N)", fontsize=10)
        axes[-1, 0].set_xlabel("t [s]")
        figs.append(save_figure(fig, out_dir, "two_mass_bursts_q"))
    d_hats = {f"d_hat_{''.join(ch if ch.isalnum() else '_' for ch in k)}": v for k, v in est.items()}
    data = save_arrays(out_dir, "two_mass_bursts", t=t, d_true=d, **d_hats,
                       units={"t": "s", "d_true": "N", **{k: "N" for k in d_hats}})
    notes = [f"simulated {config.simulator.duration:g} s in {wall:.1f} s wall (build included)",
             f"{len(config.burst_starts)} bursts; peak |d| = {np.abs(d).max():.4g} N; noise std "
             f"{config.noise_std:g} mm; observers {'discrete, T = ' + format(config.time_period, 'g') + ' s' if config.time_period > 0 else 'continuous'}"]
    values = claim_values(config, rows, fixed_keys=("rel_event", "quiet_rms"),
                          api_keys=("rel_event", "quiet_rms"))
    values["noise_std"] = float(config.noise_std)
    return ScenarioResult(name="", metrics=rows, figures=figs, data=data, notes=notes,
                          values=values)


#: The replay study's comparison of the predicted-MSE criterion with the best fixed q of a
#: half-decade sweep on this plant (fresh seeds 101-115, docs/decisions/predicted_mse.md;
#: printed by examples/predicted_mse_study.py): a recorded measurement, not this run's.
PREDICTED_MSE_STUDY = {
    "noisy": ("rel_event 1.054x the best fixed q (1e9) on average (range 0.986-1.123), below it "
              "in 1 of 15 seeds; quiet RMS 2.29 against 3.22 N",
              "not reproduced in the replay study (1/15 seeds)"),
    "noise_free": ("rel_event 1.126x the best fixed q (1e11.5)", "within 1.15x in the replay study"),
}


def claims(result: ScenarioResult) -> list[dict]:
    """Each API variant's burst error against the best of the run's fixed q (reads
    ``result.values``), and the predicted-MSE criterion's replay-study verdict.

    The criterion applied: an adaptive q is worth it when its burst error is at most the
    best fixed q's.  The run's fixed q are the listed ones; the replay study's baseline is a
    half-decade sweep, quoted for the predicted-MSE row."""
    v = result.values
    fixed, apis = _by_prefix(v, "fixed"), _by_prefix(v, "api")
    if not fixed or not apis:
        return []
    noisy = v.get("noise_std", 0.0) > 0
    best = min(fixed, key=lambda q: fixed[q]["rel_event"])
    ref = fixed[best]["rel_event"]
    listed = ", ".join(sorted(fixed, key=float))
    out = []
    for label, a in apis.items():
        ratio = a["rel_event"] / ref
        out.append({
            "claim": f"{label}: burst error at most the best fixed q's "
                     f"({'with' if noisy else 'without'} noise)",
            "reference": "§2.4, Fig. 2.2 (second test plant)",
            "measured": f"rel_event {a['rel_event']:.4g} vs best fixed q={best} {ref:.4g} "
                        f"(ratio {ratio:.3f}; listed q {listed}); quiet RMS "
                        f"{a['quiet_rms']:.3g} vs {fixed[best]['quiet_rms']:.3g} N",
            "verdict": "reproduced" if ratio <= 1.0 else "not reproduced"})
        if "criterion_predicted_mse" in a:
            measured, verdict = PREDICTED_MSE_STUDY["noisy" if noisy else "noise_free"]
            out.append({"claim": f"{label}: burst error against the best fixed q of a "
                                 f"half-decade sweep (replay study, fresh seeds 101-115)",
                        "reference": "Fig. 2.2, §2.4; docs/decisions/predicted_mse.md",
                        "measured": measured, "verdict": verdict})
    return out


register_scenario("two_mass_bursts", TwoMassBurstsScenario, claims=claims)(run)
