"""The paper's protocol (Sec. IV-A) per simulated subject, and its Table I.

For each subject: the fixed benchmark (``optim.fixed_B``, ``optim.fixed_K``) for
``optim.fixed_movements`` movements; an unconstrained NSGA-II run; a constrained one (the
paper's Algorithm 1 with the configured criterion); each run its own algorithm, reset. All
runs advance in lock-step, one MuJoCo batch per generation (:func:`optim.runner.drive`).

Table I pools, for each stage, every movement of every subject (the paper: "all subjects
were taken into account in the same mean and deviation"): mean +- sd of ``tau_rms`` [Nm]
and ``T_total`` [s]. Per mode it also counts the movements whose controller the criterion
calls non-passive and those that went unstable.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.report import generation_figure, progress_line, torque_figure
from optim.runner import Run, drive, subject_record
from optim.session import log_generation, open_logger, validate
from wristsim.config import Config
from wristsim.subjects import sample_subjects

__all__ = ["STAGES", "compare", "table_rows"]

STAGES = ("No optimization", "1st gen. unconstrained", "last gen. unconstrained",
          "1st gen. constrained", "last gen. constrained")


def table_rows(ledger: Ledger, runs: list[Run]) -> list[dict[str, Any]]:
    """Table I rows plus per-mode counts, from the ledger."""
    def pooled(mode: str, which: str) -> list[dict[str, Any]]:
        rows = []
        for r in runs:
            if r.mode != mode:
                continue
            gen = 1 if which == "first" else r.generations
            rows += ledger.evaluations(r.run_id, gen)
        return rows

    sel = {STAGES[0]: pooled("fixed", "first"),
           STAGES[1]: pooled("unconstrained", "first"),
           STAGES[2]: pooled("unconstrained", "last"),
           STAGES[3]: pooled("constrained", "first"),
           STAGES[4]: pooled("constrained", "last")}
    out = []
    for stage, rows in sel.items():
        mode = ("fixed" if "No" in stage else
                "unconstrained" if "unconstrained" in stage else "constrained")
        all_rows = [e for r in runs if r.mode == mode for e in ledger.evaluations(r.run_id)]
        tau = np.array([r["tau_rms"] for r in rows])
        T = np.array([r["T_total"] for r in rows])
        out.append({
            "stage": stage, "movements": len(rows),
            "tau_rms_mean": tau.mean(), "tau_rms_sd": tau.std(ddof=1) if tau.size > 1 else 0.0,
            "T_total_mean": T.mean(), "T_total_sd": T.std(ddof=1) if T.size > 1 else 0.0,
            "mode_movements": len(all_rows),
            "mode_non_passive": sum(not e["passive"] for e in all_rows),
            "mode_unstable": sum(e["unstable"] for e in all_rows)})
    return out


def _markdown(rows: list[dict[str, Any]], cfg: Config, n_subjects: int) -> str:
    lines = [f"Table I layout: {n_subjects} simulated subjects, {cfg.optim.generations} "
             f"generations x {cfg.optim.pop_size} individuals, constrained by the "
             f"'{cfg.passivity.criterion}' criterion; mean +- sd over all movements of the "
             "stage.", "",
             "| stage | movements | tau_rms [Nm] | T_total [s] | non-passive (mode) | "
             "unstable (mode) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['stage']} | {r['movements']} | {r['tau_rms_mean']:.3f} +- "
                     f"{r['tau_rms_sd']:.3f} | {r['T_total_mean']:.2f} +- {r['T_total_sd']:.2f}"
                     f" | {r['mode_non_passive']} of {r['mode_movements']} | "
                     f"{r['mode_unstable']} of {r['mode_movements']} |")
    return "\n".join(lines)


def compare(cfg: Config, out: Path, n_subjects: int = 3, population: str = "healthy",
            subject_seed: int = 1, rrd: str | None = None, progress: TextIO | None = None
            ) -> list[dict[str, Any]]:
    """Run the protocol for ``n_subjects`` subjects; write and print Table I; return its rows.

    Writes to ``out``: ``ledger.sqlite``, ``table1.md``, ``table1.csv``, ``fig6.png``
    (unconstrained and constrained, one line per subject), ``fig5.png`` (torque profiles
    of the five stages) and ``recording.rrd``.
    """
    constrained = cfg.with_overrides({"optim.mode": "constrained"})
    validate(constrained)
    subjects = sample_subjects(np.random.default_rng(subject_seed), n_subjects, population)
    out.mkdir(parents=True, exist_ok=True)
    ledger = Ledger(out / LEDGER_NAME)
    runs: list[Run] = []
    for i in range(n_subjects):
        subject = subject_record(subjects, population, subject_seed, i)
        for mode in ("fixed", "unconstrained", "constrained"):
            runs.append(Run.create(ledger, cfg, mode, cfg.passivity.criterion,
                                   cfg.optim.seed, subject))
    labels = tuple(f"run{r.run_id}" for r in runs)
    viz = open_logger(cfg, Path(rrd) if rrd else out / "recording.rrd", labels=labels)

    def on_outcome(run: Run, outcome) -> None:
        if outcome.trace is not None:
            viz.log_movement(f"run{run.run_id}", outcome.request.generation,
                             outcome.request.individual, outcome.trace)

    def on_generation(run: Run, rows: list[dict[str, Any]]) -> None:
        log_generation(viz, f"run{run.run_id}", rows, run.done_generations)
        if progress is not None and run.mode != "fixed":
            print(progress_line(rows, run.done_generations, run.generations,
                                f"subject {run.subject_info['index']} {run.mode:>13} "),
                  file=progress, flush=True)

    try:
        drive(runs, SimEvaluator(cfg), on_generation=on_generation, on_outcome=on_outcome)
    finally:
        viz.close()
    rows = table_rows(ledger, runs)
    md = _markdown(rows, cfg, n_subjects)
    (out / "table1.md").write_text(md + "\n")
    with (out / "table1.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    generation_figure(cfg, {m: [ledger.evaluations(r.run_id) for r in runs if r.mode == m]
                            for m in ("unconstrained", "constrained")}, out / "fig6.png")
    last = cfg.optim.generations
    stage_pairs = {STAGES[0]: [(r.run_id, 1) for r in runs if r.mode == "fixed"],
                   STAGES[1]: [(r.run_id, 1) for r in runs if r.mode == "unconstrained"],
                   STAGES[2]: [(r.run_id, last) for r in runs if r.mode == "unconstrained"],
                   STAGES[3]: [(r.run_id, 1) for r in runs if r.mode == "constrained"],
                   STAGES[4]: [(r.run_id, last) for r in runs if r.mode == "constrained"]}
    torque_figure(ledger, stage_pairs, out / "fig5.png")
    ledger.close()
    print(md)
    print(f"\nwrote {out / 'table1.md'}, {out / 'table1.csv'}, {out / 'fig6.png'}, "
          f"{out / 'fig5.png'}, {out / LEDGER_NAME}")
    return rows
