"""The hydraulic differential cylinder (4.1), its valve, the linearization (4.3) and the loops of Table 4.2."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder

from conftest import port_block
from drake_pio.errors import NonFiniteError, SingularDecouplingError
from drake_pio.systems.hydraulic import (
    EndStopParameters, FrictionParameters, HydraulicCylinder, HydraulicCylinderParameters,
    HydraulicLinearizingFeedback, PassiveCylinderParameters, ProportionalValve, ValveInverse,
    bulk_modulus, cylinder_feedback_linearizations, disturbance_force, hydraulic_symbolic, rest_state,
    steady_motion, thesis_lie_derivatives, valve_flows, valve_opening, valve_voltage_for_opening)

P = HydraulicCylinderParameters()


@pytest.fixture(scope="module")
def branches():
    return cylinder_feedback_linearizations(P)


def _port_block(doc):
    block = port_block(doc)
    return block["input_ports"], block["output_ports"]


# --- parameters: Table 4.1 in SI ------------------------------------------------------------

def test_table_4_1_in_si_units_with_unit_and_source():
    assert P.oil_density == 870.0, "rho_fl in kg/m^3 (erratum of the print's kg/mm^3)"
    assert P.piston_area == pytest.approx(3117.2e-6) and P.ring_area == pytest.approx(1526.8e-6)
    assert P.dead_volume_a == pytest.approx(198.6e-6) and P.dead_volume_b == pytest.approx(297.8e-6)
    assert P.area_ratio == pytest.approx(2.042, abs=5e-4), "phi = A_A/A_B (Table 4.1: 2.042)"
    for f in dataclasses.fields(P):
        assert f.metadata.get("unit") and "Table 4.1" in f.metadata.get("source", ""), f.name


@pytest.mark.parametrize("field, value, match", [
    ("piston_area", float("nan"), "piston_area"),
    ("basic_mass", float("inf"), "basic_mass"),
    ("oil_density", -1.0, "oil_density"),
    ("tank_pressure", 9e6, "tank_pressure must be below supply_pressure"),
    ("supply_pressure", 4e7, "supply_pressure must not exceed max_pressure"),
])
def test_bad_parameters_are_rejected(field, value, match):
    with pytest.raises(ValueError, match=match):
        HydraulicCylinder(dataclasses.replace(P, **{field: value}))


def test_bad_disturbance_parameters_are_rejected():
    with pytest.raises(ValueError, match="smoothing_velocity"):
        HydraulicCylinder(P, friction=FrictionParameters(smoothing_velocity=0.0))
    with pytest.raises(ValueError, match="preload_force"):
        HydraulicCylinder(P, passive_cylinder=PassiveCylinderParameters(preload_force=float("nan")))
    with pytest.raises(ValueError, match="added_mass"):
        HydraulicCylinder(P, added_mass=float("nan"))


# --- the model's pieces against hand computations -------------------------------------------

def test_bulk_modulus_as_printed():
    assert bulk_modulus(0.0, P) == pytest.approx(1e9 * math.log10(3.0), rel=1e-14)
    assert bulk_modulus(8e6, P) == pytest.approx(1e9 * math.log10(90 * 8e6 / 3.15e7 + 3), rel=1e-14)


def test_valve_flows_branch_on_the_sign_of_u():
    bv = 2.9e-7
    qa, qb = valve_flows(3e6, 2e6, 0.5, P)
    assert qa == pytest.approx(bv * math.sqrt(8e6 - 3e6) * 0.5, rel=1e-14), "u>0: A from supply"
    assert qb == pytest.approx(-bv * math.sqrt(2e6 - 5e5) * 0.5, rel=1e-14), "u>0: B to tank"
    qa, qb = valve_flows(3e6, 2e6, -0.5, P)
    assert qa == pytest.approx(-bv * math.sqrt(3e6 - 5e5) * 0.5, rel=1e-14), "u<0: A to tank"
    assert qb == pytest.approx(bv * math.sqrt(8e6 - 2e6) * 0.5, rel=1e-14), "u<0: B from supply"
    # outside [p_t, p_0] the orifice flow reverses (the §4.2 sgn law), it does not keep pumping
    qa, _ = valve_flows(9e6, 2e6, 0.5, P)
    assert qa == pytest.approx(-bv * math.sqrt(1e6) * 0.5, rel=1e-14)


def test_plant_ports_match_the_port_block_and_the_flows_output():
    plant = HydraulicCylinder(P)
    block = port_block(type(plant).__doc__)
    ins, outs = block["input_ports"], block["output_ports"]
    declared = [plant.get_input_port(i).get_name() for i in range(plant.num_input_ports())]
    assert [p for p in ins if p in declared or p not in block["optional"]] == declared, \
        "the declared inputs are the port block's, an (optional) port may be absent"
    assert "external_force" in block["optional"] and "external_force" not in declared
    assert outs == [plant.get_output_port(i).get_name() for i in range(plant.num_output_ports())]
    ctx = plant.CreateDefaultContext()
    plant.set_initial_state(ctx, [0.2, 0.01, 3e6, 2e6])
    plant.get_valve_opening_input_port().FixValue(ctx, [0.5])
    np.testing.assert_allclose(plant.get_valve_flows_output_port().Eval(ctx), valve_flows(3e6, 2e6, 0.5, P))
    np.testing.assert_allclose(plant.get_measured_output_port().Eval(ctx), [0.2, 3e6, 2e6])
    np.testing.assert_allclose(plant.get_state_output_port().Eval(ctx), [0.2, 0.01, 3e6, 2e6])
    np.testing.assert_allclose(plant.get_state(ctx), [0.2, 0.01, 3e6, 2e6])


def test_derivatives_against_a_numpy_formula_with_all_disturbances():
    fr, ps = FrictionParameters(), PassiveCylinderParameters()
    plant = HydraulicCylinder(P, friction=fr, passive_cylinder=ps, added_mass=150.0)
    ctx = plant.CreateDefaultContext()
    x = np.array([0.2, 0.05, 3e6, 2e6])
    u = -0.3
    plant.set_initial_state(ctx, x)
    plant.get_valve_opening_input_port().FixValue(ctx, [u])
    xdot = plant.EvalTimeDerivatives(ctx).CopyToVector() * np.array([1, 1, 1e6, 1e6])
    AA, AB = 3117.2e-6, 1526.8e-6
    VA, VB = 198.6e-6 + 0.2 * AA, 297.8e-6 + 0.3 * AB
    m = 279.6 + 150.0 + 870.0 * (VA + VB)
    E = lambda p: 1e9 * np.log10(90 * p / 3.15e7 + 3)
    fd = -(400 * np.tanh(0.05 / 5e-3) + 1000 * 0.05) - (2000 + 4000 * 0.2 + 3000 * 0.05)
    QA = 2.9e-7 * np.sqrt(3e6 - 5e5) * u
    QB = -2.9e-7 * np.sqrt(8e6 - 2e6) * u
    expected = [0.05, (AA * 3e6 - AB * 2e6 + fd) / m, E(3e6) / VA * (-AA * 0.05 + QA),
                E(2e6) / VB * (AB * 0.05 + QB)]
    np.testing.assert_allclose(xdot, expected, rtol=1e-12)


def test_end_stops_push_the_piston_back_and_only_push():
    s = EndStopParameters()
    assert disturbance_force([-1e-4, 0.0], P, end_stops=s) == pytest.approx(1e8 * 1e-4)
    assert disturbance_force([0.5 + 1e-4, 0.0], P, end_stops=s) == pytest.approx(-1e8 * 1e-4)
    assert disturbance_force([-1e-4, 1.0], P, end_stops=s) == 0.0, "separating: no pull"
    assert disturbance_force([0.25, 0.3], P, end_stops=s) == 0.0


def test_steady_motion_hand_computation_and_simulation():
    v, pa, pb = steady_motion(1.0, 0.0, P)
    phi2 = (3117.2 / 1526.8) ** 2
    pb_hand = 3117.2e-6 * (8e6 + phi2 * 5e5) / (3117.2e-6 * phi2 + 1526.8e-6)
    assert pb == pytest.approx(pb_hand, rel=1e-13)
    assert v == pytest.approx(2.9e-7 * math.sqrt(8e6 - pa) / 3117.2e-6, rel=1e-13)
    assert v == pytest.approx(0.2451, abs=1e-4)
    # simulate the plant open loop at u = 0.4 against 1500 N: it settles at steady_motion's values
    plant = HydraulicCylinder(P, end_stops=None)
    b = DiagramBuilder()
    b.AddSystem(plant)
    from pydrake.systems.primitives import ConstantVectorSource
    src = b.AddSystem(ConstantVectorSource([0.4]))
    b.Connect(src.get_output_port(), plant.get_valve_opening_input_port())
    d = b.Build()
    # the force enters as an added preload of a stiffness-free passive cylinder
    plant_f = HydraulicCylinder(P, passive_cylinder=PassiveCylinderParameters(1500.0, 0.0, 0.0), end_stops=None)
    ctx = plant_f.CreateDefaultContext()
    plant_f.set_initial_state(ctx, rest_state(0.05, -1500.0, P))
    plant_f.get_valve_opening_input_port().FixValue(ctx, [0.4])
    sim = Simulator(plant_f, ctx)
    ctx.SetAccuracy(1e-8)
    sim.AdvanceTo(0.4)
    x = plant_f.get_state(ctx)
    v, pa, pb = steady_motion(0.4, -1500.0, P)
    assert x[1] == pytest.approx(v, rel=2e-3) and x[2] == pytest.approx(pa, rel=2e-3) \
        and x[3] == pytest.approx(pb, rel=2e-3)
    assert d.num_continuous_states() == 4


def test_steady_motion_rejects_an_impossible_force():
    with pytest.raises(ValueError, match="outside"):
        steady_motion(0.5, 5e4, P)


# --- the derivation against (4.3) ------------------------------------------------------------

@pytest.mark.parametrize("branch", [1, -1])
def test_symbolic_derivation_matches_thesis_4_3_at_100_random_states(branches, branch):
    efl = branches[0 if branch == 1 else 1]
    assert efl.relative_degrees == (3,), "y = x1 has relative degree 3 (4.2)"
    assert efl.internal_dimension == 1, "one internal state: the zero dynamics (4.4)"
    c = efl.compile()
    rng = np.random.default_rng(42)
    X = np.column_stack([rng.uniform(0, 0.5, 100), rng.uniform(-0.3, 0.3, 100),
                         rng.uniform(5e5, 8e6, 100), rng.uniform(5e5, 8e6, 100)])
    lf3, lglf2 = thesis_lie_derivatives(X, P, branch)
    for x, a, b in zip(X, lf3, lglf2):
        G, drift = c.decoupling_and_drift(x)
        assert drift[0] == pytest.approx(a, rel=1e-9), "L_f^3 h of (4.3)"
        assert G[0, 0] == pytest.approx(b, rel=1e-9), "L_g L_f^2 h of (4.3) with Q_B(x4) (erratum)"


def test_plant_is_scalar_convertible_and_matches_the_symbolic_model():
    plant = HydraulicCylinder(P, end_stops=None)
    sym, ad = plant.ToSymbolic(), plant.ToAutoDiffXd()
    assert ad.num_continuous_states() == 4
    f, g, h, x = hydraulic_symbolic(P, 1, root="signed")
    ctx = sym.CreateDefaultContext()
    xs = np.array([0.3, -0.02, 4e6, 3e6])
    ctx.SetContinuousState(xs / np.array([1, 1, 1e6, 1e6]))
    sym.get_input_port(0).FixValue(ctx, [0.25])
    xdot = np.array([e.Evaluate() for e in sym.EvalTimeDerivatives(ctx).CopyToVector()]) * [1, 1, 1e6, 1e6]
    env = dict(zip(x, xs))
    ref = np.array([fi.Evaluate(env) + gi[0].Evaluate(env) * 0.25 for fi, gi in zip(f, g)])
    np.testing.assert_allclose(xdot, ref, rtol=1e-12)


# --- valve and dead-zone inverse ------------------------------------------------------------

def test_valve_map_dead_zone_square_law_saturation():
    assert valve_opening(0.1, P) == 0.0 and valve_opening(-0.1, P) == 0.0, "dead zone ±0.15"
    assert valve_opening(1.15, P) == pytest.approx(0.5), "(1.15 - 0.15)^2 / 2 mm"
    assert valve_opening(-1.15, P) == pytest.approx(-0.5)
    assert valve_opening(5.0, P) == 1.0 and valve_opening(-5.0, P) == -1.0, "saturated at x_v,max"


def test_dead_zone_inverse_round_trip():
    u = np.linspace(-1.0, 1.0, 201)
    np.testing.assert_allclose(valve_opening(valve_voltage_for_opening(u, P), P), u, atol=1e-14)
    assert valve_voltage_for_opening(0.5, P) == pytest.approx(0.15 + 1.0)
    assert valve_voltage_for_opening(1e-6, P) > 0.15, "any opening needs the dead zone crossed"
    assert valve_opening(valve_voltage_for_opening(3.0, P), P) == 1.0, "commands beyond 1 clip"
    inv, valve = ValveInverse(P), ProportionalValve(P)
    for system in (inv, valve):
        ins, outs = _port_block(type(system).__doc__)
        assert ins == [system.get_input_port(0).get_name()] and outs == [system.get_output_port(0).get_name()]
    ci, cv = inv.CreateDefaultContext(), valve.CreateDefaultContext()
    inv.get_input_port(0).FixValue(ci, [-0.3])
    valve.get_input_port(0).FixValue(cv, inv.get_output_port(0).Eval(ci))
    assert valve.get_output_port(0).Eval(cv)[0] == pytest.approx(-0.3, abs=1e-14)
    inv.get_input_port(0).FixValue(ci, [float("nan")])
    with pytest.raises(NonFiniteError, match="ValveInverse"):
        inv.get_output_port(0).Eval(ci)


# --- bad initial states and faults ----------------------------------------------------------

@pytest.mark.parametrize("x0, match", [
    ([-0.01, 0, 1e6, 1e6], "out of stroke"),
    ([0.51, 0, 1e6, 1e6], "out of stroke"),
    ([0.2, 0, -1e5, 1e6], "p_A .* negative"),
    ([0.2, 0, 1e6, -1.0], "p_B .* negative"),
    ([0.2, 0, 1e6, 4e7], "exceeds p_max"),
    ([0.2, float("nan"), 1e6, 1e6], "finite"),
])
def test_bad_initial_states_are_rejected(x0, match):
    plant = HydraulicCylinder(P)
    with pytest.raises(ValueError, match=match):
        plant.set_initial_state(plant.CreateDefaultContext(), x0)


def test_non_finite_input_raises_with_name_and_time():
    plant = HydraulicCylinder(P)
    ctx = plant.CreateDefaultContext()
    plant.set_initial_state(ctx, rest_state(0.2, 0.0, P))
    plant.get_valve_opening_input_port().FixValue(ctx, [float("nan")])
    with pytest.raises(NonFiniteError, match=r"HydraulicCylinder.*t = 0"):
        plant.EvalTimeDerivatives(ctx)


# --- the linearizing feedback ----------------------------------------------------------------

@pytest.mark.parametrize("v", [50.0, -80.0, 0.0])
def test_linearizing_feedback_gives_y_triple_dot_equal_v(branches, v):
    fb = HydraulicLinearizingFeedback(P, branches)
    ins, outs = _port_block(type(fb).__doc__)
    assert ins == ["plant_state", "linearized_input"] and outs == ["control", "applied_linearized_input"]
    x = np.array([0.25, 0.03, 3e6, 2.5e6])
    u, va, _, _ = fb.control_at(x, v)
    assert abs(u) < 1 and va == pytest.approx(v, abs=1e-9)
    plant = HydraulicCylinder(P, end_stops=None)
    ctx = plant.CreateDefaultContext()
    plant.set_initial_state(ctx, x)
    plant.get_valve_opening_input_port().FixValue(ctx, [u])
    xdot = plant.EvalTimeDerivatives(ctx).CopyToVector() * [1, 1, 1e6, 1e6]
    grad = branches[0].compile().last_coordinate_gradient(x)[0]
    assert grad @ xdot == pytest.approx(v, abs=1e-6 * max(1.0, abs(v))), "y''' = v (4.2), nominal plant"


def test_linearizing_feedback_saturates_and_reports_the_applied_v(branches):
    fb = HydraulicLinearizingFeedback(P, branches)
    u, va, lf3, gamma = fb.control_at([0.25, 0.0, 3e6, 2.5e6], 1e7)
    assert u == 1.0 and va == pytest.approx(lf3 + gamma) and va < 1e7


def test_linearizing_feedback_errors(branches):
    fb = HydraulicLinearizingFeedback(P, branches, singular_tolerance=1e12)
    with pytest.raises(SingularDecouplingError, match="singular decoupling"):
        fb.control_at([0.25, 0.0, 3e6, 2.5e6], 1.0, t=0.5)
    fb = HydraulicLinearizingFeedback(P, branches)
    with pytest.raises(NonFiniteError, match="non-finite"):
        fb.control_at([0.25, float("nan"), 3e6, 2.5e6], 1.0)


# --- closed loops ----------------------------------------------------------------------------

def _short_case(**kw):
    from drake_pio.scenarios.hydraulic import HydraulicCase
    from drake_pio.simulation import SimulatorSettings
    base = dict(reference_times=[0.0, 0.2], reference_values=[0.1, 0.11], window=1.5,
                simulator=SimulatorSettings(duration=1.5, seed=1, config=SimulatorConfig(
                                                integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=1e-3, use_error_control=False)))
    base.update(kw)
    return HydraulicCase.of_table(base.pop("case", 1), **base)


def test_efl_pio_on_the_nominal_cylinder_follows_the_designed_chain(branches):
    from drake_pio.scenarios.hydraulic import simulate_hydraulic_loop
    c = _short_case(friction=FrictionParameters(0.0, 0.0, 5e-3))
    lam = 4.0
    out = simulate_hydraulic_loop(c, "efl_pio", lam, efl_branches=branches)
    t, x1 = out["t"], out["x"][:, 0]
    s = np.clip(t - 0.2, 0.0, None)
    designed = 0.11 - 0.01 * (1 + lam * s + (lam * s) ** 2 / 2) * np.exp(-lam * s)
    assert np.max(np.abs(x1 - designed)) < 2e-5, "exact model: y follows 1/(s+λ)^3 (10 mm step)"
    assert np.max(np.abs(out["u"])) < 1.0, "no saturation in this small step"
    assert np.max(np.abs(out["d_hat"])) < 1e-2


@pytest.mark.parametrize("controller, gain", [("p", 16.0), ("efl_lue", 4.0), ("efl_pio", 4.0)])
def test_each_controller_settles_with_f_syn_and_mass_uncertainty(branches, controller, gain):
    from drake_pio.scenarios.hydraulic import simulate_hydraulic_loop
    c = _short_case(case=4)
    out = simulate_hydraulic_loop(c, controller, gain, efl_branches=branches)
    e = out["r"] - out["x"][:, 0]
    assert abs(e[-1]) < 1.5e-3, f"{controller}: settles within 1.5 mm of the 10 mm step"
    assert out["input_energy"] > 0 and out["error_energy"] > 0


def test_job_returns_plain_data_and_the_scenarios_load():
    from drake_pio.scenarios.base import load_scenario
    from drake_pio.scenarios.hydraulic import TABLE_4_2, case_jobs, hydraulic_loop_job
    for k, (dm_, fsyn, level) in TABLE_4_2.items():
        kind, c = load_scenario(f"hydraulic_case_{k}")
        assert kind == "hydraulic_case" and (c.case, c.added_mass, c.passive_cylinder_acting, c.noise_level) \
            == (k, dm_, fsyn, level)
    jobs = case_jobs(_short_case(controllers=["p"], p_gains=[8.0]))
    assert [j["id"] for j in jobs] == ["case1_p_8"]
    row = hydraulic_loop_job(jobs[0]["config"], "p", 8.0)
    # plain JSON values; cavitation_time is None when no chamber fell below the floor
    assert all(isinstance(v, (int, float, str)) for k, v in row.items() if k != "cavitation_time")
    assert row["cavitation_time"] is None or isinstance(row["cavitation_time"], float)
    assert row["input_energy"] > 0


def test_make_hydraulic_diagram_builds_the_configured_loop(branches):
    from drake_pio.builders.base import BuiltDiagram
    from drake_pio.builders.hydraulic import HydraulicLoopConfig, make_hydraulic_diagram
    from drake_pio.scenarios.hydraulic import HydraulicCase
    built = make_hydraulic_diagram(HydraulicLoopConfig.of_table(5, controller="efl_pio", gain=2.0),
                                   efl_branches=branches)
    assert isinstance(built, BuiltDiagram) and built.diagram.get_name() == "hydraulic_case_5_efl_pio"
    metrics = {"int_u2", "int_e2", "pressure_extrema"}
    assert set(built.loggers) == {"state", "u", "reference", "measured", "d_hat", "int_u2", "int_e2"}
    assert set(built.parts) == {"plant", "valve", "observer", "feedback"} | metrics
    assert built.config.noise_level == 0.02
    p_loop = make_hydraulic_diagram(HydraulicCase.of_table(2, controller="p", gain=8.0))
    assert set(p_loop.loggers) == {"state", "u", "reference", "measured", "int_u2", "int_e2"}
    assert set(p_loop.parts) == {"plant", "valve"} | metrics and p_loop.parts["plant"].added_mass == 150.0
    with pytest.raises(TypeError, match="config must be a HydraulicLoopConfig, got dict"):
        make_hydraulic_diagram({"controller": "p"})
    with pytest.raises(ValueError, match="controller must be one of"):
        make_hydraulic_diagram(HydraulicLoopConfig(controller="pid"))


def test_case_config_errors():
    from drake_pio.scenarios.hydraulic import HydraulicCase
    with pytest.raises(ValueError, match="unknown"):
        HydraulicCase(controllers=["pid"]).validate()
    with pytest.raises(ValueError, match="outside the stroke"):
        HydraulicCase(reference_values=[0.1, 0.7, 0.2]).validate()
    with pytest.raises(ValueError, match="noise_weights"):
        HydraulicCase(noise_weights=[1.0, -1.0, 0.0]).validate()
    with pytest.raises(ValueError, match="cases 1..8"):
        HydraulicCase.of_table(9)


def test_claims_measurement_on_synthetic_trajectories():
    from drake_pio.scenarios.hydraulic import claims_table, energy_ratio_at_equal_error, trajectory_change
    rows = []
    for case in (1, 3):
        for ctl, scale in (("p", 2.0), ("efl_lue", 1.5), ("efl_pio", 1.0)):
            for g, e in zip((1, 2, 4), (1e-2, 5e-3, 2e-3)):
                grow = 1.0 if ctl == "efl_pio" or case == 1 else 1.3
                rows.append({"case": case, "controller": ctl, "gain": g,
                             "input_energy": scale * grow * 0.1 * g, "error_energy": e})
    med, mx, ov = energy_ratio_at_equal_error(rows, 3, "efl_pio", "p")
    assert med == pytest.approx(1 / 2.6) and mx == pytest.approx(1 / 2.6) and ov == (2e-3, 1e-2)
    assert trajectory_change(rows, 3, "efl_pio") == pytest.approx(0.0)
    assert trajectory_change(rows, 3, "p") == pytest.approx(math.log(1.3))
    table = claims_table(rows)
    assert all(r["verdict"].startswith("holds") for r in table if r["case"] == "III")
    by = {(r["case"], r["claim"][:7]): r for r in table}
    assert by[("I", "without")]["verdict"].startswith("does not hold"), "synthetic: EFL-PIO needs least in I"
    assert [r for r in table if r["case"] == "III-VIII vs I"][0]["verdict"] == "holds", "EFL-PIO moved least"


def test_laminar_patch_is_continuous_with_finite_slope():
    from drake_pio.systems.hydraulic.model import LAMINAR_PRESSURE as d, _signed_root
    for side in (1.0, -1.0):
        a, b = _signed_root(side * d * (1 - 1e-9)), _signed_root(side * d * (1 + 1e-9))
        assert a == pytest.approx(b, rel=1e-8), "continuous at the seam"
        h = 1e-3
        sa = (_signed_root(side * d * (1 - 1e-6)) - _signed_root(side * d * (1 - 1e-6) - h)) / h
        sb = (_signed_root(side * d * (1 + 1e-6) + h) - _signed_root(side * d * (1 + 1e-6))) / h
        assert sa == pytest.approx(sb, rel=1e-4), "C1 at the seam"
    slope0 = (_signed_root(1.0) - _signed_root(-1.0)) / 2
    assert _signed_root(0.0) == 0.0 and slope0 == pytest.approx(1.25 / math.sqrt(d), rel=1e-6), "finite slope at 0"
    np.testing.assert_allclose(_signed_root(np.array([-4e6, 2.0, 9e4])),
                               [_signed_root(-4e6), _signed_root(2.0), _signed_root(9e4)])


def test_radau3_passes_an_end_stop_with_the_valve_open():
    plant = HydraulicCylinder(P, friction=FrictionParameters())
    ctx = plant.CreateDefaultContext()
    plant.set_initial_state(ctx, rest_state(0.45, 0.0, P))
    plant.get_valve_opening_input_port().FixValue(ctx, [1.0])
    sim = Simulator(plant, ctx)
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="radau3", accuracy=1e-5, max_step_size=1e-2), sim)
    ctx.SetAccuracy(1e-5)
    sim.AdvanceTo(0.5)
    x = plant.get_state(ctx)
    assert x[0] == pytest.approx(0.5, abs=1e-3) and abs(x[1]) < 1e-3, "resting on the stop at H"
    assert x[2] == pytest.approx(8e6, rel=1e-3) and x[3] == pytest.approx(5e5, rel=1e-2)


def test_job_reports_the_log_minimum_beside_the_per_step_minimum():
    from drake_pio.scenarios.hydraulic import case_jobs, hydraulic_loop_job
    (job,) = case_jobs(_short_case(controllers=["p"], p_gains=[8.0]))
    row = hydraulic_loop_job(job["config"], "p", 8.0)
    assert row["min_pressure"] <= row["min_pressure_log"] + 1e-6, "every step sees at least the log samples"
    assert abs(row["input_energy_log"] / row["input_energy"] - 1) < 0.05


def test_integral_and_pressure_claims_read_the_points():
    from drake_pio.scenarios.hydraulic import integral_claims

    def pt(ctl, gain, log_bias, p_min, valid=True):
        return {"case": 1, "controller": ctl, "gain": gain, "input_energy": 1.0, "error_energy": 0.01,
                "input_energy_log": 1.0 + log_bias, "error_energy_log": 0.01 * (1 + log_bias),
                "min_pressure": p_min, "min_pressure_log": p_min + 1e5, "valid": valid,
                "cavitation_time": None if valid else 0.5}

    good = integral_claims([pt("p", 8.0, 0.001, 2e5), pt("efl_pio", 2.0, -0.002, 3e5)])
    assert [c["verdict"] for c in good] == ["holds", "holds"]
    bad = integral_claims([pt("p", 8.0, 0.017, -2.3e5, valid=False), pt("efl_pio", 2.0, 0.0, 3e5)])
    assert [c["verdict"].split(":")[0] for c in bad] == ["does not hold", "does not hold"]
    assert "+1.70 … +1.70 %" in bad[0]["measured"] and "-0.23 MPa" in bad[1]["measured"]
    assert "first at t = 0.5 s" in bad[1]["measured"]
