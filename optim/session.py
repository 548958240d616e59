"""One optimization session in an output folder: the main job behind ``wristsim optimize``.

Writes to the folder: ``ledger.sqlite`` (every movement, checkpoints), ``run<ID>.rrd`` (Rerun
recording, rebuilt from the ledger on resume so it always holds the whole run),
``run<ID>_fig6.png`` (gains and metrics per generation, last generation on the Z-width
plane) and ``run<ID>_fig5.png`` (torque profiles, first and last generation).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.protocol import EvalOutcome
from optim.repair import check_box_has_passive
from optim.report import generation_figure, pareto_rows, progress_line, torque_figure
from optim.runner import Run, drive, subject_record
from wristsim.config import Config
from wristsim.figures import boundary_curves
from wristsim.subjects import sample_subjects
from wristsim.viz import RerunLogger

__all__ = ["open_logger", "optimize", "pareto_table", "validate"]


def validate(cfg: Config) -> None:
    """Refuse, before anything is written, what no run could start with."""
    if cfg.optim.mode == "constrained":
        check_box_has_passive(cfg, cfg.passivity.criterion)


def open_logger(cfg: Config, rrd: Path, serve: bool = False, connect: str | None = None,
                labels: tuple[str, ...] = ()) -> RerunLogger:
    """A Rerun logger with the blueprint and each run's static boundary curves."""
    viz = RerunLogger(rrd=rrd, serve=serve, connect=connect)
    viz.log_blueprint()
    curves = boundary_curves(cfg)
    for label in labels:
        viz.log_boundaries(label, curves)
    return viz


def log_rows(viz: RerunLogger, ledger: Ledger, label: str, rows: list[dict[str, Any]]) -> None:
    """Replay ledger rows (movements, then generation summaries) into a recording."""
    for g in sorted({r["generation"] for r in rows}):
        gen_rows = [r for r in rows if r["generation"] == g]
        for r in gen_rows:
            viz.log_movement(label, g, r["individual"],
                             ledger.trace(r["run_id"], g, r["individual"]))
        log_generation(viz, label, gen_rows, g)


def log_generation(viz: RerunLogger, label: str, rows: list[dict[str, Any]], g: int) -> None:
    """Log generation ``g`` (its evaluation ``rows``) to the Z-width and objective views."""
    viz.log_generation(label, g, *(np.array([r[k] for r in rows]) for k in
                                   ("B", "K", "tau_rms", "T_total", "unstable", "passive")))


def pareto_table(rows: list[dict[str, Any]]) -> str:
    """The Pareto set of a run's completed movements as a Markdown table."""
    lines = ["| generation | individual | B_y [Nms/rad] | K_y [Nm/rad] | tau_rms [Nm] | "
             "T_total [s] | passive |", "|---|---|---|---|---|---|---|"]
    for r in pareto_rows(rows):
        lines.append(f"| {r['generation']} | {r['individual']} | {r['B']:.4g} | {r['K']:.4g} | "
                     f"{r['tau_rms']:.4f} | {r['T_total']:.2f} | "
                     f"{'yes' if r['passive'] else 'no'} |")
    return "\n".join(lines)


def optimize(out: Path, cfg: Config | None = None, population: str = "healthy",
             subject_seed: int = 1, resume: int | None = None, generations: int | None = None,
             force: bool = False, rrd: str | None = None, serve: bool = False,
             connect: str | None = None, progress: TextIO | None = None) -> int:
    """Run (or resume) one optimization of one simulated subject; return its run id.

    Parameters
    ----------
    out : Path
        Output folder (created; for ``resume`` it must hold the ledger).
    cfg : Config, optional
        Required for a new run; for ``resume`` it defaults to the run's snapshot.
    population, subject_seed : str, int
        The subject: the first draw of ``sample_subjects(default_rng(subject_seed), 1, ...)``.
    resume : int, optional
        Run id to continue.
    generations : int, optional
        On resume: raise the run's generation count.
    force : bool
        On resume: accept a config that differs from the snapshot (recorded in the ledger).
    rrd, serve, connect
        Rerun sinks (default recording ``out/run<ID>.rrd``).
    progress : text stream, optional
        Where the per-generation lines go (stdout gets the final table).
    """
    if resume is None:
        if cfg is None:
            raise ValueError("a new run needs a config")
        validate(cfg)
        subjects = sample_subjects(np.random.default_rng(subject_seed), 1, population)
        out.mkdir(parents=True, exist_ok=True)
        ledger = Ledger(out / LEDGER_NAME)
        run = Run.create(ledger, cfg, cfg.optim.mode, cfg.passivity.criterion, cfg.optim.seed,
                         subject_record(subjects, population, subject_seed, 0))
    else:
        ledger = Ledger(out / LEDGER_NAME)
        run = Run.resume(ledger, resume, cfg, generations=generations, force=force)
    label = f"run{run.run_id}"
    rrd_path = Path(rrd) if rrd else out / f"{label}.rrd"
    viz = open_logger(run.cfg, rrd_path, serve, connect, (label,))
    if viz.url and progress is not None:
        print(f"Rerun web viewer: {viz.url}", file=progress, flush=True)
    done = ledger.evaluations(run.run_id)
    log_rows(viz, ledger, label, [r for r in done if r["generation"] <= run.done_generations])

    def on_outcome(r: Run, outcome: EvalOutcome) -> None:
        if outcome.trace is not None:
            viz.log_movement(label, outcome.request.generation, outcome.request.individual,
                             outcome.trace)

    def on_generation(r: Run, rows: list[dict[str, Any]]) -> None:
        log_generation(viz, label, rows, r.done_generations)
        if progress is not None:
            print(progress_line(rows, r.done_generations, r.generations), file=progress,
                  flush=True)

    try:
        drive([run], SimEvaluator(run.cfg), on_generation=on_generation, on_outcome=on_outcome)
    finally:
        viz.close()
    rows = ledger.evaluations(run.run_id)
    print(f"run {run.run_id} ({run.mode}, criterion {run.criterion}, seed {run.seed}): "
          f"{len(rows)} movements in {out / LEDGER_NAME}")
    print(pareto_table(rows))
    fig6 = out / f"{label}_fig6.png"
    fig5 = out / f"{label}_fig5.png"
    generation_figure(run.cfg, {run.mode: [rows]}, fig6)
    last = max(r["generation"] for r in rows)
    torque_figure(ledger, {"1st generation": [(run.run_id, 1)],
                           f"generation {last}": [(run.run_id, last)]}, fig5)
    print(f"wrote {fig6}, {fig5}, {rrd_path}")
    ledger.close()
    return run.run_id
