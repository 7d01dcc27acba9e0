"""Thesis §3.4.1, Figs. 3.3 and 3.4: the flexible-joint arm under EFL-PIO and EFL-Lue.

Runs the scenario files ``diagrams/arm_efl_pio.yaml`` (this library's observer design),
``diagrams/arm_efl_pio_thesis.yaml`` (the thesis's design) and ``diagrams/arm_efl_lue.yaml``,
prints their metrics and draws both controllers into one Fig. 3.3 ((a) nominal, (b) with
``I_real = 0.75 I`` and ``M_ex = 3 N·mm`` from 3 s) and Fig. 3.4 (``d̂`` against the true ``d``).

    PYTHONPATH=. python examples/arm_efl.py --out out/arm [--duration 6]
"""

import argparse
from pathlib import Path

from drake_pio.plotting import new_figure, save_figure
from drake_pio.scenarios.arm import CASES, case_metrics, simulate_case
from drake_pio.scenarios.base import format_table, load_scenario

SCENARIOS = ("arm_efl_pio", "arm_efl_pio_thesis", "arm_efl_lue")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/arm_efl")
    ap.add_argument("--duration", type=float, default=None, help="override the duration (s)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    runs, rows = {}, []
    for name in SCENARIOS:
        _, cfg = load_scenario(name)
        if args.duration is not None:
            cfg.simulator.duration = args.duration
        cfg.validate()
        runs[name] = (cfg, {c: simulate_case(cfg, c) for c in cfg.cases})
        rows += [case_metrics(cfg, r) for r in runs[name][1].values()]
        print(f"{name}: done")
    print(format_table(rows))
    fig, ax = new_figure(2, 1, sharex=True)
    for k, case in enumerate(CASES):
        a = ax[k, 0]
        first = True
        for name, (cfg, rs) in runs.items():
            if case not in rs:
                continue
            r = rs[case]
            if first:
                a.plot(r["t"], r["ref"], "k--", lw=1, label="reference")
                first = False
            a.plot(r["t"], r["x"][:, 0], label=cfg.label + ("" if r["status"] == "ok"
                                                            else f" ({r['status']})"))
        a.set_ylim(-3, 3)
        a.set_ylabel("x1 / rad")
        a.set_title(f"Fig. 3.3({'ab'[k]}): {case}")
        a.legend(fontsize=8)
    ax[-1, 0].set_xlabel("t / s")
    print(save_figure(fig, out, "fig3_3"))
    fig, ax = new_figure(1, 1)
    for name, (cfg, rs) in runs.items():
        if cfg.controller == "pio" and "disturbed" in rs:
            r = rs["disturbed"]
            ax[0, 0].plot(r["t"], r["d_hat"], "--", label=f"d̂, {cfg.label}")
    r = runs["arm_efl_pio"][1]["disturbed"]
    ax[0, 0].plot(r["t"], r["d_true"], "k", lw=1, label="true d (3.19)")
    ax[0, 0].set_xlabel("t / s"); ax[0, 0].set_ylabel("d / (rad/s²)")
    ax[0, 0].set_title("Fig. 3.4: estimation of the unknown effects")
    ax[0, 0].legend(fontsize=8)
    print(save_figure(fig, out, "fig3_4"))


if __name__ == "__main__":
    main()
