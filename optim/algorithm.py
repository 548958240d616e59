"""NSGA-II per optimizer mode (pymoo: problem, operators and algorithm kept apart).

- ``unconstrained``: plain NSGA-II in the box.
- ``constrained``: the paper's Algorithm 1, the passivity repair on the initial population and
  on every offspring (:class:`optim.repair.PassiveRepair`).
- ``penalty``: pymoo's constrained domination with ``G = -tanh(margin / scale) <= 0``.
- ``fixed``: no algorithm (the benchmark's constant gains, :mod:`optim.runner`).

The modes are :data:`wristsim.config.MODES`; which of them depend on the criterion,
:func:`wristsim.config.criterion_matters`.
"""

from __future__ import annotations

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.termination import NoTermination

from optim.problem import AdmittanceProblem
from optim.repair import PassiveRepair
from optim.space import GainSpace
from wristsim.config import MODES, Config

__all__ = ["constraint_values", "make_algorithm"]


def constraint_values(cfg: Config, margin: np.ndarray) -> np.ndarray:
    """``G`` of the penalty mode: ``-tanh(margin / scale)``, in (-1, 1], +1 for ``-inf``.

    ``scale`` is the damping the controller itself renders, ``b + k_r kd`` [Nms/rad], so that
    ``G`` is dimensionless for the ``exact`` and ``sampled`` margins; eq. 4's margin has
    other units and only its sign (hence ``G``'s) matters.
    """
    scale = cfg.rig.damping + cfg.rig.gear_ratio * cfg.control.kd
    return -np.tanh(np.asarray(margin, dtype=float) / max(scale, 1e-12))


def make_algorithm(cfg: Config, mode: str, criterion: str, seed: int
                   ) -> tuple[NSGA2, AdmittanceProblem]:
    """A set-up NSGA-II (ask-and-tell, no termination: the runner counts generations)."""
    if mode not in MODES or mode == "fixed":
        raise ValueError(f"mode {mode!r} has no algorithm; algorithm modes: "
                         + ", ".join(m for m in MODES if m != "fixed"))
    space = GainSpace.from_config(cfg)
    problem = AdmittanceProblem(space, with_constraint=mode == "penalty")
    kwargs = {}
    if mode == "constrained":
        kwargs["repair"] = PassiveRepair(cfg, criterion, cfg.optim.repair, space)
    algorithm = NSGA2(pop_size=cfg.optim.pop_size, eliminate_duplicates=True, **kwargs)
    algorithm.setup(problem, termination=NoTermination(), seed=seed, verbose=False)
    return algorithm, problem
