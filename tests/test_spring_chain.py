"""The 3-mass spring chain (3.22): plant against numpy, scalar types, and the automatic
exact feedback linearization against the thesis's closed forms (3.25)–(3.26)."""

import numpy as np
import pytest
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
    with pytest.raises(NonFiniteError, match=r"SpringChain: non-finite state or control at t = 1.5 s"):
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
    """Along any state, with u from the exact law: η2 = (3.24) + d3''/m (erratum: docs/decisions/thesis.md §7)."""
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


# ---- the closed loops of §3.4.2 (short runs; the full 10 s figures are the scenario's) ------------

import pickle  # noqa: E402

from drake_pio.builders import chain as bc  # noqa: E402
from drake_pio.scenarios import spring_chain as sc  # noqa: E402
from drake_pio.scenarios.base import load_scenario, registered_kinds  # noqa: E402
from drake_pio.systems.spring_chain import SpringChainEstimateMaps  # noqa: E402


def test_estimate_maps_against_numpy():
    maps = SpringChainEstimateMaps()
    assert [maps.get_input_port(i).get_name() for i in range(4)] == \
        ["measured_output", "chain_estimate", "second_mass_estimate", "control"]
    assert [maps.get_output_port(i).get_name() for i in range(2)] == \
        ["state_estimate", "third_observer_input"]
    ctx = maps.CreateDefaultContext()
    y, xi, c, u = [0.1, 0.2, 0.3], [9, 1.5, 9, 3.5, 9, 9], [9, 2.5], [1.0, 2.0]
    for port, val in zip(range(4), (y, xi, c, u)):
        maps.get_input_port(port).FixValue(ctx, val)
    np.testing.assert_array_equal(maps.get_state_estimate_output_port().Eval(ctx),
                                  [0.1, 0.2, 0.3, 1.5, 2.5, 3.5])
    v3 = (K * (0.1 - 0.4 + 0.3) + KP * (0.1 ** 3 - 0.1 ** 3) + 2.0) / M
    np.testing.assert_allclose(maps.get_third_observer_input_output_port().Eval(ctx), [v3])
    maps.get_input_port(3).FixValue(ctx, [np.nan, 0.0])
    maps.get_input_port(0).FixValue(ctx, [np.inf, 0.0, 0.0])
    with pytest.raises(NonFiniteError, match="non-finite third observer input v3 at t = 0"):
        maps.get_third_observer_input_output_port().Eval(ctx)


def test_luenberger_poles_have_the_pio_bandwidth():
    from drake_pio.design.placement import butterworth_poles, luenberger_poles_matching
    p = butterworth_poles(4, 100.0)
    np.testing.assert_allclose(np.abs(p), 100.0)
    assert np.all(p.real < 0) and np.allclose(np.sort_complex(p), np.sort_complex(p.conj()))
    from drake_pio.design import pi_observer_gain
    from drake_pio.efl import integrator_chain
    A, _, C, N = integrator_chain(4)
    pio = pi_observer_gain(A, C, N, 1e24).observer_poles
    np.testing.assert_allclose(np.abs(luenberger_poles_matching(4, 1e24)),
                               np.exp(np.mean(np.log(np.abs(pio)))), rtol=1e-12)
    np.testing.assert_allclose(np.abs(pio), 1e24 ** 0.1, rtol=1e-3), "PIO radius q^(1/10) on the 4-chain"


@pytest.fixture(scope="module")
def short_runs():
    return {(c, d): sc.simulate_chain_case(c, d, duration=1.0)
            for c in ("pio", "luenberger") for d in (False, True)}


def test_nominal_loops_follow_the_designed_linear_response(short_runs):
    """Exact model, exact initial estimates: both loops are (s+10)^2 and (s+50)^4 (docs/decisions/thesis.md §7)."""
    for c in ("pio", "luenberger"):
        r = short_runs[(c, False)]
        assert r["status"] == "ok", r["status"]
        t = r["t"]
        e1 = -0.25 * (1 + 10 * t) * np.exp(-10 * t)
        w = 50 * t
        e3 = -0.3 * np.exp(-w) * (1 + w + w ** 2 / 2 + w ** 3 / 6)
        np.testing.assert_allclose(r["e"][:, 0], e1, atol=2e-5)
        np.testing.assert_allclose(r["e"][:, 1], e3, atol=2e-5)
        # nothing left to estimate: η = y^(r) - v vanishes up to the integration error
        assert np.max(np.abs(r["eta"][:, :2]), axis=0) @ [1, 1] < 1e-7 * np.max(np.abs(r["v"]))
        assert np.max(np.abs(r["eta"][:, 2])) < 1e-9
    np.testing.assert_allclose(short_runs[("pio", False)]["e"], short_runs[("luenberger", False)]["e"],
                               atol=1e-6), "EFL-PIO and EFL-Lue coincide (to RK3's error, 5e-7 measured)"


def test_disturbed_loops_pio_estimates_and_rejects_lue_does_not(short_runs):
    pio, lue = short_runs[("pio", True)], short_runs[("luenberger", True)]
    assert pio["status"] == "ok" and lue["status"] == "ok"
    late = pio["t"] >= 0.5
    np.testing.assert_allclose(pio["eta_hat"][late, 0], 5.0 / M, rtol=0.02), "η1 = d1/m = 10"
    # η2 (with d3''/m) and η3 = d2/m: relative RMS errors measured 0.127 and 0.051 — the lag of
    # observers of radius 251 and 215 rad/s on the 10 rad/s and 5 rad/s disturbances
    for i, bound in ((1, 0.2), (2, 0.1)):
        err = np.sqrt(np.mean((pio["eta_hat"][late, i] - pio["eta"][late, i]) ** 2))
        rel = err / np.sqrt(np.mean(pio["eta"][late, i] ** 2))
        assert rel < bound, f"η{i + 1} relative RMS error {rel:.3g}"
    dev_pio = np.max(np.abs(pio["e"] - short_runs[("pio", False)]["e"]), axis=0)
    dev_lue = np.max(np.abs(lue["e"] - short_runs[("luenberger", False)]["e"]), axis=0)
    assert np.all(dev_pio < 5e-3), f"EFL-PIO response moved by {dev_pio} m under the disturbances"
    assert np.all(dev_lue > 10 * dev_pio), f"EFL-Lue moved by {dev_lue} m, EFL-PIO by {dev_pio} m"
    # EFL-Lue: the constant η1 = d1/m leaves the offset η (1/K1 + 1/l2 + K2 l1 / (K1 l2)) — the
    # d1/(m·100) = 0.1 m of (3.30) plus the biased Luenberger estimates (ŷ1 = y1 - η/l2,
    # ŷ1' = -l1 η / l2) that (3.12) feeds back
    (K1, K2), (l1, l2) = lue["K"][0].ravel(), lue["L"][0].ravel()
    eta1 = 5.0 / M
    assert lue["e"][-1, 0] == pytest.approx(eta1 * (1 / K1 + 1 / l2 + K2 * l1 / (K1 * l2)), rel=0.01)
    assert np.max(np.abs(lue["e"][late, 1])) > 10 * np.max(np.abs(pio["e"][late, 1]))


def test_pk_case_is_plain_picklable_data():
    row = sc.chain_pk_case("luenberger", True, 1.0, window=0.2)
    assert pickle.loads(pickle.dumps(row)) == row
    assert row["status"] == "ok" and row["input_energy"] > 0 and row["error_energy"] > 0
    cases = sc.pk_cases(["pio"], [0.5, 1.0], window=0.2)
    assert len(cases) == 4 and all(isinstance(v, (str, bool, float, list)) for kw in cases
                                   for v in kw.values())


def test_family_of_gains_scales_the_thesis_poles():
    assert bc.scaled_controller_poles(1.0) == [[-10.0, -10.0], [-50.0] * 4], "(3.30)-(3.31)"
    assert bc.scaled_controller_poles(2.0)[1] == [-100.0] * 4
    with pytest.raises(ValueError, match=r"pole_scale must be in \(0"):
        bc.scaled_controller_poles(0.0)


def test_unstable_explicit_step_is_refused():
    with pytest.raises(ValueError, match=r"fixed step 0.002 s with runge_kutta3 is unstable .* need step"):
        bc.check_explicit_step(sc.default_simulator(1.0), [1e20, 1e24, 1e14])
    bc.check_explicit_step(sc.default_simulator(1.0), bc.DEFAULT_Q)


@pytest.mark.parametrize("field, value, exc, match", [
    ("controller", "lqr", ValueError, "controller must be one of"),
    ("comparison", "pio", ValueError, "comparison must be '' or the other controller"),
    ("observer_q", [1e14, 1e24], ValueError, "observer_q must have 3 entries"),
    ("observer_q", [1e14, 0.5, 1e14], ValueError, r"observer_q\[1\] must be in \[1, 1e\+30\]"),
    ("pk_controllers", ["pid"], ValueError, "pk_controllers must be a subset"),
    ("luenberger_shape", "chebyshev", ValueError, "luenberger_shape must be one of"),
    ("pk_window", -1.0, ValueError, r"pk_window must be in \(0"),
])
def test_bad_scenario_config_raises(field, value, exc, match):
    cfg = sc.ChainEflScenario()
    setattr(cfg, field, value)
    with pytest.raises(exc, match=match):
        cfg.validate()


def test_scenario_files_load():
    assert "chain_efl" in registered_kinds()
    for name, ctrl in (("chain_efl_pio", "pio"), ("chain_efl_lue", "luenberger")):
        kind, cfg = load_scenario(f"diagrams/{name}.yaml")
        assert kind == "chain_efl" and cfg.validate().controller == ctrl
        assert list(cfg.references) == [0.25, 0.3] and cfg.disturbances == SpringChainDisturbances()


def test_removed_pk_workers_key_is_rejected(tmp_path):
    """The P_K family runs through the sweep engine (run_family): no private pool, no key."""
    f = tmp_path / "chain.yaml"
    f.write_text(open("diagrams/chain_efl_pio.yaml").read() + "pk_workers: 2\n")
    with pytest.raises(ValueError, match=r"chain.yaml: .*\['pk_workers'\] were unknown"):
        load_scenario(f)


def test_bad_controller_name_raises_before_building():
    from drake_pio.builders.chain import ChainLoopConfig, make_chain_diagram
    with pytest.raises(ValueError, match="controller must be one of"):
        make_chain_diagram(ChainLoopConfig(controller="lue"), disturbed=False)


def test_scenario_run_writes_figures_metrics_and_claims(tmp_path):
    cfg = sc.ChainEflScenario(pk_pole_scales=[1.0], pk_window=0.6, rms_start=0.3,
                              steady_state_window=0.1, simulator=sc.default_simulator(0.6))
    res = sc.run(cfg, tmp_path)
    stems = sorted(p.stem for p in res.figures)
    assert stems == ["fig3_6_chain_efl_pio", "fig3_7_chain_efl_pio", "fig3_8_chain_efl_pio",
                     "fig3_9_chain_efl_pio", "fig3_9_eta_chain_efl_pio"]
    assert all(p.exists() for p in res.figures + res.data)
    labels = [r["case"] for r in res.metrics]
    assert labels[:4] == ["EFL-PIO, nominal", "EFL-PIO, disturbed", "EFL-Lue, nominal", "EFL-Lue, disturbed"]
    assert len(labels) == 4 + 4, "4 runs + 2 controllers x 2 cases x 1 gain of P_K"
    assert any("∫e² with disturbances / without" in n for n in res.notes)
    found = sc.claims(res)
    assert {c["verdict"] for c in found} <= {"reproduced", "not reproduced", "partly reproduced",
                                             "measured, see the figure", "holds",
                                             "does not hold: the figure and the claims use the exact integrals"}
    assert len(found) == 8 and all(c["measured"] for c in found)
    forces = [c for c in found if c["reference"].startswith("Fig. 3.9,")]
    assert len(forces) == 1 and "d̂3 through (3.24)" in forces[0]["measured"]


@pytest.mark.parametrize("x, u, v, match", [
    (np.zeros((3, 5)), np.zeros((3, 2)), np.zeros((3, 2)), r"x must have 6 columns \(states"),
    (np.zeros((3, 6)), np.zeros((2, 2)), np.zeros((3, 2)), r"u must have 3 rows \(one per sample of t\)"),
    (np.zeros((3, 6)), np.zeros((3, 2)), np.full((3, 2), np.nan), "v must be finite"),
])
def test_true_transformed_disturbances_rejects_bad_samples(x, u, v, match):
    with pytest.raises(ValueError, match=match):
        true_transformed_disturbances([0.0, 0.1, 0.2], x, u, v)


@pytest.mark.parametrize("shape", ["butterworth", "real"])
def test_chain_builder_uses_the_matched_luenberger_rule_of_its_config(shape):
    from drake_pio.builders.base import BuiltDiagram
    from drake_pio.design import pi_observer_gain
    from drake_pio.design.placement import (chain_observer_gain, integrator_chain,
                                            matched_luenberger_poles)
    cfg = bc.ChainLoopConfig(controller="luenberger", luenberger_shape=shape)
    built = bc.make_chain_diagram(cfg, disturbed=False)
    assert isinstance(built, BuiltDiagram) and built.diagram.get_name() == "chain_efl_lue_nominal"
    assert {"plant", "controller", "third_observer", "estimate_maps"} <= set(built.parts)
    assert "eta_hat" not in built.loggers and {"x", "u", "v", "ref"} <= set(built.loggers)
    for r, q, L in zip((2, 4, 2), cfg.observer_q, built.parts["controller"].observer_gains
                       + [built.parts["third_observer"].L]):
        A, _, C, N = integrator_chain(r)
        want = chain_observer_gain(matched_luenberger_poles(pi_observer_gain(A, C, N, q), r,
                                                            shape=shape))
        np.testing.assert_array_equal(L, want)


def test_pk_integrals_do_not_depend_on_the_log_period():
    """P_K (3.32) is integrated as diagram states: a 5x coarser log leaves it unchanged, while
    the trapezoid over the logged samples moves (the start-up transient of u at pole scale 2)."""
    from drake_pio.design.criterion import performance_criterion
    runs = [sc.simulate_chain_case("pio", False, pole_scale=2.0, duration=0.3, log_period=p)
            for p in (2e-3, 1e-2)]
    assert all(r["status"] == "ok" and r["t_end"] == pytest.approx(0.3) for r in runs)
    a, b = runs
    assert b["int_u2"] == pytest.approx(a["int_u2"], rel=1e-9)
    assert b["int_e2"] == pytest.approx(a["int_e2"], rel=1e-9)
    trap = [performance_criterion(r["t"], r["u"], r["e"]).input_energy for r in runs]
    assert abs(trap[1] / trap[0] - 1) > 0.5, f"the logged trapezoid moved only {trap}"
    assert abs(trap[0] / a["int_u2"] - 1) > 0.05, "the 2 ms trapezoid is biased at scale 2"


def test_recovered_forces_invert_3_23_3_29_and_carry_the_3_24_erratum():
    from drake_pio.systems.spring_chain import recovered_disturbance_forces
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.1, size=(50, 6))
    t = np.linspace(0.0, 1.0, 50)
    d1, d2, d3 = 5.0 + 0 * t, 10 * np.sin(5 * t), 20 * np.sin(10 * t)
    c = K / M + 3 * KP / M * (x[:, 1] - x[:, 2]) ** 2
    dd3 = -100.0 * d3
    eta = np.stack([d1 / M, c * (d2 - d3) / M + dd3 / M, d2 / M], axis=1)  # the true η
    d_hat = recovered_disturbance_forces(x, eta, P)
    np.testing.assert_allclose(d_hat[:, 0], d1, rtol=1e-13)
    np.testing.assert_allclose(d_hat[:, 1], d2, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(d_hat[:, 2], d3 * (1 + 100.0 / c), rtol=1e-12, atol=1e-12)
    eta_printed = eta.copy()
    eta_printed[:, 1] = c * (d2 - d3) / M
    np.testing.assert_allclose(recovered_disturbance_forces(x, eta_printed, P)[:, 2], d3,
                               atol=1e-12), "exact when η2 is (3.24) as printed"
    with pytest.raises(ValueError, match=r"eta_hat must have shape \(N, 3\), got \(50, 2\)"):
        recovered_disturbance_forces(x, eta[:, :2], P)


def test_explicit_luenberger_poles_and_the_closed_form_offset():
    """EFL-Lue with (s+30)^2, (s+150)^4, (s+30)^2: the gains have those poles and the x1
    offset follows η1 (1/K0 + 1/l2 + K1 l1/(K0 l2)) = 0.2444 m (0.113 m with the matched rule)."""
    from drake_pio.design.placement import chain_observer_gain
    r = sc.simulate_chain_case("luenberger", True, duration=1.5, luenberger_poles=[30, 150, 30])
    assert r["status"] == "ok", r["status"]
    np.testing.assert_allclose(r["L"][0], chain_observer_gain([-30.0, -30.0]))
    np.testing.assert_allclose(r["L"][1], chain_observer_gain([-150.0] * 4))
    predicted = sc.lue_offset_prediction(r, 5.0 / M)
    assert predicted == pytest.approx(0.2444, abs=1e-4)
    assert r["e"][-1, 0] == pytest.approx(predicted, rel=0.01)
    with pytest.raises(ValueError, match=r"luenberger_poles\[1\] must be in \(0"):
        bc.ChainLoopConfig(controller="luenberger", luenberger_poles=[30, -1, 30]).validate()


def test_claims_read_the_values_not_the_case_labels():
    from drake_pio.scenarios.base import ScenarioResult

    def run(controller, disturbed, int_e2, alternative=None, ss=0.001):
        r = dict(controller=controller, disturbed=disturbed, alternative=alternative, ok=True,
                 int_e2=int_e2, int_u2=1.0, ss_err_x1=ss, ss_err_x3=ss, rel_rms_eta2=float("nan"),
                 gain_d3=float("nan"))
        if controller == "luenberger" and disturbed:
            r.update(lue_gains="some gains", x1_offset_closed_form=ss, x1_offset_floor=0.1)
        return r

    runs = [run("pio", False, 0.013), run("pio", True, 0.0128), run("luenberger", False, 0.013),
            run("luenberger", True, 0.134, ss=0.113),
            run("luenberger", True, 0.3, alternative=[30.0, 150.0, 30.0], ss=0.244)]
    pk = [dict(controller=c, disturbed=d, pole_scale=s, input_energy=1.0 + s,
               error_energy=(0.01 / s) * (1.0 if c == "pio" or not d else 5.0))
          for c in ("pio", "luenberger") for d in (False, True) for s in (0.5, 1.0, 2.0)]
    for r in pk:
        r.update(input_energy_log=r["input_energy"] * (1.2 if r["pole_scale"] == 2.0 else 1.0),
                 error_energy_log=r["error_energy"])
    metrics = [{"case": "relabelled x99", "int_e2": 1e9}]
    found = sc.claims(ScenarioResult("chain", metrics=metrics, values={"runs": runs, "pk": pk}))
    verdicts = {c["claim"][:40]: c["verdict"] for c in found}
    assert list(verdicts.values()) == ["reproduced", "reproduced", "reproduced", "reproduced",
                                       "does not hold: the figure and the claims use the exact integrals",
                                       "not reproduced"], verdicts
    assert "∫u² 20 %" in found[4]["measured"] and "pole scale 2" in found[4]["measured"]
    assert "0.244" in found[1]["measured"], "the alternative Luenberger gains are reported"
    runs[1]["int_e2"] = 0.05          # EFL-PIO moved by the disturbances: the verdict follows
    assert sc.claims(ScenarioResult("chain", values={"runs": runs, "pk": pk}))[0]["verdict"] == "not reproduced"
