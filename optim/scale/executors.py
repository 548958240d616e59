"""Where a sweep's tasks run: in this process, on a local process pool, or on Dask.

A task is one :func:`evaluate_batch` call: a list of movements simulated as one MuJoCo batch
on a worker (pickled in and out; workers need only the installed package and its models).
Every executor offers the same surface (:class:`Executor`): ``submit`` a task and get a
handle, ``wait_any`` for finished tasks, ``lost`` (a worker died under the task),
``restart`` and ``close``. Executors know nothing of the ledger: the driver
(:mod:`optim.scale.sweep`) commits what comes back.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from optim.evaluator import SimEvaluator
from optim.protocol import EvalOutcome, EvalRequest
from wristsim.config import Config

__all__ = ["Executor", "evaluate_batch", "make_executor"]

#: What :meth:`Executor.wait_any` yields per finished task: its handle, its outcomes (None if
#: it failed) and its exception (None if it did not).
Done = tuple[int, Any, BaseException | None]


class Executor(Protocol):
    """The surface every executor offers the sweep's driver.

    Attributes
    ----------
    name : str
        What the summary line says the sweep ran on.
    slots : int
        Tasks that run at once (worker processes or threads).
    restart_loses_all : bool
        Whether :meth:`restart` loses every task in flight (a rebuilt local pool), not only
        the lost one.
    """

    name: str
    slots: int
    restart_loses_all: bool

    def submit(self, cfg: Config, requests: Sequence[EvalRequest], keep_traces: bool) -> int:
        """Queue one :func:`evaluate_batch` task; return its handle."""

    def wait_any(self) -> list[Done]:
        """Block until at least one task is done; return the done ones."""

    def lost(self, exc: BaseException) -> bool:
        """Whether ``exc`` means a worker died under the task (submit it again)."""

    def restart(self) -> None:
        """Recover from a lost worker."""

    def close(self) -> None:
        """Cancel what is in flight and release the workers."""


# -- the worker side ------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _evaluator(cfg: Config, keep_traces: bool) -> SimEvaluator:
    """One evaluator per config on each worker process (its scene is built once)."""
    return SimEvaluator(cfg, keep_traces=keep_traces)


def evaluate_batch(cfg: Config, requests: Sequence[EvalRequest], keep_traces: bool
                   ) -> list[EvalOutcome]:
    """One task: ``requests`` as one MuJoCo batch (runs on a worker; pickled in and out)."""
    return list(_evaluator(cfg, keep_traces).evaluate(requests))


# -- executors ------------------------------------------------------------------------------

class _Inline:
    """No pool: tasks run in the driver when they are collected (``processes=0``)."""

    name = "in-process"
    slots = 1
    restart_loses_all = False

    def __init__(self) -> None:
        self._todo: dict[int, tuple] = {}
        self._n = 0

    def submit(self, *args: Any) -> int:
        self._n += 1
        self._todo[self._n] = args
        return self._n

    def wait_any(self) -> list[Done]:
        h, args = next(iter(self._todo.items()))
        del self._todo[h]
        return [(h, evaluate_batch(*args), None)]

    def lost(self, exc: BaseException) -> bool:
        return False

    def restart(self) -> None:
        pass

    def close(self) -> None:
        pass


class _LocalPool:
    """A ``ProcessPoolExecutor`` of ``n`` spawned processes; rebuilt if a worker dies (which
    breaks the whole pool: every task in flight is lost)."""

    restart_loses_all = True

    def __init__(self, n: int) -> None:
        import multiprocessing

        self.n = self.slots = n
        self.name = f"local pool of {n} processes"
        self._ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(n, mp_context=self._ctx)
        self._futures: dict[Any, int] = {}
        self._n = 0

    def submit(self, *args: Any) -> int:
        self._n += 1
        self._futures[self._pool.submit(evaluate_batch, *args)] = self._n
        return self._n

    def wait_any(self) -> list[Done]:
        done, _ = futures_wait(list(self._futures), return_when=FIRST_COMPLETED)
        out = []
        for f in done:
            h = self._futures.pop(f)
            exc = f.exception()
            out.append((h, None if exc else f.result(), exc))
        return out

    def lost(self, exc: BaseException) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._futures.clear()
        self._pool = ProcessPoolExecutor(self.n, mp_context=self._ctx)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _Dask:
    """Tasks on a Dask cluster: a ``LocalCluster`` on 127.0.0.1, or an existing scheduler.

    Dask itself resubmits the tasks of a worker that dies; a task that keeps killing workers
    ends as ``KilledWorker``, which is treated as lost (resubmitted once more by the driver).
    """

    restart_loses_all = False

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        import logging

        from distributed import Client, LocalCluster

        self.cluster = None
        if scheduler is None:
            # everything (scheduler, nannies, workers) on the loopback interface, no dashboard
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                        processes=True, host="127.0.0.1",
                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.name = (f"Dask LocalCluster of {workers} workers at "
                         f"{self.cluster.scheduler_address}")
        else:
            self.client = Client(scheduler)
            n = len(self.client.scheduler_info()["workers"])
            self.name = f"Dask scheduler {scheduler} ({n} workers)"
        info = self.client.scheduler_info()["workers"].values()
        self.slots = max(1, sum(int(w.get("nthreads", 1)) for w in info))
        self._futures: dict[Any, int] = {}
        self._n = 0

    def submit(self, *args: Any) -> int:
        self._n += 1
        f = self.client.submit(evaluate_batch, *args, pure=False)
        self._futures[f] = self._n
        return self._n

    def wait_any(self) -> list[Done]:
        from distributed import wait

        done, _ = wait(list(self._futures), return_when="FIRST_COMPLETED")
        out = []
        for f in done:
            h = self._futures.pop(f)
            try:
                out.append((h, f.result(), None))
            except Exception as exc:
                out.append((h, None, exc))
        return out

    def lost(self, exc: BaseException) -> bool:
        from distributed.scheduler import KilledWorker

        return isinstance(exc, KilledWorker)

    def restart(self) -> None:
        pass

    def close(self) -> None:
        for f in self._futures:
            f.cancel()
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(processes: int | None, workers: int | None, scheduler: str | None
                  ) -> Executor:
    """Where tasks run: a Dask cluster (``workers`` or ``scheduler``), in this process
    (``processes == 0``) or a local pool of ``processes`` (default: the machine's cores).

    Parameters
    ----------
    processes : int, optional
        Local process pool size; 0 runs every task in this process.
    workers : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded workers on 127.0.0.1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``).
    """
    if scheduler is not None or workers is not None:
        return _Dask(workers, scheduler)
    if processes == 0:
        return _Inline()
    return _LocalPool(processes or os.cpu_count() or 1)
