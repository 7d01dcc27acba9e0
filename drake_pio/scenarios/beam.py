r"""The elastic beam with a tip contact: PI-Observers at fixed q against the API-Observer — thesis §2.5.

Scenario files (``diagrams/beam_*.yaml``, kind ``beam_comparison``):

* ``beam_noise_free`` / ``beam_noise_free_discrete`` — case (a): perfect model, no noise
  (Figs. 2.7–2.9).
* ``beam_noisy`` / ``beam_noisy_discrete`` — case (b): white noise ``C_h h(t)`` of 0.5 % of the
  measurement amplitude and the real ξ 10 % above the observer's (Figs. 2.10–2.12, discrete
  2.13–2.15).
* ``beam_test_rig`` — §2.5.2: ``y = [x7, x9]``, ``B = N``, contact at ``x9 ≥ 2.15`` with a
  hysteretic (Hunt–Crossley) contact standing in for the rig's elastic-plastic one, discrete
  observers (Figs. 2.17–2.18).

Metrics, per observer (``d`` in m/s², the observer's unit; "contact" = samples where the
true ``d ≠ 0``):

* ``d_rms_contact``, ``d_peak_contact`` — RMS and peak of ``d̂ - d`` during contacts;
* ``d_rms_free`` — RMS of ``d̂`` between contacts (how quiet the estimate is);
* ``delay_ms`` — median over the contact pulses of the time from the true ``d`` reaching half
  its pulse peak to ``d̂`` reaching it (searched from the pulse start to one pulse length
  after its end; ``detected`` counts the pulses where it did).  A pulse where ``d̂`` crosses
  half the peak *before* the true ``d`` does, or already lies beyond it in the quiet stretch
  of one pulse length before the pulse, is counted in ``noise_crossings`` instead: that is
  the estimate's noise, not a detection (with noise, q = 1e16 would otherwise read
  "13/13 detected, −1 ms", faster than the truth);
* ``x9_rms`` — RMS of ``x̂9 - x9`` over the run, mm;
* API rows also ``log10q_contact`` / ``log10q_free`` — mean log10 q_m during and between
  contacts.

The last row, ``reference: d_hat = 0``, scores the estimate that is always zero: its
``d_rms_contact`` is the RMS of the true contact force, the yardstick for the others.

Measured (1 s simulated, seed 1; RMS contact-force error in m/s² during contacts; the last
column is the estimate d̂ = 0, i.e. the true contact RMS; wall times on the shared 2-core
machine under load):

======================  ======  ======  ======  ======  ======  ==========  ==========  =====
scenario                q=1e10  q=1e14  q=1e16  API     API     API log     API innov.  d̂=0
                                                thesis  log     [1e10,1e16] [1e10,1e16]
======================  ======  ======  ======  ======  ======  ==========  ==========  =====
noise-free, continuous  22.4    20.2    12.1    23.0    23.0    366         (discrete)  23.0
noise-free, discrete    22.4    20.5    11.2    23.0    23.0    132         20.7        23.0
noisy, continuous       22.2    21.5    45.6    22.8    22.8    80.3        (discrete)  22.8
noisy, discrete         22.3    21.8    45.3    22.8    22.8    141         23.2        22.8
======================  ======  ======  ======  ======  ======  ==========  ==========  =====

Test rig (q = 1e8 / 1e12 / API thesis / API log / API log [1e8, 1e12] / API innovation
[1e8, 1e12] / d̂ = 0): 50.1 / 50.4 / 50.5 / 813 / 51.7 / 52.0 / 50.9.
Wall: continuous ≈ 145–160 s, discrete ≈ 11–16 s.

The thesis's claim does not reproduce: the literal cost (2.41) with μ = 1/(1 µm)² and the log
criterion over [1, 1e30] both drive q to its lower bound 1 in the first steps (the output error
is zero before the first contact, so the q term decides) and it never comes back up — the
one-step difference of the output errors of the three members, started from the same estimate,
is far below one decade's price — so their estimate is d̂ ≈ 0.  Kept within [1e10, 1e16], the
log criterion does raise q at contacts, but the one-step search then switches q between the
bounds (every sample in discrete time; a sustained limit cycle in continuous time even without
noise), and the estimate is worse than every fixed q.  The library's ``innovation`` criterion
(one setting, w = 0.1, τ = 1 ms, for every case) raises q by 1.1–1.4 decades during contacts;
with noise it is the quietest between contacts of the observers that follow the contacts
(d̂ RMS 2.2 against 6.0 m/s² for q = 1e14 — the literal and log APIs are quieter only because
they estimate nothing; without noise it is louder than q = 1e14, 1.37 against 1.14), but its
contact-force RMS error is not below every fixed q with noise (23.2 vs 21.8) and 1.8× the best
fixed q without (20.7 vs 11.2).  With 5.6–7.1 ms pulses (56–71 samples at 1e-4 s; 13
contacts fall between 0.31 s and 1 s, the steady rate is one per period, 17.4 per second), no
observer here beats d̂ = 0 by much in RMS with noise: q = 1e14 detects every pulse 1.2 ms
late, q = 1e10 never reaches half a pulse, and q = 1e16's "detections" are its noise
(``noise_crossings``).  These fixed-q baselines are the thesis's three values only; the best
fixed q of a half-decade sweep (1e14.5 with noise, 1e17 without) and the predicted-MSE
criterion that beats it are in ``docs/decisions/predicted_mse.md``.

The default scenario (noisy, discrete) also runs that criterion in the Drake system
(``criterion="predicted_mse"``, the study's settings, ``API predicted-MSE``): contact-force
RMS error 20.75 m/s² against 21.76 for the best listed fixed q (1e14), 3.69 m/s² between
contacts against 6.02, 11 of 13 pulses detected (seed 1, one Drake noise draw).  Its claim
rows quote the replay study's comparison with the best fixed q of a half-decade sweep
(:data:`PREDICTED_MSE_STUDY`).

Discrete output convention of the API rows: the estimate at ``t_{k+1}`` is the main member's
prediction with the q chosen a sample earlier, at ``t_k`` (see
:class:`~drake_pio.builders.beam.ApiObserverSettings`; it also documents the re-seeding hazard
behind the test rig's ``API log`` row: d̂ frozen at −30 m/s² after a switch to q = 1).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.ticker import FuncFormatter, NullFormatter

from ..builders.beam import (ApiObserverSettings, BeamComparisonConfig, design_label,
                             make_beam_comparison_diagram, q_label)
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from .base import ScenarioResult, register_scenario, rms, save_arrays

__all__ = ["BeamScenario", "contact_pulses", "contact_force_metrics", "run", "claims",
           "replay_signals"]

CASES = ("noise_free", "noisy", "test_rig")


@dataclass
class BeamScenario(BeamComparisonConfig):
    """Elastic beam with tip contact: fixed-q PI-Observers against API-Observers (thesis §2.5)."""

    kind: str = "beam_comparison"
    case: str = "noisy"                  # noise_free | noisy | test_rig (selects the claim tested)
    figure_numbers: list[str] = field(default_factory=lambda: ["2.10", "2.11", "2.12"])
    zoom_start: float = 0.0              # s, zoomed panel of the figures; zoom_end <= zoom_start:
    zoom_end: float = 0.0                # s   around the largest pulse (6 ms before, 12 ms after)


def contact_pulses(d_true: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` sample ranges (stop exclusive) where ``d_true`` is non-zero."""
    c = np.asarray(d_true) != 0.0
    edges = np.diff(np.concatenate([[0], c.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def contact_force_metrics(t, d_true, d_hat, x9, x9_hat, *, min_pulse_fraction: float = 0.1) -> dict:
    """The contact-force metrics of one observer (see the module docstring).

    Parameters
    ----------
    t : (N,) s;  d_true, d_hat : (N,) m/s²;  x9, x9_hat : (N,) mm.
    min_pulse_fraction : float
        Pulses whose peak is below this fraction of the largest are not used for the delay
        (grazing contacts have no meaningful onset).
    """
    t, d, dh = (np.asarray(a, float).reshape(-1) for a in (t, d_true, d_hat))
    x9, x9h = np.asarray(x9, float).reshape(-1), np.asarray(x9_hat, float).reshape(-1)
    if not (t.size == d.size == dh.size == x9.size == x9h.size):
        raise ValueError(f"contact_force_metrics: arrays must have one length, got "
                         f"{[a.size for a in (t, d, dh, x9, x9h)]}")
    contact = d != 0.0
    err = dh - d
    pulses = contact_pulses(d)
    out = {"d_rms_contact": rms(err[contact]) if contact.any() else np.nan,
           "d_peak_contact": float(np.abs(err[contact]).max()) if contact.any() else np.nan,
           "d_rms_free": rms(dh[~contact]) if (~contact).any() else np.nan,
           "x9_rms": rms(x9h - x9)}
    peaks = [float(d[a:b].min()) for a, b in pulses]
    big = min(peaks) if peaks else 0.0
    delays, used, noise = [], 0, 0
    for (a, b), pk in zip(pulses, peaks):
        if pk > min_pulse_fraction * big:      # peaks are negative
            continue
        used += 1
        half = 0.5 * pk
        i_true = a + int(np.argmax(d[a:b] <= half))
        stop = min(d.size, b + (b - a))
        hit = np.flatnonzero(dh[a:stop] <= half)
        quiet_before = dh[max(0, a - (b - a)):a]
        # A crossing before the true one, or d̂ already beyond half the pulse in the quiet
        # stretch of one pulse length before it, is the estimate's noise, not a detection.
        if (quiet_before <= half).any() or (hit.size and a + hit[0] < i_true):
            noise += 1
        elif hit.size:
            delays.append(t[a + hit[0]] - t[i_true])
    out["delay_ms"] = float(np.median(delays) * 1e3) if delays else np.nan
    out["detected"] = f"{len(delays)}/{used}"
    out["noise_crossings"] = noise
    out["pulses"] = len(pulses)
    return out


def replay_signals(config: BeamComparisonConfig, path) -> Path:
    """Simulate ``config``'s plant once without noise and store it for a replay study.

    The observers do not act on the plant, so one noise-free run serves every noise draw
    (:func:`drake_pio.scenarios.api_replay.replay_case` adds ``C_h h(k)``); the observers'
    design model is the nominal one (:func:`~drake_pio.builders.beam.observer_models`).
    Requires discrete observers (``time_period > 0``): the samples are taken at that period.
    """
    from dataclasses import replace
    from .api_replay import record_signals
    if not config.time_period > 0:
        raise ValueError(f"replay_signals: the beam config must have discrete observers "
                         f"(time_period > 0), got {config.time_period!r}")
    c = replace(config, noise_std=0.0, api=[], q_values=[1e14], log_period=config.time_period)
    built = make_beam_comparison_diagram(c)
    return record_signals(
        built, c.simulator, path, disturbance="contact", model=built.observer_model,
        excitation=lambda t: c.excitation_amplitude * np.sin(2 * np.pi * built.excitation_frequency * t),
        period=c.time_period, noise_gains=c.noise_gains)


def _stem(num: str, what: str) -> str:
    return f"fig{num.replace('.', '_')}_{what}"


def _safe(label: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in label)


#: An estimate whose RMS between contacts exceeds this fraction of the largest |d| would
#: swamp the force plot; it gets a panel of its own.
SWAMPING_FRACTION = 0.25


def _swamping(d_true, d_hat) -> bool:
    free = np.asarray(d_true) == 0.0
    return bool(free.any() and rms(np.asarray(d_hat)[free]) > SWAMPING_FRACTION * np.abs(d_true).max())


def _shade_contacts(ax, t, pulses):
    """Grey bands over the contact ``pulses`` (index pairs into ``t``), the full height of ``ax``.

    One collection for all bands, with the pixels of one ``axvspan`` per band and the same
    x data limits, at a seventh of the cost of creating the spans (docs/decisions/benchmarks.md).
    """
    if not pulses:
        return
    spans = [(t[a], t[min(b, t.size - 1)]) for a, b in pulses]
    bands = PolyCollection([[(x0, 0.0), (x0, 1.0), (x1, 1.0), (x1, 0.0)] for x0, x1 in spans],
                           facecolors="0.85", edgecolors="0.85", zorder=0, label="contact",
                           transform=ax.get_xaxis_transform())
    ax.add_collection(bands, autolim=False)
    ax.update_datalim([(min(x0 for x0, _ in spans), np.nan), (max(x1 for _, x1 in spans), np.nan)],
                      updatey=False)


_STYLES = ("-", "--", "-.", ":")


def observer_color(i: int) -> str:
    """The colour of observer ``i`` (its index in the scenario's labels) in every figure."""
    return f"C{i % 10}"


def _quiet_rms(true, d_hat) -> float:
    free = np.asarray(true) == 0.0 if true is not None else slice(None)
    return rms(np.asarray(d_hat)[free]) if np.any(free) else 0.0


def _symlog_ticks(lin: float, top: float) -> list[float]:
    """Ticks of a symlog axis: 0, ±(a round value ≤ ``lin``), ±decades above ``lin`` up to ``top``
    (the default puts decades inside the linear band, where their labels overlap)."""
    e = math.floor(math.log10(lin))
    r = max(m * 10.0 ** e for m in (1, 2, 5) if m * 10.0 ** e <= lin)
    pos = [r] + [10.0 ** k for k in range(e + 1, math.ceil(math.log10(max(top, lin))) + 1)
                 if 10.0 ** k > 2 * lin]
    return sorted([-p for p in pos] + [0.0] + pos)


def _plot(out_dir, stem, t, true, estimates, labels, swamping, ylabel, title, zoom, true_label,
          pulses, ylim=None):
    """Full run and zoom of the readable estimates, plus a panel of the swamping ones (own scale)."""
    calm = [i for i in range(len(labels)) if not swamping[i]]
    wild = [i for i in range(len(labels)) if swamping[i]]
    rows = 2 + bool(wild)
    fig, axes = new_figure(rows, 1, figsize=(11.0, 2.9 * rows + 0.6))
    panels = [(axes[0, 0], None, calm), (axes[1, 0], zoom, calm)]
    if wild:
        panels.append((axes[2, 0], None, wild))
    for ax, window, which in panels:
        sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
        _shade_contacts(ax, t, [(a, b) for a, b in pulses
                                if window is None or (t[a] <= window[1] and t[b - 1] >= window[0])])
        if true is not None:
            ax.plot(t[sel], true[sel], "k-", lw=1.8, label=true_label, zorder=10)
        # the noisiest estimate underneath, the quietest on top, so that no band hides the
        # others; colours follow ``labels`` (as in the q(t) figure)
        noise = {i: _quiet_rms(true, estimates[i]) for i in which}
        for z, i in enumerate(sorted(which, key=lambda i: -noise[i])):
            ax.plot(t[sel], estimates[i][sel], lw=1.0 if window else 0.7, label=labels[i],
                    color=observer_color(i), ls=_STYLES[(i // 10) % 4],
                    alpha=1.0 if window else 0.75, zorder=2 + z)
        handles, names = ax.get_legend_handles_labels()
        order = sorted(range(len(names)), key=lambda k: (names[k] not in (true_label, "contact"),
                                                       labels.index(names[k]) if names[k] in labels else -1))
        handles, names = [handles[k] for k in order], [names[k] for k in order]
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if ylim is not None and which is calm:
            ax.set_ylim(*ylim)
        ax.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0)
    axes[0, 0].set_title(title + ("\n(axes clipped to the true signal's range)" if ylim else ""),
                         fontsize=10)
    axes[0, 0].set_xlabel("t [s]")
    axes[1, 0].set_xlabel(f"t [s]  (zoom on {zoom[0]:g}–{zoom[1]:g} s: a large pulse)")
    if wild:
        # symmetric log beyond the true signal's range: spikes and a frozen offset both show
        if true is not None and np.abs(true).max() > 0:
            lin = float(np.abs(true).max())
            top = max(float(np.abs(estimates[i]).max()) for i in wild)
            axes[2, 0].set_yscale("symlog", linthresh=lin, linscale=2.0)
            axes[2, 0].set_yticks(_symlog_ticks(lin, top))
            axes[2, 0].yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axes[2, 0].yaxis.set_minor_formatter(NullFormatter())
        axes[2, 0].set_title("estimates that would swamp the plots above (own scale, logarithmic "
                             "beyond the true signal's range)", fontsize=9)
        axes[2, 0].set_xlabel("t [s]")
    return save_figure(fig, out_dir, stem)


#: Short names and column titles of the side-by-side figure of the discrete designs.
_DESIGN_NAMES = {"zoh": "(4.10)", "riccati": "discrete Riccati"}
_DESIGN_TITLES = {"zoh": "ZOH design (4.10), as in the thesis",
                  "riccati": "discrete Riccati design (ZOH of the extended plant)"}


def _design_plot(out_dir, stem, t, d, estimates: dict, q_labels, designs, zoom, pulses, title):
    """The fixed-q contact-force estimates, one column per discrete design (same axes, same
    colour per q): the full run and the zoom on a large pulse."""
    ncol = len(designs)
    fig, axes = new_figure(2, ncol, figsize=(6.2 * ncol, 6.6), sharey="row")
    lim = (1.6 * min(d.min(), -1e-9), 0.6 * max(-d.min(), 1e-9))
    # an estimate that would swamp the full-run panel (in either design) is shown in the zoom only
    loud = {label for label in q_labels for design in designs
            if _swamping(d, estimates[design_label(label, design, designs)])}
    for j, design in enumerate(designs):
        for row, window in ((0, None), (1, zoom)):
            ax = axes[row, j]
            sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
            _shade_contacts(ax, t, [(a, b) for a, b in pulses if window is None
                                    or (t[a] <= window[1] and t[b - 1] >= window[0])])
            ax.plot(t[sel], d[sel], "k-", lw=1.8, label="true d", zorder=10)
            for i, label in enumerate(q_labels):
                if window is None and label in loud:
                    continue
                ax.plot(t[sel], estimates[design_label(label, design, designs)][sel],
                        lw=1.0 if window else 0.7, color=f"C{i}", label=label)
            ax.set_ylim(*lim)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("t [s]" if window is None else
                          f"t [s]  (zoom on {window[0]:g}–{window[1]:g} s)")
            if j == 0:
                ax.set_ylabel("d [m/s²] (tip acceleration)")
        axes[0, j].set_title(_DESIGN_TITLES.get(design, design) + (
            f"\n({', '.join(sorted(loud))}: zoom only, its noise would hide the others)"
            if loud else ""), fontsize=10)
    axes[1, -1].legend(fontsize=8, loc="lower right")
    fig.suptitle(title, fontsize=11)
    return save_figure(fig, out_dir, stem)


def _zoom_window(config, t, d) -> tuple[float, float]:
    """The configured zoom, or (``zoom_end <= zoom_start``) 6 ms before to 12 ms after the largest |d|."""
    if config.zoom_end > config.zoom_start:
        return (config.zoom_start, config.zoom_end)
    tp = float(t[int(np.argmax(np.abs(d)))])
    return (tp - 6e-3, tp + 12e-3)


def run(config: BeamScenario, out_dir: Path) -> ScenarioResult:
    """Elastic beam with tip contact: fixed-q PI-Observers and API-Observers side by side (§2.5)."""
    if not isinstance(config, BeamScenario):
        raise TypeError(f"beam scenario: config must be a BeamScenario, got {type(config).__name__}")
    if config.case not in CASES:
        raise ValueError(f"beam scenario: case must be one of {CASES}, got {config.case!r}")
    if len(config.figure_numbers) != 3:
        raise ValueError(f"beam scenario: figure_numbers must hold 3 entries (force, x9, q), "
                         f"got {config.figure_numbers}")
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    built = make_beam_comparison_diagram(config)
    t_build = time.perf_counter() - t0
    sim = run_simulation(built.diagram, config.simulator)
    wall = time.perf_counter() - t0 - t_build
    ctx = sim.get_context()
    t, X = log_arrays(built.loggers["state"], ctx)
    _, D = log_arrays(built.loggers["contact"], ctx)
    d = D[:, 0]
    tip = built.plant_model.tip_index
    x9 = X[:, tip]
    contact = d != 0.0
    rows, d_hats, x9_hats, q_logs = [], [], [], {}
    for label in built.observer_labels:
        _, Z = log_arrays(built.loggers[f"{label}/state"], ctx)
        _, Dh = log_arrays(built.loggers[f"{label}/disturbance"], ctx)
        m = contact_force_metrics(t, d, Dh[:, 0], x9, Z[:, tip])
        row = {"observer": label, **m}
        if f"{label}/q" in built.loggers:
            _, Q = log_arrays(built.loggers[f"{label}/q"], ctx)
            lq = np.log10(Q[:, 0])
            q_logs[label] = Q[:, 0]
            row["log10q_contact"] = float(lq[contact].mean()) if contact.any() else np.nan
            row["log10q_free"] = float(lq[~contact].mean()) if (~contact).any() else np.nan
            row["log10q_max"] = float(lq.max())
        rows.append(row)
        d_hats.append(Dh[:, 0])
        x9_hats.append(Z[:, tip])
    # What an estimate d̂ = 0, x̂9 = 0 scores: the yardstick for the RMS columns.
    rows.append({"observer": "reference: d_hat = 0",
                 **contact_force_metrics(t, d, np.zeros_like(d), x9, np.zeros_like(x9))})
    y_amp = np.abs(X[:, np.asarray(config.outputs) - 1]).max(axis=0)
    sim_config = config.simulator.config
    notes = [f"case: {config.case}",
             f"simulated {config.simulator.duration:g} s in {wall:.1f} s wall "
             f"({config.simulator.duration / wall:.3g} simulated s per wall s; build {t_build:.1f} s; "
             f"integrator {sim_config.integration_scheme}, "
             f"{'accuracy ' + format(sim_config.accuracy, 'g') if sim_config.use_error_control else 'fixed step ' + format(sim_config.max_step_size, 'g')})",
             f"observers {'discrete, T = ' + format(config.time_period, 'g') + ' s' if config.time_period > 0 else 'continuous'}; "
             f"excitation {config.excitation_amplitude:g} at {built.excitation_frequency:.4g} Hz; "
             f"real xi / observer xi = {config.plant_xi_factor:g}",
             f"{len(contact_pulses(d))} contact pulses; peak true d = {d.min():.4g} m/s^2; "
             f"max x9 = {x9.max():.4g} mm; measurement amplitudes {np.round(y_amp, 4).tolist()} mm"
             + (f"; noise std {config.noise_std:g} mm = {100 * config.noise_std / y_amp[-1]:.3g} % of "
                f"the amplitude of y{len(y_amp)} (C_h = {config.noise_gains})" if config.noise_std > 0 else
                "; no measurement noise")]
    figs, data = [], []
    zoom = _zoom_window(config, t, d)
    pulses = contact_pulses(d)
    nf, nx, nq = config.figure_numbers
    labels = built.observer_labels
    swamping = [_swamping(d, v) for v in d_hats]
    mode = "discrete" if config.time_period > 0 else "continuous"
    figs.append(_plot(out_dir, _stem(nf, "contact_force"), t, d, d_hats, labels, swamping,
                      "d [m/s²] (tip acceleration)",
                      f"Fig. {nf}: contact force (as tip acceleration), true vs estimated ({config.case}, {mode})",
                      zoom, "true d", pulses, ylim=(1.6 * min(d.min(), -1e-9), 0.6 * max(-d.min(), 1e-9))))
    data += save_arrays(out_dir, _stem(nf, "contact_force"), t=t, d_true=d,
                        **{f"d_hat_{_safe(l)}": v for l, v in zip(labels, d_hats)},
                        units={"t": "s", "d_true": "m/s^2",
                               **{f"d_hat_{_safe(l)}": "m/s^2" for l in labels}})
    designs = list(config.discrete_designs)
    if config.time_period > 0 and len(designs) > 1:
        figs.append(_design_plot(
            out_dir, _stem(nf, "contact_force_designs"), t, d, dict(zip(labels, d_hats)),
            [q_label(float(q)) for q in config.q_values], designs, zoom, pulses,
            f"Fig. {nf}: contact force (as tip acceleration), true vs estimated by the fixed-q "
            f"PI-Observers ({config.case}, discrete T = {config.time_period:g} s): "
            f"{' vs '.join(_DESIGN_NAMES.get(x, x) for x in designs)}"))
    # x9 estimates stay within the plot's range for every observer here: no separate panel
    figs.append(_plot(out_dir, _stem(nx, "x9"), t, x9, x9_hats, labels, [False] * len(labels), "x9 [mm]",
                      f"Fig. {nx}: tip displacement x9, true vs estimated ({config.case}, {mode})",
                      zoom, "true x9", pulses,
                      ylim=(x9.min() - 0.3 * np.ptp(x9), x9.max() + 0.3 * np.ptp(x9))))
    data += save_arrays(out_dir, _stem(nx, "x9"), t=t, x9=x9,
                        **{f"x9_hat_{_safe(l)}": v for l, v in zip(labels, x9_hats)},
                        units={"t": "s", "x9": "mm", **{f"x9_hat_{_safe(l)}": "mm" for l in labels}})
    if q_logs:
        # one panel per API-Observer: a chattering variant cannot hide the others
        nrow = len(q_logs) + 1
        fig, axes = new_figure(nrow, 1, figsize=(11.0, 1.5 * nrow + 1.2), sharex=True)
        qmin = min(float(np.min(q)) for q in q_logs.values())
        qmax = max(float(np.max(q)) for q in q_logs.values())
        for i, (lab, q) in enumerate(q_logs.items()):
            ax = axes[i, 0]
            _shade_contacts(ax, t, pulses)
            ax.semilogy(t, q, lw=1.0, color=observer_color(labels.index(lab)), label=lab)
            ax.set_ylim(qmin / 10, qmax * 10)
            ax.set_ylabel("q_m")
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        axes[0, 0].set_title(f"Fig. {nq}: online adapted q of the API-Observers ({config.case}, {mode}); "
                             f"contacts shaded; q in design units (y in mm, d in m/s²)", fontsize=10)
        axes[-1, 0].plot(t, d, "k-", lw=1.0, label="true d")
        _shade_contacts(axes[-1, 0], t, pulses)
        axes[-1, 0].set_ylabel("true d [m/s²]")
        axes[-1, 0].set_xlabel("t [s]")
        axes[-1, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        for a in axes[:, 0]:
            a.grid(True, alpha=0.3)
        figs.append(save_figure(fig, out_dir, _stem(nq, "q")))
        data += save_arrays(out_dir, _stem(nq, "q"), t=t, d_true=d,
                            **{f"q_{_safe(l)}": v for l, v in q_logs.items()},
                            units={"t": "s", "d_true": "m/s^2", **{f"q_{_safe(l)}": "1" for l in q_logs}})
    return ScenarioResult(name="", metrics=rows, figures=figs, data=data, notes=notes,
                          values=claim_values(config, rows))


#: Row keys of the metrics table that the claims read, stored under machine keys.
_CLAIM_KEYS = ("d_rms_contact", "log10q_contact", "log10q_free", "log10q_max")


def claim_values(config, rows: list[dict], fixed_keys=("d_rms_contact",),
                 api_keys=_CLAIM_KEYS) -> dict:
    """``ScenarioResult.values`` of a comparison run: ``case/<case>`` (1.0, when the config
    has a case), and per observer ``fixed/<q>/<key>`` or ``api/<label>/<key>``, with
    ``api/<label>/criterion_<name>`` = 1.0.

    ``rows`` are the metrics rows, found by their ``observer`` label
    (:func:`~drake_pio.builders.beam.q_label`, :func:`~drake_pio.builders.beam.design_label`);
    with several discrete designs the first one's values carry the plain keys and each further
    design's the prefix ``design/<name>/``."""
    from ..builders.beam import design_label, q_label

    values = {f"case/{config.case}": 1.0} if getattr(config, "case", None) else {}
    values["time_period"] = float(config.time_period)
    by_label = {row["observer"]: row for row in rows}
    designs = tuple(getattr(config, "discrete_designs", None) or ("zoh",))
    designs = designs if config.time_period > 0 else ("zoh",)
    for design in designs:
        # the first design (the thesis's (4.10) by default) under the plain keys the claims
        # read; a further design under design/<name>/...
        pre = "" if design == designs[0] else f"design/{design}/"
        for q in config.q_values:
            row = by_label[design_label(q_label(float(q)), design, designs)]
            mant, _, exp = format(float(q), "g").partition("e")
            name = f"{mant}e{int(exp)}" if exp else mant              # 1e14, 3.16228e11
            values.update({f"{pre}fixed/{name}/{k}": float(row[k]) for k in fixed_keys})
        for a in config.api:
            row = by_label[design_label(a.label, design, designs)]
            values[f"{pre}api/{a.label}/criterion_{a.criterion}"] = 1.0
            values.update({f"{pre}api/{a.label}/{k}": float(row[k]) for k in api_keys})
    return values


def _by_prefix(values: dict, prefix: str) -> dict:
    """``{name: {key: value}}`` of the entries ``<prefix>/<name>/<key>``."""
    out: dict = {}
    for k, v in values.items():
        if k.startswith(prefix + "/"):
            name, _, key = k[len(prefix) + 1:].rpartition("/")
            if key and name:
                out.setdefault(name, {})[key] = v
    return out


def claims(result: ScenarioResult) -> list[dict]:
    """This library's reading of the thesis's claim (§2.5.1), measured (reads ``result.values``)."""
    v = result.values
    case = next((k[5:] for k in v if k.startswith("case/")), "")
    fixed = _by_prefix(v, "fixed")
    apis = _by_prefix(v, "api")
    if not fixed or not apis:
        return []
    best_q = min(fixed, key=lambda q: fixed[q]["d_rms_contact"])
    best = {"observer": f"PIO q={best_q}", **fixed[best_q]}
    # The baseline is the best of the listed q only; a half-decade sweep's best is stronger
    # (docs/decisions/predicted_mse.md), so the verdict names the set it was judged against.
    among = f" (best of the listed q only: {', '.join(sorted(fixed, key=float))})"
    out = []
    for label, a in apis.items():
        a = {"observer": label, **a}
        rms = a["d_rms_contact"]
        if case in ("noisy", "test_rig"):
            ok = all(rms < r["d_rms_contact"] for r in fixed.values())
            out.append({"claim": f"{'noisy case' if case == 'noisy' else 'simulated test rig'}: "
                                 f"{a['observer']} contact-force RMS error below every fixed-q observer's",
                        "reference": "Figs. 2.10-2.15, §2.5.1" if case == "noisy" else "Fig. 2.17, §2.5.2",
                        "figure": None,
                        "measured": f"{a['observer']} {rms:.4g} m/s² vs best fixed {best['observer']} "
                                    f"{best['d_rms_contact']:.4g}{among}",
                        "verdict": "reproduced" if ok else "not reproduced"})
        elif case == "noise_free":
            ok = rms <= 1.2 * best["d_rms_contact"]
            out.append({"claim": f"noise-free case: {a['observer']} contact-force RMS error within 20 % of the best fixed q",
                        "reference": "Figs. 2.7-2.9, §2.5.1", "figure": None,
                        "measured": f"{a['observer']} {rms:.4g} m/s² vs best fixed {best['observer']} "
                                    f"{best['d_rms_contact']:.4g} (ratio {rms / best['d_rms_contact']:.3g}){among}",
                        "verdict": "reproduced" if ok else "not reproduced"})
        rise = a["log10q_contact"] - a["log10q_free"]
        verdict = ("reproduced" if rise >= 1.0 else "partly reproduced (less than a decade)"
                   if rise > 0 else "not reproduced")
        out.append({"claim": f"{a['observer']}: q(t) higher during contacts than between them "
                             f"(reproduced: by at least a decade on average)",
                    "reference": "Figs. 2.9, 2.12, 2.15, 2.18", "figure": None,
                    "measured": f"mean log10 q {a['log10q_contact']:.3g} in contact vs {a['log10q_free']:.3g} "
                                f"between (max {a['log10q_max']:.3g})",
                    "verdict": verdict})
    pmse = [label for label, a in apis.items() if "criterion_predicted_mse" in a]
    realisation = "discrete" if v.get("time_period", 0.0) > 0 else "continuous"
    for label in pmse:
        study = PREDICTED_MSE_STUDY.get((case, realisation))
        if study is not None:
            out.append({"claim": f"{label}: contact-force error against the best fixed q of a "
                                 f"half-decade sweep (replay study, fresh seeds 101-115)",
                        "reference": "Fig. 2.2, §2.4; docs/decisions/predicted_mse.md",
                        "figure": None, "measured": study[0], "verdict": study[1]})
    for c in out:
        c.pop("figure")
    return out


#: The replay study's measured comparison of the predicted-MSE criterion (settings of
#: docs/decisions/predicted_mse.md) with the best fixed q of a half-decade sweep, chosen in
#: hindsight on the same seeds; printed by examples/predicted_mse_study.py.  It is a
#: recorded measurement (numpy noise draws), not this run's: this run's row is in the table.
PREDICTED_MSE_STUDY = {
    ("noisy", "discrete"): (
        "rel_event 0.986x the best fixed q (1e14.5) on average (range 0.970-1.017), below it in "
        "14 of 15 seeds, quiet RMS 3.76 against 10.2 m/s^2; without noise 1.128x the best "
        "fixed q (1e17)", "reproduced in the replay study (14/15 seeds)"),
    ("noise_free", "discrete"): (
        "rel_event 1.128x the best fixed q (1e17), quiet RMS 4.99 against 15.7 m/s^2",
        "within 1.15x in the replay study"),
    ("noisy", "continuous"): (
        "rel_event 0.984x the best fixed q (1e14.5) on average (range 0.967-1.013), below it in "
        "14 of 15 seeds, quiet RMS 3.72 against 10.1 m/s^2; without noise 1.143x the best "
        "fixed q (1e20.5)", "reproduced in the replay study (14/15 seeds)"),
}


register_scenario("beam_comparison", BeamScenario, claims=claims)(run)

# keep the import visible for YAML users: ApiObserverSettings is the type of the ``api`` entries
_ = ApiObserverSettings
