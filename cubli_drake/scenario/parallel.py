"""Run independent simulations in parallel: all local cores, or a Dask cluster.

``JobRunner(processes, scheduler)`` is one interface for both, so a sweep that outgrows
one machine changes a flag (``--scheduler tcp://host:8786``), not code:

    with JobRunner(processes=None) as runner:          # every local core
        results = runner.map(simulate_one, jobs, label="tilts")

Local runs use a spawn-context process pool (fork() of a parent running Drake's threads
can deadlock) kept open for the runner's life, so repeated ``map`` calls (a bisection)
pay the worker start-up once.  ``scheduler`` sends the same jobs to a running Dask
distributed scheduler (the optional ``dask[distributed]`` dependency).  ``map`` returns
results in job order and, with ``progress``, draws a bar of the runs done on stderr when
it is a terminal (``cubli_drake.scenario.progress``).
"""

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Callable, List, Optional, Sequence

from .progress import Progress

SCHEDULER_TIMEOUT_S = 10.0


class ParallelError(RuntimeError):
    """The cluster cannot be reached or used; the message names the address."""


class JobRunner:
    """Map a picklable module-level function over jobs on local processes or Dask."""

    def __init__(self, processes: Optional[int] = None, scheduler: Optional[str] = None,
                 progress: bool = False):
        if processes is not None and (not isinstance(processes, int) or processes < 1):
            raise ValueError(f"processes must be a positive integer, got {processes!r}")
        self.scheduler = scheduler
        self.processes = processes or os.cpu_count() or 1
        self.progress = progress
        self._pool = None
        self._client = None

    @property
    def workers(self) -> int:
        """How many jobs run at once (on Dask: the cluster's threads, all workers)."""
        if self._client is not None:
            return max(1, sum(self._client.nthreads().values()))
        return self.processes

    def __enter__(self) -> "JobRunner":
        if self.scheduler:
            self._client = _connect(self.scheduler)
        elif self.processes > 1:
            self._pool = _spawn_pool(self.processes)
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if self._pool is not None:
            # After a failure, queued jobs are dropped rather than run to no purpose.
            self._pool.shutdown(cancel_futures=exc_type is not None)
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def map(self, fn: Callable, jobs: Sequence, label: str = "") -> List:
        """``[fn(j) for j in jobs]``, in parallel, in order; a bar (runs done of the total)
        if ``progress`` and stderr is a terminal."""
        jobs = list(jobs)
        with Progress(len(jobs), label or getattr(fn, "__name__", "jobs"), quiet=not self.progress) as bar:
            return self._map(fn, jobs, bar)

    def _map(self, fn: Callable, jobs: List, bar: Progress) -> List:
        out: List = [None] * len(jobs)
        if self._client is not None:
            from dask.distributed import as_completed as dask_completed

            futures = self._client.map(fn, jobs, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            try:
                for f in dask_completed(futures):
                    out[index[f.key]] = f.result()
                    bar.update()
            except BaseException:
                self._client.cancel(futures)
                raise
            return out
        if self._pool is None or len(jobs) == 1:
            for i, j in enumerate(jobs):
                out[i] = fn(j)
                bar.update()
            return out
        futures = {self._pool.submit(fn, j): i for i, j in enumerate(jobs)}
        try:
            for f in as_completed(futures):
                out[futures[f]] = f.result()
                bar.update()
        except BaseException:
            for f in futures:  # a job failed: the error now, not after the rest have run
                f.cancel()
            raise
        return out


BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _spawn_pool(processes: int) -> ProcessPoolExecutor:
    """A spawn-context pool whose workers all start now, with one BLAS thread each.

    numpy's OpenBLAS threads fight the other workers for the cores (measured: 10-36 %
    more runs per second with one; benchmarks/README.md).  A spawned worker copies the
    environment when it starts, so the variables are set only while the workers start,
    unless the user set them, and this process's own environment is left as it was.
    """
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    for k, v in saved.items():
        if v is None:
            os.environ[k] = "1"
    try:
        pool = ProcessPoolExecutor(max_workers=processes, mp_context=multiprocessing.get_context("spawn"))
        # One task per worker at once makes the pool start every worker now.
        for f in [pool.submit(os.getpid) for _ in range(processes)]:
            f.result()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
    return pool


def _connect(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise ParallelError(
            f"scheduler {address!r}: Dask is not installed; pip install 'cubli-drake[dask]'"
        ) from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise ParallelError(
            f"scheduler {address!r}: could not connect within {SCHEDULER_TIMEOUT_S:.0f} s ({e})"
        ) from None


def run_parallel(fn: Callable, jobs: Sequence, processes: Optional[int] = None,
                 scheduler: Optional[str] = None, progress: bool = False, label: str = "") -> List:
    """One-shot ``JobRunner(...).map(fn, jobs)``."""
    with JobRunner(processes, scheduler, progress) as runner:
        return runner.map(fn, jobs, label)
