"""Sweeps: many subjects x seeds x modes x criteria x optimizers, batched, on many processes.

A sweep is a grid of runs (:class:`optim.runner.Run`) in one ledger (``DIR/ledger.sqlite``):
for every population, subject, optimizer seed, mode, criterion and optimizer of its
:class:`optim.scale.spec.SweepSpec`, one run. The modes that do not depend on the criterion
(:func:`wristsim.config.criterion_matters`: the ``fixed`` benchmark and the ``unconstrained``
search) run once per subject and seed (recorded under the first criterion; the report
judges every movement under every criterion anyway).

Execution. The runs are split into lock-step groups (:class:`optim.runner.Lockstep`) of
``group_runs`` runs. Each group's next generation (the movements of all its runs) is one task:
one :func:`wristsim.sim.movements.run_movements` batch on a worker
(:mod:`optim.scale.executors`). The driver (this process) holds every optimizer; when a
task's outcomes come back it commits each movement to the ledger, closes the group's
generation (tell, checkpoint) and only then asks for and submits the group's next
generation. Groups are independent, so the workers stay busy while the driver commits.

Durability. Every movement is committed before its group's next generation is asked for; a
run's noise seeds are ``(run seed, generation, individual)``. A driver killed at any moment
resumes (``resume=True``) from the ledger: the sweep's runs and their spec are in it, runs not
yet created are created, each run resumes from its last checkpoint and re-asks only what the
ledger lacks (:mod:`optim.runner`). A worker lost mid-task (process killed) loses only that
uncommitted task, which is submitted again: no evaluation is lost or duplicated.

Outputs: ``DIR/ledger.sqlite`` and ``DIR/evaluations.parquet`` (:mod:`optim.scale.parquet`),
written whole at the end of every completed sweep (through a temporary file, so never
half-written); progress lines from :mod:`optim.scale.progress`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from optim.ledger import LEDGER_NAME, SWEEP_KEY, Ledger
from optim.lock import FolderLock
from optim.optimizers import factory
from optim.protocol import EvalRequest
from optim.runner import Lockstep, Run, resume_config, subject_record
from optim.scale.executors import Executor, executor_for
from optim.scale.parquet import PARQUET_NAME, export_parquet
from optim.scale.progress import Progress, fmt_time
from optim.scale.spec import RunKey, SweepError, SweepSpec
from wristsim.config import Config
from wristsim.sim.populations import sample_subjects

__all__ = ["Sweep", "SweepError", "SweepResult", "SweepSpec", "open_sweep", "run_sweep"]

#: Runs created per ledger transaction (all or none of them survive a kill).
_CREATE_CHUNK = 64


@dataclass
class Sweep:
    """An open sweep: its ledger, spec, config and runs (in the spec's run order)."""

    ledger: Ledger
    spec: SweepSpec
    cfg: Config
    runs: list[Run]
    keys: dict[int, RunKey]     # run_id -> (population, subject, seed, mode, criterion, opt)

    def runs_finished(self) -> int:
        """Runs that have all their generations."""
        return sum(r.finished for r in self.runs)


def _stored(ledger: Ledger, out: Path, spec: SweepSpec | None, cfg: Config | None
            ) -> tuple[SweepSpec, Config]:
    """The spec and config a resumed sweep was made with; given ones must equal them."""
    meta = ledger.sweep_meta()
    if "spec" not in meta:
        raise SweepError(f"--out {out}: the ledger holds no sweep")
    stored_spec, stored_cfg = SweepSpec(**meta["spec"]), resume_config(meta["config"])
    if spec is not None and spec != stored_spec:
        raise SweepError("--resume continues the sweep as it was specified; the spec given "
                         "differs from the stored one")
    if cfg is not None and cfg.digest() != stored_cfg.digest():
        raise SweepError("--resume continues the sweep with its stored config; the config "
                         "given differs from it")
    return stored_spec, stored_cfg


def _make_runs(ledger: Ledger, spec: SweepSpec, cfg: Config, keys: Sequence[RunKey]
               ) -> dict[RunKey, Run]:
    """Reopen the sweep's runs in the ledger and create the missing ones of ``keys``."""
    existing = {tuple(r[k] for k in SWEEP_KEY): rid for rid, r in ledger.sweep_runs().items()}
    runs: dict[RunKey, Run] = {}
    for key, rid in existing.items():
        opt = key[5]
        runs[key] = Run.resume(ledger, rid, factory=None if opt == "fixed" else factory(opt))
    subjects = {p: sample_subjects(np.random.default_rng(spec.subject_seed), spec.subjects, p)
                for p in spec.populations}
    missing = [k for k in keys if k not in existing]
    for start in range(0, len(missing), _CREATE_CHUNK):
        # a run and its place in the sweep are created together or not at all
        made = []
        with ledger.transaction():
            for key in missing[start:start + _CREATE_CHUNK]:
                pop, subj, seed, mode, crit, opt = key
                rec = subject_record(subjects[pop], pop, spec.subject_seed, subj)
                run = Run.create(ledger, cfg, mode, crit, seed, rec,
                                 factory=None if opt == "fixed" else factory(opt))
                ledger.add_sweep_run(run.run_id, key)
                made.append((key, run))
        runs.update(made)
    return runs


def open_sweep(out: Path, spec: SweepSpec | None, cfg: Config | None, resume: bool) -> Sweep:
    """Create (or, with ``resume``, reopen) the sweep in ``out`` and every run of its grid.

    A new sweep needs ``spec`` and ``cfg`` and an ``out`` without a ledger (its runs are
    checked, :meth:`SweepSpec.check`, before the ledger is written); a resume takes both from
    the ledger (``spec``/``cfg``, if given, must equal the stored ones).
    """
    path = out / LEDGER_NAME
    if resume and not path.is_file():
        raise SweepError(f"--out {out}: no {LEDGER_NAME} to resume from")
    if not resume and path.exists():
        raise SweepError(f"--out {out}: already holds {LEDGER_NAME} (use --resume)")
    if not resume:
        if spec is None or cfg is None:
            raise ValueError("a new sweep needs a spec and a config")
        cfg = spec.config(cfg)
        spec.check(cfg)
    ledger = Ledger(path, create=not resume)
    try:
        if resume:
            spec, cfg = _stored(ledger, out, spec, cfg)
        else:
            ledger.set_sweep_meta({"spec": spec.to_dict(), "config": cfg.to_dict()})
        keys = spec.run_keys(cfg.optim.seed)
        runs = _make_runs(ledger, spec, cfg, keys)
    except BaseException:
        ledger.close()
        raise
    ordered = [runs[k] for k in keys]
    return Sweep(ledger, spec, cfg, ordered,
                 {r.run_id: k for k, r in zip(keys, ordered, strict=True)})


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
        """Movements per second of this session [1/s]."""
        return self.movements_this_session / self.wall_s if self.wall_s > 0 else 0.0

    def summary(self) -> str:
        """The one line the command prints when the sweep is done."""
        return (f"sweep done: {self.runs} runs, {self.movements} movements "
                f"({self.movements_this_session} this session in {fmt_time(self.wall_s)}, "
                f"{self.movements_per_s:.1f} movements/s on {self.executor}); "
                f"wrote {', '.join(str(p) for p in self.files.values())}")


class _Driver:
    """Keeps the executor's workers busy with the groups' generations, in run order.

    At most two tasks per worker are in flight, taken in run order: the sweep finishes whole
    subjects one after another (a sweep stopped early has complete subjects) while every
    worker has its next batch queued.
    """

    def __init__(self, sw: Sweep, executor: Executor, bar: Progress) -> None:
        self.sw, self.executor, self.bar = sw, executor, bar
        self.runs = {r.run_id: r for r in sw.runs}
        n = sw.spec.group_runs
        self.queue = [Lockstep(sw.runs[i:i + n]) for i in range(0, len(sw.runs), n)]
        self.in_flight: dict[int, Lockstep] = {}
        self.limit = 2 * executor.slots

    def _keep_traces(self, requests: Sequence[EvalRequest]) -> bool:
        traces = self.sw.spec.traces
        if traces in ("none", "all"):
            return traces == "all"
        return any(q.generation in (1, self.runs[q.run_id].generations) for q in requests)

    def submit(self, g: Lockstep) -> None:
        """Submit the group's next generation (closing those the ledger already holds)."""
        while not g.finished:
            reqs = g.requests()
            if reqs:
                try:
                    handle = self.executor.submit(self.sw.cfg, reqs, self._keep_traces(reqs))
                except Exception as exc:
                    if not self.executor.lost(exc):
                        raise
                    self.recover([g])
                    return
                self.in_flight[handle] = g
                return
            g.close()           # a generation wholly in the ledger already (resume)

    def recover(self, lost: list[Lockstep]) -> None:
        """A worker died: its batch was not committed, so it is submitted again (with a
        rebuilt local pool, so is every other batch that was in flight)."""
        self.executor.restart()
        redo = list(lost)
        if self.executor.restart_loses_all:
            redo += [g for g in self.in_flight.values() if g not in redo]
            self.in_flight.clear()
        for g in redo:
            self.submit(g)

    def refill(self) -> None:
        while self.queue and len(self.in_flight) < self.limit:
            self.submit(self.queue.pop(0))

    def run(self) -> None:
        """Until every group is finished: collect outcomes, commit them, submit more."""
        self.refill()
        while self.in_flight:
            for handle, outcomes, exc in self.executor.wait_any():
                if handle not in self.in_flight:
                    continue        # a task of a pool rebuilt since: already resubmitted
                g = self.in_flight.pop(handle)
                if exc is not None:
                    if not self.executor.lost(exc):
                        raise exc
                    self.recover([g])
                    continue
                for o in outcomes:
                    g.record(o)
                g.close()
                self.bar.update(len(outcomes), self.sw.runs_finished())
                self.submit(g)
            self.refill()


def run_sweep(out: Path, spec: SweepSpec | None = None, cfg: Config | None = None, *,
              resume: bool = False, processes: int | None = None, workers: int | None = None,
              scheduler: str | None = None, executor: Executor | None = None,
              progress: TextIO | None = None) -> SweepResult:
    """Run (or resume) a sweep in ``out``; write the ledger and ``evaluations.parquet``.

    The folder's lock (:class:`optim.lock.FolderLock`) is held throughout; the executor is
    made before the ledger is opened, so that a scheduler that cannot be reached leaves no
    ledger behind. On any exception (Ctrl-C included) the workers are stopped at once; what
    was committed stays committed (resume with ``resume=True``).

    Parameters
    ----------
    out : Path
        Output folder (created if missing).
    spec, cfg : SweepSpec, Config
        Required for a new sweep; a resume reads both from the ledger.
    resume : bool
    processes : int, optional
        Local process pool size (default: the machine's cores; 0: in this process).
    workers : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded workers on 127.0.0.1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``).
    executor : Executor, optional
        Run on this executor instead (the caller closes it); the three above are ignored.
    progress : text stream, optional
        Progress bar and the final summary line.
    """
    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        with executor_for(executor, processes, workers, scheduler) as ex:
            return _run(out, spec, cfg, resume, ex, progress, t0)


def _run(out: Path, spec: SweepSpec | None, cfg: Config | None, resume: bool,
         executor: Executor, progress: TextIO | None, t0: float) -> SweepResult:
    sw = open_sweep(out, spec, cfg, resume)
    with sw.ledger as ledger:
        total = sum(r.generations * r.pop_size for r in sw.runs)
        done0 = ledger.sweep_evaluation_count()
        bar = Progress(progress, len(sw.runs), total, done0)
        _Driver(sw, executor, bar).run()
        bar.update(0, sw.runs_finished(), force=True)
        bar.close()
        files = {"ledger": out / LEDGER_NAME,
                 "parquet": export_parquet(ledger, out / PARQUET_NAME)}
        n = ledger.sweep_evaluation_count()
        return SweepResult(len(sw.runs), n, n - done0, time.monotonic() - t0, executor.name,
                           files)
