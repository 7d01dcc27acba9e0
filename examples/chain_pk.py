"""Thesis §3.4.2, Fig. 3.8: the criterion P_K (3.32) of EFL-PIO and EFL-Lue on the mass-spring chain.

Sweeps the family of controller gains (the poles of (3.30)–(3.31) times a common factor) for
both controllers, without and with the disturbances ``d1 = 5``, ``d2 = 10 sin 5t``,
``d3 = 20 sin 10t`` (N), over ``T = 10 s``; each point is one call of the picklable job
``drake_pio.scenarios.spring_chain.chain_pk_case``, run by ``scenarios.base.run_family``
(the sweep engine on a spawn process pool).  Prints the P_K
table and, per controller, ∫e² with disturbances divided by ∫e² without; draws Fig. 3.8.

    PYTHONPATH=. python examples/chain_pk.py --out out/chain_pk [--workers 2]
        [--scales 0.4 0.6 0.8 1 1.25 1.6 2] [--q 1e14 1e24 1e14] [--window 10]
"""

import argparse
import csv
from pathlib import Path

from drake_pio.scenarios.base import format_table, run_family
from drake_pio.scenarios.spring_chain import (DEFAULT_Q, chain_pk_case, pk_cases, pk_figure,
                                              pk_notes)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/chain_pk")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scales", type=float, nargs="+", default=[0.4, 0.6, 0.8, 1.0, 1.25, 1.6, 2.0])
    ap.add_argument("--q", type=float, nargs=3, default=list(DEFAULT_Q))
    ap.add_argument("--window", type=float, default=10.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = pk_cases(["pio", "luenberger"], args.scales, observer_q=args.q, window=args.window)
    rows = run_family(chain_pk_case, cases, workers=args.workers, description="P_K family")
    table = [{"case": f"{r['controller']}, {'disturbed' if r['disturbed'] else 'nominal'}, "
                      f"x{r['pole_scale']:g}", "status": r["status"][:30],
              "int_u2": r["input_energy"], "int_e2": r["error_energy"], "wall_s": r["wall"]}
             for r in rows]
    print(format_table(table))
    for n in pk_notes(rows):
        print(n)
    with open(out / "chain_pk.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["controller", "disturbed", "pole_scale", "input_energy",
                                          "error_energy", "status", "wall"])
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in w.fieldnames})
    print("figure:", pk_figure(rows, out, "fig3_8_chain_pk"))


if __name__ == "__main__":
    main()
