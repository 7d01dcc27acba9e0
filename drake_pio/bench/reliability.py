"""Bench rows of the design's and the sweep's limits: large Riccati designs, crash isolation.

- :func:`large_design_rows` — the cost of one verified PI-Observer gain (Riccati design
  (2.21)–(2.24) with the continuation in q) on the spring chain of
  :func:`~drake_pio.design.reference_models.linear_spring_chain` as it grows to 50, 100 and
  200 states (one unknown force on the last mass, the first position measured), with
  the verification numbers (residual of (2.21), identity (2.31) error) or the
  ``RiccatiError`` that refused the design.
- :func:`crash_isolation_rows` — what it costs per case to survive a case that kills its
  process, for the three ways of doing it in a serial sweep: a ``"started"`` line before
  each in-process case (the library's choice), a one-process spawn pool, a fresh process
  per case (docs/decisions/reliability.md, "Crash isolation").

Standalone (``python -m drake_pio.bench.reliability``) and through :func:`bench_rows`.
This is a benchmark, not a test: numbers depend on the machine and its load.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import tempfile
import time
from pathlib import Path

__all__ = ["bench_rows", "crash_isolation_rows", "large_design_rows"]


def large_design_rows(sizes=(50, 100, 200), q: float = 1e10) -> list[dict]:
    """One row per chain size: wall time of ``pi_observer_gain(A, C, N, q)``, s.

    ``sizes`` are numbers of states (even: 2 per mass). A design that does not verify is a
    row with the ``RiccatiError`` message, never a number.
    """
    from ..design import pi_observer_gain
    from ..design.reference_models import linear_spring_chain
    from ..errors import RiccatiError

    rows = []
    for n in sizes:
        if n % 2 or n < 2:
            raise ValueError(f"sizes must be even numbers of states (2 per mass), got {n!r}")
        A, _, C, N = linear_spring_chain(n // 2, known_input_masses=(0,),
                                         unknown_input_masses=(-1,), measured_masses=(0,))
        start = time.perf_counter()
        cpu = time.process_time()
        try:
            g = pi_observer_gain(A, C, N, q)
            outcome = {"residual": g.residual, "identity_error": g.identity_error,
                       "max_real_pole": g.max_real_pole, "error": ""}
        except RiccatiError as e:
            outcome = {"residual": None, "identity_error": None, "max_real_pole": None,
                       "error": f"RiccatiError: {e}"}
        rows.append({"name": f"design: pi_observer_gain, spring chain n = {n}, q = {q:g}",
                     "value": time.perf_counter() - start, "unit": "s",
                     "cpu_s": time.process_time() - cpu, **outcome})
    return rows


def _echo(value: int = 0) -> int:
    """The job that does nothing: a sweep's own per-case cost is all there is."""
    return value


class _Inline(cf.Executor):
    """Runs each call at once in this process, but is not a ``SerialExecutor``: the sweep
    then writes no ``"started"`` markers (the reference for their cost)."""

    def __init__(self):
        from ..sweep.executors import SerialExecutor

        self._serial = SerialExecutor()

    def submit(self, fn, /, *args, **kwargs):
        return self._serial.submit(fn, *args, **kwargs)


def crash_isolation_rows(n: int = 300, n_fresh: int = 10, repeats: int = 3) -> list[dict]:
    """Per-case cost of the three crash-isolation options on a job that does nothing, us/case.

    ``n`` cases for the in-process and the one-process-pool options (best of ``repeats``
    interleaved rounds), ``n_fresh`` for a fresh spawned process per case (each pays an
    interpreter start). The pool's one-off start-up is a row of its own.
    """
    from ..sweep.core import sweep
    from ..sweep.executors import LocalProcessPool

    cases = [{"id": i, "value": i} for i in range(n)]
    us = 1e6

    def per_case(executor, cases_) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            sweep(_echo, cases_, executor=executor, progress=False, results=Path(tmp) / "r.jsonl")
            return (time.perf_counter() - start) / len(cases_)

    start = time.perf_counter()
    pool = LocalProcessPool(1)
    pool.submit(_echo).result()
    startup = time.perf_counter() - start
    plain = marked = pooled = float("inf")
    try:
        for _ in range(repeats):        # interleaved; the best round of each (shared machine)
            plain = min(plain, per_case(_Inline(), cases))
            marked = min(marked, per_case(None, cases))
            pooled = min(pooled, per_case(pool, cases))
    finally:
        pool.shutdown(wait=True)
    fresh_pool = cf.ProcessPoolExecutor(max_workers=1, max_tasks_per_child=1,
                                        mp_context=multiprocessing.get_context("spawn"))
    try:
        fresh = per_case(fresh_pool, cases[:n_fresh])
    finally:
        fresh_pool.shutdown(wait=True)
    target = "< 1 % of a 0.3 s case (3000 us)"
    return [
        {"name": "crash isolation: none (in-process, no started line)", "value": plain * us,
         "unit": "us/case", "reference": plain * us, "ratio": 1.0, "target": target},
        {"name": "crash isolation: started line before each in-process case (chosen)",
         "value": marked * us, "unit": "us/case", "reference": plain * us,
         "ratio": marked / plain, "target": target},
        {"name": "crash isolation: serial cases in a one-process spawn pool",
         "value": pooled * us, "unit": "us/case", "reference": plain * us,
         "ratio": pooled / plain, "target": target},
        {"name": "crash isolation: one-process spawn pool start-up (once per sweep)",
         "value": startup * us, "unit": "us", "reference": None, "ratio": None, "target": ""},
        {"name": "crash isolation: a fresh spawned process per case", "value": fresh * us,
         "unit": "us/case", "reference": plain * us, "ratio": fresh / plain, "target": target},
    ]


def bench_rows(quick: bool = False) -> list[dict]:
    """The rows of this module (``quick``: a chain of 20 states, fewer cases)."""
    sizes = (20,) if quick else (50, 100, 200)
    return large_design_rows(sizes) + crash_isolation_rows(100 if quick else 300,
                                                           4 if quick else 10,
                                                           1 if quick else 3)


if __name__ == "__main__":
    import sys

    from ..scenarios.base import format_table

    print(format_table(bench_rows(quick="--quick" in sys.argv)))
