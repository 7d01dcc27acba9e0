# Table 4.2, all eight cases at two gains per controller (P: K_p = 4, 16 1/m; EFL-Lue / EFL-PIO:
# λ = 2, 6 1/s), each case as in diagrams/hydraulic_case_<k>.yaml: Fig. 4.3 (all P_K trajectories in
# one figure), Fig. 4.4 (responses in cases I and VIII) and the cross-case claims of §4.1.5.
kind: hydraulic_all_cases
description: "Table 4.2, all cases (2 gains per controller): Figs. 4.3, 4.4 and the cross-case claims"
cases: [1, 2, 3, 4, 5, 6, 7, 8]
p_gains: [4.0, 16.0]
efl_poles: [2.0, 6.0]
response_cases: [1, 8]
response_p_gain: 16.0
response_efl_pole: 6.0
