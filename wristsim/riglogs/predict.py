"""Predict each logged movement's metrics by simulation at its gains, and score the prediction.

For every distinct gain pair ``(B_y, K_y)`` among the logged movements, ``n_subjects`` subjects
of a population (the same subjects for every gain pair: common random numbers, so differences
between gains are not sampling noise) each make one movement; the prediction of a movement is
the mean over the subjects at its gains. All gain pairs x subjects run as batches of
:func:`wristsim.sim.movements.run_movements`.

With motor adaptation on (``human.adaptation_rate > 0``) a simulated subject's expectation of
the robot's stiffness depends on the session's earlier movements, not on the gains alone: the
unit of prediction is then ``(B_y, K_y, k_exp)``, ``k_exp`` each logged movement's expectation
from its own session (:func:`wristsim.riglogs.sessions.logged_expected_stiffness`), given to
every simulated subject of that movement; where the subjects learn at rates of their own
(``adaptation_rate_factor``), each gets the expectation its own rate gives.
With waning attention (``human.slowing_per_movement`` > 0) a simulated subject's reaction time
is likewise longer by that step for every movement the logged movement's session made before
(:func:`wristsim.riglogs.sessions.movements_before`), as in the optimizer's runs; the unit of
prediction then carries that delay too.

Scores per (real subject, mode): Spearman's rank correlation between predicted and logged
values over the movements, and the median relative error ``median(|sim - log| / log)``.
Nothing is fitted to the logged values here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import spearmanr

from wristsim.config import Config

if TYPE_CHECKING:
    from wristsim.sim.subjects import Subjects

__all__ = ["Prediction", "predict_gains", "prediction_subjects", "score"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Prediction:
    """Mean simulated metrics per gain pair (arrays aligned with ``B``, ``K``), and each
    subject's ``T_total`` [s] per gain pair, shape ``(n_pairs, n_subjects)``."""

    B: FloatArray
    K: FloatArray
    tau_rms: FloatArray
    T_total: FloatArray
    unstable_share: FloatArray
    n_subjects: int
    T_total_by_subject: FloatArray


def prediction_subjects(population: str | Path, n_subjects: int, seed: int) -> Subjects:
    """The simulated subjects :func:`predict_gains` gives every gain pair (the first draw of
    the generator seeded with ``seed``): a :class:`wristsim.sim.subjects.Subjects`."""
    from wristsim.sim.populations import sample_subjects

    return sample_subjects(np.random.default_rng(seed), n_subjects, population)


def predict_gains(cfg: Config, B: Sequence[float], K: Sequence[float], population: str | Path,
                  *, n_subjects: int = 10, seed: int = 0, chunk: int = 400, nthread: int = 2,
                  expected_stiffness: ArrayLike | None = None,
                  reaction_delay: Sequence[float] | None = None,
                  progress: Callable[[str], None] | None = None) -> Prediction:
    """Simulate ``n_subjects`` subjects at every gain pair (SI) and average their metrics.

    ``B`` [Nms/rad] and ``K`` [Nm/rad] are the gain pairs; ``expected_stiffness`` [Nm/rad]
    (aligned with them, shape ``(n_pairs,)`` for every subject alike or ``(n_pairs,
    n_subjects)`` per subject; default: the population's, naive) the robot stiffness the
    subjects expect there (a session's adaptation, eq. (A1) of :mod:`wristsim.sim.adaptation`);
    ``reaction_delay`` [s] (aligned with them; default none) what is added to every subject's
    reaction time there (waning attention over a session, ``human.slowing_per_movement``); the
    movements run in batches of ``chunk`` worlds on ``nthread`` MuJoCo threads; ``progress``
    (default: silent) is called with a line after every batch.
    """
    from wristsim.sim.movements import run_movements
    from wristsim.sim.subjects import Subjects

    B = np.asarray(B, dtype=float)
    K = np.asarray(K, dtype=float)
    k_exp = None if expected_stiffness is None else np.asarray(expected_stiffness, dtype=float)
    if k_exp is not None and k_exp.shape not in (B.shape, (B.size, n_subjects)):
        raise ValueError(f"expected_stiffness has shape {k_exp.shape} for {B.size} gain pairs "
                         f"and {n_subjects} subjects")
    delay = None if reaction_delay is None else np.asarray(reaction_delay, dtype=float)
    if delay is not None and delay.shape != B.shape:
        raise ValueError(f"reaction_delay has {delay.size} values for {B.size} gain pairs")
    subjects = prediction_subjects(population, n_subjects, seed)
    if (k_exp is not None and k_exp.ndim == 1 and cfg.human.adaptation_rate > 0
            and np.any(subjects.adaptation_rate_factor != 1.0)):
        raise ValueError("the population's subjects learn at rates of their own "
                         "(adaptation_rate_factor): give expected_stiffness per subject, shape "
                         f"({B.size}, {n_subjects})")
    n_pairs = B.size
    gi = np.repeat(np.arange(n_pairs), n_subjects)
    si = np.tile(np.arange(n_subjects), n_pairs)
    tau = np.empty(gi.size)
    T = np.empty(gi.size)
    bad = np.empty(gi.size, dtype=bool)
    for start in range(0, gi.size, chunk):
        sl = slice(start, min(start + chunk, gi.size))
        worlds = subjects.take(si[sl])
        if k_exp is not None:
            k = k_exp[gi[sl]] if k_exp.ndim == 1 else k_exp[gi[sl], si[sl]]
            worlds = Subjects(**{**worlds.to_dict(), "expected_stiffness": k})
        if delay is not None:
            worlds = Subjects(**{**worlds.to_dict(),
                                 "reaction_time": worlds.reaction_time + delay[gi[sl]]})
        res = run_movements(cfg, B[gi[sl]], K[gi[sl]], worlds,
                            [seed + 1 + int(s) for s in si[sl]], record=False, nthread=nthread)
        tau[sl], T[sl], bad[sl] = res.metrics.tau_rms, res.metrics.T_total, res.metrics.unstable
        if progress is not None:
            progress(f"predict: {sl.stop}/{gi.size} simulated movements")
    shape = (n_pairs, n_subjects)
    return Prediction(B=B, K=K, tau_rms=tau.reshape(shape).mean(1),
                      T_total=T.reshape(shape).mean(1),
                      unstable_share=bad.reshape(shape).mean(1), n_subjects=n_subjects,
                      T_total_by_subject=T.reshape(shape))


def score(rows: Sequence[dict]) -> list[dict]:
    """Per (subject, mode): Spearman rho and median relative error of both metrics.

    ``rows`` carry ``subject``, ``mode``, ``tau_rms``, ``T_total``, ``tau_rms_sim``,
    ``T_total_sim``; byte-identical copies should be left out by the caller.
    """
    out = []
    for key in sorted({(r["subject"], r["mode"]) for r in rows}):
        mine = [r for r in rows if (r["subject"], r["mode"]) == key]
        entry = {"subject": key[0], "mode": key[1], "n_movements": len(mine)}
        for m in ("tau_rms", "T_total"):
            log = np.array([r[m] for r in mine])
            sim = np.array([r[f"{m}_sim"] for r in mine])
            rho = spearmanr(log, sim).statistic if len(mine) > 2 and np.ptp(sim) > 0 else None
            entry[f"{m}_spearman"] = None if rho is None or not np.isfinite(rho) else float(rho)
            entry[f"{m}_median_rel_error"] = float(np.median(np.abs(sim - log) / log))
        out.append(entry)
    return out
