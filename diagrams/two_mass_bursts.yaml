# Second test plant of the Advanced PI-Observer (not from the thesis): two masses on springs
# (k = 1e4 N/m, 1 kg each: 9.8 and 25.8 Hz), a known 5 N sine at 3 Hz on m1, and an unknown
# force on m2 made of three half-sine bursts (20 N / 20 ms at 0.5 s, -15 N / 30 ms at 1.2 s,
# 10 N / 15 ms at 1.9 s) between quiet stretches. x2 is measured with 0.1 mm white noise.
# Discrete PI-Observers (4.10) at T = 1 ms: q = 1e8, 1e9 (the best fixed q with noise on a
# half-decade sweep), 1e11.5 (the best without), and the thesis's API (2.41), Fig. 2.3, with
# mu = 1/sigma^2, and the predicted-MSE criterion (docs/decisions/predicted_mse.md). Measured by
# replay on fresh seeds 101-115 (examples/predicted_mse_study.py), against the best fixed q of a
# half-decade sweep: with noise 1.054x the best fixed q (1e9), better in 1 of 15 seeds (not met);
# without noise 1.126x the best fixed q (1e11.5).
kind: two_mass_bursts
description: "Two masses, 3 half-sine force bursts, 0.1 mm noise: PIO q = 1e8/1e9/1e11.5 vs API thesis and predicted-MSE (discrete, T = 1 ms)"
excitation_amplitude: 5.0
excitation_frequency: 3.0
burst_starts: [0.5, 1.2, 1.9]
burst_durations: [0.02, 0.03, 0.015]
burst_amplitudes: [20.0, -15.0, 10.0]
noise_std: 0.1
q_values: [1.0e+8, 1.0e+9, 3.1622776601683795e+11]
time_period: 1.0e-3
api:
  - label: "API thesis"
    criterion: thesis
    q_initial: 1.0e+8
    alpha: 0.1
    beta: 10.0
    mu: 100.0                    # 1/mm^2: 1/sigma^2, sigma = 0.1 mm
  - label: "API predicted-MSE"                # the library's predicted-MSE criterion (docs/decisions/predicted_mse.md):
    criterion: predicted_mse                  # free-running half-decade bank 1e8-1e11.5, settings chosen on tuning
    q_initial: 1.0e+8                         # seeds 1-5 + the noise-free run, not retuned here
    alpha: 0.31622776601683794                # 10^-0.5: half-decade members
    beta: 3.1622776601683795
    q_min: 1.0e+8
    q_max: 3.1622776601683795e+11
    noise_gains: [1.0]                        # C_h
    bandwidth: 157.0                          # omega_p, rad/s (about pi / 20 ms)
    noise_member_q: 3.1622776601683795e+11    # 1e11.5
    power_member_q: 3.1622776601683795e+9     # 1e9.5
    noise_window: 101                         # samples (0.1 s)
    power_time_constant: 2.0e-3               # s
log_period: 1.0e-3
simulator:
  duration: 2.5
  seed: 1
  config:
    integration_scheme: runge_kutta3
    accuracy: 1.0e-6
    max_step_size: 1.0e-3
    use_error_control: true
