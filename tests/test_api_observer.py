"""Tests of the Advanced PI-Observer: the pure rule (no Drake), the bank, and the Drake system."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_pio.design.advanced import (api_cost, q_lattice, q_triple, select_design_parameter,
                                       validate_api_parameters)
from drake_pio.design.advanced_bank import DiscreteAPIBank, InnovationBank, make_bank
from drake_pio.design.discrete import discretize_observer
from drake_pio.design.riccati import ObserverGainGrid, pi_observer_gain

# Double integrator with an unknown acceleration: the smallest PI-observable plant.
A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
B2 = np.array([[0.0], [1.0]])
C2 = np.array([[1.0, 0.0]])
N2 = np.array([[0.0], [1.0]])


# ============================================================================ pure functions
def test_cost_thesis_and_log():
    J = api_cost([0.0, 2e-3, 1e-3], 1e-3, [1.0, 10.0, 100.0], 4.0)
    np.testing.assert_allclose(J, [1.0, 4.0 * 2 + 10.0, 4.0 + 100.0])
    Jl = api_cost([0.0, 2e-3], 1e-3, [1.0, 1e10], 4.0, criterion="log", log_weight=0.5)
    np.testing.assert_allclose(Jl, [0.0, 8.0 + 5.0])
    assert isinstance(api_cost(1.0, 1.0, 1.0, 1.0), float)
    with pytest.raises(ValueError, match="criterion must be one of"):
        api_cost(1.0, 1.0, 1.0, 1.0, criterion="nope")


def test_triple_is_clamped_to_q_range():
    assert q_triple(100.0, 0.1, 10.0) == (10.0, 100.0, 1000.0)
    assert q_triple(1.0, 0.1, 10.0) == (1.0, 1.0, 10.0)
    assert q_triple(1e30, 0.1, 10.0) == pytest.approx((1e29, 1e30, 1e30), rel=1e-15)
    assert q_triple(5.0, 0.5, 4.0, (3.0, 10.0)) == (3.0, 5.0, 10.0)


def test_default_lattice_is_the_decades_1_to_1e30():
    lat = q_lattice(1e10, 0.1, 10.0)
    assert len(lat) == 31 and lat.exact
    np.testing.assert_allclose(lat.values, 10.0 ** np.arange(31), rtol=1e-12)
    assert lat.values[0] == 1.0 and lat.values[-1] == 1e30
    assert lat.values[lat.initial_index] == 1e10
    assert lat.triple_of(0) == (0, 0, 1), "clamped at the lower bound"
    assert lat.triple_of(30) == (29, 30, 30), "clamped at the upper bound"


def test_lattice_commensurate_and_snapped():
    lat = q_lattice(1.0, 0.5, 4.0, (1.0, 1024.0))
    assert (lat.steps_down, lat.steps_up, lat.exact) == (1, 2, True)
    assert lat.ratio == pytest.approx(2.0) and len(lat) == 11
    # every triple the clamped rule can form is on the lattice
    for k in range(len(lat)):
        ql, qm, qr = q_triple(lat.values[k], 0.5, 4.0, (1.0, 1024.0))
        kl, km, kr = lat.triple_of(k)
        np.testing.assert_allclose(lat.values[[kl, km, kr]], [ql, qm, qr], rtol=1e-12)
    # a bound off the lattice: the last lattice point inside it is the clamp
    lat2 = q_lattice(1.0, 0.1, 10.0, (1.0, 5e3))
    assert lat2.values[-1] == pytest.approx(1e3)
    # incommensurate factors are snapped to powers of a finer ratio
    lat3 = q_lattice(1.0, 0.3, 7.0, (1.0, 1e6))
    assert not lat3.exact
    assert lat3.alpha == pytest.approx(0.3, rel=0.1) and lat3.beta == pytest.approx(7.0, rel=0.15)
    with pytest.raises(ValueError, match=r"has \d+ points, more than 400: widen alpha/beta"):
        q_lattice(1.0, 1 / 1.01, 1.01)


def _rule(f, k0, **kw):
    calls = []

    def cost_of(k):
        calls.append(k)
        return f[k]
    lat_size = len(f)
    triple_of = lambda k: (max(k - 1, 0), k, min(k + 1, lat_size - 1))  # noqa: E731
    return select_design_parameter(k0, cost_of, triple_of, lat_size, **kw), calls


def test_selection_rule_accepts_when_main_is_smallest():
    f = np.array([3.0, 1.0, 2.0, 5.0])
    sel, calls = _rule(f, 1)
    assert (sel.index, sel.evaluations, sel.converged) == (1, 1, True)
    np.testing.assert_array_equal(sel.costs, [3.0, 1.0, 2.0])


def test_selection_rule_redoes_until_main_is_smallest():
    f = (np.arange(20) - 13.0) ** 2
    sel, calls = _rule(f, 2)
    assert sel.index == 13 and sel.converged and not sel.at_bound
    assert sel.evaluations == 12, "one redo per move from 2 to 13, plus the first step"
    assert len(calls) == len(set(calls)), "each q is run once per step (memoised)"


def test_selection_rule_stops_at_the_bound():
    f = -np.arange(8.0)          # ever better towards the top: the bound ends the search
    sel, _ = _rule(f, 5)
    assert sel.index == 7 and sel.at_bound and sel.converged
    assert tuple(sel.triple) == (6, 7, 7)
    sel0, _ = _rule(np.arange(8.0), 0)
    assert sel0.index == 0 and sel0.at_bound and sel0.evaluations == 1


def test_selection_rule_ties_favour_main_and_budget():
    sel, _ = _rule(np.array([1.0, 1.0, 1.0]), 1)
    assert sel.index == 1
    f = (np.arange(20) - 13.0) ** 2
    one, _ = _rule(f, 2, max_evaluations=1)
    assert (one.index, one.converged, one.evaluations) == (3, False, 1)
    with pytest.raises(ValueError, match="max_evaluations must be >= 1"):
        _rule(f, 2, max_evaluations=0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=25),
       st.integers(0, 24))
def test_selection_rule_ends_in_a_local_minimum_never_worse(values, k0):
    f = np.array(values)
    k0 = min(k0, f.size - 1)
    sel, _ = _rule(f, k0)
    k = sel.index
    assert sel.converged
    assert f[k] <= f[max(k - 1, 0)] and f[k] <= f[min(k + 1, f.size - 1)]
    assert f[k] <= f[k0]
    assert sel.evaluations <= f.size


# ============================================================================ validation
_GOOD = dict(q_initial=1.0, alpha=0.1, beta=10.0, mu=1.0, time_period=1e-3)


@pytest.mark.parametrize("bad, exc, match", [
    (dict(alpha=0.0), ValueError, r"alpha must be in \(0, 1\), got 0.0"),
    (dict(alpha=1.0), ValueError, r"alpha must be in \(0, 1\)"),
    (dict(alpha="0.1"), TypeError, "alpha must be a real number"),
    (dict(beta=1.0), ValueError, r"beta must be in \(1, inf\]"),
    (dict(beta=float("inf")), ValueError, "beta must be in"),
    (dict(mu=0.0), ValueError, r"mu must be in \(0, inf\]"),
    (dict(mu=float("nan")), ValueError, "mu must be in"),
    (dict(q_range=(0.5, 10.0)), ValueError, r"q_range\[0\] must be in \[1, 1e\+30\]"),
    (dict(q_range=(1.0, 1e31)), ValueError, r"q_range\[1\] must be in \[1, 1e\+30\]"),
    (dict(q_range=(10.0, 1.0), q_initial=5.0), ValueError, "q_range must be ordered"),
    (dict(q_range=5.0), TypeError, r"q_range must be a pair"),
    (dict(q_initial=100.0, q_range=(1.0, 10.0)), ValueError, r"q_initial must be in \[1, 10\]"),
    (dict(time_period=-1e-3), ValueError, r"time_period must be in \[0, inf\]"),
    (dict(adaptation_period=0.0), ValueError, r"adaptation_period must be in \(0, inf\]"),
    (dict(adaptation_period=2.5e-3), ValueError, "integer multiple of time_period"),
    (dict(time_period=0.0), ValueError, "adaptation_period must be given"),
    (dict(criterion="best"), ValueError, r"criterion must be one of \('thesis', 'log', 'innovation', 'predicted_mse'\)"),
    (dict(log_weight=-1.0), ValueError, r"log_weight must be in \(0, inf\]"),
    (dict(max_redos=-1), ValueError, r"max_redos must be None or an integer >= 0, got -1"),
    (dict(max_redos=1.5), ValueError, "max_redos must be None or an integer"),
    (dict(max_redos=2, time_period=0.0, adaptation_period=1e-2), ValueError,
     "max_redos must be None or 0 in the continuous realisation"),
    (dict(criterion="innovation", time_period=0.0, adaptation_period=1e-2), ValueError,
     "criterion 'innovation' .* discrete realisation only"),
    (dict(colour="red"), TypeError, "unexpected keyword argument.*colour"),
])
def test_bad_parameters_are_rejected(bad, exc, match):
    with pytest.raises(exc, match=match):
        validate_api_parameters(**{**_GOOD, **bad})


def test_adaptation_period_in_samples():
    p = validate_api_parameters(**{**_GOOD, "adaptation_period": 5e-3})
    assert p.samples_per_step == 5 and p.adaptation_period == pytest.approx(5e-3)
    assert validate_api_parameters(**_GOOD).samples_per_step == 1


# ============================================================================ the discrete bank
def _bank(M=1, q_initial=1.0, mu=1e6, T=1e-2, q_range=(1.0, 1e12), criterion="thesis",
          max_redos=None):
    from drake_pio.design.extended import extended_model
    p = validate_api_parameters(q_initial=q_initial, mu=mu, time_period=T,
                                adaptation_period=M * T, q_range=q_range, criterion=criterion,
                                max_redos=max_redos)
    model = extended_model(A2, B2, C2, N2)
    lat = q_lattice(p.q_initial, p.alpha, p.beta, p.q_range)
    grid = ObserverGainGrid(A2, C2, N2, lat.values)
    obs = [discretize_observer(model, g.L, T) for g in grid.gains]
    return make_bank(model, obs, lat, p), obs, lat, p


def _signals(steps, T, seed=0):
    """Exact samples of a double integrator with a step unknown input at step 20."""
    rng = np.random.default_rng(seed)
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Gam = np.array([T * T / 2, T])
    x = np.zeros(2)
    ys, us = [], []
    for k in range(steps):
        u = np.array([0.3 * np.sin(0.7 * k * T)])
        d = 2.0 if k >= 20 else 0.0
        ys.append(C2 @ x + 1e-4 * rng.standard_normal(1))
        us.append(u)
        x = Phi @ x + Gam * (u[0] + d)
    return us, ys


def _brute_force(obs, lat, p, z_start, us, ys, k0):
    """Reference of one step: every lattice q run from z_start, then the rule's moves."""
    M = p.samples_per_step
    res = {}
    for k, o in enumerate(obs):
        z, sq = z_start.copy(), 0.0
        for j in range(M):
            z = o.A_d @ z + o.B_d @ us[j] + o.L_d @ ys[j]
            e = ys[j + 1] - o.C_e @ z
            sq += float(e @ e)
        res[k] = (api_cost(p.time_period * sq, p.adaptation_period, lat.values[k], p.mu,
                           criterion=p.criterion, log_weight=p.log_weight, q_min=p.q_range[0]), z)
    k = k0
    while True:
        tri = lat.triple_of(k)
        J = [res[i][0] for i in tri]
        b = int(np.argmin(J))
        if J[1] <= J[b] or tri[b] == k:
            return k, res[k][1], J
        k = tri[b]


@pytest.mark.parametrize("M, criterion", [(1, "thesis"), (3, "thesis"), (1, "log"), (4, "log")])
def test_bank_redo_matches_brute_force_and_reseeds(M, criterion):
    """At every step: the accepted q, estimate and costs are those of the brute-force rule
    (every lattice q run from the step's start), and the bank is re-seeded from it."""
    bank, obs, lat, p = _bank(M=M, mu=1e9 if criterion == "thesis" else 1e8, criterion=criterion)
    n_samples = 90
    us, ys = _signals(n_samples, p.time_period)
    L = bank.layout
    s = bank.initial_state()
    for i in range(M):
        bank.step(s, us[i], ys[i])
    s0, moves = 0, 0
    while s0 + 2 * M <= n_samples:
        z_start, k0 = s[L.z_start].copy(), int(s[L.k][0])
        bank.step(s, us[s0 + M], ys[s0 + M])
        kk, z_acc, J = _brute_force(obs, lat, p, z_start, us[s0:s0 + M], ys[s0:s0 + M + 1], k0)
        assert int(s[L.k][0]) == kk, f"step starting at sample {s0}"
        np.testing.assert_allclose(s[L.z_start], z_acc, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(s[L.costs], J, rtol=1e-9)
        z_next = [obs[i].A_d @ z_acc + obs[i].B_d @ us[s0 + M] + obs[i].L_d @ ys[s0 + M]
                  for i in lat.triple_of(kk)]
        np.testing.assert_allclose(s[L.bank].reshape(3, -1), z_next, rtol=1e-9, atol=1e-12)
        moves += int(kk != k0)
        for i in range(s0 + M + 1, s0 + 2 * M):
            bank.step(s, us[i], ys[i])
        s0 += M
    assert moves >= 1, "the unknown-input step at sample 20 must move q"
    assert s[L.redos][0] >= moves


@pytest.mark.parametrize("M", [1, 3])
def test_max_redos_zero_moves_one_triple_step_per_step(M):
    # from q_initial = 1e8 with ~0 error before the step, the thesis falls to 1 in one step
    free, _, _, _ = _bank(M=M, mu=1e9, q_initial=1e8)
    one, _, lat, p = _bank(M=M, mu=1e9, q_initial=1e8, max_redos=0)
    us, ys = _signals(90, p.time_period)
    L = one.layout
    s_free, s_one = free.initial_state(), one.initial_state()
    k_free, k_one = [], []
    for k in range(90):
        free.step(s_free, us[k], ys[k])
        one.step(s_one, us[k], ys[k])
        k_free.append(int(s_free[L.k][0]))
        k_one.append(int(s_one[L.k][0]))
    jumps = np.abs(np.diff(k_one))
    assert jumps.max() == 1, "one triple step at most"
    assert s_one[L.redos][0] == 0
    assert np.abs(np.diff(k_free)).max() > 1, "the thesis's redo loop jumps further"


def test_innovation_bank_members_are_free_running_pi_observers():
    bank, obs, lat, p = _bank(M=5, mu=1e8, criterion="innovation")
    us, ys = _signals(80, p.time_period)
    L = bank.layout
    s = bank.initial_state()
    ref = np.zeros((len(lat), 3))
    ew = np.zeros(len(lat))
    a = p.time_period / p.adaptation_period
    ks = []
    for k in range(80):
        bank.step(s, us[k], ys[k])
        for i, o in enumerate(obs):
            if k > 0:
                ei = ys[k] - o.C_e @ ref[i]
                ew[i] = (1 - a) * ew[i] + a * float(ei @ ei)
            ref[i] = o.A_d @ ref[i] + o.B_d @ us[k] + o.L_d @ ys[k]
        np.testing.assert_allclose(s[L.members].reshape(len(lat), 3), ref, rtol=1e-9,
                                   atol=1e-12, err_msg=f"sample {k}: every member is its own PIO")
        np.testing.assert_allclose(s[L.innovation_means], ew, rtol=1e-9, atol=1e-30)
        ks.append(int(s[L.k][0]))
        if k > 0:
            J = p.mu * ew + p.log_weight * np.log10(lat.values)
            kk = ks[-1]
            tri = lat.triple_of(kk)
            assert J[kk] <= min(J[t] for t in tri), "the accepted q is a local minimum"
    assert max(ks[20:]) > max(ks[:20]), "q rises after the unknown-input step"


@pytest.mark.parametrize("M", [1, 2])
def test_bank_rejects_non_finite_samples(M):
    bank, obs, lat, p = _bank(M=M, mu=1e9, q_initial=1e4)
    us, ys = _signals(40, p.time_period)
    L = bank.layout
    s = bank.initial_state()
    ks = []
    for k in range(40):
        y = ys[k].copy()
        if k in (1, 2, 3, 4, 30):
            y[:] = np.nan
        bank.step(s, us[k], y)
        ks.append(int(s[L.k][0]))
        assert np.isfinite(s).all()
    assert s[L.rejected][0] == 5
    # q_initial = 1e4 falls to 1 at once when the samples are there (the error is ~0);
    # with samples 1-4 missing there is no evidence about q up to sample 5: q is held
    assert ks[:6] == [4] * 6, ks
    assert ks[-1] != 4 or ks[8] != 4, "q adapts again once samples return"


# ============================================================================ the Drake system
from pydrake.systems.analysis import SimulatorConfig  # noqa: E402
from pydrake.systems.framework import DiagramBuilder, LeafSystem  # noqa: E402
from pydrake.systems.primitives import (ConstantVectorSource, LinearSystem,  # noqa: E402
                                        LogVectorOutput, Multiplexer, TrajectorySource)
from pydrake.trajectories import PiecewisePolynomial  # noqa: E402

from drake_pio.errors import DimensionError, NonFiniteError  # noqa: E402
from drake_pio.simulation import SimulatorSettings, run_simulation  # noqa: E402
from drake_pio.systems.advanced_observer import (AdvancedPIObserver,  # noqa: E402
                                                 AdvancedPIObserverBase,
                                                 ContinuousAdvancedPIObserver,
                                                 DiscreteAdvancedPIObserver)
from drake_pio.systems.advanced_native import ContinuousAdvancedPIObserverNative  # noqa: E402


def _loop(api, *, d_step=1.0, t_step=1.0, duration=2.5, y_override=None, u_value=0.0,
          log_period=0.01, integrator="radau3"):
    """Double integrator with a step unknown input at t_step, observed by ``api``."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem(A2, np.hstack([B2, N2]), C2, np.zeros((1, 2))))
    u = b.AddNamedSystem("u", ConstantVectorSource([u_value]))
    d = b.AddNamedSystem("d", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, t_step, duration + 1.0], np.array([[0.0, d_step, d_step]]))))
    mux = b.AddNamedSystem("mux", Multiplexer([1, 1]))
    b.Connect(u.get_output_port(), mux.get_input_port(0))
    b.Connect(d.get_output_port(), mux.get_input_port(1))
    b.Connect(mux.get_output_port(), plant.get_input_port())
    b.AddSystem(api)
    b.Connect(u.get_output_port(), api.get_observed_system_input_input_port())
    y_port = plant.get_output_port() if y_override is None else y_override(b, plant.get_output_port())
    b.Connect(y_port, api.get_observed_system_output_input_port())
    logs = {name: LogVectorOutput(api.GetOutputPort(name), b, log_period)
            for name in ("design_parameter", "estimated_disturbance", "costs",
                         "rejected_measurements", "estimated_state")}
    dg = b.Build()
    sim = run_simulation(dg, SimulatorSettings(duration=duration, config=SimulatorConfig(
                                                   integration_scheme=integrator, accuracy=1e-7, max_step_size=1e-3)))
    ctx = sim.get_context()
    return {k: (v.FindLog(ctx).sample_times(), v.FindLog(ctx).data()) for k, v in logs.items()}, sim


def _at(log, t):
    ts, X = log
    return X[:, np.searchsorted(ts, t - 1e-9)]


def test_ports_by_name_and_docstring_block():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, time_period=1e-2, q_range=(1.0, 1e6))
    ins = [api.get_input_port(i).get_name() for i in range(api.num_input_ports())]
    outs = [api.get_output_port(i).get_name() for i in range(api.num_output_ports())]
    assert isinstance(api, DiscreteAdvancedPIObserver)
    block = AdvancedPIObserverBase.__doc__.split(".. pydrake_system::")[1]
    doc_in = re.findall(r"- (\w+)", block.split("output_ports:")[0])
    doc_out = re.findall(r"- (\w+)", block.split("output_ports:")[1].split("\n\n")[0])
    assert ins == doc_in == ["observed_system_input", "observed_system_output"]
    assert outs == doc_out
    assert api.GetOutputPort("design_parameter").size() == 1
    assert api.GetOutputPort("costs").size() == 3
    assert api.get_estimated_state_output_port().size() == 2
    assert api.get_estimated_disturbance_output_port().size() == 1
    assert api.get_estimated_output_output_port().size() == 1
    assert not api.HasAnyDirectFeedthrough(), "estimates depend on state only"
    cont = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, adaptation_period=1e-2, q_range=(1.0, 1e6))
    native = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, adaptation_period=1e-2, q_range=(1.0, 1e6),
                                implementation="drake")
    for c in (cont, native):
        assert not c.HasAnyDirectFeedthrough()
        assert c.num_continuous_states() == 3 * 3 + 3, "three members plus three cost integrals"
        assert [c.get_output_port(i).get_name() for i in range(c.num_output_ports())] == outs
        assert [c.get_input_port(i).get_name() for i in range(c.num_input_ports())] == ins
    assert type(cont) is ContinuousAdvancedPIObserver
    assert type(native) is ContinuousAdvancedPIObserverNative, "the factory's default"
    assert "DoCalcTimeDerivatives" in ContinuousAdvancedPIObserver.__dict__
    assert all("DoCalcTimeDerivatives" not in c.__dict__
               for c in DiscreteAdvancedPIObserver.__mro__ if c is not LeafSystem), \
        "the discrete realisation must not pay Drake's Python derivative call"
    no_u = AdvancedPIObserver(A2, None, C2, N2, mu=1.0, time_period=1e-2, q_range=(1.0, 1e6))
    assert no_u.num_input_ports() == 1
    with pytest.raises(RuntimeError, match="no observed_system_input input port"):
        no_u.get_observed_system_input_input_port()    # as every observer here, not None


def test_fixed_q_is_the_discrete_pi_observer():
    from drake_pio.systems.observers import make_pi_observer_from_q
    q, T = 1e4, 1e-2
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_initial=q, q_range=(q, q), time_period=T)
    b = DiagramBuilder()
    ref = make_pi_observer_from_q(A2, B2, C2, N2, q, time_period=T, measurement_policy="trust")
    b.AddSystem(api)
    b.AddSystem(ref)
    u = b.AddSystem(ConstantVectorSource([0.5]))
    y = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0, 2.0], np.array([[0.0, 0.4, -0.2]]))))
    for o in (api, ref):
        b.Connect(u.get_output_port(), o.get_observed_system_input_input_port())
        b.Connect(y.get_output_port(), o.get_observed_system_output_input_port())
    la = LogVectorOutput(api.get_estimated_disturbance_output_port(), b, T)
    lr = LogVectorOutput(ref.get_estimated_disturbance_output_port(), b, T)
    sim = run_simulation(b.Build(), SimulatorSettings(duration=1.5, config=SimulatorConfig(
                                                          integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=1e-3)))
    da, dr = la.FindLog(sim.get_context()).data(), lr.FindLog(sim.get_context()).data()
    assert np.abs(dr).max() > 0.1
    np.testing.assert_allclose(da, dr, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("T", [1e-3, 0.0])
def test_api_converges_and_q_rises_after_the_step(T):
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e12, q_initial=1.0, q_range=(1.0, 1e20),
                             time_period=T, adaptation_period=1e-3)
    logs, _ = _loop(api, duration=2.5)
    q = logs["design_parameter"]
    assert _at(q, 0.9)[0] == 1.0, "no disturbance, no error: q stays at its lower bound"
    assert np.max(q[1][0][q[0] > 1.0]) >= 100.0, "q rises after the step"
    assert _at(logs["estimated_disturbance"], 2.5)[0] == pytest.approx(1.0, abs=0.02)
    # discrete: after the update at t_k the output is the prediction for t_k + T (as PIObserver).
    # The literal cost lets q fall back to ~1e3 once the error is small, so the position error
    # decays slowly (measured: ~1e-3 m at 2.5 s); the tolerance states that.
    assert _at(logs["estimated_state"], 2.5)[0] == pytest.approx(0.5 * (1.5 + T) ** 2, abs=2e-3)


def test_innovation_criterion_in_the_loop():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e12, q_initial=1.0, q_range=(1.0, 1e16),
                             time_period=1e-3, adaptation_period=2e-2, criterion="innovation",
                             log_weight=0.1)
    logs, _ = _loop(api, duration=2.5, integrator="runge_kutta3")
    q = logs["design_parameter"]
    assert _at(q, 0.9)[0] == 1.0, "no error before the step: the penalty keeps q at its bound"
    assert np.max(q[1][0][q[0] > 1.0]) >= 1e4, "q rises after the step"
    assert _at(logs["estimated_disturbance"], 2.5)[0] == pytest.approx(1.0, abs=0.02)


def test_discrete_and_continuous_agree_at_fixed_q():
    kw = dict(mu=1.0, q_initial=1e6, q_range=(1e6, 1e6), adaptation_period=1e-2)
    ld, _ = _loop(AdvancedPIObserver(A2, B2, C2, N2, time_period=1e-3, **kw), duration=2.0,
                  u_value=0.2)
    lc, _ = _loop(AdvancedPIObserver(A2, B2, C2, N2, **kw), duration=2.0, u_value=0.2)
    dd, dc = ld["estimated_disturbance"][1][0], lc["estimated_disturbance"][1][0]
    assert abs(dd[-1] - 1.0) < 0.05 and abs(dc[-1] - 1.0) < 0.05
    assert np.abs(dd - dc).max() < 0.05, "ZOH at 1 ms vs continuous: one-sample lag only"


def test_discrete_and_continuous_adapt_alike():
    kw = dict(mu=1e12, q_initial=1.0, q_range=(1.0, 1e12), adaptation_period=1e-3)
    ld, _ = _loop(AdvancedPIObserver(A2, B2, C2, N2, time_period=1e-3, **kw), duration=2.0)
    lc, _ = _loop(AdvancedPIObserver(A2, B2, C2, N2, **kw), duration=2.0)
    qd, qc = ld["design_parameter"][1][0], lc["design_parameter"][1][0]
    t = ld["design_parameter"][0]
    late = t > 1.3
    assert np.abs(np.log10(qd[late]) - np.log10(qc[late])).mean() <= 1.0, "within a decade"
    assert qd.max() == qc.max() >= 1e4, "both rise as high after the step"
    np.testing.assert_allclose(ld["estimated_disturbance"][1][0][-1],
                               lc["estimated_disturbance"][1][0][-1], atol=0.03)


def test_continuous_derivatives_against_numpy_formula():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e8, q_initial=10.0, q_range=(1.0, 1e12),
                             adaptation_period=1e-2, implementation="python")
    ctx = api.CreateDefaultContext()
    u, y = np.array([0.3]), np.array([0.7])
    api.get_observed_system_input_input_port().FixValue(ctx, u)
    api.get_observed_system_output_input_port().FixValue(ctx, y)
    x = np.random.default_rng(3).standard_normal(12)
    ctx.SetContinuousState(x)
    got = api.EvalTimeDerivatives(ctx).CopyToVector()
    model = api.model
    want = []
    for i, q in enumerate((1.0, 10.0, 100.0)):            # the triple around q_initial = 10
        z = x[3 * i:3 * i + 3]
        L = pi_observer_gain(A2, C2, N2, q).L
        want.append(model.A_e @ z + model.B_e @ u + L @ (y - model.C_e @ z))
    e = [y - model.C_e @ x[3 * i:3 * i + 3] for i in range(3)]
    np.testing.assert_allclose(got[:9], np.concatenate(want), rtol=1e-9)
    np.testing.assert_allclose(got[9:], [float(v @ v) for v in e], rtol=1e-12)
    # a rejected sample: prediction only, no cost
    api.get_observed_system_output_input_port().FixValue(ctx, [np.nan])
    got = api.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(got[:9], np.concatenate(
        [model.A_e @ x[3 * i:3 * i + 3] + model.B_e @ u for i in range(3)]), rtol=1e-12)
    np.testing.assert_array_equal(got[9:], 0.0)


def test_continuous_event_reseeds_the_bank():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e8, q_initial=10.0, q_range=(1.0, 1e12),
                             adaptation_period=1e-2, implementation="python")
    ctx = api.CreateDefaultContext()
    api.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    api.get_observed_system_output_input_port().FixValue(ctx, [1.0])
    # members that disagree, and cost integrals that make the upper member (q_r = 100) best
    x = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.3, 0.9, 1.0, 1.1, 5.0, 3.0, 1e-9])
    ctx.SetContinuousState(x)
    state = ctx.Clone().get_mutable_state()
    api._adapt(ctx, state)                 # the event at t = 0: no step has run, no change
    np.testing.assert_array_equal(state.get_continuous_state().get_vector().CopyToVector(), x)
    ctx.SetTime(1e-2)                      # the first adaptation, t = h
    api._adapt(ctx, state)
    new = state.get_continuous_state().get_vector().CopyToVector()
    np.testing.assert_array_equal(new[:9], np.tile([0.9, 1.0, 1.1], 3))
    np.testing.assert_array_equal(new[9:], 0.0)
    disc = state.get_discrete_state().get_vector(0).CopyToVector()
    L = api.layout
    assert api.q_values[int(disc[L.k][0])] == 100.0 and disc[L.switches][0] == 1.0
    np.testing.assert_allclose(disc[1:4], [1e8 * 5.0 / 1e-2 + 1.0, 1e8 * 3.0 / 1e-2 + 10.0,
                                           1e8 * 1e-9 / 1e-2 + 100.0])
    # main smallest: no switch, re-seeded from the main member
    x2 = np.concatenate([x[:9], [5.0, 1e-9, 3.0]])
    ctx.SetContinuousState(x2)
    state2 = ctx.Clone().get_mutable_state()
    api._adapt(ctx, state2)
    new2 = state2.get_continuous_state().get_vector().CopyToVector()
    np.testing.assert_array_equal(new2[:9], np.tile([0.1, 0.2, 0.3], 3))
    assert api.q_values[int(state2.get_discrete_state().get_vector(0).GetAtIndex(0))] == 10.0


def test_clamping_at_the_upper_bound():
    # a huge mu makes every rise pay off: q must stop at the top of q_range, not beyond
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e30, q_initial=10.0, q_range=(10.0, 1e6),
                             time_period=1e-3)
    logs, _ = _loop(api, duration=1.5)
    q = logs["design_parameter"][1][0]
    assert q.max() == 1e6 and q.min() >= 10.0


class _Dropout(LeafSystem):
    """Passes its scalar input, NaN for ``start <= t < stop``."""

    def __init__(self, start, stop):
        super().__init__()
        self._window = (start, stop)
        self.y = self.DeclareVectorInputPort("y", 1)
        self.DeclareVectorOutputPort("y_out", 1, self._calc)

    def _calc(self, context, output):
        start, stop = self._window
        v = self.y.Eval(context)
        output.SetFromVector(np.full(1, np.nan) if start <= context.get_time() < stop else v)


def dropout(start, stop):
    """A ``y_override`` of :func:`_loop`: the measurement is NaN for ``start <= t < stop``."""
    def wrap(b, port):
        dz = b.AddSystem(_Dropout(start, stop))
        b.Connect(port, dz.get_input_port())
        return dz.get_output_port()
    return wrap


def test_non_finite_measurements_are_rejected_and_counted():
    wrap = dropout(1.5, 1.55)
    for T in (1e-2, 0.0):
        api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e8, q_range=(1.0, 1e12), time_period=T,
                                 adaptation_period=1e-2, implementation="python")
        logs, _ = _loop(api, duration=2.5, y_override=wrap, integrator="runge_kutta3"
                        if T else "radau3")
        rej = logs["rejected_measurements"][1][0]
        assert rej[-1] == 5, f"T={T}: the 5 samples/events in [1.5, 1.55) are counted"
        assert np.isfinite(logs["estimated_disturbance"][1]).all()
        assert _at(logs["estimated_disturbance"], 2.5)[0] == pytest.approx(1.0, abs=0.05)


def test_non_finite_known_input_is_a_fault():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4), time_period=1e-2)
    ctx = api.CreateDefaultContext()
    api.get_observed_system_input_input_port().FixValue(ctx, [np.inf])
    api.get_observed_system_output_input_port().FixValue(ctx, [0.0])
    with pytest.raises(NonFiniteError, match="DiscreteAdvancedPIObserver: known input u is not finite at t = 0"):
        api.EvalUniquePeriodicDiscreteUpdate(ctx)


@pytest.mark.parametrize("criterion", ["thesis", "innovation", "predicted_mse"])
@pytest.mark.parametrize("bad", [np.nan, -np.inf])
def test_non_finite_known_input_mid_run_raises_and_keeps_the_state(criterion, bad):
    """Every bank: a NaN or inf u at a later sample (also with y rejected at that sample) raises
    NonFiniteError naming u, and the context keeps the state of the sample before (the update
    checks u after the bank step, on the bank's first entry; Drake discards the values)."""
    from pydrake.systems.analysis import Simulator

    kw = dict(mu=1.0, q_range=(1.0, 1e4), time_period=1e-2, criterion=criterion)
    if criterion == "innovation":
        kw["log_weight"] = 0.1
    if criterion == "predicted_mse":
        kw.update(noise_gains=[1.0], bandwidth=1.0, noise_member_q=1e2, power_member_q=1e2)
    for y_bad in (False, True):
        b = DiagramBuilder()
        api = b.AddSystem(AdvancedPIObserver(A2, B2, C2, N2, **kw))
        u = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            [0.0, 0.095, 1.0], np.array([[0.1, bad, bad]]))))
        y = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            [0.0, 0.095, 1.0], np.array([[0.2, np.nan if y_bad else 0.2, 0.2]]))))
        b.Connect(u.get_output_port(), api.get_observed_system_input_input_port())
        b.Connect(y.get_output_port(), api.get_observed_system_output_input_port())
        sim = Simulator(b.Build())
        sim.Initialize()
        with pytest.raises(NonFiniteError, match="known input u is not finite at t = 0.1"):
            sim.AdvanceTo(0.5)
        state = api.GetMyContextFromRoot(sim.get_context()).get_discrete_state(0).get_value()
        assert np.isfinite(state).all(), "the state of the sample before the fault"


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(), TypeError, "mu .* must be given"),
    (dict(mu=1.0, beta=0.5), ValueError, r"beta must be in \(1, inf\]"),
    (dict(mu=1.0, N=np.zeros((3, 1))), DimensionError, "N must have 2 rows"),
    (dict(mu=1.0, initial_estimate=[0.0, 1.0]), DimensionError, "initial_estimate must have 3"),
    (dict(mu=1.0, extra=1), TypeError, "unexpected keyword argument"),
])
def test_system_rejects_bad_construction(kwargs, exc, match):
    args = dict(A=A2, B=B2, C=C2, N=N2, time_period=1e-2, q_range=(1.0, 1e4))
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        AdvancedPIObserver(args.pop("A"), args.pop("B"), args.pop("C"), args.pop("N"), **args)


#: (time_period, implementation): the discrete observer and both continuous realisations.
REALISATIONS = [(1e-2, "drake"), (0.0, "drake"), (0.0, "python")]


def test_set_initial_estimate():
    for T, impl in REALISATIONS:
        api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4), time_period=T,
                                 adaptation_period=1e-2, implementation=impl)
        ctx = api.CreateDefaultContext()
        api.set_initial_estimate(ctx, [1.0, 2.0, 3.0])
        np.testing.assert_array_equal(api.get_estimated_state_output_port().Eval(ctx), [1.0, 2.0])
        np.testing.assert_array_equal(api.get_estimated_disturbance_output_port().Eval(ctx), [3.0])
        np.testing.assert_array_equal(api.get_estimated_output_output_port().Eval(ctx), [1.0])
        assert api.get_design_parameter_output_port().Eval(ctx)[0] == 1.0
        with pytest.raises(DimensionError, match="z0 must have 3 entries"):
            api.set_initial_estimate(ctx, [1.0, 2.0])
        with pytest.raises(ValueError, match="z0 must be finite"):
            api.set_initial_estimate(ctx, [1.0, np.nan, 0.0])


def test_gains_are_the_verified_riccati_gains():
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e8), time_period=1e-2)
    assert len(api.gain_grid) == 9
    g = pi_observer_gain(A2, C2, N2, 1e8)
    np.testing.assert_allclose(api.gain_grid.gain(1e8).L, g.L, rtol=1e-9)


# ============================================================================ checks at the boundaries
@pytest.mark.parametrize("args, kwargs, match", [
    ((0.0, 0.1, 10.0), {}, r"q_triple: q_m must be in \[1, 1e\+30\], got 0.0"),
    ((-1.0, 0.1, 10.0), {}, r"q_triple: q_m must be in \[1, 1e\+30\], got -1.0"),
    ((2.0, 0.5, 4.0), dict(q_range=(3.0, 10.0)), r"q_triple: q_m must be in \[3, 10\], got 2.0"),
    ((10.0, 5.0, 10.0), {}, r"q_triple: alpha must be in \(0, 1\), got 5.0"),
    ((10.0, 1.5, 10.0), {}, r"alpha must be in \(0, 1\)"),
    ((10.0, 0.1, 1.0), {}, r"beta must be in \(1, inf\]"),
    ((10.0, 0.1, 10.0), dict(q_range=(20.0, 5.0)), "q_range must be ordered"),
])
def test_q_triple_rejects_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        q_triple(*args, **kwargs)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(h=0.0), ValueError, r"api_cost: h must be in \(0, inf\], got 0.0"),
    (dict(h=-1e-3), ValueError, r"api_cost: h must be in \(0, inf\]"),
    (dict(mu=-1.0), ValueError, r"api_cost: mu must be in \(0, inf\], got -1.0"),
    (dict(mu=0.0), ValueError, r"api_cost: mu must be in \(0, inf\]"),
    (dict(q=-1.0, criterion="log"), ValueError, r"api_cost: q must be finite and in \[1, 1e\+30\], got -1.0"),
    (dict(q=[1.0, np.nan]), ValueError, "api_cost: q must be finite"),
    (dict(error_integral=-1.0), ValueError, "api_cost: error_integral must be finite and in"),
    (dict(error_integral=np.nan), ValueError, "api_cost: error_integral must be finite"),
    (dict(log_weight=0.0, criterion="log"), ValueError, "api_cost: log_weight must be in"),
    (dict(h="1"), TypeError, "api_cost: h must be a real number"),
])
def test_api_cost_rejects_bad_input(kwargs, exc, match):
    args = dict(error_integral=1.0, h=1e-3, q=10.0, mu=1.0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        api_cost(args.pop("error_integral"), args.pop("h"), args.pop("q"), args.pop("mu"), **args)


def test_selection_rule_rejects_nan_costs_and_foreign_indices():
    f = np.array([1.0, np.nan, 1.0, 2.0])
    with pytest.raises(ValueError, match="the cost of lattice index 1 is NaN"):
        _rule(f, 2)
    with pytest.raises(ValueError, match=r"index must be in \[0, 4\], got 7"):
        _rule(np.arange(5.0), 7)
    with pytest.raises(ValueError, match=r"index must be in \[0, 4\], got -1"):
        _rule(np.arange(5.0), -1)
    with pytest.raises(TypeError, match="index must be an integer, got 1.5"):
        _rule(np.arange(5.0), 1.5)


def test_criteria_are_a_registry_of_small_classes():
    from drake_pio.design.advanced import (CRITERIA, Criterion, InnovationCriterion,
                                           LogCriterion, PredictedMSESelection, ThesisCriterion,
                                           criterion_of, register_criterion)
    assert CRITERIA == {"thesis": ThesisCriterion, "log": LogCriterion,
                        "innovation": InnovationCriterion, "predicted_mse": PredictedMSESelection}
    assert PredictedMSESelection.free_running and PredictedMSESelection.continuous
    assert not InnovationCriterion.continuous
    assert not PredictedMSESelection.uses_mu and ThesisCriterion.uses_mu
    assert criterion_of("log", log_weight=2.0, q_min=10.0).penalty(1e3) == pytest.approx(4.0)
    assert criterion_of("thesis").penalty(7.0) == 7.0

    @register_criterion
    class SquareRoot(Criterion):           # a further criterion is one new class
        name = "sqrt_test"

        def penalty(self, q):
            return np.sqrt(q)
    try:
        assert api_cost(2e-3, 1e-3, 100.0, 4.0, criterion="sqrt_test") == pytest.approx(18.0)
        assert validate_api_parameters(**{**_GOOD, "criterion": "sqrt_test"}).rule.penalty(4.0) \
            == 2.0
        bank, *_ = _bank(criterion="sqrt_test")
        assert type(bank) is DiscreteAPIBank
        with pytest.raises(ValueError, match="already registered"):
            register_criterion(SquareRoot)
    finally:
        del CRITERIA["sqrt_test"]
    with pytest.raises(TypeError, match="named Criterion subclass"):
        register_criterion(int)


def test_make_bank_picks_the_bank_of_the_criterion():
    assert type(_bank(criterion="thesis")[0]) is DiscreteAPIBank
    assert type(_bank(criterion="log")[0]) is DiscreteAPIBank
    inn, obs, lat, p = _bank(M=5, criterion="innovation")
    assert type(inn) is InnovationBank
    from drake_pio.design.extended import extended_model
    with pytest.raises(ValueError, match="use InnovationBank"):
        DiscreteAPIBank(extended_model(A2, B2, C2, N2), obs, lat, p)


def test_factory_returns_one_realisation_per_time_period():
    d = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, time_period=1e-2, q_range=(1.0, 1e4))
    c = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, adaptation_period=1e-2, q_range=(1.0, 1e4))
    nat = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, adaptation_period=1e-2, q_range=(1.0, 1e4),
                             implementation="drake")
    assert type(d) is DiscreteAdvancedPIObserver and type(c) is ContinuousAdvancedPIObserver, \
        "the default continuous realisation is the one that skips a non-finite y"
    assert type(nat) is ContinuousAdvancedPIObserverNative
    assert isinstance(d, AdvancedPIObserverBase) and isinstance(c, AdvancedPIObserverBase)
    with pytest.raises(ValueError, match=r"implementation must be one of \('drake', 'python'\), "
                                         r"got 'cpp'"):
        AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, adaptation_period=1e-2, implementation="cpp")
    with pytest.raises(TypeError, match="ContinuousAdvancedPIObserverNative takes no time_period"):
        ContinuousAdvancedPIObserverNative(A2, B2, C2, N2, mu=1.0, time_period=1e-2)
    with pytest.raises(ValueError, match=r"time_period must be in \[0, inf\], got -1.0"):
        AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, time_period=-1.0)
    with pytest.raises(ValueError, match=r"DiscreteAdvancedPIObserver: time_period .* must be "
                                         r"in \(0, inf\], got 0.0"):
        DiscreteAdvancedPIObserver(A2, B2, C2, N2, mu=1.0, time_period=0.0)
    with pytest.raises(TypeError, match="ContinuousAdvancedPIObserver takes no time_period"):
        ContinuousAdvancedPIObserver(A2, B2, C2, N2, mu=1.0, time_period=1e-2)


@pytest.mark.parametrize("T, impl", REALISATIONS)
def test_scalar_conversion_is_refused_clearly(T, impl):
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4), time_period=T,
                             adaptation_period=1e-2, implementation=impl)
    assert "supports ``float`` only" in AdvancedPIObserverBase.__doc__
    with pytest.raises(RuntimeError, match="does not support scalar conversion to type "
                                           "drake::AutoDiffXd"):
        api.ToAutoDiffXd()
    with pytest.raises(RuntimeError, match="does not support scalar conversion to type "
                                           "drake::symbolic::Expression"):
        api.ToSymbolic()


@pytest.mark.parametrize("T, impl", REALISATIONS)
def test_set_initial_estimate_from_the_root_context_writes_only_this_observer(T, impl):
    b = DiagramBuilder()
    kw = dict(mu=1.0, q_range=(1.0, 1e4), time_period=T, adaptation_period=1e-2,
              implementation=impl)
    api1 = b.AddSystem(AdvancedPIObserver(A2, B2, C2, N2, name="api1", **kw))
    api2 = b.AddSystem(AdvancedPIObserver(A2, B2, C2, N2, name="api2", **kw))
    for api in (api1, api2):
        api.get_observed_system_input_input_port()
    u = b.AddSystem(ConstantVectorSource([0.0]))
    y = b.AddSystem(ConstantVectorSource([0.0]))
    for api in (api1, api2):
        b.Connect(u.get_output_port(), api.get_observed_system_input_input_port())
        b.Connect(y.get_output_port(), api.get_observed_system_output_input_port())
    diagram = b.Build()
    root = diagram.CreateDefaultContext()
    api2.set_initial_estimate(root, [1.0, 2.0, 3.0])
    c1, c2 = api1.GetMyContextFromRoot(root), api2.GetMyContextFromRoot(root)
    np.testing.assert_array_equal(api2.get_estimated_state_output_port().Eval(c2), [1.0, 2.0])
    np.testing.assert_array_equal(api2.get_estimated_disturbance_output_port().Eval(c2), [3.0])
    np.testing.assert_array_equal(api1.get_estimated_state_output_port().Eval(c1), [0.0, 0.0])
    np.testing.assert_array_equal(api1.get_estimated_disturbance_output_port().Eval(c1), [0.0])
    assert api1.switch_count(root) == api2.switch_count(c2) == 0


@pytest.mark.parametrize("T, impl", [(1e-3, "drake"), (0.0, "drake"), (0.0, "python")])
def test_switch_count_counts_changes_of_q_in_both_realisations(T, impl):
    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e12, q_initial=1.0, q_range=(1.0, 1e20),
                             time_period=T, adaptation_period=1e-3, implementation=impl)
    logs, sim = _loop(api, duration=2.5, log_period=1e-3)
    q = logs["design_parameter"][1][0]
    changes = int(np.count_nonzero(np.diff(q)))
    ctx = sim.get_context()
    switches = api.switch_count(ctx)
    assert switches >= 1, "q moves after the unknown-input step"
    # the log samples every adaptation (period h), so each change of the logged q is one switch
    assert switches == changes, (switches, changes)
    if T:
        assert api.redo_count(ctx) >= 0
    else:
        assert api.redo_count(ctx) == 0, "a continuous step is never redone"


@pytest.mark.parametrize("criterion", ["thesis", "log"])
def test_fast_path_is_the_general_path(criterion):
    """M = 1: the fast path and the general path give the same q and estimates."""
    bank, *_ = _bank(M=1, mu=1e9 if criterion == "thesis" else 1e8, criterion=criterion)
    us, ys = _signals(90, bank.params.time_period)
    fast, general = bank.initial_state(), bank.initial_state()
    L = bank.layout
    for k in range(90):
        bank.step(fast, us[k], ys[k])
        bank._step(general, us[k], ys[k])
        assert fast[L.k][0] == general[L.k][0], f"sample {k}"
        np.testing.assert_allclose(fast[bank.main_estimate], general[bank.main_estimate],
                                   rtol=1e-12, atol=1e-12, err_msg=f"sample {k}")
    assert fast[L.switches][0] == general[L.switches][0] >= 1
    assert fast[L.redos][0] == general[L.redos][0]


def test_unnamed_instances_get_unique_default_names():
    builder = DiagramBuilder()
    for T in (0.0, 1e-2, 0.0, 1e-2):
        builder.AddSystem(AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4), time_period=T,
                                             adaptation_period=1e-2))
    named = builder.AddSystem(AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4),
                                                 time_period=1e-2, name="mine"))
    diagram = builder.Build()
    names = [s.get_name() for s in diagram.GetSystems()]
    assert len(set(names)) == 5 and named.get_name() == "mine"


@pytest.mark.slow
def test_reseed_own_lifts_the_frozen_estimate_of_the_test_rig():
    """The re-seeding hazard, reproduced on the simulated test rig (diagrams/beam_test_rig.yaml,
    the ``API log`` entry over q in [1, 1e30]): with Fig. 2.3's re-seeding (``reseed="accepted"``,
    the default) q ends at 1 and d̂ stays frozen near −30 m/s² while the true force between
    contacts is 0; with ``reseed="own"`` the drop to q = 1 restarts from that q's own
    free-running estimate and the late error is at least 2× smaller.

    The hazard's q path is chaotic: with the C++ plant (``ElasticBeamNative``, derivatives equal
    to round-off) ``API log`` leaves q = 1 again after 0.8 s, so this reproduction runs the
    Python plant, on which the path was documented (docs/decisions/advanced-observer.md).  The
    ``reseed="own"`` run is the same on both plants (checked below)."""
    import dataclasses
    from drake_pio.builders.beam import make_beam_comparison_diagram
    from drake_pio.scenarios.base import load_scenario
    from drake_pio.simulation import log_arrays, run_simulation
    _, cfg = load_scenario("beam_test_rig")
    log = next(a for a in cfg.api if a.label == "API log")
    assert log.reseed == "accepted"
    cfg.api = [log, dataclasses.replace(log, label="API log own", reseed="own")]
    cfg.q_values = []
    out = {}
    for native in (False, True):
        built = make_beam_comparison_diagram(cfg, native=native)
        ctx = run_simulation(built.diagram, cfg.simulator).get_context()
        t, D = log_arrays(built.loggers["contact"], ctx)
        late = t > 0.8
        for label in ("API log", "API log own"):
            _, Dh = log_arrays(built.loggers[f"{label}/disturbance"], ctx)
            _, Q = log_arrays(built.loggers[f"{label}/q"], ctx)
            if native and label == "API log":
                continue                                  # chaotic, see the docstring
            assert np.all(Q[late, 0] == 1.0), label
            out[label, native] = (Dh[late, 0], np.sqrt(np.mean((Dh[late, 0] - D[late, 0]) ** 2)))
    frozen, err_frozen = out["API log", False]
    assert frozen.mean() < -25.0 and frozen.std() < 1.0, "the hazard: d̂ frozen near −30 m/s²"
    own, err_own = out["API log own", False]
    assert err_own < 0.5 * err_frozen and abs(own[-1]) < 5.0
    assert out["API log own", True][1] == pytest.approx(err_own, rel=1e-6), "own: the same on either plant"


def test_reseed_own_restarts_from_the_member_own_estimate():
    """``reseed="own"``: every lattice point also runs free; after a move down by more than one
    triple step the bank restarts from the new q's own estimate (so from then on, while q stays,
    the main member is that free-running observer).  ``"accepted"`` keeps the state and the
    fast path of Fig. 2.3 unchanged; free-running criteria refuse the option."""
    T = 1e-2
    us, ys = _signals(3000, T)
    acc, _, lat, p = _bank(mu=1e6, criterion="log", T=T)
    assert acc.layout.members == slice(acc.layout.size, acc.layout.size)
    from drake_pio.design.extended import extended_model
    pown = validate_api_parameters(q_initial=1.0, mu=1e6, time_period=T, q_range=(1.0, 1e12),
                                   criterion="log", reseed="own")
    model = extended_model(A2, B2, C2, N2)
    grid = ObserverGainGrid(A2, C2, N2, lat.values)
    own = make_bank(model, [discretize_observer(model, g.L, T) for g in grid.gains], lat, pown)
    assert own.layout.size == acc.layout.size + len(lat) * (3 + 1)
    s = own.initial_state()
    K, nz, kx = len(lat), own.nz, own.layout.k.start
    jumps = 0
    for k in range(len(ys)):
        k_before = int(s[kx])
        z_own_before = s[own.layout.members].reshape(K, nz).copy()
        own.step(s, us[k], ys[k])
        k_after = int(s[kx])
        if k_after < lat.triple_of(k_before)[0]:
            jumps += 1
            # the step restarted from the own estimate of k_after, then advanced with (u, y)
            o = discretize_observer(model, grid.gains[k_after].L, T)
            expect = o.A_d @ z_own_before[k_after] + o.B_d @ us[k] + o.L_d @ ys[k]
            np.testing.assert_allclose(s[own.main_estimate], expect, rtol=1e-9, atol=1e-12)
    assert jumps > 0, "the signals make q drop by more than one triple step"
    with pytest.raises(ValueError, match="reseed"):
        validate_api_parameters(mu=1.0, time_period=T, criterion="innovation", reseed="own")
    with pytest.raises(ValueError, match="discrete realisation only"):
        validate_api_parameters(mu=1.0, adaptation_period=T, criterion="log", reseed="own")
    with pytest.raises(ValueError, match="reseed must be one of"):
        validate_api_parameters(mu=1.0, time_period=T, criterion="log", reseed="mine")
