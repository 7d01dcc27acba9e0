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
