"""Thesis §4.1.5, Table 4.2 and Figs. 4.2–4.4: P, EFL-Lue and EFL-PIO on the hydraulic cylinder.

Runs the eight scenario files ``diagrams/hydraulic_case_<k>.yaml`` as one sweep of
``(case, controller, gain)`` jobs on a process pool (results are written case by case to a
JSON-lines file, so an interrupted run resumes), then draws

* ``fig_4_2_criterion.png`` — the P_K = [∫u², ∫e²] (3.32) trajectories, one panel per case;
* ``fig_4_3_all_cases.png`` — all trajectories in one figure;
* ``fig_4_4_responses.png`` — position, valve opening and d̂ in cases I and VIII;

and prints the per-case table and the thesis's claims as measured::

    PYTHONPATH=. python examples/hydraulic_cases.py --out out/hydraulic --workers 2
    PYTHONPATH=. python examples/hydraulic_cases.py --cases 1 3 --workers 1      # a subset

About 8 × 15 loops of 8 s; each takes 2–8 s (fixed-step RK3 at 1 ms), ~10 min on 2 cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from drake_pio.plotting import new_figure, save_figure
from drake_pio.scenarios.base import format_table, load_scenario, save_arrays
from drake_pio.scenarios.hydraulic import (CONTROLLERS, CRITERION_UNITS, LABELS, ROMAN, case_jobs,
                                           claims_table, hydraulic_loop_job, lq_bound_claims,
                                           plot_all_cases, plot_responses, simulate_hydraulic_loop)
from drake_pio.sweep import SerialExecutor, local_process_pool, sweep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/hydraulic")
    ap.add_argument("--cases", type=int, nargs="*", default=list(range(1, 9)))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-responses", action="store_true", help="skip Fig. 4.4")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    configs = {k: load_scenario(f"hydraulic_case_{k}")[1] for k in args.cases}
    jobs = [j for k in args.cases for j in case_jobs(configs[k])]
    executor = local_process_pool(args.workers) if args.workers > 1 else SerialExecutor()
    with executor:
        result = sweep(hydraulic_loop_job, jobs, executor=executor, results=out / "hydraulic_sweep.jsonl",
                       description="hydraulic P_K")
    rows = [r["value"] for r in result.ok]
    for r in result.failed:
        print(f"FAILED {r['id']}: {r.get('error_type')}: {str(r.get('error'))[:200]}")

    # Fig. 4.2: one panel per case
    fig, axes = new_figure(2, 4, figsize=(18, 8))
    for ax, k in zip(np.ravel(axes), range(1, 9)):
        for ctl in CONTROLLERS:
            pts = sorted((r for r in rows if r["case"] == k and r["controller"] == ctl), key=lambda r: r["gain"])
            if pts:
                ax.plot([r["input_energy"] for r in pts], [r["error_energy"] for r in pts], "o-", label=LABELS[ctl])
        ax.set_title(f"case {ROMAN[k]}")
        ax.set_xlabel("∫u² dt (s)")
        ax.set_ylabel("∫e² dt (m² s)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    save_figure(fig, out, "fig_4_2_criterion")
    # Fig. 4.3: everything in one figure
    plot_all_cases(rows, list(args.cases), out)
    save_arrays(out, "hydraulic_criterion", case=np.array([r["case"] for r in rows]),
                controller=np.array([r["controller"] for r in rows]), gain=np.array([r["gain"] for r in rows]),
                input_energy=np.array([r["input_energy"] for r in rows]),
                error_energy=np.array([r["error_energy"] for r in rows]),
                units={"case": "-", **CRITERION_UNITS})

    table = [{"loop": f"{ROMAN[r['case']]} {LABELS[r['controller']]} {r['gain']:g}",
              "int_u2": r["input_energy"], "int_e2": r["error_energy"], "final_e_m": r["final_error"],
              "rms_e_last_s": r["rms_error_last_second"], "p_min_MPa": r["min_pressure"] / 1e6}
             for r in sorted(rows, key=lambda r: (r["case"], CONTROLLERS.index(r["controller"]), r["gain"]))]
    print(format_table(table))
    print()
    print(format_table(claims_table(rows)))
    print()
    print(format_table(lq_bound_claims(rows)))

    # Fig. 4.4: responses in cases I and VIII at the middle gains
    if not args.no_responses and {1, 8} <= set(args.cases):
        responses = {}
        for k in (1, 8):
            c = configs[k]
            for ctl in CONTROLLERS:
                g = c.p_gains[2] if ctl == "p" else c.efl_poles[3]
                responses.setdefault(k, {})[(ctl, g)] = simulate_hydraulic_loop(c, ctl, g)
        plot_responses(responses, out)
    print(f"wrote figures and data to {out}")


if __name__ == "__main__":
    main()
