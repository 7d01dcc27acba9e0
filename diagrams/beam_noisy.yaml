# Thesis §2.5.1 case (b), Figs. 2.10-2.12: the FEM beam (5 elements, clamped) excited at its first
# natural frequency hits the one-sided contact (2.46) at x9 >= 1 mm about every 57 ms.
# White noise C_h h(t), C_h = [0.3, 1], std 4.5e-3 mm = 0.5 % of the x7 amplitude (0.91 mm), and
# the real damping xi 10 % above the observers'. 
# Fixed-step radau3 at the noise period (see builders/beam.py). PI-Observers at q = 1e10, 1e14, 1e16 and four API-Observers
# (the literal cost (2.41) with mu = 1/(1 um)^2; the log-q criterion with mu = 1/sigma^2,
# sigma = 0.5 % of the x7 amplitude, over q in [1, 1e30] and over [1e10, 1e16]) and the library's
# predicted-MSE criterion (docs/decisions/predicted_mse.md) side by side, continuous time.
kind: beam_comparison
description: "Beam + tip contact, noise 0.5 %, real xi +10 %: PIO q=1e10/1e14/1e16 vs API, incl. predicted-MSE (continuous)"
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
  - label: "API predicted-MSE"                # the library's predicted-MSE criterion, continuous realisation
    criterion: predicted_mse                  # (ContinuousPredictedMSEObserver: C++ bank of continuous members,
    q_initial: 1.0e+13                        # selector every noise period 1e-4 s); settings chosen on tuning
    alpha: 0.31622776601683794                # seeds 1-5 + the noise-free run of the continuous replay study
    beta: 3.1622776601683795                  # (docs/decisions/predicted_mse.md), not retuned here
    q_min: 1.0e+13
    q_max: 1.0e+21                            # the continuous study's noise-free choice (no held-y ripple)
    noise_gains: [0.3, 1.0]                   # C_h
    bandwidth: 500.0                          # omega_p, rad/s
    noise_member_q: 1.0e+16
    power_member_q: 3.1622776601683795e+14    # 1e14.5
    noise_window: 501                         # selector events (50 ms)
    power_time_constant: 5.0e-4               # s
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
