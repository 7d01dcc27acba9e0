# Thesis §2.5.1 case (b), noise C_h h(t) of 0.5 % and the real xi 10 % above the observers' (Figs. 2.13-2.15), discrete
# at T = 1e-4 s, with both discrete designs side by side: the FEM beam hits the one-sided contact (2.46)
# at x9 >= 1 mm about every 57 ms; every observer is built once with the ZOH design (4.10) (labels [zoh])
# and once with the discrete Riccati design on the ZOH of the extended plant (labels [riccati]).
# Fig. 2.13 *_contact_force_designs shows the fixed-q PI-Observers (q = 1e10, 1e14, 1e16) of both designs
# side by side (builders/beam.py; numbers in docs/decisions/observers.md).
# API-Observers: the two kept within [1e10, 1e16] of beam_noisy_discrete.yaml. Over [1, 1e30] the discrete
# Riccati equation of this beam at 1e-4 s cannot be solved above q = 1e25 in double precision, and the
# predicted-MSE criterion is designed on the (4.10) members: those stay in beam_noisy_discrete.yaml.
kind: beam_comparison
description: "Beam + tip contact, noise 0.5 %, real xi +10 %: PIO q=1e10/1e14/1e16 vs API, discrete T = 1e-4 s: (4.10) vs discrete Riccati design"
case: noisy
figure_numbers: ["2.13", "2.14", "2.15"]
excitation_amplitude: 0.1        # N at the tip, at the first natural frequency (17.4 Hz)
plant_xi_factor: 1.1
noise_std: 4.5e-3               # mm, std of h(t)
noise_gains: [0.3, 1.0]
noise_period: 1.0e-4
q_values: [1.0e+10, 1.0e+14, 1.0e+16]
time_period: 1.0e-4
discrete_designs: [zoh, riccati]   # every observer twice: (4.10) and the discrete Riccati design
api:
  - label: "API log 1e10-1e16"              # the log criterion with q kept within the fixed observers' range
    criterion: log
    log_weight: 1.0
    q_initial: 1.0e+10
    alpha: 0.1
    beta: 10.0
    q_min: 1.0e+10
    q_max: 1.0e+16
    mu: 4.9e+4
  - label: "API innovation 1e10-1e16"         # the library's option: free-running members, EWMA of innovations (tau = 1 ms)
    criterion: innovation                     # one setting for every case (not tuned per case)
    log_weight: 0.1
    adaptation_period: 1.0e-3
    q_initial: 1.0e+10
    alpha: 0.1
    beta: 10.0
    q_min: 1.0e+10
    q_max: 1.0e+16
    mu: 4.9e+4
log_period: 2.0e-4
zoom_start: 0.412               # s: the largest pulse (0.419-0.426 s, 85 m/s^2)
zoom_end: 0.434
simulator:
  duration: 1.0
  seed: 1
  config:
    integration_scheme: radau3
    accuracy: 1.0e-3
    max_step_size: 1.0e-3
    use_error_control: true
