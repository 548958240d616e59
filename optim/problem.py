"""The pymoo problem: two objectives over Z = [B_y, K_y], evaluated outside pymoo.

The optimizer is ask-and-tell (:mod:`optim.runner`): movements are run by an evaluator (sim or
rig), written to the ledger, and handed back through ``algorithm.evaluator.eval(problem, pop,
results=...)``, so pymoo's own evaluator still counts evaluations and derives ``CV``.
"""

from __future__ import annotations

import numpy as np
from pymoo.core.problem import Problem

from optim.space import GainSpace

__all__ = ["AdmittanceProblem"]


class AdmittanceProblem(Problem):
    """min (tau_rms [Nm], T_total [s]) over the search variables of a :class:`GainSpace`.

    Parameters
    ----------
    space : GainSpace
    with_constraint : bool
        ``penalty`` mode: one inequality ``G <= 0`` feasible, ``G = -tanh(margin / scale)``
        (``margin`` of the run's passivity criterion; ``scale`` makes it dimensionless).
    """

    def __init__(self, space: GainSpace, with_constraint: bool = False) -> None:
        super().__init__(n_var=2, n_obj=2, n_ieq_constr=1 if with_constraint else 0,
                         xl=space.xl, xu=space.xu, requires_kwargs=True)
        self.space = space

    def _evaluate(self, X, out, *args, results=None, **kwargs) -> None:
        if results is None:
            raise RuntimeError("AdmittanceProblem is evaluated by an evaluator: pass results=")
        F, G = results
        out["F"] = np.asarray(F, dtype=float).reshape(len(X), 2)
        if self.n_ieq_constr:
            out["G"] = np.asarray(G, dtype=float).reshape(len(X), 1)
