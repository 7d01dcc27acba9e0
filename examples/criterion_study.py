"""The literal cost (2.41) against this library's criteria and fixed-q PI-Observers (thesis §2.4).

A small linear plant (two masses, pulsed unknown force, noise) observed by fixed-q discrete
PI-Observers (4.10) and by the discrete API-Observer's bank with the criteria ``thesis``,
``log`` and ``innovation`` (docs/decisions/advanced-observer.md)::

    python examples/criterion_study.py

What it measured (2-core shared machine, Dec 2026; rerun for current numbers): the literal
cost with ``μ = 1/σ²`` leaves q at its lower bound (the pulse is never estimated); larger μ lets
q rise to ~1e9–1e10, never to the q ≥ 1e12 that tracks the pulse.  The re-seeded log criterion
with a one-sample step switches chaotically (errors of 10³ N; the switching instability of
thesis §2.4.3), a 20-sample step is stable.  ``criterion="innovation"`` keeps q higher in pulses
than between them and is never worse than the worst fixed q, but lands on the fixed-q
trade-off (≈ q = 1e10–1e11): the thesis's "as fast as high q and as quiet as low q" is not
reproduced there.
"""

from __future__ import annotations

import math

import numpy as np

from drake_pio.bench.advanced_observer import sampled_plant
from drake_pio.design.advanced import q_lattice, validate_api_parameters
from drake_pio.design.advanced_bank import make_bank
from drake_pio.design.discrete import discretize_observer
from drake_pio.design.extended import extended_model
from drake_pio.design.reference_models import linear_spring_chain
from drake_pio.design.riccati import ObserverGainGrid
from drake_pio.scenarios.base import format_table, rms


def spring_chain_model(masses: int = 10, stiffness: float = 1e4, mass: float = 0.1,
                       damping_ratio: float = 1e-3, outputs=(0, -1)):
    """The shared chain (:func:`~drake_pio.design.reference_models.linear_spring_chain`): known
    force on the first mass, unknown force on the last, the positions ``outputs`` measured."""
    return linear_spring_chain(masses, stiffness, mass, damping_ratio, known_input_masses=(0,),
                               unknown_input_masses=(-1,), measured_masses=outputs)


def _fixed_run(model, L, T, U, Y, z0):
    obs = discretize_observer(model, L, T)
    z = z0.copy()
    Z = np.empty((len(U), z.size))
    for k in range(len(U)):
        z = obs.A_d @ z + obs.B_d @ U[k] + obs.L_d @ Y[k]
        Z[k] = z
    return Z


def _api_run(model, grid, lattice, params, U, Y, z0):
    obs = [discretize_observer(model, g.L, params.time_period) for g in grid.gains]
    idx = [grid.index_of(q) for q in lattice.values]
    bank = make_bank(model, [obs[i] for i in idx], lattice, params)
    s = bank.initial_state(z0)
    main, kx = bank.main_estimate, bank.layout.k.start
    Z = np.empty((len(U), bank.nz))
    Q = np.empty(len(U))
    for k in range(len(U)):
        bank.step(s, U[k], Y[k])
        Z[k] = s[main]
        Q[k] = lattice.values[int(s[kx])]
    return Z, Q


def criterion_comparison(*, duration: float = 4.0, T: float = 1e-3, seed: int = 0,
                         noise_fractions=(0.0, 0.001, 0.005)) -> list[dict]:
    """The literal cost (2.41) vs this library's criteria vs fixed q, on a pulsed unknown input.

    Plant: two masses (1 kg, springs 100 N/m, stiffness-proportional damping 1e-3), known
    force ``u = sin(2π 3 t)`` N on mass 1, unknown force on mass 2: half-sine pulses of
    20 N and 100 ms once a second (a contact-like input), both positions measured, sampled
    at ``T``.  Noise: each of ``noise_fractions`` of each channel's peak (white, per
    sample).  ``μ = 1/σ²`` with σ the 0.5 % noise level in every case (the tolerance when
    there is no noise).  Metrics: RMS of the force error from a pulse's onset to 100 ms after
    its end ("pulse") and elsewhere ("quiet"), and the median ``log10 q`` in each.  Every
    API variant runs the bank of :func:`~drake_pio.design.advanced_bank.make_bank`, the
    arithmetic of the :class:`~drake_pio.systems.advanced_observer.DiscreteAdvancedPIObserver`
    (``drake-pio bench`` checks that the Drake system reproduces it exactly).
    """
    A, B, C, N = spring_chain_model(masses=2, stiffness=100.0, mass=1.0, outputs=(0, 1))
    model = extended_model(A, B, C, N)
    steps = int(round(duration / T))
    period, width, amp = 1.0, 0.1, 20.0

    def u_of_t(t):
        return np.array([math.sin(2 * math.pi * 3.0 * t)])

    def d_of_t(t):
        ph = (t % period)
        return amp * math.sin(math.pi * ph / width) if ph < width else 0.0

    _, Y0, _ = sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, 0.0, seed)
    peak = np.abs(Y0).max(axis=0)
    mu = 1.0 / float(np.mean((0.005 * peak) ** 2))
    t_next = (np.arange(steps) + 1) * T               # the estimate after sample k is for t_{k+1}
    pulse = (t_next % period) < width + 0.1
    quiet = ~pulse
    rows = []
    q_range = (1.0, 1e16)
    lattice = q_lattice(1.0, 0.1, 10.0, q_range)
    grid = ObserverGainGrid(A, C, N, lattice.values)
    z0 = np.zeros(model.n + model.r)
    variants = [
        ("API thesis mu=1/s^2", dict(criterion="thesis", mu=mu)),
        ("API thesis mu=1e6/s^2", dict(criterion="thesis", mu=1e6 * mu)),
        ("API thesis mu=1e12/s^2", dict(criterion="thesis", mu=1e12 * mu)),
        ("API log w=0.1 h=T", dict(criterion="log", mu=mu, log_weight=0.1)),
        ("API log w=0.1 h=20T", dict(criterion="log", mu=mu, log_weight=0.1,
                                     adaptation_period=20 * T)),
        ("API log w=0.1 h=T redo=0", dict(criterion="log", mu=mu, log_weight=0.1,
                                          max_redos=0)),
        ("API log w=0.1 h=20T redo=0", dict(criterion="log", mu=mu, log_weight=0.1,
                                            adaptation_period=20 * T, max_redos=0)),
        ("API innov w=0.1 h=20T", dict(criterion="innovation", mu=mu, log_weight=0.1,
                                       adaptation_period=20 * T)),
        ("API innov w=0.1 h=50T", dict(criterion="innovation", mu=mu, log_weight=0.1,
                                       adaptation_period=50 * T)),
        ("API innov w=1 h=50T", dict(criterion="innovation", mu=mu, log_weight=1.0,
                                     adaptation_period=50 * T)),
    ]
    for frac in noise_fractions:
        case = f"noise {100 * frac:g}%"
        U, Y, D = sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, frac * peak, seed)
        d_true = D[1:]

        def row(label, Z, Q):
            err = Z[:, model.n] - d_true
            return {"observer": label, "case": case,
                    "rms_pulse [N]": rms(err[pulse]),
                    "rms_quiet [N]": rms(err[quiet]),
                    "rms_all [N]": rms(err),
                    "log10 q pulse": float(np.median(np.log10(Q[pulse]))),
                    "log10 q quiet": float(np.median(np.log10(Q[quiet])))}

        for q in (1e8, 1e10, 1e11, 1e12, 1e14):
            rows.append(row(f"fixed q={q:g}", _fixed_run(model, grid.gain(q).L, T, U, Y, z0),
                            np.full(steps, q)))
        for label, kw in variants:
            params = validate_api_parameters(q_initial=1.0, alpha=0.1, beta=10.0,
                                             time_period=T, q_range=q_range, **kw)
            Z, Q = _api_run(model, grid, lattice, params, U, Y, z0)
            rows.append(row(label, Z, Q))
    return rows


if __name__ == "__main__":  # pragma: no cover
    print(format_table(bench_rows()))
    print()
    print(format_table(criterion_comparison()))


if __name__ == "__main__":  # pragma: no cover
    print(format_table(criterion_comparison()))
