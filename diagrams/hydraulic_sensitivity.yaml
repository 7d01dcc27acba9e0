# Robustness of the three position loops of §4.1.5 to plant parameters the controllers get wrong:
# the valve flow coefficient B_v (±5 %, ±10 %), the bulk modulus E_max (±20 %), the dead volumes
# V_cA, V_cB (×0.5, ×2), the supply pressure p_0 (±10 %) and the mass Δm = 150 kg; the plant of
# Table 4.2 case III (f_syn acting, no noise). Each row's loops run on the sweep engine
# (drake_pio.sweep.sweep); the figure shows which loops keep the reference.
kind: hydraulic_sensitivity
description: "Plant parameter errors (B_v, E, V, p_0, Δm) against P, EFL-Lue, EFL-PIO (case III plant)"
case: 3
added_mass: 0.0
passive_cylinder_acting: true
noise_level: 0.0
observer_q: 1.0e+10
initial_position: 0.1
reference_times: [0.0, 0.5, 4.0]
reference_values: [0.1, 0.2, 0.15]
window: 8.0
log_period: 0.005
tolerance: 0.002
workers: 1
loops: [[p, "8"], [efl_lue, "2"], [efl_lue, "6"], [efl_pio, "1"], [efl_pio, "2"], [efl_pio, "6"]]
variations:
  - label: nominal
  - label: "B_v -10%"
    plant_parameter_factors: {flow_coefficient: 0.9}
  - label: "B_v -5%"
    plant_parameter_factors: {flow_coefficient: 0.95}
  - label: "B_v +5%"
    plant_parameter_factors: {flow_coefficient: 1.05}
  - label: "B_v +10%"
    plant_parameter_factors: {flow_coefficient: 1.1}
  - label: "E -20%"
    plant_parameter_factors: {max_bulk_modulus: 0.8}
  - label: "E +20%"
    plant_parameter_factors: {max_bulk_modulus: 1.2}
  - label: "V_c x0.5"
    plant_parameter_factors: {dead_volume_a: 0.5, dead_volume_b: 0.5}
  - label: "V_c x2"
    plant_parameter_factors: {dead_volume_a: 2.0, dead_volume_b: 2.0}
  - label: "p_0 -10%"
    plant_parameter_factors: {supply_pressure: 0.9}
  - label: "p_0 +10%"
    plant_parameter_factors: {supply_pressure: 1.1}
  - label: "Δm +150 kg"
    added_mass: 150.0
  # faster observers (PI-Observer poles ≈ 56 rad/s instead of 17.8) under the flow-coefficient error
  - label: "nominal, q=1e14"
    observer_q: 1.0e+14
    loops: [[efl_pio, "2"], [efl_pio, "6"]]
  - label: "B_v -10%, q=1e14"
    plant_parameter_factors: {flow_coefficient: 0.9}
    observer_q: 1.0e+14
    loops: [[efl_pio, "1"], [efl_pio, "6"]]
  - label: "B_v +10%, q=1e14"
    plant_parameter_factors: {flow_coefficient: 1.1}
    observer_q: 1.0e+14
    loops: [[efl_pio, "2"], [efl_pio, "6"]]
simulator:
  duration: 8.0
  seed: 3
  wall_clock_limit: 180.0
  config:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-05
    max_step_size: 0.001
    use_error_control: false
