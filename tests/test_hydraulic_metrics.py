"""Exact metrics (builders.metrics), the LQ / 1.547 / Δm analysis of the cylinder, and the loop options.

The loops here run 1 s of Table 4.2 case I (the reference step at 0.5 s) to stay cheap.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Sine
from scipy.integrate import quad

from drake_pio.builders.hydraulic import HydraulicLoopConfig, make_hydraulic_diagram
from drake_pio.builders.metrics import add_square_integral, add_step_extrema
from drake_pio.efl import exact_feedback_linearization
from drake_pio.scenarios.hydraulic import HydraulicCase, simulate_hydraulic_loop
from drake_pio.systems.hydraulic import HydraulicCylinderParameters, hydraulic_symbolic, rest_state
from drake_pio.systems.hydraulic.analysis import (chain_step_integrals, cylinder_velocity_gain,
                                                  ideal_chain_energy_ratio, integrator_lq_gain,
                                                  lie_derivatives_with_mass)
from drake_pio.systems.hydraulic.virtual_sensor import ValveFlowModel


# --- builders.metrics ----------------------------------------------------------------------------

def test_square_integral_of_a_sine_is_exact_and_weighted():
    b = DiagramBuilder()
    sine = b.AddSystem(Sine(np.array([2.0, 1.0]), np.array([1.0, 3.0]), np.zeros(2)))
    plain = add_square_integral(b, sine.get_output_port(0), "plain")
    first = add_square_integral(b, sine.get_output_port(0), "first", matrix=[[1.0, 0.0]])
    both = add_square_integral(b, [sine.get_output_port(0), b.AddSystem(ConstantVectorSource([0.5])).get_output_port()],
                               "both", matrix=[[0.0, 1.0, -2.0]])
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-10)
    sim.AdvanceTo(2 * np.pi)
    ctx = sim.get_context()
    # ∫(4 sin² t + sin² 3t) over 2π = 5π; ∫4 sin² = 4π; ∫(sin 3t - 1)² = π + 2π
    assert plain.value(ctx) == pytest.approx(5 * np.pi, rel=1e-6)
    assert first.value(ctx) == pytest.approx(4 * np.pi, rel=1e-6)
    assert both.value(ctx) == pytest.approx(3 * np.pi, rel=1e-6)


def test_square_integral_rejects_bad_matrix_and_ports():
    b = DiagramBuilder()
    port = b.AddSystem(ConstantVectorSource([1.0, 2.0])).get_output_port()
    with pytest.raises(ValueError, match="2 columns"):
        add_square_integral(b, port, "bad", matrix=[[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="finite"):
        add_square_integral(b, port, "nan", matrix=[[np.nan, 1.0]])
    with pytest.raises(TypeError, match="OutputPort"):
        add_square_integral(b, [1.0], "notaport")
    with pytest.raises(ValueError, match="at least one"):
        add_step_extrema(b, [], "empty")


def _short_case(**overrides):
    c = HydraulicCase.of_table(1)
    return dataclasses.replace(c, window=1.0, simulator=dataclasses.replace(c.simulator, duration=1.0), **overrides)


def test_criterion_from_states_does_not_depend_on_the_log_period_but_the_log_trapezoid_did():
    a = simulate_hydraulic_loop(_short_case(log_period=5e-3), "p", 32.0)
    b = simulate_hydraulic_loop(_short_case(log_period=1e-3), "p", 32.0)
    for key in ("input_energy", "error_energy"):
        assert a[key] == pytest.approx(b[key], rel=1e-9)
        # the former trapezoid over the logged samples moves by more than 0.5 % between the periods
        assert abs(a[key + "_log"] / b[key + "_log"] - 1.0) > 5e-3
        # ... and over-estimates at 5 ms (the step at 0.5 s falls between samples)
        assert a[key + "_log"] > a[key]


def test_pressure_minimum_is_taken_every_step_and_marks_cavitation():
    out = simulate_hydraulic_loop(_short_case(log_period=5e-3), "p", 8.0)
    logged_min = out["x"][:, 2:].min()
    assert out["min_pressure"] < -2e5 < logged_min < 0.0     # -0.23 MPa per step; the 5 ms log sees less
    assert not out["valid"]
    assert 0.5 < out["cavitation_time"] < 0.55
    ok = simulate_hydraulic_loop(_short_case(cavitation_pressure=-1e6), "p", 8.0)
    assert ok["valid"] and np.isnan(ok["cavitation_time"])


# --- the LQ argument, the 1.547 bound, Δm --------------------------------------------------------

@pytest.mark.parametrize("rho,kv", [(1.0, 0.245), (0.01, 0.245), (4.0, 3.0)])
def test_p_control_is_the_lq_optimum_of_the_integrating_cylinder(rho, kv):
    assert integrator_lq_gain(rho, kv) == pytest.approx(1.0 / np.sqrt(rho), rel=1e-9)


def test_cylinder_velocity_gain_is_the_no_load_speed():
    assert cylinder_velocity_gain() == pytest.approx(0.245, abs=1e-3)


@pytest.mark.parametrize("lam", [0.5, 2.0, 8.0])
def test_ideal_third_order_step_costs_1_547_times_p_at_equal_error(lam):
    je, jv = chain_step_integrals(3, lam, 1.0)
    e = lambda t: np.exp(-lam * t) * (1 + lam * t + (lam * t) ** 2 / 2)          # noqa: E731
    de = lambda t: -np.exp(-lam * t) * lam ** 3 * t ** 2 / 2                      # noqa: E731
    assert je == pytest.approx(quad(lambda t: e(t) ** 2, 0, np.inf)[0], rel=1e-9)
    assert jv == pytest.approx(quad(lambda t: de(t) ** 2, 0, np.inf)[0], rel=1e-9)
    assert je == pytest.approx(33 / 16 / lam, rel=1e-12) and jv == pytest.approx(3 / 16 * lam, rel=1e-12)
    # the first-order loop e = exp(-a t) with the same ∫e² = 1/(2a) needs ∫ė² = a/2
    a = 1.0 / (2.0 * je)
    assert jv / (a / 2.0) == pytest.approx(1.546875, rel=1e-12)
    assert ideal_chain_energy_ratio(3) == pytest.approx(99 / 64, rel=1e-12)
    assert ideal_chain_energy_ratio(1) == pytest.approx(1.0, rel=1e-12)


def _states(p, n=6, seed=2):
    rng = np.random.default_rng(seed)
    span = p.supply_pressure - p.tank_pressure
    return [[rng.uniform(0.05, 0.45), rng.uniform(-0.2, 0.2), p.tank_pressure + span * rng.uniform(0.1, 0.9),
             p.tank_pressure + span * rng.uniform(0.1, 0.9)] for _ in range(n)]


def test_added_mass_cancels_in_the_linearizing_law():
    """L_f³h and L_gL_f²h both scale with 1/m; only m'(x1) = ρ(A_A - A_B) leaves a trace (≤ 2.3e-6 over 200 states)."""
    p = HydraulicCylinderParameters()
    nominal = exact_feedback_linearization(*hydraulic_symbolic(p, 1, added_mass=0.0))
    heavy = exact_feedback_linearization(*hydraulic_symbolic(p, 1, added_mass=150.0))
    for x in _states(p):
        G0, b0 = nominal.evaluate(x)
        G1, b1 = heavy.evaluate(x)
        assert b0[0] / G0[0, 0] == pytest.approx(b1[0] / G1[0, 0], rel=1e-5)
        assert G1[0, 0] / G0[0, 0] == pytest.approx(p.basic_mass / (p.basic_mass + 150.0), rel=0.02)
        # the independent chain-rule route gives the derivation's numbers
        lf3, lg = lie_derivatives_with_mass(x, p, 150.0)
        assert lf3 == pytest.approx(b1[0], rel=1e-9) and lg == pytest.approx(G1[0, 0], rel=1e-9)
    # without oil mass in the chambers the cancellation is exact
    dry = dataclasses.replace(p, oil_density=1e-12)
    for x in _states(p):
        r0 = np.divide(*lie_derivatives_with_mass(x, dry, 0.0))
        r1 = np.divide(*lie_derivatives_with_mass(x, dry, 150.0))
        assert r0 == pytest.approx(r1, rel=1e-12)


# --- loop options ------------------------------------------------------------------------------------

def test_plant_parameter_factors_change_the_plant_only():
    built = make_hydraulic_diagram(HydraulicLoopConfig(plant_parameter_factors={"flow_coefficient": 1.1}))
    nominal = HydraulicCylinderParameters().flow_coefficient
    assert built.parts["plant"].parameters.flow_coefficient == pytest.approx(1.1 * nominal)
    assert built.config.parameters.flow_coefficient == nominal
    with pytest.raises(ValueError, match="not a field of HydraulicCylinderParameters"):
        HydraulicLoopConfig(plant_parameter_factors={"valve_gain": 1.1}).validate()
    with pytest.raises(ValueError, match="flow_coefficient"):
        HydraulicLoopConfig(plant_parameter_factors={"flow_coefficient": -1.0}).validate()


def _feedback_row(built, name="efl_pio"):
    law = built.diagram.GetSubsystemByName(f"{name}_state_feedback")
    return law.D()


def test_disturbance_rejection_off_removes_only_the_d_hat_term():
    on = make_hydraulic_diagram(HydraulicLoopConfig(controller="efl_pio"))
    off = make_hydraulic_diagram(HydraulicLoopConfig(controller="efl_pio", disturbance_rejection=False))
    row_on, row_off = _feedback_row(on), _feedback_row(off)
    assert row_on.shape == (1, 5) and row_on[0, 4] == -1.0
    np.testing.assert_array_equal(row_off, row_on[:, :4])            # the same K, no -d̂
    assert "observer" in off.parts and "d_hat" in off.loggers        # the PI-Observer still runs
    with pytest.raises(TypeError, match="disturbance_rejection"):
        HydraulicLoopConfig(disturbance_rejection="no").validate()


def test_sensor_valve_model_scale_by_direction():
    exact = ValveFlowModel()
    scaled = ValveFlowModel(flow_scale=(1.05, 0.95))
    pa, pb = rest_state(0.2)[2:]
    for uv, k in ((1.0, 1.05), (-1.0, 0.95)):
        np.testing.assert_allclose(scaled.flows([pa, pb], uv), k * exact.flows([pa, pb], uv), rtol=1e-12)
    with pytest.raises(ValueError, match="flow_scale"):
        ValveFlowModel(flow_scale=(1.0, 0.0))


# --- dynamic f_syn, study configs -----------------------------------------------------------------

def test_passive_cylinder_dynamics_settles_to_the_throttle_law():
    from pydrake.systems.framework import DiagramBuilder as Builder
    from drake_pio.systems.hydraulic import PassiveCylinder, PassiveCylinderDynamics, passive_cylinder_rates
    p = PassiveCylinderDynamics()
    b = Builder()
    passive = b.AddSystem(PassiveCylinder(p))
    v = 0.2
    b.ExportInput(passive.get_cart_state_input_port(), "x")
    d = b.Build()
    sim = Simulator(d)
    d.get_input_port(0).FixValue(sim.get_mutable_context(), [0.2, v, 0.0, 0.0])
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.AdvanceTo(0.5)
    force = passive.get_force_output_port().Eval(passive.GetMyContextFromRoot(sim.get_context()))[0]
    dp = (p.area * v / p.throttle_coefficient) ** 2                 # Q_t = A_s v at steady state
    assert force == pytest.approx(-(p.preload_force + p.area * dp), rel=1e-3)    # -6 kN (4 kN + F_0)
    assert passive_cylinder_rates([p.precharge_pressure] * 2, 0.0, p)[2] == -p.preload_force
    with pytest.raises(ValueError, match="throttle_coefficient"):
        PassiveCylinderDynamics(throttle_coefficient=0.0).validate()


def test_dynamic_f_syn_loop_builds_and_converts_to_autodiff():
    built = make_hydraulic_diagram(HydraulicLoopConfig(passive_cylinder_acting=True, passive_cylinder_model="dynamic",
                                                       controller="p", gain=8.0))
    assert built.diagram.HasSubsystemNamed("cylinder_passive_cylinder")
    built.diagram.ToAutoDiffXd()                                         # template systems and C++ primitives only
    with pytest.raises(ValueError, match="passive_cylinder_model"):
        HydraulicLoopConfig(passive_cylinder_model="spring").validate()


def test_sensitivity_and_all_cases_configs_reject_bad_input():
    from drake_pio.scenarios.hydraulic import HydraulicAllCases, HydraulicSensitivity, PlantVariation
    ok = HydraulicSensitivity(variations=[PlantVariation(), PlantVariation(label="B_v +10%",
                                                                          plant_parameter_factors={"flow_coefficient": 1.1})])
    cases = ok.validate().sweep_cases()
    assert len(cases) == 2 * len(ok.loops) and cases[-1]["config"]["plant_parameter_factors"] == {"flow_coefficient": 1.1}
    with pytest.raises(ValueError, match="unique"):
        HydraulicSensitivity(variations=[PlantVariation(), PlantVariation()]).validate()
    with pytest.raises(ValueError, match="unknown controller"):
        HydraulicSensitivity(loops=[["pid", "1"]]).validate()
    with pytest.raises(ValueError, match="not a field"):
        HydraulicSensitivity(variations=[PlantVariation(plant_parameter_factors={"gain": 2.0})]).validate()
    with pytest.raises(ValueError, match="rows 1..8"):
        HydraulicAllCases(cases=[9]).validate()
    with pytest.raises(ValueError, match="response_p_gain"):
        HydraulicAllCases(response_p_gain=3.0).validate()


def test_virtual_sensor_flow_scale_is_validated():
    from drake_pio.builders.virtual_sensor import VirtualSensorLoopConfig
    with pytest.raises(ValueError, match="sensor_flow_scale"):
        VirtualSensorLoopConfig(sensor_flow_scale=[1.0, -1.0]).validate()
    from drake_pio.scenarios.virtual_sensor import VirtualSensorErrorBudget
    with pytest.raises(ValueError, match="sensor_flow_scale"):
        VirtualSensorErrorBudget(flow_scales=[[1.0, 1.0], [0.0, 1.0]]).validate()


def test_lq_bound_claims_read_the_trajectories():
    from drake_pio.scenarios.hydraulic import lq_bound_claims
    # P on the front e = 1/(2a), u = a/2 (k_v = 1); EFL-PIO at exactly the ideal bound above it
    p_rows = [{"case": 1, "controller": "p", "gain": a, "input_energy": a / 2, "error_energy": 1 / (2 * a)}
              for a in (1.0, 2.0, 4.0, 8.0)]
    efl = [{"case": 1, "controller": "efl_pio", "gain": a, "input_energy": 1.6 * a / 2, "error_energy": 1 / (2 * a)}
           for a in (1.5, 3.0, 6.0)]
    (claim,) = lq_bound_claims(p_rows + efl)
    assert claim["verdict"].startswith("holds (every EFL loop at or above")
    below = [dict(r, input_energy=0.9 * r["input_energy"] / 1.6) for r in efl]
    (claim,) = lq_bound_claims(p_rows + below)
    assert claim["verdict"].startswith("does not hold")


def test_sensitivity_claims_compare_against_the_nominal_plant():
    from drake_pio.scenarios.base import ScenarioResult
    from drake_pio.scenarios.hydraulic import _sensitivity_claims

    def row(variation, factors, added_mass, ctl, gain, final, stop=False, e2=0.01, q=1e10):
        # the labels are display text only: the claims find the loops by plant, controller, gain, q
        return {"variation": f"row {variation}", "loop_label": f"loop {ctl} {gain}", "controller": ctl,
                "gain": float(gain), "q": q, "base_q": 1e10, "factors": factors, "added_mass": added_mass,
                "int_u2": 0.1, "int_e2": e2, "final_error_m": final, "hit_end_stop": stop, "tolerance_m": 2e-3}

    loops = [row(0, {}, 0.0, "efl_pio", 1, -0.014), row(1, {}, 0.0, "p", 8, -1e-4),
             row(2, {"flow_coefficient": 0.9}, 0.0, "efl_pio", 1, 0.038),
             row(3, {"flow_coefficient": 1.1}, 0.0, "efl_pio", 1, -0.35, stop=True),
             row(4, {}, 150.0, "efl_pio", 1, -0.014)]
    claims = {c["claim"][:30]: c["verdict"] for c in _sensitivity_claims(ScenarioResult("s", values={"loops": loops}))}
    assert list(claims.values()) == ["holds"] * 4, claims
    # a slow loop that is equally far from the reference on the heavy plant is not a Δm effect; a moved one is
    loops[-1] = row(4, {}, 150.0, "efl_pio", 1, -0.030)
    verdicts = [c["verdict"] for c in _sensitivity_claims(ScenarioResult("s", values={"loops": loops}))
                if "Δm" in c["claim"]]
    assert verdicts == ["does not hold"]
