"""Exact feedback linearization: derivation, compiled evaluation, the feedback system (3.3),
and the generic EFL-PIO / EFL-Lue builders on the pendulum."""

import numpy as np
import pytest
from pydrake.examples import PendulumPlant
from pydrake.symbolic import Expression, MakeVectorContinuousVariable, cos, sin
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, MatrixGain

from drake_pio.builders.efl import add_chain_reference, add_efl_controller
from drake_pio.efl import (RelativeDegreeError, chain_feedback_gain, chain_observer_gain,
                           compile_expressions, exact_feedback_linearization,
                           exact_feedback_linearization_from_system, integrator_chain)
from drake_pio.errors import DimensionError, NonFiniteError, SingularDecouplingError
from drake_pio.systems.efl_feedback import ExactLinearizingFeedback


def two_link_like():
    """A 4-state, 2-input system with r = (2, 1) and one internal state (n - r = 1)."""
    x = MakeVectorContinuousVariable(4, "x")
    f = [x[1], -sin(x[0]) + x[2] * x[1], -x[2] + x[3] ** 2, -x[3]]
    g = np.array([[0, 0], [1 + 0.5 * cos(x[2]), 0.2], [0.1, 1.0], [0, 0]], dtype=object)
    h = [x[0], x[2]]
    return f, g, h, x


def test_mimo_relative_degrees_gamma_internal_dimension():
    f, g, h, x = two_link_like()
    efl = exact_feedback_linearization(f, g, h, x)
    assert efl.relative_degrees == (2, 1)
    assert efl.internal_dimension == 1, "x4 is not reached by the chains"
    assert [len(L) for L in efl.lie_derivatives] == [3, 2]
    rng = np.random.default_rng(1)
    c = efl.compile()
    for xv in rng.normal(size=(20, 4)):
        G, b = c.decoupling_and_drift(xv)
        G_ref = np.array([[1 + 0.5 * np.cos(xv[2]), 0.2], [0.1, 1.0]])
        b_ref = np.array([-np.sin(xv[0]) + xv[2] * xv[1], -xv[2] + xv[3] ** 2])
        np.testing.assert_allclose(G, G_ref, rtol=1e-12)
        np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-14)
        G2, b2 = efl.evaluate(xv)
        np.testing.assert_allclose(G, G2, rtol=1e-12)
        np.testing.assert_allclose(b, b2, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(c.coordinates(xv), [xv[0], xv[1], xv[2]])
    # the symbolic law (3.3) equals the numeric solve
    xv, vv = rng.normal(size=4), rng.normal(size=2)
    vvars = MakeVectorContinuousVariable(2, "v")
    u_sym = efl.control_law([Expression(vi) for vi in vvars])
    env = {xi: val for xi, val in zip(x, xv)}
    env.update({vi: val for vi, val in zip(vvars, vv)})
    np.testing.assert_allclose([e.Evaluate(env) for e in u_sym], c.control(xv, vv), rtol=1e-12)


def test_pendulum_from_system():
    efl = exact_feedback_linearization_from_system(PendulumPlant(), [0])
    assert efl.relative_degrees == (2,)
    assert efl.internal_dimension == 0
    assert str(efl.lie_derivatives[0][1]) == "x(1)"
    G, _ = efl.compile().decoupling_and_drift([0.3, -0.2])
    # default PendulumParams: m = 1, l = 0.5: L_g L_f h = 1/(m l^2) = 4
    assert G[0, 0] == pytest.approx(4.0, rel=1e-12)


def test_from_system_with_output_function_and_errors():
    efl = exact_feedback_linearization_from_system(PendulumPlant(), lambda x: [x[0] + x[1]])
    assert efl.relative_degrees == (1,), "y = θ + θ' has relative degree 1"
    with pytest.raises(ValueError, match=r"output indices must be in \[0, 2\)"):
        exact_feedback_linearization_from_system(PendulumPlant(), [2])

    from pydrake.systems.framework import LeafSystem

    class Plain(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareContinuousState(1)
            self.DeclareVectorInputPort("u", 1)

    with pytest.raises(TypeError, match="does not support symbolic scalar conversion"):
        exact_feedback_linearization_from_system(Plain(), [0])


def test_relative_degree_does_not_exist():
    x = MakeVectorContinuousVariable(2, "x")
    f = [x[1], -x[0]]
    g = [0.0, 1.0]
    with pytest.raises(RelativeDegreeError, match=r"h\[0\].*no relative degree.*k = 0\.\.1"):
        exact_feedback_linearization(f, g, [Expression(0.0) * x[0] + 3.0], x)


def test_structurally_singular_gamma():
    x = MakeVectorContinuousVariable(4, "x")
    f = [x[1], x[2], x[3], -x[0]]
    g = np.array([[0, 0], [1.0, 2.0], [0, 0], [0, 0]], dtype=object)
    with pytest.raises(SingularDecouplingError, match="structurally singular"):
        exact_feedback_linearization(f, g, [x[0], 2 * x[0]], x)


@pytest.mark.parametrize("bad, err, match", [
    (dict(f=[1.0]), DimensionError, "f must have 2 entries"),
    (dict(g=np.zeros((3, 1))), DimensionError, r"g must be an \(n, m\) = \(2, m\)"),
    (dict(h=[0.0, 1.0]), DimensionError, "h must have m = 1 entries"),
    (dict(x=["a", "b"]), TypeError, "x must be a sequence of pydrake.symbolic.Variable"),
    (dict(bogus=1), TypeError, "unexpected keyword"),
])
def test_input_errors(bad, err, match):
    x = MakeVectorContinuousVariable(2, "x")
    args = dict(f=[x[1], -x[0]], g=[0.0, 1.0], h=[x[0]], x=x)
    extra = {k: v for k, v in bad.items() if k not in args}
    args.update({k: v for k, v in bad.items() if k in args})
    with pytest.raises(err, match=match):
        exact_feedback_linearization(**args, **extra)


def test_foreign_variable_rejected():
    x = MakeVectorContinuousVariable(2, "x")
    w = MakeVectorContinuousVariable(1, "w")
    with pytest.raises(ValueError, match=r"f\[1\] depends on variables not in x: w"):
        exact_feedback_linearization([x[1], w[0]], [0.0, 1.0], [x[0]], x)


def test_compiled_expressions_cover_kinds():
    from pydrake.symbolic import abs as sabs, atan2, exp, if_then_else, max as smax, sqrt, tanh
    x = MakeVectorContinuousVariable(2, "x")
    exprs = [sabs(x[0]) * exp(-x[1] ** 2) + sqrt(1 + x[0] ** 2), atan2(x[0], x[1]) + tanh(x[0]),
             if_then_else(x[0] > x[1], x[0] ** 3, smax(x[0], 2 * x[1])), Expression(7.0)]
    fn = compile_expressions(exprs, x)
    for xv in np.random.default_rng(3).normal(size=(30, 2)):
        env = {x[0]: xv[0], x[1]: xv[1]}
        np.testing.assert_allclose(fn(xv), [e.Evaluate(env) for e in exprs], rtol=1e-13)
    with pytest.raises(ValueError, match="unbound variable"):
        compile_expressions([x[0] + x[1]], [x[0]])


def test_chain_gains_place_poles_exactly():
    A, B, C, N = integrator_chain(4)
    K = chain_feedback_gain([-50.0] * 4)
    np.testing.assert_allclose(K, [[50.0 ** 4, 4 * 50.0 ** 3, 6 * 50.0 ** 2, 200.0]])
    assert np.allclose(np.poly(A - B @ K), np.poly([-50.0] * 4))
    Ae = np.block([[A, N], [np.zeros((1, 5))]])
    Ce = np.hstack([C, [[0.0]]])
    L = chain_observer_gain([-3.0, -4.0, -5.0, -6.0, -7.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Ae - L @ Ce).real), [-7, -6, -5, -4, -3],
                               rtol=1e-9)
    with pytest.raises(ValueError, match="conjugate pairs"):
        chain_feedback_gain([-1 + 1j, -2])


# --- the feedback system (3.3) ---------------------------------------------------------------

def _fixed(fb, x, v):
    c = fb.CreateDefaultContext()
    fb.get_plant_state_input_port().FixValue(c, x)
    fb.get_linearized_input_input_port().FixValue(c, v)
    return c


def test_feedback_system_matches_numpy():
    f, g, h, x = two_link_like()
    efl = exact_feedback_linearization(f, g, h, x)
    rng = np.random.default_rng(7)
    for evaluation in ("compiled", "symbolic"):
        fb = ExactLinearizingFeedback(efl, evaluation=evaluation)
        assert [fb.get_input_port(i).get_name() for i in range(2)] == ["plant_state",
                                                                      "linearized_input"]
        assert fb.get_output_port(0).get_name() == "control"
        for _ in range(5):
            xv, vv = rng.normal(size=4), rng.normal(size=2)
            G = np.array([[1 + 0.5 * np.cos(xv[2]), 0.2], [0.1, 1.0]])
            b = np.array([-np.sin(xv[0]) + xv[2] * xv[1], -xv[2] + xv[3] ** 2])
            u = fb.get_control_output_port().Eval(_fixed(fb, xv, vv))
            np.testing.assert_allclose(u, np.linalg.solve(G, vv - b), rtol=1e-12)


def test_feedback_system_singular_gamma_error():
    x = MakeVectorContinuousVariable(2, "x")
    efl = exact_feedback_linearization([x[1], Expression(0.0)], [0.0, 1.0 + x[0]], [x[0]], x)
    fb = ExactLinearizingFeedback(efl)           # Γ(0) = 1, tolerance 1e-6
    u = fb.get_control_output_port().Eval(_fixed(fb, [0.5, 0.0], [1.0]))
    assert u[0] == pytest.approx(1.0 / 1.5)
    with pytest.raises(SingularDecouplingError, match=r"near-singular at t = 0, x = \[-1\.0, 0\.0\]: "
                                                      r"σ_min = 0 < tolerance 1e-06"):
        fb.get_control_output_port().Eval(_fixed(fb, [-1.0, 0.0], [1.0]))
    with pytest.raises(NonFiniteError, match="non-finite input"):
        fb.get_control_output_port().Eval(_fixed(fb, [np.nan, 0.0], [1.0]))
    with pytest.raises(SingularDecouplingError, match="singular at the nominal state"):
        ExactLinearizingFeedback(efl, nominal_state=[-1.0, 0.0])
    with pytest.raises(ValueError, match="evaluation must be"):
        ExactLinearizingFeedback(efl, evaluation="fast")


def test_singular_gamma_during_simulation_raises_not_nan():
    """Γ = 1 + x0 reaches 0 when the state crosses x0 = -1: a clear error, never a huge u."""
    from pydrake.systems.primitives import ConstantVectorSource, Integrator
    x = MakeVectorContinuousVariable(2, "x")
    efl = exact_feedback_linearization([x[1], Expression(0.0)], [0.0, 1.0 + x[0]], [x[0]], x)
    b = DiagramBuilder()
    ramp = b.AddSystem(Integrator(2))           # x = t * [-1, 0]
    src = b.AddSystem(ConstantVectorSource([-1.0, 0.0]))
    b.Connect(src.get_output_port(0), ramp.get_input_port())
    fb = b.AddSystem(ExactLinearizingFeedback(efl))
    v = b.AddSystem(ConstantVectorSource([1.0]))
    b.Connect(ramp.get_output_port(), fb.get_plant_state_input_port())
    b.Connect(v.get_output_port(0), fb.get_linearized_input_input_port())
    LogVectorOutput(fb.get_control_output_port(), b, publish_period=0.01)
    sim = Simulator(b.Build())
    with pytest.raises(SingularDecouplingError, match="σ_min"):
        sim.AdvanceTo(2.0)
    assert sim.get_context().get_time() < 1.0 + 1e-6


# --- the generic builder on the pendulum ------------------------------------------------------

@pytest.mark.parametrize("observer", ["pio", "luenberger"])
def test_pendulum_efl_closed_loop_tracks_step(observer):
    b = DiagramBuilder()
    plant = b.AddSystem(PendulumPlant())
    efl = exact_feedback_linearization_from_system(plant, [0])
    sel = b.AddSystem(MatrixGain(np.array([[1.0, 0.0]])))
    b.Connect(plant.get_state_output_port(), sel.get_input_port())
    ref = add_chain_reference(b, efl.relative_degrees, [1.0], 0.5)
    c = add_efl_controller(b, efl, measured_output=sel.get_output_port(), reference=ref,
                           controller_poles=[[-5, -5]], observer=observer,
                           observer_poles=[[-20] * 3] if observer == "pio" else [[-20, -20]])
    b.Connect(c.control, plant.get_input_port())
    log = LogVectorOutput(plant.get_state_output_port(), b, publish_period=0.01)
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.AdvanceTo(4.0)
    X = log.FindLog(sim.get_context()).data()
    assert abs(X[0, -1] - 1.0) < 1e-4, "θ follows the unit step"
    assert (c.disturbance_estimate is None) == (observer == "luenberger")
    np.testing.assert_allclose(c.state_feedback_gains[0], [[25.0, 10.0]])


def test_builder_errors():
    b = DiagramBuilder()
    plant = b.AddSystem(PendulumPlant())
    efl = exact_feedback_linearization_from_system(plant, [0])
    ref = add_chain_reference(b, efl.relative_degrees, [1.0], 0.0)
    with pytest.raises(DimensionError, match="measured_output must have m = 1"):
        add_efl_controller(b, efl, measured_output=plant.get_state_output_port(), reference=ref,
                           controller_poles=[[-5, -5]], observer_q=1e6)
    sel = b.AddSystem(MatrixGain(np.array([[1.0, 0.0]])))
    b.Connect(plant.get_state_output_port(), sel.get_input_port())
    with pytest.raises(DimensionError, match=r"controller_poles\[0\] must hold r_0 = 2 poles"):
        add_efl_controller(b, efl, measured_output=sel.get_output_port(), reference=ref,
                           controller_poles=[[-5]], observer_q=1e6)
    with pytest.raises(ValueError, match="observer must be one of"):
        add_efl_controller(b, efl, measured_output=sel.get_output_port(), reference=ref,
                           controller_poles=[[-5, -5]], observer="kalman")
    with pytest.raises(ValueError, match="needs observer_poles"):
        add_efl_controller(b, efl, measured_output=sel.get_output_port(), reference=ref,
                           controller_poles=[[-5, -5]], observer="luenberger")


def test_mimo_builder_two_channels_track_references():
    """Two double integrators coupled through Γ = [[1, 0.3], [0, 1]] and a nonlinear drift:
    the generic builder (one PI-Observer per channel) tracks 0.25 and 0.3 under a constant
    unknown input on each channel that the nominal model lacks."""
    from pydrake.symbolic import Expression as E
    from pydrake.systems.primitives import SymbolicVectorSystem
    x = MakeVectorContinuousVariable(4, "x")
    u = MakeVectorContinuousVariable(2, "u")
    f = [E(x[1]), -sin(x[0]), E(x[3]), x[0] * x[2]]
    g = np.array([[0, 0], [1.0, 0.3], [0, 0], [0, 1.0]], dtype=object)
    efl = exact_feedback_linearization(f, g, [x[0], x[2]], x)
    assert efl.relative_degrees == (2, 2)
    b = DiagramBuilder()
    dyn = [f[0], f[1] + u[0] + 0.3 * u[1] + 0.5, f[2], f[3] + u[1] - 0.4]   # truth: +0.5, -0.4
    plant = b.AddSystem(SymbolicVectorSystem(state=x, input=u, dynamics=dyn, output=x))
    sel = b.AddSystem(MatrixGain(np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])))
    b.Connect(plant.get_output_port(), sel.get_input_port())
    ref = add_chain_reference(b, efl.relative_degrees, [0.25, 0.3], 0.0)
    c = add_efl_controller(b, efl, measured_output=sel.get_output_port(), reference=ref,
                           controller_poles=[[-4, -4], [-5, -5]], observer="pio",
                           observer_poles=[[-30] * 3, [-30] * 3])
    b.Connect(c.control, plant.get_input_port())
    log = LogVectorOutput(plant.get_output_port(), b, publish_period=0.01)
    dlog = LogVectorOutput(c.disturbance_estimate, b, publish_period=0.01)
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.AdvanceTo(6.0)
    X = log.FindLog(sim.get_context()).data()[:, -1]
    D = dlog.FindLog(sim.get_context()).data()[:, -1]
    np.testing.assert_allclose([X[0], X[2]], [0.25, 0.3], atol=1e-5)
    # the transformed unknown inputs: y1'' = v1 + 0.5, y2'' = v2 - 0.4
    np.testing.assert_allclose(D, [0.5, -0.4], atol=1e-4)


def test_two_channel_sigma_min_closed_form_matches_svd():
    from drake_pio.systems.efl_feedback import ExactLinearizingFeedback
    rng = np.random.default_rng(0)

    class TwoChannels:
        m = 2
    for _ in range(200):
        G = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 3)
        s = np.linalg.svd(G, compute_uv=False)
        got = ExactLinearizingFeedback._sigma_min(TwoChannels(), G)
        assert got == pytest.approx(s[-1], rel=1e-9)


def test_per_channel_accepts_ragged_pole_lists():
    from drake_pio.builders.efl import _per_channel
    assert _per_channel("poles", [[-10, -10], [-50] * 4], 2) == [[-10, -10], [-50] * 4]
    assert _per_channel("q", 1e14, 3) == [1e14] * 3


def test_structural_zero_test_accepts_if_then_else():
    from pydrake.symbolic import Expression, Variable, if_then_else
    from drake_pio.efl import is_structurally_zero
    x = Variable("x")
    assert not is_structurally_zero(if_then_else(x > 0, x, -x))
    assert is_structurally_zero(Expression(0.0))
    # The cylinder with its signed orifice root (if_then_else in g) now derives: r = 3.
    from drake_pio.systems.hydraulic import hydraulic_symbolic
    efl = exact_feedback_linearization(*hydraulic_symbolic(root="signed"))
    assert efl.relative_degrees == (3,) or list(efl.relative_degrees) == [3]
    assert efl.internal_dimension == 1


# --- EFL on plants not written for the library: rational models, Drake plants, MultibodyPlant ---

def test_rational_drift_gives_relative_degree_three_not_two():
    """x0' = x1/(1+x1²), x1' = x2, x2' = u, y = x0: Drake's ∂/∂x2 of the rational L_f h is
    ``0 / pow(1 + x1², 2)``, which must count as zero."""
    x = MakeVectorContinuousVariable(3, "x")
    efl = exact_feedback_linearization([x[1] / (1 + x[1] ** 2), x[2], Expression(0.0)],
                                       [0, 0, 1], [x[0]], x)
    assert efl.relative_degrees == (3,)
    assert efl.internal_dimension == 0
    G, _ = efl.compile().decoupling_and_drift([0.3, 0.5, -0.2])
    np.testing.assert_allclose(G[0, 0], (1 - 0.5 ** 2) / (1 + 0.5 ** 2) ** 2, rtol=1e-12)


def test_rational_output_of_a_triple_integrator_has_relative_degree_two():
    x = MakeVectorContinuousVariable(3, "x")
    efl = exact_feedback_linearization([x[1], x[2], Expression(0.0)], [0, 0, 1],
                                       [x[0] / (1 + x[1] ** 2)], x)
    assert efl.relative_degrees == (2,)


def test_round_off_coefficient_is_not_a_relative_degree():
    """L_g h = (0.1 + 0.2 − 0.3)·x2 = 5.55e-17·x2 is round-off: the relative degree is 2."""
    x = MakeVectorContinuousVariable(3, "x")
    c = 0.1 + 0.2 - 0.3
    assert c != 0.0
    efl = exact_feedback_linearization([x[1], Expression(0.0), Expression(0.0)],
                                       [c * x[2], 1, 0], [x[0]], x)
    assert efl.relative_degrees == (2,)


def test_singularity_check_samples_the_models_domain():
    """Γ = diag(log(x0 − 10), 1) is regular on x0 > 10, where standard normal states never go."""
    from pydrake.symbolic import log
    x = MakeVectorContinuousVariable(2, "x")
    g = np.array([[log(x[0] - 10), 0], [0, 1]], dtype=object)
    efl = exact_feedback_linearization([Expression(0.0), Expression(0.0)], g, [x[0], x[1]], x)
    assert efl.relative_degrees == (1, 1)
    efl = exact_feedback_linearization([Expression(0.0), Expression(0.0)], g, [x[0], x[1]], x,
                                       sample_states=[[12.0, 0.0], [20.0, 1.0]])
    assert efl.relative_degrees == (1, 1)
    with pytest.raises(SingularDecouplingError, match="not finite at any of the 1 sampled states"):
        exact_feedback_linearization([Expression(0.0), Expression(0.0)], g, [x[0], x[1]], x,
                                     sample_states=[[0.0, 0.0]])
    with pytest.raises(DimensionError, match=r"sample_states must be a \(k, n\) = \(k, 2\)"):
        exact_feedback_linearization([Expression(0.0), Expression(0.0)], g, [x[0], x[1]], x,
                                     sample_states=[1.0, 2.0])


def test_siso_gamma_is_checked_on_the_samples_too():
    """SISO Γ = log(x0): regular on x0 > 0 (found by the default draws); at states outside
    its domain only, the check refuses and asks for sample_states."""
    x = MakeVectorContinuousVariable(2, "x")
    from pydrake.symbolic import log
    efl = exact_feedback_linearization([x[1], Expression(0.0)], [0, log(x[0])], [x[0]], x)
    assert efl.relative_degrees == (2,)
    with pytest.raises(SingularDecouplingError, match="pass sample_states"):
        exact_feedback_linearization([x[1], Expression(0.0)], [0, log(x[0])], [x[0]], x,
                                     sample_states=[[-1.0, 0.0]])


@pytest.mark.parametrize("output, entry", [([0], 1), ([1], 3)])
def test_acrobot_is_input_affine_and_gamma_is_the_inverse_mass_matrix_entry(output, entry):
    """h = θ1 (θ2): Γ = (M⁻¹ B)_θ1 (θ2) with B = [0, 1]ᵀ (elbow torque), at random states."""
    from pydrake.examples import AcrobotPlant
    plant = AcrobotPlant()
    efl = exact_feedback_linearization_from_system(plant, output, input_port="elbow_torque")
    assert efl.relative_degrees == (2,) and efl.internal_dimension == 2
    ctx = plant.CreateDefaultContext()
    compiled = efl.compile()
    rng = np.random.default_rng(3)
    for xv in rng.normal(size=(10, 4)) * 2.0:
        ctx.SetContinuousState(xv)
        Minv = np.linalg.inv(plant.MassMatrix(ctx))
        plant.get_input_port(0).FixValue(ctx, [0.0])
        accel = plant.EvalTimeDerivatives(ctx).CopyToVector()[2:]
        G, b = compiled.decoupling_and_drift(xv)
        np.testing.assert_allclose(G[0, 0], Minv.flat[entry], rtol=1e-9)
        np.testing.assert_allclose(b[0], accel[output[0]], rtol=1e-9, atol=1e-12)


def test_multibody_cart_pole_from_its_manipulator_terms():
    from drake_pio.builders.own_plant import cart_pole_plant
    plant = cart_pole_plant()
    efl = exact_feedback_linearization_from_system(plant, [0], input_port="actuation")
    assert efl.relative_degrees == (2,) and efl.internal_dimension == 2
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for xv in rng.normal(size=(10, 4)):
        ctx.SetContinuousState(xv)
        plant.get_actuation_input_port().FixValue(ctx, [0.0])
        Minv = np.linalg.inv(plant.CalcMassMatrix(ctx))
        G, b = efl.compile().decoupling_and_drift(xv)
        np.testing.assert_allclose(G[0, 0], (Minv @ plant.MakeActuationMatrix())[0, 0],
                                   rtol=1e-9)
        np.testing.assert_allclose(b[0], plant.EvalTimeDerivatives(ctx).CopyToVector()[2],
                                   rtol=1e-9, atol=1e-12)


def test_multibody_plant_errors_name_what_is_unsupported():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from drake_pio.builders.own_plant import CART_POLE_URDF
    with pytest.raises(ValueError, match="only the 'actuation' input port is supported"):
        from drake_pio.builders.own_plant import cart_pole_plant
        exact_feedback_linearization_from_system(cart_pole_plant(), [0],
                                                 input_port="applied_generalized_force")
    discrete = MultibodyPlant(1e-3)
    Parser(discrete).AddModelsFromString(CART_POLE_URDF, "urdf")
    discrete.Finalize()
    with pytest.raises(ValueError, match="is discrete"):
        exact_feedback_linearization_from_system(discrete, [0], input_port="actuation")
    damped = MultibodyPlant(0.0)
    Parser(damped).AddModelsFromString(CART_POLE_URDF.replace(
        '<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><dynamics damping="0.3"/>'), "urdf")
    damped.Finalize()
    with pytest.raises(ValueError, match="joint damping, force elements or contact"):
        exact_feedback_linearization_from_system(damped, [0], input_port="actuation")
    with pytest.raises(ValueError, match="is abstract"):
        exact_feedback_linearization_from_system(damped, [0], input_port="geometry_query")


def test_a_diagram_needing_geometry_is_refused_without_a_pybind_type_error():
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.parsing import Parser
    from drake_pio.builders.own_plant import CART_POLE_URDF
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, 0.0)
    Parser(plant).AddModelsFromString(CART_POLE_URDF, "urdf")
    plant.Finalize()
    b.ExportInput(plant.get_actuation_input_port(), "u")
    diagram = b.Build()
    with pytest.raises((ValueError, TypeError), match=r"symbolic|scalar conversion"):
        exact_feedback_linearization_from_system(diagram, [0], input_port="u")


def test_compiled_evaluator_keys_by_variable_identity_not_name():
    from pydrake.symbolic import Variable
    a, b = Variable("x"), Variable("x")
    fn = compile_expressions([sin(a), sin(b), a - b, b - a], [a, b])
    np.testing.assert_allclose(fn([0.1, 0.7]), [np.sin(0.1), np.sin(0.7), -0.6, 0.6])
    x = [Variable("q"), Variable("q")]
    efl = exact_feedback_linearization([x[1], -sin(x[0]) - 0.5 * sin(x[1])], [0, 1], [x[0]], x)
    xv = [0.2, 1.1]
    np.testing.assert_allclose(efl.compile().decoupling_and_drift(xv)[1], efl.evaluate(xv)[1],
                               rtol=1e-14)


def test_compiled_gradient_is_the_derivations_gradient():
    f, g, h, x = two_link_like()
    efl = exact_feedback_linearization(f, g, h, x)
    assert len(efl.last_coordinate_gradients) == 2
    xv = np.array([0.3, -0.1, 0.4, 0.2])
    J = efl.compile().last_coordinate_gradient(xv)
    np.testing.assert_allclose(J[0], [0, 1, 0, 0])
    np.testing.assert_allclose(J[1], [0, 0, 1, 0])


def test_cubic_chain_derivation_of_three_masses():
    from drake_pio.bench.own_plant import cubic_spring_chain
    efl = exact_feedback_linearization(*cubic_spring_chain(3))
    assert efl.relative_degrees == (6,) and efl.internal_dimension == 0


@pytest.mark.parametrize("poles", [[1.0, -2.0], [0.0, -1.0], [0.5 + 1j, 0.5 - 1j]])
def test_right_half_plane_closed_loop_is_refused(poles):
    with pytest.raises(ValueError, match="right half-plane"):
        chain_feedback_gain(poles)
    with pytest.raises(ValueError, match="right half-plane"):
        chain_observer_gain(poles)


def test_compiled_expanded_polynomial_with_thousands_of_terms():
    """An expanded Lie derivative of the 5-mass chain has thousands of terms: the generated
    source chains them in partial sums (one long line overflows Python's parser)."""
    from pydrake.symbolic import Variable
    a, b = Variable("a"), Variable("b")
    e = sum((float(k) * a ** (k % 7) * b ** (k % 5) for k in range(1, 3000)), Expression(0.0))
    e = e.Expand()
    fn = compile_expressions([e], [a, b])
    np.testing.assert_allclose(fn([0.9, 1.1])[0], e.Evaluate({a: 0.9, b: 1.1}), rtol=1e-12)


def test_compiled_chain_feedback_equals_evaluate():
    from drake_pio.bench.own_plant import cubic_spring_chain
    efl = exact_feedback_linearization(*cubic_spring_chain(3))
    compiled = efl.compile()
    for xv in np.random.default_rng(5).normal(size=(5, 6)) * 0.1:
        G, b = compiled.decoupling_and_drift(xv)
        Ge, be = efl.evaluate(xv)
        np.testing.assert_allclose(G, Ge, rtol=1e-12)
        np.testing.assert_allclose(b, be, rtol=1e-10, atol=1e-9 * np.abs(be).max())
