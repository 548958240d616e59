"""The ``coupled`` criterion (:mod:`wristsim.coupled`) checked in MuJoCo.

Two claims of the criterion, each put to the simulator:

1. **Accepted gains are stable for every human inside the set.** Gains whose margin exceeds
   ``+band`` are simulated with subjects drawn inside the set (:func:`subjects_in_set`): no
   movement may end unstable.
2. **Rejected gains are unstable for the worst human of the set.** Gains whose margin is below
   ``-band`` are simulated with the subject the criterion names as the worst
   (:func:`worst_subjects`): most movements must end unstable (the task's instability stops
   or a growing oscillation, :mod:`wristsim.sim.task`).

Inside the set means: hand inertia, grip stiffness and damping log-uniform within their
intervals; the wrist's passive and co-contraction parts such that their sum at full
co-contraction lies within the wrist intervals, and the co-contraction held at full strength
for the whole movement (``HumanOptions.rest_cocontraction = 1``), so that the subject's wrist
is inside the set from the first tick on (the set is defined at full co-contraction). Every
other parameter of the subject (timing, strength, noise, scatter) is the population's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config
from wristsim.coupled import coupled_verdict
from wristsim.sim.human import HumanOptions
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects
from wristsim.sim.subjects import Subjects

__all__ = ["FULL_COCONTRACTION", "CheckResult", "check_gains", "subjects_in_set",
           "worst_subjects"]

#: The human model's options for subjects inside the set: co-contraction at full strength
#: from the first tick (the set is defined there).
FULL_COCONTRACTION = HumanOptions(rest_cocontraction=1.0)
#: The share of the wrist's total impedance that is passive, drawn uniformly in this range
#: (the default population's medians: 1.2 / (1.2 + 4.0) = 0.23 in stiffness, 0.03 / 0.09 =
#: 0.33 in damping).
PASSIVE_SHARE = (0.15, 0.45)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, n: int) -> NDArray:
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n)) if hi > lo else np.full(n, lo)


def _with_human(subjects: Subjects, human: NDArray, passive_share: NDArray) -> Subjects:
    """``subjects`` with the impedance of ``human`` (n, 5) [SI], the wrist split into its
    passive part (``passive_share`` of the total) and co-contraction."""
    K_w, B_w = human[:, 3], human[:, 4]
    return dataclasses.replace(
        subjects, hand_inertia=human[:, 0], grip_stiffness=human[:, 1],
        grip_damping=human[:, 2],
        wrist_stiffness=passive_share[:, 0] * K_w,
        cocontraction_stiffness=(1.0 - passive_share[:, 0]) * K_w,
        wrist_damping=passive_share[:, 1] * B_w,
        cocontraction_damping=(1.0 - passive_share[:, 1]) * B_w)


def subjects_in_set(cfg: Config, rng: np.random.Generator, n: int,
                    population: str = "healthy") -> Subjects:
    """``n`` subjects of ``population`` with their impedance drawn inside the set of
    ``cfg.passivity`` (module docstring); every draw from ``rng``."""
    p = cfg.passivity
    base = sample_subjects(rng, n, population)
    human = np.stack([_log_uniform(rng, *p.human_hand_inertia, n),
                      _log_uniform(rng, *p.human_grip_stiffness, n),
                      _log_uniform(rng, *p.human_grip_damping, n),
                      _log_uniform(rng, *p.human_wrist_stiffness, n),
                      _log_uniform(rng, *p.human_wrist_damping, n)], axis=1)
    share = rng.uniform(*PASSIVE_SHARE, (n, 2))
    return _with_human(base, human, share)


def worst_subjects(cfg: Config, B: NDArray, K: NDArray, rng: np.random.Generator,
                   population: str = "healthy") -> Subjects:
    """One subject per gain pair with the criterion's worst human for it (the wrist split at
    the middle of :data:`PASSIVE_SHARE`), the rest drawn from ``population``."""
    human = coupled_verdict(cfg, B, K).worst_human.reshape(-1, 5)
    share = np.full((human.shape[0], 2), 0.5 * sum(PASSIVE_SHARE))
    return _with_human(sample_subjects(rng, human.shape[0], population), human, share)


@dataclass(frozen=True)
class CheckResult:
    """Per simulated movement: the gains [Nms/rad, Nm/rad], their margin, whether it ended
    unstable, and why (the task's reason)."""

    B: NDArray
    K: NDArray
    margin: NDArray
    unstable: NDArray
    reason: NDArray

    @property
    def unstable_share(self) -> float:
        """Share of the movements that ended unstable."""
        return float(np.mean(self.unstable)) if self.unstable.size else float("nan")


def check_gains(cfg: Config, B: NDArray, K: NDArray, subjects: Subjects, seeds: list[int],
                batch: int = 256) -> CheckResult:
    """Simulate one movement per (gains, subject) world with the subjects' wrists at full
    co-contraction; ``seeds`` one per world (sensor and motor noise)."""
    B, K = np.asarray(B, float), np.asarray(K, float)
    unstable, reason = [], []
    for i in range(0, B.size, batch):
        sl = slice(i, i + batch)
        res = run_movements(cfg, B[sl], K[sl], subjects.take(np.arange(B.size)[sl]),
                            seeds[sl], record=False, human_options=FULL_COCONTRACTION)
        unstable.append(res.metrics.unstable)
        reason.append(res.metrics.reason)
    return CheckResult(B, K, coupled_verdict(cfg, B, K).margin, np.concatenate(unstable),
                       np.concatenate(reason))
