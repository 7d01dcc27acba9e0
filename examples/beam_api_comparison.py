"""Thesis §2.5: the elastic beam with a tip contact, fixed-q PI-Observers against the API-Observer.

Runs the beam scenarios of ``diagrams/`` (Figs. 2.7–2.15, 2.17–2.18), prints each metrics
table and the thesis claim as measured, and writes the figures and their data::

    PYTHONPATH=. python examples/beam_api_comparison.py                      # all five
    PYTHONPATH=. python examples/beam_api_comparison.py beam_noisy_discrete --out /tmp/beam
    PYTHONPATH=. python examples/beam_api_comparison.py --duration 0.4       # a quick look

The continuous scenarios take 1–2 minutes each on a 2-core machine (the continuous
API-Observer is a Python system with 66 states inside an implicit integration), the
discrete ones about 15 s.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from drake_pio.scenarios.base import format_table, load_scenario
from drake_pio.scenarios.beam import claims, run

SCENARIOS = ("beam_noise_free", "beam_noisy", "beam_noise_free_discrete", "beam_noisy_discrete",
             "beam_test_rig")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--out", default="out/beam", help="output folder (one subfolder per scenario)")
    ap.add_argument("--duration", type=float, default=None, help="override the simulated time, s")
    args = ap.parse_args(argv)
    for name in args.scenarios:
        _, config = load_scenario(name)
        if args.duration:
            config.simulator = dataclasses.replace(config.simulator, duration=args.duration)
        result = run(config, Path(args.out) / name)
        print(f"\n=== {name}: {config.description}")
        print(format_table(result.metrics))
        for note in result.notes:
            print("  " + note)
        for c in claims(result):
            print(f"  [{c['verdict']}] {c['claim']}: {c['measured']}")
        print("  figures: " + ", ".join(str(p) for p in result.figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
