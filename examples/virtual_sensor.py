"""Thesis §4.2, Figs. 4.7–4.10: position control of the hydraulic cylinder with a PI-Observer virtual sensor.

Runs the three scenarios ``diagrams/virtual_sensor*.yaml`` (no noise; sensor noise with the
printed reset rule; sensor noise with the reset after 3 samples in a row), prints their
metrics, the thesis claims they test, and the comparison of our discrete observer (4.10) with
the printed one; writes the figures and data under ``--out``.

    python examples/virtual_sensor.py --out out/virtual_sensor            # ~3 min on 2 cores
    python examples/virtual_sensor.py --duration 6 --only virtual_sensor  # a quick look
"""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_pio.scenarios.base import format_table, load_scenario, resolve_scenario_path
from drake_pio.scenarios.virtual_sensor import run_virtual_sensor, virtual_sensor_claims
from drake_pio.systems.hydraulic import compare_with_printed, design_virtual_sensor

STEMS = ("virtual_sensor", "virtual_sensor_noisy", "virtual_sensor_noisy_persistent")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/virtual_sensor", help="output folder")
    ap.add_argument("--duration", type=float, default=None, help="override the simulated time, s")
    ap.add_argument("--only", choices=STEMS, action="append", help="run only these scenarios")
    args = ap.parse_args(argv)

    print("Discrete PI-Observer (4.10) of the default design against the printed matrices:")
    print(format_table(compare_with_printed(design_virtual_sensor())))
    for stem in args.only or STEMS:
        _, config = load_scenario(resolve_scenario_path(stem))
        if args.duration is not None:
            config.simulator.duration = args.duration
        out = Path(args.out) / stem
        out.mkdir(parents=True, exist_ok=True)
        result = run_virtual_sensor(config, out)
        result.name = stem
        print(f"\n== {stem}: {config.description}")
        print(format_table(result.metrics))
        for claim in virtual_sensor_claims(result):
            print(f"- {claim['claim']}\n    measured: {claim['measured']}\n    verdict: {claim['verdict']}")
        for f in result.figures:
            print(f"figure: {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
