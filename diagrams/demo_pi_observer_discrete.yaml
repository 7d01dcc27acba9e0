# The demo with both observers discrete at 1 ms: exact ZOH of the closed-loop observers (4.10).
kind: pi_observer_demo
description: "Mass-spring-damper, unknown step + sine load: PI-Observer vs Luenberger (discrete, 1 ms)"
q: 1.0e+8
noise_std: 1.0e-5
time_period: 1.0e-3
discrete_design: zoh             # the PI-Observer: (4.10), as in the thesis; riccati: the discrete Riccati design
simulator:
  duration: 10.0
  seed: 1
  config:
    integration_scheme: runge_kutta3   # non-stiff: 2x less CPU than radau3, metrics equal to 9e-7 (docs/decisions/integrators.md)
    accuracy: 1.0e-6
    max_step_size: 1.0e-3
