"""The paper's protocol (Sec. IV-A) per simulated subject, and its Table I.

For each subject: the fixed benchmark (``optim.fixed_B``, ``optim.fixed_K``) for
``optim.fixed_movements`` movements; an unconstrained NSGA-II run; a constrained one (the
paper's Algorithm 1 with the configured criterion); each run its own algorithm, reset. All
runs advance in lock-step, one MuJoCo batch per generation (:func:`optim.runner.drive`).

Table I pools, for each stage, every movement of every subject (the paper: "all subjects
were taken into account in the same mean and deviation"): mean +- sd of ``tau_rms`` [Nm]
and ``T_total`` [s], and the stage's movements whose controller the criterion calls
non-passive and those that went unstable.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.paper.report import generation_figure, progress_line, torque_figure
from optim.paper.views import RunViews
from optim.protocol import EvalOutcome
from optim.repair import check_box_has_passive
from optim.runner import Run, drive, subject_record
from wristsim.config import Config
from wristsim.sim.subjects import sample_subjects

__all__ = ["STAGES", "CompareResult", "Stage", "compare", "table_markdown", "table_rows"]


@dataclass(frozen=True)
class Stage:
    """One row of Table I: the movements of one generation of every run of one mode."""

    label: str
    mode: str           #: ``fixed``, ``unconstrained`` or ``constrained``
    last: bool          #: the run's last generation (else its first)

    def pairs(self, runs: list[Run]) -> list[tuple[int, int]]:
        """``(run_id, generation)`` of the stage's movements among ``runs``."""
        return [(r.run_id, r.generations if self.last else 1) for r in runs
                if r.mode == self.mode]


#: The paper's Table I rows, in order (also the panels of Fig. 5).
STAGES: tuple[Stage, ...] = (
    Stage("No optimization", "fixed", last=False),
    Stage("1st gen. unconstrained", "unconstrained", last=False),
    Stage("last gen. unconstrained", "unconstrained", last=True),
    Stage("1st gen. constrained", "constrained", last=False),
    Stage("last gen. constrained", "constrained", last=True),
)


@dataclass(frozen=True)
class CompareResult:
    """Table I (:func:`table_rows`), its Markdown, and the files written."""

    rows: list[dict[str, Any]]
    markdown: str
    files: dict[str, Path]


def table_rows(ledger: Ledger, runs: list[Run]) -> list[dict[str, Any]]:
    """Table I from the ledger: per stage, mean +- sd (ddof 1) and counts of its movements."""
    out = []
    for stage in STAGES:
        rows = [e for run_id, g in stage.pairs(runs) for e in ledger.evaluations(run_id, g)]
        tau = np.array([r["tau_rms"] for r in rows])
        T = np.array([r["T_total"] for r in rows])
        out.append({
            "stage": stage.label, "movements": len(rows),
            "tau_rms_mean": tau.mean(), "tau_rms_sd": tau.std(ddof=1) if tau.size > 1 else 0.0,
            "T_total_mean": T.mean(), "T_total_sd": T.std(ddof=1) if T.size > 1 else 0.0,
            "non_passive": sum(not e["passive"] for e in rows),
            "unstable": sum(e["unstable"] for e in rows)})
    return out


def table_markdown(rows: list[dict[str, Any]], cfg: Config, n_subjects: int) -> str:
    """Table I as Markdown, with a line saying how it was made."""
    lines = [f"Table I layout: {n_subjects} simulated subjects, {cfg.optim.generations} "
             f"generations x {cfg.optim.pop_size} individuals, constrained by the "
             f"'{cfg.passivity.criterion}' criterion; mean +- sd over all movements of the "
             "stage.", "",
             "| stage | movements | tau_rms [Nm] | T_total [s] | non-passive | unstable |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['stage']} | {r['movements']} | {r['tau_rms_mean']:.3f} +- "
                     f"{r['tau_rms_sd']:.3f} | {r['T_total_mean']:.2f} +- {r['T_total_sd']:.2f}"
                     f" | {r['non_passive']} | {r['unstable']} |")
    return "\n".join(lines)


def compare(cfg: Config, out: Path, n_subjects: int = 3, population: str = "healthy",
            subject_seed: int = 1, rrd: str | Path | None = None,
            progress: TextIO | None = None) -> CompareResult:
    """Run the protocol for ``n_subjects`` subjects and write Table I and its figures.

    Writes to ``out`` (created): ``ledger.sqlite``, ``table1.md``, ``table1.csv``,
    ``fig6.png`` (unconstrained and constrained, one line per subject), ``fig5.png`` (torque
    profiles of the five stages) and ``recording.rrd``.
    """
    if n_subjects < 1:
        raise ValueError(f"compare needs at least one subject, got {n_subjects}")
    check_box_has_passive(cfg, cfg.passivity.criterion)       # the constrained runs need it
    subjects = sample_subjects(np.random.default_rng(subject_seed), n_subjects, population)
    out.mkdir(parents=True, exist_ok=True)
    files = {"table1.md": out / "table1.md", "table1.csv": out / "table1.csv",
             "fig6": out / "fig6.png", "fig5": out / "fig5.png", "ledger": out / LEDGER_NAME,
             "rrd": Path(rrd) if rrd else out / "recording.rrd"}
    with Ledger(files["ledger"]) as ledger:
        runs: list[Run] = []
        for i in range(n_subjects):
            subject = subject_record(subjects, population, subject_seed, i)
            for mode in ("fixed", "unconstrained", "constrained"):
                runs.append(Run.create(ledger, cfg, mode, cfg.passivity.criterion,
                                       cfg.optim.seed, subject))
        views = RunViews(cfg, files["rrd"], tuple(f"run{r.run_id}" for r in runs))

        def on_outcome(run: Run, outcome: EvalOutcome) -> None:
            views.movement(f"run{run.run_id}", outcome.request.generation,
                           outcome.request.individual, outcome.trace)

        def on_generation(run: Run, rows: list[dict[str, Any]]) -> None:
            views.generation(f"run{run.run_id}", run.done_generations, rows)
            if progress is not None and run.mode != "fixed":
                print(progress_line(rows, run.done_generations, run.generations,
                                    f"subject {run.subject_info['index']} {run.mode:>13} "),
                      file=progress, flush=True)

        try:
            drive(runs, SimEvaluator(cfg), on_generation=on_generation, on_outcome=on_outcome)
        finally:
            views.close()
        rows = table_rows(ledger, runs)
        md = table_markdown(rows, cfg, n_subjects)
        files["table1.md"].write_text(md + "\n")
        with files["table1.csv"].open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        generation_figure(cfg, {m: [ledger.evaluations(r.run_id) for r in runs if r.mode == m]
                                for m in ("unconstrained", "constrained")}, files["fig6"])
        torque_figure(ledger, {st.label: st.pairs(runs) for st in STAGES}, files["fig5"])
    return CompareResult(rows, md, files)
