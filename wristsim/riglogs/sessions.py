"""A logged subject's sessions: the order its movements were made, and the robot stiffness it
expected in each (motor adaptation, eq. (A1) of :mod:`wristsim.sim.adaptation`).

A simulated subject that adapts (``human.adaptation_rate > 0``) expects, in a movement, the
stiffness it learned from the movements it made before in the same session, so a logged
movement is predicted with the expectation its own session's history gives
(:func:`logged_expected_stiffness`), not with a naive subject's. The expectation depends only
on the gains met before (eq. (A1)), never on the outcomes, so it is known from the logs.
A simulated subject whose attention wanes (``human.slowing_per_movement``, the optimizer's
runs: :mod:`optim.runner`) reacts that much later for every movement its session made before
(:func:`movements_before`), also known from the logs.

The sessions, as the logs record them (rows with the keys of
:meth:`wristsim.riglogs.stats.SummaryRow.as_dict`):

- a session is one ``(subject, session)`` value: a benchmark day, or one optimization run;
  each starts naive (``k_0 = 0``): whether a subject's runs were made on one day, and in which
  order, the logs do not say;
- its movements were made in ``(generation, individual)`` order (a benchmark session is
  generation 0, its individuals numbered in order); rows lacking either (logs from elsewhere)
  come after those with both, in path order;
- a ``copy_of`` row is the byte-identical file of a member that survived into a later
  generation, not a movement made again: it takes its original's expectation and does not
  enter the history.

Do the logged times follow what the session taught? (:func:`adaptation_profile`)
---------------------------------------------------------------------------------
An adapting subject pays for the handler it did not expect, in either direction: the cost
grows with the mismatch ``|s(K_y) - k_exp(b)|`` between the robot's static stiffness (eq. (A2))
and the one its session taught at learning rate ``b`` (retention 1), not with ``K_y`` itself.
Eq. (T1) of :mod:`wristsim.riglogs.timefit` with the mismatch in place of ``K_y``,

``T_i = b_m |s(K_{y,i}) - k_i(b)| + b_B B_{y,i} + b_g g_i + a_{c(i)} + e_i``,        (S1)

is fitted at every ``b`` of a grid; the profile deviance ``D(b) = n ln(RSS(b) / min RSS)``
(Gaussian errors, the variance profiled out; every ``b`` has the same columns) gives the best
``b`` and the 95 % profile interval ``D(b) <= chi^2_{1, 0.95}`` (3.84), the run of grid rates
around the best one (the chi-square calibration is approximate: ``b = 0`` is a boundary and the
mismatch has a kink). ``b = 0`` is a naive subject, the mismatch then ``s(K_y)``. The same
deviance for eq. (T1) itself (``K_y`` linear) compares the mechanism with a cost linear in
``K_y``; the two are not nested and (S1) has one parameter more (``b``), so that is a
likelihood comparison (AIC adds 2 to (S1)'s side), not a test against 3.84.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy.stats import chi2

from wristsim.config import Config
from wristsim.riglogs.timefit import fit_time, gains_si
from wristsim.sim.adaptation import expected_stiffness, rendered_stiffness

__all__ = ["PROFILE_RATES", "adaptation_profile", "logged_expected_stiffness", "movements_before",
           "movements_made"]

#: The learning rates ``b`` of eq. (S1)'s profile: 0 to 1 in steps of 0.01.
PROFILE_RATES: tuple[float, ...] = tuple(round(0.01 * i, 2) for i in range(101))


def _order(row: Mapping) -> tuple:
    g, i = row.get("generation"), row.get("individual")
    known = g is not None and i is not None
    return (not known, int(g) if known else 0, int(i) if known else 0, str(row["path"]))


def movements_made(rows: Sequence[Mapping]) -> list[Mapping]:
    """The rows the sessions are made of: every logged movement with known gains, also those
    a fit leaves out (stopped ones, copies: each takes its original's expectation)."""
    return [r for r in rows if r.get("kind") == "movement" and gains_si(r) is not None]


def _sessions(rows: Sequence[Mapping]) -> list[list[int]]:
    """Each session's movements (indices into ``rows``, copies left out) in the order they
    were made (the module docstring)."""
    sessions: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        if gains_si(r) is None:
            raise ValueError(f"{r['path']}: no known gains, so no session history")
        if r.get("copy_of") is None:
            sessions.setdefault((r.get("subject"), r.get("session")), []).append(i)
    return [sorted(members, key=lambda i: _order(rows[i])) for members in sessions.values()]


def _per_movement(rows: Sequence[Mapping],
                  session_values: Callable[[list[int]], Iterable[float]]) -> list[float]:
    """``session_values(members)`` (one value per member of a session, in made order) aligned
    with ``rows``; a copy takes its original's value."""
    out = [0.0] * len(rows)
    by_path: dict[str, float] = {}
    for members in _sessions(rows):
        for i, v in zip(members, session_values(members), strict=True):
            out[i] = by_path[str(rows[i]["path"])] = float(v)
    for i, r in enumerate(rows):
        if r.get("copy_of") is not None:
            if str(r["copy_of"]) not in by_path:
                raise ValueError(f"{r['path']}: copy of {r['copy_of']}, which is not among "
                                 "the movements given")
            out[i] = by_path[str(r["copy_of"])]
    return out


def logged_expected_stiffness(cfg: Config, rows: Sequence[Mapping],
                              rate_factor: float = 1.0) -> list[float]:
    """The stiffness [Nm/rad] each logged movement's subject expected, eq. (A1) over its
    session's earlier movements (the module docstring's sessions), aligned with ``rows``.

    ``rows`` need ``path``, ``subject``, ``session``, ``generation``, ``individual``,
    ``copy_of`` and the gains (:func:`wristsim.riglogs.timefit.gains_si`); ``rate_factor`` a
    simulated subject's ``adaptation_rate_factor`` (:func:`wristsim.sim.adaptation.subject_rate`).
    All 0 when ``cfg.human.adaptation_rate`` is 0.

    Raises
    ------
    ValueError
        A row without known gains, or a ``copy_of`` naming no row given.
    """
    if cfg.human.adaptation_rate == 0.0:
        return [0.0] * len(rows)
    return _per_movement(rows, lambda members: expected_stiffness(
        cfg, [gains_si(rows[i])[1] for i in members], rate_factor=rate_factor))


def movements_before(rows: Sequence[Mapping]) -> list[int]:
    """How many movements each logged movement's session had made before it (0 for a
    session's first; a copy takes its original's), aligned with ``rows``: the ``m`` of
    ``human.slowing_per_movement`` (waning attention, ``m`` steps added to the reaction time).

    ``rows`` as for :func:`logged_expected_stiffness`.

    Raises
    ------
    ValueError
        A row without known gains, or a ``copy_of`` naming no row given.
    """
    return [int(m) for m in _per_movement(rows, lambda members: range(len(members)))]


def adaptation_profile(cfg: Config, rows: Sequence[Mapping], rates: Sequence[float] = PROFILE_RATES,
                       *, history: Sequence[Mapping] | None = None,
                       with_generation: bool = True) -> dict:
    """Eq. (S1) (the module docstring) on the already selected ``rows``' ``T_total`` at every
    learning rate in ``rates`` (retention 1); ``cfg`` gives the inner loop of eq. (A2).

    ``history`` (default ``rows``) are the movements the sessions are made of: every movement a
    subject made, also those the fit leaves out (e.g. stopped ones); it must hold ``rows``.

    Returns
    -------
    dict
        ``rates``; ``deviance`` ``D(b)`` per rate; ``mismatch_slope`` ``b_m`` [s per Nm/rad of
        mismatch] and ``mismatch_se`` per rate; ``best_rate``; ``interval_95`` (the smallest
        and largest rate of the run with ``D <= 3.84`` around the best); ``disjoint`` (other
        rates, outside that run, also below 3.84); ``linear_K_y_deviance`` (eq. (T1) itself on
        the same scale: negative if it fits better than the best rate); ``n`` (movements fitted).

    Raises
    ------
    ValueError
        No rows or rates, or a row not in ``history``.
    """
    if len(rows) == 0 or len(rates) == 0:
        raise ValueError("the profile needs movements and rates")
    history = rows if history is None else history
    index = {str(h["path"]): i for i, h in enumerate(history)}
    missing = [r["path"] for r in rows if str(r["path"]) not in index]
    if missing:
        raise ValueError(f"{missing[0]}: not in the sessions' history")
    at = [index[str(r["path"])] for r in rows]
    gains = [gains_si(r) for r in rows]
    s = rendered_stiffness(cfg, [g[1] for g in gains])
    rss, slope, se, n = [], [], [], set()
    for b in rates:
        cfg_b = cfg.with_overrides({"human.adaptation_rate": float(b),
                                    "human.adaptation_retention": 1.0})
        k = np.asarray(logged_expected_stiffness(cfg_b, history))[at]
        fit = fit_time([{**r, "B_y": g[0], "K_y": float(m)}
                        for r, g, m in zip(rows, gains, np.abs(s - k), strict=True)],
                       with_generation=with_generation)
        rss.append(fit.residual_sd ** 2 * fit.dof)
        slope.append(fit.slopes["K_y"].estimate)
        se.append(fit.slopes["K_y"].se)
        n.add(fit.n)
    linear = fit_time(rows, with_generation=with_generation)
    (n_fit,) = n | {linear.n}
    best_i = int(np.argmin(rss))
    deviance = n_fit * np.log(np.asarray(rss) / rss[best_i])
    below = deviance <= chi2.ppf(0.95, 1)
    lo = hi = best_i
    while lo > 0 and below[lo - 1]:
        lo -= 1
    while hi < len(rates) - 1 and below[hi + 1]:
        hi += 1
    return {"n": n_fit, "rates": [float(b) for b in rates], "deviance": deviance.tolist(),
            "mismatch_slope": slope, "mismatch_se": se, "best_rate": float(rates[best_i]),
            "interval_95": [float(rates[lo]), float(rates[hi])],
            "disjoint": bool(below.sum() > hi - lo + 1),
            "linear_K_y_deviance": float(n_fit * np.log(linear.residual_sd ** 2 * linear.dof
                                                        / rss[best_i]))}
