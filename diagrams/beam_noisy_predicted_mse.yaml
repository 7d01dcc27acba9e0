# Thesis §2.5.1 case (b) as beam_noisy.yaml (the FEM beam with the tip contact (2.46), noise
# C_h h(t) of 0.5 %, real xi 10 % above the observers'), with the PI-Observers at q = 1e10, 1e14,
# 1e16 and the library's predicted-MSE criterion in continuous time (ContinuousPredictedMSEObserver:
# a C++ bank of 17 free-running continuous members, q = 1e13 ... 1e21 at half decades, and a
# selector every noise period; settings of docs/decisions/predicted_mse.md, chosen on tuning seeds
# 1-5 and the noise-free run of the continuous replay study, not retuned here).
# Fixed-step radau3 at the noise period (see builders/beam.py).
kind: beam_comparison
description: "Beam + tip contact, noise 0.5 %, real xi +10 %: PIO q=1e10/1e14/1e16 vs API predicted-MSE (continuous)"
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
