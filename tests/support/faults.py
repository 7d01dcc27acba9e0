"""Jobs that fail on purpose, each in one of the ways a sweep must survive (tests and demos).

Light on imports (no pydrake), so process-pool tests that rebuild pools stay fast. Test
support, not part of the shipped package (docs/decisions/reliability.md).
"""

import os
import time
from pathlib import Path

__all__ = ["always_fails", "calls_system_exit", "exits_worker", "exits_worker_once", "faulty",
           "returns_nan", "sleeps"]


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


def faulty(mode: str = "ok", value: int = 0, marker: str = "", seconds: float = 0.0):
    """One job for mixed sweeps: ``mode`` picks the behaviour of this case.

    ``"ok"`` returns ``value`` (after ``seconds``), ``"raise"`` raises ``ValueError``,
    ``"system_exit"`` raises ``SystemExit``, ``"nan"`` returns a NaN, ``"os_exit"`` kills
    the worker, ``"os_exit_once"`` kills it only the first time (``marker`` file).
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
    raise ValueError(f"faulty: unknown mode {mode!r}")
