"""The evaluator protocol (a generation in, metrics out) and the simulator's evaluator.

The runner (:mod:`optim.runner`) hands an evaluator the movements still to run and writes
each outcome to the ledger as the evaluator yields it, before asking for the next one. The
simulator evaluates a whole request list as one MuJoCo batch; the rig's evaluator (in
``hardware``) runs one real movement per request, with the operator in the loop.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from wristsim.config import Config
from wristsim.sim import run_movements
from wristsim.subjects import Subjects
from wristsim.viz import TRACE_KEYS

__all__ = ["STORED_TRACE_KEYS", "EvalOutcome", "EvalRequest", "Evaluator", "SimEvaluator"]

#: Time series stored per movement (``Trace`` fields), trimmed to the movement: what the
#: Rerun view needs plus the passivity observer's energy.
STORED_TRACE_KEYS = (*TRACE_KEYS, "energy")


@dataclass(frozen=True)
class EvalRequest:
    """One movement to run: whose, which individual, which gains, which noise."""

    run_id: int
    generation: int
    individual: int
    B: float            #: admittance damping B_y [Nms/rad]
    K: float            #: admittance stiffness K_y [Nm/rad]
    seed: tuple[int, ...]  #: per-movement noise seed (run seed, generation, individual)
    subject: Subjects = field(repr=False)


@dataclass(frozen=True)
class EvalOutcome:
    """Metrics of one movement (``wristsim.task`` definitions) and its time series."""

    request: EvalRequest
    tau_rms: float
    T_total: float
    unstable: bool
    reason: str
    completed: bool
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


@runtime_checkable
class Evaluator(Protocol):
    """Runs movements; yields one outcome per request, in any order, as each finishes."""

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]: ...


class SimEvaluator:
    """Evaluate requests in the simulator, all of them as one batch.

    Parameters
    ----------
    cfg : Config
    keep_traces : bool
        Return each movement's time series (for figures, Rerun and the ledger).
    nthread : int
        MuJoCo batch threads.
    """

    def __init__(self, cfg: Config, keep_traces: bool = True, nthread: int = 1) -> None:
        self.cfg, self.keep_traces, self.nthread = cfg, keep_traces, nthread

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        if not requests:
            return
        subjects = Subjects(**{name: np.concatenate([getattr(r.subject, name) for r in requests])
                               for name in Subjects.field_names()})
        res = run_movements(self.cfg, [r.B for r in requests], [r.K for r in requests],
                            subjects, [r.seed for r in requests], record=self.keep_traces,
                            nthread=self.nthread)
        m = res.metrics
        for i, req in enumerate(requests):
            trace = None
            if res.trace is not None:
                tr = res.trace
                n = max(1, int(tr.active[i].sum()))
                trace = {"t": tr.t[:n], **{k: getattr(tr, k)[i, :n] for k in STORED_TRACE_KEYS[1:]}}
            yield EvalOutcome(req, float(m.tau_rms[i]), float(m.T_total[i]),
                              bool(m.unstable[i]), str(m.reason[i]), bool(m.completed[i]),
                              trace)
