# Thesis §2.5.1 case (b), Figs. 2.10-2.12: the FEM beam (5 elements, clamped) excited at its first
# natural frequency hits the one-sided contact (2.46) at x9 >= 1 mm about every 57 ms.
# White noise C_h h(t), C_h = [0.3, 1], std 4.5e-3 mm = 0.5 % of the x7 amplitude (0.91 mm), and
# the real damping xi 10 % above the observers'. 
# Fixed-step radau3 at the noise period (see builders/beam.py). PI-Observers at q = 1e10, 1e14, 1e16 and three API-Observers
# (the literal cost (2.41) with mu = 1/(1 um)^2; the log-q criterion with mu = 1/sigma^2,
# sigma = 0.5 % of the x7 amplitude, over q in [1, 1e30] and over [1e10, 1e16]) side by side, continuous time.
# The library's predicted-MSE criterion in continuous time runs in beam_noisy_predicted_mse.yaml
# (its bank of 17 continuous members adds 357 states to this file's radau3 solve).
kind: beam_comparison
description: "Beam + tip contact, noise 0.5 %, real xi +10 %: PIO q=1e10/1e14/1e16 vs API (continuous)"
case: noisy
figure_numbers: ["2.10", "2.11", "2.12"]
excitation_amplitude: 0.1        # N at the tip, at the first natural frequency (17.4 Hz)
plant_xi_factor: 1.1
noise_std: 4.5e-3               # mm, std of h(t)
noise_gains: [0.3, 1.0]
noise_period: 1.0e-4
q_values: [1.0e+10, 1.0e+14, 1.0e+16]
time_period: 0.0
api:
  - label: "API thesis"
    criterion: thesis
    q_initial: 1.0e+10
    alpha: 0.1
    beta: 10.0
    mu: 1.0e+6                   # 1/mm^2: tolerance 1 um (thesis: mu = inverse tolerance)
  - label: "API log"
    criterion: log
    log_weight: 1.0
    q_initial: 1.0e+10
    alpha: 0.1
    beta: 10.0
    mu: 4.9e+4                   # 1/mm^2: 1/sigma^2, sigma = 4.5e-3 mm
  - label: "API log 1e10-1e16"              # the log criterion with q kept within the fixed observers' range
    criterion: log
    log_weight: 1.0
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
    max_step_size: 1.0e-4
    use_error_control: false
