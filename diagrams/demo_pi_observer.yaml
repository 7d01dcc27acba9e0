# A mass-spring-damper with an unknown load (a 2 N step at 2 s plus a 1 N, 0.5 Hz sine):
# a PI-Observer (thesis (2.9), q = 1e8) against a Luenberger observer of the same Riccati design.
kind: pi_observer_demo
description: "Mass-spring-damper, unknown step + sine load: PI-Observer vs Luenberger (continuous)"
q: 1.0e+8
noise_std: 1.0e-5
time_period: 0.0
simulator:
  duration: 10.0
  seed: 1
  config:
    integration_scheme: runge_kutta3   # non-stiff: 2x less CPU than radau3, metrics equal to 9e-7 (docs/decisions/integrators.md)
    accuracy: 1.0e-6
    max_step_size: 1.0e-3
