"""The optimizers: the paper's NSGA-II and the others, on the runner's ask-and-tell surface.

This module holds the optimizers themselves; :mod:`optim.scale.methods` is their benchmark
(every one on the same subjects and budget, scored against a dense passive grid).

Every optimizer here is built by a factory ``(cfg, mode, criterion, seed) -> (algorithm,
problem)`` (:data:`optim.runner.AlgorithmFactory`) and offers what :class:`optim.runner.Run`
calls: ``ask()`` (a pymoo ``Population`` of search variables, one generation of
``optim.pop_size`` movements), ``evaluator.eval(problem, pop, results=(F, G))``,
``tell(infills=pop)``, ``problem``, ``repair`` and ``random_state``. They pickle, so the ledger
checkpoints them after each generation and a killed run resumes with the same proposals.

- ``nsga2``: the project's NSGA-II (:func:`optim.algorithm.make_algorithm`) in any mode.
- ``random``: uniform samples of the (log-scaled) search box, rejected until the run's
  criterion calls them passive: random search in the passive region.
- ``optuna-nsga2`` / ``optuna-tpe``: Optuna's multi-objective samplers
  (``NSGAIISampler``, ``TPESampler``) with the passivity boundary as Optuna's constraint
  ``G = -tanh(margin / scale) <= 0`` (:func:`optim.algorithm.constraint_values`). Optuna only
  evaluates what it asks, so a trial it proposes outside the boundary is *refused*: told to
  the study with its constraint violation (so the sampler learns the boundary) and penalty
  objectives, never simulated, never counted as a movement. A generation is the first
  ``pop_size`` passive trials.
- ``bo``: multi-objective Bayesian optimization (:mod:`optim.bayes`; BoTorch, the optional
  extra ``[bo]``), its acquisition maximized over passive candidates only.

The constrained optimizers run in the ``constrained`` mode, so the runner's own check that no
controller its criterion calls non-passive is evaluated applies to them as to NSGA-II.

Optuna is a dependency of the package (``pyproject.toml``); it is imported where it is first
used (its import costs ~0.2 s), so that a sweep without it does not pay for it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
from pymoo.core.population import Population

from optim.algorithm import constraint_values, make_algorithm
from optim.asktell import AskTell
from optim.problem import AdmittanceProblem
from optim.repair import NoPassivePoint
from optim.runner import AlgorithmFactory
from wristsim.config import MODES, Config
from wristsim.errors import InputError

__all__ = ["OPTIMIZERS", "OPTIMIZER_MODES", "OptunaSearch", "PassiveRandomSearch",
           "UnknownOptimizer", "expand_optimizers", "factory"]

#: Optimizer names a sweep or ``wristsim methods`` accepts (``optuna`` = both samplers).
OPTIMIZERS: tuple[str, ...] = ("nsga2", "random", "optuna-nsga2", "optuna-tpe", "bo")

#: The modes each optimizer runs in (the others search only the passive region).
OPTIMIZER_MODES: dict[str, tuple[str, ...]] = {
    "nsga2": MODES,
    "random": ("constrained",),
    "optuna-nsga2": ("constrained",),
    "optuna-tpe": ("constrained",),
    "bo": ("constrained",),
}

#: Proposals an optimizer may draw per generation before it gives up finding passive ones.
_MAX_PROPOSALS = 10_000

#: Objectives told to Optuna for a refused (never simulated) trial: worse than any movement
#: (``tau_rms`` [Nm], ``T_total`` [s]); its constraint violation is what ranks it.
_REFUSED_OBJECTIVES = (1.0e3, 1.0e3)


class UnknownOptimizer(InputError):
    """An optimizer name that is not in :data:`OPTIMIZERS`."""


def expand_optimizers(names: Sequence[str]) -> tuple[str, ...]:
    """Validate optimizer names; ``optuna`` stands for both Optuna samplers."""
    out: list[str] = []
    for name in names:
        group = ("optuna-nsga2", "optuna-tpe") if name == "optuna" else (name,)
        for n in group:
            if n not in OPTIMIZERS:
                raise UnknownOptimizer(f"unknown optimizer {name!r}; known: "
                                       f"{', '.join((*OPTIMIZERS, 'optuna'))}")
            if n not in out:
                out.append(n)
    return tuple(out)


class PassiveRandomSearch(AskTell):
    """Random search in the passive region: uniform in the box, non-passive draws rejected.

    Draws come only from ``default_rng(seed)``; nothing is learnt from the told objectives.
    """

    def ask(self) -> Population:
        out = np.empty((0, 2))
        while out.shape[0] < self.pop_size:
            if self.proposals >= _MAX_PROPOSALS:
                raise NoPassivePoint(f"random search: {self.proposals} draws, too few passive")
            X = self.space.sample(self.random_state, 4 * self.pop_size)
            self.proposals += X.shape[0]
            out = np.vstack([out, X[self._margin(X) >= 0.0]])
        return Population.new("X", out[:self.pop_size])

    def tell(self, infills: Population) -> None:
        """Random search learns nothing."""


class OptunaSearch(AskTell):
    """Optuna's NSGA-II or TPE sampler over the search variables, passivity as a constraint.

    Each trial carries the constraint ``G = -tanh(margin / scale) <= 0`` (Optuna's
    ``Trial.set_constraint``; feasible when ``<= 0``), so both samplers rank refused trials
    by their violation. The sampler is rebuilt at every generation from
    ``SeedSequence((seed, generation))``: Optuna's samplers and studies do not pickle (locks),
    its in-memory storage does, so the checkpoint holds the storage and a resumed run asks
    exactly what an uninterrupted one asks.

    Parameters
    ----------
    cfg : Config
    criterion : str
        The boundary (``paper``, ``exact``, ``sampled``).
    seed : int
        Seed of the sampler (its only randomness).
    sampler : {"nsga2", "tpe"}

    Attributes
    ----------
    refused : int
        Trials proposed outside the boundary and refused before simulation.
    """

    def __init__(self, cfg: Config, criterion: str, seed: int, sampler: str) -> None:
        import optuna

        super().__init__(cfg, criterion, seed)
        if sampler not in ("nsga2", "tpe"):
            raise ValueError(f"unknown Optuna sampler {sampler!r}")
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.sampler_kind, self.seed = sampler, int(seed)
        self.generation = 0
        self.refused = 0
        self._storage = optuna.storages.InMemoryStorage()
        self.study = optuna.create_study(directions=["minimize", "minimize"],
                                         storage=self._storage,
                                         sampler=self._sampler(0))
        self._study_name = self.study.study_name
        self._asked: list[Any] = []

    def _sampler(self, generation: int) -> Any:
        import optuna

        s = int(np.random.SeedSequence((self.seed, generation)).generate_state(1)[0])
        if self.sampler_kind == "nsga2":
            return optuna.samplers.NSGAIISampler(population_size=max(self.pop_size, 2), seed=s)
        return optuna.samplers.TPESampler(seed=s, multivariate=True,
                                          n_startup_trials=self.pop_size)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        if state["_asked"]:
            raise RuntimeError("an Optuna generation is pickled only after it was told")
        del state["study"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        import optuna

        self.__dict__.update(state)
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.load_study(study_name=self._study_name, storage=self._storage,
                                       sampler=self._sampler(self.generation))

    def ask(self) -> Population:
        xl, xu = self.space.xl, self.space.xu
        self.generation += 1
        self.study.sampler = self._sampler(self.generation)
        self._asked, X = [], []
        while len(self._asked) < self.pop_size:
            if self.proposals >= _MAX_PROPOSALS:
                raise NoPassivePoint(f"optuna: {self.proposals} proposals, too few passive")
            trial = self.study.ask()
            x = np.array([trial.suggest_float("x_B", xl[0], xu[0]),
                          trial.suggest_float("x_K", xl[1], xu[1])])
            self.proposals += 1
            m = self._margin(x[None, :])
            trial.set_constraint("passivity", float(constraint_values(self.cfg, m)[0]))
            if m[0] < 0.0:
                self.refused += 1       # refused before it is simulated
                self.study.tell(trial, list(_REFUSED_OBJECTIVES))
                continue
            self._asked.append(trial)
            X.append(x)
        return Population.new("X", np.array(X))

    def tell(self, infills: Population) -> None:
        F = infills.get("F")
        for trial, f in zip(self._asked, F, strict=True):
            self.study.tell(trial, [float(f[0]), float(f[1])])
        self._asked = []


def _random(cfg: Config, mode: str, criterion: str, seed: int
            ) -> tuple[PassiveRandomSearch, AdmittanceProblem]:
    alg = PassiveRandomSearch(cfg, criterion, seed)
    return alg, alg.problem


def _optuna(cfg: Config, mode: str, criterion: str, seed: int, sampler: str
            ) -> tuple[OptunaSearch, AdmittanceProblem]:
    alg = OptunaSearch(cfg, criterion, seed, sampler)
    return alg, alg.problem


def factory(optimizer: str) -> AlgorithmFactory:
    """The algorithm factory of an optimizer name (:data:`OPTIMIZERS`)."""
    if optimizer == "nsga2":
        return make_algorithm
    if optimizer == "random":
        return _random
    if optimizer in ("optuna-nsga2", "optuna-tpe"):
        return functools.partial(_optuna, sampler=optimizer.removeprefix("optuna-"))
    if optimizer == "bo":
        from optim.bayes import make_bo

        return make_bo
    raise UnknownOptimizer(f"unknown optimizer {optimizer!r}; known: {', '.join(OPTIMIZERS)}")
