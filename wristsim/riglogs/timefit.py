r"""Does the movement time respond to the gains? The fixed-effects fit of ``T_total``.

The model, fitted by ordinary least squares over the movements :func:`fit_rows` keeps
------------------------------------------------------------------------------------
.. math::

    T_i = b_K\,K_{y,i} + b_B\,B_{y,i} + b_g\,g_i + a_{c(i)} + e_i,
    \qquad e_i \ \text{i.i.d.}\ (0, \sigma^2)                                     (T1)

with ``T`` the response column [s] (the logged ``T_total``, or a simulated one such as
``T_total_sim`` of ``wristsim predict --json``), ``K_y`` [Nm/rad] and ``B_y`` [Nms/rad] the
movement's admittance gains in SI, ``g`` its generation (0-based; optional) and ``a_c`` one
intercept per group ``c``: per (subject, mode) in the pooled fit, per mode in a subject's own
fit (:func:`fit_by_subject`). There is no common intercept: the group intercepts are a full
set, so subject and mode offsets are absorbed and only within-group variation of the gains
identifies the slopes.

Estimates ``b = (X'X)^{-1} X'T``; residual variance ``s^2 = |T - Xb|^2 / (n - p)``
(``p`` columns of ``X``); classical standard errors ``sqrt(s^2 diag((X'X)^{-1}))``;
``t = b / SE``; 95 % CIs ``b +- t_{0.975, n-p} SE`` (Student's t with the residual degrees of
freedom). The gains were chosen by the rig's optimizer, not at random: on logs the slopes are
associations, and the like-for-like test of a simulator is the same fit on simulated
movements at the same gains.

Which rows enter (:func:`fit_rows`)
-----------------------------------
A row (a mapping with the keys of :meth:`wristsim.riglogs.stats.SummaryRow.as_dict`, e.g.
``logs summary --json`` or ``predict --json`` rows) enters if and only if

- ``kind == "movement"`` (the game's movements, not step or closed-loop controller logs);
- ``mode`` is ``"constrained"`` or ``"unconstrained"``: optimization movements; the
  fixed-gain benchmark sessions (``mode == "fixed"``) do not enter;
- ``copy_of`` is None: distinct movements only; a member that survived into a later
  generation was saved again byte-identically and is the same movement (``copy_of`` names the
  first file, which enters once, with its own generation);
- it was not stopped by the rig's supervisor (``stopped_by`` empty);
- ``subject`` is not empty and ``generation`` is known;
- its gains are known and finite: ``K_y``, ``B_y`` [SI] where the row has them, else
  ``K_rig``, ``B_rig`` x :data:`~wristsim.riglogs.format.RIG_GAIN_PERIOD_S`;
- the response is a finite number;
- with ``controllers``, its ``controller`` is one of them (``--controller admittance``:
  :data:`wristsim.riglogs.audit.KEPT`).

On the paper's folder this gives the 152 distinct optimization movements of two subjects.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import t as student_t

from wristsim.riglogs.format import RIG_GAIN_PERIOD_S
from wristsim.riglogs.predict import score

__all__ = ["OPTIMIZATION_MODES", "TERMS", "Coefficient", "TimeFit", "design", "fit_by_subject",
           "fit_rows", "fit_time", "gains_si", "rank_agreement"]

FloatArray = NDArray[np.float64]

#: The modes of the optimization movements (the fixed-gain benchmark is ``"fixed"``).
OPTIMIZATION_MODES = ("constrained", "unconstrained")
#: The slope terms of eq. (T1) and their units (per unit of the term, in seconds).
TERMS: dict[str, str] = {"K_y": "s per Nm/rad", "B_y": "s per Nms/rad",
                         "generation": "s per generation"}


@dataclass(frozen=True)
class Coefficient:
    """One slope of eq. (T1): estimate, classical SE, ``t = estimate / SE`` and the CI
    (Student's t with the residual degrees of freedom); units of :data:`TERMS`."""

    estimate: float
    se: float
    t: float
    ci_low: float
    ci_high: float

    def covers(self, value: float) -> bool:
        """Whether the CI holds ``value``."""
        return self.ci_low <= value <= self.ci_high


@dataclass(frozen=True)
class TimeFit:
    """Eq. (T1) fitted to ``n`` movements.

    Attributes
    ----------
    response : str
        The fitted column (e.g. ``"T_total"`` or ``"T_total_sim"``), in s.
    n, dof : int
        Movements and residual degrees of freedom ``n - p``.
    residual_sd : float
        ``s`` [s].
    level : float
        Confidence level of the CIs.
    slopes : dict of str to Coefficient
        ``K_y``, ``B_y`` and (unless left out) ``generation``.
    intercepts : dict of str to float
        ``a_c`` [s] per group label (``"<subject> <mode>"`` or ``"<mode>"``).
    group_sizes : dict of str to int
        Movements per group.
    """

    response: str
    n: int
    dof: int
    residual_sd: float
    level: float
    slopes: dict[str, Coefficient]
    intercepts: dict[str, float]
    group_sizes: dict[str, int]

    def as_dict(self) -> dict:
        """JSON-ready: the fields, each slope as a dict with its unit."""
        return {"response": self.response, "n": self.n, "dof": self.dof,
                "residual_sd": self.residual_sd, "level": self.level,
                "slopes": {k: {**c.__dict__, "unit": TERMS[k]} for k, c in self.slopes.items()},
                "intercepts": dict(self.intercepts), "group_sizes": dict(self.group_sizes)}


def finite_number(x: object) -> bool:
    """``x`` is an int or float (not a bool) and finite."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def gains_si(row: Mapping) -> tuple[float, float] | None:
    """``(B_y [Nms/rad], K_y [Nm/rad])`` of a row: its ``B_y``, ``K_y`` where present, else
    ``B_rig``, ``K_rig`` x :data:`~wristsim.riglogs.format.RIG_GAIN_PERIOD_S`; None if not
    known and finite."""
    if row.get("B_y") is not None and row.get("K_y") is not None:
        B, K = row["B_y"], row["K_y"]
    elif row.get("B_rig") is not None and row.get("K_rig") is not None:
        B, K = row["B_rig"] * RIG_GAIN_PERIOD_S, row["K_rig"] * RIG_GAIN_PERIOD_S
    else:
        return None
    return (float(B), float(K)) if finite_number(B) and finite_number(K) else None


def fit_rows(rows: Sequence[Mapping], response: str = "T_total",
             controllers: Collection[str] | None = None,
             modes: Collection[str] = OPTIMIZATION_MODES) -> list[Mapping]:
    """The rows that enter the fit of ``response`` (the module docstring's list), in order;
    ``modes`` other than the optimization's select other movements the same way (e.g.
    ``("fixed",)``, the benchmark)."""
    return [r for r in rows
            if r.get("kind") == "movement" and r.get("mode") in modes
            and r.get("copy_of") is None and not r.get("stopped_by")
            and r.get("subject") and r.get("generation") is not None
            and gains_si(r) is not None and finite_number(r.get(response))
            and (controllers is None or r.get("controller") in controllers)]


def design(rows: Sequence[Mapping], by: Sequence[str], with_generation: bool = True
           ) -> tuple[FloatArray, list[str], list[str]]:
    """Eq. (T1)'s design matrix of already selected rows.

    Returns
    -------
    X : ndarray, shape (n, p)
        Columns ``K_y``, ``B_y``, (``generation``), then one 0/1 column per group.
    slope_names : list of str
    group_labels : list of str
        The groups (values of the ``by`` keys joined by a space), sorted.
    """
    label = [" ".join(str(r[k]) for k in by) for r in rows]
    groups = sorted(set(label))
    gains = np.array([gains_si(r) for r in rows], dtype=float).reshape(len(rows), 2)
    cols = [gains[:, 1], gains[:, 0]]
    names = ["K_y", "B_y"]
    if with_generation:
        cols.append(np.array([float(r["generation"]) for r in rows]))
        names.append("generation")
    cols += [np.array([lab == g for lab in label], dtype=float) for g in groups]
    return np.column_stack(cols).reshape(len(rows), len(cols)), names, groups


def fit_time(rows: Sequence[Mapping], response: str = "T_total", *,
             by: Sequence[str] = ("subject", "mode"), with_generation: bool = True,
             level: float = 0.95, controllers: Collection[str] | None = None) -> TimeFit:
    """Fit eq. (T1) by OLS to the rows :func:`fit_rows` keeps.

    Parameters
    ----------
    rows : sequence of mapping
        Summary rows (module docstring); any others are left out by :func:`fit_rows`.
    response : str
        The column fitted [s]: ``"T_total"`` (logged) or e.g. ``"T_total_sim"``.
    by : sequence of str
        The keys whose values define the intercept groups.
    with_generation : bool
        Include the generation term ``b_g g``.
    level : float
        Confidence level of the CIs, in (0, 1).
    controllers : collection of str, optional
        Keep only rows whose ``controller`` is one of these.

    Returns
    -------
    TimeFit

    Raises
    ------
    ValueError
        No residual degree of freedom, or a design that does not identify the slopes (e.g.
        a gain constant within every group).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level {level}: must be in (0, 1)")
    kept = fit_rows(rows, response, controllers)
    X, names, groups = design(kept, by, with_generation)
    y = np.array([float(r[response]) for r in kept])
    n, p = X.shape
    if n <= p:
        raise ValueError(f"{n} movements for {p} coefficients ({len(groups)} intercepts): "
                         "no residual degree of freedom")
    if np.linalg.matrix_rank(X) < p:
        raise ValueError("the gains and generations do not vary independently within the "
                         "groups: the slopes are not identified")
    xtx_inv = np.linalg.inv(X.T @ X)
    b = xtx_inv @ (X.T @ y)
    resid = y - X @ b
    dof = n - p
    s2 = float(resid @ resid) / dof
    se = np.sqrt(s2 * np.diag(xtx_inv))
    q = float(student_t.ppf(0.5 + level / 2.0, dof))
    slopes = {name: Coefficient(float(b[j]), float(se[j]),
                                float(b[j] / se[j]) if se[j] > 0 else math.nan,
                                float(b[j] - q * se[j]), float(b[j] + q * se[j]))
              for j, name in enumerate(names)}
    label = [" ".join(str(r[k]) for k in by) for r in kept]
    return TimeFit(response=response, n=n, dof=dof, residual_sd=math.sqrt(s2), level=level,
                   slopes=slopes,
                   intercepts={g: float(b[len(names) + j]) for j, g in enumerate(groups)},
                   group_sizes={g: label.count(g) for g in groups})


def fit_by_subject(rows: Sequence[Mapping], response: str = "T_total", *,
                   with_generation: bool = True, level: float = 0.95,
                   controllers: Collection[str] | None = None) -> dict[str, TimeFit]:
    """Eq. (T1) per subject (intercept per mode), over the rows :func:`fit_rows` keeps;
    keys: the subjects' labels, sorted. Raises ValueError as :func:`fit_time`."""
    kept = fit_rows(rows, response, controllers)
    return {s: fit_time([r for r in kept if r["subject"] == s], response, by=("mode",),
                        with_generation=with_generation, level=level)
            for s in sorted({r["subject"] for r in kept})}


def rank_agreement(rows: Sequence[Mapping], metric: str = "T_total") -> list[dict]:
    """Spearman's rho between ``metric`` and ``metric + "_sim"`` per (subject, mode) and over
    all the rows (subject ``"all"``, mode ``"optimization"``), by
    :func:`wristsim.riglogs.predict.score` (None where undefined).

    ``rows`` must carry ``tau_rms``, ``T_total`` and their ``_sim`` columns; only the rows
    :func:`fit_rows` keeps for ``metric + "_sim"`` enter.
    """
    kept = [dict(r) for r in fit_rows(rows, f"{metric}_sim") if finite_number(r.get(metric))]
    out = score(kept) + score([{**r, "subject": "all", "mode": "optimization"} for r in kept])
    return [{"subject": s["subject"], "mode": s["mode"], "n_movements": s["n_movements"],
             "spearman": s[f"{metric}_spearman"]} for s in out]
