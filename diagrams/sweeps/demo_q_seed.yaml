# PI-Observer demo (mass-spring-damper, unknown step + sine load) over the design parameter q
# and the noise seed: how the estimate's error depends on q (2.22).
#   drake-pio sweep diagrams/sweeps/demo_q_seed.yaml            (2 local processes)
#   drake-pio sweep diagrams/sweeps/demo_q_seed.yaml --local-dask 2
description: "PI-Observer demo over q = 1e4 ... 1e12 and two noise seeds"
scenario: ../demo_pi_observer.yaml
axes:
  - q=log:1e4:1e12:5
  - simulator.seed=1,2
executor: process
workers: 2
wall_clock_limit: 300.0
out: out/sweeps/demo_q_seed
