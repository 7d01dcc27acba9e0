"""Benchmark of the exported C step against the Drake discrete update (docs/decisions/export.md).

The 21-state elastic-beam PI-Observer (thesis §2.5.1: 20 FEM states + the contact force,
q = 1e14, T = 0.1 ms as ``diagrams/beam_noisy_discrete.yaml``): the generated C step
(``gcc -O2``, looped in C so that no Python call is timed) against the same observer's
periodic discrete update in a Drake ``Simulator`` (constant inputs), per sample.
A benchmark, not a test: numbers depend on the machine and its load.
"""

from __future__ import annotations

import tempfile
import warnings

import numpy as np
from . import timed
from .observers import drake_per_sample
from ..design.discrete import ZOHAccuracyWarning
from ..export import describe, export_c
from ..export.build import compile_observer, find_compiler
from ..systems.beam import beam_model
from ..systems.observers import make_pi_observer_from_q

Q, PERIOD = 1e14, 1e-4


def _beam_observer(policy: str):
    beam = beam_model()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZOHAccuracyWarning)    # (4.10) as in the thesis
        return make_pi_observer_from_q(beam.A, beam.B, beam.C, beam.N, Q, time_period=PERIOD,
                                       measurement_policy=policy, name=f"beam_pio_{policy}")


def export_step_rows(samples: int = 20000, repeats: int = 3) -> list[dict]:
    """Rows: per-sample time of the exported C step (double, float) and of Drake's update."""
    if find_compiler() is None:
        return [dict(name="exported C step, 21-state beam PIO: no C compiler", value=None,
                     unit="", reference=None, ratio=None, target="")]
    rows = []
    for policy in ("hold", "trust"):
        obs = _beam_observer(policy)
        prog = describe(obs)
        u, y = np.array([0.3]), np.array([1e-3, 2e-3])
        drake = drake_per_sample(obs, u, y, samples, PERIOD, repeats)
        for real in ("double", "float"):
            with tempfile.TemporaryDirectory() as work:
                c = compile_observer(export_c(obs, "beam", real=real), work, prefix="beam",
                                     real=real, nu=prog.nu, ny=prog.ny, nz=prog.nz)
                count = samples * 50
                per = timed(lambda: c.step_many(u, y, count), repeats) / count
            rows.append(dict(name=f"exported C step ({real}, policy {policy}) vs Drake discrete "
                                  f"update, 21-state beam PIO",
                             value=per * 1e6, unit="us / sample", reference=drake * 1e6,
                             ratio=per / drake, target="< 1 (faster than Drake)"))
    return rows


def bench_rows() -> list[dict]:
    return export_step_rows()


if __name__ == "__main__":
    for r in bench_rows():
        print(r)
