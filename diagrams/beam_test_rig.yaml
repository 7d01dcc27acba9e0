# Thesis §2.5.2, Figs. 2.17-2.18: the beam test rig, simulated (no rig data are available).
# Measurements y = [x7, x9], B = N (the known excitation enters the contact's channel, in m/s^2),
# contact at x9 >= 2.15 mm with a hysteretic Hunt-Crossley law (c = 4e-3 s/mm: the force is larger
# on loading than on unloading, each impact dissipates energy) standing in for the rig's
# elastic-plastic contact. Independent white noise of 0.5 % of the amplitude on both channels,
# real xi 10 % above the observers'. Discrete observers at T = 1e-4 s, as on the rig (thesis: the
# discrete API-Observer), compared with PI-Observers at q = 1e8 and 1e12 as in Fig. 2.17.
kind: beam_comparison
description: "Simulated test rig: y = x7, x9, B = N, hysteretic contact at x9 >= 2.15: PIO q=1e8/1e12 vs API (discrete)"
case: test_rig
figure_numbers: ["2.17a", "2.17b", "2.18"]
outputs: [7, 9]
excitation: disturbance_channel
excitation_amplitude: 5.0        # m/s^2 on the tip's velocity row, at the first natural frequency
contact:
  gap: 2.15
  stiffness: 3.8e+6
  offset: 5.0e-4
  hysteresis: 4.0e-3
plant_xi_factor: 1.1
noise_std: 1.2e-2               # mm; times C_h = [1, 1]: 0.5 % of the x9 amplitude (~2.4 mm)
noise_gains: [1.0, 1.0]
noise_correlated: false
noise_period: 1.0e-4
q_values: [1.0e+8, 1.0e+12]
time_period: 1.0e-4
discrete_designs: [zoh]          # (4.10), as in the thesis; [zoh, riccati]: beam_*_discrete_designs.yaml
api:
  - label: "API thesis"
    criterion: thesis
    q_initial: 1.0e+8
    alpha: 0.1
    beta: 10.0
    mu: 1.0e+6
  - label: "API log"
    criterion: log
    log_weight: 1.0
    q_initial: 1.0e+8
    alpha: 0.1
    beta: 10.0
    mu: 6.9e+3                   # 1/mm^2: 1/sigma^2, sigma = 1.2e-2 mm
  - label: "API log 1e8-1e12"              # the log criterion with q kept within the fixed observers' range
    criterion: log
    log_weight: 1.0
    q_initial: 1.0e+8
    alpha: 0.1
    beta: 10.0
    q_min: 1.0e+8
    q_max: 1.0e+12
    mu: 6.9e+3
  - label: "API innovation 1e8-1e12"         # the library's option: free-running members, EWMA of innovations (tau = 1 ms)
    criterion: innovation                     # one setting for every case (not tuned per case)
    log_weight: 0.1
    adaptation_period: 1.0e-3
    q_initial: 1.0e+8
    alpha: 0.1
    beta: 10.0
    q_min: 1.0e+8
    q_max: 1.0e+12
    mu: 6.9e+3
log_period: 2.0e-4
zoom_start: 0.0                 # s; zoom_end <= zoom_start: zoom on the largest pulse
zoom_end: 0.0
simulator:
  duration: 1.0
  seed: 1
  config:
    integration_scheme: radau3
    accuracy: 1.0e-3
    max_step_size: 1.0e-3
    use_error_control: true
