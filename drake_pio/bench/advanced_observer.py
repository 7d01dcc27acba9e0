"""Bench rows of the discrete Advanced PI-Observer (thesis §2.4) on the thesis's beam.

The discrete :class:`~drake_pio.systems.advanced_observer.DiscreteAdvancedPIObserver` per
sample, inside a Drake ``Simulator``, against a plain numpy loop doing the same arithmetic, on
the beam of §2.5.1 (:mod:`drake_pio.systems.beam`, 20 states, one unknown input: a 21-state
extended model); the bank's numpy engine alone; the Drake floor (an empty Python discrete
update with the same ports and sources); the ``innovation`` bank; their agreement.
:func:`sampled_plant` (exact samples of a linear plant) is shared with
``examples/criterion_study.py``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..design.advanced import select_design_parameter
from ..design.advanced_bank import DiscreteAPIBank
from ..design.discrete import zoh
from ..design.riccati import clear_gain_memo
from . import Target


# ------------------------------------------------------------------------------ plant samples
def sampled_plant(A, B, C, N, T, steps, u_of_t, d_of_t, noise_std, seed, substeps=10):
    """Samples ``(U, Y, D)`` at ``t_k = k T`` of ``x' = A x + B u + N d``, ``y = C x`` + white
    noise of std ``noise_std``: ZOH integration with ``substeps`` per sample, ``d`` at mid-substep."""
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
    G, K = bank.G, bank.G.shape[2]
    tris = [list(lat.triple_of(k)) for k in range(len(lat))]
    G2 = [np.vstack([G[t, :nz].reshape(3 * nz, K), G[t, nz:].reshape(3 * m, K)]) for t in tris]
    pen = [bank.penalties[t] for t in tris]
    cost_scale = bank.params.mu * bank.params.time_period / bank.params.adaptation_period
    c1 = cost_scale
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
                    return cost_scale * known[kk] + bank.penalties[kk]
                sel = select_design_parameter(k, cost_of, lat.triple_of, len(lat))
                k = sel.index
                w[:nz] = finals[k]
        w[nz:nz + p] = u
        w[nz + p:] = y
        out = G2[k] @ w
        ks[i] = k
    return ks, out[nz:2 * nz].copy()


def _empty_update(p, m, size, T):
    """A Python system with the observer's ports, its state size and an empty periodic update
    that evaluates both inputs and takes the mutable state as the observer does: the floor."""
    from pydrake.systems.framework import LeafSystem

    class EmptyUpdate(LeafSystem):
        def __init__(self):
            super().__init__()
            self.u = self.DeclareVectorInputPort("observed_system_input", p)
            self.y = self.DeclareVectorInputPort("observed_system_output", m)
            self.i = int(self.DeclareDiscreteState(size))
            self.DeclarePeriodicDiscreteUpdateEvent(T, 0.0, self._update)

        def get_observed_system_input_input_port(self):
            return self.u

        def get_observed_system_output_input_port(self):
            return self.y

        def _update(self, context, discrete_state):
            self.u.Eval(context)
            self.y.Eval(context)
            discrete_state.get_mutable_value(self.i)
    return EmptyUpdate()


def _observer_with_step(make_step, *args, **kwargs):
    """A ``DiscreteAdvancedPIObserver`` whose update calls ``make_step(observer, bank_step)``
    instead of the bank step: the bench's probes of what the update costs around the step.
    The update closure binds ``bank.step`` when it is made, so the replacement goes in place
    just before."""
    from ..systems.advanced_observer import DiscreteAdvancedPIObserver

    class WithStep(DiscreteAdvancedPIObserver):
        def _update_function(self):
            self.bank.step = make_step(self, self.bank.step)
            return super()._update_function()
    return WithStep(*args, **kwargs)


def _timed_step(observer, inner):
    """The bank step, timed (``observer.step_seconds``: the total and the count): what it costs
    inside the Simulator, beside the same step in a plain loop."""
    clock = time.perf_counter
    observer.step_seconds = spent = [0.0, 0]

    def step(s, u, y):
        t0 = clock()
        inner(s, u, y)
        spent[0] += clock() - t0
        spent[1] += 1
    return step


def _no_step(observer, inner):
    """No bank step: the observer's update with its port evaluations and its check of ``u``."""
    return lambda s, u, y: None


def _unchecked_observer(*args, **kwargs):
    """A ``DiscreteAdvancedPIObserver`` whose update does not check ``u``: the observer's cost
    without its documented fault on a non-finite known input (a floor, not an option)."""
    from ..systems.advanced_observer import DiscreteAdvancedPIObserver

    class Unchecked(DiscreteAdvancedPIObserver):
        def _update_function(self):
            step, y_port, u_port = self.bank.step, self._y_port, self._u_port
            ix = int(self._state_index)

            def update(context, discrete_state):
                step(discrete_state.get_mutable_value(ix), u_port.Eval(context),
                     y_port.Eval(context))
            return update
    return Unchecked(*args, **kwargs)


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


def bench_rows(quick: bool = False) -> list[dict]:
    """Per-sample cost of the discrete API-Observer on the beam's 21-state extended model.

    Rows: the Drake system vs the plain numpy loop (target ≤ 1.5x), the library's numpy
    engine alone vs the same loop, the Drake floor (an empty Python update with the same
    ports and sources), the agreement of the two, and the one-off gain-grid design.  The
    reference loop does not screen samples for finiteness; the system does.
    """
    from ..systems.advanced_observer import AdvancedPIObserver
    from ..systems.beam import beam_model, cantilever_natural_frequencies
    samples, repeats = (500, 2) if quick else (2000, 5)
    # The thesis's beam (§2.5.1): 20 states + 1 unknown input, y = [x3, x7] in mm,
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

    U, Y, _ = sampled_plant(A, B, C, N, T, samples, u_of_t, d_of_t, noise_std=[1e-3, 4.5e-3],
                             seed=1, substeps=4)
    clear_gain_memo()                   # the build's own 31 solves, not the memo's hits
    t0 = time.perf_counter()
    api = AdvancedPIObserver(A, B, C, N, mu=4.9e4, q_initial=1e10, time_period=T)
    t_build = time.perf_counter() - t0
    z0 = np.zeros(21)
    drake_t, ref_t, eng_t = [], [], []
    sim = _drake_simulator(api, U, Y, T)
    floor_sim = _drake_simulator(_empty_update(1, 2, api.bank.size, T), U, Y, T)
    kw = dict(mu=4.9e4, q_initial=1e10, time_period=T)
    timed_api = _observer_with_step(_timed_step, A, B, C, N, name="api_timed_step", **kw)
    timed_sim = _drake_simulator(timed_api, U, Y, T)
    update_sim = _drake_simulator(_observer_with_step(_no_step, A, B, C, N, name="api_no_step",
                                                      **kw), U, Y, T)
    unchecked_sim = _drake_simulator(_unchecked_observer(A, B, C, N, name="api_unchecked", **kw),
                                     U, Y, T)
    floor_t, in_sim_t, update_t, unchecked_t = [], [], [], []
    for _ in range(repeats):
        drake_t.append(_drake_run(sim, samples, T) / samples)
        unchecked_t.append(_drake_run(unchecked_sim, samples, T) / samples)
        floor_t.append(_drake_run(floor_sim, samples, T) / samples)
        update_t.append(_drake_run(update_sim, samples, T) / samples)
        timed_api.step_seconds[:] = [0.0, 0]
        _drake_run(timed_sim, samples, T)
        in_sim_t.append(timed_api.step_seconds[0] / timed_api.step_seconds[1])
        t0 = time.perf_counter()
        ks, z_ref = _reference_loop(api.bank, U, Y, z0)
        ref_t.append((time.perf_counter() - t0) / samples)
        s = api.bank.initial_state(z0)
        step = api.bank.step
        t0 = time.perf_counter()
        for i in range(samples):
            step(s, U[i], Y[i])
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
    d, r, e, f, w, o, c = (float(np.min(x)) * 1e6 for x in
                           (drake_t, ref_t, eng_t, floor_t, in_sim_t, update_t, unchecked_t))
    return [
        dict(name="api_observer discrete, per sample (beam, 21 states, Drake Simulator)", value=d,
             unit="us", reference=r, ratio=d / r, target=Target("ratio", "<=", 1.5, "numpy loop")),
        dict(name="api_observer discrete bank engine alone (numpy, no Drake)", value=e,
             unit="us", reference=r, ratio=e / r, target="~1x"),
        dict(name="Drake floor: empty Python discrete update, same ports and sources", value=f,
             unit="us", reference=r, ratio=f / r, target="(overhead)"),
        dict(name="api_observer discrete bank step timed inside the Simulator's update",
             value=w, unit="us", reference=e, ratio=w / e, target="informative (step alone)"),
        dict(name="Drake floor + bank step inside the Simulator",
             value=f + w, unit="us", reference=r, ratio=(f + w) / r,
             target="informative (numpy loop)"),
        dict(name="api_observer discrete with a no-op bank step (its update: ports, the check of u)",
             value=o, unit="us", reference=r, ratio=o / r, target="(overhead)"),
        dict(name="observer's update + bank step inside the Simulator",
             value=o + w, unit="us", reference=r, ratio=(o + w) / r,
             target="informative (numpy loop)"),
        dict(name="api_observer discrete without its check of u (the floor of this update)",
             value=c, unit="us", reference=r, ratio=c / r, target="informative (numpy loop)"),
        dict(name=f"api_observer discrete, criterion='innovation' ({len(innov.q_values)} free "
                  f"members), per sample",
             value=innov_t * 1e6, unit="us", reference=d, ratio=innov_t * 1e6 / d,
             target="informative (vs thesis mode)"),
        dict(name="api_observer Drake vs numpy loop, estimate relative difference",
             value=agree, unit="-", reference=None, ratio=None, target=Target("value", "<=", 1e-9)),
        dict(name=f"api_observer q range visited ({len(api.q_values)} lattice points)",
             value=float(np.log10(q_path.max()) - np.log10(q_path.min())), unit="decades",
             reference=None, ratio=None, target="informative"),
        dict(name="api_observer gain grid build (beam: 31 Riccati solves + ZOH, 21 states)",
             value=t_build, unit="s", reference=None, ratio=None, target="one-off"),
    ]
