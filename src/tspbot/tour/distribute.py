"""Solve several tours at once: on local worker processes, or on a Dask cluster.

Each pen of a drawing is its own tour, so the pens are independent work. :func:`solve_tours` hands
them to workers and gives the results back in job order. The solver is deterministic for a kick
budget (``max_kicks``) and a seed, whatever the number of threads, so a parallel or distributed run
gives exactly the tours of the serial one (tested); with a time budget each tour gets its own share,
now spent at the same time.

Workers are processes, not threads: the solver's compiled kernels run their own thread pool, which
may not be entered from several Python threads at once. Local workers split the cores between them.
Dask (``pip install "tspbot[dask]"``) runs the same function on a local cluster (``"local"``) or on
the cluster behind a scheduler address (``"tcp://host:8786"``); its workers need tspbot installed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from tspbot.errors import ParameterError, TspBotError

__all__ = ["TourBatch", "TourJob", "solve_tours"]

#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class TourJob:
    """One tour to solve: points (N, 2) and the arguments of :func:`tspbot.tour.solve_tour`."""

    points: np.ndarray
    time_limit: float | None = None
    max_kicks: int | None = None
    seed: int = 0
    closed: bool = True


def _solve(job: TourJob) -> tuple[np.ndarray, float]:
    from tspbot.tour import solve_tour

    t0 = time.perf_counter()
    res = solve_tour(job.points, time_limit=job.time_limit, max_kicks=job.max_kicks, seed=job.seed,
                     closed=job.closed)
    return np.asarray(res.order), time.perf_counter() - t0


def _init_worker(threads: int) -> None:
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


@contextlib.contextmanager
def _main_not_rerun() -> Iterator[None]:
    """Start spawned workers without running the caller's main script again in each of them.

    Spawned children re-import ``__main__`` (by path or module name) before they run a task; a
    user's script that calls :func:`tspbot.pipeline.art` at top level, without the ``if __name__ ==
    "__main__"`` guard, would then run again in every worker and fail. The workers need nothing
    from it (their function lives in this module), so its path and name are hidden while they start.
    """
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if main is not None and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        yield
    finally:
        if main is not None:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)


def _dask_client(scheduler: str, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ParameterError(f"--scheduler {scheduler} needs Dask: pip install \"tspbot[dask]\"") from None
    try:
        if scheduler == "local":
            with _main_not_rerun():
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
            return Client(cluster), cluster
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
    except (OSError, TimeoutError) as exc:
        raise TspBotError(f"cannot reach the Dask scheduler at {scheduler}: {exc}; start one with "
                          "`dask scheduler` (and `dask worker ADDRESS` on each machine)") from None


class TourBatch:
    """Tours being solved: submitted when made, results in job order by :meth:`result`.

    Use as a context manager (or call :meth:`close`): it shuts its workers down.
    """

    def __init__(self, jobs: Sequence[TourJob], *, workers: int | None = None,
                 scheduler: str | None = None) -> None:
        self.jobs = list(jobs)
        cores = os.cpu_count() or 1
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ParameterError(f"workers must be a whole number >= 1, got {workers!r}")
        n = workers if workers is not None else max(1, min(len(self.jobs), cores))
        self._client = self._cluster = self._pool = None
        self._futures: list = []
        if scheduler is not None:
            self._client, self._cluster = _dask_client(scheduler, n)
            self._futures = self._client.map(_solve, self.jobs, pure=False)
        elif n > 1 and len(self.jobs) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            # spawn, not fork: the parent may already run the compiled kernels' OpenMP thread pool, and
            # GNU OpenMP does not survive a fork
            self._pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                             initializer=_init_worker, initargs=(max(1, cores // n),))
            with _main_not_rerun():  # the workers start as the jobs are submitted
                self._futures = [self._pool.submit(_solve, job) for job in self.jobs]

    def result(self, i: int) -> tuple[np.ndarray, float]:
        """``(order, seconds)`` of job ``i`` (solved here and now without workers)."""
        if not self._futures:
            return _solve(self.jobs[i])
        return self._futures[i].result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._pool = self._client = self._cluster = None

    def __enter__(self) -> TourBatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def solve_tours(jobs: Sequence[TourJob], *, workers: int | None = None,
                scheduler: str | None = None) -> list[tuple[np.ndarray, float]]:
    """Solve ``jobs`` and return ``(order, seconds)`` for each, in job order.

    Parameters
    ----------
    jobs : sequence of TourJob
    workers : int, optional
        Local worker processes (default: one per job, at most one per core); 1 solves the jobs one
        after the other in this process.
    scheduler : str, optional
        ``"local"`` (a Dask cluster of ``workers`` processes on this machine) or a Dask scheduler's
        address, e.g. ``"tcp://10.0.0.5:8786"``.

    Raises
    ------
    ParameterError
        A bad worker count, or Dask missing for ``scheduler``.
    TspBotError
        The scheduler cannot be reached.
    """
    with TourBatch(jobs, workers=workers, scheduler=scheduler) as batch:
        return [batch.result(i) for i in range(len(batch.jobs))]
