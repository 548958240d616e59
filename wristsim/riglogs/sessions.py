"""A logged subject's sessions: the order its movements were made, and the robot stiffness it
expected in each (motor adaptation, eq. (A1) of :mod:`wristsim.sim.adaptation`).

A simulated subject that adapts (``human.adaptation_rate > 0``) expects, in a movement, the
stiffness it learned from the movements it made before in the same session, so a logged
movement is predicted with the expectation its own session's history gives
(:func:`logged_expected_stiffness`), not with a naive subject's. The expectation depends only
on the gains met before (eq. (A1)), never on the outcomes, so it is known from the logs.

The sessions, as the logs record them (rows with the keys of
:meth:`wristsim.riglogs.stats.SummaryRow.as_dict`):

- a session is one ``(subject, session)`` value: a benchmark day, or one optimization run;
  each starts naive (``k_0 = 0``): whether a subject's runs were made on one day, and in which
  order, the logs do not say;
- its movements were made in ``(generation, individual)`` order (a benchmark session is
  generation 0, its individuals numbered in order); rows without them (logs from elsewhere)
  keep file order after those with them;
- a ``copy_of`` row is the byte-identical file of a member that survived into a later
  generation, not a movement made again: it takes its original's expectation and does not
  enter the history.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from wristsim.config import Config
from wristsim.riglogs.timefit import gains_si
from wristsim.sim.adaptation import expected_stiffness

__all__ = ["logged_expected_stiffness"]


def _order(row: Mapping) -> tuple:
    g, i = row.get("generation"), row.get("individual")
    known = g is not None and i is not None
    return (not known, int(g) if known else 0, int(i) if known else 0, str(row["path"]))


def logged_expected_stiffness(cfg: Config, rows: Sequence[Mapping]) -> list[float]:
    """The stiffness [Nm/rad] each logged movement's subject expected, eq. (A1) over its
    session's earlier movements (the module docstring's sessions), aligned with ``rows``.

    ``rows`` need ``path``, ``subject``, ``session``, ``generation``, ``individual``,
    ``copy_of`` and the gains (:func:`wristsim.riglogs.timefit.gains_si`). All 0 when
    ``cfg.human.adaptation_rate`` is 0.

    Raises
    ------
    ValueError
        A row without known gains, or a ``copy_of`` naming no row given.
    """
    out = [0.0] * len(rows)
    if cfg.human.adaptation_rate == 0.0:
        return out
    by_path: dict[str, float] = {}
    sessions: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        if gains_si(r) is None:
            raise ValueError(f"{r['path']}: no known gains, so no session history")
        if r.get("copy_of") is None:
            sessions.setdefault((r.get("subject"), r.get("session")), []).append(i)
    for members in sessions.values():
        members.sort(key=lambda i: _order(rows[i]))
        k = expected_stiffness(cfg, [gains_si(rows[i])[1] for i in members])
        for i, k_i in zip(members, k, strict=True):
            out[i] = by_path[str(rows[i]["path"])] = float(k_i)
    for i, r in enumerate(rows):
        if r.get("copy_of") is not None:
            if str(r["copy_of"]) not in by_path:
                raise ValueError(f"{r['path']}: copy of {r['copy_of']}, which is not among "
                                 "the movements given")
            out[i] = by_path[str(r["copy_of"])]
    return out
