"""The C++ realisations of :func:`drake_pio.systems.native.native_system` equal the Python
systems (docs/decisions/native-loops.md): derivatives and outputs at random states and
inputs, and a short closed loop of each builder."""

import numpy as np
import pytest

from drake_pio.efl import exact_feedback_linearization
from drake_pio.systems.efl_feedback import ExactLinearizingFeedback
from drake_pio.systems.flexible_joint_arm import (ArmCoordinateMaps, FlexibleJointArm,
                                                  FlexibleJointArmParameters, arm_symbolic)
from drake_pio.systems.native import native_system
from drake_pio.systems.spring_chain import (SpringChain, SpringChainDisturbances,
                                            SpringChainEstimateMaps, spring_chain_symbolic)


def _systems():
    truth = FlexibleJointArmParameters().with_link_inertia_factor(0.75)
    return {
        "spring_chain": SpringChain(disturbances=SpringChainDisturbances()),
        "chain_maps": SpringChainEstimateMaps(),
        "chain_feedback": ExactLinearizingFeedback(exact_feedback_linearization(*spring_chain_symbolic())),
        "arm": FlexibleJointArm(truth),
        "arm_maps": ArmCoordinateMaps(FlexibleJointArmParameters()),
        "arm_feedback": ExactLinearizingFeedback(exact_feedback_linearization(*arm_symbolic())),
    }


@pytest.mark.parametrize("key", list(_systems()))
def test_native_equals_python_at_random_points(key):
    py = _systems()[key]
    cpp = native_system(py)
    assert [cpp.get_input_port(i).get_name() for i in range(cpp.num_input_ports())] == \
        [py.get_input_port(i).get_name() for i in range(py.num_input_ports())]
    assert [cpp.get_output_port(i).get_name() for i in range(cpp.num_output_ports())] == \
        [py.get_output_port(i).get_name() for i in range(py.num_output_ports())]
    rng = np.random.default_rng(7)
    for _ in range(5):
        cp, cc = py.CreateDefaultContext(), cpp.CreateDefaultContext()
        t = rng.uniform(0.0, 10.0)
        cp.SetTime(t)
        cc.SetTime(t)
        n = cp.num_continuous_states()
        if n:
            x = rng.normal(size=n)
            cp.SetContinuousState(x)
            cpp.core.GetMyMutableContextFromRoot(cc).SetContinuousState(x)
        for i in range(py.num_input_ports()):
            u = rng.normal(size=py.get_input_port(i).size())
            py.get_input_port(i).FixValue(cp, u)
            cpp.get_input_port(i).FixValue(cc, u)
        for k in range(py.num_output_ports()):
            np.testing.assert_allclose(cpp.get_output_port(k).Eval(cc), py.get_output_port(k).Eval(cp),
                                       rtol=1e-12, atol=1e-12)
        if n:
            # the plant's only state is its core's: the diagram's derivatives are the core's
            assert cc.num_continuous_states() == n
            np.testing.assert_allclose(cpp.EvalTimeDerivatives(cc).CopyToVector(), py.EvalTimeDerivatives(cp).CopyToVector(),
                                       rtol=1e-12, atol=1e-12)


def test_native_system_refuses_a_python_only_system():
    from drake_pio.systems.efl_feedback import StateBoundMonitor
    with pytest.raises((RuntimeError, ValueError)):
        native_system(StateBoundMonitor(2, 1.0))


def _run(built, duration):
    from pydrake.systems.analysis import Simulator
    from drake_pio.simulation import run_simulation
    settings = built.config.simulator
    settings.duration = duration
    sim = Simulator(built.diagram)
    run_simulation(built.diagram, settings, simulator=sim)
    ctx = sim.get_context()
    return ({k: v.value(ctx) for k, v in built.parts["integrals"].items()},
            built.parts["plant"].GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector())


def test_native_chain_loop_equals_python_loop():
    """0.3 s of the disturbed EFL-PIO chain loop (fixed-step RK3 2 ms): the same numbers."""
    from drake_pio.builders.chain import ChainLoopConfig, make_chain_diagram
    runs = [_run(make_chain_diagram(ChainLoopConfig(), native=native), 0.3) for native in (False, True)]
    assert isinstance(make_chain_diagram(ChainLoopConfig()).parts["plant"].source, SpringChain)
    (ip, xp), (ic, xc) = runs
    assert ip["int_u2"] > 0 and ip["int_e2"] > 0
    for k in ip:
        assert ic[k] == pytest.approx(ip[k], rel=1e-9)
    np.testing.assert_allclose(xc, xp, rtol=1e-9, atol=1e-12)


def test_native_arm_loop_equals_python_loop():
    """0.05 s of the disturbed arm loop after the reference step (error-controlled RK3 1e-4):
    equal to well within the integrator's accuracy."""
    from drake_pio.builders.arm import make_arm_diagram
    from drake_pio.scenarios.base import load_scenario
    _, config = load_scenario("arm_efl_pio")
    config.reference_step_time = 0.0   # the step inside the short window
    runs = [_run(make_arm_diagram(config, "disturbed", native=native), 0.05) for native in (False, True)]
    (ip, xp), (ic, xc) = runs
    assert ip["int_e2"] > 0
    for k in ip:
        assert ic[k] == pytest.approx(ip[k], rel=1e-6)
    np.testing.assert_allclose(xc, xp, rtol=1e-6, atol=1e-9)
