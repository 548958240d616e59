"""Bayesian optimization of the two objectives, on the runner's ask-and-tell surface (``bo``).

The optimizer a human-in-the-loop study would use for a budget of 12-50 movements: one
Gaussian process per objective (``tau_rms`` [Nm], ``T_total`` [s]; BoTorch's
``SingleTaskGP``, inputs scaled to the unit square, outputs standardized, each with its own
observation noise fitted, so the subjects' movement-to-movement noise is modelled, not
assumed away), and a batch chosen by the noisy expected hypervolume improvement (BoTorch's
``qLogNoisyExpectedHypervolumeImprovement``, both objectives minimized: the GP is fitted on
their negatives).

The boundary is known before any movement, so the acquisition is maximized only over gains
the run's criterion accepts: a fixed set of :data:`CANDIDATES` scrambled-Sobol points of the
search box (in the run's gain spacing, ``optim.log_scale``), drawn from the run's seed and
kept where :func:`wristsim.passivity.margin` is >= 0. Every suggestion is one of them, so none
is ever refused and none is ever non-passive, by construction; the batch is chosen greedily
from the candidates not yet run (BoTorch's ``optimize_acqf_discrete``, sequential greedy
selection with the earlier picks pending). The first ``optim.pop_size`` movements (one
generation) are a random draw of the feasible candidates; from then on each generation of
``pop_size`` movements is one batch (5 = one of the paper's generations; set
``optim.pop_size = 1`` for one movement per suggestion).

Resumable and deterministic: the state that pickles into the ledger's checkpoint is numpy
only (the candidates, the observations, the generator); every ``ask`` refits the GPs from
the observations with torch's generator seeded from ``(seed, generation)``, so a killed run
asks again exactly what it asked before it was killed (on the same platform and library
versions). BoTorch and torch are the optional extra ``pip install -e ".[bo]"``, imported on
the first ``ask`` that needs them.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
from pymoo.core.population import Population

from optim.asktell import AskTell
from optim.problem import AdmittanceProblem
from optim.repair import NoPassivePoint
from wristsim.config import Config
from wristsim.errors import InputError

__all__ = ["CANDIDATES", "MC_SAMPLES", "BayesianSearch", "MissingExtra", "make_bo"]

#: Sobol points of the search box from which the feasible candidates are kept (2^12: a 2-D
#: box at about 1/64 of its width per direction, finer than the noise lets a front resolve).
CANDIDATES: int = 4096
#: Quasi-Monte-Carlo samples of the GP posterior in the acquisition.
MC_SAMPLES: int = 128


class MissingExtra(InputError):
    """``bo`` asked for without BoTorch installed."""


def _botorch() -> dict[str, Any]:
    try:
        import torch
        from botorch.acquisition.multi_objective.logei import (
            qLogNoisyExpectedHypervolumeImprovement,
        )
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import ModelListGP, SingleTaskGP
        from botorch.models.transforms import Normalize, Standardize
        from botorch.optim import optimize_acqf_discrete
        from botorch.sampling import SobolQMCNormalSampler
        from gpytorch.mlls import SumMarginalLogLikelihood
        from linear_operator.utils.warnings import NumericalWarning
    except ImportError as exc:
        raise MissingExtra(f"optimizer bo needs BoTorch: pip install -e \".[bo]\" ({exc})"
                           ) from None
    return dict(torch=torch, qLogNEHVI=qLogNoisyExpectedHypervolumeImprovement,
                fit=fit_gpytorch_mll, ModelListGP=ModelListGP, SingleTaskGP=SingleTaskGP,
                Normalize=Normalize, Standardize=Standardize, optimize=optimize_acqf_discrete,
                Sampler=SobolQMCNormalSampler, SumMLL=SumMarginalLogLikelihood,
                NumericalWarning=NumericalWarning)


class BayesianSearch(AskTell):
    """Multi-objective Bayesian optimization over the feasible candidates (module docstring).

    Parameters
    ----------
    cfg : Config
    criterion : str
        The boundary the candidates must pass (``paper``, ``exact``, ``sampled``, ...).
    seed : int
        Seed of the candidates, the first generation and the GP fits (the only randomness).

    Attributes
    ----------
    candidates : ndarray (M, 2)
        The feasible search variables (passive under ``criterion``).
    X, F : ndarray (n, 2)
        The search variables told so far and their objectives (``tau_rms``, ``T_total``).
    suggest_seconds : list of float
        Wall time of each ``ask`` [s] (the GP fits and the acquisition; what a clinic waits
        for between generations).
    refused : int
        Always 0: nothing outside the boundary is ever proposed.
    """

    refused = 0

    def __init__(self, cfg: Config, criterion: str, seed: int) -> None:
        super().__init__(cfg, criterion, seed)
        self.seed = int(seed)
        from scipy.stats import qmc

        unit = qmc.Sobol(2, scramble=True, seed=np.random.default_rng((self.seed, 0))
                         ).random(CANDIDATES)
        X = self.space.xl + (self.space.xu - self.space.xl) * unit
        self.candidates = X[self._margin(X) >= 0.0]
        if len(self.candidates) < self.pop_size:
            raise NoPassivePoint(f"bo: {len(self.candidates)} of {CANDIDATES} candidates pass "
                                 f"the {criterion} criterion, fewer than a generation")
        self.X = np.empty((0, 2))
        self.F = np.empty((0, 2))
        self.generation = 0
        self.suggest_seconds: list[float] = []
        self._asked: np.ndarray | None = None

    def _untried(self) -> np.ndarray:
        """Indices of the candidates not asked yet."""
        if not len(self.X):
            return np.arange(len(self.candidates))
        tried = (np.abs(self.candidates[:, None, :] - self.X[None, :, :]).max(-1) == 0).any(1)
        return np.flatnonzero(~tried)

    def ask(self) -> Population:
        """The next generation: ``pop_size`` feasible candidates not run before."""
        t0 = time.perf_counter()
        self.generation += 1
        free = self._untried()
        if len(free) < self.pop_size:
            raise NoPassivePoint(f"bo: only {len(free)} untried feasible candidates left")
        if len(self.X) < self.pop_size:      # the first generation: a random feasible draw
            pick = self.random_state.choice(free, self.pop_size, replace=False)
        else:
            pick = free[self._acquire(self.candidates[free])]
        self._asked = self.candidates[pick]
        self.suggest_seconds.append(time.perf_counter() - t0)
        return Population.new("X", self._asked.copy())

    def _acquire(self, choices: np.ndarray) -> np.ndarray:
        """Indices into ``choices`` of the greedy qLogNEHVI batch."""
        b = _botorch()
        with warnings.catch_warnings():
            # reported fallbacks, not errors: the Cholesky's added jitter, and qLogNEHVI's
            # standard sampling where its low-rank update of an ill-conditioned covariance fails
            warnings.simplefilter("ignore", b["NumericalWarning"])
            warnings.filterwarnings("ignore", message="Low-rank cholesky updates failed")
            return self._acquire_with(b, choices)

    def _acquire_with(self, b: dict[str, Any], choices: np.ndarray) -> np.ndarray:
        torch = b["torch"]
        gen = torch.Generator().manual_seed(
            int(np.random.SeedSequence((self.seed, self.generation)).generate_state(1)[0]))
        torch.manual_seed(int(torch.randint(0, 2**31 - 1, (1,), generator=gen)))
        dt = torch.float64
        bounds = torch.tensor(np.stack([self.space.xl, self.space.xu]), dtype=dt)
        X = torch.tensor(self.X, dtype=dt)
        Y = -torch.tensor(self.F, dtype=dt)           # BoTorch maximizes
        models = [b["SingleTaskGP"](X, Y[:, j:j + 1],
                                    input_transform=b["Normalize"](2, bounds=bounds),
                                    outcome_transform=b["Standardize"](1)) for j in range(2)]
        model = b["ModelListGP"](*models)
        b["fit"](b["SumMLL"](model.likelihood, model))
        # reference point: a little worse than the worst observed value of each objective
        span = (Y.max(0).values - Y.min(0).values).clamp_min(1e-9)
        ref = (Y.min(0).values - 0.1 * span).tolist()
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
        acq = b["qLogNEHVI"](model=model, ref_point=ref, X_baseline=X, prune_baseline=True,
                             sampler=b["Sampler"](sample_shape=torch.Size([MC_SAMPLES]),
                                                  seed=seed))
        C = torch.tensor(choices, dtype=dt)
        chosen, _ = b["optimize"](acq, q=self.pop_size, choices=C, unique=True)
        picked = chosen.detach().numpy()
        hit = np.abs(choices[:, None, :] - picked[None, :, :]).max(-1) == 0
        return np.array([int(np.flatnonzero(hit[:, k])[0]) for k in range(len(picked))])

    def tell(self, infills: Population) -> None:
        """Add the generation's objectives to the observations."""
        X, F = infills.get("X"), infills.get("F")
        self.X = np.vstack([self.X, X])
        self.F = np.vstack([self.F, F])
        self._asked = None

    def __getstate__(self) -> dict[str, Any]:
        if self._asked is not None:
            raise RuntimeError("a bo generation is pickled only after it was told")
        return dict(self.__dict__)


def make_bo(cfg: Config, mode: str, criterion: str, seed: int
            ) -> tuple[BayesianSearch, AdmittanceProblem]:
    """The ``bo`` factory (:data:`optim.runner.AlgorithmFactory`); constrained mode only."""
    if mode != "constrained":
        raise ValueError(f"bo searches the passive region only (mode constrained), not {mode!r}")
    alg = BayesianSearch(cfg, criterion, seed)
    return alg, alg.problem
