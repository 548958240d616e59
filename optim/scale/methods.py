"""The benchmark of the optimizers: every one on the same simulated subjects and budget.

The optimizers themselves are in :mod:`optim.optimizers`; this module runs and scores them
(``wristsim methods``). Methods (:data:`METHODS`): the paper's NSGA-II in the project's modes
(``nsga2`` = constrained by the criterion, Algorithm 1; ``nsga2-penalty``;
``nsga2-unconstrained``), random search in the passive region (``random``), Optuna's NSGA-II
and TPE samplers with the boundary as a constraint (``optuna-nsga2``, ``optuna-tpe``) and
Bayesian optimization over the passive gains (``bo``, the ``[bo]`` extra), all run as one
sweep (:mod:`optim.scale.sweep`: same subjects, same optimizer seeds, every movement in the
ledger). A method's movement ``(generation g, individual i)`` of a subject gets the noise seed
``(seed, g, i)``, the same for every method.

Reference, per subject (stated and reproducible): a ``grid x grid`` grid over the search box
in the run's gain spacing (``optim.log_scale``; search variables evenly spaced, ends
included), the points the criterion rejects dropped (the count is reported), merged with the
picks of a long run (``long`` movements of constrained NSGA-II, ``optim.pop_size`` x 2 per
generation; its movements on the first :data:`LONG_FRONTS` non-dominated fronts of their
single noisy values, at most :data:`LONG_PICKS`). Every reference point and every gain pair a
method chose is scored by the same estimate, the mean of ``repeats`` fresh movements
(:mod:`optim.scale.estimates`); fronts, fractions and tests are :mod:`optim.scale.scoring`'s.
A non-passive controller a method executed is not one a user may deploy: it adds nothing to
the method's hypervolume and is counted as ``non_passive_executed`` (0 for every constrained
method).
"""

from __future__ import annotations

import json
import math
import pickle
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from optim.ledger import LEDGER_NAME, Ledger
from optim.lock import FolderLock
from optim.scale import scoring
from optim.scale.estimates import REPEATS, estimates, run_estimates
from optim.scale.executors import Executor, executor_for
from optim.scale.spec import SweepSpec
from optim.scale.sweep import run_sweep
from optim.space import GainSpace
from wristsim.config import Config
from wristsim.errors import InputError
from wristsim.passivity import is_passive

__all__ = ["LONG_FRONTS", "LONG_PICKS", "METHODS", "MethodsResult", "UnknownMethod",
           "check_methods", "methods_comparison", "reference_grid"]

#: Method name -> (optimizer of :mod:`optim.optimizers`, optimizer mode).
METHODS: dict[str, tuple[str, str]] = {
    "nsga2": ("nsga2", "constrained"),
    "nsga2-penalty": ("nsga2", "penalty"),
    "nsga2-unconstrained": ("nsga2", "unconstrained"),
    "random": ("random", "constrained"),
    "optuna-nsga2": ("optuna-nsga2", "constrained"),
    "optuna-tpe": ("optuna-tpe", "constrained"),
    "bo": ("bo", "constrained"),
}
#: Non-dominated fronts of the long run whose movements join the reference, and their cap.
LONG_FRONTS: int = 3
LONG_PICKS: int = 40



class UnknownMethod(InputError):
    """A method name that is not in :data:`METHODS`."""


def check_methods(names: Sequence[str]) -> tuple[str, ...]:
    """Validate method names, ``optuna`` standing for both Optuna samplers; in order, once.

    Raises
    ------
    UnknownMethod
        A name not in :data:`METHODS`, or none at all.
    """
    methods = tuple(dict.fromkeys(
        n for m in names for n in (("optuna-nsga2", "optuna-tpe") if m == "optuna" else (m,))))
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise UnknownMethod(f"unknown method(s) {', '.join(unknown)}; known: "
                            + ", ".join((*METHODS, "optuna")))
    if not methods:
        raise UnknownMethod("no method to run")
    return methods


@dataclass(frozen=True)
class MethodsResult:
    """One summary object per method (:func:`methods_comparison`), its Markdown, files."""

    summary: list[dict[str, Any]]
    markdown: str
    files: dict[str, Path]
    paired_tests: list[dict[str, Any]]
    reference: dict[str, Any]


def reference_grid(cfg: Config, criterion: str, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The passive points ``(B [Nms/rad], K [Nm/rad])`` of an ``n x n`` grid of the box in the
    run's gain spacing, and how many grid points the criterion dropped."""
    space = GainSpace.from_config(cfg)
    axes = [np.linspace(space.xl[j], space.xu[j], n) for j in (0, 1)]
    X = np.stack([a.ravel() for a in np.meshgrid(*axes)], axis=1)
    B, K = space.decode(X)
    keep = is_passive(cfg, B, K, criterion)
    return B[keep], K[keep], int((~keep).sum())


def _long_picks(ledger: Ledger) -> dict[tuple[str, int], list[tuple[float, float]]]:
    """Per (population, subject), the long run's movements on its first fronts."""
    out: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for rid, k in ledger.sweep_runs().items():
        rows = [r for r in ledger.evaluations(rid) if r["completed"] and r["passive"]]
        if not rows:
            continue
        F = np.array([[r["tau_rms"], r["T_total"]] for r in rows])
        fronts = NonDominatedSorting().do(F, n_stop_if_ranked=LONG_PICKS)
        picks = [i for f in fronts[:LONG_FRONTS] for i in f][:LONG_PICKS]
        out[(k["population"], k["subject"])] = [(rows[i]["B"], rows[i]["K"]) for i in picks]
    return out


def _refused(ledger: Ledger, run_id: int) -> int:
    ckpt = ledger.latest_checkpoint(run_id)
    return 0 if ckpt is None else int(getattr(pickle.loads(ckpt[1]), "refused", 0))


def _rescored(ledger: Ledger, population: str, n_subjects: int,
              grid: tuple[np.ndarray, np.ndarray], long_picks: dict, repeats: int
              ) -> dict[str, float]:
    """The reference rescored from its second, independent estimate (repeats ``repeats ..
    2 repeats - 1``), over subjects: median, min, max of :func:`scoring.rescored_reference`."""
    ratios = []
    for s in range(n_subjects):
        grid_pairs, picks = list(zip(*grid, strict=True)), long_picks.get((population, s), [])
        table = estimates(ledger, population, s, repeats=repeats)
        _, point, hv_ref, _ = scoring.reference_front(table, grid_pairs, picks)
        fresh = estimates(ledger, population, s, repeats=repeats, first=repeats)
        ratios.append(scoring.rescored_reference(fresh, [*grid_pairs, *picks], point, hv_ref))
    return {"median": float(np.median(ratios)), "min": float(np.min(ratios)),
            "max": float(np.max(ratios))}


def _analyse(ledger: Ledger, methods: Sequence[str], budget: int, criterion: str,
             grid: tuple[np.ndarray, np.ndarray], long_picks: dict, repeats: int,
             rng: np.random.Generator, n_boot: int) -> tuple[list[dict], dict, dict]:
    """Summaries, curves (method -> subject -> runs' curves) and reference facts."""
    runs = ledger.sweep_runs()
    pairs = list(zip(*grid, strict=True))
    refs: dict[tuple[str, int], tuple] = {}
    summary, curves = [], {}
    for method in methods:
        opt, mode = METHODS[method]
        by: dict[int, list[np.ndarray]] = {}
        non_passive = refused = 0
        for rid, k in runs.items():
            if (k["optimizer"], k["mode"], k["criterion"]) != (opt, mode, criterion):
                continue
            key = (k["population"], k["subject"])
            if key not in refs:
                table = estimates(ledger, *key, repeats=repeats)
                refs[key] = (table, *scoring.reference_front(table, pairs,
                                                             long_picks.get(key, [])))
            table, _, point, hv_ref, _ = refs[key]
            rows = ledger.evaluations(rid)[:budget]
            non_passive += sum(not r["passive"] for r in rows)
            refused += _refused(ledger, rid)
            by.setdefault(k["subject"], []).append(scoring.run_curve(table, rows, point, hv_ref))
        curves[method] = by
        summary.append(scoring.summarize(method, by, non_passive, refused, budget, rng, n_boot))
    facts = {"subjects": len(refs),
             "reference_points_median": float(np.median([len(r[1]) for r in refs.values()]))
             if refs else None,
             "admissible_grid_points_median": float(np.median([r[4] for r in refs.values()]))
             if refs else None}
    return summary, curves, facts


def _write_report(out: Path, summary: list[dict], tests: list[dict], facts: dict,
                  curves: dict, what: str, boot_seed: int, n_boot: int
                  ) -> tuple[str, dict[str, Path]]:
    """``methods.json``, ``methods.md`` and ``methods_hv.png`` in ``out``."""
    files = {"json": out / "methods.json", "md": out / "methods.md",
             "figure": out / "methods_hv.png"}
    grid, crit = facts["grid"], facts["criterion"]
    header = (f"Methods side by side: {what}, {facts['budget']} movements each, boundary "
              f"'{crit}'. Reference per subject: a {grid} x {grid} grid "
              f"({facts['grid_points_kept']} passive points kept, "
              f"{facts['grid_points_dropped']} dropped) and {facts['long_run_movements']} "
              "movements of constrained NSGA-II; every gain pair scored by the mean of "
              f"{facts['repeats']} fresh movements. Hypervolume fraction: median over subjects "
              "[95 % bootstrap CI].")
    md = scoring.markdown(summary, tests, header)
    files["json"].write_text(json.dumps({"summary": summary, "paired_tests": tests,
                                         "reference": facts}, indent=2) + "\n")
    files["md"].write_text(md + "\n")
    scoring.figure(curves, files["figure"], np.random.default_rng(boot_seed + 1), n_boot,
                   f"{what}, {facts['budget']} movements, boundary '{crit}'\n"
                   "median over subjects, 95 % bootstrap band")
    return md, files


def methods_comparison(cfg: Config, out: Path, methods: Sequence[str], n_subjects: int = 4,
                       budget: int = 50, population: str = "healthy", subject_seed: int = 1,
                       grid: int = 24, criterion: str | None = None, *, seeds: int = 1,
                       repeats: int = REPEATS, long: int = 500,
                       processes: int | None = None, workers: int | None = None,
                       scheduler: str | None = None, executor: Executor | None = None,
                       n_boot: int = 2000, boot_seed: int = 0,
                       progress: TextIO | None = None) -> MethodsResult:
    """Run every method on ``n_subjects`` subjects x ``seeds`` optimizer seeds for ``budget``
    movements and score them against the reference (module docstring).

    The reference is also rescored from a second, independent estimate of its pairs
    (``reference_rescored``: the noise a fraction carries). Writes ``ledger.sqlite`` and
    ``evaluations.parquet`` (the methods' sweep), ``long/`` (the
    long reference run's sweep; none when ``long`` is 0), ``methods.json`` (summaries, paired
    tests, the reference's facts), ``methods.md`` and ``methods_hv.png`` to ``out``. The
    sweeps and the estimates run on ``executor`` if given (the caller closes it), else on one
    made of ``processes``, ``workers`` or ``scheduler``; the folder's lock is held throughout.
    """
    methods = check_methods(methods)
    criterion = criterion or cfg.passivity.criterion
    pop = cfg.optim.pop_size
    spec = SweepSpec(subjects=n_subjects, populations=(population,),
                     subject_seed=subject_seed, seeds=seeds,
                     modes=tuple(dict.fromkeys(METHODS[m][1] for m in methods)),
                     criteria=(criterion,),
                     optimizers=tuple(dict.fromkeys(METHODS[m][0] for m in methods)),
                     generations=math.ceil(budget / pop), pop=pop, traces="none")
    B, K, dropped = reference_grid(cfg, criterion, grid)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out), executor_for(executor, processes, workers, scheduler) as ex:
        run_sweep(out, spec, cfg, executor=ex, progress=progress)
        long_picks: dict = {}
        if long > 0:
            long_pop = 2 * pop
            long_spec = SweepSpec(subjects=n_subjects, populations=(population,),
                                  subject_seed=subject_seed, modes=("constrained",),
                                  criteria=(criterion,), optimizers=("nsga2",),
                                  generations=math.ceil(long / long_pop), pop=long_pop,
                                  traces="none")
            run_sweep(out / "long", long_spec, cfg, executor=ex, progress=progress)
            with Ledger(out / "long" / LEDGER_NAME, create=False) as lg:
                long_picks = _long_picks(lg)
        scfg = spec.config(cfg)
        with Ledger(out / LEDGER_NAME, create=False) as ledger:
            wanted = {s: [*zip(B, K, strict=True), *long_picks.get((population, s), [])]
                      for s in range(n_subjects)}
            for rid, k in ledger.sweep_runs().items():
                wanted[k["subject"]] += [(r["B"], r["K"]) for r in ledger.evaluations(rid)
                                         [:budget] if r["passive"]]
            run_estimates(ledger, scfg, population, subject_seed, n_subjects, wanted, ex,
                          repeats, progress=progress)
            reference = {s: [*zip(B, K, strict=True), *long_picks.get((population, s), [])]
                         for s in range(n_subjects)}
            run_estimates(ledger, scfg, population, subject_seed, n_subjects, reference, ex,
                          repeats, label="reference rescored", progress=progress,
                          first=repeats)
            rng = np.random.default_rng(boot_seed)
            summary, curves, facts = _analyse(ledger, methods, budget, criterion, (B, K),
                                              long_picks, repeats, rng, n_boot)
            facts["reference_rescored"] = _rescored(ledger, population, n_subjects, (B, K),
                                                    long_picks, repeats)
    facts = {**facts, "grid": grid, "grid_points_dropped": dropped,
             "grid_points_kept": int(B.size), "long_run_movements": long, "repeats": repeats,
             "criterion": criterion, "budget": budget, "seeds": seeds}
    tests = scoring.paired_tests(curves)
    what = f"{n_subjects} {population} subjects x {seeds} optimizer seed(s)"
    md, files = _write_report(out, summary, tests, facts, curves, what, boot_seed, n_boot)
    return MethodsResult(summary, md, files, tests, facts)
