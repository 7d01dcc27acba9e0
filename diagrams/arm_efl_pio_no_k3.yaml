# Flexible-joint arm (thesis §3.4.1): EFL-PIO (loop design) without the -K3·d̂ term of ṽ (c(x̂)·d̂ kept): the steady offset K3·M_ex/(I·K1) that the term removes
kind: arm_efl
description: "Arm §3.4.1, EFL-PIO (loop design) with disturbance_rejection false: only -K3·d̂ removed, offset K3·M_ex/(I·K1) = 1.33 rad expected, disturbed"
controller: pio
observer_design: loop
controller_poles: [-10.0, -10.0, -10.0, -10.0]
observer_q: 0.0
observer_poles: [-3000.0, -3030.0, -3060.0, -3090.0, -3120.0]
disturbance_rejection: false
reference_step: 1.0
reference_step_time: 0.5
inertia_factor: 0.75
external_torque: 0.003
external_torque_time: 3.0
cases: [disturbed]
simulator: {duration: 10.0, wall_clock_limit: 900.0, config: {integration_scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}}
