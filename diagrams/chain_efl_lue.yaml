# MIMO mass-spring chain (thesis §3.4.2): EFL-Lue (three Luenberger observers of the PIOs' bandwidth), compared with EFL-PIO
kind: chain_efl
description: "Chain §3.4.2, EFL-Lue vs EFL-PIO, refs 0.25/0.3 m, thesis disturbances; P_K sweep of EFL-Lue (Fig 3.8 half)"
controller: luenberger
comparison: pio
observer_q: [1.0e+14, 1.0e+24, 1.0e+14]
references: [0.25, 0.3]
disturbances: {d1_offset: 5.0, d2_amplitude: 10.0, d2_frequency: 5.0, d3_amplitude: 20.0, d3_frequency: 10.0}
pk_controllers: [luenberger]
pk_pole_scales: [0.4, 0.6, 0.8, 1.0, 1.25, 1.6, 2.0]
pk_window: 10.0
steady_state_window: 1.0
rms_start: 0.5
lue_alternatives: [[30.0, 150.0, 30.0]]
log_period: 0.002
simulator: {duration: 10.0, wall_clock_limit: 600.0, config: {integration_scheme: runge_kutta3, accuracy: 1.0e-3, max_step_size: 0.002, use_error_control: false}}
