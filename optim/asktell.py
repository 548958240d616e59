"""The runner's ask-and-tell surface for optimizers that are not pymoo's (random search,
Optuna, Bayesian optimization): the search space, problem, evaluator and seeded generator
that :class:`optim.runner.Run` expects of an algorithm, and the criterion's margin."""

from __future__ import annotations

import numpy as np
from pymoo.core.evaluator import Evaluator as PymooEvaluator

from optim.problem import AdmittanceProblem
from optim.space import GainSpace
from wristsim.config import Config
from wristsim.passivity import margin

__all__ = ["AskTell"]


class AskTell:
    """What the runner needs of an algorithm, for optimizers that are not pymoo's."""

    def __init__(self, cfg: Config, criterion: str, seed: int) -> None:
        self.space = GainSpace.from_config(cfg)
        self.problem = AdmittanceProblem(self.space)
        self.evaluator = PymooEvaluator()
        self.random_state = np.random.default_rng(seed)
        self.repair = None
        self.cfg, self.criterion, self.pop_size = cfg, criterion, cfg.optim.pop_size
        self.proposals = 0          #: proposals drawn so far (passive or not)

    def _margin(self, X: np.ndarray) -> np.ndarray:
        B, K = self.space.decode(X)
        return margin(self.cfg, B, K, self.criterion)
