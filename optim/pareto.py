"""The Pareto set of an optimization: one definition for the tables, figures and views.

The **Pareto set** of a run is the set of its *completed* movements (both holds reached, no
instability stop, no timeout) that no other completed movement dominates in
``(tau_rms [Nm], T_total [s])``, both minimized. Movements whose controller the criterion
calls non-passive stay in it (an unconstrained run's best gains usually are non-passive);
tables mark them. Penalized movements are left out: their objectives are penalties, not
measurements.

The **hypervolume** of a set of points is the area of the objective plane they dominate
inside the box bounded by a reference point (Zitzler & Thiele 1998, the S metric); it is
computed from the points' Pareto set (:func:`pareto_mask`), so it never disagrees with it.
The **reference front** of a subject, against which optimizers are scored
(:mod:`optim.scale.methods`), is :func:`pareto_front` of a dense grid of the passive region.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["hypervolume", "hypervolume_curve", "pareto_front", "pareto_mask", "pareto_set"]


def pareto_mask(F: ArrayLike) -> NDArray[np.bool_]:
    """Non-dominated rows of a two-objective minimization problem.

    Row ``i`` is dominated if some row ``j`` is no worse in both objectives and strictly
    better in one. Identical rows do not dominate each other; rows with a NaN are never
    non-dominated and never dominate.

    Parameters
    ----------
    F : array_like, shape (n, 2)
        Objective values (any units; both minimized).

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
        True for the non-dominated rows.
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[1] != 2:
        raise ValueError(f"pareto_mask needs an (n, 2) array, got shape {F.shape}")
    valid = ~np.isnan(F).any(axis=1)
    out = np.zeros(F.shape[0], dtype=bool)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return out
    f1, f2 = F[idx, 0], F[idx, 1]
    order = np.lexsort((f2, f1))                  # by f1, then f2
    s1 = f1[order]
    cummin = np.minimum.accumulate(f2[order])     # min f2 over the first k sorted rows
    n_less = np.searchsorted(s1, f1, side="left")     # rows with strictly smaller f1
    n_leq = np.searchsorted(s1, f1, side="right")     # rows with f1 <= own (incl. itself)
    # dominated by a row with smaller f1 and f2 <= own, or with f1 <= own and smaller f2
    by_less = (n_less > 0) & (cummin[np.maximum(n_less - 1, 0)] <= f2)
    by_leq = cummin[n_leq - 1] < f2
    out[idx] = ~(by_less | by_leq)
    return out


def pareto_set(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The Pareto set (module docstring) of ledger ``rows``, sorted by ``tau_rms``."""
    done = [r for r in rows if r["completed"]]
    if not done:
        return []
    mask = pareto_mask(np.array([[r["tau_rms"], r["T_total"]] for r in done]))
    return sorted((r for r, m in zip(done, mask, strict=True) if m), key=lambda r: r["tau_rms"])


def pareto_front(rows: Sequence[Mapping[str, Any]]) -> NDArray[np.float64]:
    """``(tau_rms [Nm], T_total [s])`` of :func:`pareto_set`, shape (p, 2)."""
    return np.array([[r["tau_rms"], r["T_total"]] for r in pareto_set(rows)],
                    dtype=float).reshape(-1, 2)


def hypervolume(F: ArrayLike, ref: ArrayLike) -> float:
    """Area dominated by the rows of ``F`` and bounded by ``ref`` (two objectives, minimized).

    With the non-dominated points sorted by the first objective, ``f1_1 < f1_2 < ...`` (so
    ``f2_1 > f2_2 > ...``), the area is ``sum_i (f1_{i+1} - f1_i) (r2 - f2_i)`` with
    ``f1_{p+1} = r1``, after dropping points not strictly better than ``ref`` in both.

    Parameters
    ----------
    F : array_like, shape (n, 2)
        Objective values, e.g. ``(tau_rms [Nm], T_total [s])``; NaN rows are ignored.
    ref : array_like, shape (2,)
        Reference point (same units).

    Returns
    -------
    float
        In the product of the objectives' units (e.g. Nm s); 0 for no point inside.
    """
    F = np.asarray(F, dtype=float).reshape(-1, 2)
    r = np.asarray(ref, dtype=float).reshape(2)
    inside = np.all(F < r, axis=1) & ~np.isnan(F).any(axis=1)
    P = F[inside]
    if P.shape[0] == 0:
        return 0.0
    P = P[pareto_mask(P)]
    P = np.unique(P, axis=0)                 # identical points count once
    P = P[np.argsort(P[:, 0])]
    f1_next = np.append(P[1:, 0], r[0])
    return float(np.sum((f1_next - P[:, 0]) * (r[1] - P[:, 1])))


def hypervolume_curve(F: ArrayLike, ref: ArrayLike) -> NDArray[np.float64]:
    """Hypervolume of the first ``k`` rows of ``F`` for ``k = 1 .. n`` (rows in the order the
    movements were run): an optimizer's progress against the movements it spent."""
    F = np.asarray(F, dtype=float).reshape(-1, 2)
    return np.array([hypervolume(F[:k], ref) for k in range(1, F.shape[0] + 1)])
