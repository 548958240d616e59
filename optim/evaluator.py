"""The simulator's evaluator: a generation's movements as one MuJoCo batch.

Implements :class:`optim.protocol.Evaluator` with :func:`wristsim.sim.movements.run_movements`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from optim.protocol import EvalOutcome, EvalRequest, Evaluator
from wristsim.config import Config
from wristsim.sim.movements import run_movements
from wristsim.sim.subjects import Subjects

__all__ = ["EvalOutcome", "EvalRequest", "Evaluator", "SimEvaluator"]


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
                            nthread=self.nthread,
                            scatter_seeds=[r.seed if r.scatter_seed is None else r.scatter_seed
                                           for r in requests])
        m = res.metrics
        for i, req in enumerate(requests):
            trace = None if res.trace is None else res.trace.movement(i)
            yield EvalOutcome(req, float(m.tau_rms[i]), float(m.T_total[i]),
                              bool(m.unstable[i]), str(m.reason[i]), bool(m.completed[i]),
                              trace)
