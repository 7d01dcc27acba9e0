# Table 4.2, case III with a dynamic f_syn: the opposing force comes from a passive double-rod cylinder
# whose chambers exchange oil through a throttle (PassiveCylinderDynamics), so the PI-Observer has a dynamic unknown input.
kind: hydraulic_case
description: "Table 4.2 case III with f_syn from a passive cylinder with its own dynamics (throttle + oil spring): P / EFL-Lue / EFL-PIO P_K trajectories"
case: 3
added_mass: 0.0
passive_cylinder_acting: true
passive_cylinder_model: dynamic
noise_level: 0.0
noise_period: 0.001
controllers: [p, efl_lue, efl_pio]
p_gains: [2.0, 4.0, 8.0, 16.0, 32.0]
efl_poles: [1.0, 2.0, 4.0, 6.0, 8.0]
observer_q: 1.0e+10
initial_position: 0.1
reference_times: [0.0, 0.5, 4.0]
reference_values: [0.1, 0.2, 0.15]
window: 8.0
log_period: 0.005
simulator:
  duration: 8.0
  seed: 3
  wall_clock_limit: 180.0
  config:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-05
    max_step_size: 0.001
    use_error_control: false
