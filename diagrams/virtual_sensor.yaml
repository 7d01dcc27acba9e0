# Thesis §4.2 (Figs. 4.7-4.10): position control of the hydraulic cylinder (4.1) without a position
# sensor. A discrete PI-Observer at 10 ms on the simplified model (4.8) estimates the velocity from the
# two chamber pressures; the virtual position is its integral, corrected by the reset rules at the end
# stops. A P loop on the virtual position runs beside the same P loop on the measured position.
# The reference drives the piston twice into an end stop (0.52 m, -0.02 m) so that the resets act.
kind: virtual_sensor
description: "Hydraulic cylinder, no noise: P loop on the PI-Observer virtual position vs the measured position"
design:
  q: 1.0e+18
  state_weights: [1.0, 1.0e+8, 1.0e+8]
  f_design: -1.0
  period: 0.01
  discrete_design: zoh          # (4.10), as in the thesis; riccati diverges under the reset rules and is refused
reference_times: [0.0, 4.0, 8.0, 12.0, 16.0, 20.0]
reference_positions: [0.25, 0.52, 0.15, 0.35, -0.02, 0.30]
proportional_gain: 20.0
initial_position: 0.0
pressure_noise_std: 0.0
position_noise_std: 0.0
friction: true
passive_cylinder: false
added_mass: 0.0
resets_enabled: true
reset_persistence_samples: 1   # the printed rule: immediate
simulator:
  duration: 24.0
  seed: 0
  config:
    integration_scheme: radau3
    accuracy: 1.0e-5
    max_step_size: 1.0e-2
