"""The paper's protocol (Sec. IV-A) per simulated subject, and its Table I.

For each subject: the fixed benchmark (``optim.fixed_B``, ``optim.fixed_K``) for
``optim.fixed_movements`` movements; an unconstrained NSGA-II run; a constrained one (the
paper's Algorithm 1 with the configured criterion); each run its own algorithm, reset. All
runs advance in lock-step, one MuJoCo batch per generation (:func:`optim.runner.drive`).

Table I (:mod:`wristsim.table1`) pools, for each stage, every movement of every subject (the
paper: "all subjects were taken into account in the same mean and deviation"): mean +- sd of
``tau_rms`` [Nm] and ``T_total`` [s], and the stage's movements whose controller the criterion
calls non-passive and those that went unstable.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.limits import COMPARE_MAX_SUBJECTS
from optim.lock import FolderLock
from optim.paper.report import fig5_from_ledger, fig6_from_rows, progress_line
from optim.paper.views import RunViews
from optim.protocol import EvalOutcome
from optim.runner import Run, check_start, drive, subject_record
from wristsim.config import Config
from wristsim.errors import InputError
from wristsim.sim.populations import sample_subjects
from wristsim.table1 import PAPER_STAGES, Column, Stage, markdown_table, num, pooled_row, write_csv

__all__ = ["COLUMNS", "MAX_SUBJECTS", "STAGES", "CompareResult", "compare", "records",
           "stage_pairs", "table_markdown", "table_rows"]

#: The paper's Table I rows, in order (also the panels of Fig. 5):
#: :data:`wristsim.table1.PAPER_STAGES`.
STAGES: tuple[Stage, ...] = PAPER_STAGES
#: The most subjects one ``compare`` runs (three runs each, all held in memory at once and
#: advanced in lock-step); a larger study is a sweep (``wristsim sweep``).
MAX_SUBJECTS = COMPARE_MAX_SUBJECTS
#: ``table1.csv``'s columns, in order.
COLUMNS = ("stage", "movements", "tau_rms_mean", "tau_rms_sd", "T_total_mean", "T_total_sd",
           "non_passive", "unstable")


@dataclass(frozen=True)
class CompareResult:
    """Table I (:func:`table_rows`), its Markdown, and the files written."""

    rows: list[dict[str, Any]]
    markdown: str
    files: dict[str, Path]


def records(ledger: Ledger) -> list[dict[str, Any]]:
    """The ledger's movements as Table I records, ``subject`` the subject's index."""
    return [{**e, "subject": e["subject_info"].get("index", 0)}
            for e in ledger.table1_records()]


def table_rows(movements: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table I from movement records (:func:`records`): per stage of :data:`STAGES`, mean +-
    sd (ddof 1) and counts of its movements (:func:`wristsim.table1.pooled_row`)."""
    return [{k: r[k] for k in COLUMNS} for r in (pooled_row(st, movements) for st in STAGES)]


def _mean_sd(r: dict[str, Any], key: str, spec: str) -> str:
    return f"{num(r[f'{key}_mean'], spec)} +- {num(r[f'{key}_sd'], spec)}"


def table_markdown(rows: list[dict[str, Any]], cfg: Config, n_subjects: int) -> str:
    """Table I as Markdown, with a line saying how it was made."""
    columns = [Column("stage", lambda r: r["stage"]),
               Column("movements", lambda r: str(r["movements"])),
               Column("tau_rms [Nm]", lambda r: _mean_sd(r, "tau_rms", ".3f")),
               Column("T_total [s]", lambda r: _mean_sd(r, "T_total", ".2f")),
               Column("non-passive", lambda r: str(r["non_passive"])),
               Column("unstable", lambda r: str(r["unstable"]))]
    return (f"Table I layout: {n_subjects} simulated subjects, {cfg.optim.generations} "
            f"generations x {cfg.optim.pop_size} individuals, constrained by the "
            f"'{cfg.passivity.criterion}' criterion; mean +- sd over all movements of the "
            "stage.\n\n" + markdown_table(rows, columns))


def compare(cfg: Config, out: Path, n_subjects: int = 3, population: str = "healthy",
            subject_seed: int = 1, rrd: str | Path | None = None,
            progress: TextIO | None = None) -> CompareResult:
    """Run the protocol for ``n_subjects`` subjects and write Table I and its figures.

    Writes to ``out`` (created): ``ledger.sqlite``, ``table1.md``, ``table1.csv``,
    ``fig6.png`` (unconstrained and constrained, one line per subject), ``fig5.png`` (torque
    profiles of the five stages) and ``recording.rrd``.
    """
    if not 1 <= n_subjects <= MAX_SUBJECTS:
        raise InputError(f"compare needs 1 to {MAX_SUBJECTS} subjects, got {n_subjects}")
    check_start(cfg, "constrained", cfg.passivity.criterion)    # before any run is created
    subjects = sample_subjects(np.random.default_rng(subject_seed), n_subjects, population)
    out.mkdir(parents=True, exist_ok=True)
    files = {"table1.md": out / "table1.md", "table1.csv": out / "table1.csv",
             "fig6": out / "fig6.png", "fig5": out / "fig5.png", "ledger": out / LEDGER_NAME,
             "rrd": Path(rrd) if rrd else out / "recording.rrd"}
    with FolderLock(out), Ledger(files["ledger"]) as ledger:
        runs: list[Run] = []
        for i in range(n_subjects):
            subject = subject_record(subjects, population, subject_seed, i)
            for mode in ("fixed", "unconstrained", "constrained"):
                runs.append(Run.create(ledger, cfg, mode, cfg.passivity.criterion,
                                       cfg.optim.seed, subject))
        _drive(cfg, runs, files["rrd"], progress)
        movements = records(ledger)
        rows = table_rows(movements)
        md = table_markdown(rows, cfg, n_subjects)
        files["table1.md"].write_text(md + "\n")
        write_csv(files["table1.csv"], rows)
        fig6_from_rows(cfg, {m: {f"subject {r.subject_info['index']}":
                                 ledger.evaluations(r.run_id) for r in runs if r.mode == m}
                             for m in ("unconstrained", "constrained")}, files["fig6"],
                       title=f"Fig. 6, {n_subjects} {population} subjects (subject seed "
                             f"{subject_seed}), '{cfg.passivity.criterion}' boundary")
        fig5_from_ledger(ledger, {st.label: stage_pairs(st, movements) for st in STAGES},
                         files["fig5"])
    return CompareResult(rows, md, files)


def _drive(cfg: Config, runs: list[Run], rrd: Path, progress: TextIO | None) -> None:
    """Drive every run in lock-step, streamed to the recording ``rrd``."""
    views = RunViews(cfg, rrd, tuple(f"run{r.run_id}" for r in runs))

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


def stage_pairs(stage: Stage, movements: list[dict[str, Any]]) -> list[tuple[int, int]]:
    """``(run_id, generation)`` of the stage's movements, in order."""
    out: list[tuple[int, int]] = []
    for i in stage.select(movements):
        pair = (movements[i]["run_id"], movements[i]["generation"])
        if pair not in out:
            out.append(pair)
    return out
