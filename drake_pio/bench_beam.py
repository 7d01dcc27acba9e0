"""Benchmark of the elastic-beam comparison (``drake-pio bench`` discovers :func:`bench_rows`).

The noisy beam scenarios (``diagrams/beam_noisy.yaml`` continuous, ``beam_noisy_discrete.yaml``)
are run over their first seconds and reported in simulated seconds per wall second: the
continuous one over 0.1 s (it integrates with fixed steps at the noise period, so its rate does
not depend on the contacts), the discrete one over 0.4 s (the beam hits the contact from
0.31 s on).  There is no
numpy reference: the row's ``target`` is the rate at which a 1 s scenario runs in one minute.
"""

from __future__ import annotations

import dataclasses
import time

from .builders.beam import make_beam_comparison_diagram
from .scenarios.base import load_scenario
from .simulation import run_simulation

TARGET_RATE = 1.0 / 60.0   # simulated s per wall s: a 1 s scenario in a minute


def beam_rate(scenario: str = "beam_noisy", duration: float = 0.4) -> tuple[float, str]:
    """Simulated s per wall s of ``scenario`` over ``duration`` s (build excluded), and its observers."""
    _, config = load_scenario(scenario)
    what = f"{len(config.q_values)} PIO + {len(config.api)} API"
    config.simulator = dataclasses.replace(config.simulator, duration=duration)
    built = make_beam_comparison_diagram(config)
    start = time.perf_counter()
    run_simulation(built.diagram, config.simulator)
    return duration / (time.perf_counter() - start), what


def bench_rows() -> list[dict]:
    rows = []
    for scenario, what, duration in (("beam_noisy", "continuous", 0.1),
                                     ("beam_noisy_discrete", "discrete 1e-4 s", 0.4)):
        rate, observers = beam_rate(scenario, duration)
        rows.append({"name": f"noisy beam scenario ({what}: {observers}, {duration:g} s)",
                     "value": rate, "unit": "simulated s / wall s", "reference": "",
                     "ratio": None, "target": f">= {TARGET_RATE:.3g} (1 s in a minute)"})
    return rows


if __name__ == "__main__":
    for r in bench_rows():
        print(r)
