"""Statistics of a folder of movement logs: the per-movement summary, Table I and Figs. 5-6.

How the paper aggregated (worked out from its raw logs; docs/against-the-paper.md)
-------------------------------------------------------------------------------------
- ``tau_rms`` is the RMS of the logged interaction torque over the rows of a movement's file
  and ``T_total`` the file's duration (:attr:`wristsim.riglogs.format.MovementLog.tau_rms`,
  :attr:`~wristsim.riglogs.format.MovementLog.T_total`).
- Only movements the identified controller produced enter, by default: the summary's
  ``controller`` (:mod:`wristsim.riglogs.audit`) must be one of ``controllers``; the stages
  are chosen first (the latest session is the latest whatever ran in it), then filtered.
- Each stage's mean and standard deviation pool the movements of all subjects ("all subjects
  were taken into account in the same mean and deviation"); the sd is the sample sd
  (``ddof = 1``).
- A generation's row takes all five members of that generation's population. A member that
  survived from an earlier generation was not measured again: the optimizer client saved its
  earlier measurement again under the new generation (byte-identical files; the summary's
  ``copy_of`` names the first). They count, as members of the population.
- "1st gen." is generation 0 (all its files: a restarted run's gen-0 files all count), "10th
  gen." generation 9 (0-based), also for runs that went on longer
  (:data:`wristsim.table1.LOG_STAGES`; the rows are computed by
  :func:`wristsim.table1.pooled_row`).
- "No optimization" is the fixed-gain (K = 100, B = 50 rig units) sessions of each subject's
  latest day: the rig's controller changed between the two days (its inner-loop P is about
  four times larger on the later day, :mod:`wristsim.riglogs.sysid`), and the later day is the one
  that ran the optimizer's controller. ``benchmark_movements`` restricts the row to a range
  of movement numbers (the paper says five movements).

A movement the rig's supervisor stopped (a log of ``wristsim rig``'s with a ``stopped_by``,
e.g. an optimization's ``..._stoppedN.csv``) is summarized with its stop reason
(:attr:`SummaryRow.stopped_by`; ``tau_rms`` over the rows with a measured torque, ``T_total``
to the stop) but is not a measured movement of Table I or Fig. 6.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, MovementLog
from wristsim.riglogs.paths import describe_path, file_digest
from wristsim.table1 import (
    LOG_LAST_GENERATION,
    LOG_STAGES,
    PAPER_TABLE1,
    Column,
    num,
    pooled_row,
    text_table,
)

# matplotlib only for the figures: `logs summary` and `logs table1` without --out do not load it
if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "SummaryRow",
    "eligible",
    "plot_fig5",
    "plot_fig6",
    "stage_rows",
    "summarize",
    "table1",
    "table1_text",
]


@dataclass(frozen=True)
class SummaryRow:
    """One movement of ``logs summary`` (JSON keys = field names)."""

    path: str
    subject: str
    mode: str
    generation: int | None
    individual: int | None
    K_rig: float | None
    B_rig: float | None
    tau_rms: float
    T_total: float
    n_samples: int
    session: str
    kind: str
    copy_of: str | None
    #: the rig supervisor's stop reason (:attr:`MovementLog.stopped_by`), ``""``: not stopped
    stopped_by: str = ""
    controller: str | None = None

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        for key in ("tau_rms", "T_total"):
            d[key] = d[key] if math.isfinite(d[key]) else None
        d["stopped_by"] = d["stopped_by"] or None
        return d


def _int_or_none(text: str | None) -> int | None:
    try:
        return int(text) if text not in (None, "") else None
    except ValueError:
        return None


def summarize(logs: Sequence[MovementLog], root: str | Path,
              controllers: Sequence[str | None] | None = None) -> list[SummaryRow]:
    """One :class:`SummaryRow` per log, paths relative to ``root``; ``controllers`` (one per
    log, :attr:`wristsim.riglogs.audit.Audit.controllers`) fills the ``controller`` column."""
    root = Path(root)
    controllers = controllers if controllers is not None else [None] * len(logs)
    first: dict[str, str] = {}
    rows = []
    for log, controller in zip(logs, controllers, strict=True):
        rel = Path(log.path).relative_to(root).as_posix()
        digest = file_digest(log.path)
        copy_of = first.setdefault(digest, rel)
        if log.fmt == "wristsim":
            m = log.metadata
            subject, mode, session = m["subject"], m["mode"], m.get("session", "")
            gen, ind, kind = _int_or_none(m["generation"]), _int_or_none(m["individual"]), \
                m.get("kind", "movement")
        else:
            info = describe_path(log.path)
            subject, mode, session, kind = info.subject, info.mode, info.session, info.kind
            gen, ind = info.generation, info.individual
        rows.append(SummaryRow(path=rel, subject=subject, mode=mode, generation=gen,
                               individual=ind, K_rig=log.K_rig, B_rig=log.B_rig,
                               tau_rms=log.tau_rms, T_total=log.T_total, n_samples=len(log),
                               session=session, kind=kind,
                               copy_of=None if copy_of == rel else copy_of,
                               stopped_by=log.stopped_by,
                               controller=controller))
    return rows


def eligible(rows: Sequence[SummaryRow], benchmark_movements: tuple[int, int] | None
             ) -> list[int]:
    """Indices of the movements Table I may use: every movement of a subject, the fixed-gain
    ones only from the subject's latest session (and ``benchmark_movements``' numbers); not a
    movement the rig's supervisor stopped (a part of a movement, not its measurement)."""
    movement = [i for i, r in enumerate(rows)
                if r.kind == "movement" and r.subject and not r.stopped_by]
    latest: dict[str, str] = {}
    for i in movement:
        if rows[i].mode == "fixed":
            latest[rows[i].subject] = max(latest.get(rows[i].subject, ""), rows[i].session)

    def keep(r: SummaryRow) -> bool:
        if r.mode != "fixed":
            return True
        if r.session != latest[r.subject]:
            return False
        if benchmark_movements is None:
            return True
        lo, hi = benchmark_movements
        return r.individual is not None and lo <= r.individual <= hi

    return [i for i in movement if keep(rows[i])]


def _kept(rows: Sequence[SummaryRow], idx: list[int], controllers: Collection[str] | None
          ) -> list[int]:
    return idx if controllers is None else [i for i in idx if rows[i].controller in controllers]


def stage_rows(rows: Sequence[SummaryRow], stage: str,
               benchmark_movements: tuple[int, int] | None = None,
               controllers: Collection[str] | None = None) -> list[int]:
    """Indices of the movements of a Table I stage (module docstring); with ``controllers``
    only those whose ``controller`` is one of them."""
    spec = {s.label: s for s in LOG_STAGES}
    if stage not in spec:
        raise ValueError(f"unknown stage {stage!r}")
    idx = _kept(rows, eligible(rows, benchmark_movements), controllers)
    return [idx[j] for j in spec[stage].select([rows[i] for i in idx])]


def table1(rows: Sequence[SummaryRow], benchmark_movements: tuple[int, int] | None = None,
           controllers: Collection[str] | None = None) -> list[dict]:
    """The paper's Table I from the logs: one dict per stage of
    :data:`wristsim.table1.LOG_STAGES`.

    Keys: ``stage``, ``n_movements``, ``n_subjects``, ``tau_rms_mean``, ``tau_rms_sd`` [Nm],
    ``T_total_mean``, ``T_total_sd`` [s] (``None`` where a stage has no movements), pooled over
    the movements of all subjects, sample sd. With ``controllers``, only the movements whose
    ``controller`` is one of them (module docstring).
    """
    recs = [rows[i] for i in _kept(rows, eligible(rows, benchmark_movements), controllers)]
    out = []
    for stage in LOG_STAGES:
        r = pooled_row(stage, recs)
        out.append({"stage": r["stage"], "n_movements": r["movements"],
                    "n_subjects": r["subjects"],
                    **{k: r[k] for k in ("tau_rms_mean", "tau_rms_sd", "T_total_mean",
                                         "T_total_sd")}})
    return out


def _paper(r: dict) -> str:
    p = PAPER_TABLE1[r["stage"]]
    return f"{p[0]:.2f} ± {p[1]:.2f}, {p[2]:.2f} ± {p[3]:.2f}"


#: ``logs table1``'s text table: the stage's counts, mean ± sd and the paper's values.
TEXT_COLUMNS: tuple[Column, ...] = (
    Column("stage", lambda r: r["stage"], 24),
    Column("n", lambda r: str(r["n_movements"]), 3, ">"),
    Column("subj", lambda r: str(r["n_subjects"]), 4, ">"),
    Column("tau_rms [Nm]", lambda r: f"{num(r['tau_rms_mean'], '.3f'):>7} ± "
                                     f"{num(r['tau_rms_sd'], '.3f'):<5}", 15, ">", "  "),
    Column("T_total [s]", lambda r: f"{num(r['T_total_mean'], '.2f'):>5} ± "
                                    f"{num(r['T_total_sd'], '.2f'):<5}", 13, ">", "  "),
    Column("paper: tau_rms, T_total", _paper, sep="   "),
)


def table1_text(table: Sequence[dict]) -> str:
    """:func:`table1`'s rows as ``logs table1`` prints them, beside the paper's values."""
    return text_table(table, TEXT_COLUMNS)


def plot_fig5(rows: Sequence[SummaryRow], logs: Sequence[MovementLog],
              path: str | Path | None = None,
              benchmark_movements: tuple[int, int] | None = None, clip_s: float = 4.0,
              grid_s: float = 0.01, controllers: Collection[str] | None = None) -> Figure:
    """The paper's Fig. 5 from the logs: mean +- sd torque profile per subject and stage.

    Each movement's torque is sampled on a common time grid (``grid_s`` [s], linear
    interpolation of the logged rows) from its start to ``clip_s`` [s] (the paper clipped at
    4 s); mean and sd over each subject's movements of the stage
    (:func:`wristsim.plots.fig5.fig5` with ``by_subject``); ``controllers`` as for
    :func:`table1`.
    """
    from wristsim.plots.fig5 import Profiles, fig5, resample

    grid = np.arange(0.0, clip_s + 0.5 * grid_s, grid_s)
    panels = {}
    for stage in LOG_STAGES:
        idx = sorted(stage_rows(rows, stage.label, benchmark_movements, controllers),
                     key=lambda i: rows[i].subject)
        prof = [resample(logs[i].t, logs[i].tau, grid) for i in idx]
        panels[stage.label] = Profiles(grid, np.array(prof).reshape(len(idx), grid.size),
                                       tuple(rows[i].subject for i in idx))
    return fig5(panels, path, by_subject=True, ylabel="interaction torque [Nm]",
                title="Torque profiles from the rig logs (mean ± sd per subject), cf. the "
                      "paper's Fig. 5")


def plot_fig6(rows: Sequence[SummaryRow], path: str | Path | None = None) -> Figure:
    """The paper's Fig. 6 from the logs, one row per mode (unconstrained, constrained).

    Left: mean +- sd of the gains (rig units) over each generation's five members, per
    subject; centre: the same for ``tau_rms`` [Nm] and ``T_total`` [s]; right: the tenth
    generation's gains in the Z-width plane (B_y, K_y in SI = rig units x 0.01 s).
    """
    from wristsim.plots.fig6 import GainPlane, Group, Panel, fig6, sd_curves

    panels = (Panel(("K_rig", "B_rig"), "gain [rig units]", "{row}: K (solid), B (dashed)",
                    legend=True),
              Panel(("tau_rms",), "tau_rms [Nm] (solid)", "{row}: metrics per generation",
                    twin=("T_total",), twin_ylabel="T_total [s] (dashed)"))
    by_mode: dict[str, list[Group]] = {}
    for mode in ("unconstrained", "constrained"):
        mine = [x for x in rows if x.mode == mode and x.kind == "movement"
                and x.generation is not None and not x.stopped_by]
        by_mode[mode] = []
        for subject in sorted({x.subject for x in mine}):
            sub = [x for x in mine if x.subject == subject]
            last = [x for x in sub if x.generation == LOG_LAST_GENERATION
                    and x.B_rig is not None and x.K_rig is not None]
            si = {"B": np.array([x.B_rig for x in last]) * RIG_GAIN_PERIOD_S,
                  "K": np.array([x.K_rig for x in last]) * RIG_GAIN_PERIOD_S}
            by_mode[mode].append(Group(subject, sd_curves(sub, ("K_rig", "B_rig", "tau_rms",
                                                                "T_total")), si))
    plane = GainPlane("{row}: 10th generation gains")
    return fig6(by_mode, panels, path, plane=plane,
                title="Optimization over the generations from the rig logs, cf. the paper's "
                      "Fig. 6")
