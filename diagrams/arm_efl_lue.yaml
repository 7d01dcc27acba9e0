# Flexible-joint arm (thesis §3.4.1): EFL-Lue, the same K, Luenberger observer on z' = A z + b v~
kind: arm_efl
description: "Arm §3.4.1, EFL-Lue (Luenberger, same K), unit step, I_real = 0.75 I, M_ex = 3 N·mm at t >= 3 s (Fig 3.3)"
controller: luenberger
observer_design: thesis
controller_poles: [-10.0, -10.0, -10.0, -10.0]
observer_q: 0.0
observer_poles: [-40.0, -41.0, -42.0, -43.0]
reference_step: 1.0
reference_step_time: 0.5
inertia_factor: 0.75
external_torque: 0.003
external_torque_time: 3.0
cases: [nominal, disturbed]
simulator: {duration: 10.0, wall_clock_limit: 900.0, config: {integration_scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}}
