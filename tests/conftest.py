import multiprocessing
import os
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_sessionfinish(session, exitstatus):
    """Kill worker processes a test left alive, loudly: a stray pool worker blocks interpreter
    exit forever (CPython joins process-pool manager threads at exit), and CI must end."""
    stray = [p for p in multiprocessing.active_children() if p.is_alive()]
    for p in stray:
        p.kill()
    if stray:
        warnings.warn(f"{len(stray)} worker process(es) were still alive at the end of the tests "
                      f"and were killed: {[p.name for p in stray]}")
