"""Jobs that fail on purpose, each in one of the ways a sweep must survive (tests and demos),
and one that holds a pool worker until its siblings are up (:func:`wait_for_workers`).

Light on imports (no pydrake), so process-pool tests that rebuild pools stay fast. Test
support, not part of the shipped package (docs/decisions/reliability.md).
"""

import os
import signal
import time
from pathlib import Path

__all__ = ["CustomBaseException", "always_fails", "busy_loop", "calls_system_exit", "exits_worker",
           "exits_worker_once", "faulty", "ignores_alarm", "returns_nan", "segfaults", "sleeps",
           "wait_for_workers"]


class CustomBaseException(BaseException):
    """A job's own ``BaseException`` subclass (not an ``Exception``)."""


def always_fails(message: str = "this case fails on purpose") -> None:
    """Raise ``ValueError(message)``."""
    raise ValueError(message)


def calls_system_exit(code: int = 1) -> None:
    """Raise ``SystemExit`` as a failing ``DRAKE_DEMAND`` does."""
    raise SystemExit(code)


def returns_nan(value: float = 1.0) -> dict:
    """Return a result with a NaN in it."""
    return {"ok": value, "bad": [0.0, float("nan")]}


def sleeps(seconds: float = 0.1, value: int = 0) -> int:
    """Sleep, then return ``value`` (for interruption and time-limit tests)."""
    time.sleep(seconds)
    return value


def wait_for_workers(directory: str, parties: int, timeout: float = 120.0) -> int:
    """Mark this process in ``directory`` and wait until ``parties`` processes have; its pid.

    Submitted ``parties`` times to a pool of ``parties`` workers, the jobs return only once
    every worker runs one (a worker that waits cannot take a second job).

    Raises
    ------
    TimeoutError
        Fewer than ``parties`` processes arrived within ``timeout`` seconds.
    """
    path = Path(directory)
    path.mkdir(parents=True, exist_ok=True)
    (path / str(os.getpid())).touch()
    deadline = time.monotonic() + timeout
    while len(list(path.iterdir())) < parties:
        if time.monotonic() > deadline:
            raise TimeoutError(f"wait_for_workers: {len(list(path.iterdir()))} of {parties} "
                               f"processes arrived within {timeout} s")
        time.sleep(0.01)
    return os.getpid()


def exits_worker(code: int = 3) -> None:
    """Kill the worker process at once (``os._exit``): a stand-in for a segfault."""
    os._exit(code)


def exits_worker_once(marker: str, value: int = 0) -> int:
    """Kill the worker the first time (creating ``marker``), return ``value`` when re-run.

    Models a transient worker death; the job is idempotent, as dask's re-runs require.
    """
    path = Path(marker)
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(str(os.getpid()))
        os._exit(4)
    return value


def segfaults() -> None:
    """Kill this process with SIGSEGV, as a crash in C++ (Drake's integrators on NaN) does."""
    os.kill(os.getpid(), signal.SIGSEGV)
    time.sleep(10)


def busy_loop(seconds: float = 1e9) -> int:
    """Spin in Python (no sleep, no I/O) for ``seconds``."""
    end = time.perf_counter() + seconds
    n = 0
    while time.perf_counter() < end:
        n += 1
    return n


def ignores_alarm(seconds: float = 1e9) -> None:
    """Ignore ``SIGALRM`` and wait: stands in for C++ code that never returns to Python
    (``AdvanceTo(t, interruptible=False)``), which no Python-level interrupt reaches."""
    signal.signal(signal.SIGALRM, signal.SIG_IGN)
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        time.sleep(0.05)


def faulty(mode: str = "ok", value: int = 0, marker: str = "", seconds: float = 0.0):
    """One job for mixed sweeps: ``mode`` picks the behaviour of this case.

    ``"ok"`` returns ``value`` (after ``seconds``), ``"raise"`` raises ``ValueError``,
    ``"system_exit"`` raises ``SystemExit``, ``"nan"`` returns a NaN, ``"os_exit"`` kills
    the worker, ``"os_exit_once"`` kills it only the first time (``marker`` file),
    ``"segfault"`` kills it with SIGSEGV, ``"base_exception"`` raises
    :class:`CustomBaseException`, ``"generator_exit"`` raises ``GeneratorExit``.
    """
    if seconds:
        time.sleep(seconds)
    if mode == "ok":
        return value
    if mode == "raise":
        always_fails(f"case with value {value} fails on purpose")
    if mode == "system_exit":
        calls_system_exit(3)
    if mode == "nan":
        return returns_nan(value)
    if mode == "os_exit":
        exits_worker()
    if mode == "os_exit_once":
        return exits_worker_once(marker, value)
    if mode == "segfault":
        segfaults()
    if mode == "base_exception":
        raise CustomBaseException(f"case with value {value} raises a BaseException")
    if mode == "generator_exit":
        raise GeneratorExit(f"case with value {value} raises GeneratorExit")
    raise ValueError(f"faulty: unknown mode {mode!r}")
