"""PIObserver / LuenbergerObserver: ports, dynamics against numpy, closed loops, faults, bad inputs."""


import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer

import drake_pio as dp
from drake_pio.signals import add_piecewise_constant, add_sine, add_sum
from drake_pio.simulation import SimulatorSettings, add_logger, log_arrays, run_simulation
from drake_pio.systems.observers import LuenbergerObserver, PIObserver, make_pi_observer_from_q
from conftest import port_block
from models import integrator_chain

# A lightly damped oscillator with a known input and an unknown force of the same channel.
A = np.array([[0.0, 1.0], [-4.0, -0.4]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
N = B.copy()


def _port_block(cls):
    block = port_block(cls)
    return block["input_ports"], block["output_ports"]


@pytest.mark.parametrize("implementation", ["drake", "python"])
@pytest.mark.parametrize("time_period", [0.0, 1e-3])
def test_ports_match_the_docstring_port_block(implementation, time_period):
    obs = make_pi_observer_from_q(A, B, C, N, 1e4, time_period, implementation=implementation)
    ins, outs = _port_block(PIObserver)
    assert [obs.get_input_port(i).get_name() for i in range(obs.num_input_ports())] == ins
    assert [obs.get_output_port(i).get_name() for i in range(obs.num_output_ports())] == outs
    assert obs.get_estimated_state_output_port().size() == 2
    assert obs.get_estimated_disturbance_output_port().size() == 1
    assert obs.get_estimated_output_output_port().size() == 1
    for o in range(obs.num_output_ports()):
        for i in range(obs.num_input_ports()):
            feed = obs.HasDirectFeedthrough(i, o)
            assert not feed or outs[o] == "measurement_valid", "estimates have no feedthrough"
    lue = LuenbergerObserver(A, B, C, dp.luenberger_gain_place(A, C, [-5, -6]), time_period)
    ins, outs = _port_block(LuenbergerObserver)
    assert [lue.get_output_port(i).get_name() for i in range(lue.num_output_ports())] == outs


def test_no_known_input_means_no_input_port():
    obs = PIObserver(A, np.zeros((2, 0)), C, N, dp.pi_observer_gain(A, C, N, 10.0).L)
    assert obs.num_input_ports() == 1
    with pytest.raises(RuntimeError, match="no observed_system_input input port"):
        obs.get_observed_system_input_input_port()


@pytest.mark.parametrize("implementation", ["drake", "python"])
def test_continuous_dynamics_against_numpy(implementation):
    gain = dp.pi_observer_gain(A, C, N, 1e6)
    model = dp.extended_model(A, B, C, N)
    obs = PIObserver(A, B, C, N, gain.L, implementation=implementation)
    ctx = obs.CreateDefaultContext()
    z = np.array([0.3, -0.2, 1.5]); u = np.array([0.7]); y = np.array([0.25])
    obs.set_initial_estimate(ctx, z)
    obs.get_observed_system_input_input_port().FixValue(ctx, u)
    obs.get_observed_system_output_input_port().FixValue(ctx, y)
    expected = model.A_e @ z + model.B_e @ u + gain.L @ (y - model.C_e @ z)
    np.testing.assert_allclose(obs.EvalTimeDerivatives(ctx).CopyToVector(), expected, rtol=1e-12)
    np.testing.assert_allclose(obs.get_estimated_state_output_port().Eval(ctx), z[:2])
    np.testing.assert_allclose(obs.get_estimated_disturbance_output_port().Eval(ctx), z[2:])
    np.testing.assert_allclose(obs.get_estimated_output_output_port().Eval(ctx), model.C_e @ z)


def test_discrete_update_against_numpy():
    gain = dp.pi_observer_gain(A, C, N, 1e6)
    obs = PIObserver(A, B, C, N, gain.L, time_period=1e-2)
    d = obs.discrete
    ctx = obs.CreateDefaultContext()
    z = np.array([0.3, -0.2, 1.5]); u = np.array([0.7]); y = np.array([0.25])
    obs.set_initial_estimate(ctx, z)
    obs.get_observed_system_input_input_port().FixValue(ctx, u)
    obs.get_observed_system_output_input_port().FixValue(ctx, y)
    nxt = obs.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    np.testing.assert_allclose(nxt, d.A_d @ z + d.B_d @ u + d.L_d @ y, rtol=1e-12, atol=1e-14)


def _observer_loop(disturbance, *, q=1e12, time_period=0.0, implementation="drake", duration=4.0,
                   measurement=None, policy="hold"):
    """Plant with known sine input and unknown input ``disturbance(builder)``; returns logs."""
    b = DiagramBuilder()
    u = add_sine(b, 1.0, 0.3, name="u")
    d = disturbance(b)
    plant = b.AddNamedSystem("plant", LinearSystem(A, np.hstack([B, N]), np.vstack([C, np.eye(2)]),
                                                   np.zeros((3, 2))))
    mux = b.AddSystem(Multiplexer([1, 1]))
    b.Connect(u, mux.get_input_port(0)); b.Connect(d, mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port())
    y_true = b.AddSystem(MatrixGain(np.hstack([np.eye(1), np.zeros((1, 2))])))
    b.Connect(plant.get_output_port(), y_true.get_input_port())
    y = y_true.get_output_port() if measurement is None else measurement(b, y_true.get_output_port())
    obs = b.AddSystem(make_pi_observer_from_q(A, B, C, N, q, time_period, implementation=implementation,
                                              measurement_policy=policy))
    b.Connect(u, obs.get_observed_system_input_input_port())
    b.Connect(y, obs.get_observed_system_output_input_port())
    logs = {"d": add_logger(b, d, "d", 1e-3),
            "d_hat": add_logger(b, obs.get_estimated_disturbance_output_port(), "dh", 1e-3),
            "x": add_logger(b, plant.get_output_port(), "x", 1e-3),
            "x_hat": add_logger(b, obs.get_estimated_state_output_port(), "xh", 1e-3)}
    if policy == "hold":
        logs["valid"] = add_logger(b, obs.GetOutputPort("measurement_valid"), "valid", 1e-3)
    diagram = b.Build()
    sim = run_simulation(diagram, SimulatorSettings(duration=duration, config=SimulatorConfig(
                                                        integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=1e-3)))
    return {k: log_arrays(v, sim.get_context()) for k, v in logs.items()}


def test_constant_unknown_input_is_estimated():
    logs = _observer_loop(lambda b: add_piecewise_constant(b, [0.0, 1.0], [[0.0, 2.5]], "step"))
    t, dh = logs["d_hat"]
    _, d = logs["d"]
    late = t > 2.0
    err = np.abs(dh[late, 0] - d[late, 0])
    assert err.max() < 1e-5, f"constant d: max error after 1 s of settling {err.max():.2e} N"
    _, x = logs["x"]; _, xh = logs["x_hat"]
    assert np.abs(xh[late] - x[late, 1:]).max() < 1e-6


def test_sinusoidal_unknown_input_is_estimated():
    # q = 1e12: the observer's bandwidth is w = q^(1/6) = 100 rad/s; its d -> d_hat transfer
    # tends to w^3 / (s^3 + 2 w s^2 + 2 w^2 s + w^3), so a sine of frequency ω is tracked
    # with a phase lag of about 2ω/w and an error amplitude of about 2ω/w (amplitude 1).
    omega = 2 * np.pi * 1.0
    logs = _observer_loop(lambda b: add_sine(b, 1.0, 1.0, name="load"))
    t, dh = logs["d_hat"]
    _, d = logs["d"]
    late = t > 1.0
    err = np.abs(dh[late, 0] - d[late, 0])
    bound = 2 * omega / 1e12 ** (1 / 6)
    assert 0.9 * bound < err.max() < 1.1 * bound, f"max error {err.max():.4g}, theory {bound:.4g}"
    # q = 1e15 (w = 316 rad/s) divides the error by sqrt(10), as the theory says.
    logs_high = _observer_loop(lambda b: add_sine(b, 1.0, 1.0, name="load"), q=1e15)
    err_high = np.abs(logs_high["d_hat"][1][late, 0] - logs_high["d"][1][late, 0])
    bound_high = 2 * omega / 1e15 ** (1 / 6)
    assert 0.9 * bound_high < err_high.max() < 1.1 * bound_high


def test_discrete_agrees_with_continuous():
    step = lambda b: add_piecewise_constant(b, [0.0, 1.0], [[0.0, 2.5]], "step")  # noqa: E731
    cont = _observer_loop(step, q=1e8, duration=3.0)
    disc = _observer_loop(step, q=1e8, duration=3.0, time_period=1e-3)
    t = cont["d_hat"][0]
    dc, dd = cont["d_hat"][1][:, 0], disc["d_hat"][1][:, 0]
    assert np.abs(dc - dd).max() < 0.05 * 2.5, "1 ms ZOH observer tracks the continuous one"
    late = t > 2.5
    # The discrete observer holds u and y over each 1 ms sample while the plant moves under
    # its sine input: a bias of order T remains (measured 9.5e-4 N of 2.5 N).
    assert np.abs(dd[late] - 2.5).max() < 2e-3
    assert np.abs(dc[late] - 2.5).max() < 1e-5


def test_python_and_drake_implementations_agree():
    step = lambda b: add_piecewise_constant(b, [0.0, 0.5], [[0.0, 1.0]], "step")  # noqa: E731
    for T in (0.0, 1e-3):
        a = _observer_loop(step, q=1e6, duration=1.5, time_period=T)
        p = _observer_loop(step, q=1e6, duration=1.5, time_period=T, implementation="python")
        np.testing.assert_allclose(a["d_hat"][1], p["d_hat"][1], atol=1e-6)


def test_non_finite_samples_are_held_and_flagged():
    def dropout(b, y):
        nan = add_piecewise_constant(b, [0.0, 1.0, 1.2], [[0.0, np.nan, 0.0]], "dropout")
        return add_sum(b, [y, nan], "y_with_dropout")
    logs = _observer_loop(lambda b: add_piecewise_constant(b, [0.0], [[1.0]], "const"),
                          q=1e8, duration=2.0, measurement=dropout)
    t, dh = logs["d_hat"]
    assert np.all(np.isfinite(dh)), "a NaN sample never poisons the estimate"
    _, valid = logs["valid"]
    assert valid[(t > 1.01) & (t < 1.19), 0].max() == 0.0 and valid[t > 1.3, 0].min() == 1.0
    assert abs(dh[-1, 0] - 1.0) < 1e-4, "the estimate recovers after the dropout"


def test_closed_loop_through_observer_has_no_algebraic_loop():
    Ac, Bc, Cc, Nc = integrator_chain(2)
    b = DiagramBuilder()
    plant = b.AddSystem(LinearSystem(Ac, Bc, Cc, np.zeros((1, 1))))
    obs = b.AddSystem(make_pi_observer_from_q(Ac, Bc, Cc, Nc, 1e6))
    K = np.array([[4.0, 4.0]])
    ctrl = b.AddSystem(MatrixGain(-K))
    b.Connect(plant.get_output_port(), obs.get_observed_system_output_input_port())
    b.Connect(obs.get_estimated_state_output_port(), ctrl.get_input_port())
    b.Connect(ctrl.get_output_port(), plant.get_input_port())
    b.Connect(ctrl.get_output_port(), obs.get_observed_system_input_input_port())
    diagram = b.Build()
    sim = run_simulation(diagram, SimulatorSettings(duration=5.0),
                         set_initial_conditions=lambda ctx: plant.GetMyMutableContextFromRoot(ctx)
                         .SetContinuousState([1.0, 0.0]))
    x = plant.GetMyContextFromRoot(sim.get_context()).get_continuous_state_vector().CopyToVector()
    assert np.abs(x).max() < 0.01


def test_initial_estimate_survives_random_context():
    obs = make_pi_observer_from_q(A, B, C, N, 10.0, initial_estimate=[1.0, 2.0, 3.0])
    ctx = obs.CreateDefaultContext()
    from pydrake.common import RandomGenerator
    obs.SetRandomContext(ctx, RandomGenerator(3))
    np.testing.assert_allclose(obs.get_estimate(ctx), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(L=np.zeros((2, 1))), dp.DimensionError, r"L must have 3 rows \(extended states n\+r\), got \(2, 1\)"),
    (dict(L=np.full((3, 1), np.nan)), ValueError, r"L must be finite; entry \(0, 0\) is nan"),
    (dict(time_period=-1e-3), ValueError, r"PIObserver time_period must be in \[0, inf\], got -0.001"),
    (dict(measurement_policy="ignore"), ValueError, r"measurement_policy must be one of \('hold', 'trust'\)"),
    (dict(implementation="cython"), ValueError, r"implementation must be one of"),
    (dict(initial_estimate=[0.0, 0.0]), dp.DimensionError, r"initial_estimate must have 3 entries"),
    (dict(gain=1.0), TypeError, r"PIObserver\(\) got unexpected keyword argument\(s\): gain"),
])
def test_bad_observer_inputs(kwargs, exc, match):
    args = dict(A=A, B=B, C=C, N=N, L=np.ones((3, 1)))
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        PIObserver(**args)


def test_discrete_riccati_design_drops_in():
    disc, K = dp.discrete_pi_observer(A, B, C, N, 1e8, 1e-3)
    obs = PIObserver(A, B, C, N, K, time_period=1e-3, discrete_design=disc)
    assert obs.discrete is disc
    ctx = obs.CreateDefaultContext()
    z = np.array([0.1, 0.2, 0.3])
    obs.set_initial_estimate(ctx, z)
    obs.get_observed_system_input_input_port().FixValue(ctx, [0.5])
    obs.get_observed_system_output_input_port().FixValue(ctx, [0.05])
    nxt = obs.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
    np.testing.assert_allclose(nxt, disc.A_d @ z + disc.B_d @ [0.5] + disc.L_d @ [0.05], rtol=1e-12)
    with pytest.raises(ValueError, match=r"discrete_design has period 0.001 s but time_period is 0.002 s"):
        PIObserver(A, B, C, N, K, time_period=2e-3, discrete_design=disc)
    with pytest.raises(TypeError, match="discrete_design must be a DiscreteObserver"):
        PIObserver(A, B, C, N, K, time_period=1e-3, discrete_design=np.eye(3))
