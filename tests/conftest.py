import multiprocessing
import os
import sys
import warnings
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

# Test support (the toy loop, the fault jobs) lives outside the shipped package, in
# tests/support (docs/decisions/reliability.md). Put it on this process's path and on the
# PYTHONPATH that spawned pool workers, dask workers and CLI subprocesses inherit, then
# register the toy's scenario kind "sweep_toy" here, in the tests, not in the library.
SUPPORT = str(Path(__file__).resolve().parent / "support")
if SUPPORT not in sys.path:
    sys.path.insert(0, SUPPORT)
_paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
if SUPPORT not in _paths:
    os.environ["PYTHONPATH"] = os.pathsep.join([SUPPORT] + _paths)

import toy  # noqa: E402,F401 - registers the scenario kind "sweep_toy"


def pytest_sessionfinish(session, exitstatus):
    """Kill worker processes a test left alive, loudly: a stray pool worker blocks interpreter
    exit forever (CPython joins process-pool manager threads at exit), and CI must end."""
    stray = [p for p in multiprocessing.active_children() if p.is_alive()]
    for p in stray:
        p.kill()
    if stray:
        warnings.warn(f"{len(stray)} worker process(es) were still alive at the end of the tests "
                      f"and were killed: {[p.name for p in stray]}")
