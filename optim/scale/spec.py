"""What a sweep runs: its grid of runs (:class:`SweepSpec`), and the error a bad one raises.

A spec names populations, subjects, optimizer seeds, modes, criteria and optimizers; its
runs are every combination of them, except that a run whose mode does not depend on the
criterion (:func:`wristsim.config.criterion_matters`: ``fixed``, ``unconstrained``) runs once
per subject and seed, recorded under the first criterion, and the ``fixed`` benchmark once
for all optimizers. Execution options (processes, Dask) are not part of a spec.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from optim.limits import SWEEP_MAX_SUBJECTS
from optim.optimizers import OPTIMIZER_MODES, expand_optimizers
from optim.runner import check_start
from wristsim.config import CRITERIA, MODES, Config, criterion_matters
from wristsim.errors import InputError
from wristsim.sim.populations import known_populations

__all__ = ["RunKey", "SweepError", "SweepSpec"]

#: ``(population, subject, seed, mode, criterion, optimizer)`` of one run of a sweep
#: (:data:`optim.ledger.SWEEP_KEY`).
RunKey = tuple[str, int, int, str, str, str]


class SweepError(InputError):
    """A sweep spec or a resume request that cannot be honoured."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs (the grid of runs); execution options are not part of it.

    Attributes
    ----------
    subjects : int
        Subjects per population (at most :data:`optim.limits.SWEEP_MAX_SUBJECTS`):
        ``sample_subjects(default_rng(subject_seed), subjects, population)``, the subjects
        ``compare --subjects`` with the same count and seed draws (the draw is field by
        field, so a sweep's first 3 subjects are not those of a 3-subject draw).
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
    criteria: tuple[str, ...] = ("client",)      # passivity.criterion's shipped default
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
        if self.subjects > SWEEP_MAX_SUBJECTS:
            raise SweepError(f"sweep subjects must be at most {SWEEP_MAX_SUBJECTS} per "
                             f"population, got {self.subjects}")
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
    def from_toml(cls, path: str | Path, defaults: dict[str, Any] | None = None,
                  **overrides: Any) -> SweepSpec:
        """A spec from a TOML file (keys = the field names) over ``defaults``, ``overrides``
        on top."""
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
        raw = {**(defaults or {}), **raw}
        raw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**raw)

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready values (tuples as lists): what the ledger stores."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    def criteria_of(self, mode: str) -> tuple[str, ...]:
        """The criteria a mode's runs are made under: all, or the first one only when the
        mode does not depend on it (:func:`wristsim.config.criterion_matters`)."""
        return self.criteria if criterion_matters(mode) else self.criteria[:1]

    def run_keys(self, base_seed: int) -> list[RunKey]:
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
                            for crit in self.criteria_of(mode):
                                keys.append((pop, subj, seed, mode, crit,
                                             "fixed" if mode == "fixed" else opt))
        return keys

    def config(self, cfg: Config) -> Config:
        """``cfg`` with the spec's generations and population size."""
        return cfg.with_overrides({"optim.generations": self.generations,
                                   "optim.pop_size": self.pop})

    def check(self, cfg: Config) -> None:
        """Refuse a spec whose runs cannot start under ``cfg`` (:func:`optim.runner.check_start`:
        e.g. constrained runs with no passive gains in the box)."""
        for mode in self.modes:
            for crit in self.criteria_of(mode):
                check_start(cfg, mode, crit)
