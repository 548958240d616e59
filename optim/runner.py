"""The ask-and-tell runner: optimizations driven generation by generation through the ledger.

Durability: every movement's outcome is committed to the ledger (:mod:`optim.ledger`) as the
evaluator yields it, before the next batch runs; after a generation is told to NSGA-II the
algorithm is pickled into the ledger (checkpoint ``g`` = the state after generation ``g``;
checkpoint 0 = freshly set up). A run killed at any moment resumes from its last checkpoint:
``ask()`` regenerates the same generation (the pickle holds the seeded generator), the
movements of it already in the ledger are reused (their gains must match, else the ledger
and the optimizer disagree and the run stops), the missing ones are evaluated with the same
per-movement seeds ``(run seed, generation, individual)``. So a resumed simulated run ends
with exactly the evaluations of an uninterrupted one.

Safety: a run in ``constrained`` mode never sends a controller its criterion calls
non-passive to the evaluator (checked here again, after the repair).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.core.population import Population

from optim.algorithm import constraint_values, make_algorithm
from optim.ledger import Ledger, LedgerError
from optim.protocol import EvalOutcome, EvalRequest, Evaluator, scatter_seed
from optim.repair import PassiveRepair, check_box_has_passive
from optim.space import GainSpace
from wristsim.config import MODES, Config
from wristsim.errors import InputError
from wristsim.passivity import CRITERIA, margin
from wristsim.sim.adaptation import expected_stiffness
from wristsim.sim.subjects import Subjects

__all__ = ["RUN_IDENTITY", "AlgorithmFactory", "ConfigMismatch", "Lockstep", "ResumeError", "Run",
           "UnsafeController", "check_start", "drive", "resume_config", "subject_record"]

#: Builds a set-up ask-and-tell algorithm and its problem: ``(cfg, mode, criterion, seed)``.
#: The default is NSGA-II (:func:`optim.algorithm.make_algorithm`); other optimizers
#: (:mod:`optim.optimizers`) offer the same ``ask`` / ``evaluator.eval`` / ``tell`` surface.
AlgorithmFactory = Callable[[Config, str, str, int], tuple[Any, Any]]


#: Config keys that define a run (stored in its ``runs`` row): never changed on resume.
RUN_IDENTITY = ("optim.mode", "passivity.criterion", "optim.seed", "optim.pop_size")


class ConfigMismatch(InputError):
    """Resume with a config that differs from the run's snapshot."""


class ResumeError(InputError):
    """A resume request the run cannot honour (e.g. fewer generations than it has)."""


class UnsafeController(RuntimeError):
    """A constrained run was about to evaluate a controller its criterion calls non-passive."""


def check_start(cfg: Config, mode: str, criterion: str) -> None:
    """Refuse a run that cannot start: an unknown mode or criterion, or a ``constrained`` run
    whose box holds no gains the criterion calls passive
    (:func:`optim.repair.check_box_has_passive`, computed once per config and criterion).

    :meth:`Run.create` calls it for every run; a command calls it before it writes anything.
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(CRITERIA)}")
    if mode == "constrained":
        check_box_has_passive(cfg, criterion)


def resume_config(snapshot: Mapping[str, Any] | Config, config_file: str | Path | None = None,
                  overrides: Mapping[str, Any] | None = None) -> Config:
    """The config a resume asks for: a run's (or sweep's) stored snapshot, a config file and
    dotted-key overrides on top (in that order).

    Sections the snapshot predates get their shipped defaults (:meth:`Config.from_dict`).
    Whether the result may differ from the snapshot is :meth:`Run.resume`'s decision.
    """
    cfg = snapshot if isinstance(snapshot, Config) else Config.from_dict(snapshot)
    if config_file:
        cfg = cfg.with_file(config_file)
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return cfg


def subject_record(subjects: Subjects, population: str, subject_seed: int, index: int
                   ) -> dict[str, Any]:
    """JSON-ready description of one subject (its parameters and where it was drawn)."""
    one = subjects.take([index])
    return {"population": population, "subject_seed": int(subject_seed), "index": int(index),
            "parameters": {k: float(v[0]) for k, v in one.to_dict().items()}}


def _subject_from_record(rec: dict[str, Any]) -> Subjects:
    return Subjects(**{k: [v] for k, v in rec["parameters"].items()})


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    """Config snapshot without the keys a resume may change (the generation count)."""
    out = {k: dict(v) for k, v in config.items()}
    out["optim"].pop("generations", None)
    return out


def _config_diff(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    diffs = []
    for section in sorted(set(a) | set(b)):
        for key in sorted(set(a.get(section, {})) | set(b.get(section, {}))):
            va, vb = a.get(section, {}).get(key), b.get(section, {}).get(key)
            if va != vb:
                diffs.append(f"{section}.{key}: {va!r} -> {vb!r}")
    return diffs


@dataclass
class _Pending:
    generation: int
    pop: Population | None
    B: np.ndarray
    K: np.ndarray
    margin: np.ndarray      # under the run's criterion, computed once per generation


class Run:
    """One optimization (or the fixed benchmark) recorded in a ledger.

    Build with :meth:`create` or :meth:`resume`; :func:`drive` advances runs in lock-step.
    """

    def __init__(self, ledger: Ledger, run_id: int, cfg: Config,
                 factory: AlgorithmFactory | None = None) -> None:
        row = ledger.run(run_id)
        self.ledger, self.run_id, self.cfg = ledger, run_id, cfg
        self.mode, self.criterion, self.seed = row["mode"], row["criterion"], row["seed"]
        self.generations = int(row["generations"])
        self.pop_size = int(row["pop_size"])
        self.subject_info = row["subject"]
        self.subject = _subject_from_record(row["subject"])
        self.space = GainSpace.from_config(cfg)
        self._pending: _Pending | None = None
        self.algorithm = self.problem = None
        self.done_generations = 0
        if self.mode != "fixed":
            ckpt = ledger.latest_checkpoint(run_id)
            if ckpt is None:
                make = make_algorithm if factory is None else factory
                self.algorithm, self.problem = make(cfg, self.mode, self.criterion, self.seed)
                ledger.save_checkpoint(run_id, 0, pickle.dumps(self.algorithm))
            else:
                self.done_generations, blob = ckpt
                self.algorithm = pickle.loads(blob)
                self.problem = self.algorithm.problem
                self._rebind(cfg)
        else:
            self.done_generations = 1 if self._fixed_complete() else 0

    def _rebind(self, cfg: Config) -> None:
        """Point the unpickled algorithm's problem and repair at ``cfg``.

        After a forced resume with another config the checkpoint still holds the old one;
        the passivity repair must use the boundary the run now runs under.
        """
        space = self.space
        self.problem.space = space
        self.problem.xl, self.problem.xu = space.xl, space.xu
        repair = getattr(self.algorithm, "repair", None)
        if isinstance(repair, PassiveRepair):
            repair.cfg, repair.space = cfg, space

    # -- construction -------------------------------------------------------------------
    @classmethod
    def create(cls, ledger: Ledger, cfg: Config, mode: str, criterion: str, seed: int,
               subject: dict[str, Any], factory: AlgorithmFactory | None = None, *,
               allow_non_passive: bool = False) -> Run:
        """Validate the mode, criterion and box (:func:`check_start`), then insert a new run.

        ``factory`` builds the run's algorithm (default NSGA-II); a resume must pass the same.
        ``allow_non_passive`` is recorded with the run (the rig's ``--allow-non-passive``).
        """
        check_start(cfg, mode, criterion)
        # the snapshot states the run's identity too, so that the row and it cannot disagree
        cfg = cfg.with_overrides({"optim.mode": mode, "passivity.criterion": criterion,
                                  "optim.seed": int(seed)})
        o = cfg.optim
        generations, pop = (1, o.fixed_movements) if mode == "fixed" else (o.generations,
                                                                          o.pop_size)
        run_id = ledger.create_run(mode, criterion, seed, subject, cfg.to_dict(),
                                   cfg.digest(), generations, pop, allow_non_passive)
        return cls(ledger, run_id, cfg, factory)

    @classmethod
    def resume(cls, ledger: Ledger, run_id: int, cfg: Config | None = None,
               generations: int | None = None, force: bool = False,
               factory: AlgorithmFactory | None = None) -> Run:
        """Reopen a run; refuse a config that differs from its snapshot unless ``force``.

        ``generations`` may raise the run's generation count (continue a finished run).
        """
        row = ledger.run(run_id)
        # with the sections the snapshot predates filled in (their shipped defaults)
        stored = resume_config(row["config"])
        snapshot = stored.to_dict()
        if cfg is None:
            cfg = stored
        diff = _config_diff(_comparable(snapshot), _comparable(cfg.to_dict()))
        identity = [d for d in diff if d.split(":")[0] in RUN_IDENTITY]
        if identity:
            raise ConfigMismatch(f"run {run_id}: {'; '.join(identity)} would change what the run "
                                 "is (its mode, criterion, seed or population size), not even "
                                 "--force resumes that: start a new run")
        if diff and not force:
            raise ConfigMismatch(f"run {run_id} was made with another config: "
                                 + "; ".join(diff) + " (use --force to resume anyway)")
        if generations is not None:         # every refusal before the first write
            if row["mode"] == "fixed":
                raise ResumeError("a fixed-gain benchmark has no generations to add")
            if generations < row["generations"]:
                raise ResumeError(f"run {run_id} already has {row['generations']} generations;"
                                 " --generations can only raise it")
        if diff:
            ledger.event(run_id, "forced resume with config changes: " + "; ".join(diff))
            ledger.update_run(run_id, config=cfg.to_dict(), config_digest=cfg.digest())
        if generations is not None:
            if generations != row["generations"]:
                ledger.event(run_id, f"generations {row['generations']} -> {generations}")
                ledger.update_run(run_id, generations=generations, status="running")
        ledger.event(run_id, "resumed")
        return cls(ledger, run_id, cfg, factory)

    # -- state --------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.done_generations >= self.generations

    def _fixed_complete(self) -> bool:
        return len(self.ledger.evaluations(self.run_id, 1)) >= self.pop_size

    def _margin(self, B: np.ndarray, K: np.ndarray) -> np.ndarray:
        return margin(self.cfg, B, K, self.criterion)

    def _expected_stiffness(self, gen: int, K: np.ndarray) -> np.ndarray | None:
        """The subject's expected robot stiffness for each individual of generation ``gen``
        [Nm/rad] (:mod:`wristsim.sim.adaptation`): the run is one session, its movements made in
        (generation, individual) order; None without adaptation."""
        if self.cfg.human.adaptation_rate == 0.0:
            return None
        before = [r["K"] for r in self.ledger.evaluations(self.run_id) if r["generation"] < gen]
        return expected_stiffness(self.cfg, np.concatenate([before, K]),
                                  rate_factor=float(self.subject.adaptation_rate_factor[0])
                                  )[len(before):]

    def requests(self) -> list[EvalRequest]:
        """The movements of the next generation that the ledger does not hold yet."""
        if self.finished:
            return []
        gen = self.done_generations + 1
        if self._pending is None or self._pending.generation != gen:
            if self.mode == "fixed":
                n = self.pop_size
                pop = None
                B = np.full(n, self.cfg.optim.fixed_B)
                K = np.full(n, self.cfg.optim.fixed_K)
            else:
                pop = self.algorithm.ask()
                if len(pop) < self.pop_size:
                    # duplicate elimination can leave a tiny population short: top it up
                    # with samples from the algorithm's own seeded generator
                    extra = self.space.sample(self.algorithm.random_state,
                                              self.pop_size - len(pop))
                    repair = getattr(self.algorithm, "repair", None)
                    extra_pop = Population.new("X", extra)
                    if repair is not None:
                        extra_pop = repair(self.problem, extra_pop,
                                           random_state=self.algorithm.random_state)
                    pop = Population.merge(pop, extra_pop)
                B, K = self.space.decode(pop.get("X"))
            self._pending = _Pending(gen, pop, B, K, self._margin(B, K))
        p = self._pending
        done = {r["individual"]: r for r in self.ledger.evaluations(self.run_id, gen)}
        expected = self._expected_stiffness(gen, p.K)
        out = []
        for i, (b, k) in enumerate(zip(p.B, p.K, strict=True)):
            if i in done:
                r = done[i]
                if not (np.isclose(r["B"], b, rtol=1e-12) and np.isclose(r["K"], k, rtol=1e-12)):
                    raise LedgerError(f"run {self.run_id} generation {gen} individual {i}: the "
                                      f"ledger holds B={r['B']:g}, K={r['K']:g} but the "
                                      f"optimizer state asks for B={b:g}, K={k:g}")
                continue
            subject = self.subject
            if expected is not None:
                subject = Subjects(**{**subject.to_dict(), "expected_stiffness": [expected[i]]})
            slowing = self.cfg.human.slowing_per_movement
            if slowing > 0.0:   # waning attention: the run is one session, in (gen, i) order
                made = (gen - 1) * self.pop_size + i
                subject = Subjects(**{**subject.to_dict(), "reaction_time":
                                      subject.reaction_time + slowing * made})
            seed = (int(self.seed), gen, i)
            out.append(EvalRequest(self.run_id, gen, i, float(b), float(k), seed, subject,
                                   scatter_seed=scatter_seed(
                                       seed, self.subject_info.get("subject_seed", 0),
                                       self.subject_info.get("index", 0))))
        if self.mode == "constrained" and out:
            m = p.margin[[r.individual for r in out]]
            if np.any(m < 0):
                raise UnsafeController(f"run {self.run_id}: the repair let a non-passive "
                                       f"controller through (margins {m})")
        return out

    def record(self, outcome: EvalOutcome) -> None:
        """Commit one outcome to the ledger (with its passivity verdict and trace)."""
        r = outcome.request
        p = self._pending
        if p is None or p.generation != r.generation:
            raise LedgerError(f"run {self.run_id}: an outcome of generation {r.generation} "
                              "arrived outside that generation")
        m = float(p.margin[r.individual])
        self.ledger.add_evaluation({
            "run_id": self.run_id, "generation": r.generation, "individual": r.individual,
            "B": r.B, "K": r.K, "passive": m >= 0, "margin": m, "tau_rms": outcome.tau_rms,
            "T_total": outcome.T_total, "unstable": outcome.unstable, "reason": outcome.reason,
            "completed": outcome.completed, "seed": r.seed}, outcome.trace)

    def close_generation(self) -> list[dict[str, Any]]:
        """Tell the finished generation to NSGA-II, checkpoint it, return its rows."""
        gen = self.done_generations + 1
        rows = self.ledger.evaluations(self.run_id, gen)
        if len(rows) < self.pop_size:
            raise LedgerError(f"run {self.run_id} generation {gen}: {len(rows)} of "
                              f"{self.pop_size} evaluations in the ledger")
        if self.mode != "fixed":
            pop = self._pending.pop
            F = np.array([[r["tau_rms"], r["T_total"]] for r in rows])
            G = None
            if self.mode == "penalty":
                m = np.array([-np.inf if r["margin"] is None else r["margin"] for r in rows])
                G = constraint_values(self.cfg, m)[:, None]
            self.algorithm.evaluator.eval(self.problem, pop, results=(F, G))
            self.algorithm.tell(infills=pop)
            self.ledger.save_checkpoint(self.run_id, gen, pickle.dumps(self.algorithm))
        self.done_generations = gen
        self._pending = None
        if self.finished:
            self.ledger.update_run(self.run_id, status="finished")
        return rows


class Lockstep:
    """Runs advanced together: one request list per step, then every run's generation closed.

    :func:`drive` runs the steps with one evaluator in this process; a sweep
    (:mod:`optim.scale.sweep`) holds many lock-steps and sends each step's requests to a worker.
    """

    def __init__(self, runs: Sequence[Run]) -> None:
        self.runs = list(runs)
        self._by_id = {r.run_id: r for r in self.runs}
        self._active: list[Run] = []

    @property
    def finished(self) -> bool:
        return all(r.finished for r in self.runs)

    def requests(self) -> list[EvalRequest]:
        """The missing movements of every unfinished run's next generation."""
        self._active = [r for r in self.runs if not r.finished]
        return [q for r in self._active for q in r.requests()]

    def record(self, outcome: EvalOutcome) -> Run:
        """Commit one outcome to its run's ledger; return the run."""
        run = self._by_id[outcome.request.run_id]
        run.record(outcome)
        return run

    def close(self, on_generation: Callable[[Run, list[dict[str, Any]]], None] | None = None
              ) -> None:
        """Close the step's generation of every run that was active in it."""
        for r in self._active:
            rows = r.close_generation()
            if on_generation is not None:
                on_generation(r, rows)
        self._active = []


def drive(runs: Sequence[Run], evaluator: Evaluator,
          on_generation: Callable[[Run, list[dict[str, Any]]], None] | None = None,
          on_outcome: Callable[[Run, EvalOutcome], None] | None = None) -> None:
    """Advance all runs to their last generation in lock-step, one batch per step.

    Each step gathers every unfinished run's missing movements of its next generation,
    evaluates them in one call to the evaluator (one MuJoCo batch in sim), commits each
    outcome as it arrives, then closes each run's generation.
    """
    step = Lockstep(runs)
    while not step.finished:
        requests = step.requests()
        for outcome in evaluator.evaluate(requests):
            run = step.record(outcome)
            if on_outcome is not None:
                on_outcome(run, outcome)
        step.close(on_generation)
