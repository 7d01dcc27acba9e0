"""The continuous Advanced PI-Observer in Drake primitives against the Python realisation.

``ContinuousAdvancedPIObserverNative`` (``implementation="drake"``) and
``ContinuousAdvancedPIObserver`` (``implementation="python"``, the factory's default) run the same equations (2.9),
costs (2.41) and rule (Fig. 2.3, one move per step); they must give the same q sequence and
the same estimates to round-off (docs/decisions/advanced-observer.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_pio.errors import NonFiniteError
from drake_pio.simulation import SimulatorSettings, run_simulation
from drake_pio.systems.advanced_native import ContinuousAdvancedPIObserverNative
from drake_pio.systems.advanced_observer import AdvancedPIObserver, ContinuousAdvancedPIObserver

from test_api_observer import A2, B2, C2, N2, _loop, dropout

# (criterion, mu, q_range, duration, tolerance on d̂ and x̂ relative to their largest value).
# Measured: thesis (q up to 1e5) 1.3e-15 of max |d̂| = 1.03; log (q up to 1e12, d̂ up to 17)
# 8e-11 of max |d̂|: the gains of high q amplify the round-off of the two arithmetics
# (Python: (A_e - L C_e) z + L y; here A_e z + L (y - C_e z)), the steps of the error-controlled
# integrator stay the same.
CASES = [("thesis", 1e12, (1.0, 1e20), 2.5, 1e-12), ("log", 1e8, (1.0, 1e12), 1.5, 1e-9)]


@pytest.mark.parametrize("criterion, mu, q_range, duration, tol", CASES)
def test_native_gives_the_python_q_sequence_and_estimates(criterion, mu, q_range, duration, tol):
    kw = dict(mu=mu, q_initial=1.0, q_range=q_range, adaptation_period=1e-3, criterion=criterion)
    py = AdvancedPIObserver(A2, B2, C2, N2, **kw)
    nat = AdvancedPIObserver(A2, B2, C2, N2, implementation="drake", **kw)
    assert type(py) is ContinuousAdvancedPIObserver, "the default keeps the non-finite-y policy"
    assert type(nat) is ContinuousAdvancedPIObserverNative
    lp, sp = _loop(py, duration=duration, log_period=1e-3, u_value=0.1)
    ln, sn = _loop(nat, duration=duration, log_period=1e-3, u_value=0.1)
    qp, qn = lp["design_parameter"][1][0], ln["design_parameter"][1][0]
    np.testing.assert_array_equal(qn, qp)
    assert nat.switch_count(sn.get_context()) == py.switch_count(sp.get_context()) >= 5
    assert sn.get_num_steps_taken() == sp.get_num_steps_taken()
    assert qp.max() >= 1e4, "q rises after the unknown-input step"
    for port in ("estimated_disturbance", "estimated_state"):
        a, b = lp[port][1], ln[port][1]
        np.testing.assert_allclose(b, a, rtol=0, atol=tol * np.abs(a).max(), err_msg=port)
    J = lp["costs"][1]
    np.testing.assert_allclose(ln["costs"][1], J, rtol=1e-9, atol=1e-12 * np.abs(J).max())


def test_native_without_known_input():
    """``B = None``: no ``observed_system_input`` port; the same run as the Python one."""
    kw = dict(mu=1e12, q_initial=1.0, q_range=(1.0, 1e12), adaptation_period=1e-3)
    logs = {}
    for impl in ("python", "drake"):
        api = AdvancedPIObserver(A2, None, C2, N2, implementation=impl, **kw)
        assert api.num_input_ports() == 1
        b = DiagramBuilder()
        plant = b.AddSystem(LinearSystem(A2, N2, C2, np.zeros((1, 1))))
        d = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            [0.0, 0.5, 3.0], np.array([[0.0, 1.0, 1.0]]))))
        b.Connect(d.get_output_port(), plant.get_input_port())
        b.AddSystem(api)
        b.Connect(plant.get_output_port(), api.get_observed_system_output_input_port())
        log = LogVectorOutput(api.get_estimated_disturbance_output_port(), b, 1e-2)
        qlog = LogVectorOutput(api.get_design_parameter_output_port(), b, 1e-2)
        sim = run_simulation(b.Build(), SimulatorSettings(duration=1.5, config=SimulatorConfig(
            integration_scheme="radau3", accuracy=1e-7, max_step_size=1e-3)))
        ctx = sim.get_context()
        logs[impl] = log.FindLog(ctx).data()[0], qlog.FindLog(ctx).data()[0]
    np.testing.assert_array_equal(logs["drake"][1], logs["python"][1])
    assert logs["python"][1].max() > 1.0
    np.testing.assert_allclose(logs["drake"][0], logs["python"][0], rtol=0, atol=1e-12)
    assert logs["python"][0][-1] == pytest.approx(1.0, abs=0.05)


def test_one_event_equals_the_python_event():
    """The rule's update on ``(ζ, I, c, I(t_{k-1}), r)`` is the Python ``_adapt`` on the members
    ``z = ζ - c`` and the step's integrals ``I - I(t_{k-1}) + r h``: same q, costs, switch, and
    every member re-seeded from the accepted estimate."""
    kw = dict(mu=1e8, q_initial=10.0, q_range=(1.0, 1e12), adaptation_period=1e-2)
    py = AdvancedPIObserver(A2, B2, C2, N2, implementation="python", **kw)
    nat = AdvancedPIObserver(A2, B2, C2, N2, implementation="drake", **kw)
    z = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.3, 0.9, 1.0, 1.1])
    step = np.array([5.0, 3.0, 1e-9])                 # the upper member (q_r = 100) is best
    c = np.array([3.0, -1.0, 0.5, 2.0, 7.0, -4.0, 0.25, 1.5, -2.0])
    start = np.array([4.0, 2.0, 1e-9])                # I(t_{k-1}), drained over the step
    for system in (py, nat):
        system.get_observed_system_input_input_port()
    # the Python event
    ctx = py.CreateDefaultContext()
    py.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    py.get_observed_system_output_input_port().FixValue(ctx, [1.0])
    ctx.SetTime(1e-2)
    ctx.SetContinuousState(np.concatenate([z, step]))
    state = ctx.Clone().get_mutable_state()
    py._adapt(ctx, state)
    z_new = state.get_continuous_state().get_vector().CopyToVector()[:9]
    d = state.get_discrete_state().get_vector(0).CopyToVector()
    np.testing.assert_array_equal(z_new, np.tile([0.9, 1.0, 1.1], 3))
    # the same event of the rule: ζ = z + c, I(t_k) = I(t_{k-1}) + step - r h with r h = I(t_{k-1})
    rule = nat.rule
    L, H = rule.layout, rule.held_layout
    ctx = nat.CreateDefaultContext()
    nat.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    nat.get_observed_system_output_input_port().FixValue(ctx, [1.0])
    ctx.SetTime(1e-2)
    nat.GetMutableSubsystemContext(nat.members, ctx).SetContinuousState(
        np.concatenate([z + c, step]))
    rc = nat.GetMutableSubsystemContext(rule, ctx)
    s0, held0 = rule.initial_state(np.zeros(3))[:2]
    s0[L.integrals] = start
    held0[H.negative_offsets][:9], held0[H.negative_drains] = -c, -start / 1e-2
    rc.SetDiscreteState(rule.group("rule"), s0)
    rc.SetDiscreteState(rule.group("held"), held0)
    ds = rc.get_discrete_state().Clone()
    rule._adapt(rc, ds)
    s, held = (ds.get_vector(rule.group(g)).CopyToVector() for g in ("rule", "held"))
    np.testing.assert_allclose(z + c + held[H.negative_offsets][:9], z_new, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(held[H.negative_offsets][9:], 0.0)
    np.testing.assert_array_equal(s[L.integrals], step)
    np.testing.assert_array_equal(held[H.negative_drains], -step / 1e-2)
    assert s[L.k][0] == d[py.layout.k][0] and s[L.switches][0] == d[py.layout.switches][0] == 1.0
    k = int(s[L.k][0])
    assert ds.get_vector(rule.group("design_parameter")).GetAtIndex(0) == nat.q_values[k] == 100.0
    G = held[H.gains].reshape(9, 3, order="F")         # blkdiag(L_{k_l}, L_{k_m}, L_{k_r})
    for i, kk in enumerate(nat.lattice.triple_of(k)):
        np.testing.assert_array_equal(G[3 * i:3 * i + 3, i:i + 1], nat.gain_grid.gains[kk].L)
    np.testing.assert_allclose(ds.get_vector(rule.group("costs")).CopyToVector(),
                               d[py.layout.costs], rtol=1e-12)


def test_set_initial_estimate_sets_every_member():
    nat = AdvancedPIObserver(A2, B2, C2, N2, mu=1.0, q_range=(1.0, 1e4), adaptation_period=1e-2,
                             initial_estimate=[0.5, 0.0, -1.0], implementation="drake")
    ctx = nat.CreateDefaultContext()
    np.testing.assert_array_equal(nat.get_estimated_disturbance_output_port().Eval(ctx), [-1.0])
    nat.GetMutableSubsystemContext(nat.members, ctx).SetContinuousState(np.full(12, 7.0))
    nat.set_initial_estimate(ctx, [1.0, 2.0, 3.0])
    rc = nat.GetSubsystemContext(nat.rule, ctx)
    held = rc.get_discrete_state(nat.rule.group("held")).get_value()
    zeta = nat.GetSubsystemContext(nat.members, ctx).get_continuous_state_vector().CopyToVector()
    np.testing.assert_array_equal(zeta + held[nat.rule.held_layout.negative_offsets],
                                  np.concatenate([np.tile([1.0, 2.0, 3.0], 3), np.zeros(3)]))
    np.testing.assert_array_equal(nat.get_estimated_state_output_port().Eval(ctx), [1.0, 2.0])
    assert nat.get_design_parameter_output_port().Eval(ctx)[0] == 1.0


def test_native_non_finite_measurement_stops_the_run():
    """Drake primitives cannot hold a NaN y: it reaches the members' state within the step and
    run_simulation's monitor names it (the Python realisation skips it instead)."""

    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e8, q_range=(1.0, 1e12), adaptation_period=1e-2,
                             implementation="drake")
    with pytest.raises(NonFiniteError, match="members"):
        _loop(api, duration=1.0, y_override=dropout(0.5, np.inf))


def test_beam_scenario_same_q_and_estimates():
    """The noisy beam (3 fixed PIOs + 3 API-Observers, radau3 fixed step 1e-4) over 0.04 s with
    each realisation: the same q sequences and switch counts, d̂ equal to round-off."""
    from drake_pio.builders.beam import make_beam_comparison_diagram
    from drake_pio.scenarios.base import load_scenario

    runs = {}
    for impl in ("python", "drake"):
        _, config = load_scenario("beam_noisy")
        config.simulator = dataclasses.replace(config.simulator, duration=0.04)
        config.api = [dataclasses.replace(a, implementation=impl) for a in config.api]
        built = make_beam_comparison_diagram(config)
        kinds = {type(built.observers[s.label]) for s in config.api}
        assert kinds == {ContinuousAdvancedPIObserver if impl == "python"
                         else ContinuousAdvancedPIObserverNative}
        sim = run_simulation(built.diagram, config.simulator)
        ctx = sim.get_context()
        runs[impl] = ({k: v.FindLog(ctx).data().copy() for k, v in built.loggers.items()},
                      {s.label: built.observers[s.label].switch_count(ctx) for s in config.api})
    (lp, sp), (ln, sn) = runs["python"], runs["drake"]
    assert sn == sp and sum(sp.values()) >= 1, sp
    for label in sp:
        np.testing.assert_array_equal(ln[f"{label}/q"], lp[f"{label}/q"])
        d_py, d_nat = lp[f"{label}/disturbance"], ln[f"{label}/disturbance"]
        # measured over 0.1 s: max |Δd̂| 6.2e-12 m/s² (1e-11 of max |d̂|)
        np.testing.assert_allclose(d_nat, d_py, rtol=0, atol=1e-9 * np.abs(d_py).max())


def test_default_skips_a_non_finite_measurement_in_a_users_own_simulator():
    """Why the factory's default is the Python realisation: in a plain ``Simulator`` on Drake's
    default error-controlled RK3, a NaN ``y`` from t = 0.5 s is skipped and counted, and the run
    ends.  (With ``implementation="drake"`` the same run does not return: the NaN derivative
    makes RK3's steps shrink for ever; measured, not run here.)"""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_pio.signals import add_piecewise_constant

    api = AdvancedPIObserver(A2, B2, C2, N2, mu=1e8, q_range=(1.0, 1e12), adaptation_period=1e-3)
    b = DiagramBuilder()
    b.AddSystem(api)
    b.Connect(b.AddSystem(ConstantVectorSource([0.1])).get_output_port(),
              api.get_observed_system_input_input_port())
    b.Connect(add_piecewise_constant(b, [0.0, 0.5], [[0.2, np.nan]], "y"),
              api.get_observed_system_output_input_port())
    sim = Simulator(b.Build())
    sim.Initialize()
    sim.AdvanceTo(1.0)
    ctx = api.GetMyContextFromRoot(sim.get_context())
    assert np.isfinite(api.get_estimated_disturbance_output_port().Eval(ctx)).all()
    assert api.get_rejected_measurements_output_port().Eval(ctx)[0] >= 400, "one per event"
