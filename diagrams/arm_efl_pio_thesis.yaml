# Flexible-joint arm (thesis §3.4.1): EFL-PIO with the thesis's design (Riccati gain on (3.21), N = e_2)
kind: arm_efl
description: "Arm §3.4.1, EFL-PIO with the thesis's observer design (Riccati q = 1e6 on (3.21)), unit step, disturbed"
controller: pio
observer_design: thesis
controller_poles: [-10.0, -10.0, -10.0, -10.0]
observer_q: 1.0e6
reference_step: 1.0
reference_step_time: 0.5
inertia_factor: 0.75
external_torque: 0.003
external_torque_time: 3.0
cases: [nominal, disturbed]
simulator: {duration: 10.0, wall_clock_limit: 900.0, config: {integration_scheme: runge_kutta5, accuracy: 1.0e-7, max_step_size: 0.01}}
