"""Print the verification of the Riccati design over q = 1, 1e2, ..., 1e30.

For the integrator chains of Chapters 3-4 and the 20-state spring chain with one and two
unknown inputs: the largest relative error of identity (2.31) ||L2||_F = sqrt(r q), the
largest scaled residual of (2.21), and the wall time of the 16-point grid.

    python examples/riccati_identity.py
"""

import time

import numpy as np

import drake_pio as dp
from drake_pio.design.reference_models import linear_spring_chain
from drake_pio.efl import integrator_chain

PLANTS = {
    "y'' = d (double integrator)": integrator_chain(2),
    "y''' = d (cylinder chain)": integrator_chain(3),
    "y'''' = d (arm / chain channel)": integrator_chain(4),
    "10-mass chain, r = 1": linear_spring_chain(10, damping_ratio=1e-4, known_input_masses=(5,),
                                                unknown_input_masses=(-1,), measured_masses=(0,)),
    "10-mass chain, r = 2": linear_spring_chain(10, damping_ratio=1e-4, known_input_masses=(5,),
                                                unknown_input_masses=(-1, 0), measured_masses=(0, -1)),
}


def main():
    qs = [10.0 ** k for k in range(0, 31, 2)]
    print(f"{'plant':34s} {'n':>3s} {'max identity err':>17s} {'max residual':>13s} {'grid time':>10s}")
    for label, (A, B, C, N) in PLANTS.items():
        t0 = time.perf_counter()
        grid = dp.ObserverGainGrid(A, C, N, qs)
        wall = time.perf_counter() - t0
        ident = max(g.identity_error for g in grid.gains)
        res = max(g.residual for g in grid.gains)
        print(f"{label:34s} {A.shape[0]:3d} {ident:17.2e} {res:13.2e} {wall:9.3f}s")
    A, B, C, N = PLANTS["10-mass chain, r = 1"]
    deltas = [dp.pi_observer_gain(A, C, N, q).delta for q in qs[:7]]
    print("Theorem 1 (ii) counterexample, 10-mass chain: delta at q = 1..1e12:",
          np.round(deltas, 1).tolist())


if __name__ == "__main__":
    main()
