"""``drake-pio reproduce``: every scenario in ``diagrams/`` into one folder, with a report page.

Each scenario file ``diagrams/X.yaml`` runs as one case of a :func:`drake_pio.sweep.sweep`
on a local spawn process pool (both cores by default; ``--local-dask N`` or ``--scheduler``
to scale out) into ``DIR/X/``. The report ``DIR/REPORT.md`` (and ``DIR/report.html``)
shows each scenario's figures beside the thesis claims they test, with what was measured
and the verdict, then its metrics table and notes; scenarios that failed are listed with
their error. ``DIR/results.jsonl`` holds one record per scenario; ``--resume`` keeps the
finished ones of an interrupted run (a scenario whose YAML changed runs again).

The claims protocol
-------------------
A scenario declares the thesis claims it tests by registering a function with its run
function::

    def beam_claims(result: ScenarioResult) -> list[dict]:
        row = {r["observer"]: r for r in result.metrics}
        return [{
            "claim": "API estimate reacts as fast as a high q and is as quiet as a low q",
            "reference": "Fig. 2.12, §2.5.1",                 # optional: where in the thesis
            "figure": "beam_contact_force",                    # optional: figure stem (or file name)
            "measured": f"delay {row['api']['delay_ms']:.2f} ms vs {row['q1e16']['delay_ms']:.2f} ms",
            "verdict": "reproduced",        # or "not reproduced", "partly reproduced", free text
        }]

    @register_scenario("beam_api", BeamConfig, claims=beam_claims)
    def run(config, out_dir): ...

``claims(result)`` is called in the worker right after ``run``, on the
:class:`~drake_pio.scenarios.base.ScenarioResult`; it returns plain data (str / numbers).
``claim``, ``measured`` and ``verdict`` are required; ``figure`` ties the claim to one of
``result.figures`` (by stem or file name; claims without one are shown once, beside the
scenario's figures that no claim names), ``reference`` names the thesis figure/equation. A module-level function
named ``claims`` beside the run function is used when ``claims=`` is not given. Verdicts
are the measurement's honest reading: a claim that does not reproduce says so, with the
numbers.  Claims read the machine keys of ``result.values``, not the table's labels
(docs/decisions/tables.md).

Families
--------
A scenario whose run passes families of runs to
:func:`~drake_pio.scenarios.base.run_family` declares them with ``register_scenario(...,
families=f)``, ``f(config) -> [(job, cases), ...]``.  ``reproduce`` runs every declared point
first, point by point on its pool (``DIR/family_points.jsonl``), storing the values in
``DIR/_family_points``; the scenarios then read them there, so a long family spreads over the
workers and a point two scenarios share runs once (docs/decisions/reproduce-speed.md).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import html
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .tables import (VERDICT_MARK, claims_html, claims_md, claims_table_html, claims_table_md,
                     metrics_html, metrics_md, verdict_class)

__all__ = ["ReproduceResult", "add_arguments", "discover_scenarios", "family_points", "reproduce",
           "run_from_args", "verdict_class", "write_report"]


@dataclass
class ReproduceResult:
    """What :func:`reproduce` did.

    Attributes
    ----------
    records : list of dict
        The sweep records, one per scenario (``value`` holds metrics, figures, claims).
    report_md, report_html : Path
    wall_time : float
        s, of this call.
    point_records : list of dict
        The sweep records of the family points run before the scenarios (value: nothing; the
        points are in ``DIR/_family_points``), with their ``wall_time`` and ``cpu_time``.
    """

    records: list = field(default_factory=list)
    report_md: Path | None = None
    report_html: Path | None = None
    wall_time: float = 0.0
    point_records: list = field(default_factory=list)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r["status"] != "ok"]

    @property
    def claims(self) -> list[dict]:
        """Every claim, with its scenario's id under ``"scenario"``."""
        return [{"scenario": r["id"], **c} for r in self.records if r["status"] == "ok"
                for c in r["value"].get("claims", [])]


def discover_scenarios(folder=None, only=None) -> list[Path]:
    """The scenario files of ``folder`` (default ``diagrams/``), sorted; ``only`` keeps those stems."""
    from .scenarios.base import diagrams_dir

    folder = Path(folder) if folder else diagrams_dir()
    if not folder.is_dir():
        raise FileNotFoundError(f"scenario folder {folder} not found")
    paths = sorted(folder.glob("*.yaml"))
    if only:
        wanted = {Path(o).stem for o in only}
        unknown = wanted - {p.stem for p in paths}
        if unknown:
            raise ValueError(f"no scenario {sorted(unknown)} in {folder} "
                             f"(have {[p.stem for p in paths]})")
        paths = [p for p in paths if p.stem in wanted]
    return paths


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def reproduce(out_dir="out/reproduce", *, diagrams=None, only=None, executor=None, workers: int = 2,
              resume: bool = False, wall_clock_limit: float = 900.0,
              progress: bool = True) -> ReproduceResult:
    """Run every scenario of ``diagrams`` (default ``diagrams/``) into ``out_dir`` and write the report.

    Parameters
    ----------
    out_dir : path-like
    diagrams : path-like, optional
        The folder of scenario YAML files.
    only : list of str, optional
        Scenario stems to run (default all).
    executor : concurrent.futures.Executor, optional
        Default: a local spawn pool of ``workers`` processes (shut down at the end).
    workers : int
    resume : bool
        Keep the finished scenarios of ``out_dir/results.jsonl`` (default: start afresh).
    wall_clock_limit : float
        Per-scenario budget, s.
    progress : bool
    """
    from .sweep.core import load_results, sweep
    from .sweep.executors import local_process_pool

    start = time.perf_counter()
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    paths = discover_scenarios(diagrams, only)
    results = out / "results.jsonl"
    previous = load_results(results)
    if not resume and results.exists():
        results.unlink()
    cache = out / "_family_points"
    cases = [{"id": p.stem, "scenario": str(p.resolve()), "overrides": {},
              "out_dir": str(out / p.stem), "scenario_sha": _file_digest(p),
              "family_cache": str(cache)} for p in paths]
    point_results = out / "family_points.jsonl"
    point_times = load_results(point_results)
    if not resume:
        shutil.rmtree(cache, ignore_errors=True)
        point_results.unlink(missing_ok=True)
    points = family_points(paths, cache)
    # The family points longest first too (by the last run's times of the same points).
    points.sort(key=lambda c: -(point_times.get(c["id"], {}).get("wall_time") or 0.0))
    # Longest first (by the last run's times), so two workers finish together.
    cases.sort(key=lambda c: -(previous.get(c["id"], {}).get("wall_time") or 0.0))
    own = executor is None
    ex = local_process_pool(workers) if own else executor
    try:
        point_records = []
        if points:
            # The scenarios' families first, spread over the pool point by point; each
            # scenario then reads its points from the cache (docs/decisions/reproduce-speed.md).
            point_records = sweep(_family_point, points, executor=ex, results=point_results,
                                  wall_clock_limit=wall_clock_limit, progress=progress,
                                  description="reproduce: family points", retry_failed=True,
                                  non_finite="flag").records
        res = sweep(_reproduce_case, cases, executor=ex, results=results,
                    wall_clock_limit=wall_clock_limit, progress=progress, description="reproduce",
                    retry_failed=True, non_finite="flag")
    finally:
        if own:
            ex.shutdown(wait=True)
    wall = time.perf_counter() - start
    order = {p.stem: i for i, p in enumerate(paths)}
    res.records.sort(key=lambda r: order[r["id"]])
    md, page = write_report(res.records, out, wall_time=wall,
                            executor=type(ex).__name__ + (f" ({workers} workers)" if own else ""),
                            points=point_records)
    return ReproduceResult(records=res.records, report_md=md, report_html=page, wall_time=wall,
                           point_records=point_records)


def _reproduce_case(scenario: str, overrides: dict, out_dir: str, scenario_sha: str,
                    family_cache: str) -> dict:
    """Sweep job of one scenario (the digest only keys the resume), its family points read from
    ``family_cache``."""
    from .scenarios.base import family_cache as cache_block
    from .scenarios.sweeps import scenario_case

    with cache_block(family_cache):
        return scenario_case(scenario, overrides, out_dir)


def family_points(paths, cache: Path) -> list[dict]:
    """The sweep cases of :func:`_family_point` for every family point the scenario files declare
    (:func:`~drake_pio.scenarios.base.scenario_families`) that ``cache`` does not hold yet.

    Each case is ``{"id", "job" ("module:name"), "case", "cache"}``; a point two scenarios share
    (the same job and case) is listed once.  A file that does not load is skipped here: its
    scenario run reports the error.
    """
    from .scenarios.base import cached_point, family_key, load_scenario, scenario_families

    out, seen = [], set()
    for p in paths:
        try:
            kind, config = load_scenario(p)
            families = scenario_families(kind, config)
        except (ValueError, TypeError, FileNotFoundError):
            continue
        for job, cases in families:
            for c in cases:
                key = family_key(job, c)
                if key in seen or cached_point(job, c, cache)[0]:
                    continue
                seen.add(key)
                out.append({"id": f"{p.stem}/{key[:12]}", "job": f"{job.__module__}:{job.__qualname__}",
                            "case": c, "cache": str(cache)})
    return out


def _family_point(job: str, case: dict, cache: str) -> dict:
    """Sweep job: one family point, computed and stored in ``cache`` as
    :func:`~drake_pio.scenarios.base.run_family` would return it."""
    import importlib

    from .scenarios.base import store_point
    from .sweep.core import _to_plain_result

    module, name = job.split(":")
    fn = importlib.import_module(module)
    for part in name.split("."):
        fn = getattr(fn, part)
    value = _to_plain_result(fn(**case))
    store_point(fn, case, value, cache)
    return {"stored": True}


# --------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------

def _figure_claims(claims: list[dict], figure: Path) -> list[dict]:
    own = [c for c in claims if c.get("figure") in (figure.stem, figure.name)]
    return own


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5, cwd=Path(__file__).parent).stdout.strip() or "?"
    except Exception:  # noqa: BLE001 - the report just says "?"
        return "?"


def _rel(path: str, out: Path) -> str:
    try:
        return os.path.relpath(path, out)
    except ValueError:
        return path


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}
.row{display:flex;gap:1.5em;align-items:flex-start;margin:1em 0;border-top:1px solid #ddd;padding-top:1em}
.row>img,.figs{max-width:640px;width:55%}.figs img{width:100%;display:block;margin-bottom:.5em}.claims{flex:1}.claim{border-left:5px solid #999;padding:.4em .8em;margin-bottom:.6em;background:#fafafa}
.claim.pass{border-color:#2a2}.claim.fail{border-color:#c22}.claim.partial{border-color:#e90}
.verdict{font-weight:bold}.measured{font-family:monospace;font-size:90%;margin-top:.3em}.ref{color:#666}
table{border-collapse:collapse;font-size:85%;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}
th{background:#eee}pre{background:#f4f4f4;padding:.5em;overflow-x:auto;font-size:80%}"""


def write_report(records: list[dict], out: Path, *, wall_time: float | None = None,
                 executor: str = "", points: list[dict] | None = None) -> tuple[Path, Path]:
    """Write ``REPORT.md`` and ``report.html`` in ``out`` from reproduce's sweep records.

    ``points`` are the records of the family points run before the scenarios; their CPU time
    is counted with the scenarios' (the header says how much of it they took).
    """
    out = Path(out)
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    ok = [r for r in records if r["status"] == "ok"]
    all_claims = [(r["id"], c) for r in ok for c in r["value"].get("claims", [])]
    counts = {k: sum(1 for _, c in all_claims if verdict_class(c["verdict"]) == k)
              for k in ("pass", "partial", "fail", "other")}
    cpu = [r.get("cpu_time") or 0.0 for r in records]
    point_cpu = [r.get("cpu_time") or 0.0 for r in points or []]
    idle = max((sum(cpu) + sum(point_cpu)) / 2.0, max(cpu + point_cpu, default=0.0))
    header = (f"{len(ok)}/{len(records)} scenarios ran; claims: {counts['pass']} reproduced, "
              f"{counts['partial']} partly, {counts['fail']} not reproduced, {counts['other']} other. "
              f"Commit {_git_commit()}, {now}"
              + (f", wall time {wall_time:.1f} s" if wall_time is not None else "")
              + (f", executor {executor}" if executor else "") + f", {os.cpu_count()} cores"
              + f"; CPU time of the scenarios {sum(cpu) + sum(point_cpu):.1f} s"
              + (f" ({sum(point_cpu):.1f} s of it in {len(point_cpu)} family points run first, "
                 f"{sum(1 for r in points if r['status'] != 'ok')} of them failed)" if points else "")
              + f" (on an idle 2-core machine about {idle:.0f} s of wall time).")

    md = ["# drake_pio — the thesis reproduced", "", header, "", "## Claims", ""]
    md += claims_table_md(all_claims)
    page = [f"<!doctype html><html><head><meta charset='utf-8'><title>drake_pio reproduce</title>"
            f"<style>{_CSS}</style></head><body><h1>drake_pio — the thesis reproduced</h1>"
            f"<p>{html.escape(header)}</p>"]
    if all_claims:
        page.append(claims_table_html(all_claims))

    for r in records:
        sid = r["id"]
        wt = (f" ({r['wall_time']:.1f} s wall, {r.get('cpu_time') or 0.0:.1f} s CPU)"
              if r.get("wall_time") else "")
        md += ["", f"## {sid}{wt}", ""]
        page.append(f"<h2 id='{html.escape(sid)}'>{html.escape(sid)}{html.escape(wt)}</h2>")
        if r["status"] != "ok":
            md += [f"**Failed**: `{r['error_type']}`: {r['error']}", ""]
            page.append(f"<p><b>Failed</b>: <code>{html.escape(str(r['error_type']))}</code>: "
                        f"{html.escape(str(r['error']))}</p>")
            if r.get("traceback"):
                tail = "\n".join(r["traceback"].strip().splitlines()[-12:])
                md += ["```", tail, "```"]
                page.append(f"<pre>{html.escape(tail)}</pre>")
            continue
        v = r["value"]
        if r.get("warnings"):
            where = "; ".join(w.removeprefix("non-finite result: result") for w in r["warnings"])
            warning = f"⚠️ non-finite numbers in the results (shown as nan): {where}"
            md += [f"> {warning}", ""]
            page.append(f"<p class='ref'>{html.escape(warning)}</p>")
        claims = v.get("claims", [])
        figures = [Path(f) for f in v.get("figures", [])]
        # A claim naming a figure sits beside it; the others sit once beside all the figures
        # that are not tied to a claim of their own.
        placed, loose = set(), []
        for fig in figures:
            mine = _figure_claims(claims, fig)
            if not mine:
                loose.append(fig)
                continue
            placed.update(id(c) for c in mine)
            rel = _rel(str(fig), out)
            md += [f"![{fig.stem}]({rel})", ""] + claims_md(mine) + [""]
            page.append(f"<div class='row'><img src='{html.escape(rel)}' alt='{html.escape(fig.stem)}'>"
                        f"<div class='claims'><div class='ref'>{html.escape(fig.name)}</div>"
                        f"{claims_html(mine)}</div></div>")
        rest = [c for c in claims if id(c) not in placed]
        if loose or rest:
            rels = [_rel(str(f), out) for f in loose]
            md += [" ".join(f"![{f.stem}]({r})" for f, r in zip(loose, rels)), ""] if loose else []
            md += (claims_md(rest) if rest else ["- (no claim registered for these figures)"]) + [""]
            imgs = "".join(f"<img src='{html.escape(r)}' alt='{html.escape(f.stem)}'>"
                           for f, r in zip(loose, rels))
            page.append(f"<div class='row'><div class='figs'>{imgs}</div><div class='claims'>"
                        f"{claims_html(rest) if rest else claims_html([])}</div></div>")
        md += metrics_md(v.get("metrics", []))
        page.append(metrics_html(v.get("metrics", [])))
        if v.get("notes"):
            md += [""] + ["> " + str(n).replace("\n", "\n> ") + "\n" for n in v["notes"]]
            page.append("".join(f"<pre class='ref'>{html.escape(str(n))}</pre>" for n in v["notes"]))
    page.append("</body></html>")
    md_path, html_path = out / "REPORT.md", out / "report.html"
    md_path.write_text("\n".join(md) + "\n", encoding="utf-8")
    html_path.write_text("\n".join(page), encoding="utf-8")
    return md_path, html_path


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``reproduce`` arguments to ``parser`` (the lead's ``drake-pio`` sub-command)."""
    from .sweep_cli import add_executor_arguments
    parser.add_argument("--out", default="out/reproduce", metavar="DIR",
                        help="output folder (default out/reproduce)")
    parser.add_argument("--only", action="append", default=None, metavar="NAME",
                        help="run only this scenario (a stem in diagrams/); repeatable")
    add_executor_arguments(parser, default_workers=2,
                           workers_help="local spawn processes (default 2; 1 = in-process)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the scenarios finished by an interrupted run in DIR")
    parser.add_argument("--wall-clock-limit", type=float, default=900.0, metavar="S",
                        help="per-scenario budget in seconds (default 900)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_from_args(args: argparse.Namespace) -> int:
    """Run ``drake-pio reproduce``; 0 when every scenario ran (whatever the verdicts), else 1."""
    from .sweep_cli import make_executor

    if args.workers is not None and args.workers < 1:
        print(f"drake-pio reproduce: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    try:
        discover_scenarios(None, args.only)
    except (ValueError, FileNotFoundError) as e:
        print(f"drake-pio reproduce: {e}", file=sys.stderr)
        return 2
    custom = args.scheduler or args.local_dask is not None or args.workers == 1
    executor = make_executor(workers=args.workers, scheduler=args.scheduler,
                             local_dask=args.local_dask) if custom else None
    try:
        res = reproduce(args.out, only=args.only, executor=executor, workers=args.workers or 2,
                        resume=args.resume, wall_clock_limit=args.wall_clock_limit,
                        progress=not args.no_progress)
    finally:
        if executor is not None:
            executor.shutdown(wait=True)
    for c in res.claims:
        print(f"{VERDICT_MARK[verdict_class(c['verdict'])]} {c['scenario']}: {c['claim']} — "
              f"{c['verdict']} ({c['measured']})")
    for r in res.failed:
        print(f"FAILED {r['id']}: {r['error_type']}: {r['error']}", file=sys.stderr)
    print(f"\n{len(res.records) - len(res.failed)}/{len(res.records)} scenarios in "
          f"{res.wall_time:.1f} s; report: {res.report_md} and {res.report_html}")
    return 0 if not res.failed else 1
