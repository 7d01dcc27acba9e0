"""``drake-pio``: run, list, bench, sweep and reproduce the thesis's scenarios.

::

    drake-pio run [SCENARIO] [--out DIR]   simulate one scenario file (default: the noisy beam, discrete)
    drake-pio list                         the scenarios in diagrams/
    drake-pio bench [--quick] [--json F]   the performance table (F = "-": JSON to stdout)
    drake-pio sweep SCENARIO --axis NAME=VALUES ...   a parameter sweep
    drake-pio reproduce [--out DIR]        every thesis figure and table, with a report page
    drake-pio export SCENARIO --observer LABEL --lang c|st --out DIR   C / Structured Text of an observer

A failure ends with one line on stderr, ``drake-pio COMMAND: error: Type: message``, and exit
status 2 for bad input (a wrong file, field, value or argument; a missing optional
dependency; an output folder that cannot be written) or 1 for a run that failed (a time
limit, a non-finite signal, a design that did not verify); 130 after Ctrl-C and 143 after
SIGTERM, which stops a run as Ctrl-C does (a sweep shuts its workers down and marks the
running case interrupted, not crashed). ``--debug`` (before or after the command) shows
the traceback instead (docs/decisions/reliability.md).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

from .errors import error_line

def _default_scenario() -> Path:
    """The first of :data:`~drake_pio.scenarios.base.DEFAULT_SCENARIOS` in diagrams/."""
    from .scenarios.base import DEFAULT_SCENARIOS, diagrams_dir, registration
    from pydrake.common.yaml import yaml_load
    folder = diagrams_dir()
    for stem in DEFAULT_SCENARIOS:
        p = folder / f"{stem}.yaml"
        if p.is_file() and registration(str(yaml_load(filename=str(p)).get("kind"))) is not None:
            return p
    raise FileNotFoundError(f"none of the default scenarios {DEFAULT_SCENARIOS} is in {folder}")


class _SimulatedTimeBar:
    """A tqdm bar of simulated time on stderr, one per simulation of the run (``drake-pio run``).

    Shown only when stderr is a terminal and ``--quiet`` is not given; tqdm itself appears
    after 2 s of wall time, so short runs print nothing (docs/decisions/scenario-files.md).
    """

    def __init__(self, enabled: bool):
        self.enabled, self.bar, self.name = enabled, None, None

    def __call__(self, name: str, t: float, t_end: float) -> None:
        if self.bar is None or name != self.name or t < self.bar.n - 1e-12:
            self.close()
            from tqdm.auto import tqdm
            self.name = name
            self.bar = tqdm(total=t_end, desc=name, unit="sim-s", file=sys.stderr, delay=2.0,
                            dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} "
                            "sim-s [{elapsed}<{remaining}]")
        self.bar.update(max(0.0, min(t, t_end) - self.bar.n))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _cmd_run(args) -> int:
    from .scenarios.base import format_table, run_scenario
    from .simulation import simulation_progress
    path = Path(args.scenario) if args.scenario else _default_scenario()
    out = Path(args.out)
    start = time.perf_counter()
    bar = _SimulatedTimeBar(enabled=not args.quiet and sys.stderr.isatty())
    try:
        with simulation_progress(bar) if bar.enabled else contextlib.nullcontext():
            result = run_scenario(path, out / (Path(path).stem if not args.flat else ""))
    finally:
        bar.close()
    wall = time.perf_counter() - start
    print(f"scenario: {path}")
    print(format_table(result.metrics))
    for note in result.notes:
        print(f"note: {note}")
    for f in result.figures:
        print(f"figure: {f}")
    for f in result.data:
        print(f"data:   {f}")
    print(f"wall time: {wall:.2f} s")
    return 0


def _cmd_list(args) -> int:
    from .scenarios.base import list_scenarios
    rows = list_scenarios(args.folder)
    width = max((len(p.stem) for p, _, _ in rows), default=0)
    for p, kind, desc in rows:
        print(f"{p.stem.ljust(width)}  [{kind}]  {desc}")
    return 0


def _cmd_bench(args) -> int:
    from .bench import main as bench_main
    return bench_main(quick=args.quick, only=args.only, json_path=args.json)


def _cmd_export(args) -> int:
    from .export.scenario import export_scenario_observers, scenario_observers
    if args.list or not args.observer:
        labels = sorted(scenario_observers(args.scenario))
        print("\n".join(labels) if labels else "no exportable (discrete) observers")
        return 0 if args.list else 2
    for path in export_scenario_observers(args.scenario, args.observer, args.lang, args.out,
                                          real=args.real):
        print(f"wrote {path}")
    return 0


def _optional(module: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name and e.name.startswith("drake_pio"):
            return None
        raise


_DEBUG_HELP = "show the full traceback of a failure (default: one line on stderr)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-pio", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help=_DEBUG_HELP)
    # --debug is accepted after the command too; SUPPRESS keeps the top-level value then.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=_DEBUG_HELP)
    sub = _SubParsers(parser.add_subparsers(dest="command", required=True), common)

    p = sub.add_parser("run", help="simulate one scenario; print its metrics, write figures and data")
    p.add_argument("scenario", nargs="?", help="a scenario YAML path or a name in diagrams/ "
                   "(default: the noisy elastic beam in discrete time, beam_noisy_discrete)")
    p.add_argument("--out", default="out", help="output folder (default: ./out/<scenario>)")
    p.add_argument("--flat", action="store_true", help="write into --out directly, no sub-folder")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (it is shown on stderr only when that is a terminal)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("list", help="the scenarios in diagrams/, one line each")
    p.add_argument("--folder", default=None, help="scenario folder (default: diagrams/)")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("bench", help="the performance table (against plain numpy / hand-built Drake)")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--only", default=None, help="run only rows whose group name contains this")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="also write the rows as JSON to FILE ('-': JSON to stdout, no table)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("export", help="C99 or IEC 61131-3 Structured Text of a scenario's discrete observer")
    p.add_argument("scenario", help="a scenario YAML path or a name in diagrams/")
    p.add_argument("--observer", action="append", default=None,
                   help="the observer's label (see --list); repeat it for several")
    p.add_argument("--lang", choices=("c", "st"), default="c", help="c (default) or st")
    p.add_argument("--out", default="out/export", help="output folder (default: ./out/export)")
    p.add_argument("--real", choices=("double", "float"), default="double", help="C arithmetic type")
    p.add_argument("--list", action="store_true", help="list the exportable observers and exit")
    p.set_defaults(func=_cmd_export)

    for name, module in (("sweep", "drake_pio.sweep_cli"), ("reproduce", "drake_pio.reproduce")):
        mod = _optional(module)
        if mod is not None:
            p = sub.add_parser(name, help=(mod.__doc__ or name).strip().splitlines()[0])
            mod.add_arguments(p)
            p.set_defaults(func=mod.run_from_args)
    return parser


class _SubParsers:
    """``add_subparsers()`` whose every sub-command also takes the shared flags (``--debug``)."""

    def __init__(self, action, common: argparse.ArgumentParser):
        self._action, self._common = action, common

    def add_parser(self, name, **kwargs):
        return self._action.add_parser(name, parents=[self._common], **kwargs)


#: Failures that mean "the input was wrong" (exit status 2); everything else is 1. A
#: ``TimeoutError`` is an ``OSError`` but a failed run, so it is tested first.
_BAD_INPUT = (ValueError, TypeError, LookupError, ImportError, OSError)


def exit_status(error: BaseException) -> int:
    """2 for bad input (see :data:`_BAD_INPUT`), 1 for a run that failed."""
    if isinstance(error, TimeoutError):
        return 1
    from numpy.linalg import LinAlgError

    if isinstance(error, LinAlgError):      # RiccatiError: the design did not verify
        return 1
    return 2 if isinstance(error, _BAD_INPUT) else 1


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interrupt so that a run stops as after Ctrl-C."""


def _raise_terminated(signum, frame):
    raise _Terminated(f"signal {signal.Signals(signum).name}")


def _one_blas_thread():
    """One BLAS thread for the command, unless the user set a thread count in the environment.

    The library's matrices are small (21 × 21 Riccati solves, 42-state banks): a second BLAS
    thread only contends with the simulation for the other core.  ``drake-pio run`` took
    11.3–12.0 s with one thread against 12.6–13.8 s with OpenBLAS's default on this 2-core
    machine (docs/decisions/reproduce-speed.md).  Sweep workers get the same limit through the
    environment (:mod:`drake_pio.sweep.executors`).  Restored when the command returns.
    """
    from threadpoolctl import threadpool_limits
    from .sweep.executors import BLAS_THREAD_VARS
    if any(v in os.environ for v in BLAS_THREAD_VARS):
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def main(argv=None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    debug = getattr(args, "debug", False)
    on_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if on_main else None
    try:
        with _one_blas_thread():
            return int(args.func(args) or 0)
    except KeyboardInterrupt as e:
        if debug:
            raise
        how = " (SIGTERM)" if isinstance(e, _Terminated) else ""
        print(f"drake-pio {args.command}: interrupted{how}", file=sys.stderr)
        return 128 + signal.SIGTERM if isinstance(e, _Terminated) else 130
    except SystemExit as e:
        # Drake's DRAKE_DEMAND failures arrive as SystemExit with a message.
        if debug or not isinstance(e.code, str):
            raise
        print(f"drake-pio {args.command}: error: Drake aborted: {' '.join(e.code.split())}",
              file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - one line, the traceback only with --debug
        if debug:
            raise
        print(f"drake-pio {args.command}: error: {error_line(e)}", file=sys.stderr)
        return exit_status(e)
    finally:
        if on_main:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
