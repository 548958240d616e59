"""The rig's evaluator: one real movement per request, the operator in the loop.

Implements :class:`optim.protocol.Evaluator` over a :class:`hardware.session.RigSession`.
For each request: the gains are checked against the run's passivity criterion (a
non-passive controller is refused unless the run allows it); the operator is asked to start
the movement (``auto``: no prompt); the configured benchmark (``optim.fixed_B``,
``optim.fixed_K``, the paper's reference) passes the gate whatever the criterion says, marked
in the movement log (``gate``) and the summary line when the criterion rejects it; the
movement runs; its CSV goes to ``logs/`` next to the
ledger; a one-line summary is printed; the outcome is yielded, and the runner writes it to
the ledger before the next movement starts.

A movement stopped by a fault of the rig (:data:`hardware.supervisor.RIG_FAULTS`: bus,
drive, sensor, operator abort) says nothing about the controller: it is not yielded;
:class:`MovementAborted` is raised instead and the run continues, with that individual run
again, when it is resumed (its log is kept as ``..._stoppedN.csv``). A stop the controller
caused (limits, energy, instability) is scored as an unstable movement.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TextIO

from hardware.session import RigSession
from hardware.supervisor import RIG_FAULTS
from optim.protocol import EvalOutcome, EvalRequest

__all__ = ["MovementAborted", "RigEvaluator", "SessionStopped", "log_name"]


class MovementAborted(RuntimeError):
    """A movement was stopped by a fault of the rig (or the operator): not scored."""

    def __init__(self, request: EvalRequest, reason: str, log: Path) -> None:
        super().__init__(f"run {request.run_id} generation {request.generation} individual "
                         f"{request.individual}: stopped by {reason} (log {log}); the "
                         "movement is not scored and runs again on resume")
        self.request, self.reason, self.log = request, reason, log


class SessionStopped(RuntimeError):
    """The operator ended the session at a prompt."""


def log_name(req: EvalRequest) -> str:
    """File name of a request's movement log."""
    return f"run{req.run_id}_g{req.generation:02d}_i{req.individual:02d}.csv"


class RigEvaluator:
    """Evaluate requests on the rig, one movement each (see the module notes).

    Parameters
    ----------
    session : RigSession
    log_dir : Path
        Where the movement CSVs go (``logs/`` beside the ledger).
    mode, criterion : str
        The run's mode and passivity criterion (written into each log).
    allow_non_passive : bool
        Let controllers the criterion calls non-passive run (unconstrained search).
    prompt : callable, optional
        ``prompt(text) -> str`` asked before each movement; an answer starting with ``q``
        ends the session. None: no prompt (``--auto``).
    progress : text stream, optional
        Where the one-line summaries go.
    """

    def __init__(self, session: RigSession, log_dir: Path, mode: str, criterion: str, *,
                 allow_non_passive: bool = False, prompt: Callable[[str], str] | None = None,
                 progress: TextIO | None = None, subject_label: str = "") -> None:
        self.session, self.log_dir = session, Path(log_dir)
        self.mode, self.criterion = mode, criterion
        self.allow_non_passive, self.prompt, self.progress = allow_non_passive, prompt, progress
        self.subject_label = subject_label
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        for req in requests:
            if self.prompt is not None:
                answer = self.prompt(f"run {req.run_id} generation {req.generation} individual "
                                     f"{req.individual}: B = {req.B:.4g} Nms/rad, K = "
                                     f"{req.K:.4g} Nm/rad. Handler at neutral? Enter starts "
                                     "the movement, q ends the session: ")
                if answer.strip().lower().startswith("q"):
                    raise SessionStopped(f"the operator ended the session before run "
                                         f"{req.run_id} generation {req.generation} "
                                         f"individual {req.individual}")
            log = self.log_dir / log_name(req)
            meta = {"mode": self.mode, "generation": req.generation,
                    "individual": req.individual, "subject": self.subject_label,
                    "criterion": self.criterion, "run_id": req.run_id,
                    "seed": " ".join(str(s) for s in req.seed)}
            run = self.session.movement(req.B, req.K, log, meta, subject=req.subject,
                                        rng=[req.seed], criterion=self.criterion,
                                        allow_non_passive=self.allow_non_passive)
            through = run.verdict.let_through
            res = run.result
            f = res.outcome_fields()
            if self.progress is not None:
                stop = f" stopped by {res.stopped_by}" if res.stopped_by else ""
                if through:
                    stop += f" (benchmark, not passive under '{self.criterion}': let through)"
                print(f"g{req.generation:02d} i{req.individual:02d} B={req.B:.4g} "
                      f"K={req.K:.4g} tau_rms={f['tau_rms']:.4f} Nm T_total="
                      f"{f['T_total']:.2f} s {f['reason'] or 'completed'}{stop} "
                      f"log={log.name}", file=self.progress, flush=True)
            if res.stopped_by in RIG_FAULTS:
                # keep the stopped movement's log: the re-run on resume writes its own
                n = 1
                while (kept := log.with_name(f"{log.stem}_stopped{n}.csv")).exists():
                    n += 1
                log.replace(kept)
                raise MovementAborted(req, res.stopped_by, kept)
            rows = res.rows
            trace = {"t": rows["t"], "q": rows["q"], "qvel": rows["qvel"],
                     "tau_meas": rows["tau"], "current": rows["current"],
                     "current_cmd": rows["current_cmd"]}
            yield EvalOutcome(req, f["tau_rms"], f["T_total"], f["unstable"], f["reason"],
                              f["completed"], trace)
