"""The continuous realisation of the predicted-MSE criterion (systems/advanced_predicted_mse.py)."""

import numpy as np
import pytest

from drake_pio.design import ObserverGainGrid, extended_model
from drake_pio.design.discrete import zoh
from drake_pio.design.predicted_mse import (noise_gain, sampled_difference_noise_gain,
                                            white_noise_gain)
from drake_pio.errors import NonFiniteError
from drake_pio.scenarios.api_replay import half_decade_grid
from drake_pio.systems.two_mass import half_sine_bursts, two_mass_model

H = 1e-3
TWO_MASS_PMSE = dict(q_min=1e8, q_max=10 ** 11.5, bandwidth=157.0, noise_member_q=10 ** 11.5,
                     power_member_q=10 ** 9.5, noise_window=101, power_time_constant=2e-3)


def _member(q, period=H):
    m = two_mass_model()
    em = extended_model(m.A, m.B, m.C, m.N)
    g = ObserverGainGrid(m.A, m.C, m.N, [q]).gains[0]
    F = em.A_e - g.L @ em.C_e
    A_d, L_d = zoh(F, g.L, period)
    return em, F, g.L, A_d, L_d


@pytest.mark.parametrize("q", [1e8, 10 ** 11.5])
def test_sampled_difference_gain_matches_monte_carlo(q):
    """κ of a continuous member read at the hold instants (the measurement still holding the
    last interval's noise), against 400 000 simulated instants of the sampled-data model; the
    discrete member's κ differs (the noise member's innovation is not (4.10)'s)."""
    from drake_pio.design.predicted_mse import difference_noise_gain
    em, F, L, A_d, L_d = _member(q)
    c = np.array([1.0])
    N = 400_000
    eta = np.random.default_rng(7).standard_normal(N)
    eps = np.zeros(em.A_e.shape[0])
    s = np.empty(N)
    for k in range(N):                      # ε(k) = A_d ε(k−1) + L_d c η(k);  s = η − C_e ε
        eps = A_d @ eps + L_d @ c * eta[k]
        s[k] = eta[k] - (em.C_e @ eps)[0]
    kappa = sampled_difference_noise_gain(A_d, L_d, em.C_e, c)
    assert np.var(np.diff(s[1000:])) == pytest.approx(kappa, rel=0.02)
    assert abs(difference_noise_gain(A_d, L_d, em.C_e, c) - kappa) > 0.1 * kappa


def test_white_noise_gain_is_the_slow_member_limit():
    """The continuous Lyapunov equation with the hold's density σ² T_n gives the exact
    sampled noise gain for a slow member, and not for a member with poles near 1/T_n."""
    c = np.array([1.0])
    em, F, L, A_d, L_d = _member(1e6, period=1e-4)
    exact = noise_gain(A_d, L_d, c, 4)
    assert white_noise_gain(F, L, c, 4, 1e-4) == pytest.approx(exact, rel=0.02)
    em, F, L, A_d, L_d = _member(1e14, period=1e-3)
    assert abs(white_noise_gain(F, L, c, 4, 1e-3) / noise_gain(A_d, L_d, c, 4) - 1) > 0.1


def _pmse(model, settings, **kw):
    from drake_pio.systems.advanced_observer import AdvancedPIObserver
    s = settings
    return AdvancedPIObserver(model.A, model.B, model.C, model.N, time_period=0.0,
                              adaptation_period=H, criterion="predicted_mse",
                              q_initial=s["q_min"], alpha=10 ** -0.5, beta=10 ** 0.5,
                              q_range=(s["q_min"], s["q_max"]), noise_gains=[1.0],
                              bandwidth=s["bandwidth"], noise_member_q=s["noise_member_q"],
                              power_member_q=s["power_member_q"], noise_window=s["noise_window"],
                              power_time_constant=s["power_time_constant"], **kw)


def _record(n=600, seed=3):
    m = two_mass_model()
    t = np.arange(n) * H
    u = 5.0 * np.sin(2 * np.pi * 3.0 * t)
    d = half_sine_bursts(t, [0.2, 0.4], [0.02, 0.03], [20.0, -15.0])
    Phi, Gam = zoh(m.A, np.hstack([m.B, m.N]), H)
    x = np.zeros(m.A.shape[0])
    y = np.empty((n, 1))
    for k in range(n):
        y[k] = m.C @ x
        x = Phi @ x + Gam @ np.array([u[k], d[k]])
    y += 0.1 * np.random.default_rng(seed).standard_normal((n, 1))
    return m, t, u, y


def _drake_run(api, t, u, y):
    """u, y held over [t_k, t_{k+1}) by Drake ZeroOrderHolds (as a RandomSource holds its
    samples), simulated with a tight error-controlled integrator; d̂ and q at every t_k."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
    from pydrake.trajectories import PiecewisePolynomial
    b = DiagramBuilder()
    b.AddSystem(api)
    for port, v in ((api.get_observed_system_input_input_port(), u),
                    (api.get_observed_system_output_input_port(), y)):
        tt = np.append(t, t[-1] + H)
        vv = np.vstack([np.reshape(v, (len(t), -1)), np.reshape(v, (len(t), -1))[-1:]])
        src = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(tt, vv.T)))
        zoh_ = b.AddSystem(ZeroOrderHold(H, vv.shape[1]))
        b.Connect(src.get_output_port(), zoh_.get_input_port())
        b.Connect(zoh_.get_output_port(), port)
    d = b.Build()
    sim = Simulator(d)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.get_mutable_integrator().set_maximum_step_size(H)
    ctx = sim.get_mutable_context()
    sub = api.GetMyContextFromRoot(ctx)
    dh, q = [], []
    for k in range(1, len(t)):
        sim.AdvanceTo(t[k])                 # the state at t_k, before the event at t_k
        dh.append(api.get_estimated_disturbance_output_port().Eval(sub)[0])
        q.append(api.get_design_parameter_output_port().Eval(sub)[0])
    return np.array(dh), np.array(q), sim, ctx


def test_continuous_predicted_mse_reproduces_the_replay():
    """The Drake Diagram (C++ bank + discrete selector) against the numpy replay of the same
    equations (scenarios/api_replay.py, members="continuous") on the same held samples:
    d̂ to 1e-6 of its range, the same selection at every instant, and the selection moves
    (the guard of measurement_policy="hold" is tested below)."""
    from drake_pio.scenarios.api_replay import ReplayBank, _predicted_mse_run
    m, t, u, y = _record()
    api = _pmse(m, TWO_MASS_PMSE, measurement_policy="trust")    # the bank alone, in C++
    dh, q, sim, ctx = _drake_run(api, t, u, y)
    s = dict(A=m.A, B=m.B, C=m.C, N=m.N, period=H, noise_gains=np.array([1.0]))
    bank = ReplayBank(s, half_decade_grid(8, 11.5))
    Z, E = bank.run(u.reshape(-1, 1), y)
    dh_ref, q_ref = _predicted_mse_run(bank, Z[:-1], E, s, TWO_MASS_PMSE, held=y,
                                       members="continuous")
    assert np.abs(dh - dh_ref[1:]).max() <= 1e-6 * np.abs(dh_ref).max()
    assert np.array_equal(np.log10(q).round(6), np.log10(q_ref[1:]).round(6))
    assert len(set(np.log10(q_ref).round(3).tolist())) >= 3, "the criterion switched"
    assert api.switch_count(ctx) == int((np.diff(q_ref[1:]) != 0).sum()) > 0
    assert api.redo_count(ctx) == 0
    J = api.get_costs_output_port().Eval(api.GetMyContextFromRoot(ctx))
    assert J.shape == (8,) and np.all(np.isfinite(J)) and np.all(J >= 0)


def test_factory_builds_the_diagram_and_its_state_is_the_whole_memory():
    """AdvancedPIObserver(time_period=0, criterion="predicted_mse") is the Diagram; a cloned
    context resumes the run exactly; set_initial_estimate restarts every member and the
    selector; the bank alone is a scalar-convertible C++ LinearSystem."""
    from pydrake.systems.analysis import Simulator
    from drake_pio.systems.advanced_predicted_mse import ContinuousPredictedMSEObserver
    m = two_mass_model()
    api = _pmse(m, TWO_MASS_PMSE)
    assert isinstance(api, ContinuousPredictedMSEObserver)
    assert api.parameters.time_period == 0.0 and len(api.q_values) == 8
    assert api.bank.ToAutoDiffXd() is not None
    sim = Simulator(api)
    ctx = sim.get_mutable_context()
    assert np.all(np.isinf(api.get_costs_output_port().Eval(ctx)))

    def fixed_step(s_):                  # no step-size history outside the context
        s_.get_mutable_integrator().set_fixed_step_mode(True)
        s_.get_mutable_integrator().set_maximum_step_size(H / 4)
    fixed_step(sim)
    api.get_observed_system_input_input_port().FixValue(ctx, [1.0])
    rng = np.random.default_rng(0)
    for k in range(150):
        api.get_observed_system_output_input_port().FixValue(ctx, [0.1 * rng.standard_normal()])
        sim.AdvanceTo((k + 1) * H)
    saved = ctx.Clone()
    sim2 = Simulator(api, saved)
    fixed_step(sim2)
    outs = []
    for s_ in (sim, sim2):
        c = s_.get_mutable_context()
        rng = np.random.default_rng(1)
        for k in range(150, 200):
            y = 0.1 * rng.standard_normal() + (5.0 if k >= 170 else 0.0)   # a force step
            api.get_observed_system_output_input_port().FixValue(c, [y])
            s_.AdvanceTo((k + 1) * H)
        outs.append((api.get_estimated_state_output_port().Eval(c).copy(),
                     api.get_design_parameter_output_port().Eval(c).copy(), api.switch_count(c)))
    assert np.array_equal(outs[0][0], outs[1][0]) and outs[0][1] == outs[1][1]
    assert outs[0][2] == outs[1][2] > 0
    api.set_initial_estimate(ctx, np.arange(5.0))
    assert np.array_equal(api.get_estimated_disturbance_output_port().Eval(ctx), [4.0])
    assert api.switch_count(ctx) == 0 and api.get_design_parameter_output_port().Eval(ctx)[0] == 1e8


def test_continuous_predicted_mse_refuses_bad_input_clearly():
    from drake_pio.systems.advanced_observer import ContinuousAdvancedPIObserver
    from pydrake.systems.analysis import Simulator
    m = two_mass_model()
    with pytest.raises(ValueError, match="adaptation_period must be given"):
        _pmse(m, TWO_MASS_PMSE, **{}).__class__(m.A, m.B, m.C, m.N, q_initial=1e8,
                                                 q_range=(1e8, 1e10), bandwidth=100.0,
                                                 power_member_q=1e9)
    with pytest.raises(ValueError, match="realised by ContinuousPredictedMSEObserver"):
        ContinuousAdvancedPIObserver(m.A, m.B, m.C, m.N, criterion="predicted_mse",
                                     adaptation_period=H, bandwidth=1.0, power_member_q=1.0)
    with pytest.raises(ValueError, match="not a member of the bank"):
        _pmse(m, {**TWO_MASS_PMSE, "power_member_q": 2e9})
    with pytest.raises(ValueError, match="measurement_policy"):
        _pmse(m, TWO_MASS_PMSE, measurement_policy="ignore")
    api = _pmse(m, TWO_MASS_PMSE, name="cont_pmse")
    with pytest.raises(RuntimeError, match="does not support scalar conversion"):
        api.ToAutoDiffXd()
    sim = Simulator(api)
    ctx = sim.get_mutable_context()
    api.get_observed_system_input_input_port().FixValue(ctx, [np.nan])
    api.get_observed_system_output_input_port().FixValue(ctx, [0.0])
    with pytest.raises(NonFiniteError, match="known input is not finite"):
        sim.AdvanceTo(3 * H)


def test_non_finite_measurements_are_held_and_counted():
    """A NaN y: every member follows its model prediction (its correction skipped), each
    event with a NaN y is counted and feeds nothing; finite y again corrects."""
    from pydrake.systems.analysis import Simulator
    m = two_mass_model()
    api = _pmse(m, TWO_MASS_PMSE)
    sim = Simulator(api)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    ctx = sim.get_mutable_context()
    api.set_initial_estimate(ctx, [0.1, 0.0, 0.0, 0.0, 0.0])
    api.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    api.get_observed_system_output_input_port().FixValue(ctx, [np.nan])
    sim.AdvanceTo(10 * H + H / 2)
    assert api.get_rejected_measurements_output_port().Eval(ctx)[0] == 10
    x_bank = api.GetSubsystemContext(api.bank, ctx).get_continuous_state_vector().CopyToVector()
    # the prediction of the extended model alone: z(t) = exp(A_e t) z0, for every member
    from scipy.linalg import expm
    em = api.model
    z = expm(em.A_e * sim.get_context().get_time()) @ np.array([0.1, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(x_bank.reshape(8, 5), np.tile(z, (8, 1)), atol=1e-6)
    api.get_observed_system_output_input_port().FixValue(ctx, [0.0])
    sim.AdvanceTo(20 * H + H / 2)
    assert api.get_rejected_measurements_output_port().Eval(ctx)[0] == 10
    assert np.all(np.isfinite(api.get_estimated_state_output_port().Eval(ctx)))
