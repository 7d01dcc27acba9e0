# Noisy variant with a persistence condition on the position reset (not in the thesis): rule 1 fires only
# after its pressure condition held for 3 samples (30 ms). See virtual_sensor_noisy.yaml for the printed rule.
# Thesis §4.2 (Figs. 4.7-4.10): position control of the hydraulic cylinder (4.1) without a position
# sensor. A discrete PI-Observer at 10 ms on the simplified model (4.8) estimates the velocity from the
# two chamber pressures; the virtual position is its integral, corrected by the reset rules at the end
# stops. A P loop on the virtual position runs beside the same P loop on the measured position.
# The reference drives the piston twice into an end stop (0.52 m, -0.02 m) so that the resets act.
kind: virtual_sensor
description: "Hydraulic cylinder, noisy sensors, position reset after 3 samples in a row (not in the thesis): P loop on the virtual vs the measured position"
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
pressure_noise_std: 8.0e+4   # Pa: 1 % of p_0 (Table 4.2: measurement error about ±2 %)
position_noise_std: 5.0e-3   # m: 1 % of the stroke H
friction: true
passive_cylinder: false
added_mass: 0.0
resets_enabled: true
reset_persistence_samples: 3
simulator:
  duration: 24.0
  seed: 1
  config:
    integration_scheme: runge_kutta3   # same metrics as radau3 (1e-5) to 4 digits, faster under the valve dither
    accuracy: 1.0e-4
    max_step_size: 1.0e-2
