"""The same movements under two configurations: the scene equivalence and the time-step study.

:func:`box_movements` draws N movements of a population at gains across the optimizer's box;
:func:`paired_metrics` simulates them under several configurations with the same subjects,
gains and noise seeds (common random numbers), so that a difference between two runs is the
configurations' alone; :func:`compare_metrics` summarizes it per movement:

* ``d_tau`` = ``|tau_rms_a / tau_rms_b - 1|`` (relative, eq. E1) over the movements completed
  in both,
* ``d_T`` = ``|T_total_a - T_total_b|`` [s] (eq. E2) over the same movements; ``T_total`` is a
  whole number of controller periods, so ``d_T`` is too,
* the movements whose unstable verdict differs (E3).

``scripts/equivalence_scene.py`` (the open-chain scene against the welded one) and
``scripts/convergence_timestep.py`` (the time step and the substeps per tick) print these;
``tests/test_sim.py`` asserts them on fewer movements.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects
from wristsim.sim.subjects import Subjects
from wristsim.sim.task import MovementMetrics

__all__ = ["BoxMovements", "MetricDifference", "box_movements", "compare_metrics",
           "paired_metrics"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BoxMovements:
    """N movements: subjects, gains ``B`` [Nms/rad], ``K`` [Nm/rad] and one seed each."""

    subjects: Subjects
    B: FloatArray
    K: FloatArray
    seeds: list[tuple[int, ...]]


def box_movements(cfg: Config, n: int, rng: np.random.Generator,
                  population: str = "healthy") -> BoxMovements:
    """``n`` subjects of ``population`` at gains drawn across the optimizer's box.

    Parameters
    ----------
    cfg : Config
        ``optim.B_min..B_max`` [Nms/rad] and ``optim.K_min..K_max`` [Nm/rad]: uniform, or
        log-uniform when ``optim.log_scale``, as the optimizer samples them.
    n : int
    rng : numpy.random.Generator
        The only randomness: subjects, gains, and the movements' noise seeds, in that order.
    population : str
    """
    o = cfg.optim
    subjects = sample_subjects(rng, n, population)

    def draw(lo: float, hi: float) -> FloatArray:
        if o.log_scale:
            return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), n)
        return rng.uniform(lo, hi, n)

    B, K = draw(o.B_min, o.B_max), draw(o.K_min, o.K_max)
    root = int(rng.integers(2**31))
    return BoxMovements(subjects, B, K, [(root, i) for i in range(n)])


def paired_metrics(cfgs: Sequence[Config], movements: BoxMovements,
                   nthread: int = 1) -> list[MovementMetrics]:
    """The metrics of the same movements under each configuration (same subjects, gains and
    per-world seeds: the results do not depend on the batch, so only the configuration
    differs)."""
    m = movements
    return [run_movements(c, m.B, m.K, m.subjects, m.seeds, record=False,
                          nthread=nthread).metrics for c in cfgs]


@dataclass(frozen=True)
class MetricDifference:
    """Per-movement differences of two runs of the same movements (module docstring).

    Attributes
    ----------
    d_tau : ndarray
        ``|tau_rms_a / tau_rms_b - 1|`` over the movements completed in both [-] (E1).
    d_T : ndarray
        ``|T_total_a - T_total_b|`` over the same movements [s] (E2).
    verdict_mismatch : int
        Movements unstable in one run and not in the other (E3).
    unstable : int
        Movements unstable in run ``b``.
    completed_mismatch : int
        Movements completed in one run only.
    n : int
        Movements compared.
    """

    d_tau: FloatArray
    d_T: FloatArray
    verdict_mismatch: int
    unstable: int
    completed_mismatch: int
    n: int

    def summary(self) -> dict[str, float]:
        """Median, 95th percentile and maximum of ``d_tau`` (as %) and ``d_T`` [s]."""
        out: dict[str, float] = {}
        for name, values, scale in (("d_tau_pct", self.d_tau, 100.0), ("d_T_s", self.d_T, 1.0)):
            v = values if values.size else np.zeros(1)
            out[f"{name}_median"] = float(np.median(v) * scale)
            out[f"{name}_p95"] = float(np.percentile(v, 95) * scale)
            out[f"{name}_max"] = float(np.max(v) * scale)
        return out

    def line(self) -> str:
        """One line: the distribution and the verdicts."""
        s = self.summary()
        return (f"tau_rms diff % median {s['d_tau_pct_median']:.2g}, p95 {s['d_tau_pct_p95']:.2g}, "
                f"max {s['d_tau_pct_max']:.2g}; T_total diff s median {s['d_T_s_median']:.3g}, "
                f"p95 {s['d_T_s_p95']:.3g}, max {s['d_T_s_max']:.3g} ({self.d_tau.size} "
                f"completed in both); unstable {self.unstable}/{self.n}, verdicts differ "
                f"{self.verdict_mismatch}, completion differs {self.completed_mismatch}")


def compare_metrics(a: MovementMetrics, b: MovementMetrics) -> MetricDifference:
    """Eqs. (E1)-(E3) of run ``a`` against run ``b`` of the same movements."""
    both = a.completed & b.completed
    return MetricDifference(
        d_tau=np.abs(a.tau_rms[both] / b.tau_rms[both] - 1.0),
        d_T=np.abs(a.T_total[both] - b.T_total[both]),
        verdict_mismatch=int(np.sum(a.unstable != b.unstable)),
        unstable=int(b.unstable.sum()),
        completed_mismatch=int(np.sum(a.completed != b.completed)),
        n=int(a.tau_rms.size))
