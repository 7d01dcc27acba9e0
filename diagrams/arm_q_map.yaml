# Flexible-joint arm (thesis §3.4.1): EFL-PIO stability and steady error over q = 1 ... 1e30, thesis and loop observer designs (Riccati gain (2.21))
kind: arm_q_map
description: "Arm §3.4.1, EFL-PIO q map: max Re λ (nominal, and at the rest point under 0.75 I and M_ex) for q = 1 ... 1e30; disturbed runs at selected q"
designs: [thesis, loop]
q_values: [1.0, 10.0, 100.0, 1.0e+3, 1.0e+4, 1.0e+5, 1.0e+6, 1.0e+7, 1.0e+8, 1.0e+9, 1.0e+10, 1.0e+11, 1.0e+12, 1.0e+13, 1.0e+14, 1.0e+15, 1.0e+16, 1.0e+17, 1.0e+18, 1.0e+19, 1.0e+20, 1.0e+21, 1.0e+22, 1.0e+23, 1.0e+24, 1.0e+25, 1.0e+26, 1.0e+27, 1.0e+28, 1.0e+29, 1.0e+30]
simulate_thesis: [1.0e+12, 1.0e+16]
simulate_loop: []
duration: 10.0
controller_poles: [-10.0, -10.0, -10.0, -10.0]
