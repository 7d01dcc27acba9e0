"""``drake-pio bench``: the library's systems against hand-built Drake and plain numpy, with targets.

The table is the explicit list :data:`ROWS` of row groups, each ``(group, "module:function")``;
the function returns row dicts and may take ``quick`` (fewer repeats, shorter runs).  Adding a
row group is one line in :data:`ROWS` (a module anywhere in the package, e.g. a standalone
``drake_pio/bench_<area>.py`` exposing ``bench_rows()``).  A row is a dict with

``name``, ``value``, ``unit``, ``reference`` (the value compared with, or None), ``ratio``
(``value / reference``, or None) and ``target``: a :class:`Target` (checked: the table says
``pass`` or ``miss``), a string (informative) or None.

``drake-pio bench --json FILE`` also writes the rows (with ``group`` and ``status``) as JSON;
``--json -`` writes the JSON to stdout instead of the table.  This is a benchmark, not a test:
numbers depend on the machine and its load (docs/decisions/benchmarks.md).
"""

from __future__ import annotations

import importlib
import inspect
import json
import platform
import statistics
import sys
import time
from dataclasses import dataclass

#: The bench's row groups, in table order: (group name, "module:function").
ROWS: list[tuple[str, str]] = [
    ("host (start)", "drake_pio.bench:host_rows"),
    ("closed loop", "drake_pio.bench.observers:closed_loop_rows"),
    ("discrete", "drake_pio.bench.observers:discrete_per_sample_rows"),
    ("guard", "drake_pio.bench.observers:guard_per_call_rows"),
    ("gain grid", "drake_pio.bench.observers:gain_grid_rows"),
    ("advanced observer", "drake_pio.bench.advanced_observer:bench_rows"),
    ("beam", "drake_pio.bench.beam:bench_rows"),
    ("efl", "drake_pio.bench.efl:bench_rows"),
    ("sweep", "drake_pio.bench.sweep:bench_rows"),
    ("cli run", "drake_pio.bench.beam:default_run_rows"),
    ("own plant", "drake_pio.bench.own_plant:bench_rows"),
    ("reliability", "drake_pio.bench.reliability:bench_rows"),
    ("export", "drake_pio.bench.export:bench_rows"),
    ("host (end)", "drake_pio.bench:host_rows"),
]


#: Timings of the host probe's loop in a bench row (:func:`host_rows`); the best is reported.
HOST_PROBE_REPEATS = 5


def host_probe_ms(repeats: int = HOST_PROBE_REPEATS) -> float:
    """The host's speed as the best of ``repeats`` times of a fixed pure-Python loop (the sum of
    10^6 floats), ms.

    Wall times of this machine swing by up to 1.8x within seconds while it is idle
    (docs/decisions/benchmarks.md, "The host's speed"); the probe, taken beside a row, tells
    which speed that row met.
    """
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        sum(float(i) for i in range(10**6))
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def host_rows() -> list[dict]:
    """The host probe (:func:`host_probe_ms`) as a row; the table has it first and last."""
    return [dict(name=f"host speed probe: pure-Python sum of 10^6 floats (best of "
                      f"{HOST_PROBE_REPEATS})", value=host_probe_ms(), unit="ms", reference=None, ratio=None,
                 target="informative (lower is a faster host)")]


def timed(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs, s."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


@dataclass(frozen=True)
class Target:
    """A checked target of a row: ``row[quantity] <op> bound`` (``quantity`` "value" or "ratio")."""

    quantity: str
    op: str
    bound: float
    note: str = ""

    def __post_init__(self):
        if self.quantity not in ("value", "ratio") or self.op not in ("<=", ">="):
            raise ValueError(f"Target: quantity must be 'value' or 'ratio' and op '<=' or '>=', "
                             f"got {self.quantity!r} {self.op!r}")

    def met(self, row: dict) -> bool | None:
        """True / False, or None when the row has no such number (a failed row)."""
        x = row.get(self.quantity)
        if x is None:
            return None
        return x <= self.bound if self.op == "<=" else x >= self.bound

    def __str__(self) -> str:
        what = "x reference" if self.quantity == "ratio" else ""
        note = f" ({self.note})" if self.note else ""
        return f"{self.op} {self.bound:g}{what}{note}"


def status(row: dict) -> str:
    """``pass`` / ``miss`` for a row with a :class:`Target`, ``""`` otherwise."""
    target = row.get("target")
    if not isinstance(target, Target):
        return ""
    met = target.met(row)
    return "" if met is None else ("pass" if met else "miss")


#: The keys of a row; a group may leave out those it has no value for.
_ROW_DEFAULTS = dict(unit="", reference=None, ratio=None, target=None)


def _call(spec: str, quick: bool) -> list[dict]:
    module, _, name = spec.partition(":")
    fn = getattr(importlib.import_module(module), name)
    if "quick" in inspect.signature(fn).parameters:
        return fn(quick=quick)
    return fn()


def collect(quick: bool = False, only: str | None = None) -> list[dict]:
    """Run the row groups of :data:`ROWS` (those whose group name contains ``only``).

    A group that raises becomes one row ``"<group>: FAILED"`` naming the exception, so a broken
    group does not hide the others.
    """
    rows = []
    for group, spec in ROWS:
        if only and only not in group:
            continue
        try:
            got = _call(spec, quick)
        except Exception as e:  # noqa: BLE001 - a broken row must not hide the others
            got = [dict(name=f"{group}: FAILED", value=None, unit="", reference=None,
                        ratio=None, target=f"{type(e).__name__}: {e}")]
        for r in got:
            r = {**_ROW_DEFAULTS, **r}
            rows.append({"group": group, **r, "status": status(r)})
    return rows


def to_json(rows: list[dict], quick: bool) -> dict:
    """The rows as plain data (targets as their text and their parts)."""
    def plain(r):
        t = r.get("target")
        out = {k: v for k, v in r.items() if k != "target"}
        if isinstance(t, Target):
            out["target"] = str(t)
            out["target_check"] = {"quantity": t.quantity, "op": t.op, "bound": t.bound}
        else:
            out["target"] = t
        return out
    return {"quick": quick, "python": sys.version.split()[0], "machine": platform.machine(),
            "rows": [plain(r) for r in rows]}


def main(quick: bool = False, only: str | None = None, json_path: str | None = None) -> int:
    """Print the bench table; with ``json_path`` also write the JSON (``"-"``: JSON to stdout)."""
    from ..scenarios.base import format_table

    rows = collect(quick, only)
    if json_path != "-":
        print(format_table([{"benchmark": r["name"], "value": r["value"], "unit": r["unit"],
                             "reference": r["reference"], "ratio": r["ratio"],
                             "target": "" if r.get("target") is None else str(r["target"]),
                             "pass/miss": r["status"]} for r in rows]))
    if json_path is not None:
        text = json.dumps(to_json(rows, quick), indent=1, default=float)
        if json_path == "-":
            print(text)
        else:
            with open(json_path, "w") as f:
                f.write(text + "\n")
    return 0
