"""The PI-Observer virtual position sensor of thesis §4.2: model (4.8), design (4.9)-(4.10), resets, loop."""

import numpy as np
import pytest
import scipy.signal

from conftest import port_block
from drake_pio.errors import DimensionError
from drake_pio.systems.hydraulic import (HydraulicCylinderParameters, bulk_modulus, chamber_volumes,
                                         moving_mass, valve_flows, valve_opening)
from drake_pio.systems.hydraulic import (PRINTED_4_10, ResetRules, SimplifiedCylinderParameters,
                                         ValveFlowModel, VirtualPositionSensor, VirtualSensorDesign,
                                         compare_with_printed, deadbeat_flow_map_areas,
                                         design_virtual_sensor, simplified_cylinder_model,
                                         simplified_parameters)

CYL = HydraulicCylinderParameters()
P0, PT = CYL.supply_pressure, CYL.tank_pressure


@pytest.fixture(scope="module")
def observer():
    return design_virtual_sensor()


@pytest.fixture(scope="module")
def sensor(observer):
    return VirtualPositionSensor(observer)


# ------------------------------------------------------------------------------ model (4.8)

def test_simplified_parameters_are_the_full_model_at_mid_stroke():
    p = simplified_parameters()
    va, vb = chamber_volumes(0.25, CYL)
    assert p.mass == pytest.approx(moving_mass(0.25, CYL), rel=1e-14)
    assert p.volume == pytest.approx(0.5 * (va + vb), rel=1e-14)
    assert p.bulk_modulus == pytest.approx(bulk_modulus(0.5 * (P0 + PT), CYL), rel=1e-14)
    assert (p.piston_area, p.ring_area) == (CYL.piston_area, CYL.ring_area)
    assert p.pressure_unit == 1e5 and p.sensor_gain == 1.0


def test_model_matrices_are_4_8_in_bar():
    p = simplified_parameters()
    A, B, C, N = simplified_cylinder_model(p)
    k, m, V, E = p.pressure_unit, p.mass, p.volume, p.bulk_modulus / p.pressure_unit
    np.testing.assert_allclose(A, [[0, CYL.piston_area * k / m, -CYL.ring_area * k / m],
                                   [-CYL.piston_area * E / V, 0, 0],
                                   [CYL.ring_area * E / V, 0, 0]], rtol=1e-14)
    np.testing.assert_allclose(B, [[0, 0], [E / V, 0], [0, E / V]], rtol=1e-14)
    np.testing.assert_array_equal(C, [[0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(N, [[1 / m], [0], [0]], rtol=1e-14)


def test_model_agrees_with_the_full_model_at_its_operating_point():
    # At mid-stroke the full model's chamber derivative with E(p), V_A is what (4.8) says with V_A in place of V.
    p = simplified_parameters()
    A, B, C, N = simplified_cylinder_model(p)
    v, qa, qb = 0.1, 3e-4, -1.5e-4
    x = np.array([v, 40.0, 30.0])
    xdot = A @ x + B @ [qa, qb]
    force = CYL.piston_area * 40e5 - CYL.ring_area * 30e5
    assert xdot[0] == pytest.approx(force / p.mass, rel=1e-12)
    assert xdot[1] * 1e5 == pytest.approx(p.bulk_modulus / p.volume * (qa - CYL.piston_area * v), rel=1e-12)
    assert xdot[2] * 1e5 == pytest.approx(p.bulk_modulus / p.volume * (qb + CYL.ring_area * v), rel=1e-12)


# ------------------------------------------------------------------------------ design (4.9)-(4.10)

def test_extended_model_has_the_printed_structure(observer):
    Ae = observer.model.A_e
    p = observer.parameters
    assert Ae.shape == (4, 4)
    assert Ae[0, 3] == pytest.approx(1.0 / p.mass)
    assert Ae[3, 3] == observer.design.f_design == -1.0
    np.testing.assert_array_equal(Ae[3, :3], 0.0)
    np.testing.assert_array_equal(observer.model.C_e[:, 3], 0.0)
    assert observer.gain.max_real_pole < 0


def test_zoh_matrices_equal_scipy(observer, sensor):
    F = observer.model.A_e - observer.gain.L @ observer.model.C_e
    G = np.hstack([observer.model.B_e, observer.gain.L])
    Ad, Gd, *_ = scipy.signal.cont2discrete((F, G, np.eye(4), np.zeros((4, 4))), 0.01, method="zoh")
    d = observer.discrete
    scale = np.abs(Gd).max(axis=1, keepdims=True)
    np.testing.assert_allclose(d.A_d, Ad, atol=1e-9)
    np.testing.assert_allclose(np.hstack([d.B_d, d.L_d]) / scale, Gd / scale, atol=1e-9)
    assert d.period == 0.01
    np.testing.assert_array_equal(sensor._Ad, d.A_d)


def test_prediction_is_the_zoh_of_the_model(observer):
    Phi, Gam = observer.prediction
    Phi_s, Gam_s, *_ = scipy.signal.cont2discrete((observer.model.A_e, observer.model.B_e, np.eye(4),
                                                   np.zeros((4, 2))), 0.01, method="zoh")
    np.testing.assert_allclose(Phi, Phi_s, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(Gam, Gam_s, rtol=1e-9, atol=1e-12)


def test_default_design_is_near_deadbeat_like_the_printed_4_10(observer):
    d = observer.discrete
    assert d.spectral_radius < 1e-9, "(4.10): A_ed ~ 0"
    np.testing.assert_allclose(d.L_d[1:3], np.eye(2), atol=1e-5)   # printed: pressure rows = I
    assert np.abs(d.L_d[0]).max() < 1e-5                            # printed: ~1e-17
    # Deadbeat velocity = least-squares of the two flow balances Q_A = A_A v, Q_B = -A_B v.
    AA, AB = CYL.piston_area, CYL.ring_area
    np.testing.assert_allclose(d.B_d[0], np.array([AA, -AB]) / (AA ** 2 + AB ** 2), rtol=1e-5)
    np.testing.assert_allclose(deadbeat_flow_map_areas(d.B_d[0]), [AA, AB], rtol=1e-5)
    # Deadbeat force = the static force balance, up to the forgetting f_design = -1 1/s
    # (4e-4 relative here; exact with f_design = 0).
    np.testing.assert_allclose(d.L_d[3], [-AA * 1e5, AB * 1e5], rtol=1e-3)
    d0 = design_virtual_sensor(design=VirtualSensorDesign(f_design=0.0)).discrete
    np.testing.assert_allclose(d0.L_d[3], [-AA * 1e5, AB * 1e5], rtol=1e-6)


def test_printed_4_10_implies_other_areas_than_table_4_1(observer):
    areas = deadbeat_flow_map_areas(PRINTED_4_10["B_ed"][0])
    assert areas[0] / areas[1] == pytest.approx(0.7933, abs=2e-3)
    assert CYL.area_ratio == pytest.approx(2.0417, abs=1e-3)
    rows = {r["quantity"]: r for r in compare_with_printed(observer)}
    assert rows["A_A/A_B implied by B_d[v]"]["ours"] == pytest.approx(CYL.area_ratio, rel=1e-5)
    assert rows["A_A/A_B implied by L_d[f] (-L_d[f,A]/L_d[f,B])"]["printed"] == pytest.approx(0.7934, abs=1e-3)
    assert rows["spectral radius of A_d"]["printed"] < 1e-12


# ------------------------------------------------------------------------------ the system: ports

def test_ports_match_the_docstring_block(sensor):
    block = port_block(VirtualPositionSensor)
    ins, outs = block["input_ports"], block["output_ports"]
    assert ins == [sensor.get_input_port(i).get_name() for i in range(sensor.num_input_ports())]
    assert outs == [sensor.get_output_port(i).get_name() for i in range(sensor.num_output_ports())]
    sizes = {sensor.get_output_port(i).get_name(): sensor.get_output_port(i).size()
             for i in range(sensor.num_output_ports())}
    assert sizes == {"estimated_position": 1, "estimated_state": 3, "estimated_disturbance": 1,
                     "reset_flags": 3, "rejected_samples": 1}
    assert [sensor.get_input_port(i).size() for i in range(3)] == [2, 2, 1]


def test_no_direct_feedthrough_and_discrete_period(sensor):
    for i in range(sensor.num_input_ports()):
        for o in range(sensor.num_output_ports()):
            assert not sensor.HasDirectFeedthrough(i, o)
    assert sensor.period == 0.01
    assert sensor.CreateDefaultContext().num_discrete_state_groups() == 5  # position, z, flags, count, streaks
    assert sensor.num_continuous_states() == 0


# ------------------------------------------------------------------------------ the update, at a fixed context

def _update(sensor, position, z, pressures, flows, command):
    ctx = sensor.CreateDefaultContext()
    ctx.get_mutable_discrete_state(0).SetFromVector([position])
    ctx.get_mutable_discrete_state(1).SetFromVector(z)
    sensor.get_measured_pressures_input_port().FixValue(ctx, pressures)
    sensor.get_valve_flows_input_port().FixValue(ctx, flows)
    sensor.get_valve_command_input_port().FixValue(ctx, [command])
    new = sensor.EvalUniquePeriodicDiscreteUpdate(ctx)
    return (new.get_vector(0).GetAtIndex(0), new.get_vector(1).CopyToVector(),
            new.get_vector(2).CopyToVector(), new.get_vector(3).GetAtIndex(0))


Z = np.array([0.05, 30.0, 40.0, -200.0])     # v (m/s), p_A, p_B (bar), f (N)
MID_P = [3e6, 4e6]                            # Pa: no pressure rule
FLOWS = [2e-4, -1e-4]


def test_update_is_4_10_and_euler_position_when_no_rule_fires(sensor, observer):
    pos, z, flags, count = _update(sensor, 0.2, Z, MID_P, FLOWS, 1.0)
    d = observer.discrete
    z_expected = d.A_d @ Z + d.B_d @ FLOWS + d.L_d @ (np.array(MID_P) / 1e5)
    np.testing.assert_allclose(z, z_expected, rtol=1e-12)
    assert pos == pytest.approx(0.2 + 0.01 * z_expected[0], rel=1e-14)
    np.testing.assert_array_equal(flags, 0.0)
    assert count == 0


@pytest.mark.parametrize("pressures, target", [
    ([0.75 * P0, 1.4 * PT], 0.5),      # p_A >= 70 % p_0 and p_B <= 150 % p_T: far point
    ([1.4 * PT, 0.75 * P0], 0.0),      # p_B >= 70 % p_0 and p_A <= 150 % p_T: near point
])
def test_position_reset_to_the_attachment_points(sensor, pressures, target):
    pos, z, flags, _ = _update(sensor, 0.3, Z, pressures, [0.0, 0.0], 0.0)
    assert pos == target
    assert flags[0] == 1.0
    assert flags[2] == 1.0 and z[3] == -1250.0, "high pressure also resets the force"


@pytest.mark.parametrize("pressures", [[0.75 * P0, 1.6 * PT], [0.65 * P0, 1.4 * PT], [1.6 * PT, 0.75 * P0]])
def test_no_position_reset_short_of_both_pressure_conditions(sensor, pressures):
    pos, z, flags, _ = _update(sensor, 0.3, Z, pressures, FLOWS, 1.0)
    assert flags[0] == 0.0
    assert pos == pytest.approx(0.3 + 0.01 * z[0])


@pytest.mark.parametrize("position, command, fires", [
    (0.496, 1.0, True), (0.496, 0.0, True), (0.496, -1.0, False),
    (0.0, -1.0, True), (-0.001, 0.0, True), (0.0, 1.0, False), (0.3, 1.0, False)])
def test_velocity_reset_at_the_ends(sensor, position, command, fires):
    pos, z, flags, _ = _update(sensor, position, Z, MID_P, FLOWS, command)
    assert bool(z[0] == 0.0) == fires
    assert flags[1] == (1.0 if fires else 0.0)
    assert pos == pytest.approx(position + 0.01 * z[0])
    if fires:
        assert pos == position, "no integration once the velocity is reset"


@pytest.mark.parametrize("position, pressures, fires", [
    (0.497, MID_P, True), (0.03, MID_P, True), (0.3, MID_P, False),
    (0.3, [0.72 * P0, 4e6], True), (0.3, [3e6, 0.72 * P0], True), (0.3, [0.68 * P0, 0.68 * P0], False)])
def test_force_reset(sensor, position, pressures, fires):
    # command -1 at the far end and +1 elsewhere keep the velocity rule out of the way
    _, z, flags, _ = _update(sensor, position, Z, pressures, [0.0, 0.0], -1.0 if position > 0.4 else 1.0)
    assert bool(z[3] == -1250.0) == fires
    assert flags[2] == (1.0 if fires else 0.0)


def test_position_reset_persistence_option(observer):
    s = VirtualPositionSensor(observer, ResetRules.for_cylinder(persistence_samples=3))
    far = [0.75 * P0, 1.4 * PT]
    pos, z, streaks = 0.3, Z, np.zeros(2)
    for k in range(3):
        pos, z, flags, _, streaks = s.step(pos, z, far, [0.0, 0.0], -1.0, streaks)
        assert streaks[0] == k + 1 and streaks[1] == 0
        assert bool(pos == 0.5) == (k == 2), f"fires at the 3rd sample in a row, not at sample {k + 1}"
    _, _, _, _, streaks = s.step(0.3, Z, MID_P, [0.0, 0.0], -1.0, streaks)
    np.testing.assert_array_equal(streaks, 0.0)
    # through the Drake update: the streak is discrete state group 4
    ctx = s.CreateDefaultContext()
    ctx.get_mutable_discrete_state(4).SetFromVector([2.0, 0.0])
    ctx.get_mutable_discrete_state(0).SetFromVector([0.3])
    s.get_measured_pressures_input_port().FixValue(ctx, far)
    s.get_valve_flows_input_port().FixValue(ctx, [0.0, 0.0])
    s.get_valve_command_input_port().FixValue(ctx, [-1.0])
    assert s.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).GetAtIndex(0) == 0.5
    with pytest.raises(ValueError, match="persistence_samples must be an integer >= 1"):
        ResetRules(persistence_samples=0).validate()


def test_rules_disabled_give_pure_integration(observer):
    s = VirtualPositionSensor(observer, ResetRules.for_cylinder(enabled=False))
    pos, z, flags, _ = _update(s, 0.499, Z, [0.75 * P0, 1.4 * PT], FLOWS, 1.0)
    np.testing.assert_array_equal(flags, 0.0)
    assert pos == pytest.approx(0.499 + 0.01 * z[0])


def test_clamp_option_keeps_the_position_in_the_stroke(observer):
    s = VirtualPositionSensor(observer, ResetRules.for_cylinder(clamp_position=True))
    z = Z.copy(); z[0] = 0.3
    pos, *_ = _update(s, 0.49, Z, MID_P, [8e-4, -4e-4], -1.0)   # big flows, no velocity rule (u < 0)
    assert pos <= 0.5


# ------------------------------------------------------------------------------ non-finite samples

def test_nan_pressure_sample_is_predicted_without_correction_and_counted(sensor, observer):
    pos, z, flags, count = _update(sensor, 0.2, Z, [np.nan, 4e6], FLOWS, 1.0)
    Phi, Gam = observer.prediction
    np.testing.assert_allclose(z, Phi @ Z + Gam @ FLOWS, rtol=1e-12)
    assert count == 1
    assert np.isfinite(pos) and flags[0] == 0.0


def test_nan_flow_sample_holds_the_estimate(sensor):
    pos, z, flags, count = _update(sensor, 0.2, Z, MID_P, [np.inf, 0.0], 1.0)
    np.testing.assert_array_equal(z, Z)
    assert pos == pytest.approx(0.2 + 0.01 * Z[0])
    assert count == 1


def test_set_initial_estimate_and_outputs_in_si(sensor):
    ctx = sensor.CreateDefaultContext()
    sensor.set_initial_estimate(ctx, 0.1, state=[0.02, 3e6, 4e6], force=-100.0)
    np.testing.assert_allclose(sensor.observer_state(ctx), [0.02, 30.0, 40.0, -100.0])
    np.testing.assert_allclose(sensor.get_estimated_state_output_port().Eval(ctx), [0.02, 3e6, 4e6])
    assert sensor.get_estimated_position_output_port().Eval(ctx)[0] == 0.1
    assert sensor.get_estimated_disturbance_output_port().Eval(ctx)[0] == -100.0
    with pytest.raises(ValueError, match="initial position must be in"):
        sensor.set_initial_estimate(ctx, np.nan)
    with pytest.raises(DimensionError, match="initial state must have 3 entries"):
        sensor.set_initial_estimate(ctx, 0.0, state=[1.0, 2.0])


def test_set_initial_estimate_on_the_root_context_writes_only_its_own_sensor():
    from pydrake.systems.framework import DiagramBuilder
    b = DiagramBuilder()
    first = b.AddSystem(VirtualPositionSensor(initial_position=0.05, name="first"))
    second = b.AddSystem(VirtualPositionSensor(initial_position=0.05, name="second"))
    for s in (first, second):
        for port in (s.get_measured_pressures_input_port(), s.get_valve_flows_input_port(),
                     s.get_valve_command_input_port()):
            b.ExportInput(port, f"{s.get_name()}_{port.get_name()}")
    diagram = b.Build()
    root = diagram.CreateDefaultContext()
    default = first.observer_state(root)
    second.set_initial_estimate(root, 0.3, state=[0.01, 2e6, 5e6], force=-50.0)
    np.testing.assert_allclose(second.observer_state(root), [0.01, 20.0, 50.0, -50.0])
    assert second.get_estimated_position_output_port().Eval(second.GetMyContextFromRoot(root))[0] == 0.3
    np.testing.assert_array_equal(first.observer_state(root), default)
    assert first.get_estimated_position_output_port().Eval(first.GetMyContextFromRoot(root))[0] == 0.05
    # the sensor's own (sub)context is accepted too, and writes only that sensor
    first.set_initial_estimate(first.GetMyMutableContextFromRoot(root), 0.2, force=10.0)
    np.testing.assert_allclose(first.observer_state(root), [0.0, 0.0, 0.0, 10.0])
    assert first.get_estimated_position_output_port().Eval(first.GetMyContextFromRoot(root))[0] == 0.2
    np.testing.assert_allclose(second.observer_state(root), [0.01, 20.0, 50.0, -50.0])
    with pytest.raises(ValueError, match="first: context must be this system's context or the root"):
        first.set_initial_estimate(VirtualPositionSensor(name="other").CreateDefaultContext(), 0.1)


# ------------------------------------------------------------------------------ bad inputs

@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(q=0.0), ValueError, r"VirtualSensorDesign.q must be in \[1, 1e\+30\]"),
    (dict(q=float("nan")), ValueError, "VirtualSensorDesign.q"),
    (dict(state_weights=[1.0, 1.0]), DimensionError, "state_weights must have 3 entries"),
    (dict(state_weights=[1.0, -1.0, 1.0]), ValueError, "state_weights must be >= 0"),
    (dict(period=0.0), ValueError, r"VirtualSensorDesign.period must be in \(0"),
    (dict(f_design=float("inf")), ValueError, "VirtualSensorDesign.f_design"),
])
def test_bad_design(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        design_virtual_sensor(design=VirtualSensorDesign(**kwargs))


def test_bad_parameters_and_rules(observer):
    with pytest.raises(ValueError, match="simplified_parameters position must be in"):
        simplified_parameters(position=0.6)
    with pytest.raises(ValueError, match="SimplifiedCylinderParameters.mass"):
        simplified_cylinder_model(SimplifiedCylinderParameters(1e-3, 1e-3, -1.0, 1e9, 1e-3))
    with pytest.raises(ValueError, match="tank_pressure must be below supply_pressure"):
        ResetRules(supply_pressure=1e5, tank_pressure=2e5).validate()
    with pytest.raises(ValueError, match="near_position must be below far_position"):
        ResetRules(near_position=0.5, far_position=0.5).validate()
    with pytest.raises(TypeError, match="ResetRules.enabled must be a bool"):
        VirtualPositionSensor(observer, ResetRules(enabled="yes"))
    with pytest.raises(ValueError, match="ResetRules.force_value"):
        ResetRules(force_value=float("nan")).validate()
    with pytest.raises(TypeError, match="must be a VirtualSensorObserver"):
        VirtualPositionSensor(observer.discrete)
    with pytest.raises(ValueError, match="initial_position must be in"):
        VirtualPositionSensor(observer, initial_position=float("inf"))


# ------------------------------------------------------------------------------ the valve flows

def test_valve_flow_model_is_the_full_models_valve_law():
    m = ValveFlowModel()
    ctx = m.CreateDefaultContext()
    for uv, pa, pb in ((1.0, 2e6, 3e6), (-0.9, 3e6, 6e6), (0.1, 2e6, 3e6)):
        m.get_measured_pressures_input_port().FixValue(ctx, [pa, pb])
        m.get_valve_voltage_input_port().FixValue(ctx, [uv])
        u = valve_opening(uv, CYL)
        np.testing.assert_allclose(m.get_valve_flows_output_port().Eval(ctx), valve_flows(pa, pb, u, CYL),
                                   rtol=1e-14)
    np.testing.assert_array_equal(m.flows([2e6, 3e6], 0.1), 0.0)        # dead zone
    assert m.flows([2e6, 3e6], 1.0)[0] > 0 > m.flows([2e6, 3e6], 1.0)[1]  # extending: into A, out of B
    assert np.all(np.isnan(m.flows([np.nan, 3e6], 1.0)))
    with pytest.raises(DimensionError, match="pressures must have 2 entries"):
        m.flows([1.0], 1.0)


# ------------------------------------------------------------------------------ closed loop

def test_closed_loop_on_the_virtual_position_has_a_bounded_error():
    from drake_pio.scenarios.virtual_sensor import (VirtualSensorScenario, simulate_virtual_sensor,
                                                    virtual_sensor_metrics)
    c = VirtualSensorScenario(reference_times=[0.0, 1.5], reference_positions=[0.2, 0.08])
    c.simulator.duration = 3.0
    t, data, _ = simulate_virtual_sensor(c)
    d = data["virtual"]
    err = d["x_virtual"][:, 0] - d["x"][:, 0]
    assert np.abs(err).max() < 5e-3, "virtual position within 5 mm of the truth (1 % of the stroke)"
    late = t > 2.8
    assert np.abs(d["x"][late, 0] - 0.08).max() < 0.01, "the loop on the virtual position tracks"
    rows = virtual_sensor_metrics(t, data, CYL.stroke)
    assert [r["loop"] for r in rows] == ["P on measured position", "P on virtual position"]


def test_make_virtual_sensor_diagram_names_both_loops():
    from drake_pio.builders.virtual_sensor import (LOOPS, VirtualSensorLoopConfig,
                                                   make_virtual_sensor_diagram)
    built = make_virtual_sensor_diagram(VirtualSensorLoopConfig())
    assert set(built.parts) == {f"{L}/{role}" for L in LOOPS for role in ("plant", "sensor")}
    assert isinstance(built.parts["virtual/sensor"], VirtualPositionSensor)
    signals = {"x", "f_d", "u", "x_virtual", "xhat", "fhat", "resets"}
    for L in LOOPS:
        assert set(built.loop_loggers(L)) == signals
    assert set(built.loggers) == {"r"} | {f"{L}/{k}" for L in LOOPS for k in signals}
    assert built.observer.discrete.period == 0.01
    with pytest.raises(ValueError, match="loop must be one of"):
        built.loop_loggers("open")
    with pytest.raises(TypeError, match="config must be a VirtualSensorLoopConfig, got dict"):
        make_virtual_sensor_diagram({})
    with pytest.raises(ValueError, match="proportional_gain"):
        make_virtual_sensor_diagram(VirtualSensorLoopConfig(proportional_gain=0.0))


def test_scenario_files_load():
    from drake_pio.scenarios.base import load_scenario
    for stem, noisy in (("virtual_sensor", False), ("virtual_sensor_noisy", True),
                        ("virtual_sensor_noisy_persistent", True)):
        kind, config = load_scenario(stem)
        assert kind == "virtual_sensor"
        assert (config.pressure_noise_std > 0) is noisy
        config.validate()


def test_claims_read_the_measured_values():
    import dataclasses

    from drake_pio.scenarios.base import ScenarioResult
    from drake_pio.scenarios.virtual_sensor import virtual_sensor_claims

    def loop(est, settled):
        return {"virtual_rms_mm": est / 2, "virtual_max_mm": est, "virtual_max_at_samples_mm": est,
                "control_rms_mm": 100.0, "settled_control_mm": settled, "int_u2": 8.0}

    printed = {"4.10/spectral radius of A_d/printed": 1e-15,
               "4.10/spectral radius of A_d/ours": 5e-13,
               "4.10/max |L_d[p rows] - I| (pressure rows = identity)/printed": 1e-16,
               "4.10/max |L_d[p rows] - I| (pressure rows = identity)/ours": 3e-07,
               "4.10/A_A/A_B implied by B_d[v]/printed": 0.7933,
               "4.10/A_A/A_B implied by B_d[v]/ours": 2.042}
    good = ScenarioResult("x", metrics=[{"loop": "a renamed row", "a renamed column": 1e9}],
                          notes=["display text only: the claims never parse it"],
                          values={"loop/measured": loop(2.0, 0.1), "loop/virtual": loop(2.0, 0.8), **printed})
    verdicts = [c["verdict"] for c in virtual_sensor_claims(good)]
    assert verdicts == ["reproduced", "reproduced", "partly reproduced"]
    reworded = dataclasses.replace(good, notes=["(4.10) spectral radius of A_d: printed 9, ours 9"])
    assert [c["verdict"] for c in virtual_sensor_claims(reworded)] == verdicts, \
        "a reworded note cannot change a verdict"
    bad = ScenarioResult("x", values={"loop/measured": loop(300.0, 1.0), "loop/virtual": loop(2.0, 0.7)})
    verdicts = [c["verdict"] for c in virtual_sensor_claims(bad)]
    assert verdicts[0] == "partly reproduced" and verdicts[1].startswith("partly reproduced")
    assert len(verdicts) == 2


def test_metrics_rows_show_the_machine_keys_under_their_columns():
    from drake_pio.scenarios.virtual_sensor import METRIC_COLUMNS, metrics_rows
    rows = metrics_rows({"measured": {"virtual_rms_mm": 1.5, "int_u2": 2.0},
                         "virtual": {"settled_control_mm": 0.5}})
    assert rows == [{"loop": "P on measured position", METRIC_COLUMNS["virtual_rms_mm"]: 1.5,
                     METRIC_COLUMNS["int_u2"]: 2.0},
                    {"loop": "P on virtual position", METRIC_COLUMNS["settled_control_mm"]: 0.5}]
