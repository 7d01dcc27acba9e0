"""``drake-pio sweep``: a scenario (or a sweep YAML) over axes, on local processes or dask.

::

    drake-pio sweep diagrams/arm.yaml --axis simulator.seed=0,1,2 --axis q=log:1e6:1e14:5
    drake-pio sweep diagrams/sweeps/arm_gains.yaml --local-dask 2
    drake-pio sweep arm --axis q=1e8,1e12 --scheduler tcp://10.0.0.5:8786 --out out/arm_q

Writes ``DIR/results.jsonl`` (one line per finished case; run the same command again to
resume), ``DIR/cases/<case id>/`` (each case's figures and data) and ``DIR/summary.csv``
(one row per metrics row of every case, with the case's axis values), and prints the
summary table. Exit status 0 when every case succeeded, 1 otherwise (the failures are
listed with their messages), 2 for bad arguments — including an output folder that cannot
be written, a missing dask extra and a dask scheduler that does not answer within
:data:`SCHEDULER_CONNECT_TIMEOUT` s (each one line on stderr; ``drake-pio --debug`` for the
traceback).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from .sweep.core import sweep
from .sweep.executors import SerialExecutor, dask_executor, local_process_pool
from .scenarios.sweeps import is_sweep_file, load_sweep_config, parse_axis, scenario_case, scenario_cases

__all__ = ["SCHEDULER_CONNECT_TIMEOUT", "add_arguments", "add_executor_arguments", "make_executor",
           "run_from_args", "write_summary"]

#: Seconds ``--scheduler ADDRESS`` waits for the scheduler to answer (dask's own default is 60).
SCHEDULER_CONNECT_TIMEOUT = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``sweep`` arguments to ``parser`` (the lead's ``drake-pio`` sub-command)."""
    parser.add_argument("scenario", help="scenario YAML (diagrams/X.yaml or a name in diagrams/), "
                                         "or a sweep YAML (diagrams/sweeps/X.yaml)")
    parser.add_argument("--axis", action="append", default=[], metavar="NAME=VALUES",
                        help="a swept field (dotted for nested fields): a,b,c | lin:A:B:N | "
                             "log:A:B:N | range:A:B[:S]; repeat for a grid")
    add_executor_arguments(parser, default_workers=None,
                           workers_help="local spawn processes (default 2 or the sweep file's; "
                                        "1 = in-process)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder (default out/sweeps/<scenario stem>)")
    parser.add_argument("--wall-clock-limit", type=float, default=None, metavar="S",
                        help="per-case budget in seconds (default 600 or the sweep file's)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="re-run the cases recorded as failed in DIR/results.jsonl")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_executor_arguments(parser: argparse.ArgumentParser, *, default_workers: int | None,
                           workers_help: str) -> None:
    """The mutually exclusive ``--workers N | --scheduler ADDRESS | --local-dask N`` flags
    (shared by ``drake-pio sweep`` and ``drake-pio reproduce``); see :func:`make_executor`."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=default_workers, metavar="N", help=workers_help)
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a dask.distributed scheduler, tcp://host:port (needs the dask extra)")
    where.add_argument("--local-dask", type=int, default=None, metavar="N",
                       help="a dask LocalCluster of N workers on 127.0.0.1 (needs the dask extra)")


def make_executor(*, workers: int | None = None, scheduler: str | None = None,
                  local_dask: int | None = None):
    """The executor the flags ask for (serial for ``workers == 1``).

    Raises
    ------
    ImportError
        dask asked for and not installed.
    OSError
        The scheduler did not answer within :data:`SCHEDULER_CONNECT_TIMEOUT` s.
    """
    if scheduler:
        return dask_executor(scheduler_address=scheduler, timeout=SCHEDULER_CONNECT_TIMEOUT)
    if local_dask is not None:
        return dask_executor(local_workers=local_dask)
    if workers == 1:
        return SerialExecutor()
    return local_process_pool(workers or 2)


def write_summary(records: list[dict], path: Path) -> list[dict]:
    """Write one CSV row per metrics row of every successful case; return the rows."""
    rows = []
    for rec in records:
        if rec["status"] != "ok":
            continue
        overrides = rec["params"].get("overrides", {})
        for m in rec["value"].get("metrics", []) or [{}]:
            rows.append({"case": rec["id"], **overrides, **m})
    from .scenarios.base import table_columns
    keys = table_columns(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    return rows


def run_from_args(args: argparse.Namespace) -> int:
    """Run ``drake-pio sweep`` from parsed arguments; return the exit status."""
    from .scenarios.base import format_table

    try:
        axes_specs = list(args.axis)
        workers, scheduler, local_dask = args.workers, args.scheduler, args.local_dask
        limit = args.wall_clock_limit
        if is_sweep_file(args.scenario):
            cfg, scenario = load_sweep_config(args.scenario)
            given = {parse_axis(a)[0] for a in axes_specs}
            axes_specs = [a for a in cfg.axes if parse_axis(a)[0] not in given] + axes_specs
            if workers is None and scheduler is None and local_dask is None:
                if cfg.executor == "serial":
                    workers = 1
                elif cfg.executor == "dask":
                    scheduler = cfg.scheduler or None
                    local_dask = None if scheduler else cfg.workers
                else:
                    workers = cfg.workers
            limit = cfg.wall_clock_limit if limit is None else limit
            default_out = cfg.out or f"out/sweeps/{Path(args.scenario).stem}"
        else:
            scenario = args.scenario
            default_out = f"out/sweeps/{Path(args.scenario).stem}"
        if workers is not None and workers < 1:
            raise ValueError(f"--workers must be >= 1, got {workers}")
        out = Path(args.out or default_out)
        axes = [parse_axis(a) for a in axes_specs]
        cases = scenario_cases(scenario, axes, out)
    except (ValueError, TypeError, FileNotFoundError) as e:
        if getattr(args, "debug", False):
            raise
        from .errors import error_line

        print(f"drake-pio sweep: error: {error_line(e)}", file=sys.stderr)
        return 2

    executor = make_executor(workers=workers, scheduler=scheduler, local_dask=local_dask)
    try:
        result = sweep(scenario_case, cases, executor=executor, results=out / "results.jsonl",
                       wall_clock_limit=600.0 if limit is None else limit,
                       retry_failed=args.retry_failed, progress=not args.no_progress,
                       description=Path(str(scenario)).stem, non_finite="flag")
    finally:
        executor.shutdown(wait=True)
    rows = write_summary(result.records, out / "summary.csv")
    print(format_table(rows))
    print(f"\n{len(result.ok)}/{len(result.records)} cases ok ({result.resumed} resumed from "
          f"{result.path}) in {result.wall_time:.1f} s; summary in {out / 'summary.csv'}")
    for rec in result.records:
        for w in rec.get("warnings") or []:
            print(f"warning {rec['id']}: {w}", file=sys.stderr)
    for rec in result.failed:
        print(f"FAILED {rec['id']}: {rec['error_type']}: {rec['error']}", file=sys.stderr)
    return 0 if not result.failed else 1
