# EFL-PIO against P in variants of Table 4.2 case III (§4.1.5, Fig. 4.2): per variant the ratio of
# EFL-PIO's energy to P's at equal control error int e^2 (3.32). Each variant is a case file with one
# change; loops a case file runs too ("as shipped", the EFL-PIO loops of "P on the valve voltage", the
# dynamic f_syn, the P loops of the faster observer) are computed once by drake-pio reproduce.
kind: hydraulic_efl_pio_variants
description: "EFL-PIO vs P in variants of case III: P on the valve voltage, a sine load, flow / velocity energy, a faster observer, a dynamic f_syn"
base: hydraulic_case_3
variants:
  # diagrams/hydraulic_case_3.yaml itself: P K_p = 2..32 1/m, EFL-PIO lambda = 1..8 1/s
  - label: "as shipped (case III)"
  # P on the valve voltage u_v = K_p e (V/m) without the dead-zone inverse; energy: the valve opening's
  # int u^2 for both (the same physical quantity; docs/decisions/hydraulic-variants.md)
  - label: "P on the valve voltage"
    reference: p_voltage
    reference_gains: [8.0, 16.0, 32.0, 64.0]
  # f_syn plus a load 1.5 kN sin(2 pi 1.5 Hz t) on the piston (f_syn alone is 2.4 ... 2.8 kN over the
  # references 0.1 ... 0.2 m): a disturbance whose d~ = d' of (4.2) does not vanish
  - label: "sine load 1.5 kN at 1.5 Hz"
    load_amplitude: 1500.0     # N
    load_frequency: 1.5        # Hz
    reference_gains: [2.0, 4.0, 8.0]
    efl_poles: [2.0, 4.0, 8.0]
  # energy of P_K as int Q_A^2 dt (m^6/s, valve flow into chamber A)
  - label: "flow energy ∫Q_A²"
    energy_signal: flow
    reference_gains: [2.0, 4.0, 8.0]
    efl_poles: [2.0, 4.0, 8.0]
  # energy of P_K as int x'^2 dt (m^2/s, piston velocity)
  - label: "velocity energy ∫ẋ²"
    energy_signal: velocity
    reference_gains: [2.0, 4.0, 8.0]
    efl_poles: [2.0, 4.0, 8.0]
  # a faster observer: EFL-PIO's PI-Observer at q = 1e14 (poles about 56 rad/s) instead of the file's 1e10
  # (17.8 rad/s); the P loops are the file's own
  - label: "faster observer q = 1e14"
    observer_q: 1.0e+14
  # diagrams/hydraulic_case_3_dynamic_fsyn.yaml: f_syn from a passive cylinder with its own states
  - label: "dynamic f_syn"
    base: hydraulic_case_3_dynamic_fsyn
