"""The 3-mass spring chain (3.22): plant against numpy, scalar types, and the automatic
exact feedback linearization against the thesis's closed forms (3.25)–(3.26)."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize

from drake_pio.errors import NonFiniteError
from drake_pio.systems.spring_chain import (SpringChain, SpringChainDisturbances,
                                            SpringChainParameters, spring_chain_symbolic,
                                            thesis_decoupling_matrix, thesis_linearizing_control,
                                            third_observer_input, true_transformed_disturbances)

P = SpringChainParameters()
M, K, KP = 0.5, 217.0, 63.5


def _numpy_chain(x, u, d):
    """(3.22) written out once more, independently of the module."""
    x1, x2, x3 = x[:3]
    return np.array([x[3], x[4], x[5],
                     (K * (-2 * x1 + x2) + KP * (-x1 ** 3 + (x2 - x1) ** 3) + u[0] + d[0]) / M,
                     (K * (x1 - 2 * x2 + x3) + KP * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u[1] + d[1]) / M,
                     (K * (x2 - x3) + KP * (x2 - x3) ** 3 + d[2]) / M])


def test_parameters_are_the_thesis_values():
    assert (P.mass, P.stiffness, P.cubic_stiffness) == (0.5, 217.0, 63.5), "§3.4.2"
    D = SpringChainDisturbances()
    t = 0.3
    np.testing.assert_allclose(D.value(t), [5.0, 10 * np.sin(5 * t), 20 * np.sin(10 * t)])
    np.testing.assert_allclose(D.second_derivative(t), [0.0, -250 * np.sin(5 * t), -2000 * np.sin(10 * t)])


def test_ports_match_the_docstring_block():
    plant = SpringChain()
    assert plant.num_continuous_states() == 6, "3 masses: positions and velocities"
    assert [plant.get_input_port(i).get_name() for i in range(plant.num_input_ports())] == ["control"]
    assert [plant.get_output_port(i).get_name() for i in range(plant.num_output_ports())] == \
        ["state", "measured_output", "controlled_output", "disturbance"]
    for i in range(plant.num_output_ports()):
        assert not plant.HasDirectFeedthrough(0, i)
    doc = type(plant).__doc__
    for name in ["control", "state", "measured_output", "controlled_output", "disturbance"]:
        assert f"- {name}" in doc


@pytest.mark.parametrize("dist", [SpringChainDisturbances.none(), SpringChainDisturbances()])
def test_dynamics_and_outputs_against_numpy(dist):
    plant = SpringChain(disturbances=dist)
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u, t = rng.normal(size=6), rng.normal(size=2) * 10, rng.uniform(0, 10)
        ctx.SetTime(t)
        ctx.SetContinuousState(x)
        plant.get_control_input_port().FixValue(ctx, u)
        np.testing.assert_allclose(plant.EvalTimeDerivatives(ctx).CopyToVector(),
                                   _numpy_chain(x, u, dist.value(t)), rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(plant.get_measured_output_port().Eval(ctx), x[:3])
        np.testing.assert_array_equal(plant.get_controlled_output_port().Eval(ctx), x[[0, 2]])
        np.testing.assert_allclose(plant.get_disturbance_output_port().Eval(ctx), dist.value(t))


def test_scalar_conversion_and_linearization():
    plant = SpringChain()
    assert plant.ToAutoDiffXd() is not None and plant.ToSymbolic() is not None
    ctx = plant.CreateDefaultContext()
    plant.get_control_input_port().FixValue(ctx, [0.0, 0.0])
    lin = Linearize(plant, ctx)
    A_expected = np.zeros((6, 6))
    A_expected[:3, 3:] = np.eye(3)
    A_expected[3:, :3] = np.array([[-2, 1, 0], [1, -2, 1], [0, 1, -1]]) * K / M
    np.testing.assert_allclose(lin.A(), A_expected, atol=1e-12)
    np.testing.assert_allclose(lin.B()[3:], np.array([[1, 0], [0, 1], [0, 0]]) / M, atol=1e-15)


def test_non_finite_state_raises_with_time_and_state():
    plant = SpringChain()
    ctx = plant.CreateDefaultContext()
    ctx.SetTime(1.5)
    ctx.SetContinuousState([np.nan, 0, 0, 0, 0, 0])
    plant.get_control_input_port().FixValue(ctx, [0.0, 0.0])
    with pytest.raises(NonFiniteError, match=r"spring_chain: non-finite state or control at t = 1.5 s"):
        plant.EvalTimeDerivatives(ctx)


@pytest.mark.parametrize("field, value, match", [
    ("mass", 0.0, r"SpringChainParameters.mass must be in \(0"),
    ("stiffness", -1.0, r"SpringChainParameters.stiffness must be in \(0"),
    ("cubic_stiffness", float("nan"), "SpringChainParameters.cubic_stiffness must be in"),
])
def test_bad_parameters_raise(field, value, match):
    p = SpringChainParameters()
    setattr(p, field, value)
    with pytest.raises(ValueError, match=match):
        SpringChain(parameters=p)


def test_bad_disturbance_raises():
    with pytest.raises(TypeError, match="SpringChainDisturbances.d2_amplitude must be a real number"):
        SpringChain(disturbances=SpringChainDisturbances(d2_amplitude="10"))


def test_symbolic_model_matches_the_plant():
    f, g, h, x = spring_chain_symbolic()
    rng = np.random.default_rng(2)
    for _ in range(5):
        xv, uv = rng.normal(size=6), rng.normal(size=2)
        env = dict(zip(x, xv))
        fv = np.array([e.Evaluate(env) for e in f])
        gv = np.array([[e.Evaluate(env) for e in row] for row in g])
        np.testing.assert_allclose(fv + gv @ uv, _numpy_chain(xv, uv, [0, 0, 0]), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal([e.Evaluate(env) for e in h], xv[[0, 2]])


# ---- the automatic derivation (engineer B1's drake_pio.efl) against (3.25)–(3.26) ----------------

@pytest.fixture(scope="module")
def chain_efl():
    efl = pytest.importorskip("drake_pio.efl.derivation")
    return efl.exact_feedback_linearization(*spring_chain_symbolic())


def test_relative_degrees_and_internal_dimension(chain_efl):
    assert tuple(chain_efl.relative_degrees) == (2, 4), "(3.23) y1'' = v1 (erratum: not y1'); (3.24) y2^(4)"
    assert chain_efl.internal_dimension == 0, "6 states = 2 + 4: no internal dynamics in y coordinates"


def test_derivation_equals_the_closed_forms_at_100_random_states(chain_efl):
    rng = np.random.default_rng(3)
    X = rng.uniform(-1.0, 1.0, size=(100, 6)) * np.array([0.5, 0.5, 0.5, 5, 5, 5])
    V = rng.uniform(-1.0, 1.0, size=(100, 2)) * np.array([100.0, 1e4])
    U_thesis = thesis_linearizing_control(X, V)
    worst_u, worst_G = 0.0, 0.0
    for x, v, u_ref in zip(X, V, U_thesis):
        G, b = chain_efl.evaluate(x)
        u = np.linalg.solve(G, v - b)                          # (3.3)
        worst_u = max(worst_u, np.max(np.abs(u - u_ref) / np.maximum(np.abs(u_ref), 1e-300)))
        G_ref = thesis_decoupling_matrix(x)
        worst_G = max(worst_G, np.max(np.abs(G - G_ref)) / np.max(np.abs(G_ref)))
    assert worst_u < 1e-9, f"(3.25)-(3.26) vs automatic derivation: worst relative error {worst_u:.3g}"
    assert worst_G < 1e-9, f"Γ(x) vs diag(1/m, c(x)/m): worst relative error {worst_G:.3g}"


def test_true_eta2_holds_the_d3_second_derivative_that_3_24_omits():
    """Along any state, with u from the exact law: η2 = (3.24) + d3''/m (SPEC erratum)."""
    dist = SpringChainDisturbances()
    rng = np.random.default_rng(4)
    t = rng.uniform(0, 10, size=20)
    X = rng.normal(size=(20, 6)) * 0.3
    V = rng.normal(size=(20, 2)) * 100
    U = thesis_linearizing_control(X, V)
    eta, eta2_printed = true_transformed_disturbances(t, X, U, V, P, dist)
    np.testing.assert_allclose(eta[:, 0], dist.value(t)[0] / M, rtol=1e-10)       # (3.23)
    np.testing.assert_allclose(eta[:, 1], eta2_printed + dist.second_derivative(t)[2] / M, rtol=1e-8)
    np.testing.assert_allclose(eta[:, 2], dist.value(t)[1] / M, rtol=1e-10, atol=1e-10)   # η3 = d2/m
    np.testing.assert_allclose(third_observer_input(X[:, :3], U) + dist.value(t)[1] / M,
                               _numpy_chain(X.T, U.T, dist.value(t))[4], rtol=1e-10)
    assert np.max(np.abs(dist.second_derivative(t)[2] / M)) > 100, "the omitted term is not small"
