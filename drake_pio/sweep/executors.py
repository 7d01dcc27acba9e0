"""Executors for :func:`drake_pio.sweep.sweep`: serial, a spawn-based local process pool, dask.

Every one is a :class:`concurrent.futures.Executor`, so any other executor works too.

- :class:`SerialExecutor` runs each case in the calling process when it is submitted.
- :func:`local_process_pool` is a :class:`~concurrent.futures.ProcessPoolExecutor` on the
  **spawn** start method: pydrake starts threads, and forking a threaded process is unsafe.
  Workers get ``OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=1`` unless already set,
  so two processes on two cores do not fight over BLAS threads, and are marked as sweep
  workers (:func:`in_sweep_worker`), so that work nested in a case runs serially there
  instead of starting a pool per worker. Each worker watches its parent (the sweep driver)
  and exits when the driver is gone: a driver killed with ``kill -9`` leaves no worker behind
  to pick up queued cases (docs/decisions/reliability.md).
- :func:`dask_executor` is dask.distributed's ``client.get_executor(pure=False)`` on a
  scheduler you name, or on a :class:`distributed.LocalCluster` bound to ``127.0.0.1`` only
  (no dashboard), one single-threaded worker process per core. It needs the optional
  ``dask`` extra (``pip install 'drake_pio[dask]'``). Shutting the executor down closes the
  client and the cluster it started.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
import time

__all__ = ["DaskExecutor", "SerialExecutor", "dask_executor", "in_sweep_worker",
           "local_process_pool", "rebuild_executor"]

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The BLAS thread-count variables; a worker sets each to 1 unless the user set it."""
SWEEP_WORKER_VAR = "DRAKE_PIO_SWEEP_WORKER"
"""Environment variable set to ``"1"`` in every :func:`local_process_pool` worker."""


def in_sweep_worker() -> bool:
    """True in a worker process of :func:`local_process_pool` (nested work should run serially)."""
    return os.environ.get(SWEEP_WORKER_VAR) == "1"


class SerialExecutor(cf.Executor):
    """Run each submitted call at once in this process and return a completed future.

    ``KeyboardInterrupt`` propagates (it is the user stopping the sweep, not a case failing).
    """

    _max_workers = 1

    def __init__(self):
        self._shutdown = False

    def submit(self, fn, /, *args, **kwargs):
        if self._shutdown:
            raise RuntimeError("cannot submit to a SerialExecutor after shutdown")
        future: cf.Future = cf.Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as e:  # noqa: BLE001 - delivered through the future
            future.set_exception(e)
        return future

    def shutdown(self, wait=True, *, cancel_futures=False):
        self._shutdown = True


def _limit_blas_threads() -> None:
    """Worker initializer: one BLAS thread, and the sweep-worker mark."""
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")
    os.environ[SWEEP_WORKER_VAR] = "1"


#: Seconds between a worker's checks that its parent (the driver) is alive.
PARENT_POLL_INTERVAL = 0.25


def watch_parent(parent_pid: int, interval: float = PARENT_POLL_INTERVAL) -> threading.Thread:
    """Start a daemon thread that ends this process (``os._exit``) once ``parent_pid`` is no
    longer its parent: the driver died (``kill -9``, a crash) and this worker was re-parented.

    A poll of ``os.getppid()`` rather than Linux's ``PR_SET_PDEATHSIG``, which fires when the
    *thread* that spawned the worker ends — a process pool may spawn from a helper thread.
    """
    def watch():
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(1)

    thread = threading.Thread(target=watch, name="drake_pio-watch-parent", daemon=True)
    thread.start()
    return thread


def _init_pool_worker(parent_pid: int) -> None:
    _limit_blas_threads()
    watch_parent(parent_pid)


class LocalProcessPool(cf.ProcessPoolExecutor):
    """A spawn-context process pool that :func:`rebuild_executor` knows how to rebuild; its
    workers exit when the process that made the pool dies (:func:`watch_parent`)."""

    def __init__(self, workers: int):
        self.workers = workers
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                         initializer=_init_pool_worker, initargs=(os.getpid(),))

    def rebuild(self) -> "LocalProcessPool":
        return LocalProcessPool(self.workers)


def local_process_pool(workers: int | None = None) -> LocalProcessPool:
    """A process pool of ``workers`` processes (default: the number of cores), spawn context.

    Raises
    ------
    TypeError, ValueError
        ``workers`` not a positive integer.
    """
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise TypeError(f"workers must be a positive integer, got {type(workers).__name__} {workers!r}")
    if workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers}")
    return LocalProcessPool(workers)


def rebuild_executor(executor: cf.Executor) -> cf.Executor | None:
    """A fresh executor like a broken one, or ``None`` when there is no way to make one.

    Knows :class:`LocalProcessPool` and plain :class:`~concurrent.futures.ProcessPoolExecutor`
    (rebuilt from its worker count and multiprocessing context).
    """
    if hasattr(executor, "rebuild"):
        return executor.rebuild()
    if isinstance(executor, cf.ProcessPoolExecutor):
        return cf.ProcessPoolExecutor(
            max_workers=getattr(executor, "_max_workers", None),
            mp_context=getattr(executor, "_mp_context", None),
            initializer=getattr(executor, "_initializer", None),
            initargs=getattr(executor, "_initargs", ()))
    return None


def discard_broken_executor(executor: cf.Executor) -> None:
    """Shut a broken process pool down without waiting, and kill the workers it left alive.

    CPython's pool marks itself broken in a manager thread that terminates the workers it
    knows, then joins them; a worker spawned by a ``submit`` racing with the break is not
    terminated and waits on the call queue forever, so that join — and interpreter exit,
    which joins the manager thread — hangs (seen in CI after the broken-pool test).
    """
    executor.shutdown(wait=False, cancel_futures=True)
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        if process.is_alive():
            process.kill()


def _import_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError as e:
        raise ImportError("dask_executor needs dask.distributed, the optional 'dask' extra of "
                          "drake_pio: pip install 'drake_pio[dask]' (or 'dask[distributed]')") from e
    return distributed


class DaskExecutor(cf.Executor):
    """``client.get_executor(pure=False)`` that also closes the client and cluster it owns.

    Attributes
    ----------
    client : distributed.Client
    cluster : distributed.LocalCluster or None
        The local cluster started for this executor (``None`` with a scheduler address).
    max_in_flight : int
        How many cases :func:`~drake_pio.sweep.sweep` keeps submitted: all of them (the
        scheduler queues tasks, spreads them over workers that join later, and re-runs the
        tasks of a worker that dies).
    """

    max_in_flight = 10 ** 9

    def __init__(self, client, cluster=None):
        self.client = client
        self.cluster = cluster
        self._executor = client.get_executor(pure=False)

    def submit(self, fn, /, *args, **kwargs):
        return self._executor.submit(fn, *args, **kwargs)

    def worker_pids(self) -> dict[str, int]:
        """``{worker address: pid}`` (to show that a killed worker does not lose the sweep)."""
        return self.client.run(os.getpid)

    def shutdown(self, wait=True, *, cancel_futures=False):
        try:
            self._executor.shutdown(wait=wait)
        finally:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def dask_executor(scheduler_address: str | None = None, local_workers: int | None = None,
                  *, timeout: float = 60.0) -> DaskExecutor:
    """A dask.distributed executor: on ``scheduler_address``, or on a new local cluster.

    Parameters
    ----------
    scheduler_address : str, optional
        ``tcp://host:port`` of a running scheduler (e.g. ``dask scheduler`` on a cluster;
        start its workers with ``--nthreads 1``). Mutually exclusive with ``local_workers``.
    local_workers : int, optional
        Start a :class:`distributed.LocalCluster` of this many single-threaded worker
        processes bound to ``127.0.0.1`` (default: the number of cores).
    timeout : float
        Seconds to wait for the scheduler / the workers.

    Raises
    ------
    ImportError
        dask.distributed is not installed (names the ``dask`` extra).
    ValueError
        Both a scheduler address and local workers given; ``local_workers`` < 1.
    """
    if scheduler_address and local_workers is not None:
        raise ValueError("dask_executor: give a scheduler_address or local_workers, not both "
                         f"(got {scheduler_address!r} and {local_workers!r})")
    distributed = _import_distributed()
    if scheduler_address:
        client = distributed.Client(scheduler_address, timeout=timeout)
        return DaskExecutor(client)
    workers = (os.cpu_count() or 1) if local_workers is None else local_workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"local_workers must be a positive integer, got {workers!r}")
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                       silence_logs=40)
    try:
        client = distributed.Client(cluster, timeout=timeout)
        client.wait_for_workers(workers, timeout=timeout)
    except BaseException:
        cluster.close()
        raise
    return DaskExecutor(client, cluster)
