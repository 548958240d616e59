"""One optimization session in an output folder: the main job behind ``wristsim optimize``.

Writes to the folder: ``ledger.sqlite`` (every movement, checkpoints), ``run<ID>.rrd`` (Rerun
recording, rebuilt from the ledger on resume so it always holds the whole run),
``run<ID>_fig6.png`` (gains and metrics per generation, last generation on the Z-width
plane) and ``run<ID>_fig5.png`` (torque profiles, first and last generation). Returns what
it did (:class:`OptimizeResult`); the command line prints it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from optim.evaluator import SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger
from optim.lock import FolderLock
from optim.paper.report import fig5_from_ledger, fig6_from_rows, progress_line
from optim.paper.views import RunViews
from optim.pareto import pareto_set
from optim.protocol import EvalOutcome
from optim.runner import Run, drive, subject_record
from wristsim.config import Config
from wristsim.sim.populations import sample_subjects
from wristsim.viz.server import RerunServer

__all__ = ["OptimizeResult", "optimize", "pareto_table"]


@dataclass(frozen=True)
class OptimizeResult:
    """What one :func:`optimize` call did.

    Attributes
    ----------
    run_id : int
    mode, criterion : str
    seed : int
    rows : list of dict
        Every movement of the run (ledger rows).
    files : dict of str to Path
        ``ledger``, ``rrd``, ``fig6``, ``fig5``.
    viewer : RerunServer or None
        With ``serve``: the web viewer, still serving the run (stop it with
        :meth:`RerunServer.stop`).
    """

    run_id: int
    mode: str
    criterion: str
    seed: int
    rows: list[dict[str, Any]] = field(repr=False)
    files: dict[str, Path]
    viewer: RerunServer | None = field(default=None, repr=False)

    @property
    def pareto(self) -> list[Mapping[str, Any]]:
        """The run's Pareto set (:func:`optim.pareto.pareto_set`)."""
        return pareto_set(self.rows)


def pareto_table(rows: list[Mapping[str, Any]]) -> str:
    """The Pareto set (:func:`optim.pareto.pareto_set`) of ledger rows as a Markdown table."""
    lines = ["| generation | individual | B_y [Nms/rad] | K_y [Nm/rad] | tau_rms [Nm] | "
             "T_total [s] | passive |", "|---|---|---|---|---|---|---|"]
    for r in pareto_set(rows):
        lines.append(f"| {r['generation']} | {r['individual']} | {r['B']:.4g} | {r['K']:.4g} | "
                     f"{r['tau_rms']:.4f} | {r['T_total']:.2f} | "
                     f"{'yes' if r['passive'] else 'no'} |")
    return "\n".join(lines)


def _open_run(out: Path, cfg: Config | None, population: str, subject_seed: int,
              resume: int | None, generations: int | None, force: bool) -> tuple[Ledger, Run]:
    """The folder's ledger and the run: a new one, or ``resume``'s (its ledger must exist)."""
    if resume is None:
        if cfg is None:
            raise ValueError("a new run needs a config")
        subjects = sample_subjects(np.random.default_rng(subject_seed), 1, population)
        ledger = Ledger(out / LEDGER_NAME)
        try:
            return ledger, Run.create(ledger, cfg, cfg.optim.mode, cfg.passivity.criterion,
                                      cfg.optim.seed,
                                      subject_record(subjects, population, subject_seed, 0))
        except BaseException:
            ledger.close()
            raise
    ledger = Ledger(out / LEDGER_NAME, create=False)
    try:
        return ledger, Run.resume(ledger, resume, cfg, generations=generations, force=force)
    except BaseException:
        ledger.close()
        raise


def optimize(out: Path, cfg: Config | None = None, population: str = "healthy",
             subject_seed: int = 1, resume: int | None = None, generations: int | None = None,
             force: bool = False, rrd: str | Path | None = None, serve: bool = False,
             connect: str | None = None, progress: TextIO | None = None) -> OptimizeResult:
    """Run (or resume) one optimization of one simulated subject.

    The folder's lock (:class:`optim.lock.FolderLock`) is held while the run is made: a
    second run on the same folder is refused (:class:`optim.lock.FolderBusy`).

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
        Rerun sinks (default recording ``out/run<ID>.rrd``). A served viewer is left running
        when the run ends (:attr:`OptimizeResult.viewer`; the caller stops it), so that its
        URL keeps showing the run.
    progress : text stream, optional
        Where the viewer's URL and the per-generation lines go.
    """
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        ledger, run = _open_run(out, cfg, population, subject_seed, resume, generations, force)
        with ledger:
            label = f"run{run.run_id}"
            rrd_path = Path(rrd) if rrd else out / f"{label}.rrd"
            views = RunViews(run.cfg, rrd_path, (label,), serve, connect)
            try:
                if views.url and progress is not None:
                    print(f"Rerun web viewer: {views.url}", file=progress, flush=True)
                _drive(ledger, run, views, label, progress)
            except BaseException:
                views.close()
                raise
            viewer = views.close(keep_serving=True)
            try:
                rows = ledger.evaluations(run.run_id)
                files = {"ledger": out / LEDGER_NAME, "rrd": rrd_path,
                         "fig6": out / f"{label}_fig6.png", "fig5": out / f"{label}_fig5.png"}
                fig6_from_rows(run.cfg, {run.mode: {_subject_label(run): rows}}, files["fig6"],
                               title=f"Fig. 6, run {run.run_id} ({run.mode})")
                last = max(r["generation"] for r in rows)
                fig5_from_ledger(ledger, {"1st generation": [(run.run_id, 1)],
                                          f"generation {last}": [(run.run_id, last)]},
                                 files["fig5"])
            except BaseException:
                if viewer is not None:
                    viewer.stop()
                raise
    return OptimizeResult(run.run_id, run.mode, run.criterion, run.seed, rows, files, viewer)


def _subject_label(run: Run) -> str:
    """The run's line in Fig. 6: its subject (the title names the run)."""
    info = run.subject_info
    return (f"{info.get('population', '')} subject {info.get('index', 0)} (subject seed "
            f"{info.get('subject_seed', '?')})")


def _drive(ledger: Ledger, run: Run, views: RunViews, label: str,
           progress: TextIO | None) -> None:
    """Replay what the ledger holds into the views, then drive the run to its end."""
    done = ledger.evaluations(run.run_id)
    views.replay(ledger, label, [r for r in done if r["generation"] <= run.done_generations])

    def on_outcome(r: Run, outcome: EvalOutcome) -> None:
        views.movement(label, outcome.request.generation, outcome.request.individual,
                       outcome.trace)

    def on_generation(r: Run, rows: list[dict[str, Any]]) -> None:
        views.generation(label, r.done_generations, rows)
        if progress is not None:
            print(progress_line(rows, r.done_generations, r.generations), file=progress,
                  flush=True)

    drive([run], SimEvaluator(run.cfg), on_generation=on_generation, on_outcome=on_outcome)
