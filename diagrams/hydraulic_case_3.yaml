# Table 4.2, case III: P, EFL-Lue and EFL-PIO position control of the full cylinder (4.1),
# P_K = [int u^2, int e^2] (3.32) over each controller's gain family (one panel of Fig. 4.2).
kind: hydraulic_case
description: "Table 4.2 case III: dm = 0 kg, f_syn acting, measurement error ±0 %; P / EFL-Lue / EFL-PIO P_K trajectories"
case: 3
added_mass: 0.0
passive_cylinder_acting: true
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
