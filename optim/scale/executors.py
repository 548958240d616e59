"""Where a sweep's tasks run: in this process, on a local process pool, or on Dask.

A task is one :func:`evaluate_batch` call: a list of movements simulated as one MuJoCo batch
on a worker (pickled in and out; workers need only the installed package and its models).
Every executor offers the same surface (:class:`Executor`): ``submit`` a task and get a
handle, ``wait_any`` for finished tasks, ``lost`` (a worker died under the task),
``restart`` and ``close``. Executors know nothing of the ledger: the driver
(:mod:`optim.scale.sweep`) commits what comes back.

A local pool's workers die with the driver (:func:`wristsim.children.die_with_parent`: a
SIGKILLed sweep leaves no worker computing for nobody) and ignore SIGINT (Ctrl-C reaches the
driver, which stops them: ``close(abort=True)``). An existing Dask scheduler is checked
before anything is written (:func:`check_scheduler`): an address that is not
``tcp://HOST:PORT`` (or ``tls://``), or one where nothing answers within
:data:`CONNECT_TIMEOUT_S`, is an input error (:class:`SchedulerError`).
"""

from __future__ import annotations

import functools
import os
import signal
import socket
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Protocol
from urllib.parse import urlsplit

from optim.evaluator import SimEvaluator
from optim.protocol import EvalOutcome, EvalRequest
from wristsim.children import die_with_parent
from wristsim.config import Config
from wristsim.errors import InputError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "Executor",
    "SchedulerError",
    "check_scheduler",
    "evaluate_batch",
    "executor_for",
    "make_executor",
    "parse_scheduler",
]

#: Seconds to wait for an existing Dask scheduler to answer [s].
CONNECT_TIMEOUT_S = 5.0


class SchedulerError(InputError):
    """A ``--scheduler`` address that is malformed or where no scheduler answers."""


def parse_scheduler(address: str) -> tuple[str, int]:
    """``(host, port)`` of a Dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``).

    Raises
    ------
    SchedulerError
        Any other form (no scheme, another scheme, no host, no port or one out of range).
    """
    bad = SchedulerError(f"--scheduler {address}: expected tcp://HOST:PORT (or tls://), "
                         "e.g. tcp://127.0.0.1:8786")
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        raise bad from None
    if (parts.scheme not in ("tcp", "tls") or not parts.hostname or port is None or port < 1
            or parts.path not in ("", "/") or parts.query or parts.fragment):
        raise bad
    return parts.hostname, port


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse a scheduler address before any work: malformed (:func:`parse_scheduler`), or
    nothing accepting TCP connections there within ``timeout_s`` [s]."""
    host, port = parse_scheduler(address)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = (f"no answer within {timeout_s:g} s" if isinstance(exc, TimeoutError)
                  else exc.strerror or str(exc))
        raise SchedulerError(f"--scheduler {address}: no Dask scheduler reachable there "
                             f"({reason})") from None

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

    def close(self, abort: bool = False) -> None:
        """Cancel what is in flight and release the workers (``abort``: at once, without
        waiting for running tasks, e.g. on Ctrl-C)."""


# -- the worker side ------------------------------------------------------------------------

def _worker_init(parent_pid: int) -> None:
    """A local pool worker: dies with the driver, leaves Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)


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

    def close(self, abort: bool = False) -> None:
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
        self._pool = self._new_pool()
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

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.n, mp_context=self._ctx, initializer=_worker_init,
                                   initargs=(os.getpid(),))

    def restart(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._futures.clear()
        self._pool = self._new_pool()

    def close(self, abort: bool = False) -> None:
        if abort:
            # the pool's own shutdown waits for the running tasks: stop the workers instead
            procs = getattr(self._pool, "_processes", None) or {}
            for p in list(procs.values()):
                p.terminate()
        self._pool.shutdown(wait=not abort, cancel_futures=True)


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
            check_scheduler(scheduler)
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except Exception as exc:    # refused, timed out, or not Dask's protocol
                raise SchedulerError(f"--scheduler {scheduler}: no Dask scheduler answered "
                                     f"there within {CONNECT_TIMEOUT_S:g} s "
                                     f"({type(exc).__name__}: {exc})"[:300]) from None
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

    def close(self, abort: bool = False) -> None:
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


@contextmanager
def executor_for(executor: Executor | None, processes: int | None, workers: int | None,
                 scheduler: str | None) -> Iterator[Executor]:
    """``executor`` as given (its caller closes it), or one made by :func:`make_executor`
    and closed on leaving: at once (``abort``) if the block raised, Ctrl-C included."""
    if executor is not None:
        yield executor
        return
    ex = make_executor(processes, workers, scheduler)
    try:
        yield ex
    except BaseException:
        ex.close(abort=True)
        raise
    ex.close()
