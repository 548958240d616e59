"""``wristsim rig optimize``: the optimizer's runner and ledger with the rig evaluator.

One real movement per individual (:class:`hardware.evaluator.RigEvaluator`); the ledger
(``ledger.sqlite``) and the movement CSVs (``logs/``) in the output folder. A run stopped
at any point (operator, rig fault, killed process) continues in a later session with
``--resume RUN_ID``: the runner reuses every movement the ledger holds and runs the rest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hardware.emulator.faults import Fault
from hardware.evaluator import RigEvaluator
from hardware.loop import NonPassiveRefused, gate
from hardware.session import RigSession
from optim.ledger import LEDGER_NAME, Ledger
from optim.runner import Run, check_start, drive, resume_config, subject_record
from wristsim.config import Config
from wristsim.sim.populations import sample_subjects

__all__ = ["BENCHMARK_EVENT", "HARDWARE_KEYS", "rig_optimize"]

#: config keys a resumed rig session may change (the bus the rig is on today)
HARDWARE_KEYS = ("interface", "channel")
#: the ledger event that records a run's ``--allow-non-passive``
_ALLOW_EVENT = "rig: --allow-non-passive"
#: the ledger event that records a non-passive configured benchmark let through the gate
BENCHMARK_EVENT = "rig: benchmark"


def _check_mode(cfg: Config, allow_non_passive: bool) -> str | None:
    """Refuse a mode that may send non-passive controllers without ``allow_non_passive``.
    The fixed mode runs the configured benchmark (the paper's reference), which the gate lets
    through whatever the criterion says: returned is the note to record when the criterion
    rejects it (None if it is passive)."""
    mode = cfg.optim.mode
    if mode in ("unconstrained", "penalty") and not allow_non_passive:
        raise NonPassiveRefused(f"mode {mode!r} may send controllers the "
                                f"'{cfg.passivity.criterion}' criterion calls non-passive to "
                                "the rig: refused without --allow-non-passive")
    if mode == "fixed":                 # the benchmark: admitted, marked if rejected
        return gate(cfg, cfg.optim.fixed_B, cfg.optim.fixed_K).note
    return None


def rig_optimize(out: Path, cfg: Config | None = None, *, resume: int | None = None,
                 hardware: dict[str, Any] | None = None, population: str = "healthy",
                 subject_seed: int = 1, patient: str = "", faults: Sequence[Fault] = (),
                 allow_non_passive: bool = False, realtime: bool = True,
                 prompt: Callable[[str], str] | None = None,
                 progress: TextIO | None = None, rt_priority: int | None = None) -> int:
    """Run (or resume) an optimization on the rig; return the run id.

    Parameters
    ----------
    out : Path
        Output folder (the ledger and ``logs/``).
    cfg : Config
        Required for a new run; a resume uses the run's snapshot.
    resume : int, optional
        Run id to continue.
    hardware : dict, optional
        On resume: ``hardware.interface``/``channel`` of this session (recorded).
    population, subject_seed : the emulated rig's simulated subject (and the ledger's
        subject record; on a real rig ``patient`` labels the person).
    faults, realtime, rt_priority : see :class:`hardware.session.RigSession`.
    allow_non_passive : bool
        Unconstrained search on the rig (recorded in the ledger).
    prompt, progress : see :class:`hardware.evaluator.RigEvaluator`.

    Raises
    ------
    hardware.evaluator.MovementAborted, hardware.evaluator.SessionStopped
        The session ended before the run did (the ledger holds every scored movement).
    """
    if resume is None:
        if cfg is None:
            raise ValueError("a new run needs a config")
        _check_mode(cfg, allow_non_passive)            # before anything is written
        check_start(cfg, cfg.optim.mode, cfg.passivity.criterion)
    out.mkdir(parents=True, exist_ok=True)
    ledger = Ledger(out / LEDGER_NAME)
    try:
        if resume is None:
            run = _new_run(ledger, cfg, population, subject_seed, patient, allow_non_passive)
        else:
            run, allow_non_passive = _resumed_run(ledger, resume, hardware, allow_non_passive)
        label = run.subject_info.get("patient") or (
            f"{run.subject_info['population']}#{run.subject_info['subject_seed']}")
        ledger.event(run.run_id, f"rig session on {run.cfg.hardware.interface}:"
                     f"{run.cfg.hardware.channel}")
        note = _check_mode(run.cfg, True)
        if note is not None:
            ledger.event(run.run_id, f"{BENCHMARK_EVENT}: {note}")
            if progress is not None:
                print(note, file=progress, flush=True)
        with RigSession(run.cfg, faults, realtime, rt_priority=rt_priority) as session:
            evaluator = RigEvaluator(session, out / "logs", run.mode, run.criterion,
                                     allow_non_passive=allow_non_passive, prompt=prompt,
                                     progress=progress, subject_label=label)
            try:
                drive([run], evaluator, on_generation=_generation_report(progress))
            except Exception as exc:
                ledger.event(run.run_id, f"rig session stopped: {exc}")
                raise
        return run.run_id
    finally:
        ledger.close()


def _new_run(ledger: Ledger, cfg: Config, population: str, subject_seed: int, patient: str,
             allow_non_passive: bool) -> Run:
    """Create the run: its simulated subject (the emulated rig's), the person's label."""
    subjects = sample_subjects(np.random.default_rng(subject_seed), 1, population)
    record = subject_record(subjects, population, subject_seed, 0)
    record["patient"] = patient
    record["rig"] = True
    run = Run.create(ledger, cfg, cfg.optim.mode, cfg.passivity.criterion, cfg.optim.seed,
                     record, allow_non_passive=allow_non_passive)
    if allow_non_passive:
        ledger.event(run.run_id, f"{_ALLOW_EVENT}: controllers the criterion calls "
                     "non-passive may run on the rig")
    return run


def _resumed_run(ledger: Ledger, resume: int, hardware: dict[str, Any] | None,
                 allow_non_passive: bool) -> tuple[Run, bool]:
    """Resume a run with its snapshot (this session's bus recorded as a forced change) and
    whether it allows non-passive controllers (this session's flag or the run's)."""
    row = ledger.run(resume)
    snapshot = resume_config(row["config"])
    changes = {f"hardware.{k}": v for k, v in (hardware or {}).items()
               if k in HARDWARE_KEYS and getattr(snapshot.hardware, k) != v}
    cfg = resume_config(snapshot, overrides=changes)
    run = Run.resume(ledger, resume, cfg, force=bool(changes))
    allow_non_passive = allow_non_passive or row["allow_non_passive"]
    _check_mode(run.cfg, allow_non_passive)
    return run, allow_non_passive


def _generation_report(progress: TextIO | None) -> Callable[[Run, list[dict[str, Any]]], None]:
    """The runner's ``on_generation``: one line per finished generation on ``progress``."""

    def on_generation(r: Run, rows: list[dict[str, Any]]) -> None:
        if progress is not None:
            done = [x for x in rows if x["completed"]]
            best = (f", lowest tau_rms {min(x['tau_rms'] for x in done):.4f} Nm"
                    if done else "")
            print(f"generation {r.done_generations}/{r.generations} of run "
                  f"{r.run_id} done: {len(rows)} movements, {len(done)} completed"
                  f"{best}", file=progress, flush=True)

    return on_generation
