"""``drake-pio``: run, list, bench, sweep and reproduce the thesis's scenarios.

::

    drake-pio run [SCENARIO] [--out DIR]   simulate one scenario file (default: the noisy beam, discrete)
    drake-pio list                         the scenarios in diagrams/
    drake-pio bench [--quick] [--json F]   the performance table (F = "-": JSON to stdout)
    drake-pio sweep SCENARIO --axis NAME=VALUES ...   a parameter sweep
    drake-pio reproduce [--out DIR]        every thesis figure and table, with a report page
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import time
from pathlib import Path

#: ``drake-pio run`` with no argument runs the first of these that exists in diagrams/: the
#: noisy elastic-beam comparison (thesis Figs. 2.13–2.15) in discrete time, ~10x faster than
#: its continuous twin ``beam_noisy`` with the same observers.
DEFAULT_SCENARIOS = ("beam_noisy_discrete", "beam_noisy", "demo_pi_observer")


def _default_scenario() -> Path:
    from .scenarios.base import diagrams_dir, discover
    from pydrake.common.yaml import yaml_load
    folder = diagrams_dir()
    kinds = discover()
    for stem in DEFAULT_SCENARIOS:
        p = folder / f"{stem}.yaml"
        if p.is_file() and yaml_load(filename=str(p)).get("kind") in kinds:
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


def _optional(module: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name and e.name.startswith("drake_pio"):
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-pio", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one scenario; print its metrics, write figures and data")
    p.add_argument("scenario", nargs="?", help="a scenario YAML path or a name in diagrams/ "
                   f"(default: the first of {', '.join(DEFAULT_SCENARIOS)})")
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

    for name, module in (("sweep", "drake_pio.sweep.cli"), ("reproduce", "drake_pio.reproduce")):
        mod = _optional(module)
        if mod is not None:
            p = sub.add_parser(name, help=(mod.__doc__ or name).strip().splitlines()[0])
            mod.add_arguments(p)
            p.set_defaults(func=mod.run_from_args)
    return parser


def main(argv=None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, ValueError) as e:
        print(f"drake-pio {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
