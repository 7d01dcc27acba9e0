"""PI-Observers built from a Drake System: the nonlinear model, ports, design, the four plants."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator, SimulatorConfig
from pydrake.systems.estimators import SteadyStateKalmanFilter
from pydrake.systems.framework import DiagramBuilder, LeafSystem

import drake_pio as dp
from drake_pio.builders.own_plant import (CASES, cart_pole_plant, make_observer_comparison_diagram,
                                         standard_observers)
from drake_pio.systems.from_system import ExtendedPlant, NonlinearPIObserver
from drake_pio.systems.observers import PIObserver

from conftest import port_block


def _pendulum():
    return CASES["pendulum"].make_plant()


def _kwargs(case):
    return dict(input_port=case.input_port, disturbance_port=case.disturbance_port,
                output_port=case.output_port, C=case.C)


def _port_block(cls):
    """(input ports, output ports) of ``cls``'s port block, ``(optional)`` markers dropped."""
    block = port_block(cls)
    return block["input_ports"], block["output_ports"]


@pytest.mark.parametrize("time_period", [0.0, 1e-3])
def test_ports_match_the_docstring_port_block_and_estimates_have_no_feedthrough(time_period):
    plant = _pendulum()
    obs = dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e6,
                                     C=[[1.0, 0.0]], time_period=time_period)
    ins, outs = _port_block(NonlinearPIObserver)
    assert [obs.get_input_port(i).get_name() for i in range(obs.num_input_ports())] == ins
    assert [obs.get_output_port(i).get_name() for i in range(obs.num_output_ports())] == outs
    assert obs.get_estimated_state_output_port().size() == 2, "pendulum: θ, θ'"
    assert obs.get_estimated_disturbance_output_port().size() == 1, "one unknown torque"
    assert obs.get_estimated_output_output_port().size() == 1, "θ measured"
    for o in range(obs.num_output_ports()):
        for i in range(obs.num_input_ports()):
            assert not obs.HasDirectFeedthrough(i, o) or outs[o] == "measurement_valid"


def test_two_default_observers_in_one_builder_build_with_unique_names():
    plant = _pendulum()
    ctx = plant.CreateDefaultContext()
    b = DiagramBuilder()
    a = b.AddSystem(dp.pi_observer_from_system(plant, ctx, q=1e4, C=[[1.0, 0.0]]))
    c = b.AddSystem(dp.pi_observer_from_system(plant, ctx, q=1e4, C=[[1.0, 0.0]]))
    assert a.get_name() != c.get_name()
    b.Build()


@pytest.mark.parametrize("implementation", ["drake", "python"])
def test_pendulum_derivative_is_the_nonlinear_model_plus_output_injection(implementation):
    """ż = [(u + d̂ − b θ̂' − m g l sin θ̂)/(m l²); θ̂'; 0] + L (y − θ̂), (2.9) on the true model."""
    plant = _pendulum()
    obs = dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e6,
                                     C=[[1.0, 0.0]], implementation=implementation)
    plant_ctx = plant.CreateDefaultContext()
    prm = plant.get_parameters(plant_ctx)
    m, l, b, g = prm.mass(), prm.length(), prm.damping(), prm.gravity()
    ctx = obs.CreateDefaultContext()
    z = np.array([0.9, -0.4, 0.25])
    u, y = 0.1, 0.8
    obs.set_initial_estimate(ctx, z)
    obs.get_observed_system_input_input_port().FixValue(ctx, [u])
    obs.get_observed_system_output_input_port().FixValue(ctx, [y])
    f = np.array([z[1], (u + z[2] - b * z[1] - m * g * l * np.sin(z[0])) / (m * l * l), 0.0])
    L = dp.pi_observer_gain(obs.model.A, obs.model.C, obs.model.N, 1e6).L
    np.testing.assert_allclose(obs.EvalTimeDerivatives(ctx).CopyToVector(),
                               f + L[:, 0] * (y - z[0]), rtol=1e-12)
    np.testing.assert_allclose(obs.get_estimated_output_output_port().Eval(ctx), [z[0]])
    np.testing.assert_allclose(obs.get_estimated_disturbance_output_port().Eval(ctx), [z[2]])


def test_a_nan_measurement_is_held_at_the_model_prediction():
    plant = _pendulum()
    obs = dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e6, C=[[1.0, 0.0]])
    ctx = obs.CreateDefaultContext()
    obs.set_initial_estimate(ctx, [0.3, 0.1, 0.0])
    obs.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    obs.get_observed_system_output_input_port().FixValue(ctx, [0.3])
    exact = obs.EvalTimeDerivatives(ctx).CopyToVector()
    obs.get_observed_system_output_input_port().FixValue(ctx, [np.nan])
    np.testing.assert_allclose(obs.EvalTimeDerivatives(ctx).CopyToVector(), exact, atol=1e-15)
    assert obs.GetOutputPort("measurement_valid").Eval(ctx)[0] == 0.0


def test_gain_is_drakes_steady_state_kalman_gain_of_the_extended_model():
    case = CASES["cart_pole"]
    plant = case.make_plant()
    ctx = plant.CreateDefaultContext()
    ext = ExtendedPlant(plant, ctx, **_kwargs(case))
    q = 1e8
    drake = SteadyStateKalmanFilter(ext.diagram, ext.context,
                                    np.diag(np.r_[np.ones(ext.n), q * np.ones(ext.r)]),
                                    np.eye(ext.m))
    ours = dp.pi_observer_from_system(plant, ctx, q=q, **_kwargs(case))
    assert ext.r == 2 and ext.m == 2, "generalized force on x and θ; x and θ measured"
    # Drake's LuenbergerObserver shows no gain accessor: compare the derivatives it gives.
    dctx, octx = drake.CreateDefaultContext(), ours.CreateDefaultContext()
    z = np.array([0.1, 0.7, -0.2, 0.3, 0.05, -0.02])
    y, u = np.array([0.12, 0.65]), np.array([0.4])
    dctx.SetContinuousState(z)
    drake.get_input_port(0).FixValue(dctx, y)
    drake.get_input_port(1).FixValue(dctx, u)
    ours.set_initial_estimate(octx, z)
    ours.get_observed_system_output_input_port().FixValue(octx, y)
    ours.get_observed_system_input_input_port().FixValue(octx, u)
    np.testing.assert_allclose(ours.EvalTimeDerivatives(octx).CopyToVector(),
                               drake.EvalTimeDerivatives(dctx).CopyToVector(), rtol=1e-6)


def _nonlinear_pi_observer(case, q, **kw):
    def make(plant, ctx):
        return dp.pi_observer_from_system(plant, ctx, q=q, Q_x=case.state_weight *
                                          np.eye(ctx.num_continuous_states()),
                                          **_kwargs(case), **kw)
    return make


def _run(case, observers):
    built = make_observer_comparison_diagram(case, observers)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.set_initial_conditions(ctx)
    sim.AdvanceTo(case.duration)
    return built.errors(ctx, case.transient)


@pytest.mark.parametrize("name", ["pendulum", "acrobot", "cart_pole", "duffing"])
def test_nonlinear_pi_observer_estimates_the_unknown_input_itself(name):
    """d̂ − d <= 1e-6 after the transient; the linearised PI-Observer's d̂ carries the
    linearisation error (a lumped uncertainty), printed beside."""
    case = CASES[name]
    observers = standard_observers(case, q=1e8)
    err = _run(case, {"nonlinear": observers["nonlinear_pio"],
                      "linearised": observers["linearised_pio"]})
    nl, lin = err["nonlinear"], err["linearised"]
    print(f"{name}: max|d̂ − d| over t >= {case.transient} s: nonlinear {nl['d']:.3g}, "
          f"linearised {lin['d']:.3g} (rms {lin['rms_d']:.3g})")
    assert nl["d"] <= 1e-6, f"{name}: nonlinear PI-Observer d̂ error {nl['d']:.3g}"
    assert np.all(nl["x"] <= 1e-5), f"{name}: state error {nl['x']}"
    assert lin["d"] > 1e3 * nl["d"], "the linearised observer's d̂ absorbs the model error"


def test_python_and_drake_cores_and_drakes_kalman_filter_give_one_trajectory():
    case = CASES["pendulum"]
    err = _run(case, {"drake": _nonlinear_pi_observer(case, 1e8, implementation="drake"),
                      "python": _nonlinear_pi_observer(case, 1e8, implementation="python"),
                      "sskf": standard_observers(case, q=1e8)["drake_sskf"]})
    for label in ("python", "sskf"):
        assert abs(err[label]["d"] - err["drake"]["d"]) <= 1e-9


def test_discrete_observer_update_is_the_integrated_model_plus_predictor_gain():
    plant = _pendulum()
    ctx = plant.CreateDefaultContext()
    T = 1e-3
    obs = dp.pi_observer_from_system(plant, ctx, q=1e8, C=[[1.0, 0.0]], time_period=T)
    assert obs.implementation == "python"
    _, K = dp.discrete_pi_observer(obs.model.A, obs.model.B, obs.model.C, obs.model.N, 1e8, T)
    np.testing.assert_allclose(obs.L, K)
    octx = obs.CreateDefaultContext()
    z = np.array([0.5, 0.2, 0.1])
    obs.set_initial_estimate(octx, z)
    obs.get_observed_system_input_input_port().FixValue(octx, [0.0])
    obs.get_observed_system_output_input_port().FixValue(octx, [0.52])
    nxt = obs.EvalUniquePeriodicDiscreteUpdate(octx).value()
    # the model over one period, from a fine simulation of the extended plant
    ext = ExtendedPlant(plant, ctx, C=[[1.0, 0.0]])
    sim = Simulator(ext.diagram)
    sim.get_mutable_context().SetContinuousState(z)
    ext.diagram.get_input_port(0).FixValue(sim.get_mutable_context(), [0.0])
    sim.get_mutable_context().SetAccuracy(1e-10)
    sim.AdvanceTo(T)
    flow = sim.get_context().get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(nxt, flow + K[:, 0] * (0.52 - z[0]), atol=1e-8)


def test_discrete_nonlinear_observer_converges_on_the_pendulum():
    case = CASES["pendulum"]
    err = _run(case, {"discrete": _nonlinear_pi_observer(case, 1e8, time_period=1e-3),
                      "linear": standard_observers(case, q=1e8)["linearised_pio"]})
    print(f"discrete 1 ms: max|d̂ − d| = {err['discrete']['d']:.3g}")
    # u = 0.2 sin(2π 0.2 t) changes within a sample; the held input bounds the accuracy.
    assert err["discrete"]["d"] < 1e-2 * err["linear"]["d"]


def test_multibody_plant_needs_a_named_output_port():
    plant = cart_pole_plant()
    with pytest.raises(ValueError, match="vector output ports .* name the output_port"):
        dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e4,
                                   input_port="actuation")


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(input_port="torque"), ValueError, "has no input port 'torque'; its input ports are"),
    (dict(input_port=3), ValueError, r"must be in \[0, 1\), got 3"),
    (dict(input_port=1.5), TypeError, "input_port must be a port name"),
    (dict(output_port="y"), ValueError, "has no output port 'y'"),
    (dict(C=[[1.0, 0.0, 0.0]]), ValueError, "C must have 2 columns"),
    (dict(V=[[0.0, 1.0]]), ValueError, r"V must have 1 columns \(unknown inputs\), got \(1, 2\)"),
    (dict(time_period=-1.0), ValueError, "time_period must be in"),
    (dict(time_period=1e-3, implementation="drake"), ValueError, "continuous only"),
    (dict(implementation="cpp"), ValueError, "implementation must be one of"),
    (dict(measurment_policy="hold"), TypeError, "unexpected keyword argument"),
    (dict(input_port=0, disturbance_port=0), ValueError, "same port"),
])
def test_bad_arguments_raise_clear_errors(kwargs, error, match):
    plant = _pendulum()
    kw = dict(q=1e4, C=[[1.0, 0.0]])
    kw.update(kwargs)
    with pytest.raises(error, match=match):
        dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), **kw)


def test_abstract_ports_and_unclonable_systems_are_refused_clearly():
    plant = cart_pole_plant()
    with pytest.raises(ValueError, match="'geometry_query' .* is abstract"):
        dp.pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e4,
                                   input_port="geometry_query", output_port="state")

    class Plain(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareContinuousState(1)
            self.DeclareVectorInputPort("u", 1)
            self.DeclareVectorOutputPort("y", 1, lambda c, o: o.SetFromVector(
                c.get_continuous_state_vector().CopyToVector()))

        def DoCalcTimeDerivatives(self, context, derivatives):
            derivatives.get_mutable_vector().SetFromVector(
                self.get_input_port(0).Eval(context))

    plain = Plain()
    with pytest.raises(TypeError, match="cannot be cloned"):
        dp.pi_observer_from_system(plain, plain.CreateDefaultContext(), q=1e4)


# --- design: the Kalman reading of (2.21), general disturbance models, the ESO ---

def _pendulum_linearisation():
    plant = _pendulum()
    return ExtendedPlant(plant, plant.CreateDefaultContext(), C=[[1.0, 0.0]]).linearization()


@pytest.mark.parametrize("q, rtol", [(1e2, 1e-13), (1e6, 1e-12), (1e10, 1e-10), (1e14, 5e-8)])
def test_pi_observer_gain_is_drakes_steady_state_kalman_gain(q, rtol):
    """W = diag(Q_x, q I), V = R (docstring of pi_observer_gain); the tolerance is the accuracy
    of Drake's solver, which degrades with q (its last success is at 1e14)."""
    m = _pendulum_linearisation()
    Qx, R = np.diag([2.0, 0.5]), np.array([[0.3]])
    ours = dp.pi_observer_gain(m.A, m.C, m.N, q, Q_x=Qx, R=R).L
    W = np.zeros((3, 3))
    W[:2, :2], W[2, 2] = Qx, q
    drake = SteadyStateKalmanFilter(m.A_e, m.C_e, W, R)
    np.testing.assert_allclose(ours, drake, rtol=rtol)


def test_drakes_kalman_solver_fails_where_the_design_still_verifies():
    m = _pendulum_linearisation()
    with pytest.raises(RuntimeError, match="not detectable"):
        SteadyStateKalmanFilter(m.A_e, m.C_e, np.diag([1.0, 1.0, 1e20]), np.eye(1))
    g = dp.pi_observer_gain(m.A, m.C, m.N, 1e30)
    assert g.identity_error <= 1e-9 and g.max_real_pole < 0


HARMONIC_OMEGA = 3.0
HARMONIC_V = np.array([[0.0, 1.0], [-HARMONIC_OMEGA ** 2, 0.0]])


def test_a_harmonic_disturbance_with_more_states_than_measurements_is_accepted():
    A, C = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[1.0, 0.0]])
    N = np.array([[0.0, 0.0], [1.0, 0.0]])
    model = dp.check_pi_observability(A, C, N, V=HARMONIC_V)
    assert (model.r, model.m) == (2, 1)
    with pytest.raises(dp.ObservabilityError, match=r"model \(V = 0\), r = 2 unknown inputs"):
        dp.check_pi_observability(A, C, N)
    with pytest.raises(dp.ObservabilityError, match=r"mode λ = 0 \(on x1"):
        dp.check_pi_observability(A, [[0.0, 1.0]], N, V=HARMONIC_V)


@pytest.mark.parametrize("tol, error", [(float("nan"), ValueError), (0.0, ValueError),
                                        (2.0, ValueError), ("1e-9", TypeError)])
def test_check_pi_observability_tolerance_is_validated(tol, error):
    with pytest.raises(error, match="tol must be"):
        dp.check_pi_observability([[0.0]], [[1.0]], [[1.0]], tol=tol)


def test_harmonic_disturbance_is_designed_and_estimated_to_1e_6():
    """ẍ = u + d, d = 0.7 sin(3 t + 0.4): V = [[0, 1], [−ω², 0]], d = first disturbance state."""
    from pydrake.systems.primitives import LinearSystem, Sine
    A, B, C = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    N = np.array([[0.0, 0.0], [1.0, 0.0]])
    gain = dp.pi_observer_gain(A, C, N, 1e8, V=HARMONIC_V)
    b = DiagramBuilder()
    plant = b.AddSystem(LinearSystem(A, np.hstack([B, B]), np.eye(2), np.zeros((2, 2))))
    from pydrake.systems.primitives import Multiplexer
    mux = b.AddSystem(Multiplexer([1, 1]))
    u = b.AddSystem(Sine([0.2], [1.0], [0.0]))
    d = b.AddSystem(Sine([0.7], [HARMONIC_OMEGA], [0.4]))
    b.Connect(u.get_output_port(0), mux.get_input_port(0))
    b.Connect(d.get_output_port(0), mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port(0))
    obs = b.AddSystem(PIObserver(A, B, C, N, gain.L, V=HARMONIC_V))
    from pydrake.systems.primitives import MatrixGain, LogVectorOutput
    meas = b.AddSystem(MatrixGain(C))
    b.Connect(plant.get_output_port(0), meas.get_input_port(0))
    b.Connect(meas.get_output_port(0), obs.get_observed_system_output_input_port())
    b.Connect(u.get_output_port(0), obs.get_observed_system_input_input_port())
    log_d = LogVectorOutput(obs.get_estimated_disturbance_output_port(), b, 1e-2)
    diagram = b.Build()
    # the slowest observer mode is -1 rad/s for every q (it is the disturbance channel's
    # zero, printed by g.observer_poles): the transient lasts ~15 s.  RK3 at accuracy 1e-10
    # leaves a 1.7e-6 floor on d̂; RK5 does not.
    assert -1.01 < gain.observer_poles.real.max() < -0.99
    from drake_pio.simulation import SimulatorSettings, run_simulation
    sim = run_simulation(diagram, SimulatorSettings(duration=20.0, config=SimulatorConfig(
                                                        integration_scheme="runge_kutta5", accuracy=1e-10, max_step_size=1e-2)))
    log = log_d.FindLog(sim.get_context())
    t, dhat = log.sample_times(), log.data()[0]
    keep = t >= 15.0
    err = np.abs(dhat[keep] - 0.7 * np.sin(HARMONIC_OMEGA * t[keep] + 0.4)).max()
    assert err <= 1e-6, f"harmonic d̂ error {err:.3g}"


def test_eso_gain_places_every_pole_at_minus_the_bandwidth():
    A, C, N = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[0.0], [1.0]])
    L = dp.eso_gain(A, C, N, 50.0)
    np.testing.assert_allclose(L.ravel(), [150.0, 7500.0, 125000.0], rtol=1e-12)
    model = dp.extended_model(A, np.zeros((2, 0)), C, N, HARMONIC_V[:1, :1] * 0)
    poly = np.poly(model.A_e - L @ model.C_e)
    np.testing.assert_allclose(poly, np.poly([-50.0] * 3), rtol=1e-9)
    Lh = dp.eso_gain(A, C, np.array([[0.0, 0.0], [1.0, 0.0]]), 20.0, V=HARMONIC_V)
    Ae = dp.extended_model(A, None, C, np.array([[0.0, 0.0], [1.0, 0.0]]), HARMONIC_V).A_e
    np.testing.assert_allclose(np.poly(Ae - Lh @ np.hstack([C, np.zeros((1, 2))])),
                               np.poly([-20.0] * 4), rtol=1e-8)


@pytest.mark.parametrize("bandwidth, C, error, match", [
    (0.0, [[1.0, 0.0]], ValueError, "bandwidth must be in"),
    (float("nan"), [[1.0, 0.0]], ValueError, "bandwidth must be in"),
    (10.0, np.eye(2), ValueError, "through one measurement; C has m = 2 rows"),
])
def test_eso_gain_bad_input(bandwidth, C, error, match):
    with pytest.raises(error, match=match):
        dp.eso_gain([[0.0, 1.0], [0.0, 0.0]], C, [[0.0], [1.0]], bandwidth)


# --- the examples, plotting off ---

@pytest.mark.parametrize("name", ["pendulum", "acrobot", "cart_pole"])
def test_own_plant_example_runs_and_prints_the_errors(name, capsys, monkeypatch):
    import runpy
    import sys
    from pathlib import Path
    script = Path(__file__).parents[1] / "examples" / f"own_plant_{name}.py"
    monkeypatch.setattr(sys, "argv", [str(script)])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    for label in ("nonlinear_pio", "linearised_pio", "drake_sskf"):
        assert label in out
    assert "saved" not in out, "no figure without --out"


# --- the Advanced PI-Observer on the plant's own model ---

def _api_factory(case, **kw):
    def make(plant, ctx):
        return dp.advanced_pi_observer_from_system(
            plant, ctx, mu=1e6, Q_x=case.state_weight * np.eye(ctx.num_continuous_states()),
            **_kwargs(case), **kw)
    return make


def test_advanced_observer_ports_match_the_docstring_port_block():
    from drake_pio.systems.advanced_from_system import NonlinearAdvancedPIObserver
    plant = _pendulum()
    for T in (0.0, 1e-3):
        obs = dp.advanced_pi_observer_from_system(plant, plant.CreateDefaultContext(), mu=1e6,
                                                  C=[[1.0, 0.0]], adaptation_period=0.05,
                                                  q_initial=1e4, q_range=(1e2, 1e6),
                                                  time_period=T)
        ins, outs = _port_block(NonlinearAdvancedPIObserver)
        assert [obs.get_input_port(i).get_name() for i in range(obs.num_input_ports())] == ins
        assert [obs.get_output_port(i).get_name() for i in range(obs.num_output_ports())] == outs
        for o in range(obs.num_output_ports()):
            for i in range(obs.num_input_ports()):
                assert not obs.HasDirectFeedthrough(i, o)


@pytest.mark.parametrize("time_period", [0.0, 1e-3])
def test_advanced_observer_with_one_lattice_point_is_the_nonlinear_pi_observer(time_period):
    case = CASES["pendulum"]
    err = _run(case, {
        "api": _api_factory(case, q_initial=1e8, q_range=(1e8, 1e8), adaptation_period=0.05,
                            time_period=time_period),
        "fixed": _nonlinear_pi_observer(case, 1e8, time_period=time_period)})
    assert abs(err["api"]["d"] - err["fixed"]["d"]) <= 1e-9
    np.testing.assert_allclose(err["api"]["x"], err["fixed"]["x"], atol=1e-9)


@pytest.mark.parametrize("name", ["pendulum", "cart_pole"])
def test_advanced_observer_adapts_q_and_estimates_on_the_nonlinear_model(name):
    """With the plant's own model the output error is small at every q, so the cost (2.41)
    drives q to its lower bound (the thesis cost's known behaviour); d̂ stays estimated."""
    case = CASES[name]
    built = make_observer_comparison_diagram(case, {"api": _api_factory(
        case, q_initial=1e8, q_range=(1e2, 1e16), adaptation_period=0.05, criterion="log")})
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.set_initial_conditions(ctx)
    sim.AdvanceTo(case.duration)
    api = built.observers["api"]
    q_end = api.get_design_parameter_output_port().Eval(api.GetMyContextFromRoot(ctx))[0]
    err = built.errors(ctx, case.transient)["api"]
    print(f"{name}: API q(end) = {q_end:g}, max|d̂ − d| = {err['d']:.3g}")
    assert q_end == 1e2
    assert err["d"] < 0.1 * np.abs(case.disturbance).max(), "d̂ within 10 % of d at q = 1e2"


def test_advanced_observer_bad_arguments():
    plant = _pendulum()
    ctx = plant.CreateDefaultContext()
    with pytest.raises(ValueError, match="criterion='innovation'"):
        dp.advanced_pi_observer_from_system(plant, ctx, mu=1.0, C=[[1.0, 0.0]],
                                            adaptation_period=0.1, criterion="innovation")
    with pytest.raises(TypeError, match="unexpected keyword"):
        dp.advanced_pi_observer_from_system(plant, ctx, mu=1.0, C=[[1.0, 0.0]],
                                            adaptation_period=0.1, max_redos=3)
    with pytest.raises((TypeError, ValueError), match="mu"):
        dp.advanced_pi_observer_from_system(plant, ctx, mu=-1.0, C=[[1.0, 0.0]],
                                            adaptation_period=0.1)
