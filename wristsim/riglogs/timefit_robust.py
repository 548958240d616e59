r"""How firm eq. (T1)'s slopes are: which movements carry them, and whether they hold on a
part of the gain range.

Three checks of a fit of :func:`wristsim.riglogs.timefit.fit_time`, each on the rows
:func:`~wristsim.riglogs.timefit.fit_rows` keeps:

* **Leave one out** (:func:`leave_one_out`). For every movement ``i``, the fit without it:
  the influence ``d_i = b - b_(i)`` of the movement on each slope (> 0: the movement raises
  the slope), and the jackknife standard error

  .. math::

      SE_J = \sqrt{\tfrac{n-1}{n} \textstyle\sum_i (b_{(i)} - \bar b_{(\cdot)})^2},   (T2)

  which, unlike the classical SE of (T1), does not assume one noise variance for every
  movement: a slope carried by a few long movements has ``SE_J`` well above the classical
  SE.
* **Without the most influential** (:func:`without_most_influential`): the slope refitted
  after dropping the ``k`` movements that pull it furthest from 0 (the largest ``d_i``
  towards the estimate's sign: for a positive slope those that raise it), for
  ``k = 1..k_max``: how many movements the slope's sign rests on. The ``k`` are ranked by
  their single-deletion influences, not by refitting after each drop, so a movement whose
  pull another one masks may rank lower than it would alone.
* **On part of the range** (:func:`split_fit`): the fit over the movements with a gain below a
  threshold; by default, on ``K_y``, the largest ``K_y`` of the constrained movements, so
  that both modes cover the range fitted (the passivity constraint kept the constrained
  optimizer's stiffness low, and the unconstrained movements above it are one mode only).
* **Against the subject's own benchmark** (:func:`benchmark_contrast`): for a subject who also
  ran the fixed-gain benchmark, the benchmark's mean ``T_total`` beside its optimization
  movements' below and above a ``K_y`` threshold, each with its standard error, and a rank
  test (Mann-Whitney U, two-sided) of benchmark against optimization movements below it: a
  stiffness cost common to the subject's movements would make a stiff benchmark slow. Not
  a fit (the benchmark was run in other sessions, at one gain pair).

Units are those of (T1): seconds per unit of the term.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wristsim.riglogs.timefit import (
    TimeFit,
    design,
    fit_rows,
    fit_time,
    gains_si,
)

__all__ = ["LeaveOneOut", "benchmark_contrast", "default_split", "leave_one_out",
           "partial_residuals", "split_fit", "without_most_influential"]


@dataclass(frozen=True)
class LeaveOneOut:
    """Eq. (T2) for one fit.

    Attributes
    ----------
    rows : list of mapping
        The movements fitted, in order.
    fit : TimeFit
        The fit of all of them.
    influence : dict of str to ndarray
        Per slope term, ``d_i = b - b_(i)`` per movement [s per unit of the term].
    jackknife_se : dict of str to float
        ``SE_J`` per slope term.
    """

    rows: list[Mapping]
    fit: TimeFit
    influence: dict[str, np.ndarray]
    jackknife_se: dict[str, float]

    def largest(self, term: str, k: int = 5) -> list[tuple[Mapping, float]]:
        """The ``k`` movements whose influence on ``term`` is largest in magnitude."""
        d = self.influence[term]
        return [(self.rows[i], float(d[i])) for i in np.argsort(-np.abs(d))[:k]]


def leave_one_out(rows: Sequence[Mapping], response: str = "T_total", *,
                  with_generation: bool = True) -> LeaveOneOut:
    """Every movement's influence on the slopes and their jackknife SEs, eq. (T2).

    Raises ValueError as :func:`~wristsim.riglogs.timefit.fit_time` does, also when leaving
    one movement out leaves a slope unidentified (a group of two, say).
    """
    kept = fit_rows(rows, response)
    full = fit_time(kept, response, with_generation=with_generation)
    terms = list(full.slopes)
    loo = np.array([[f.slopes[t].estimate for t in terms]
                     for f in (fit_time(kept[:i] + kept[i + 1:], response,
                                        with_generation=with_generation)
                               for i in range(len(kept)))])
    n = len(kept)
    b = np.array([full.slopes[t].estimate for t in terms])
    se = np.sqrt((n - 1) / n * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    return LeaveOneOut(rows=list(kept), fit=full,
                       influence={t: b[j] - loo[:, j] for j, t in enumerate(terms)},
                       jackknife_se={t: float(se[j]) for j, t in enumerate(terms)})


def without_most_influential(rows: Sequence[Mapping], term: str = "K_y", k_max: int = 5,
                             response: str = "T_total", *, with_generation: bool = True,
                             loo: LeaveOneOut | None = None) -> list[tuple[int, TimeFit]]:
    """``(k, fit)`` for ``k = 0..k_max``: the fit without the ``k`` movements that pull
    ``term``'s slope furthest from 0 (the largest ``d_i sign(b)`` of eq. (T2)).

    ``loo`` (from :func:`leave_one_out` on the same rows) saves recomputing the influences.
    The list stops before the first ``k`` whose rows no longer identify the slopes (a small
    group emptied), so it can be shorter than ``k_max + 1``.
    """
    loo = loo if loo is not None else leave_one_out(rows, response,
                                                    with_generation=with_generation)
    full = loo.fit
    sign = math.copysign(1.0, full.slopes[term].estimate)
    order = np.argsort(-sign * loo.influence[term])
    out = [(0, full)]
    for k in range(1, k_max + 1):
        drop = set(order[:k].tolist())
        try:
            out.append((k, fit_time([r for i, r in enumerate(loo.rows) if i not in drop],
                                    response, with_generation=with_generation)))
        except ValueError:
            break
    return out


def default_split(rows: Sequence[Mapping], response: str = "T_total") -> float | None:
    """The largest ``K_y`` [Nm/rad] of the constrained movements (None if there are none)."""
    ks = [gains_si(r)[1] for r in fit_rows(rows, response) if r["mode"] == "constrained"]
    return max(ks) if ks else None


def split_fit(rows: Sequence[Mapping], threshold: float, term: str = "K_y",
              response: str = "T_total", *, with_generation: bool = True
              ) -> tuple[TimeFit, int]:
    """Eq. (T1) over the movements whose ``term`` (``"K_y"`` [Nm/rad] or ``"B_y"``
    [Nms/rad]) is at most ``threshold``, and the number of movements above it.

    Raises
    ------
    ValueError
        ``term`` not a gain, or the movements at most ``threshold`` cannot be fitted (as
        :func:`~wristsim.riglogs.timefit.fit_time`).
    """
    if term not in ("K_y", "B_y"):
        raise ValueError(f"term {term!r}: split on K_y or B_y")
    j = 1 if term == "K_y" else 0
    kept = fit_rows(rows, response)
    below = [r for r in kept if gains_si(r)[j] <= threshold]
    return (fit_time(below, response, with_generation=with_generation),
            len(kept) - len(below))


def partial_residuals(rows: Sequence[Mapping], term: str = "K_y", response: str = "T_total",
                      *, with_generation: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(x, r)``: the term's values and ``r_i = e_i + b x_i``, the response with every other
    term of (T1) and the intercepts removed (``e`` the residuals): a plot of ``r`` on ``x``
    has slope ``b`` and shows which movements make it."""
    kept = fit_rows(rows, response)
    fit = fit_time(kept, response, with_generation=with_generation)
    X, names, groups = design(kept, ("subject", "mode"), with_generation)
    coef = np.array([fit.slopes[t].estimate for t in names]
                    + [fit.intercepts[g] for g in groups])
    y = np.array([float(r[response]) for r in kept])
    j = names.index(term)
    return X[:, j], y - X @ coef + coef[j] * X[:, j]


def _mean_se(x: Sequence[float]) -> dict:
    """``n``, ``mean`` and its standard error ``se`` (None where undefined)."""
    x = np.asarray(x, dtype=float)
    se = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else None
    return {"n": int(x.size), "mean": float(x.mean()) if x.size else None, "se": se}


def benchmark_contrast(rows: Sequence[Mapping], threshold: float,
                       response: str = "T_total") -> list[dict]:
    """Per subject with both benchmark (mode ``"fixed"``) and optimization movements: the
    benchmark's gains and mean ``response`` [s] beside its optimization movements' with
    ``K_y`` at most and above ``threshold`` [Nm/rad] (``n``, ``mean``, ``se`` each, None
    where undefined), the mean ``K_y`` [Nm/rad] of the benchmark and of those at most the
    threshold, and the two-sided Mann-Whitney U p-value of the benchmark against those
    (None without both). Both are selected by :func:`fit_rows`, the benchmark with mode
    ``"fixed"``. Subjects sorted."""
    from scipy.stats import mannwhitneyu

    opt = fit_rows(rows, response)
    fixed = fit_rows(rows, response, modes=("fixed",))
    out = []
    for subject in sorted({r["subject"] for r in opt} & {r["subject"] for r in fixed}):
        bench = [float(r[response]) for r in fixed if r["subject"] == subject]
        mine = [(gains_si(r)[1], float(r[response])) for r in opt if r["subject"] == subject]
        below = [t for k, t in mine if k <= threshold]
        above = [t for k, t in mine if k > threshold]
        gains = sorted({gains_si(r) for r in fixed if r["subject"] == subject})
        p = (float(mannwhitneyu(bench, below, alternative="two-sided").pvalue)
             if bench and below else None)
        out.append({"subject": subject, "benchmark_gains": [list(g) for g in gains],
                    "benchmark_K_y_mean": float(np.mean([gains_si(r)[1] for r in fixed
                                                         if r["subject"] == subject])),
                    "below_K_y_mean": float(np.mean([k for k, _ in mine if k <= threshold]))
                    if below else None,
                    "benchmark": _mean_se(bench), "below": _mean_se(below),
                    "above": _mean_se(above), "threshold": threshold,
                    "mann_whitney_p_benchmark_vs_below": p})
    return out
