"""Bench rows of the elastic-beam comparison (thesis §2.5.1) and of ``drake-pio run``.

The noisy beam scenarios (``diagrams/beam_noisy.yaml`` continuous, ``beam_noisy_discrete.yaml``)
are run over their first seconds and reported in simulated seconds per wall second: the
continuous one over 0.1 s (it integrates with fixed steps at the noise period, so its rate does
not depend on the contacts), the discrete one over 0.4 s (the beam hits the contact from
0.31 s on).  The continuous scenario's target is 0.2 simulated s per wall s; the same
scenario without its API-Observers is the floor the rest of the diagram sets
(docs/decisions/benchmarks.md), and the same scenario with the API-Observers' Python
realisation (``implementation="python"``) the reference of the default Drake-primitive one
(docs/decisions/advanced-observer.md).  The default ``drake-pio run`` (the first of
``scenarios.base.DEFAULT_SCENARIOS``, figures and data included) has a target of 10 s wall.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from ..builders.beam import make_beam_comparison_diagram
from ..scenarios.base import DEFAULT_SCENARIOS, load_scenario
from ..simulation import run_simulation
from . import Target, host_probe_ms

CONTINUOUS_TARGET_RATE = 0.2   # simulated s per wall s
RUN_TARGET_S = 10.0            # wall s of the default `drake-pio run`


def beam_rate(scenario: str = "beam_noisy", duration: float = 0.4,
              with_api: bool = True, implementation: str | None = None,
              zero_cost_api: bool = False) -> tuple[float, str]:
    """Simulated s per wall s of ``scenario`` over ``duration`` s (build excluded), and its
    observers; ``with_api=False`` drops the API-Observers (the floor of the rest);
    ``implementation`` (``"drake"`` / ``"python"``) overrides the API-Observers' realisation
    (docs/decisions/advanced-observer.md); ``zero_cost_api`` puts in their place a C++
    ``Integrator`` fed by zero with as many continuous states as they have, in the same
    integrator solve: the floor of any realisation of them."""
    _, config = load_scenario(scenario)
    if implementation is not None:
        config.api = [dataclasses.replace(a, implementation=implementation) for a in config.api]
    config.simulator = dataclasses.replace(config.simulator, duration=duration)
    api_states = 0
    if zero_cost_api:
        with_api_states = make_beam_comparison_diagram(config).diagram.CreateDefaultContext()
        api_states = with_api_states.num_continuous_states()
    apis = len(config.api)
    if not with_api or zero_cost_api:
        config.api = []
    built = make_beam_comparison_diagram(config)
    diagram = built.diagram
    what = f"{len(config.q_values)} PIO + {len(config.api)} API"
    if zero_cost_api:
        api_states -= diagram.CreateDefaultContext().num_continuous_states()
        b = DiagramBuilder()
        b.AddSystem(diagram)
        states = b.AddSystem(Integrator(api_states))
        b.Connect(b.AddSystem(ConstantVectorSource(np.zeros(api_states))).get_output_port(),
                  states.get_input_port())
        diagram = b.Build()
        what += f" + {api_states} zero-cost states in place of {apis} API"
    start = time.perf_counter()
    run_simulation(diagram, config.simulator)
    return duration / (time.perf_counter() - start), what


def bench_rows(quick: bool = False) -> list[dict]:
    rows = []
    for scenario, what, duration, target, with_api, impl, zero_cost in (
            ("beam_noisy", "continuous", 0.1, Target("value", ">=", CONTINUOUS_TARGET_RATE), True,
             None, False),
            ("beam_noisy", "continuous, the API-Observers' Python realisation", 0.1, "informative",
             True, "python", False),
            ("beam_noisy", "continuous without its API-Observers: the floor of the rest", 0.1,
             "informative", False, None, False),
            ("beam_noisy", "continuous, the API-Observers' states at zero cost: the floor of any "
             "realisation", 0.1, "informative", True, None, True),
            ("beam_noisy_discrete", "discrete 1e-4 s", 0.4, "informative", True, None, False)):
        if quick:
            duration /= 5
        rate, observers = beam_rate(scenario, duration, with_api, impl, zero_cost)
        rows.append({"name": f"noisy beam scenario ({what}: {observers}, {duration:g} s)",
                     "value": rate, "unit": "simulated s / wall s", "reference": None,
                     "ratio": None, "target": target})
    return rows


def default_run_rows(quick: bool = False, repeats: int = 3) -> list[dict]:
    """Wall time of ``drake-pio run`` with no scenario, as a user starts it: a new Python process
    (interpreter start and imports included), output to a temporary folder; not run with
    ``quick`` (the row is then reported without a value).

    The target row is the fastest of ``repeats`` runs (the idle machine's time: load and the
    host's swings only add); a second row gives the median and the host probe
    (:func:`~drake_pio.bench.host_probe_ms`) taken before each run.
    """
    name = f"drake-pio run (default scenario, {DEFAULT_SCENARIOS[0]}), wall"
    walls, probes = [], []
    if not quick:
        import subprocess
        import sys
        for _ in range(repeats):
            probes.append(host_probe_ms(repeats=3))
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "drake_pio.cli", "run", "--out", out],
                                      capture_output=True, text=True)
                walls.append(time.perf_counter() - start)
            if done.returncode != 0:
                raise RuntimeError(f"drake-pio run exited with {done.returncode}: "
                                   f"{done.stderr.strip().splitlines()[-1:]}")
    rows = [dict(name=f"{name}, fastest of {repeats}", value=min(walls) if walls else None,
                 unit="s", reference=None, ratio=None, target=Target("value", "<=", RUN_TARGET_S))]
    if walls:
        rows.append(dict(name=f"{name}, median of {repeats}", value=float(np.median(walls)),
                         unit="s", reference=None, ratio=None,
                         target="informative (host probe before each run: "
                                + ", ".join(f"{p:.0f}" for p in probes) + " ms)"))
    return rows
