# Flexible-joint arm (thesis §3.4.1): EFL-Lue with faster Luenberger poles (-60 ... -75), the same K: diverges; the angle bound ends the run at once
kind: arm_efl
description: "Arm §3.4.1, EFL-Lue with Luenberger poles -60 ... -75 (same K), disturbed: diverges, ended by the 3 rad angle bound (Fig 3.3(b))"
controller: luenberger
observer_design: thesis
controller_poles: [-10.0, -10.0, -10.0, -10.0]
observer_q: 0.0
observer_poles: [-60.0, -65.0, -70.0, -75.0]
reference_step: 1.0
reference_step_time: 0.5
inertia_factor: 0.75
external_torque: 0.003
external_torque_time: 3.0
angle_bound: 3.0
cases: [disturbed]
simulator: {duration: 10.0, wall_clock_limit: 900.0, config: {integration_scheme: runge_kutta5, accuracy: 1.0e-7, max_step_size: 0.01}}
