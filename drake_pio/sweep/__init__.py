"""Parameter sweeps on any ``concurrent.futures`` executor, from one process to a dask cluster.

See :mod:`drake_pio.sweep.core` for the contract (plain-data cases, module-level jobs, the
guard, resumable JSON-lines results, broken-pool recovery) and
:mod:`drake_pio.sweep.executors` for the executors.  The engine knows nothing of scenarios:
sweeps over scenario files are :mod:`drake_pio.scenarios.sweeps`, and ``drake-pio sweep`` is
:mod:`drake_pio.sweep_cli`.

Examples
--------
>>> from drake_pio.sweep import sweep, local_process_pool
>>> from mypackage.jobs import closed_loop      # a module-level job(**params) -> plain data
>>> cases = [{"id": f"pole={p}", "pole": p, "duration": 1.0} for p in (1.0, 2.0)]
>>> result = sweep(closed_loop, cases, results="out/loop.jsonl", progress=False)   # doctest: +SKIP
>>> with local_process_pool(2) as pool:                                         # doctest: +SKIP
...     result = sweep(closed_loop, cases, executor=pool, results="out/loop2.jsonl")
"""

import sys as _sys
import types as _types

from .core import (CaseTimeout, ResultsFileWarning, SweepError, SweepResult, load_results,
                   run_case, sweep, validate_cases)
from .executors import (DaskExecutor, SerialExecutor, dask_executor, local_process_pool,
                        rebuild_executor)

__all__ = ["CaseTimeout", "DaskExecutor", "ResultsFileWarning", "SerialExecutor", "SweepError",
           "SweepResult", "dask_executor", "load_results", "local_process_pool",
           "rebuild_executor", "run_case", "sweep", "validate_cases"]


class _CallableModule(_types.ModuleType):
    """``drake_pio.sweep(job, cases, ...)`` (the documented entry point) calls :func:`sweep`,
    whichever way the package was imported (``import drake_pio.sweep`` binds the module)."""

    def __call__(self, *args, **kwargs):
        return sweep(*args, **kwargs)


_sys.modules[__name__].__class__ = _CallableModule
