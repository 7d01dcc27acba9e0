"""Benchmarks and measurements of the API-Observer (``drake-pio bench`` discovers :func:`bench_rows`).

* :func:`bench_rows` — the discrete :class:`~drake_pio.systems.api_observer.AdvancedPIObserver`
  per sample, inside a Drake ``Simulator``, against a plain numpy loop doing the same
  arithmetic, on the thesis's beam (:mod:`drake_pio.systems.beam`, 20 states, one unknown
  input: a 21-state extended model, §2.5.1).
* :func:`criterion_comparison` — the literal cost (2.41) against the log-q criterion and
  fixed-q PI-Observers on a small linear plant (two masses, pulsed unknown force, noise):
  ``python -m drake_pio.bench_api`` prints both tables.

What they measured (2-core shared machine, Dec 2026; rerun for current numbers):

* Per sample on the beam: the Drake system ≈ 2.1–2.4x the numpy loop; the bank's numpy
  engine alone ≈ 1.0–1.1x; an *empty* Python discrete update with the same ports and sources
  already costs ≈ 0.8–1.0x the loop, so the 2x target is out of reach for a Python
  ``LeafSystem`` at this size; the Drake and numpy estimates agree bit for bit.
* Criteria (2-mass plant, 100 ms pulses): the literal cost with ``μ = 1/σ²`` leaves q at its
  lower bound (the pulse is never estimated; SPEC §2's finding reproduced); larger μ lets q
  rise to ~1e9–1e10, never to the q ≥ 1e12 that tracks the pulse.  The re-seeded log
  criterion with a one-sample step switches chaotically (errors of 10³ N; the switching
  instability of thesis §2.4.3), a 20-sample step is stable.  ``criterion="innovation"``
  keeps q higher in pulses than between them and is never worse than the worst fixed q, but
  lands on the fixed-q trade-off (≈ q = 1e10–1e11): the thesis's "as fast as high q and as
  quiet as low q" is not reproduced there.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .design.api import DiscreteAPIBank, q_lattice, select_design_parameter, \
    validate_api_parameters
from .design.discrete import discretize_observer, zoh
from .design.extended import extended_model
from .design.reference_models import linear_spring_chain
from .scenarios.base import format_table, rms
from .design.riccati import ObserverGainGrid


# ------------------------------------------------------------------------------ plants
def spring_chain_model(masses: int = 10, stiffness: float = 1e4, mass: float = 0.1,
                       damping_ratio: float = 1e-3, outputs=(0, -1)):
    """The shared chain (:func:`~drake_pio.design.reference_models.linear_spring_chain`): known
    force on the first mass, unknown force on the last, the positions ``outputs`` measured."""
    return linear_spring_chain(masses, stiffness, mass, damping_ratio, known_input_masses=(0,),
                               unknown_input_masses=(-1,), measured_masses=outputs)


def _sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, noise_std, seed, substeps=10):
    """Plant outputs at the samples ``t_k = k T``: ZOH integration with ``substeps`` per sample."""
    rng = np.random.default_rng(seed)
    dt = T / substeps
    Phi, Gam = zoh(A, np.hstack([B, N]), dt)
    x = np.zeros(A.shape[0])
    U = np.empty((steps, B.shape[1]))
    Y = np.empty((steps, C.shape[0]))
    D = np.empty(steps + 1)
    for k in range(steps):
        t = k * T
        U[k] = u_of_t(t)
        D[k] = d_of_t(t)
        Y[k] = C @ x
        for j in range(substeps):
            tj = t + j * dt
            x = Phi @ x + Gam @ np.concatenate([U[k], [d_of_t(tj + 0.5 * dt)]])
    D[steps] = d_of_t(steps * T)
    Y = Y + rng.standard_normal(Y.shape) * np.asarray(noise_std)
    return U, Y, D


# ------------------------------------------------------------------------------ benchmark
def _reference_loop(bank: DiscreteAPIBank, U, Y, z0):
    """A plain numpy loop doing the discrete API-Observer's arithmetic (M = 1, finite samples).

    Per sample: the three costs from the stored predictions, the rule (redo from the step's
    start when the main one is not the smallest), and one matmul advancing the bank.
    """
    lat = bank.lattice
    nz, p, m = bank.nz, bank.p, bank.m
    G2, pen, c1, G = bank._G2, bank._pen, bank._c1, bank.G
    cost_scale = bank.params.mu * bank.params.time_period / bank.params.adaptation_period
    k = lat.initial_index
    ones_m = np.ones(m)
    w = np.empty(nz + p + m)
    w[:nz] = z0
    out = None
    ks = np.empty(len(U), dtype=int)
    for i in range(len(U)):
        u, y = U[i], Y[i]
        if out is not None:
            e = out[3 * nz:].reshape(3, m) - y
            sq = (e * e) @ ones_m
            J = c1 * sq + pen[k]
            b = int(J.argmin())
            if J[1] <= J[b]:
                w[:nz] = out[nz:2 * nz]
            else:
                tri = lat.triple_of(k)
                finals = {tri[j]: out[j * nz:(j + 1) * nz] for j in (0, 2, 1)}
                known = {tri[j]: float(sq[j]) for j in (0, 2, 1)}

                def cost_of(kk):
                    if kk not in known:
                        r = G[kk] @ w
                        ee = y - r[nz:]
                        known[kk], finals[kk] = float(ee @ ee), r[:nz]
                    return cost_scale * known[kk] + (pen[kk][1])
                sel = select_design_parameter(k, cost_of, lat.triple_of, len(lat))
                k = sel.index
                w[:nz] = finals[k]
        w[nz:nz + p] = u
        w[nz + p:] = y
        out = G2[k] @ w
        ks[i] = k
    return ks, out[nz:2 * nz].copy()


class _EmptyUpdate:
    """Factory of a Python system with the observer's ports and an empty periodic update."""

    def __new__(cls, p, m, size, T):
        from pydrake.systems.framework import LeafSystem

        class EmptyUpdate(LeafSystem):
            def __init__(self):
                super().__init__()
                self.u = self.DeclareVectorInputPort("observed_system_input", p)
                self.y = self.DeclareVectorInputPort("observed_system_output", m)
                self.i = self.DeclareDiscreteState(size)
                self.DeclarePeriodicDiscreteUpdateEvent(T, 0.0, self._update)

            def get_observed_system_input_input_port(self):
                return self.u

            def get_observed_system_output_input_port(self):
                return self.y

            def _update(self, context, discrete_state):
                self.u.Eval(context)
                self.y.Eval(context)
                discrete_state.get_mutable_vector(self.i).get_mutable_value()
        return EmptyUpdate()


def _drake_simulator(api, U, Y, T):
    """A Simulator of ``api`` fed with the samples ``U, Y`` (ZOH trajectory sources)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    b = DiagramBuilder()
    b.AddSystem(api)
    # breaks half a sample early: the sample at t_k is read at the event k T, float noise aside
    t = (np.arange(len(U) + 1) - 0.5) * T
    t[0] = 0.0
    us = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        t, np.vstack([U, U[-1:]]).T)))
    ys = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        t, np.vstack([Y, Y[-1:]]).T)))
    b.Connect(us.get_output_port(), api.get_observed_system_input_input_port())
    b.Connect(ys.get_output_port(), api.get_observed_system_output_input_port())
    return Simulator(b.Build())


def _drake_run(sim, samples, T):
    """Run from the default state; return the wall time of ``samples`` updates."""
    ctx = sim.get_mutable_context()
    ctx.SetTime(0.0)
    sim.get_system().SetDefaultContext(ctx)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo((samples - 0.5) * T)
    return time.perf_counter() - t0


def bench_rows(samples: int = 2000, repeats: int = 5) -> list[dict]:
    """Per-sample cost of the discrete API-Observer on the beam's 21-state extended model.

    Rows: the Drake system vs the plain numpy loop (target ≤ 2x), the library's numpy
    engine alone vs the same loop, the Drake floor (an empty Python update with the same
    ports and sources), the agreement of the two, and the one-off gain-grid design.  The
    reference loop does not screen samples for finiteness; the system does.
    """
    from .systems.api_observer import AdvancedPIObserver
    from .systems.beam import beam_model, cantilever_natural_frequencies
    # The thesis's beam (A1's model, §2.5.1): 20 states + 1 unknown input, y = [x3, x7] in mm,
    # d in m/s^2 (N = 1000 e_19), sampled at 1e-4 s as in the beam scenarios.
    beam = beam_model()
    A, B, C, N = beam.A, beam.B, beam.C, beam.N
    T = 1e-4
    f1 = float(cantilever_natural_frequencies()[0]) / (2 * math.pi)
    period = 0.057                      # contact about every 57 ms (diagrams/beam_*.yaml)

    def u_of_t(t):
        return np.array([0.1 * math.sin(2 * math.pi * f1 * t)])

    def d_of_t(t):                      # contact-like half-sine pulses, 5 ms, -80 m/s^2
        ph = t % period
        return -80.0 * math.sin(math.pi * ph / 5e-3) if ph < 5e-3 else 0.0

    U, Y, _ = _sampled_plant(A, B, C, N, T, samples, u_of_t, d_of_t, noise_std=[1e-3, 4.5e-3],
                             seed=1, substeps=4)
    t0 = time.perf_counter()
    api = AdvancedPIObserver(A, B, C, N, mu=4.9e4, q_initial=1e10, time_period=T)
    t_build = time.perf_counter() - t0
    z0 = np.zeros(21)
    drake_t, ref_t, eng_t = [], [], []
    sim = _drake_simulator(api, U, Y, T)
    floor_sim = _drake_simulator(_EmptyUpdate(1, 2, api._bank.size, T), U, Y, T)
    floor_t = []
    for _ in range(repeats):
        drake_t.append(_drake_run(sim, samples, T) / samples)
        floor_t.append(_drake_run(floor_sim, samples, T) / samples)
        t0 = time.perf_counter()
        ks, z_ref = _reference_loop(api._bank, U, Y, z0)
        ref_t.append((time.perf_counter() - t0) / samples)
        s = api._bank.initial_state(z0)
        t0 = time.perf_counter()
        for i in range(samples):
            api._bank.step(s, U[i], Y[i])
        eng_t.append((time.perf_counter() - t0) / samples)
    innov = AdvancedPIObserver(A, B, C, N, mu=4.9e4, q_initial=1e10, time_period=T,
                               criterion="innovation", adaptation_period=10 * T, log_weight=0.1,
                               q_range=(1e10, 1e16), name="api_innovation")
    innov_sim = _drake_simulator(innov, U, Y, T)
    innov_t = min(_drake_run(innov_sim, samples, T) for _ in range(repeats)) / samples
    ctx = api.GetMyContextFromRoot(sim.get_context())
    z_drake = np.concatenate([api.get_estimated_state_output_port().Eval(ctx),
                              api.get_estimated_disturbance_output_port().Eval(ctx)])
    agree = float(np.abs(z_drake - z_ref).max() / max(np.abs(z_ref).max(), 1e-300))
    q_path = api.q_values[ks]
    # minimum over the repeats: the machine is shared, and the minimum is the run least
    # disturbed by other processes (the same for every column)
    d, r, e, f = (float(np.min(x)) * 1e6 for x in (drake_t, ref_t, eng_t, floor_t))
    return [
        dict(name="api_observer discrete, per sample (beam, 21 states, Drake Simulator)", value=d,
             unit="us", reference=r, ratio=d / r, target="<= 2x numpy loop"),
        dict(name="api_observer discrete bank engine alone (numpy, no Drake)", value=e,
             unit="us", reference=r, ratio=e / r, target="~1x"),
        dict(name="Drake floor: empty Python discrete update, same ports and sources", value=f,
             unit="us", reference=r, ratio=f / r, target="(overhead)"),
        dict(name=f"api_observer discrete, criterion='innovation' ({len(innov.q_values)} free "
                  f"members), per sample",
             value=innov_t * 1e6, unit="us", reference=d, ratio=innov_t * 1e6 / d,
             target="informative (vs thesis mode)"),
        dict(name="api_observer Drake vs numpy loop, estimate relative difference",
             value=agree, unit="-", reference=None, ratio=None, target="<= 1e-9"),
        dict(name=f"api_observer q range visited ({len(api.q_values)} lattice points)",
             value=float(np.log10(q_path.max()) - np.log10(q_path.min())), unit="decades",
             reference=None, ratio=None, target="informative"),
        dict(name="api_observer gain grid build (beam: 31 Riccati solves + ZOH, 21 states)",
             value=t_build, unit="s", reference=None, ratio=None, target="one-off"),
    ]


# ------------------------------------------------------------------------------ criteria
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
    bank = DiscreteAPIBank(model, [obs[i] for i in idx], lattice, params)
    L = bank.layout()
    s = bank.initial_state(z0)
    nz = bank.nz
    Z = np.empty((len(U), nz))
    Q = np.empty(len(U))
    for k in range(len(U)):
        bank.step(s, U[k], Y[k])
        Z[k] = s[L["bank"]][nz:2 * nz]
        Q[k] = lattice.values[int(s[L["k"]][0])]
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
    API variant runs :class:`~drake_pio.design.api.DiscreteAPIBank`, the arithmetic of the
    discrete :class:`~drake_pio.systems.api_observer.AdvancedPIObserver` (the bench rows check
    that the Drake system reproduces it exactly).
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

    _, Y0, _ = _sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, 0.0, seed)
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
        U, Y, D = _sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, frac * peak, seed)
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
