"""The sweep driver: plain-data cases, a guarded job per case, results that survive anything.

The contract (``shared/RELIABILITY.md``, "Scale: sweeps"):

- **Cases are plain data.** A case is a mapping with a unique ``id`` (str or int) and
  parameters made of ``str``, ``int``, ``float``, ``bool``, ``None``, lists/tuples and
  str-keyed dicts of those. Anything else (a numpy array, a pydrake ``Diagram``, a
  ``Context``) is a ``TypeError``, a repeated id a ``ValueError``, both before anything is
  submitted. No pydrake object is ever pickled.
- **A job is a module-level function** ``job(**params)`` of a case's parameters (the id is
  not passed). It builds its diagram inside the worker, is *idempotent* and takes its
  random seed from the case: dask re-runs a task whose worker died, and a resumed sweep
  re-runs the cases that had not finished. It returns plain data (numpy scalars and arrays
  are converted to Python numbers and lists).
- **Each case runs under a guard** (:func:`run_case`): ``SystemExit`` — which is how
  Drake's ``DRAKE_DEMAND`` failures surface in Python and which ``except Exception`` misses —
  becomes an ordinary recorded failure; a non-finite number anywhere in the result marks
  the case failed (``NonFiniteError``, naming the entry); a wall-clock limit stops the case
  with ``CaseTimeout``. The limit interrupts the job (``SIGALRM``) where the job runs on
  its process's main thread — the serial executor and the local process pool; on a dask
  worker (a thread) it can only be checked when the job returns, so there the job's own
  budget (``SimulatorSettings.wall_clock_limit``) is what stops a runaway simulation.
- **Results are written case by case** as they complete: one JSON line per case in the
  results file, flushed at once (a killed sweep loses nothing) and fsynced at most once a
  second and at the end (a machine crash loses at most the last second). A sweep started again on the same file skips the
  cases already recorded (a line cut short by a kill is ignored and its case re-run), so
  an interrupted sweep loses no finished case. A failing case is recorded with its error
  type, message and traceback while the others go on.
- **Executors** are any :class:`concurrent.futures.Executor`: serial in-process by default,
  :func:`~drake_pio.sweep.executors.local_process_pool` (spawn context) or
  :func:`~drake_pio.sweep.executors.dask_executor`. A process pool broken by a dying worker
  (``BrokenProcessPool``, e.g. a segfault or ``os._exit``) is rebuilt and the unfinished
  cases resubmitted; the cases that were running when it broke are re-run one at a time,
  so a case that kills its worker again is identified exactly and recorded as failed
  ("worker process died") while every other case completes. A dask task whose worker dies
  is re-run by dask itself; after ``distributed.scheduler.allowed-failures`` deaths dask
  gives up with ``KilledWorker``, which is recorded as that case's failure.

Record fields (one JSON object per line): ``id``, ``status`` (``"ok"`` or ``"failed"``),
``params``, ``value`` (the job's return, or ``None``), ``error_type``, ``error``,
``traceback``, ``warnings`` (list of str), ``wall_time`` and ``cpu_time`` (s, in the
worker; their ratio shows how much of a core the case got on a shared machine), ``worker`` (``host:pid``), ``finished``
(UTC ISO time).
"""

from __future__ import annotations

import concurrent.futures as cf
import datetime
import json
import math
import numbers
import os
import pickle
import signal
import socket
import sys
import threading
import time
import traceback as tb
from collections import deque
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .._validation import as_real, reject_unknown
from ..errors import NonFiniteError
from .executors import SerialExecutor, discard_broken_executor, rebuild_executor

__all__ = ["CaseTimeout", "SweepError", "SweepResult", "load_results", "run_case", "sweep",
           "validate_cases"]

_PLAIN_SCALARS = (str, bool, int, float, type(None))


class CaseTimeout(TimeoutError):
    """A case exceeded the sweep's wall-clock limit."""


class SweepError(RuntimeError):
    """The sweep cannot go on (e.g. an executor that broke and cannot be rebuilt).

    Every finished case is already in the results file: run the sweep again on the same
    file to resume.
    """


# --------------------------------------------------------------------------------------
# Plain data
# --------------------------------------------------------------------------------------

def _check_plain(value, where: str) -> None:
    """Raise ``TypeError`` naming the first entry of ``value`` that is not plain data."""
    if isinstance(value, _PLAIN_SCALARS):
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where} has a key {k!r} of type {type(k).__name__}; "
                                f"keys of case parameters must be str")
            _check_plain(v, f"{where}[{k!r}]")
        return
    hint = " (use .tolist())" if hasattr(value, "tolist") else ""
    raise TypeError(f"{where} must be plain data (str, int, float, bool, None, list, dict), "
                    f"got {type(value).__module__}.{type(value).__qualname__}{hint}; "
                    f"a job must build pydrake objects inside the worker")


def validate_cases(cases: Iterable[Mapping], id_key: str = "id") -> list[dict]:
    """Check and normalise sweep cases; return them as plain dicts (in order).

    Raises
    ------
    TypeError
        A case that is not a mapping, has no ``id_key``, an id that is not str/int, or a
        parameter that is not plain data (the message names the case and the entry).
    ValueError
        Two cases with the same id (compared as strings: ``1`` and ``"1"`` collide, since
        the results file stores ids as JSON).
    """
    if isinstance(cases, Mapping) or isinstance(cases, (str, bytes)):
        raise TypeError(f"cases must be a sequence of mappings, got {type(cases).__name__}")
    out: list[dict] = []
    seen: dict[str, int] = {}
    for i, case in enumerate(cases):
        if not isinstance(case, Mapping):
            raise TypeError(f"case {i} must be a mapping of parameters with an {id_key!r}, "
                            f"got {type(case).__name__}")
        if id_key not in case:
            raise TypeError(f"case {i} has no {id_key!r} key (keys: {sorted(map(str, case))})")
        cid = case[id_key]
        if isinstance(cid, bool) or not isinstance(cid, (str, int)):
            raise TypeError(f"case {i}: {id_key} must be a str or int, got {type(cid).__name__} {cid!r}")
        key = str(cid)
        if key in seen:
            raise ValueError(f"duplicate case id {key!r} (cases {seen[key]} and {i}); "
                             f"every case needs a unique {id_key!r}")
        seen[key] = i
        case = dict(case)
        _check_plain(case, f"case {key!r}")
        params = {k: _to_plain_result(v, f"case {key!r}[{k!r}]") for k, v in case.items() if k != id_key}
        out.append({"id": key, "params": params})
    return out


def _to_plain_result(value, where: str = "result"):
    """Convert a job's return value to JSON-able plain data (numpy -> Python) or raise TypeError."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if is_dataclass(value) and not isinstance(value, type):
        return _to_plain_result(asdict(value), where)
    if isinstance(value, Mapping):
        return {str(k): _to_plain_result(v, f"{where}[{k!r}]") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_plain_result(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy array or scalar
        return _to_plain_result(value.tolist(), where)
    raise TypeError(f"the job returned a value that is not plain data at {where}: "
                    f"{type(value).__module__}.{type(value).__qualname__}")


def _non_finite_entries(value, where: str = "result") -> list[str]:
    """Every non-finite number in a plain-data value, as ``"result['a'][1] is nan"``."""
    if isinstance(value, float):
        return [] if math.isfinite(value) else [f"{where} is {value}"]
    if isinstance(value, list):
        return [b for i, v in enumerate(value) for b in _non_finite_entries(v, f"{where}[{i}]")]
    if isinstance(value, dict):
        return [b for k, v in value.items() for b in _non_finite_entries(v, f"{where}[{k!r}]")]
    return []


# --------------------------------------------------------------------------------------
# The guard (runs in the worker)
# --------------------------------------------------------------------------------------

def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class _Alarm:
    """Raise :class:`CaseTimeout` in the job after ``limit`` s (main thread only, POSIX)."""

    def __init__(self, limit: float | None, case_id: str):
        self.limit, self.case_id = limit, case_id
        self.armed = (limit is not None and hasattr(signal, "setitimer")
                      and threading.current_thread() is threading.main_thread())
        self._previous = None

    def _fire(self, signum, frame):
        raise CaseTimeout(f"case {self.case_id!r} exceeded the sweep's wall-clock limit of "
                          f"{self.limit:g} s")

    def __enter__(self):
        if self.armed:
            self._previous = signal.signal(signal.SIGALRM, self._fire)
            signal.setitimer(signal.ITIMER_REAL, self.limit)
        return self

    def __exit__(self, *exc):
        if self.armed:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, self._previous)
        return False


def _cpu_time() -> float:
    """CPU time of this process and its finished children (a job's own process pool), s."""
    try:
        import resource
    except ImportError:          # not POSIX
        return time.process_time()
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _blank_record(case_id, params, **fields) -> dict:
    """A case's record with every field of the results file (one place, so they cannot drift)."""
    record = {"id": case_id, "status": "ok", "params": params, "value": None,
              "error_type": None, "error": None, "traceback": None, "warnings": [],
              "wall_time": None, "cpu_time": None, "worker": None, "finished": None}
    record.update(fields)
    return record


def run_case(job: Callable, case_id: str, params: dict, wall_clock_limit: float | None = None,
             non_finite: str = "fail") -> dict:
    """Run ``job(**params)`` under the guard and return its record (never raises, except
    ``KeyboardInterrupt``).

    ``SystemExit`` (Drake's ``DRAKE_DEMAND``) and every ``Exception`` become a ``"failed"``
    record with the error type, message and traceback; a non-finite number in the result
    gives a ``"failed"`` record of type ``NonFiniteError`` that keeps the value (with
    ``non_finite="flag"``: an ``"ok"`` record whose ``warnings`` list every non-finite entry,
    for results where NaN may mean "not applicable", e.g. a scenario's metrics); exceeding
    ``wall_clock_limit`` gives ``CaseTimeout``.
    """
    record = _blank_record(case_id, params, worker=_worker_name())
    start = time.perf_counter()
    cpu_start = _cpu_time()
    try:
        with _Alarm(wall_clock_limit, case_id):
            value = job(**params)
        record["value"] = _to_plain_result(value)
    except SystemExit as e:  # DRAKE_DEMAND failures arrive as SystemExit
        record.update(status="failed", error_type="SystemExit",
                      error=f"the job raised SystemExit({e.code!r}) (Drake's DRAKE_DEMAND "
                            f"failures surface this way)",
                      traceback=tb.format_exc())
    except Exception as e:  # noqa: BLE001 - recorded, the sweep goes on
        record.update(status="failed", error_type=type(e).__name__, error=str(e) or repr(e),
                      traceback=tb.format_exc())
    elapsed = time.perf_counter() - start
    record["wall_time"] = elapsed
    record["cpu_time"] = _cpu_time() - cpu_start
    if record["status"] == "ok":
        bad = _non_finite_entries(record["value"])
        if bad and non_finite == "flag":
            record["warnings"] = [f"non-finite result: {b}" for b in bad]
        elif bad:
            more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            record.update(status="failed", error_type=NonFiniteError.__name__,
                          error=f"non-finite result: {bad[0]}{more}")
        elif wall_clock_limit is not None and elapsed > wall_clock_limit:
            record.update(status="failed", error_type=CaseTimeout.__name__,
                          error=f"case {case_id!r} took {elapsed:.3g} s, over the sweep's "
                                f"wall-clock limit of {wall_clock_limit:g} s (checked on return: "
                                f"this worker runs jobs on a thread that cannot be interrupted)")
    record["finished"] = _now()
    return record


# --------------------------------------------------------------------------------------
# Results file
# --------------------------------------------------------------------------------------

def load_results(path) -> dict[str, dict]:
    """Records of a results file by case id (the last line of an id wins).

    Lines that do not parse — the tail a kill cut short — are skipped.
    """
    path = Path(path)
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "id" in rec and "status" in rec:
                records[str(rec["id"])] = rec
    return records


class _ResultsWriter:
    def __init__(self, path: Path | None):
        self.path = path
        self._f = None
        self._last_sync = float("-inf")
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            # A kill may have cut the last line short: start on a fresh line.
            needs_newline = path.is_file() and path.stat().st_size > 0 and \
                path.read_bytes()[-1:] != b"\n"
            self._f = open(path, "a", encoding="utf-8")
            if needs_newline:
                self._f.write("\n")

    #: Seconds between fsyncs. Every record is flushed to the OS at once, so a killed sweep
    #: loses nothing; fsync (for a machine crash) costs ~4 ms, more than 1 % of a 0.3 s case,
    #: so it is done at most this often and at close.
    FSYNC_INTERVAL = 1.0

    def write(self, record: dict) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(record, allow_nan=True) + "\n")
        self._f.flush()
        now = time.monotonic()
        if now - self._last_sync >= self.FSYNC_INTERVAL:
            os.fsync(self._f.fileno())
            self._last_sync = now

    def close(self):
        if self._f is not None:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            self._f = None


# --------------------------------------------------------------------------------------
# The driver
# --------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """The records of a sweep, in case order.

    Attributes
    ----------
    records : list of dict
        One record per case (see the module docstring for the fields).
    path : Path or None
        The results file.
    wall_time : float
        Wall time of this call, s (excluding cases resumed from the file).
    resumed : int
        Cases taken from the results file without running them again.
    pool_rebuilds : int
        Times a broken executor was rebuilt.
    """

    records: list = field(default_factory=list)
    path: Path | None = None
    wall_time: float = 0.0
    resumed: int = 0
    pool_rebuilds: int = 0

    @property
    def ok(self) -> list[dict]:
        return [r for r in self.records if r["status"] == "ok"]

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r["status"] != "ok"]

    @property
    def values(self) -> dict[str, Any]:
        """``{case id: value}`` of the successful cases."""
        return {r["id"]: r["value"] for r in self.ok}

    def __getitem__(self, case_id) -> dict:
        for r in self.records:
            if r["id"] == str(case_id):
                return r
        raise KeyError(f"no case with id {case_id!r} in this sweep")


def _check_job(job) -> None:
    if not callable(job):
        raise TypeError(f"job must be a callable, got {type(job).__name__}")
    qualname = getattr(job, "__qualname__", "")
    if "<lambda>" in qualname or "<locals>" in qualname:
        raise TypeError(f"job {qualname!r} must be a module-level function (it is pickled by "
                        f"reference and imported in the worker); lambdas and nested functions "
                        f"are not")
    try:
        pickle.dumps(job)
    except Exception as e:  # noqa: BLE001 - re-raised with the job named
        raise TypeError(f"job {qualname or job!r} cannot be pickled by reference: {e}") from e


def _max_in_flight(executor) -> int:
    """How many cases to keep submitted.

    An executor's own ``max_in_flight`` wins (dask: every case at once; its scheduler queues
    them and re-runs a dead worker's tasks itself). A process pool gets one case per worker
    plus one queued, so that a worker never waits for the driver and a broken pool has at
    most ``workers + 1`` suspects.
    """
    n = getattr(executor, "max_in_flight", None)
    if n is None:
        workers = getattr(executor, "_max_workers", None)
        n = (os.cpu_count() or 1) + 1 if workers is None else workers + (workers > 1)
    return max(1, int(n))


def _infrastructure_failure(case: dict, error_type: str, message: str) -> dict:
    return _blank_record(case["id"], case["params"], status="failed", error_type=error_type,
                         error=message, finished=_now())


def sweep(job: Callable, cases: Iterable[Mapping], *, executor: cf.Executor | None = None,
          results=None, wall_clock_limit: float | None = None, retry_failed: bool = False,
          progress: bool = True, description: str = "sweep", id_key: str = "id",
          max_worker_deaths: int = 2, non_finite: str = "fail", **kwargs) -> SweepResult:
    """Run ``job(**params)`` for every case, on ``executor``, recording each case as it completes.

    Parameters
    ----------
    job : callable
        A module-level function of a case's parameters (the id is not passed) returning
        plain data. It builds any pydrake objects itself, and is idempotent and seeded from
        its parameters (a case may run more than once: resumes, dask re-runs).
    cases : iterable of mapping
        Plain-data cases, each with a unique ``id_key``.
    executor : concurrent.futures.Executor, optional
        Where the cases run. Default: in-process, one after another
        (:class:`~drake_pio.sweep.executors.SerialExecutor`). The executor is *not* shut
        down here, except pools this function had to rebuild.
    results : path-like, optional
        JSON-lines results file. When it exists, the cases recorded in it are not run again
        (``retry_failed=True`` re-runs the failed ones). Without it, nothing is written.
    wall_clock_limit : float, optional
        Per-case wall-clock budget, s (see the module docstring for where it interrupts).
    retry_failed : bool
        Re-run cases recorded as failed in ``results``.
    progress : bool
        Show a tqdm progress bar (on stderr).
    description : str
        The progress bar's label.
    id_key : str
        The key of a case's id.
    non_finite : {"fail", "flag"}
        A non-finite number in a result fails the case (default), or is only listed in the
        record's ``warnings`` (``"flag"``).
    max_worker_deaths : int
        A case whose process-pool worker died this many times while it ran alone is
        recorded as failed (``BrokenProcessPool``); before that it is retried. (dask has its
        own count, ``distributed.scheduler.allowed-failures``.)

    Returns
    -------
    SweepResult

    Raises
    ------
    TypeError
        ``job`` not a picklable module-level function; a case that is not plain data.
    ValueError
        Duplicate case ids; a results file that holds a case of the same id with different
        parameters (another sweep's file).
    SweepError
        The executor broke and cannot be rebuilt (finished cases are saved: resume).
    """
    reject_unknown("sweep", kwargs)
    cases = validate_cases(cases, id_key)
    _check_job(job)
    if isinstance(max_worker_deaths, bool) or not isinstance(max_worker_deaths, int) \
            or max_worker_deaths < 1:
        raise ValueError(f"max_worker_deaths must be a positive integer, got {max_worker_deaths!r}")
    if non_finite not in ("fail", "flag"):
        raise ValueError(f"non_finite must be 'fail' or 'flag', got {non_finite!r}")
    if wall_clock_limit is not None:
        wall_clock_limit = as_real("wall_clock_limit", wall_clock_limit, low=0.0, low_open=True)
    path = Path(results) if results is not None else None
    start = time.perf_counter()

    done: dict[str, dict] = {}
    if path is not None:
        previous = load_results(path)
        for case in cases:
            rec = previous.get(case["id"])
            if rec is None:
                continue
            if rec.get("params") != case["params"]:
                raise ValueError(
                    f"results file {path} already holds case {case['id']!r} with other parameters "
                    f"({rec.get('params')!r}, now {case['params']!r}); use a new results file "
                    f"for a different sweep")
            if rec["status"] == "ok" or not retry_failed:
                done[case["id"]] = rec
    resumed = len(done)

    todo = deque(c for c in cases if c["id"] not in done)
    quarantine: deque = deque()     # suspects of a broken pool, re-run one at a time
    writer = _ResultsWriter(path)
    own_executor = executor is None
    ex = executor if executor is not None else SerialExecutor()
    rebuilt: list[cf.Executor] = []
    in_flight: dict[cf.Future, dict] = {}
    bar = _progress_bar(len(cases), resumed, description, progress)
    n_failed = sum(1 for r in done.values() if r["status"] != "ok")

    def record(rec: dict) -> None:
        nonlocal n_failed
        writer.write(rec)
        done[rec["id"]] = rec
        if rec["status"] != "ok":
            n_failed += 1
            bar.set_postfix(failed=n_failed, refresh=False)
        bar.update(1)

    try:
        width = _max_in_flight(ex)
        while todo or quarantine or in_flight:
            # Submit: suspects alone, everything else up to one case per worker.
            submit_broke = False
            while True:
                if quarantine:
                    if in_flight:
                        break
                    case = quarantine.popleft()
                    case["_isolated"] = True
                elif todo and len(in_flight) < width:
                    case = todo.popleft()
                else:
                    break
                try:
                    fut = ex.submit(run_case, job, case["id"], case["params"], wall_clock_limit,
                                    non_finite)
                except cf.BrokenExecutor:
                    # It broke under a case already in flight; this one never ran.
                    (quarantine if case.pop("_isolated", False) else todo).appendleft(case)
                    submit_broke = True
                    break
                in_flight[fut] = case
                if case.get("_isolated"):
                    break
            broken: list[dict] = []
            if in_flight:
                finished, _ = cf.wait(list(in_flight), return_when=cf.FIRST_COMPLETED)
            else:
                finished = set()
            for fut in finished:
                case = in_flight.pop(fut)
                try:
                    rec = fut.result()
                except cf.BrokenExecutor:
                    broken.append(case)
                    continue
                except cf.CancelledError as e:
                    raise SweepError(f"case {case['id']!r} was cancelled by the executor; "
                                     f"finished cases are saved in {path}: run again to resume") from e
                except Exception as e:  # noqa: BLE001 - e.g. dask KilledWorker, a pickling error
                    name = type(e).__name__
                    msg = str(e) or repr(e)
                    if name == "KilledWorker":
                        msg = (f"the worker died each time it ran this case (dask gave up after "
                               f"its allowed failures): {msg}")
                    elif "deserializ" in msg.lower():
                        msg = (f"{msg} — every worker needs the job's module importable "
                               f"(install drake_pio, or set PYTHONPATH, on each worker)")
                    rec = _infrastructure_failure(case, name, msg)
                record(rec)
            if broken or submit_broke:
                # Every in-flight future of a broken pool fails: collect them all.
                for fut in list(in_flight):
                    broken.append(in_flight.pop(fut))
                    fut.cancel()
                if len(broken) == 1 and broken[0].get("_isolated"):
                    case = broken[0]
                    case["_deaths"] = case.get("_deaths", 0) + 1
                    if case["_deaths"] >= max_worker_deaths:
                        record(_infrastructure_failure(
                            case, "BrokenProcessPool",
                            f"the worker process died {case['_deaths']} time(s) while running "
                            f"case {case['id']!r} alone (a crash, os._exit or a signal in the "
                            f"job); the pool was rebuilt and the other cases went on"))
                    else:
                        quarantine.append(case)
                elif broken:
                    for case in broken:
                        case.pop("_isolated", None)
                    quarantine.extend(broken)
                new = rebuild_executor(ex)
                if new is None:
                    raise SweepError(f"the executor {type(ex).__name__} broke and drake_pio cannot "
                                     f"rebuild it; finished cases are saved in {path}: run again "
                                     f"to resume")
                # A broken pool is unusable, ours or the caller's: stop it and its stray workers.
                if isinstance(ex, cf.ProcessPoolExecutor):
                    discard_broken_executor(ex)
                rebuilt.append(new)
                ex = new
    finally:
        bar.close()
        writer.close()
        for fut in in_flight:
            fut.cancel()
        # Pools rebuilt here are ours to close; the caller's executor is the caller's.
        for r in rebuilt:
            r.shutdown(wait=not in_flight, cancel_futures=True)
        if own_executor:
            ex.shutdown(wait=True)

    ordered = [done[c["id"]] for c in cases]
    return SweepResult(records=ordered, path=path, wall_time=time.perf_counter() - start,
                       resumed=resumed, pool_rebuilds=len(rebuilt))


def _progress_bar(total: int, initial: int, description: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=description, unit="case",
                disable=not enabled, file=sys.stderr, dynamic_ncols=True)
