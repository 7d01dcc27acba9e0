"""The elastic FEM beam (thesis §2.5, (2.43)–(2.46)), its comparison diagram and scenario metrics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.symbolic import Expression, Variable
from pydrake.systems.primitives import Linearize
from pydrake.autodiffutils import AutoDiffXd

from drake_pio.builders.beam import (ApiObserverSettings, BeamComparisonConfig,
                                     make_beam_comparison_diagram)
from drake_pio.errors import NonFiniteError
from drake_pio.scenarios.base import load_scenario
from drake_pio.scenarios.beam import BeamScenario, contact_force_metrics, contact_pulses
from drake_pio.simulation import SimulatorSettings, log_arrays, run_simulation
from drake_pio.systems.beam import (DISTURBANCE_SCALE, BeamParameters, ContactParameters,
                                    ElasticBeam, ElasticBeam_, beam_model,
                                    cantilever_natural_frequencies, contact_acceleration)


@pytest.fixture(scope="module")
def model():
    return beam_model()


# ------------------------------------------------------------------ FEM model

def test_dimensions_and_structure(model):
    assert model.A.shape == (20, 20), "beam: 10 DOF, 20 states"
    assert model.M.shape == model.K.shape == (10, 10)
    np.testing.assert_array_equal(model.A[:10, 10:], np.eye(10))
    np.testing.assert_array_equal(model.A[:10, :10], np.zeros((10, 10)))
    np.testing.assert_allclose(model.D, 1e-4 * model.K)
    np.testing.assert_allclose(model.M, model.M.T, rtol=0, atol=1e-18)
    assert np.linalg.eigvalsh(model.M).min() > 0 and np.linalg.eigvalsh(model.K).min() > 0
    assert model.C.shape == (2, 20) and model.C[0, 2] == 1 and model.C[1, 6] == 1  # x3, x7 (1-based)
    assert model.N[18, 0] == DISTURBANCE_SCALE and np.count_nonzero(model.N) == 1  # 1000 e_19
    assert model.tip_index == 8 and model.tip_velocity_index == 18
    assert BeamParameters().area == pytest.approx(125.0), "thesis: 125 mm^2"


def test_static_tip_deflection_is_exact(model):
    # Cubic Hermite elements reproduce the static cantilever exactly: w_tip = F L^3 / (3 E I).
    p = BeamParameters()
    f = np.zeros(10)
    f[8] = 1.0                                            # 1 N at the tip
    w = np.linalg.solve(model.K, f)
    assert w[8] == pytest.approx(p.length ** 3 / (3 * p.youngs_modulus * p.second_moment), rel=1e-12)


@pytest.mark.parametrize("mode", [0, 1])
def test_first_two_natural_frequencies_match_the_cantilever(model, mode):
    exact = cantilever_natural_frequencies(modes=2)[mode]
    assert model.natural_frequencies[mode] == pytest.approx(exact, rel=1e-2), \
        f"mode {mode + 1}: FEM {model.natural_frequencies[mode]:.3f} vs analytical {exact:.3f} rad/s"


def test_first_frequency_is_17_4_hz(model):
    assert model.natural_frequencies[0] / (2 * np.pi) == pytest.approx(17.40, abs=0.01)


def test_damping_is_light(model):
    zeta = 1e-4 * model.natural_frequencies[:2] / 2
    assert zeta[0] < 0.01 and zeta[1] < 0.05
    assert np.linalg.eigvals(model.A).real.max() < 0


def test_test_rig_model():
    rig = beam_model(outputs=(7, 9), excitation="disturbance_channel")
    assert rig.C[0, 6] == 1 and rig.C[1, 8] == 1
    np.testing.assert_array_equal(rig.B, rig.N)


@pytest.mark.parametrize("kwargs, match", [
    (dict(outputs=(0, 7)), "outputs must be distinct 1-based"),
    (dict(outputs=(3, 3)), "outputs must be distinct 1-based"),
    (dict(outputs=(3, 21)), r"\[1, 20\]"),
    (dict(excitation="hammer"), "excitation must be"),
])
def test_bad_model_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        beam_model(**kwargs)


@pytest.mark.parametrize("field, value, match", [
    ("element_length", -98.0, "element_length must be in"),
    ("youngs_modulus", 0.0, "youngs_modulus must be in"),
    ("damping_xi", -1e-4, "damping_xi must be in"),
    ("density", float("nan"), "density must be in"),
    ("n_elements", 0, "n_elements must be an integer >= 1"),
])
def test_bad_beam_parameters(field, value, match):
    with pytest.raises(ValueError, match=match):
        beam_model(dataclasses.replace(BeamParameters(), **{field: value}))


# ------------------------------------------------------------------ contact law (2.46)

@pytest.mark.parametrize("x9, expected", [
    (0.5, 0.0), (0.9999, 0.0),
    (1.0, -3.8e6 * (5e-4) ** 2),
    (1.05, -3.8e6 * (0.05 + 5e-4) ** 2),
    (1.2, -3.8e6 * (0.2 + 5e-4) ** 2),
])
def test_contact_law(x9, expected):
    assert contact_acceleration(x9, 0.0, ContactParameters()) == pytest.approx(expected, rel=1e-12)


def test_hysteretic_contact_is_larger_on_loading():
    c = ContactParameters(gap=2.15, hysteresis=4e-3)
    loading = contact_acceleration(2.2, 100.0, c)
    unloading = contact_acceleration(2.2, -100.0, c)
    elastic = contact_acceleration(2.2, 0.0, c)
    assert loading < elastic < unloading <= 0.0
    assert contact_acceleration(2.2, -1e4, c) == 0.0, "never pulls the tip"
    assert contact_acceleration(2.1, 100.0, c) == 0.0


def test_contact_law_symbolic_and_autodiff():
    x, v = Variable("x9"), Variable("v9")
    e = contact_acceleration(Expression(x), Expression(v), ContactParameters())
    assert e.Evaluate({x: 1.05, v: 0.0}) == pytest.approx(-3.8e6 * 0.0505 ** 2)
    assert e.Evaluate({x: 0.9, v: 0.0}) == 0.0
    a = contact_acceleration(AutoDiffXd(1.05, [1.0]), AutoDiffXd(0.0, [0.0]), ContactParameters())
    assert a.derivatives()[0] == pytest.approx(-2 * 3.8e6 * 0.0505)


# ------------------------------------------------------------------ plant system

def _context(beam, x, u=0.0):
    ctx = beam.CreateDefaultContext()
    beam.get_input_port(0).FixValue(ctx, [u])
    ctx.SetContinuousState(x)
    return ctx


def test_ports(model):
    beam = ElasticBeam(model)
    assert [beam.get_input_port(i).get_name() for i in range(beam.num_input_ports())] == ["excitation"]
    assert [beam.get_output_port(i).get_name() for i in range(beam.num_output_ports())] == \
        ["state", "measured_output", "contact_disturbance"]
    assert beam.num_continuous_states() == 20
    assert beam.get_state_output_port().size() == 20
    assert beam.get_measured_output_port().size() == 2
    for i in range(3):
        assert not beam.HasDirectFeedthrough(0, i), "outputs depend on the state only"
    # the docstring's port block lists these ports
    doc = ElasticBeam_[float].__doc__ or ElasticBeam.__doc__
    for name in ("excitation", "state", "measured_output", "contact_disturbance"):
        assert f"- {name}" in doc


def test_dynamics_against_numpy(model):
    beam = ElasticBeam(model)
    rng = np.random.default_rng(3)
    x = rng.normal(size=20) * 0.1
    x[8] = 1.03                                          # in contact
    ctx = _context(beam, x, u=0.7)
    xdot = beam.EvalTimeDerivatives(ctx).CopyToVector()
    expected = model.A @ x + model.B[:, 0] * 0.7
    expected[18] += -3.8e6 * (0.03 + 5e-4) ** 2
    np.testing.assert_allclose(xdot, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(beam.get_measured_output_port().Eval(ctx), [x[2], x[6]])
    assert beam.get_contact_disturbance_output_port().Eval(ctx)[0] == \
        pytest.approx(-3.8e6 * 0.0305 ** 2 / 1000.0)


def test_scalar_conversion_and_linearize(model):
    beam = ElasticBeam(model)
    x = np.zeros(20)
    x[8] = 1.05
    ctx = _context(beam, x)
    lin = Linearize(beam, ctx, input_port_index=beam.get_input_port(0).get_index(),
                    output_port_index=beam.get_output_port(0).get_index(), equilibrium_check_tolerance=1e12)
    dA = lin.A() - model.A
    assert dA[18, 8] == pytest.approx(-2 * 3.8e6 * 0.0505)
    dA[18, 8] = 0.0
    assert np.abs(dA).max() < 1e-6 * np.abs(model.A).max()
    np.testing.assert_allclose(lin.B(), model.B, atol=1e-12)
    # out of contact the linearisation is the FEM model itself
    lin0 = Linearize(beam, _context(beam, np.zeros(20)))
    np.testing.assert_allclose(lin0.A(), model.A, rtol=1e-12, atol=1e-9)
    sym = beam.ToSymbolic()
    assert sym.num_continuous_states() == 20
    ad = beam.ToAutoDiffXd()
    assert ad.num_input_ports() == 1


def test_plant_rejects_bad_inputs(model):
    with pytest.raises(TypeError, match="model must be a BeamModel"):
        ElasticBeam(model.A)
    with pytest.raises(TypeError, match="contact must be a ContactParameters"):
        ElasticBeam(model, {"gap": 1.0})
    with pytest.raises(ValueError, match="ContactParameters.stiffness must be in"):
        ElasticBeam(model, ContactParameters(stiffness=-1.0))
    beam = ElasticBeam(model)
    ctx = _context(beam, np.zeros(20))
    with pytest.raises(ValueError, match="beam x0 must have 20 rows"):
        beam.set_initial_state(ctx, np.zeros(19))
    bad = np.zeros(20)
    bad[4] = np.nan
    ctx.SetContinuousState(bad)
    with pytest.raises(NonFiniteError, match="non-finite derivative"):
        beam.EvalTimeDerivatives(ctx)


# ------------------------------------------------------------------ contact metrics

def test_contact_pulses_and_metrics():
    t = np.arange(0, 0.1, 1e-4)
    d = np.where((t > 0.02) & (t < 0.026), -50 * np.sin(np.pi * (t - 0.02) / 0.006), 0.0)
    assert contact_pulses(d) == [(201, 260)]
    late = np.interp(t - 1e-3, t, d)                     # the estimate 1 ms late
    m = contact_force_metrics(t, d, late, np.zeros_like(t), np.full_like(t, 0.01))
    assert m["delay_ms"] == pytest.approx(1.0, abs=0.11)
    assert m["detected"] == "1/1" and m["pulses"] == 1
    assert m["x9_rms"] == pytest.approx(0.01)
    assert m["d_rms_free"] > 0
    exact = contact_force_metrics(t, d, d, t * 0, t * 0)
    assert exact["d_rms_contact"] == 0.0 and exact["delay_ms"] == pytest.approx(0.0, abs=1e-9)
    never = contact_force_metrics(t, d, 0 * d, t * 0, t * 0)
    assert np.isnan(never["delay_ms"]) and never["detected"] == "0/1"
    with pytest.raises(ValueError, match="one length"):
        contact_force_metrics(t, d, d[:-1], t, t)


def test_noise_crossings_are_not_detections():
    """An estimate that crosses half the pulse before the truth does, or is already beyond it
    just before the pulse, is noise: not a detection with a negative delay."""
    t = np.arange(0, 0.1, 1e-4)
    d = np.where((t > 0.02) & (t < 0.026), -50 * np.sin(np.pi * (t - 0.02) / 0.006), 0.0)
    noisy = np.random.default_rng(0).normal(0.0, 40.0, t.size)      # swamps a 50 m/s² pulse
    m = contact_force_metrics(t, d, noisy, t * 0, t * 0)
    assert m["detected"] == "0/1" and m["noise_crossings"] == 1 and np.isnan(m["delay_ms"])
    early = np.interp(t + 1e-3, t, d)                     # "1 ms ahead of the truth"
    m = contact_force_metrics(t, d, early, t * 0, t * 0)
    assert m["detected"] == "0/1" and m["noise_crossings"] == 1
    late = np.interp(t - 1e-3, t, d)
    m = contact_force_metrics(t, d, late, t * 0, t * 0)
    assert m["detected"] == "1/1" and m["noise_crossings"] == 0


# ------------------------------------------------------------------ diagram and closed loop

def _short_config(**kw):
    c = BeamComparisonConfig(q_values=[1e16], log_period=1e-4,
                             simulator=SimulatorSettings(duration=0.45, config=SimulatorConfig(
                                                             integration_scheme="radau3", accuracy=1e-3, max_step_size=1e-3)))
    return dataclasses.replace(c, **kw)


@pytest.mark.parametrize("kw, exc, match", [
    (dict(noise_gains=[0.3]), ValueError, "noise_gains must have 2 entries"),
    (dict(noise_std=-1.0), ValueError, "noise_std must be in"),
    (dict(time_period=-1e-4), ValueError, "time_period must be in"),
    (dict(q_values=[], api=[]), ValueError, "no observers"),
    (dict(q_values=[1e40]), ValueError, "q"),
    (dict(api=[ApiObserverSettings(label="a"), ApiObserverSettings(label="a")]), ValueError,
     "labels must be distinct"),
    (dict(time_period=1e-4, discrete_designs=["zoh", "tustin"]), ValueError,
     r"discrete_designs must list distinct entries of \('zoh', 'riccati'\), got \['zoh', 'tustin'\]"),
    (dict(time_period=1e-4, discrete_designs=["zoh", "zoh"]), ValueError, "distinct entries"),
    (dict(time_period=1e-4, discrete_designs=[]), ValueError, "distinct entries"),
    (dict(discrete_designs=["riccati"]), ValueError,
     r"apply to discrete observers only \(time_period > 0\), got time_period = 0"),
])
def test_builder_rejects_bad_config(kw, exc, match):
    with pytest.raises(exc, match=match):
        make_beam_comparison_diagram(_short_config(**kw))


def test_builder_rejects_wrong_type():
    with pytest.raises(TypeError, match="must be a BeamComparisonConfig"):
        make_beam_comparison_diagram({"q_values": [1e10]})


def test_high_q_observer_tracks_the_contact_force():
    """Closed loop, noise-free, perfect model: the q = 1e16 PI-Observer follows the contact."""
    built = make_beam_comparison_diagram(_short_config())
    sim = run_simulation(built.diagram, built.config.simulator)
    ctx = sim.get_context()
    t, X = log_arrays(built.loggers["state"], ctx)
    _, D = log_arrays(built.loggers["contact"], ctx)
    _, Dh = log_arrays(built.loggers["PIO q=1e16/disturbance"], ctx)
    _, Z = log_arrays(built.loggers["PIO q=1e16/state"], ctx)
    d, dh = D[:, 0], Dh[:, 0]
    assert (d < 0).any() and X[:, 8].max() > 1.0, "the tip reaches the contact"
    assert d.min() < -20.0
    m = contact_force_metrics(t, d, dh, X[:, 8], Z[:, 8])
    # Measured (3 pulses): RMS error 0.54 of the true contact RMS, peak error 0.54 of the peak
    # (the pulses last ~2.5 ms and the estimate lags by 0.8 ms), x9 RMS error 3.7e-4 mm.
    rms_true = np.sqrt(np.mean(d[d != 0] ** 2))
    assert m["d_rms_contact"] < 0.6 * rms_true
    assert m["d_peak_contact"] < 0.6 * abs(d.min())
    assert m["delay_ms"] < 1.5
    assert m["x9_rms"] < 1e-3, "mm"
    # before the first contact the perfect-model estimate is exact
    free = t < t[np.flatnonzero(d)[0]] - 1e-3
    assert np.abs(dh[free]).max() < 1e-6


def test_scenario_files_load():
    for name in ("beam_noise_free", "beam_noisy", "beam_noise_free_discrete", "beam_noisy_discrete",
                 "beam_test_rig", "beam_noise_free_discrete_designs",
                 "beam_noisy_discrete_designs", "beam_noisy_predicted_mse"):
        kind, cfg = load_scenario(name)
        assert kind == "beam_comparison" and isinstance(cfg, BeamScenario)
        cfg.validate()
    _, noisy = load_scenario("beam_noisy")
    assert noisy.plant_xi_factor == pytest.approx(1.1) and noisy.noise_gains == [0.3, 1.0]
    _, rig = load_scenario("beam_test_rig")
    assert rig.outputs == [7, 9] and rig.contact.gap == pytest.approx(2.15)


def test_noise_is_one_signal_through_C_h_and_api_is_wired():
    """(2.44): y_m = C x + C_h h with one h; the API-Observer's q and costs are logged."""
    cfg = _short_config(noise_std=4.5e-3, time_period=1e-4, q_values=[1e10],
                        api=[ApiObserverSettings(label="API", q_initial=1e10, q_min=1e10, q_max=1e12,
                                                 criterion="log", mu=4.9e4)],
                        simulator=SimulatorSettings(duration=0.01, seed=3, config=SimulatorConfig(
                                                        integration_scheme="radau3", accuracy=1e-3, max_step_size=1e-3)))
    built = make_beam_comparison_diagram(cfg, log_costs=True)
    assert "API/costs" not in make_beam_comparison_diagram(cfg).loggers
    assert built.observer_labels == ["PIO q=1e10", "API"]
    sim = run_simulation(built.diagram, cfg.simulator)
    ctx = sim.get_context()
    _, X = log_arrays(built.loggers["state"], ctx)
    _, Y = log_arrays(built.loggers["measurement"], ctx)
    noise = Y - X[:, [2, 6]]
    assert 2e-3 < noise[:, 1].std() < 8e-3, "std 4.5e-3 mm"
    np.testing.assert_allclose(noise[:, 0], 0.3 * noise[:, 1], atol=1e-12)
    _, Q = log_arrays(built.loggers["API/q"], ctx)
    assert np.all((Q >= 1e10) & (Q <= 1e12))
    _, J = log_arrays(built.loggers["API/costs"], ctx)
    assert J.shape[1] == 3 and np.all(np.isfinite(J))


def test_claims_read_the_values():
    """The claims read ``ScenarioResult.values`` (machine keys), not labels or notes."""
    from drake_pio.scenarios.base import ScenarioResult
    from drake_pio.scenarios.beam import BeamScenario, claim_values, claims
    rows = [{"observer": "PIO q=1e10", "d_rms_contact": 20.0},
            {"observer": "PIO q=1e14", "d_rms_contact": 10.0},
            {"observer": "API", "d_rms_contact": 11.0, "log10q_contact": 14.0, "log10q_free": 10.5,
             "log10q_max": 16.0}]
    cfg = BeamScenario(case="noisy", q_values=[1e10, 1e14],
                       api=[ApiObserverSettings(label="API", criterion="log")])

    def result(case):
        cfg.case = case
        return ScenarioResult("x", metrics=[dict(r, observer="relabelled") for r in rows],
                              notes=["reworded"], values=claim_values(cfg, rows))
    noisy = claims(result("noisy"))
    assert [c["verdict"] for c in noisy] == ["not reproduced", "reproduced"]
    assert "PIO q=1e14 10" in noisy[0]["measured"] and "1e10, 1e14" in noisy[0]["measured"]
    free = claims(result("noise_free"))
    assert free[0]["verdict"] == "reproduced" and "ratio 1.1" in free[0]["measured"]
    rows[2]["log10q_contact"] = 10.7
    assert claims(result("test_rig"))[1]["verdict"].startswith("partly")
    assert claims(ScenarioResult("x", metrics=rows, notes=["case: noisy"])) == []


def test_scenario_run_end_to_end(tmp_path):
    """A short discrete run of the scenario: table rows, figures and data files, claims."""
    from drake_pio.scenarios.beam import claims, run
    _, cfg = load_scenario("beam_noisy_discrete")
    cfg.q_values = [1e14]
    cfg.api = [ApiObserverSettings(label="API", q_initial=1e10, q_min=1e10, q_max=1e12,
                                   criterion="log", mu=4.9e4)]
    cfg.simulator = dataclasses.replace(cfg.simulator, duration=0.35)
    result = run(cfg, tmp_path)
    labels = [r["observer"] for r in result.metrics]
    assert labels == ["PIO q=1e14", "API", "reference: d_hat = 0"]
    ref = result.metrics[-1]
    assert ref["pulses"] >= 1 and ref["d_rms_contact"] > 0
    assert [p.name for p in result.figures] == ["fig2_13_contact_force.png", "fig2_14_x9.png",
                                                "fig2_15_q.png"]
    assert all(p.exists() for p in result.figures + result.data)
    assert result.values["fixed/1e14/d_rms_contact"] == result.metrics[0]["d_rms_contact"]
    assert claims(result) and \
        {c["verdict"].split()[0] for c in claims(result)} <= {"reproduced", "not", "partly"}
    with pytest.raises(ValueError, match="case must be one of"):
        run(dataclasses.replace(cfg, case="wet"), tmp_path)


def test_both_discrete_designs_side_by_side(tmp_path):
    """discrete_designs [zoh, riccati]: every observer twice, labelled by design, and the
    side-by-side contact-force figure.  Noise-free, between the contacts the riccati q = 1e16
    observer is quiet where (4.10) ripples (1 s run: 0.215 against 4.95 m/s^2 RMS;
    docs/decisions/observers.md §7)."""
    from drake_pio.scenarios.beam import run
    _, cfg = load_scenario("beam_noise_free_discrete_designs")
    assert cfg.discrete_designs == ["zoh", "riccati"]
    cfg.q_values = [1e16]
    cfg.api = [ApiObserverSettings(label="API", q_initial=1e10, q_min=1e10, q_max=1e12,
                                   criterion="log", mu=4.9e4)]
    cfg.simulator = dataclasses.replace(cfg.simulator, duration=0.35)
    result = run(cfg, tmp_path)
    rows = {r["observer"]: r for r in result.metrics}
    assert list(rows) == ["PIO q=1e16 [zoh]", "PIO q=1e16 [riccati]", "API [zoh]", "API [riccati]",
                          "reference: d_hat = 0"]
    assert rows["PIO q=1e16 [riccati]"]["d_rms_free"] < 0.2 * rows["PIO q=1e16 [zoh]"]["d_rms_free"]
    assert "fig2_7d_contact_force_designs.png" in [p.name for p in result.figures]
    assert all(p.exists() for p in result.figures)


# ------------------------------------------------------------------ the C++ realisation

@pytest.mark.parametrize("contact", [ContactParameters(), ContactParameters(hysteresis=0.05)],
                         ids=["elastic (2.46)", "hysteretic"])
def test_native_beam_equals_the_python_beam(model, contact):
    from drake_pio.systems.beam import ElasticBeamNative
    native, python = ElasticBeamNative(model, contact), ElasticBeam(model, contact)
    assert [native.get_output_port(i).get_name() for i in range(3)] == \
        ["state", "measured_output", "contact_disturbance"]
    assert native.num_continuous_states() == 20
    for i in range(3):
        assert not native.HasDirectFeedthrough(0, i), "outputs depend on the state only"
    rng = np.random.default_rng(11)
    in_contact = 0
    for _ in range(40):
        x = rng.normal(size=20) * 0.5
        x[8] = 1.0 + rng.normal() * 0.05                 # tip around the gap, both sides
        u = rng.normal()
        nctx = native.CreateDefaultContext()
        native.get_excitation_input_port().FixValue(nctx, [u])
        native.set_initial_state(nctx, x)
        pctx = _context(python, x, u=u)
        # the two sum A x + B u in different orders: round-off bound of each row's terms
        terms = np.abs(np.hstack([model.A, model.B]) * np.r_[x, u]).sum(axis=1)
        terms[18] += abs(contact_acceleration(x[8], x[18], contact))
        diff = native.EvalTimeDerivatives(nctx).CopyToVector() - python.EvalTimeDerivatives(pctx).CopyToVector()
        assert np.all(np.abs(diff) <= 32 * np.finfo(float).eps * terms), np.abs(diff) / terms
        for name in ("state", "measured_output", "contact_disturbance"):
            np.testing.assert_allclose(native.GetOutputPort(name).Eval(nctx),
                                       python.GetOutputPort(name).Eval(pctx), rtol=1e-12, atol=1e-12)
        in_contact += x[8] >= contact.gap
    assert 5 < in_contact < 35, "the draws cover both sides of the contact"


def test_native_beam_linearizes_like_the_python_beam(model):
    from drake_pio.systems.beam import ElasticBeamNative
    native = ElasticBeamNative(model)
    x = np.zeros(20)
    x[8] = 1.05
    ctx = native.CreateDefaultContext()
    native.get_excitation_input_port().FixValue(ctx, [0.0])
    native.set_initial_state(ctx, x)
    python = ElasticBeam(model)
    lin = Linearize(native, ctx, input_port_index=native.get_input_port(0).get_index(),
                    output_port_index=native.get_output_port(0).get_index(), equilibrium_check_tolerance=1e12)
    ref = Linearize(python, _context(python, x), input_port_index=python.get_input_port(0).get_index(),
                    output_port_index=python.get_output_port(0).get_index(), equilibrium_check_tolerance=1e12)
    np.testing.assert_allclose(lin.A(), ref.A(), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(lin.B(), ref.B(), rtol=1e-12, atol=1e-12)
    assert native.ToSymbolic().num_continuous_states() == 20


def test_native_beam_refuses_bad_inputs_and_keeps_the_seeded_noise(model):
    from drake_pio.systems.beam import ElasticBeamNative
    with pytest.raises(TypeError, match="ElasticBeamNative: model must be a BeamModel"):
        ElasticBeamNative(model.A)
    with pytest.raises(TypeError, match="contact must be a ContactParameters"):
        ElasticBeamNative(model, {"gap": 1.0})
    A = model.A.copy()
    A[8, 0] = 1.0                          # the tip displacement's rate is no longer x19 alone
    with pytest.raises(ValueError, match=r"tip displacement's row 8 of A must be d/dt x\[8\] = x\[18\]"):
        ElasticBeamNative(dataclasses.replace(model, A=A))
    native = ElasticBeamNative(model)
    with pytest.raises(ValueError, match="beam x0 must have 20 rows"):
        native.set_initial_state(native.CreateDefaultContext(), np.zeros(19))
    # The same seed gives the same measurement noise with either plant: the native beam draws
    # nothing from the generator (a LinearSystem core would, and shift the noise source's seed).
    _, cfg = load_scenario("beam_noisy_discrete")
    cfg = dataclasses.replace(cfg, api=[], q_values=[1e10],
                              simulator=dataclasses.replace(cfg.simulator, duration=0.01))
    logs = []
    for native_plant in (True, False):
        built = make_beam_comparison_diagram(cfg, native=native_plant)
        sim = run_simulation(built.diagram, cfg.simulator)
        logs.append(log_arrays(built.loggers["measurement"], sim.get_context())[1])
    assert logs[0].shape == logs[1].shape
    np.testing.assert_allclose(logs[0], logs[1], rtol=0, atol=1e-3 * cfg.noise_std)
    assert np.std(logs[0] - logs[0].mean(axis=0)) > 0
