"""How much subjects differ, and how much a subject differs from itself: one-way
random-effects variance components of a per-movement quantity.

A subject's mean over its ``n`` movements scatters about its true value by the within-subject
sd over ``sqrt(n)``, so the sd of the subject means overstates how much the subjects differ:
by the whole of it when they do not differ at all (three subjects of ten movements each with a
within-subject sd of 0.8 s give an sd of the means of about 0.25 s). The between-subject sd
here is the ANOVA (method-of-moments) estimator of the variance component, which removes that
share (Searle, S. R., Casella, G. and McCulloch, C. E. (1992), Variance Components, Wiley,
sec. 3.5, unbalanced data):

``MSW = sum_s sum_i (x_si - xbar_s)^2 / (N - a)``,
``MSB = sum_s n_s (xbar_s - xbar)^2 / (a - 1)``,
``n_0 = (N - sum_s n_s^2 / N) / (a - 1)``,
``sd_between = sqrt(max(0, (MSB - MSW) / n_0))``, ``sd_within = sqrt(MSW)`` (eq. (V1))

for ``a`` subjects with ``n_s`` movements each, ``N`` in all. Before the truncation at 0 both
are unbiased for the variances (not the sds); the truncation is where the subject means scatter
no more than their movements would make them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Spread", "variance_components"]


@dataclass(frozen=True)
class Spread:
    """Eq. (V1)'s sds, in the quantity's unit, and the data they came from."""

    between: float           # sd of the subjects' true values
    within: float            # sd of a subject's movements about its own value
    sd_of_means: float       # the sample sd of the subject means (includes within / sqrt(n))
    subjects: int
    movements_per_subject: float   # the mean n_s


def variance_components(x: ArrayLike, subject: ArrayLike) -> Spread:
    """Eq. (V1) for the values ``x`` of movements labelled by ``subject``.

    Raises
    ------
    ValueError
        With fewer than two subjects, or no subject with two movements.
    """
    x = np.asarray(x, dtype=float)
    who = np.asarray(subject)
    if x.shape != who.shape or x.ndim != 1:
        raise ValueError("x and subject must be 1-D and of the same length")
    labels = sorted(set(who.tolist()))
    groups = [x[who == s] for s in labels]
    n = np.array([g.size for g in groups], dtype=float)
    a, total = len(groups), float(n.sum())
    if a < 2:
        raise ValueError("a between-subject spread needs movements of >= 2 subjects")
    if total - a < 1:
        raise ValueError("a within-subject spread needs >= 2 movements of a subject")
    means = np.array([g.mean() for g in groups])
    msw = sum(float(((g - g.mean()) ** 2).sum()) for g in groups) / (total - a)
    msb = float((n * (means - x.mean()) ** 2).sum()) / (a - 1)
    n0 = (total - float((n**2).sum()) / total) / (a - 1)
    return Spread(between=float(np.sqrt(max(0.0, (msb - msw) / n0))),
                  within=float(np.sqrt(msw)), sd_of_means=float(means.std(ddof=1)),
                  subjects=a, movements_per_subject=total / a)
