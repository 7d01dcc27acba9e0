# Flexible-joint arm (thesis §3.4.1): EFL-PIO, gain designed for the loop's real disturbance column
kind: arm_efl
description: "Arm §3.4.1, EFL-PIO (loop design), unit step, I_real = 0.75 I, M_ex = 3 N·mm at t >= 3 s (Figs 3.3, 3.4)"
controller: pio
observer_design: loop
controller_poles: [-10.0, -10.0, -10.0, -10.0]
observer_q: 0.0
observer_poles: [-3000.0, -3030.0, -3060.0, -3090.0, -3120.0]
reference_step: 1.0
reference_step_time: 0.5
inertia_factor: 0.75
external_torque: 0.003
external_torque_time: 3.0
cases: [nominal, disturbed]
simulator: {duration: 10.0, wall_clock_limit: 900.0, config: {integration_scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}}
