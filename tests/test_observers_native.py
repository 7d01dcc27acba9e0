"""PIObserver / LuenbergerObserver as Drake-native blocks: names, scalar conversion, ports, help().

Decisions: docs/decisions/observers.md.
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.examples import PendulumPlant
from pydrake.symbolic import Expression, Jacobian, MakeVectorContinuousVariable
from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, Linearize, MatrixGain

import drake_pio as dp
from drake_pio.design.discrete import zoh
from drake_pio.systems.observers import (LuenbergerObserver, MeasurementGuard, MeasurementGuard_,
                                         PIObserver, make_pi_observer_from_q)

A = np.array([[0.0, 1.0], [-4.0, -0.4]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
N = B.copy()
L_LUE = dp.luenberger_gain_place(A, C, [-5.0, -6.0])


def test_any_number_of_unnamed_observers_in_one_builder():
    b = DiagramBuilder()
    gain = dp.pi_observer_gain(A, C, N, 1e4)
    systems = [b.AddSystem(PIObserver(A, B, C, N, gain.L, time_period=T)) for T in (0.0, 0.0, 1e-3)]
    systems += [b.AddSystem(LuenbergerObserver(A, B, C, L_LUE, measurement_policy=p))
                for p in ("hold", "trust")]
    systems += [b.AddSystem(make_pi_observer_from_q(A, B, C, N, 1e6)) for _ in range(2)]
    systems += [b.AddSystem(MeasurementGuard(1)) for _ in range(2)]
    named = b.AddSystem(PIObserver(A, B, C, N, gain.L, name="my_observer"))
    for s in systems:
        for i in range(s.num_input_ports()):
            b.ExportInput(s.get_input_port(i))
    for i in range(named.num_input_ports()):
        b.ExportInput(named.get_input_port(i))
    diagram = b.Build()                       # a fixed default name made this a SystemExit
    names = [s.get_name() for s in diagram.GetSystems()]
    assert len(set(names)) == len(names) == len(systems) + 1
    assert "my_observer" in names
    assert any(n.startswith("drake_pio.systems.observers.PIObserver@") for n in names)


def test_bad_names_are_refused():
    with pytest.raises(TypeError, match="PIObserver: name must be a str or None, got int 3"):
        PIObserver(A, B, C, N, np.ones((3, 1)), name=3)
    with pytest.raises(ValueError, match="LuenbergerObserver: name must be non-empty"):
        LuenbergerObserver(A, B, C, L_LUE, name="")


def _pendulum_loop(time_period=0.0, q=1e6, policy="hold"):
    """Pendulum (theta measured) + PI-Observer on its linearisation at the bottom equilibrium."""
    p = PendulumPlant()
    ctx = p.CreateDefaultContext()
    p.get_input_port().FixValue(ctx, [0.0])
    lin = Linearize(p, ctx)
    Ap, Bp = lin.A(), lin.B()
    b = DiagramBuilder()
    if time_period > 0:          # a discrete plant: the exact ZOH of the linearisation
        Ad, Bd = zoh(Ap, Bp, time_period)
        plant = b.AddSystem(LinearSystem(Ad, Bd, C, np.zeros((1, 1)), time_period=time_period))
        y_port, plant_eigs = plant.get_output_port(), np.linalg.eigvals(Ad)
    else:
        plant = b.AddSystem(PendulumPlant())
        y_port = b.AddSystem(MatrixGain(C)).get_output_port()
        b.Connect(plant.get_state_output_port(), b.GetMutableSystems()[-1].get_input_port())
        plant_eigs = np.linalg.eigvals(Ap)
    obs = b.AddSystem(make_pi_observer_from_q(Ap, Bp, C, Bp, q, time_period,
                                              measurement_policy=policy))
    u = b.AddSystem(ConstantVectorSource([0.0]))
    b.Connect(u.get_output_port(), plant.get_input_port())
    b.Connect(u.get_output_port(), obs.get_observed_system_input_input_port())
    b.Connect(y_port, obs.get_observed_system_output_input_port())
    obs_eigs = np.linalg.eigvals(obs.discrete.A_d if time_period > 0
                                 else obs.model.A_e - obs.L @ obs.model.C_e)
    return b.Build(), np.concatenate([plant_eigs, obs_eigs])


def _assert_same_spectrum(computed, expected, rtol):
    computed = list(computed)
    assert len(computed) == len(expected)
    for lam in expected:
        k = int(np.argmin(np.abs(np.asarray(computed) - lam)))
        assert abs(computed[k] - lam) <= rtol * abs(lam), (lam, computed[k])
        computed.pop(k)


def test_linearize_gives_plant_and_observer_spectra():
    diagram, expected = _pendulum_loop(0.0)
    lin = Linearize(diagram, diagram.CreateDefaultContext())
    _assert_same_spectrum(np.linalg.eigvals(lin.A()), expected, rtol=1e-8)


def test_linearize_of_the_default_discrete_observer():
    """Drake linearizes a discrete diagram only with one discrete state group (its
    IsDifferenceEquationSystem), so a discrete plant + observer loop cannot be linearized as a
    whole; the observer alone gives A_d."""
    obs = make_pi_observer_from_q(A, B, C, N, 1e6, 1e-3)
    ctx = obs.CreateDefaultContext()
    obs.get_observed_system_input_input_port().FixValue(ctx, [0.0])
    obs.get_observed_system_output_input_port().FixValue(ctx, [0.0])
    lin = Linearize(obs, ctx, input_port_index=InputPortSelection.kNoInput,
                    output_port_index=OutputPortSelection.kNoOutput)
    assert lin.time_period() == 1e-3
    _assert_same_spectrum(np.linalg.eigvals(lin.A()), np.linalg.eigvals(obs.discrete.A_d), rtol=1e-8)


@pytest.mark.parametrize("time_period", [0.0, 1e-3])
def test_autodiff_symbolic_and_clone_of_the_default_loop(time_period):
    diagram, _ = _pendulum_loop(time_period)
    ad = diagram.ToAutoDiffXd()
    ad_ctx = ad.CreateDefaultContext()
    sym = diagram.ToSymbolic()
    sym_ctx = sym.CreateDefaultContext()
    n = sym_ctx.num_continuous_states() if time_period == 0 else sym_ctx.get_discrete_state(0).size()
    assert n > 0
    clone = diagram.Clone()
    ctx = diagram.CreateDefaultContext()
    clone_ctx = clone.CreateDefaultContext()
    if time_period == 0:
        x = MakeVectorContinuousVariable(sym_ctx.num_continuous_states(), "x")
        sym_ctx.SetContinuousState(x)
        xdot = sym.EvalTimeDerivatives(sym_ctx).CopyToVector()
        J = np.array([[e.Evaluate({v: 0.0 for v in x}) for e in row] for row in Jacobian(xdot, x)])
        lin = Linearize(diagram, ctx)
        np.testing.assert_allclose(J, lin.A(), rtol=1e-12, atol=1e-9 * np.abs(lin.A()).max())
        ad_ctx.SetContinuousState([AutoDiffXd(0.1 * (k + 1)) for k in range(n)])
        ad_dot = ad.EvalTimeDerivatives(ad_ctx).CopyToVector()
        ctx.SetContinuousState(0.1 * np.arange(1, n + 1))
        clone_ctx.SetContinuousState(0.1 * np.arange(1, n + 1))
        ref = diagram.EvalTimeDerivatives(ctx).CopyToVector()
        np.testing.assert_array_equal([v.value() for v in ad_dot], ref)
        np.testing.assert_array_equal(clone.EvalTimeDerivatives(clone_ctx).CopyToVector(), ref)
    else:
        assert clone.EvalUniquePeriodicDiscreteUpdate(clone_ctx).get_vector(0).size() == \
            diagram.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).size()


def test_converted_guard_passes_through_and_clone_still_guards():
    for T in (AutoDiffXd, Expression):
        g = MeasurementGuard_[T](2, 1)
        ctx = g.CreateDefaultContext()
        g.get_measurement_input_port().FixValue(ctx, [T(1.0), T(2.0)])
        g.get_estimated_output_input_port().FixValue(ctx, [T(0.0), T(0.0)])
        g.get_known_input_input_port().FixValue(ctx, [T(0.0)])
        out = g.get_guarded_measurement_output_port().Eval(ctx)
        assert [float(v.value() if T is AutoDiffXd else v.Evaluate()) for v in out] == [1.0, 2.0]
    obs = make_pi_observer_from_q(A, B, C, N, 1e4).Clone()
    ctx = obs.CreateDefaultContext()            # a float copy keeps the check
    ctx.SetContinuousState([0.5, 0.0, 0.0])
    obs.GetInputPort("observed_system_input").FixValue(ctx, [0.0])
    obs.GetInputPort("observed_system_output").FixValue(ctx, [np.nan])
    xdot = obs.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(xdot, dp.extended_model(A, B, C, N).A_e @ [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(obs.GetOutputPort("measurement_valid").Eval(ctx), [0.0])


def test_every_port_has_an_accessor():
    gain = dp.pi_observer_gain(A, C, N, 1e4)
    for obs in (PIObserver(A, B, C, N, gain.L), LuenbergerObserver(A, B, C, L_LUE)):
        for i in range(obs.num_input_ports()):
            name = obs.get_input_port(i).get_name()
            assert getattr(obs, f"get_{name}_input_port")().get_index() == i
        for i in range(obs.num_output_ports()):
            name = obs.get_output_port(i).get_name()
            assert getattr(obs, f"get_{name}_output_port")().get_index() == i
    guard = MeasurementGuard(1, 1)
    for i in range(guard.num_input_ports()):
        assert getattr(guard, f"get_{guard.get_input_port(i).get_name()}_input_port")().get_index() == i
    for i in range(guard.num_output_ports()):
        assert getattr(guard, f"get_{guard.get_output_port(i).get_name()}_output_port")().get_index() == i
    trusting = PIObserver(A, B, C, N, gain.L, measurement_policy="trust")
    with pytest.raises(RuntimeError, match=r"no measurement_valid output port \(measurement_policy='trust'"):
        trusting.get_measurement_valid_output_port()
    with pytest.raises(RuntimeError, match="input_size is 0, so there is no known_input port"):
        MeasurementGuard(1).get_known_input_input_port()


@pytest.mark.parametrize("cls", [PIObserver, LuenbergerObserver])
def test_help_of_the_constructor_shows_its_parameters(cls):
    doc = cls.__init__.__doc__
    assert "Parameters" in doc and "measurement_policy" in doc and "time_period" in doc
    assert "BuildInto" not in doc and "Diagram()" not in doc


def test_core_input_guard_on_the_stacked_input():
    """The guard the observers put on their core's [u; y] (p = 1, m = 2): a finite vector passes
    (also when its sum overflows), a non-finite y channel takes ŷ, a non-finite u raises
    naming the port; the AutoDiffXd copy passes w through and reports every channel valid."""
    from pydrake.autodiffutils import AutoDiffXd

    from drake_pio.errors import NonFiniteError
    from drake_pio.systems.observers import _CoreInputGuard_

    guard = _CoreInputGuard_[float](2, 1)
    ctx = guard.CreateDefaultContext()
    guard.GetInputPort("estimated_output").FixValue(ctx, [7.0, 8.0])
    out, valid = guard.GetOutputPort("guarded_input"), guard.GetOutputPort("measurement_valid")
    for w, want, ok in (([0.3, 1.0, 2.0], [0.3, 1.0, 2.0], [1.0, 1.0]),
                        ([1e308, 1e308, 1e308], [1e308, 1e308, 1e308], [1.0, 1.0]),
                        ([0.3, np.nan, 2.0], [0.3, 7.0, 2.0], [0.0, 1.0]),
                        ([0.3, 1.0, -np.inf], [0.3, 1.0, 8.0], [1.0, 0.0])):
        guard.GetInputPort("input").FixValue(ctx, w)
        np.testing.assert_array_equal(out.Eval(ctx), want)
        np.testing.assert_array_equal(valid.Eval(ctx), ok)
    guard.GetInputPort("input").FixValue(ctx, [np.nan, 1.0, 2.0])
    with pytest.raises(NonFiniteError, match="known input is not finite .* u = \\[nan\\]"):
        out.Eval(ctx)
    ad = guard.ToAutoDiffXd()
    actx = ad.CreateDefaultContext()
    ad.GetInputPort("input").FixValue(actx, [AutoDiffXd(v) for v in (0.3, 1.0, 2.0)])
    ad.GetInputPort("estimated_output").FixValue(actx, [AutoDiffXd(0.0)] * 2)
    assert [v.value() for v in ad.GetOutputPort("guarded_input").Eval(actx)] == [0.3, 1.0, 2.0]
    assert [v.value() for v in ad.GetOutputPort("measurement_valid").Eval(actx)] == [1.0, 1.0]
