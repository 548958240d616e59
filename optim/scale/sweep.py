"""Sweeps: many subjects x seeds x modes x criteria x optimizers, batched, on many processes.

A sweep is a grid of runs (:class:`optim.runner.Run`) in one ledger (``DIR/ledger.sqlite``):
for every population, subject, optimizer seed, mode, criterion and optimizer of its
:class:`SweepSpec`, one run. The ``fixed`` benchmark and the ``unconstrained`` search do not
depend on the criterion, so they run once per subject and seed (recorded under the first
criterion; the report judges every movement under every criterion anyway).

Execution. The runs are split into lock-step groups (:class:`optim.runner.Lockstep`) of
``group_runs`` runs. Each group's next generation (the movements of all its runs) is one task:
one :func:`wristsim.sim.movements.run_movements` batch on a worker. The driver (this process) holds
every optimizer; when a task's outcomes come back it commits each movement to the ledger, closes
the group's generation (tell, checkpoint) and only then asks for and submits the group's
next generation. Groups are independent, so the workers stay busy while the driver commits.
Workers are a local process pool (default), a Dask ``LocalCluster`` bound to 127.0.0.1
(``workers``), or an existing Dask scheduler (``scheduler``); workers need only the installed
package and its models.

Durability. Every movement is committed before its group's next generation is asked for; a
run's noise seeds are ``(run seed, generation, individual)``. A driver killed at any moment
resumes (``resume=True``) from the ledger: the sweep's runs and their spec are in it, runs not
yet created are created, each run resumes from its last checkpoint and re-asks only what the
ledger lacks (:mod:`optim.runner`). A worker lost mid-task (process killed) loses only that
uncommitted task, which is submitted again: no evaluation is lost or duplicated.

Outputs: ``DIR/ledger.sqlite`` and ``DIR/evaluations.parquet`` (one row per movement, columns
:data:`PARQUET_COLUMNS`), written whole at the end of every completed sweep (through a
temporary file, so never half-written).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import tomllib
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.optimizers import OPTIMIZER_MODES, expand_optimizers, factory
from optim.protocol import EvalOutcome, EvalRequest
from optim.repair import check_box_has_passive
from optim.runner import Lockstep, Run, subject_record
from wristsim.config import CRITERIA, MODES, Config
from wristsim.errors import InputError
from wristsim.sim.subjects import known_populations, sample_subjects

__all__ = ["PARQUET_COLUMNS", "PARQUET_NAME", "SweepError", "SweepResult", "SweepSpec",
           "evaluate_batch", "export_parquet", "make_executor", "open_sweep", "run_sweep",
           "sweep_runs"]

PARQUET_NAME = "evaluations.parquet"

#: Columns of ``evaluations.parquet`` (gains in Nms/rad and Nm/rad, tau_rms in Nm, T_total
#: in s, margin in the criterion's units, null for an unstable imposed-motion loop).
PARQUET_COLUMNS = ("run", "population", "subject", "seed", "mode", "criterion", "optimizer",
                   "generation", "individual", "B", "K", "passive", "margin", "tau_rms",
                   "T_total", "unstable", "completed", "reason")

_SWEEP_SCHEMA = """
CREATE TABLE IF NOT EXISTS sweep_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sweep_runs (
    run_id INTEGER PRIMARY KEY REFERENCES runs(id), population TEXT NOT NULL,
    subject INTEGER NOT NULL, seed INTEGER NOT NULL, mode TEXT NOT NULL,
    criterion TEXT NOT NULL, optimizer TEXT NOT NULL,
    UNIQUE (population, subject, seed, mode, criterion, optimizer));
"""

#: Runs created per ledger transaction (all or none of them survive a kill).
_CREATE_CHUNK = 64


class SweepError(InputError):
    """A sweep spec or a resume request that cannot be honoured."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs (the grid of runs); execution options are not part of it.

    Attributes
    ----------
    subjects : int
        Subjects per population: ``sample_subjects(default_rng(subject_seed), subjects,
        population)``, the subjects ``compare --subjects`` with the same count and seed draws
        (the draw is field by field, so a sweep's first 3 subjects are not those of a
        3-subject draw).
    populations : tuple of str
    subject_seed : int
    seeds : int
        Optimizer (and noise) seeds per subject: ``optim.seed + k`` for ``k < seeds``.
    modes, criteria, optimizers : tuple of str
    generations, pop : int
        Generations and individuals per generation of every optimization.
    group_runs : int
        Runs per lock-step group (one MuJoCo batch per group and generation).
    traces : {"stages", "all", "none"}
        Which movements' time series the ledger keeps: ``stages`` = the first and last
        generation of every run (Table I's stages, Fig. 5), ``all``, or none.
    """

    subjects: int = 4
    populations: tuple[str, ...] = ("healthy",)
    subject_seed: int = 1
    seeds: int = 1
    modes: tuple[str, ...] = ("fixed", "unconstrained", "constrained")
    criteria: tuple[str, ...] = ("sampled",)
    optimizers: tuple[str, ...] = ("nsga2",)
    generations: int = 10
    pop: int = 5
    group_runs: int = 16
    traces: str = "stages"

    def __post_init__(self) -> None:
        for name in ("populations", "modes", "criteria", "optimizers"):
            v = getattr(self, name)
            object.__setattr__(self, name, (v,) if isinstance(v, str) else tuple(v))
        for name in ("subjects", "seeds", "generations", "pop", "group_runs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise SweepError(f"sweep {name} must be an integer >= 1, got {v!r}")
        if not isinstance(self.subject_seed, int) or self.subject_seed < 0:
            raise SweepError(f"sweep subject_seed must be an integer >= 0, got "
                             f"{self.subject_seed!r}")
        known = known_populations()
        for name, values, allowed in (("population", self.populations, known),
                                      ("mode", self.modes, MODES),
                                      ("criterion", self.criteria, CRITERIA)):
            if not values:
                raise SweepError(f"sweep needs at least one {name}")
            for v in values:
                if v not in allowed:
                    raise SweepError(f"unknown {name} {v!r}; known: {', '.join(allowed)}")
        try:
            object.__setattr__(self, "optimizers", expand_optimizers(self.optimizers))
        except ValueError as exc:
            raise SweepError(str(exc)) from None
        if not self.optimizers:
            raise SweepError("sweep needs at least one optimizer")
        if self.traces not in ("stages", "all", "none"):
            raise SweepError(f"sweep traces must be stages, all or none, got {self.traces!r}")

    @classmethod
    def from_toml(cls, path: str | Path, **overrides: Any) -> SweepSpec:
        """A spec from a TOML file (keys = the field names), ``overrides`` on top."""
        try:
            raw = tomllib.loads(Path(path).read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise SweepError(f"--spec {path}: {exc}") from None
        raw = raw.get("sweep", raw)
        if "population" in raw:
            raw["populations"] = raw.pop("population")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(raw) - names)
        if unknown:
            raise SweepError(f"--spec {path}: unknown keys {unknown}; known: {sorted(names)}")
        raw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**raw)

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    def run_keys(self, base_seed: int) -> list[tuple[str, int, int, str, str, str]]:
        """``(population, subject, seed, mode, criterion, optimizer)`` of every run, in order."""
        keys = []
        # subject-major: the runs of subject 0 of every population come first, so that a
        # sweep stopped early has whole subjects of every population
        for subj in range(self.subjects):
            for pop in self.populations:
                for k in range(self.seeds):
                    seed = base_seed + k
                    for opt in self.optimizers:
                        for mode in self.modes:
                            if mode not in OPTIMIZER_MODES[opt]:
                                continue
                            if mode == "fixed" and opt != self.optimizers[0]:
                                continue    # one benchmark per subject and seed
                            once = mode in ("fixed", "unconstrained")
                            for crit in self.criteria[:1] if once else self.criteria:
                                keys.append((pop, subj, seed, mode, crit,
                                             "fixed" if mode == "fixed" else opt))
        return keys

    def config(self, cfg: Config) -> Config:
        """``cfg`` with the spec's generations and population size."""
        return cfg.with_overrides({"optim.generations": self.generations,
                                   "optim.pop_size": self.pop})

    def check(self, cfg: Config) -> None:
        """Refuse a spec whose constrained runs would have no passive gains in the box."""
        if any(m == "constrained" for m in self.modes):
            for crit in self.criteria:
                check_box_has_passive(cfg, crit)


# -- the worker side ------------------------------------------------------------------------

_EVALUATORS: dict[str, SimEvaluator] = {}


def evaluate_batch(cfg: Config, requests: Sequence[EvalRequest], keep_traces: bool
                   ) -> list[EvalOutcome]:
    """One task: ``requests`` as one MuJoCo batch (runs on a worker; pickled in and out)."""
    key = f"{cfg.digest()}:{keep_traces}"
    ev = _EVALUATORS.get(key)
    if ev is None:
        ev = _EVALUATORS[key] = SimEvaluator(cfg, keep_traces=keep_traces)
    return list(ev.evaluate(requests))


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

    def wait_any(self) -> list[tuple[int, Any, BaseException | None]]:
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

    def wait_any(self) -> list[tuple[int, Any, BaseException | None]]:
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

    def wait_any(self) -> list[tuple[int, Any, BaseException | None]]:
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
                  ) -> _Inline | _LocalPool | _Dask:
    """Where tasks run: a Dask cluster (``workers`` or ``scheduler``), in this process
    (``processes == 0``) or a local pool of ``processes`` (default: the machine's cores)."""
    if scheduler is not None or workers is not None:
        return _Dask(workers, scheduler)
    if processes == 0:
        return _Inline()
    return _LocalPool(processes or os.cpu_count() or 1)


# -- the sweep in its ledger ----------------------------------------------------------------

@dataclass
class _Sweep:
    ledger: Ledger
    spec: SweepSpec
    cfg: Config
    runs: list[Run]
    keys: dict[int, tuple]      # run_id -> (population, subject, seed, mode, criterion, opt)


def _meta(ledger: Ledger) -> dict[str, Any]:
    return {k: json.loads(v) for k, v in ledger.db.execute("SELECT key, value FROM sweep_meta")}


def sweep_runs(ledger: Ledger) -> dict[int, dict[str, Any]]:
    """The sweep's runs in a ledger: ``run_id -> {population, subject, seed, mode, ...}``."""
    ledger.db.executescript(_SWEEP_SCHEMA)
    rows = ledger.db.execute("SELECT * FROM sweep_runs ORDER BY run_id").fetchall()
    return {int(r["run_id"]): dict(r) for r in rows}


def open_sweep(out: Path, spec: SweepSpec | None, cfg: Config | None, resume: bool) -> _Sweep:
    """Create (or, with ``resume``, reopen) the sweep in ``out`` and every run of its grid.

    A new sweep needs ``spec`` and ``cfg`` and an ``out`` without a ledger; a resume takes
    both from the ledger (``spec``/``cfg``, if given, must equal the stored ones).
    """
    path = out / LEDGER_NAME
    if resume and not path.is_file():
        raise SweepError(f"--out {out}: no {LEDGER_NAME} to resume from")
    if not resume and path.exists():
        raise SweepError(f"--out {out}: already holds {LEDGER_NAME} (use --resume)")
    ledger = Ledger(path)
    ledger.db.executescript(_SWEEP_SCHEMA)
    meta = _meta(ledger)
    if resume:
        if "spec" not in meta:
            ledger.close()
            raise SweepError(f"--out {out}: the ledger holds no sweep")
        stored_spec, stored_cfg = SweepSpec(**meta["spec"]), Config.from_dict(meta["config"])
        if spec is not None and spec != stored_spec:
            ledger.close()
            raise SweepError("--resume continues the sweep as it was specified; the spec given "
                             "differs from the stored one")
        if cfg is not None and cfg.digest() != stored_cfg.digest():
            ledger.close()
            raise SweepError("--resume continues the sweep with its stored config; the config "
                             "given differs from it")
        spec, cfg = stored_spec, stored_cfg
    else:
        if spec is None or cfg is None:
            raise ValueError("a new sweep needs a spec and a config")
        cfg = spec.config(cfg)
        with ledger.db:
            ledger.db.execute("BEGIN IMMEDIATE")
            ledger.db.execute("INSERT INTO sweep_meta VALUES ('spec', ?)",
                              (json.dumps(spec.to_dict()),))
            ledger.db.execute("INSERT INTO sweep_meta VALUES ('config', ?)",
                              (json.dumps(cfg.to_dict()),))
    existing = {(r["population"], r["subject"], r["seed"], r["mode"], r["criterion"],
                 r["optimizer"]): rid for rid, r in sweep_runs(ledger).items()}
    subjects = {p: sample_subjects(np.random.default_rng(spec.subject_seed), spec.subjects, p)
                for p in spec.populations}
    keys = spec.run_keys(cfg.optim.seed)
    runs: dict[tuple, Run] = {}
    for key, rid in existing.items():
        pop, subj, seed, mode, crit, opt = key
        runs[key] = Run.resume(ledger, rid, factory=None if opt == "fixed" else factory(opt))
    missing = [k for k in keys if k not in existing]
    for start in range(0, len(missing), _CREATE_CHUNK):
        # a run and its place in the sweep are created together or not at all
        ledger.db.execute("BEGIN IMMEDIATE")
        try:
            made = []
            for key in missing[start:start + _CREATE_CHUNK]:
                pop, subj, seed, mode, crit, opt = key
                rec = subject_record(subjects[pop], pop, spec.subject_seed, subj)
                run = Run.create(ledger, cfg, mode, crit, seed, rec,
                                 factory=None if opt == "fixed" else factory(opt))
                ledger.db.execute("INSERT INTO sweep_runs VALUES (?, ?, ?, ?, ?, ?, ?)",
                                  (run.run_id, *key))
                made.append((key, run))
            ledger.db.execute("COMMIT")
        except BaseException:
            ledger.db.execute("ROLLBACK")
            raise
        runs.update(made)
    ordered = [runs[k] for k in keys]
    return _Sweep(ledger, spec, cfg, ordered, {r.run_id: k for k, r in zip(keys, ordered,
                                                                          strict=True)})


# -- progress -------------------------------------------------------------------------------

def _fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    s = round(seconds)
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class _Progress:
    """Runs done, movements per second and time left: one redrawn line on a terminal, else a
    line every ``every_s`` seconds."""

    def __init__(self, stream: TextIO | None, runs_total: int, movements_total: int,
                 movements_done: int, every_s: float = 10.0) -> None:
        self.stream, self.every_s = stream, every_s
        self.runs_total, self.total = runs_total, movements_total
        self.done0 = self.done = movements_done
        self.t0 = self._last = time.monotonic()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def rate(self) -> float:
        dt = time.monotonic() - self.t0
        return (self.done - self.done0) / dt if dt > 0 else 0.0

    def update(self, movements: int, runs_done: int, force: bool = False) -> None:
        self.done += movements
        now = time.monotonic()
        if self.stream is None or not (force or self.tty or now - self._last >= self.every_s):
            return
        self._last = now
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        filled = round(width * self.done / max(self.total, 1))
        line = (f"[{'#' * filled}{'-' * (width - filled)}] runs {runs_done}/{self.runs_total}"
                f"  movements {self.done}/{self.total}  {rate:.1f} movements/s"
                f"  left {_fmt_time(left)}")
        if self.tty:
            print("\r" + line, end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=self.stream, flush=True)


# -- driving --------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did: counts, rate and the files written."""

    runs: int
    movements: int
    movements_this_session: int
    wall_s: float
    executor: str
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def movements_per_s(self) -> float:
        return self.movements_this_session / self.wall_s if self.wall_s > 0 else 0.0

    def summary(self) -> str:
        return (f"sweep done: {self.runs} runs, {self.movements} movements "
                f"({self.movements_this_session} this session in {_fmt_time(self.wall_s)}, "
                f"{self.movements_per_s:.1f} movements/s on {self.executor}); "
                f"wrote {', '.join(str(p) for p in self.files.values())}")


def _keep_traces(spec: SweepSpec, requests: Sequence[EvalRequest], runs: dict[int, Run]
                 ) -> bool:
    if spec.traces == "none":
        return False
    if spec.traces == "all":
        return True
    return any(q.generation in (1, runs[q.run_id].generations) for q in requests)


def run_sweep(out: Path, spec: SweepSpec | None = None, cfg: Config | None = None, *,
              resume: bool = False, processes: int | None = None, workers: int | None = None,
              scheduler: str | None = None, progress: TextIO | None = None) -> SweepResult:
    """Run (or resume) a sweep in ``out``; write the ledger and ``evaluations.parquet``.

    Parameters
    ----------
    out : Path
        Output folder (created by the caller).
    spec, cfg : SweepSpec, Config
        Required for a new sweep; a resume reads both from the ledger.
    resume : bool
    processes : int, optional
        Local process pool size (default: the machine's cores; 0: in this process).
    workers : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded workers on 127.0.0.1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``).
    progress : text stream, optional
        Progress bar and the final summary line.
    """
    t0 = time.monotonic()
    sw = open_sweep(out, spec, cfg, resume)
    with sw.ledger as ledger:
        runs = {r.run_id: r for r in sw.runs}
        total = sum(r.generations * r.pop_size for r in sw.runs)
        done0 = int(ledger.db.execute(
            "SELECT COUNT(*) FROM evaluations WHERE run_id IN (SELECT run_id FROM sweep_runs)"
        ).fetchone()[0])
        bar = _Progress(progress, len(sw.runs), total, done0)
        groups = [Lockstep(sw.runs[i:i + sw.spec.group_runs])
                  for i in range(0, len(sw.runs), sw.spec.group_runs)]
        executor = make_executor(processes, workers, scheduler)
        in_flight: dict[int, Lockstep] = {}

        def submit(g: Lockstep) -> None:
            while not g.finished:
                reqs = g.requests()
                if reqs:
                    try:
                        handle = executor.submit(sw.cfg, reqs,
                                                 _keep_traces(sw.spec, reqs, runs))
                    except Exception as exc:
                        if not executor.lost(exc):
                            raise
                        recover([g])
                        return
                    in_flight[handle] = g
                    return
                g.close()           # a generation wholly in the ledger already (resume)

        def recover(lost: list[Lockstep]) -> None:
            """A worker died: its batch was not committed, so it is submitted again (with a
            rebuilt local pool, so is every other batch that was in flight)."""
            executor.restart()
            redo = list(lost)
            if executor.restart_loses_all:
                redo += [gg for gg in in_flight.values() if gg not in redo]
                in_flight.clear()
            for gg in redo:
                submit(gg)

        # at most two tasks per worker in flight, taken in run order: the sweep finishes
        # whole subjects one after another (a sweep stopped early has complete subjects)
        # while every worker has its next batch queued
        queue = list(groups)
        limit = 2 * executor.slots

        def refill() -> None:
            while queue and len(in_flight) < limit:
                submit(queue.pop(0))

        try:
            refill()
            while in_flight:
                for handle, outcomes, exc in executor.wait_any():
                    if handle not in in_flight:
                        continue        # a task of a pool rebuilt since: already resubmitted
                    g = in_flight.pop(handle)
                    if exc is not None:
                        if not executor.lost(exc):
                            raise exc
                        recover([g])
                        continue
                    for o in outcomes:
                        g.record(o)
                    g.close()
                    bar.update(len(outcomes), sum(r.finished for r in sw.runs))
                    submit(g)
                refill()
        finally:
            executor.close()
        bar.update(0, sum(r.finished for r in sw.runs), force=True)
        bar.close()
        files = {"ledger": out / LEDGER_NAME,
                 "parquet": export_parquet(ledger, out / PARQUET_NAME)}
        n = int(ledger.db.execute(
            "SELECT COUNT(*) FROM evaluations WHERE run_id IN (SELECT run_id FROM sweep_runs)"
        ).fetchone()[0])
        res = SweepResult(len(sw.runs), n, n - done0, time.monotonic() - t0, executor.name,
                          files)
    return res


def _rows(ledger: Ledger) -> Iterator[dict[str, Any]]:
    keys = sweep_runs(ledger)
    for e in ledger.evaluations():
        k = keys.get(e["run_id"])
        if k is None:
            continue            # a run outside the sweep
        yield {"run": e["run_id"], "population": k["population"], "subject": k["subject"],
               "seed": k["seed"], "mode": k["mode"], "criterion": k["criterion"],
               "optimizer": k["optimizer"], "generation": e["generation"],
               "individual": e["individual"], "B": e["B"], "K": e["K"],
               "passive": e["passive"], "margin": e["margin"], "tau_rms": e["tau_rms"],
               "T_total": e["T_total"], "unstable": e["unstable"], "completed": e["completed"],
               "reason": e["reason"]}


def export_parquet(ledger: Ledger, path: Path) -> Path:
    """Every movement of the sweep's runs as one Parquet file (written whole, then renamed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = list(_rows(ledger))
    types = {"run": pa.int64(), "population": pa.string(), "subject": pa.int64(),
             "seed": pa.int64(), "mode": pa.string(), "criterion": pa.string(),
             "optimizer": pa.string(), "generation": pa.int64(), "individual": pa.int64(),
             "B": pa.float64(), "K": pa.float64(), "passive": pa.bool_(),
             "margin": pa.float64(), "tau_rms": pa.float64(), "T_total": pa.float64(),
             "unstable": pa.bool_(), "completed": pa.bool_(), "reason": pa.string()}
    schema = pa.schema([(c, types[c]) for c in PARQUET_COLUMNS])
    table = pa.table({c: pa.array([r[c] for r in rows], type=types[c])
                      for c in PARQUET_COLUMNS}, schema=schema)
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path

