"""The sweep driver: plain-data cases, a guarded job per case, results that survive anything.

The contract (docs/decisions/reliability.md records the decisions behind it):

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
  with ``CaseTimeout``. The limit interrupts the job with ``SIGALRM`` where the job runs on
  its process's main thread (the serial executor, the local process pool) and with an
  asynchronous ``CaseTimeout`` on any other thread (a dask worker); both stop Python code,
  neither stops C++ code that never returns to Python (e.g.
  ``AdvanceTo(t, interruptible=False)``). A worker *process* (pool or dask) therefore
  also has a hard backstop: a case still running ``kill_grace(limit)`` s past its limit
  ends its worker with ``os._exit``, and the case is recorded as a worker death (pool:
  ``BrokenProcessPool``; dask: ``KilledWorker``). In the driver's own process (the serial
  executor) there is no such backstop: C++ code that ignores signals cannot be stopped
  there (docs/decisions/reliability.md, "Time limits").
- **Crash isolation in the driver's process.** An in-process executor runs a case in the
  driver itself, so a case that kills its process (a segfault, ``os._exit``) kills the
  sweep. Before each such case a ``"started"`` line is written; a resumed sweep finds the
  started-but-unfinished case, runs it after every other case, and once it has been
  started ``max_worker_deaths`` times without finishing records it as failed
  (``ProcessDied``) without running it again — a serial sweep with one crashing case
  completes every other case within three invocations (docs/decisions/reliability.md).
- **One sweep per results file.** The results file is locked (``fcntl.flock``) while a
  sweep writes it; a second sweep on the same file is refused with :class:`SweepError`.
- **Results are written case by case** as they complete: one JSON line per case in the
  results file, flushed at once (a killed sweep loses nothing) and fsynced at most once a
  second and at the end (a machine crash loses at most the last second). A sweep started again on the same file skips the
  cases already recorded (a line cut short by a kill is ignored and its case re-run), so
  an interrupted sweep loses no finished case. A failing case is recorded with its error
  type, message and traceback while the others go on. The file is strict JSON: a
  non-finite float is written as ``{"$float": "nan"}`` (``"inf"``, ``"-inf"``) and read
  back as the float; a line that is not UTF-8 or not JSON (external corruption, a tail cut
  short) is skipped with a :class:`ResultsFileWarning` naming the file and line.
- **Executors** are any :class:`concurrent.futures.Executor`: serial in-process by default,
  :func:`~drake_pio.sweep.executors.local_process_pool` (spawn context) or
  :func:`~drake_pio.sweep.executors.dask_executor`. A process pool broken by a dying worker
  (``BrokenProcessPool``, e.g. a segfault or ``os._exit``) is rebuilt and the unfinished
  cases resubmitted; the cases that were running when it broke are re-run one at a time,
  so a case that kills its worker again is identified exactly and recorded as failed
  ("worker process died") while every other case completes. A dask task whose worker dies
  is re-run by dask itself; after ``distributed.scheduler.allowed-failures`` deaths dask
  gives up with ``KilledWorker``, which is recorded as that case's failure.

Record fields (one JSON object per line): ``id``, ``status`` (``"ok"`` or ``"failed"``; the
markers ``"started"`` and ``"interrupted"`` are not records),
``params``, ``value`` (the job's return, or ``None``), ``error_type``, ``error``,
``traceback``, ``warnings`` (list of str), ``wall_time`` and ``cpu_time`` (s, in the
worker; their ratio shows how much of a core the case got on a shared machine), ``worker`` (``host:pid``), ``finished``
(UTC ISO time).
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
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
import warnings
from collections import deque
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .._validation import as_real, reject_unknown
from ..errors import NonFiniteError
from .executors import SerialExecutor, discard_broken_executor, rebuild_executor

__all__ = ["CaseTimeout", "ResultsFileWarning", "SweepError", "SweepResult", "kill_grace",
           "load_results", "run_case", "sweep", "validate_cases"]

_PLAIN_SCALARS = (str, bool, int, float, type(None))


class CaseTimeout(TimeoutError):
    """A case exceeded the sweep's wall-clock limit."""


class ResultsFileWarning(UserWarning):
    """A line of a results file was skipped (not UTF-8, not a JSON record)."""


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


#: Exit status of a worker process ended by the hard wall-clock backstop (as timeout(1)).
TIMEOUT_EXIT_CODE = 124


def kill_grace(limit: float) -> float:
    """Seconds past a case's wall-clock ``limit`` before its worker process is ended:
    ``max(5, limit / 4)`` (time for the job to unwind after ``CaseTimeout``)."""
    return max(5.0, 0.25 * limit)


def _set_async_exc(thread_id: int, exc_type) -> None:
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id),
                                               ctypes.py_object(exc_type) if exc_type else None)


class _Alarm:
    """Stop the job after ``limit`` s with :class:`CaseTimeout`; end its process later if need be.

    On the main thread a ``SIGALRM`` handler raises; on another thread (a dask worker) an
    asynchronous exception is set for that thread (``PyThreadState_SetAsyncExc``), raised
    at its next Python instruction. With ``hard=True`` (only in a worker process, never in
    the driver) a watchdog ends the process with :data:`TIMEOUT_EXIT_CODE` when the job is
    still running ``kill_grace(limit)`` s after the limit: C++ code that never returns to
    Python is stopped that way only.
    """

    def __init__(self, limit: float | None, case_id: str, hard: bool = False):
        self.limit, self.case_id = limit, case_id
        on_main = threading.current_thread() is threading.main_thread()
        self.signal_armed = limit is not None and on_main and hasattr(signal, "setitimer")
        self.hard = hard and limit is not None
        self._previous = None
        self._outer_timer = (0.0, 0.0)      # a caller's own ITIMER_REAL, restored on exit
        self._entered = 0.0
        self._lock = threading.Lock()
        self._running = False
        self._fired = False
        self._timers: list[threading.Timer] = []

    def message(self) -> str:
        return f"case {self.case_id!r} exceeded the sweep's wall-clock limit of {self.limit:g} s"

    def _fire(self, signum, frame):
        raise CaseTimeout(self.message())

    def _interrupt_thread(self, thread_id: int) -> None:
        message = self.message()

        class _CaseTimeout(CaseTimeout):
            # raised by class (PyThreadState_SetAsyncExc), so the message is the default
            def __init__(self, *args):
                super().__init__(*(args or (message,)))

        _CaseTimeout.__name__ = _CaseTimeout.__qualname__ = CaseTimeout.__name__
        with self._lock:
            if self._running:
                self._fired = True
                _set_async_exc(thread_id, _CaseTimeout)

    def _kill_process(self) -> None:
        with self._lock:
            if self._running:
                sys.stderr.write(f"drake_pio sweep: {self.message()} and had not stopped "
                                 f"{kill_grace(self.limit):g} s later; ending worker process "
                                 f"{os.getpid()}\n")
                sys.stderr.flush()
                os._exit(TIMEOUT_EXIT_CODE)

    def __enter__(self):
        self._running = True
        if self.signal_armed:
            self._previous = signal.signal(signal.SIGALRM, self._fire)
            self._entered = time.monotonic()
            self._outer_timer = signal.setitimer(signal.ITIMER_REAL, self.limit)
        elif self.limit is not None:
            self._timers.append(threading.Timer(self.limit, self._interrupt_thread,
                                                args=(threading.get_ident(),)))
        if self.hard:
            self._timers.append(threading.Timer(self.limit + kill_grace(self.limit),
                                                self._kill_process))
        for t in self._timers:
            t.daemon = True
            t.start()
        return self

    def __exit__(self, *exc):
        with self._lock:
            self._running = False
            if self._fired:      # delivered already, or still pending: clear it
                _set_async_exc(threading.get_ident(), None)
        for t in self._timers:
            t.cancel()
        if self.signal_armed:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, self._previous)
            delay, interval = self._outer_timer
            if delay > 0:        # the caller's alarm goes on (due now if it fell due meanwhile)
                left = delay - (time.monotonic() - self._entered)
                signal.setitimer(signal.ITIMER_REAL, max(left, 1e-6), interval)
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
             non_finite: str = "fail", driver_pid: int | None = None) -> dict:
    """Run ``job(**params)`` under the guard and return its record (never raises, except
    ``KeyboardInterrupt``).

    ``SystemExit`` (Drake's ``DRAKE_DEMAND``) and every other ``BaseException`` but
    ``KeyboardInterrupt`` (``Exception``, ``GeneratorExit``, a job's own ``BaseException``
    subclass) become a ``"failed"`` record with the error type, message and traceback; a
    non-finite number in the result
    gives a ``"failed"`` record of type ``NonFiniteError`` that keeps the value (with
    ``non_finite="flag"``: an ``"ok"`` record whose ``warnings`` list every non-finite entry,
    for results where NaN may mean "not applicable", e.g. a scenario's metrics); exceeding
    ``wall_clock_limit`` gives ``CaseTimeout``. ``driver_pid`` is the sweep driver's pid:
    in any other process the hard backstop of the limit is armed (see the module docstring).
    """
    record = _blank_record(case_id, params, worker=_worker_name())
    start = time.perf_counter()
    cpu_start = _cpu_time()
    hard = driver_pid is not None and os.getpid() != driver_pid
    try:
        with _Alarm(wall_clock_limit, case_id, hard=hard):
            value = job(**params)
        record["value"] = _to_plain_result(value)
    except KeyboardInterrupt:
        raise                    # the user stopping the sweep, not a case failing
    except SystemExit as e:  # DRAKE_DEMAND failures arrive as SystemExit
        record.update(status="failed", error_type="SystemExit",
                      error=f"the job raised SystemExit({e.code!r}) (Drake's DRAKE_DEMAND "
                            f"failures surface this way)",
                      traceback=tb.format_exc())
    except BaseException as e:  # noqa: BLE001 - recorded, the sweep goes on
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
                                f"the job was not interrupted in time)")
    record["finished"] = _now()
    return record


# --------------------------------------------------------------------------------------
# Results file
# --------------------------------------------------------------------------------------

_FLOAT_KEY = "$float"
_NON_FINITE_NAMES = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _encode_non_finite(value):
    """``value`` with every non-finite float replaced by ``{"$float": "nan" | "inf" | "-inf"}``
    (strict JSON: ``NaN``/``Infinity`` tokens are not JSON, and jq or browsers refuse them)."""
    if isinstance(value, float) and not math.isfinite(value):
        return {_FLOAT_KEY: "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
    if isinstance(value, dict):
        return {k: _encode_non_finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode_non_finite(v) for v in value]
    return value


def _decode_non_finite(obj: dict):
    if len(obj) == 1 and obj.get(_FLOAT_KEY) in _NON_FINITE_NAMES:
        return _NON_FINITE_NAMES[obj[_FLOAT_KEY]]
    return obj


def dumps_record(record: dict) -> str:
    """One strict-JSON line of a results file (non-finite floats encoded, see the module docstring)."""
    return json.dumps(_encode_non_finite(record), allow_nan=False)


def _canonical(params) -> str:
    """Parameters as comparable text: NaN equals NaN here (``nan != nan`` in a dict comparison)."""
    return json.dumps(_encode_non_finite(params), sort_keys=True, allow_nan=False)


def _scan_results(path: Path) -> tuple[dict[str, dict], dict[str, int]]:
    """``(records, starts)``: the records by id (the last line of an id wins), and for each
    case whose last line is a ``"started"`` marker, how many times it was started since its
    last record (an in-process case that killed the driver)."""
    records: dict[str, dict] = {}
    starts: dict[str, int] = {}
    if not path.is_file():
        return records, starts
    with open(path, "rb") as f:
        for number, raw in enumerate(f, start=1):
            raw = raw.strip()
            if not raw.strip(b"\x00"):
                continue
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as e:
                warnings.warn(f"results file {path}, line {number}: not UTF-8 ({e.reason} at byte "
                              f"{e.start}); line skipped", ResultsFileWarning, stacklevel=3)
                continue
            try:
                rec = json.loads(text, object_hook=_decode_non_finite)
            except (json.JSONDecodeError, RecursionError):
                warnings.warn(f"results file {path}, line {number}: not a JSON record (cut short by "
                              f"a kill?); line skipped and its case run again", ResultsFileWarning,
                              stacklevel=3)
                continue
            if not (isinstance(rec, dict) and "id" in rec and "status" in rec):
                continue
            cid = str(rec["id"])
            if rec["status"] == "started":
                starts[cid] = starts.get(cid, 0) + 1
            elif rec["status"] == "interrupted":
                starts.pop(cid, None)
            else:
                records[cid] = rec
                starts.pop(cid, None)
    return records, starts


def load_results(path) -> dict[str, dict]:
    """Records of a results file by case id (the last line of an id wins).

    Lines that do not parse — the tail a kill cut short, external corruption, bytes that are
    not UTF-8 — are skipped with a :class:`ResultsFileWarning` naming the line; ``"started"``
    and ``"interrupted"`` markers are not records. Non-finite floats are decoded back.
    """
    return _scan_results(Path(path))[0]


class _ResultsWriter:
    """Appends records to a results file it holds locked (``fcntl.flock``, exclusive)."""

    def __init__(self, path: Path | None):
        self.path = path
        self._f = None
        self._last_sync = float("-inf")
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(path, "a", encoding="utf-8")
            try:
                _lock(self._f, path)
                # A kill may have cut the last line short: start on a fresh line.
                size = os.fstat(self._f.fileno()).st_size
                if size > 0:
                    with open(path, "rb") as f:
                        f.seek(size - 1)
                        if f.read(1) != b"\n":
                            self._f.write("\n")
            except BaseException:
                self._f.close()
                self._f = None
                raise

    #: Seconds between fsyncs. Every record is flushed to the OS at once, so a killed sweep
    #: loses nothing; fsync (for a machine crash) costs ~4 ms, more than 1 % of a 0.3 s case,
    #: so it is done at most this often and at close.
    FSYNC_INTERVAL = 1.0

    def write(self, record: dict) -> None:
        if self._f is None:
            return
        self._f.write(dumps_record(record) + "\n")
        self._f.flush()
        now = time.monotonic()
        if now - self._last_sync >= self.FSYNC_INTERVAL:
            os.fsync(self._f.fileno())
            self._last_sync = now

    def close(self):
        if self._f is not None:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()      # releases the lock
            self._f = None


def _lock(f, path: Path) -> None:
    """Lock the open results file ``f`` for this sweep, or refuse with :class:`SweepError`."""
    try:
        import fcntl
    except ImportError:          # not POSIX: no lock
        return
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SweepError(f"results file {path} is in use by another sweep (it holds the file's "
                         f"lock); wait for that sweep to finish, or use another results file") from None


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


def _backstop_note(limit: float | None) -> str:
    if limit is None:
        return ""
    return (f", or the case ran {kill_grace(limit):g} s past its wall-clock limit of {limit:g} s "
            f"and its worker was ended")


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
        own count, ``distributed.scheduler.allowed-failures``.) Likewise a case run in the
        driver's process (serial) that was started this many times without finishing —
        it killed the driver each time — is recorded as failed (``ProcessDied``) on resume.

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
        The executor broke and cannot be rebuilt (finished cases are saved: resume); the
        results file is in use by another sweep.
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

    writer = _ResultsWriter(path)       # locks the file before it is read
    done: dict[str, dict] = {}
    died: list[dict] = []               # in-process cases that killed the driver
    last: list[dict] = []               # ... once: run after every other case
    try:
        previous, starts = _scan_results(path) if path is not None else ({}, {})
        for case in cases:
            rec = previous.get(case["id"])
            if rec is not None and _canonical(rec.get("params")) != _canonical(case["params"]):
                raise ValueError(
                    f"results file {path} already holds case {case['id']!r} with other parameters "
                    f"({rec.get('params')!r}, now {case['params']!r}); use a new results file "
                    f"for a different sweep")
            n_starts = starts.get(case["id"], 0)
            if n_starts >= max_worker_deaths:
                died.append(_infrastructure_failure(
                    case, "ProcessDied",
                    f"the sweep's process died each of the {n_starts} time(s) it ran case "
                    f"{case['id']!r} in-process (a crash, os._exit or a kill during the case); "
                    f"not run again — use a process pool to isolate it, or retry_failed"))
            elif rec is not None and (rec["status"] == "ok" or not retry_failed):
                done[case["id"]] = rec
            elif n_starts:
                last.append(case)
    except BaseException:
        writer.close()
        raise
    resumed = len(done)

    later = {c["id"] for c in last} | {d["id"] for d in died}
    todo = deque(c for c in cases if c["id"] not in done and c["id"] not in later)
    todo.extend(last)
    quarantine: deque = deque()     # suspects of a broken pool, re-run one at a time
    own_executor = executor is None
    ex = executor if executor is not None else SerialExecutor()
    # A case run in this process can kill it: mark it started first (see the module docstring).
    in_process = isinstance(ex, SerialExecutor) or getattr(ex, "runs_in_process", False)
    driver_pid = os.getpid()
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
        for rec in died:
            record(rec)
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
                if in_process:
                    writer.write({"id": case["id"], "status": "started", "worker": _worker_name(),
                                  "started": _now()})
                try:
                    fut = ex.submit(run_case, job, case["id"], case["params"], wall_clock_limit,
                                    non_finite, driver_pid)
                except KeyboardInterrupt:
                    if in_process:   # the user stopped it: not a crash of the case
                        writer.write({"id": case["id"], "status": "interrupted", "finished": _now()})
                    raise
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
                               f"its allowed failures{_backstop_note(wall_clock_limit)}): {msg}")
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
                            f"job{_backstop_note(wall_clock_limit)}); the pool was rebuilt and "
                            f"the other cases went on"))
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
