r"""Replay studies of Advanced PI-Observer criteria on logged plant signals (thesis §2.4–2.5).

A plant diagram is simulated once without noise (its trajectory does not depend on the open-loop
observers); its sampled known input ``u(k)``, clean output ``C x(t_k)`` and true disturbance
``d(t_k)`` are stored with the observers' design model in one ``.npz`` file
(:func:`save_signals`).  A replay then adds a seeded noise draw ``C_h h(k)``
(``numpy.random.default_rng(seed)``, Gaussian, one value per sample, as (2.44)) and runs in numpy,
**on the same noisy samples**, every estimator of the comparison:

* a fixed-q ZOH PI-Observer (4.10) at every q of a half-decade grid (the fair baseline: the
  best fixed q of the whole useful range, not of three values);
* the predicted-MSE criterion (:mod:`drake_pio.design.predicted_mse`) on a free-running bank;
* the thesis's API (cost (2.41), Fig. 2.3, re-seeded triple) through the library's own
  per-sample arithmetic :class:`~drake_pio.design.advanced_bank.DiscreteAPIBank`, at each ``μ`` given.

The replay reproduces the Drake diagram's discrete PI-Observer to round-off (the estimate at
``t_k`` is ``ẑ(k)``, which uses ``y`` up to ``y(k−1)``; checked in ``tests/test_predicted_mse.py``).
Every adaptive estimator outputs at ``t_{k+1}`` a prediction that uses ``y`` up to ``y(k)``,
the information pattern of the fixed-q observers it is compared with.

Metrics (``d`` in the observer's units; "event" = samples where the true ``d ≠ 0``: the
beam's contacts, the second plant's bursts): ``rel_event`` = RMS of ``d̂ − d`` during events
over the RMS of ``d`` there (``d̂ ≡ 0`` scores 1), ``event_rms``, ``quiet_rms`` = RMS of ``d̂``
between events, and for adaptive estimators the mean ``log10 q`` during and between events.
Decisions: ``docs/decisions/predicted_mse.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..design import ObserverGainGrid, extended_model, discretize_observer
from ..design.predicted_mse import PredictedMSECriterion, predicted_mse_design, replay_bank
from ..simulation import log_arrays, run_simulation
from .base import rms

__all__ = ["save_signals", "load_signals", "ReplayBank", "event_metrics", "replay_case",
           "half_decade_grid"]


def half_decade_grid(log10_min: float, log10_max: float) -> list[float]:
    """q = 10^log10_min, 10^(log10_min + 0.5), … 10^log10_max."""
    n = int(round(2 * (log10_max - log10_min))) + 1
    return [float(10 ** e) for e in np.linspace(log10_min, log10_max, n)]


def save_signals(path, *, t, u, y, d, A, B, C, N, period, noise_gains) -> Path:
    """Store one noise-free run and the observers' design model for :func:`replay_case`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, t=t, u=np.asarray(u, float).reshape(len(t), -1),
             y=np.asarray(y, float).reshape(len(t), -1), d=np.asarray(d, float).reshape(-1),
             A=A, B=B, C=C, N=N, period=float(period), noise_gains=np.asarray(noise_gains, float))
    return path


def record_signals(built, simulator, path, *, disturbance: str, model, excitation, period,
                   noise_gains) -> Path:
    """Simulate a built comparison once and store it with :func:`save_signals`.

    ``built`` is a :class:`~drake_pio.builders.base.BuiltDiagram` with the loggers ``"state"``
    and ``disturbance``; ``model`` the observers' design model (``A, B, C, N``); ``excitation``
    the known input as a function of the logged times.
    """
    sim = run_simulation(built.diagram, simulator)
    ctx = sim.get_context()
    t, X = log_arrays(built.loggers["state"], ctx)
    _, D = log_arrays(built.loggers[disturbance], ctx)
    return save_signals(path, t=t, u=excitation(t), y=X @ model.C.T, d=D[:, 0], A=model.A,
                        B=model.B, C=model.C, N=model.N, period=period, noise_gains=noise_gains)


def load_signals(path) -> dict:
    with np.load(Path(path)) as f:
        return {k: f[k] for k in f.files}


class ReplayBank:
    """ZOH PI-Observers (4.10) of the design model at the given q, ready for :func:`replay_bank`."""

    def __init__(self, signals: dict, q_values):
        s = signals
        self.q_values = np.asarray(sorted(q_values), float)
        self.model = extended_model(s["A"], s["B"], s["C"], s["N"])
        grid = ObserverGainGrid(s["A"], s["C"], s["N"], self.q_values)
        T = float(s["period"])
        self.gains = np.array([g.L for g in grid.gains])
        self.closed_loops = np.array([self.model.A_e - g.L @ self.model.C_e for g in grid.gains])
        obs = [discretize_observer(self.model, g.L, T) for g in grid.gains]
        self.A_d = np.array([o.A_d for o in obs])
        self.B_d = np.array([o.B_d for o in obs])
        self.L_d = np.array([o.L_d for o in obs])
        self.observers = obs
        self.period = T
        self.d_index = self.model.n          # one unknown input: the first extended state

    def index(self, q: float) -> int:
        return int(np.argmin(np.abs(np.log10(self.q_values) - np.log10(q))))

    def run(self, u, y):
        return replay_bank(self.A_d, self.B_d, self.L_d, self.model.C_e, u, y)

    def run_continuous(self, u, y_clean, noise):
        r"""Continuous members (2.9) over one sample each, exactly: the known input and the
        clean output linear between samples (first-order hold), the noise held (ZOH, Drake's
        ``RandomSource``).  With ``w = [u; y_clean]``, ``G_j = [B_e, L_j]``,
        ``Γ0 = ∫_0^T e^{F_j s} ds G_j`` and ``Γ1 = (1/T) ∫_0^T e^{F_j (T−τ)} τ dτ G_j``
        (the blocks of ``expm([[F_j, G_j, 0], [0, 0, I/T], [0, 0, 0]] T)``):

        .. math::  z_j(k+1) = Φ_j z_j(k) + (Γ0 − Γ1) w(k) + Γ1 w(k+1) + L_{d,j} v(k).

        Returns ``(Z, E)`` as :meth:`run`, ``E`` the innovations ``y(k) − C_e z_j(t_k)`` of
        ``y = y_clean + noise``.
        """
        from scipy.linalg import expm
        u = np.asarray(u, float).reshape(len(u), -1)
        yc = np.asarray(y_clean, float).reshape(len(y_clean), -1)
        v = np.asarray(noise, float).reshape(yc.shape)
        w = np.hstack([u, yc])
        w_next = np.vstack([w[1:], w[-1:]])          # no ramp after the last sample
        K, n = self.closed_loops.shape[:2]
        nw, T = w.shape[1], self.period
        Phi = np.empty((K, n, n))
        G0, G1 = np.empty((K, n, nw)), np.empty((K, n, nw))
        for j in range(K):
            G = np.hstack([self.model.B_e, self.gains[j]])
            M = np.zeros((n + 2 * nw, n + 2 * nw))
            M[:n, :n], M[:n, n:n + nw] = self.closed_loops[j], G
            M[n:n + nw, n + nw:] = np.eye(nw) / T
            E = expm(M * T)
            Phi[j], G0[j], G1[j] = E[:n, :n], E[:n, n:n + nw], E[:n, n + nw:]
        N = w.shape[0]
        drive = (np.einsum("knw,tw->tkn", G0 - G1, w) + np.einsum("knw,tw->tkn", G1, w_next)
                 + np.einsum("knm,tm->tkn", self.L_d, v))
        Z = np.empty((N + 1, K, n))
        Z[0] = 0.0
        Pt = np.ascontiguousarray(np.transpose(Phi, (0, 2, 1)))
        for k in range(N):
            Z[k + 1] = np.einsum("kn,knj->kj", Z[k], Pt) + drive[k]
        Ei = (yc + v)[:, None, :] - np.einsum("mn,tkn->tkm", self.model.C_e, Z[:-1])
        return Z, Ei


def event_metrics(d, d_hat, q=None) -> dict:
    """``rel_event``, ``event_rms``, ``quiet_rms`` (and mean log10 q in/between events)."""
    d, dh = np.asarray(d, float), np.asarray(d_hat, float)
    ev = d != 0.0
    ref = rms(d[ev])
    out = {"event_rms": rms(dh[ev] - d[ev]), "quiet_rms": rms(dh[~ev])}
    out["rel_event"] = out["event_rms"] / ref
    if q is not None:
        lq = np.log10(np.asarray(q, float))
        out["log10q_event"] = float(lq[ev].mean())
        out["log10q_quiet"] = float(lq[~ev].mean())
    return out


def _predicted_mse_run(bank: ReplayBank, Z, E, signals, settings: dict, *, held=None,
                       members: str = "discrete"):
    """Replay the predicted-MSE criterion over a free-running bank: (d̂ output, q(t)).

    ``members="discrete"``: the ZOH members (4.10), fed ``e_j(k) = y(k) − C_e ẑ_j(k)`` at every
    sample.  ``members="continuous"``: continuous members whose input ``y(k)`` is held over
    ``[t_k, t_{k+1})`` — at the hold instants exactly the ZOH recursion of ``Z`` — and a
    selector that reads, at ``t_k`` (k ≥ 1), a measurement whose held part ``held`` (``(N, m)``:
    the noise ``C_h h``, or all of ``y`` when ``y`` itself is held) still holds its value of
    ``t_{k−1}``: ``e_j(k) = y(k) − held(k) + held(k−1) − C_e z_j(t_k)``; the constants of
    ``predicted_mse_design(..., members="continuous")``.  Both output member ``j(k)``'s
    state at ``t_{k+1}``.
    """
    lo, hi = settings["q_min"], settings["q_max"]
    sel = np.flatnonzero((bank.q_values >= lo * (1 - 1e-9)) & (bank.q_values <= hi * (1 + 1e-9)))
    design = predicted_mse_design(bank.q_values[sel], bank.closed_loops[sel], bank.gains[sel],
                                  bank.model.C_e, bank.period, disturbance_index=bank.d_index,
                                  noise_gains=signals["noise_gains"], bandwidth=settings["bandwidth"],
                                  noise_member_q=settings["noise_member_q"],
                                  power_member_q=settings["power_member_q"], members=members)
    crit = PredictedMSECriterion(design, noise_window=int(settings["noise_window"]),
                                 power_time_constant=settings["power_time_constant"])
    N = E.shape[0]
    dh = Z[:, sel, bank.d_index]
    out = np.empty(N)
    q = np.empty(N)
    out[0] = dh[0, 0]
    q[0] = design.q_values[0]
    Es = E[:, sel]
    first = 0
    if members == "continuous":
        held = np.asarray(held, float).reshape(N, -1)
        Es = Es.copy()
        Es[1:] += (held[:-1] - held[1:])[:, None, :]
        out[1], q[1], first = dh[1, 0], design.q_values[0], 1   # no event at t = 0
    for k in range(first, N - 1):
        crit.update(Es[k], dh[k])
        j = crit.selected()
        out[k + 1] = dh[k + 1, j]          # member j(k)'s ẑ(k+1): data up to y(k)
        q[k + 1] = design.q_values[j]
    return out, q


def _thesis_run(bank_signals: dict, u, y, settings: dict):
    """The thesis's API (2.41), Fig. 2.3, through the library's DiscreteAPIBank arithmetic."""
    from ..design.advanced import q_lattice, validate_api_parameters
    from ..design.advanced_bank import DiscreteAPIBank
    s = bank_signals
    T = float(s["period"])
    p = validate_api_parameters(q_initial=settings.get("q_initial", 1e10), alpha=0.1, beta=10.0,
                                mu=settings["mu"], time_period=T,
                                q_range=(settings.get("q_min", 1.0), settings.get("q_max", 1e30)),
                                criterion=settings.get("criterion", "thesis"),
                                log_weight=settings.get("log_weight", 1.0))
    lattice = q_lattice(p.q_initial, p.alpha, p.beta, p.q_range)
    model = extended_model(s["A"], s["B"], s["C"], s["N"])
    grid = ObserverGainGrid(s["A"], s["C"], s["N"], lattice.values)
    bank = DiscreteAPIBank(model, [discretize_observer(model, g.L, T) for g in grid.gains], lattice, p)
    st = bank.initial_state()
    main_d = bank.main_estimate.start + model.n          # the main member's d̂
    kx = bank.layout.k.start
    N = y.shape[0]
    out, q = np.empty(N), np.empty(N)
    for k in range(N):
        out[k] = st[main_d]
        q[k] = lattice.values[int(st[kx])]
        bank.step(st, u[k], y[k])
    return out, q


def replay_case(signals: str, seed: int = 0, noise_std: float = 0.0, fixed_q: list | None = None,
                predicted_mse: dict | None = None, thesis: dict | None = None,
                keep_traces: bool = False, members: str = "discrete") -> dict:
    """One noise draw of one plant: every estimator's :func:`event_metrics` (a sweep job).

    Parameters
    ----------
    signals : str
        ``.npz`` file of :func:`save_signals`.
    seed : int
        Seed of the noise draw (``numpy.random.default_rng(seed)``).
    noise_std : float
        Std of ``h`` in (2.44), units of y; 0: no noise.
    fixed_q : list of float
        q of the fixed-q observers (and of the predicted-MSE bank's members).
    predicted_mse : dict of str → dict, optional
        Label → settings (``q_min``, ``q_max``, ``bandwidth`` rad/s, ``noise_member_q``,
        ``power_member_q``, ``noise_window`` samples, ``power_time_constant`` s).
    thesis : dict of str → dict, optional
        Label → settings of the thesis API (``mu``; optional ``q_initial``, ``q_min``, ``q_max``).
    keep_traces : bool
        Also return ``traces`` (label → d̂ list) and ``t``, ``d`` (for figures).
    members : {"discrete", "continuous"}
        The realisation replayed.  ``"continuous"``: every row (fixed q and the predicted-MSE
        bank) is a continuous PI-Observer (2.9) integrated exactly over each sample
        (:meth:`ReplayBank.run_continuous`: ``u`` and the clean output linear between
        samples, the noise held), the selector of :func:`_predicted_mse_run`
        ``members="continuous"``.

    Returns
    -------
    dict
        ``{"fixed": {q: metrics}, "adaptive": {label: metrics}}`` (q keys as ``"1e14.5"``).
    """
    s = load_signals(signals)
    y = s["y"].copy()
    noise = np.zeros_like(y)
    if noise_std > 0:
        h = np.random.default_rng(int(seed)).standard_normal(y.shape[0]) * float(noise_std)
        noise = h[:, None] * s["noise_gains"][None, :]
        y += noise
    u, d = s["u"], s["d"]
    qs = list(fixed_q or [])
    for v in (predicted_mse or {}).values():
        qs += [v["noise_member_q"], v["power_member_q"]]
    bank = ReplayBank(s, sorted(set(float(q) for q in qs)))
    if members == "continuous":
        Z, E = bank.run_continuous(u, s["y"], noise)
    else:
        Z, E = bank.run(u, y)
    res = {"fixed": {}, "adaptive": {}}
    traces = {}
    for q in fixed_q or []:
        dh = Z[:-1, bank.index(q), bank.d_index]
        key = f"1e{np.log10(q):g}"
        res["fixed"][key] = event_metrics(d, dh)
        traces[f"q={key}"] = dh
    for label, st in (predicted_mse or {}).items():
        dh, q = _predicted_mse_run(bank, Z[:-1], E, s, st, held=noise, members=members)
        res["adaptive"][label] = event_metrics(d, dh, q)
        traces[label] = dh
    for label, st in (thesis or {}).items():
        dh, q = _thesis_run(s, u, y, st)
        res["adaptive"][label] = event_metrics(d, dh, q)
        traces[label] = dh
    if keep_traces:
        res["t"] = s["t"]
        res["d"] = d
        res["traces"] = traces
    return res
