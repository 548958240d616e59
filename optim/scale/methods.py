"""The benchmark of the optimizers: every one on the same simulated subjects and budget.

The optimizers themselves are in :mod:`optim.optimizers`; this module runs and scores them
(``wristsim methods``). Methods (:data:`METHODS`): the paper's NSGA-II in the project's modes
(``nsga2`` = constrained by the criterion, Algorithm 1; ``nsga2-penalty``;
``nsga2-unconstrained``), random search in the passive region (``random``) and Optuna's
NSGA-II and TPE samplers with the boundary as a constraint (``optuna-nsga2``,
``optuna-tpe``), all run as one sweep (:mod:`optim.scale.sweep`: same subjects, same seeds,
every movement in the ledger). A method's movement ``(generation g, individual i)`` of a
subject gets the noise seed ``(seed, g, i)``, the same for every method. A Bayesian
optimizer (``bo``) is not part of this version: asking for it is an error.

Reference front. Per subject, a ``grid x grid`` log-spaced grid over the search box, kept
where the criterion calls it passive, is simulated; grid point ``j`` gets the noise seed
``(seed, 1 + (j // pop) mod G, j mod pop)``, one of the same noise realizations the methods'
movements see. Its Pareto set (:func:`optim.pareto.pareto_front`) is the reference front and
its hypervolume the reference hypervolume; the reference point is, per objective, the worst
completed grid movement plus 5 % of the grid's range.

Scores. A method's admissible movements are the completed ones whose controller the
criterion calls passive (a non-passive controller is not one a user may deploy; such
movements are counted as ``non_passive_executed``, which must be 0 for every constrained
method). Its hypervolume fraction after ``k`` movements is the hypervolume of its first
``k`` admissible-or-not movements' admissible subset over the reference hypervolume (it can
exceed 1: the grid is a finite sample under noise too).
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
from matplotlib.figure import Figure

from optim.ledger import LEDGER_NAME, Ledger
from optim.lock import FolderLock
from optim.pareto import hypervolume, hypervolume_curve
from optim.protocol import EvalRequest, scatter_seed
from optim.scale.executors import Executor, executor_for
from optim.scale.spec import SweepSpec
from optim.scale.sweep import run_sweep
from wristsim.config import Config
from wristsim.errors import InputError
from wristsim.passivity import gain_grid, is_passive
from wristsim.sim.populations import sample_subjects
from wristsim.table1 import bootstrap_mean_ci

__all__ = ["METHODS", "MethodsResult", "UnknownMethod", "check_methods", "methods_comparison",
           "reference_grid"]

#: Method name -> (optimizer of :mod:`optim.optimizers`, optimizer mode).
METHODS: dict[str, tuple[str, str]] = {
    "nsga2": ("nsga2", "constrained"),
    "nsga2-penalty": ("nsga2", "penalty"),
    "nsga2-unconstrained": ("nsga2", "unconstrained"),
    "random": ("random", "constrained"),
    "optuna-nsga2": ("optuna-nsga2", "constrained"),
    "optuna-tpe": ("optuna-tpe", "constrained"),
}



class UnknownMethod(InputError):
    """A method name that is not in :data:`METHODS` (``bo`` included: not implemented)."""


def check_methods(names: Sequence[str]) -> tuple[str, ...]:
    """Validate method names, ``optuna`` standing for both Optuna samplers; in order, once.

    Raises
    ------
    UnknownMethod
        A name not in :data:`METHODS`; ``bo`` (Bayesian optimization) is named as not
        implemented in this version rather than skipped.
    """
    methods = tuple(dict.fromkeys(
        n for m in names for n in (("optuna-nsga2", "optuna-tpe") if m == "optuna" else (m,))))
    if "bo" in methods:
        raise UnknownMethod("method bo (Bayesian optimization) is not implemented in this "
                            "version; known: " + ", ".join((*METHODS, "optuna")))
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


def reference_grid(cfg: Config, criterion: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The passive points ``(B [Nms/rad], K [Nm/rad])`` of an ``n x n`` log grid of the box."""
    B, K = np.meshgrid(*gain_grid(cfg, n))
    B, K = B.ravel(), K.ravel()
    keep = is_passive(cfg, B, K, criterion)
    return B[keep], K[keep]


def _run_grid(ledger: Ledger, cfg: Config, spec: SweepSpec, criterion: str, grid: int,
              executor: Executor, progress: TextIO | None) -> None:
    B, K = reference_grid(cfg, criterion, grid)
    pop, G, seed = spec.pop, spec.generations, cfg.optim.seed
    in_flight: dict[int, tuple[str, int]] = {}
    for population in spec.populations:
        subjects = sample_subjects(np.random.default_rng(spec.subject_seed), spec.subjects,
                                   population)
        for s in range(spec.subjects):
            done = {r["point"] for r in ledger.reference_points(population, s)}
            one = subjects.take([s])
            keys = {j: (seed, 1 + (j // pop) % G, j % pop) for j in range(B.size)
                    if j not in done}
            reqs = [EvalRequest(-1, 0, j, float(B[j]), float(K[j]), key, one,
                                scatter_seed=scatter_seed(key, spec.subject_seed, s))
                    for j, key in keys.items()]
            if reqs:
                in_flight[executor.submit(cfg, reqs, False)] = (population, s)
    total = len(in_flight)
    while in_flight:
        for handle, outcomes, exc in executor.wait_any():
            population, s = in_flight.pop(handle)
            if exc is not None:
                raise exc
            ledger.add_reference_points(
                {"population": population, "subject": s, "point": o.request.individual,
                 "B": o.request.B, "K": o.request.K, "tau_rms": o.tau_rms,
                 "T_total": o.T_total, "completed": o.completed, "unstable": o.unstable,
                 "reason": o.reason} for o in outcomes)
            if progress is not None:
                print(f"reference grid: {total - len(in_flight)}/{total} subjects "
                      f"({len(outcomes)} passive grid points each)", file=progress, flush=True)


def _refused(ledger: Ledger, run_id: int) -> int:
    ckpt = ledger.latest_checkpoint(run_id)
    return 0 if ckpt is None else int(getattr(pickle.loads(ckpt[1]), "refused", 0))


def _median_or_none(values: Sequence[float]) -> float | None:
    m = float(np.median(values)) if len(values) else math.inf
    return m if math.isfinite(m) else None


def _analyse(ledger: Ledger, methods: Sequence[str], budget: int, criterion: str
             ) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    runs = ledger.sweep_runs()
    grid_rows = ledger.reference_points(completed=True)
    ref: dict[tuple[str, int], tuple[np.ndarray, float]] = {}
    for key in {(r["population"], r["subject"]) for r in grid_rows}:
        F = np.array([[r["tau_rms"], r["T_total"]] for r in grid_rows
                      if (r["population"], r["subject"]) == key])
        point = F.max(axis=0) + 0.05 * (F.max(axis=0) - F.min(axis=0))
        ref[key] = (point, hypervolume(F, point))
    summary, curves = [], {}
    for method in methods:
        opt, mode = METHODS[method]
        ids = [rid for rid, k in runs.items() if k["optimizer"] == opt and k["mode"] == mode
               and k["criterion"] == criterion]
        fractions, to90, non_passive, refused = [], [], 0, 0
        for rid in ids:
            k = runs[rid]
            point, hv_ref = ref[(k["population"], k["subject"])]
            rows = ledger.evaluations(rid)[:budget]
            ok = np.array([r["completed"] and r["passive"] for r in rows])
            non_passive += sum(not r["passive"] for r in rows)
            F = np.array([[r["tau_rms"], r["T_total"]] for r in rows])
            F[~ok] = np.nan                    # inadmissible movements add no volume
            frac = hypervolume_curve(F, point) / hv_ref if hv_ref > 0 else np.zeros(len(F))
            fractions.append(frac)
            hit = np.flatnonzero(frac >= 0.9)
            to90.append(float(hit[0] + 1) if hit.size else math.inf)
            refused += _refused(ledger, rid)
        curve = np.array(fractions)
        curves[method] = curve
        final = curve[:, -1] if curve.size else np.array([])
        summary.append({
            "method": method, "subjects": len(ids),
            "hv_fraction_median": float(np.median(final)) if final.size else None,
            "reached_90pct_share": float(np.mean(np.isfinite(to90))) if to90 else None,
            "movements_to_90pct_median": _median_or_none(to90),
            "non_passive_executed": int(non_passive),
            "refused_before_simulation": int(refused)})
    return summary, curves


def _figure(curves: dict[str, np.ndarray], path: Path, rng: np.random.Generator,
            n_boot: int, title: str) -> None:
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    for i, (method, c) in enumerate(curves.items()):
        if c.size == 0:
            continue
        k = np.arange(1, c.shape[1] + 1)
        m, lo, hi = bootstrap_mean_ci(c, rng, n_boot)
        ax.plot(k, m, color=f"C{i}", label=method)
        ax.fill_between(k, lo, hi, color=f"C{i}", alpha=0.2)
    ax.axhline(0.9, color="k", ls=":", lw=1, label="90 % of the reference")
    ax.set_xlabel("movements spent")
    ax.set_ylabel("hypervolume / reference hypervolume")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)


def _markdown(summary: list[dict[str, Any]], budget: int, n: int, criterion: str) -> str:
    lines = [f"Methods side by side: {n} subjects, {budget} movements each, boundary "
             f"'{criterion}'; hypervolume fraction = final hypervolume of the passive, "
             "completed movements over that of the dense passive grid.", "",
             "| method | subjects | hv fraction (median) | reached 90 % | movements to 90 % "
             "(median) | non-passive executed | refused before simulation |",
             "|---|---|---|---|---|---|---|"]
    for s in summary:
        hv = "-" if s["hv_fraction_median"] is None else f"{s['hv_fraction_median']:.3f}"
        r90 = s["reached_90pct_share"]
        share = "-" if r90 is None else f"{100 * r90:.0f} %"
        mv = "not reached" if s["movements_to_90pct_median"] is None else \
            f"{s['movements_to_90pct_median']:.0f}"
        lines.append(f"| {s['method']} | {s['subjects']} | {hv} | {share} | {mv} | "
                     f"{s['non_passive_executed']} | {s['refused_before_simulation']} |")
    return "\n".join(lines)


def methods_comparison(cfg: Config, out: Path, methods: Sequence[str], n_subjects: int = 4,
                       budget: int = 50, population: str = "healthy", subject_seed: int = 1,
                       grid: int = 16, criterion: str | None = None, *,
                       processes: int | None = None, workers: int | None = None,
                       scheduler: str | None = None, executor: Executor | None = None,
                       n_boot: int = 2000, boot_seed: int = 0,
                       progress: TextIO | None = None) -> MethodsResult:
    """Run every method on ``n_subjects`` subjects for ``budget`` movements and score them.

    Writes ``ledger.sqlite`` and ``evaluations.parquet`` (the sweep), ``methods.json``,
    ``methods.md`` and ``methods_hv.png`` (hypervolume fraction versus movements, mean over
    subjects with a 95 % bootstrap band) to ``out``. ``methods`` are checked first
    (:func:`check_methods`: an unknown one, or ``bo``, raises :class:`UnknownMethod`). The
    sweep and the reference grid run on ``executor`` if given (the caller closes it), else on
    one made of ``processes``, ``workers`` or ``scheduler``
    (:func:`optim.scale.executors.make_executor`); the folder's lock is held throughout.
    """
    methods = check_methods(methods)
    criterion = criterion or cfg.passivity.criterion
    pop = cfg.optim.pop_size
    spec = SweepSpec(subjects=n_subjects, populations=(population,),
                     subject_seed=subject_seed, seeds=1,
                     modes=tuple(dict.fromkeys(METHODS[m][1] for m in methods)),
                     criteria=(criterion,),
                     optimizers=tuple(dict.fromkeys(METHODS[m][0] for m in methods)),
                     generations=math.ceil(budget / pop), pop=pop, traces="none")
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        # one executor for the sweep and the reference grid
        with executor_for(executor, processes, workers, scheduler) as ex:
            run_sweep(out, spec, cfg, executor=ex, progress=progress)
            with Ledger(out / LEDGER_NAME, create=False) as ledger:
                _run_grid(ledger, spec.config(cfg), spec, criterion, grid, ex, progress)
                summary, curves = _analyse(ledger, methods, budget, criterion)
    rng = np.random.default_rng(boot_seed)
    files = {"json": out / "methods.json", "md": out / "methods.md",
             "figure": out / "methods_hv.png"}
    md = _markdown(summary, budget, n_subjects, criterion)
    files["json"].write_text(json.dumps(summary, indent=2) + "\n")
    files["md"].write_text(md + "\n")
    _figure(curves, files["figure"], rng, n_boot,
            f"{n_subjects} {population} subjects, {budget} movements, boundary '{criterion}'"
            "; mean and 95 % bootstrap CI over subjects")
    return MethodsResult(summary, md, files)

