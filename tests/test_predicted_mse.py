"""The predicted-MSE criterion (design/predicted_mse.py), its replay, and the two-mass burst plant."""

import dataclasses

import numpy as np
import pytest

from drake_pio.design import ObserverGainGrid, discretize_observer, extended_model
from drake_pio.design.predicted_mse import (PredictedMSECriterion, PredictedMSEDesign,
                                            difference_noise_gain, noise_gain,
                                            predicted_mse_design, replay_bank, tracking_loss)
from drake_pio.errors import DimensionError
from drake_pio.scenarios.api_replay import event_metrics, half_decade_grid
from drake_pio.systems.two_mass import HalfSineBursts, half_sine_bursts, two_mass_model

T = 1e-3
QS = [1e6, 1e8, 1e10, 1e11]


@pytest.fixture(scope="module")
def bank():
    m = two_mass_model()
    grid = ObserverGainGrid(m.A, m.C, m.N, QS)
    em = extended_model(m.A, m.B, m.C, m.N)
    obs = [discretize_observer(em, g.L, T) for g in grid.gains]
    F = np.array([em.A_e - g.L @ em.C_e for g in grid.gains])
    L = np.array([g.L for g in grid.gains])
    return dict(model=m, em=em, obs=obs, F=F, L=L,
                A_d=np.array([o.A_d for o in obs]), B_d=np.array([o.B_d for o in obs]),
                L_d=np.array([o.L_d for o in obs]))


def _design(bank, **kw):
    args = dict(disturbance_index=4, noise_gains=[1.0], bandwidth=150.0, noise_member_q=1e11,
                power_member_q=1e8)
    args.update(kw)
    return predicted_mse_design(QS, bank["F"], bank["L"], bank["em"].C_e, T, **args)


def test_noise_gain_and_difference_gain_match_monte_carlo(bank):
    """s_j (Lyapunov) and κ (differenced innovation) against 200 000 samples of white noise."""
    rng = np.random.default_rng(7)
    n = 200_000
    h = rng.standard_normal(n)
    Z, E = replay_bank(bank["A_d"], bank["B_d"], bank["L_d"], bank["em"].C_e, np.zeros((n, 1)),
                       h[:, None])
    for k, o in enumerate(bank["obs"]):
        s = noise_gain(o.A_d, o.L_d, [1.0], 4)
        measured = Z[1000:, k, 4].std()
        assert measured == pytest.approx(s, rel=0.02), f"member q = {QS[k]:g}"
        kappa = difference_noise_gain(o.A_d, o.L_d, bank["em"].C_e, [1.0])
        assert np.diff(E[1000:, k, 0]).var() == pytest.approx(kappa, rel=0.02)
    # the noise gain grows with q: the noise side of Fig. 2.2
    s = [noise_gain(o.A_d, o.L_d, [1.0], 4) for o in bank["obs"]]
    assert np.all(np.diff(s) > 0)


def test_tracking_loss_first_order_and_monotone(bank):
    """|1 − T(iω)| = ω/√(ω² + a²) for ḋ̂ = −a(d̂ − d); at high q it falls with q (the other side
    of Fig. 2.2).  At low q it need not: q = 1e8 here tracks worse than 1e6 (0.99 vs 0.92), its
    d̂ loop is near the plant's 25.8 Hz resonance."""
    a, w = 40.0, 30.0
    assert tracking_loss([[-a]], 0, w) == pytest.approx(w / np.hypot(w, a), rel=1e-12)
    b = [tracking_loss(F, 4, 150.0) for F in bank["F"]]
    assert np.all(np.diff(b[1:]) < 0) and b[0] > 0.5 and b[-1] < 0.5


def test_criterion_estimates_the_noise_and_selects(bank):
    rng = np.random.default_rng(3)
    n, sigma = 3000, 0.1
    design = _design(bank)
    assert isinstance(design, PredictedMSEDesign) and design.size == 4
    y = sigma * rng.standard_normal(n)
    Z, E = replay_bank(bank["A_d"], bank["B_d"], bank["L_d"], bank["em"].C_e, np.zeros((n, 1)),
                       y[:, None])
    crit = PredictedMSECriterion(design, noise_window=501, power_time_constant=2e-3)
    assert crit.selected() == 0 and np.all(np.isinf(crit.predicted_errors()))   # fail-safe
    chosen = []
    for k in range(n):
        crit.update(E[k], Z[k, :, 4])
        chosen.append(crit.selected())
    assert crit.sigma == pytest.approx(sigma, rel=0.1)
    assert set(chosen[:400]) == {0}                  # window not full: the quietest member
    assert np.mean(np.array(chosen[600:]) == 0) > 0.9   # pure noise, no disturbance: low q
    # no noise, a disturbance present: the highest q (least tracking loss)
    crit.reset()
    assert np.isnan(crit.sigma) and crit.power == 0.0
    e = np.zeros((4, 1))
    for k in range(n):
        e[:] = 1e-9 * np.sin(k)                        # tiny innovations: σ̂ ≈ 0
        crit.update(e, np.full(4, 5.0))               # the power member sees d̂ = 5
    assert crit.sigma < 1e-8 and crit.selected() == 3
    # Â² = d̂_ref² / |T_ref(iω_p)|² once the noise part is negligible
    assert crit.power == pytest.approx(25.0 / design.power_transfer, rel=1e-6)
    J = crit.predicted_errors()
    expected = (design.noise_gains * crit.sigma) ** 2 + design.tracking_losses ** 2 * crit.power
    assert J == pytest.approx(expected, rel=1e-12) and J.argmin() == 3


def test_bad_input_is_named(bank):
    with pytest.raises(ValueError, match="not a member of the bank"):
        _design(bank, noise_member_q=1e9)
    with pytest.raises(ValueError, match="strictly increasing"):
        predicted_mse_design(QS[::-1], bank["F"], bank["L"], bank["em"].C_e, T, disturbance_index=4,
                             noise_gains=[1.0], bandwidth=1.0, noise_member_q=1e6, power_member_q=1e6)
    with pytest.raises(DimensionError, match="closed_loops must have shape"):
        predicted_mse_design(QS, bank["F"][:3], bank["L"], bank["em"].C_e, T, disturbance_index=4,
                             noise_gains=[1.0], bandwidth=1.0, noise_member_q=1e6, power_member_q=1e6)
    with pytest.raises(ValueError, match="not Hurwitz"):
        F = bank["F"].copy()
        F[1] = -F[1]
        predicted_mse_design(QS, F, bank["L"], bank["em"].C_e, T, disturbance_index=4,
                             noise_gains=[1.0], bandwidth=1.0, noise_member_q=1e6, power_member_q=1e6)
    with pytest.raises(ValueError, match="bandwidth"):
        _design(bank, bandwidth=0.0)
    d = _design(bank)
    with pytest.raises(ValueError, match="noise_window"):
        PredictedMSECriterion(d, noise_window=2)
    with pytest.raises(ValueError, match="power_time_constant"):
        PredictedMSECriterion(d, power_time_constant=1e-5)
    with pytest.raises(TypeError, match="PredictedMSEDesign"):
        PredictedMSECriterion("design")
    crit = PredictedMSECriterion(d)
    with pytest.raises(DimensionError, match="innovations must have shape"):
        crit.update(np.zeros((3, 1)), np.zeros(4))
    with pytest.raises(DimensionError, match="estimates must have 4"):
        crit.update(np.zeros((4, 1)), np.zeros(3))
    crit.update(np.full((4, 1), np.nan), np.zeros(4))     # a rejected sample changes nothing
    assert crit.state[crit.noise_window] == 0.0 and not crit.state.any()


def test_replay_matches_the_drake_discrete_observer():
    """The numpy replay reproduces the library's discrete PI-Observer (4.10) in a Drake diagram:
    the logged estimate at t_k is ẑ(k), which uses y up to y(k−1)."""
    from drake_pio.builders.two_mass import TwoMassBurstsConfig, make_two_mass_bursts_diagram
    from drake_pio.simulation import log_arrays, run_simulation
    c = TwoMassBurstsConfig(noise_std=0.0, q_values=[1e10], burst_starts=[0.1],
                            burst_durations=[0.02], burst_amplitudes=[20.0])
    c.simulator = dataclasses.replace(c.simulator, duration=0.2)
    built = make_two_mass_bursts_diagram(c)
    ctx = run_simulation(built.diagram, c.simulator).get_context()
    t, X = log_arrays(built.loggers["state"], ctx)
    _, Dh = log_arrays(built.loggers["PIO q=1e10/disturbance"], ctx)
    _, D = log_arrays(built.loggers["burst"], ctx)
    m = built.model
    em = extended_model(m.A, m.B, m.C, m.N)
    o = discretize_observer(em, ObserverGainGrid(m.A, m.C, m.N, [1e10]).gains[0].L, 1e-3)
    u = 5.0 * np.sin(2 * np.pi * 3.0 * t)[:, None]
    Z, _ = replay_bank(o.A_d[None], o.B_d, o.L_d[None], em.C_e, u, X @ m.C.T)
    assert np.abs(Z[:-1, 0, 4] - Dh[:, 0]).max() < 1e-8 * np.abs(Dh).max()
    assert np.allclose(D[:, 0], half_sine_bursts(t, [0.1], [0.02], [20.0]), atol=1e-12)


def test_event_metrics_and_grid():
    d = np.array([0, 0, 1, 2, 1, 0, 0.0])
    m = event_metrics(d, np.zeros_like(d))
    assert m["rel_event"] == 1.0 and m["quiet_rms"] == 0.0
    m = event_metrics(d, d + 0.5, q=np.array([1, 1, 100, 100, 100, 1, 1.0]))
    assert m["event_rms"] == pytest.approx(0.5) and m["log10q_event"] == 2.0 and m["log10q_quiet"] == 0.0
    assert half_decade_grid(8, 9) == pytest.approx([1e8, 10 ** 8.5, 1e9])


def test_two_mass_model_and_bursts():
    m = two_mass_model()
    w2 = 1e4 * (3 + np.array([-1, 1]) * np.sqrt(5)) / 2        # k = 1e4 N/m, m = 1 kg
    assert m.natural_frequencies == pytest.approx(np.sqrt(w2), rel=1e-12)
    assert m.A.shape == (4, 4) and m.N[3, 0] == 1000.0, "d in N on m2, states in mm"
    d = half_sine_bursts([0.5, 0.51, 0.52, 0.6], [0.5], [0.02], [20.0])
    assert d == pytest.approx([0.0, 20.0, 0.0, 0.0], abs=1e-12)
    with pytest.raises(ValueError, match="not overlap"):
        HalfSineBursts([0.5, 0.51], [0.02, 0.02], [1.0, 1.0])
    with pytest.raises(ValueError, match="durations must be > 0"):
        HalfSineBursts([0.5], [0.0], [1.0])
    with pytest.raises(DimensionError, match="one per burst"):
        HalfSineBursts([0.5], [0.02, 0.03], [1.0])


def test_replay_case_on_a_burst_record(tmp_path):
    """The sweep job on a short numpy record of the two-mass plant (ZOH-exact samples):
    every estimator scores; the criterion is quieter between bursts than its top member with
    noise; the literal cost (2.41) at μ = 1/σ² drives q to its lower bound (d̂ ≈ 0)."""
    from drake_pio.design.discrete import zoh
    from drake_pio.scenarios.api_replay import replay_case, save_signals
    m = two_mass_model()
    t = np.arange(0.0, 0.8, T)
    u = 5.0 * np.sin(2 * np.pi * 3.0 * t)
    d = half_sine_bursts(t, [0.3, 0.6], [0.02, 0.03], [20.0, -15.0])
    Phi, Gam = zoh(m.A, np.hstack([m.B, m.N]), T)
    x = np.zeros(4)
    y = np.empty(t.size)
    for k in range(t.size):
        y[k] = (m.C @ x)[0]
        x = Phi @ x + Gam @ np.array([u[k], d[k]])
    path = save_signals(tmp_path / "bursts.npz", t=t, u=u, y=y, d=d, A=m.A, B=m.B, C=m.C, N=m.N,
                        period=T, noise_gains=[1.0])
    pm = {"pmse": dict(q_min=1e8, q_max=10 ** 11.5, bandwidth=157.0, noise_member_q=10 ** 11.5,
                       power_member_q=10 ** 9.5, noise_window=101, power_time_constant=2e-3)}
    r = replay_case(str(path), seed=3, noise_std=0.1, fixed_q=half_decade_grid(8, 11.5),
                    predicted_mse=pm, thesis={"thesis": {"mu": 100.0, "q_initial": 1e8}})
    assert set(r["fixed"]) == {"1e8", "1e8.5", "1e9", "1e9.5", "1e10", "1e10.5", "1e11", "1e11.5"}
    p = r["adaptive"]["pmse"]
    assert p["quiet_rms"] < r["fixed"]["1e11.5"]["quiet_rms"] / 3
    assert p["log10q_event"] > p["log10q_quiet"]
    th = r["adaptive"]["thesis"]
    assert th["rel_event"] == pytest.approx(1.0, abs=0.01) and th["log10q_event"] < 1.0
    clean = replay_case(str(path), fixed_q=[1e10], keep_traces=True)
    assert clean["fixed"]["1e10"]["rel_event"] < 0.7 and len(clean["traces"]["q=1e10"]) == t.size


def test_two_mass_scenario_runs(tmp_path):
    """The shipped scenario file, shortened to its first burst: rows, figure, data."""
    from drake_pio.scenarios.base import load_scenario
    from drake_pio.scenarios.two_mass import run
    kind, cfg = load_scenario("two_mass_bursts")
    assert kind == "two_mass_bursts" and cfg.noise_std == 0.1
    cfg.simulator = dataclasses.replace(cfg.simulator, duration=0.6)
    res = run(cfg, tmp_path)
    labels = [r["observer"] for r in res.metrics]
    assert labels[-3:] == ["API thesis", "API predicted-MSE", "reference: d_hat = 0"]
    assert len(labels) == 6
    assert res.metrics[-1]["rel_event"] == 1.0
    best = min(r["rel_event"] for r in res.metrics if r["observer"].startswith("PIO"))
    assert best < 0.95, "a fixed q follows the burst"
    assert res.metrics[-3]["rel_event"] > best, "the literal cost (2.41) does not"
    assert res.metrics[-2]["rel_event"] < 0.95, "the predicted-MSE criterion follows the burst"
    assert all(p.exists() for p in res.figures + res.data)
    with pytest.raises(TypeError, match="TwoMassBurstsScenario"):
        run(object(), tmp_path)


# ---------------------------------------------------------------------------------------------
# The criterion inside the Drake Advanced PI-Observer (criterion="predicted_mse")
# ---------------------------------------------------------------------------------------------

def _zoh_record(model, period, u, d):
    """Samples ``y(k) = C x(k)`` of ``x(k+1) = Φ x(k) + Γ [u(k); d(k)]`` (ZOH-exact)."""
    from drake_pio.design.discrete import zoh
    Phi, Gam = zoh(model.A, np.hstack([model.B, model.N]), period)
    x = np.zeros(model.A.shape[0])
    y = np.empty((len(u), model.C.shape[0]))
    for k in range(len(u)):
        y[k] = model.C @ x
        x = Phi @ x + Gam @ np.array([u[k], d[k]])
    return y


def _pmse_observer(model, period, settings, noise_gains, **kw):
    from drake_pio.systems.advanced_observer import AdvancedPIObserver
    s = settings
    return AdvancedPIObserver(model.A, model.B, model.C, model.N, time_period=period,
                              criterion="predicted_mse", q_initial=s["q_min"],
                              alpha=10 ** -0.5, beta=10 ** 0.5, q_range=(s["q_min"], s["q_max"]),
                              noise_gains=noise_gains, bandwidth=s["bandwidth"],
                              noise_member_q=s["noise_member_q"],
                              power_member_q=s["power_member_q"],
                              noise_window=s["noise_window"],
                              power_time_constant=s["power_time_constant"], **kw)


def _drake_samples(api, u, y, start=0, simulator=None):
    """Drive ``api`` sample by sample (inputs fixed per sample): d̂ and q after each update."""
    from pydrake.systems.analysis import Simulator
    T = api.parameters.time_period
    sim = simulator or Simulator(api)
    ctx = sim.get_mutable_context()
    dh, q = [], []
    for k in range(start, len(y)):
        api.get_observed_system_input_input_port().FixValue(ctx, np.atleast_1d(u[k]))
        api.get_observed_system_output_input_port().FixValue(ctx, np.atleast_1d(y[k]))
        sim.AdvanceTo((k + 0.5) * T)
        dh.append(api.get_estimated_disturbance_output_port().Eval(ctx)[0])
        q.append(api.get_design_parameter_output_port().Eval(ctx)[0])
    return np.array(dh), np.array(q), sim


def _replay(model, period, u, y, settings, noise_gains):
    """The numpy replay of scenarios/api_replay.py on the same samples: (d̂ at k = 1…N, q)."""
    from drake_pio.scenarios.api_replay import ReplayBank, _predicted_mse_run
    s = dict(A=model.A, B=model.B, C=model.C, N=model.N, period=period,
             noise_gains=np.asarray(noise_gains, float))
    lo, hi = np.log10(settings["q_min"]), np.log10(settings["q_max"])
    bank = ReplayBank(s, half_decade_grid(lo, hi))
    Z, E = bank.run(np.asarray(u).reshape(len(u), -1), y)
    dh, q = _predicted_mse_run(bank, Z[:-1], E, s, settings)
    return dh[1:], q[1:]


BEAM_PMSE = dict(q_min=1e13, q_max=1e17, bandwidth=500.0, noise_member_q=1e16,
                 power_member_q=10 ** 14.5, noise_window=501, power_time_constant=5e-4)
TWO_MASS_PMSE = dict(q_min=1e8, q_max=10 ** 11.5, bandwidth=157.0, noise_member_q=10 ** 11.5,
                     power_member_q=10 ** 9.5, noise_window=101, power_time_constant=2e-3)


def _beam_record(n=1500, seed=11):
    """The nominal beam observer model (§2.5.1), its tip excitation at 17.4 Hz, contact-like
    half-sine pulses of −80 m/s² (7 ms every 57 ms) and the scenario's noise C_h h(k)."""
    from drake_pio.builders.beam import BeamComparisonConfig, observer_models
    _, m = observer_models(BeamComparisonConfig())
    Tb = 1e-4
    t = np.arange(n) * Tb
    u = 0.1 * np.sin(2 * np.pi * 17.4 * t)
    d = half_sine_bursts(t, [0.02, 0.077, 0.134], [0.007] * 3, [-80.0] * 3)
    c = np.array([0.3, 1.0])
    y = _zoh_record(m, Tb, u, d) + 4.5e-3 * np.random.default_rng(seed).standard_normal(n)[:, None] * c
    return m, Tb, u, y, c


@pytest.mark.parametrize("plant", ["beam", "two_mass"])
def test_drake_predicted_mse_reproduces_the_replay(plant):
    """Sample by sample, the Drake system's d̂ and q equal the numpy replay's (same samples,
    same noise): estimates to 1e-9 of their range, identical selections; the selection moves."""
    if plant == "beam":
        m, Tp, u, y, c = _beam_record()
        settings = BEAM_PMSE
    else:
        m, Tp = two_mass_model(), T
        t = np.arange(0.0, 0.7, Tp)
        u = 5.0 * np.sin(2 * np.pi * 3.0 * t)
        d = half_sine_bursts(t, [0.3, 0.5], [0.02, 0.03], [20.0, -15.0])
        c = np.array([1.0])
        y = _zoh_record(m, Tp, u, d) + 0.1 * np.random.default_rng(3).standard_normal(t.size)[:, None]
        settings = TWO_MASS_PMSE
    api = _pmse_observer(m, Tp, settings, c)
    dh, q, _ = _drake_samples(api, u, y)
    dh_ref, q_ref = _replay(m, Tp, u, y, settings, c)
    n = len(dh_ref)
    assert np.abs(dh[:n] - dh_ref).max() <= 1e-9 * np.abs(dh_ref).max()
    assert np.array_equal(np.log10(q[:n]).round(6), np.log10(q_ref).round(6))
    assert len(set(q_ref.round(-3).tolist())) >= 3, "the criterion switched between members"
    assert api.switch_count(api.CreateDefaultContext()) == 0


def test_drake_predicted_mse_state_is_the_whole_memory():
    """A cloned context resumes the run exactly (no hidden Python state); the costs port has
    one predicted error per member, inf until the noise window is full."""
    from pydrake.systems.analysis import Simulator
    m = two_mass_model()
    t = np.arange(0.0, 0.4, T)
    u = 5.0 * np.sin(2 * np.pi * 3.0 * t)
    y = _zoh_record(m, T, u, half_sine_bursts(t, [0.25], [0.02], [20.0])) \
        + 0.1 * np.random.default_rng(5).standard_normal(t.size)[:, None]
    api = _pmse_observer(m, T, TWO_MASS_PMSE, [1.0])
    K = len(api.q_values)
    sim = Simulator(api)
    ctx = sim.get_mutable_context()
    assert api.get_costs_output_port().size() == K
    assert np.all(np.isinf(api.get_costs_output_port().Eval(ctx)))
    half = 150
    _drake_samples(api, u[:half], y[:half], simulator=sim)
    J = api.get_costs_output_port().Eval(ctx)
    assert J.shape == (K,) and np.all(np.isfinite(J)) and np.all(J >= 0)
    saved = ctx.Clone()
    dh1, q1, _ = _drake_samples(api, u, y, start=half, simulator=sim)
    sim2 = Simulator(api, saved)
    dh2, q2, _ = _drake_samples(api, u, y, start=half, simulator=sim2)
    assert np.array_equal(dh1, dh2) and np.array_equal(q1, q2)
    assert api.switch_count(sim.get_context()) > 0 and api.redo_count(sim.get_context()) == 0


def test_predicted_mse_parameters_are_checked():
    from drake_pio.systems.advanced_observer import AdvancedPIObserver
    m = two_mass_model()
    base = dict(time_period=T, criterion="predicted_mse", q_initial=1e8, alpha=10 ** -0.5,
                beta=10 ** 0.5, q_range=(1e8, 10 ** 11.5), bandwidth=157.0,
                power_member_q=10 ** 9.5)
    api = AdvancedPIObserver(m.A, m.B, m.C, m.N, **base)     # mu not needed, C_h defaults to ones
    assert api.parameters.noise_member_q is None and api.bank.criterion.design.noise_member == 7
    from drake_pio.systems.advanced_predicted_mse import ContinuousPredictedMSEObserver
    cont = AdvancedPIObserver(m.A, m.B, m.C, m.N, **{**base, "time_period": 0.0,
                                                     "adaptation_period": T})
    assert isinstance(cont, ContinuousPredictedMSEObserver)
    assert cont.criterion.design.noise_member == 7
    with pytest.raises(ValueError, match="needs bandwidth"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, **{**base, "bandwidth": None})
    with pytest.raises(ValueError, match="not a member of the bank"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, **{**base, "power_member_q": 2e9})
    with pytest.raises(ValueError, match="one entry per measurement"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, **{**base, "noise_gains": [1.0, 2.0]})
    with pytest.raises(ValueError, match="noise_window"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, **{**base, "noise_window": 1})
    with pytest.raises(ValueError, match="apply to criterion 'predicted_mse' only"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, time_period=T, criterion="log", mu=1.0,
                           bandwidth=157.0)
    with pytest.raises(TypeError, match="mu"):
        AdvancedPIObserver(m.A, m.B, m.C, m.N, time_period=T, criterion="log")


def test_beam_claims_quote_the_study_for_the_predicted_mse_row():
    """The default scenario's claims: the predicted-MSE row is judged like every API row on
    this run, and its comparison with the best fixed q of a half-decade sweep is the replay
    study's recorded measurement of the run's realisation (continuous noisy: 0.984×, 14/15)."""
    from drake_pio.scenarios.base import ScenarioResult
    from drake_pio.scenarios.beam import PREDICTED_MSE_STUDY, claims
    from drake_pio.builders.beam import ApiObserverSettings
    from drake_pio.scenarios.beam import BeamScenario, claim_values
    rows = [{"observer": "PIO q=1e14", "d_rms_contact": 21.76},
            {"observer": "API predicted-MSE", "d_rms_contact": 20.75, "log10q_contact": 13.66,
             "log10q_free": 13.17, "log10q_max": 15.5}]
    cfg = BeamScenario(case="noisy", q_values=[1e14],
                       api=[ApiObserverSettings(label="API predicted-MSE", criterion="predicted_mse")])
    values = claim_values(cfg, rows)
    assert values["fixed/1e14/d_rms_contact"] == 21.76
    assert values["api/API predicted-MSE/criterion_predicted_mse"] == 1.0
    # the claims read the values, not the display strings: relabelled rows, no notes
    res = ScenarioResult(name="beam", metrics=[{"observer": "renamed", **r} for r in rows],
                         figures=[], data=[], notes=["wording changed"], values=values)
    out = claims(res)
    study = [c for c in out if "half-decade sweep" in c["claim"]]
    assert len(study) == 1 and "0.984x" in study[0]["measured"] and "14 of 15" in study[0]["measured"]
    assert study[0]["measured"] == PREDICTED_MSE_STUDY[("noisy", "continuous")][0]
    cfg.time_period = 1e-4                    # the discrete realisation quotes its own study
    res.values = claim_values(cfg, rows)
    study = [c for c in claims(res) if "half-decade sweep" in c["claim"]]
    assert study[0]["measured"] == PREDICTED_MSE_STUDY[("noisy", "discrete")][0]
    below = [c for c in out if "below every fixed-q" in c["claim"]]
    assert below and below[0]["verdict"] == "reproduced"
    cfg.case = "test_rig"
    res.values = claim_values(cfg, rows)
    assert not [c for c in claims(res) if "half-decade sweep" in c["claim"]]
    assert claims(ScenarioResult(name="beam", metrics=rows, figures=[], data=[])) == []


def test_two_mass_claims_read_values_and_say_when_the_api_loses():
    """The second plant's claims: each API row against the best of the run's fixed q, read
    from ``ScenarioResult.values``; a ratio above 1 is "not reproduced"; the predicted-MSE
    row also quotes the replay study (1.054x, 1/15 seeds: not better)."""
    from drake_pio.scenarios.base import ScenarioResult, load_scenario
    from drake_pio.scenarios.beam import claim_values
    from drake_pio.scenarios.sweeps import scenario_claims
    from drake_pio.scenarios.two_mass import PREDICTED_MSE_STUDY, claims
    _, cfg = load_scenario("two_mass_bursts")
    from drake_pio.builders.beam import q_label
    labels = [q_label(q) for q in cfg.q_values] + [a.label for a in cfg.api]
    assert len(labels) == 5
    rows = [{"observer": label, "rel_event": e, "quiet_rms": r}
            for label, e, r in zip(labels, (0.80, 0.715, 0.90, 0.85, 0.727), (3.0, 3.17, 2.9, 1.3, 2.2))]
    values = claim_values(cfg, rows, fixed_keys=("rel_event", "quiet_rms"),
                          api_keys=("rel_event", "quiet_rms"))
    values["noise_std"] = 0.1
    assert values["fixed/1e9/rel_event"] == 0.715
    out = claims(ScenarioResult(name="t", metrics=rows, values=values))
    by = {c["claim"].split(":")[0]: c for c in out if "half-decade" not in c["claim"]}
    assert by["API thesis"]["verdict"] == "not reproduced"
    pm = by["API predicted-MSE"]
    assert pm["verdict"] == "not reproduced" and "ratio 1.017" in pm["measured"]
    study = [c for c in out if "half-decade" in c["claim"]]
    assert len(study) == 1 and study[0]["measured"] == PREDICTED_MSE_STUDY["noisy"][0]
    assert study[0]["verdict"].startswith("not reproduced")
    values["api/API predicted-MSE/rel_event"] = 0.70
    out = claims(ScenarioResult(name="t", values=values))
    assert [c["verdict"] for c in out if c["claim"].startswith("API predicted-MSE: burst error at most")] \
        == ["reproduced"]
    assert scenario_claims("two_mass_bursts", ScenarioResult(name="t", values=values))
    assert claims(ScenarioResult(name="t", metrics=rows)) == []
