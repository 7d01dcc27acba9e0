"""Bench rows of the sweep machinery: what the guard and the case-by-case results file cost.

The per-case overhead of :func:`drake_pio.sweep.sweep` (serial executor, guard, one JSON line
written and flushed per case, fsynced at most once a second) on a job that does nothing, against calling the job
directly. Parallel speed-ups are measured by ``examples/sweep_demo.py``, not here: on a shared
machine they measure the other users' load.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from . import Target


def _echo(value: int = 0) -> int:
    """The job that does nothing (returns its parameter): the sweep's own cost is all there is."""
    return value


def bench_rows(quick: bool = False) -> list[dict]:
    from ..sweep.core import sweep

    n = 100 if quick else 300

    cases = [{"id": i, "value": i} for i in range(n)]
    start = time.perf_counter()
    for c in cases:
        _echo(value=c["value"])
    direct = (time.perf_counter() - start) / n
    start = time.perf_counter()
    sweep(_echo, cases, progress=False)
    guarded = (time.perf_counter() - start) / n
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        sweep(_echo, cases, progress=False, results=Path(tmp) / "r.jsonl")
        with_file = (time.perf_counter() - start) / n
    us = 1e6
    return [
        {"name": "sweep: per-case cost, serial, no results file", "value": guarded * us,
         "unit": "us/case", "reference": direct * us, "ratio": guarded / direct,
         "target": Target("value", "<=", 3000.0, "1 % of a 0.3 s case")},
        {"name": "sweep: per-case cost, serial, JSON line flushed per case (fsync <= 1/s)", "value": with_file * us,
         "unit": "us/case", "reference": direct * us, "ratio": with_file / direct,
         "target": Target("value", "<=", 3000.0, "1 % of a 0.3 s case")},
    ]
