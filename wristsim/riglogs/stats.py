"""Statistics of a folder of movement logs: the per-movement summary, Table I and Figs. 5-6.

How the paper aggregated (worked out from its raw logs; the README, "Against the paper's data")
-------------------------------------------------------------------------------------
- ``tau_rms`` is the RMS of the logged interaction torque over the rows of a movement's file
  and ``T_total`` the file's duration (:attr:`wristsim.riglogs.format.MovementLog.tau_rms`,
  :attr:`~wristsim.riglogs.format.MovementLog.T_total`).
- Each stage's mean and standard deviation pool the movements of all subjects ("all subjects
  were taken into account in the same mean and deviation"); the sd is the sample sd
  (``ddof = 1``).
- A generation's row takes all five members of that generation's population. A member that
  survived from an earlier generation was not measured again: the optimizer client saved its
  earlier measurement again under the new generation (byte-identical files; the summary's
  ``copy_of`` names the first). They count, as members of the population.
- "1st gen." is generation 0 (all its files: a restarted run's gen-0 files all count), "10th
  gen." generation 9 (0-based), also for runs that went on longer.
- "No optimization" is the fixed-gain (K = 100, B = 50 rig units) sessions of each subject's
  latest day: the rig's controller changed between the two days (its inner-loop P is about
  four times larger on the later day, :mod:`wristsim.riglogs.sysid`), and the later day is the one
  that ran the optimizer's controller. ``benchmark_movements`` restricts the row to a range
  of movement numbers (the paper says five movements).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wristsim.riglogs.format import MovementLog, describe_path, file_digest

__all__ = [
    "PAPER_TABLE1",
    "STAGES",
    "SummaryRow",
    "plot_fig5",
    "plot_fig6",
    "stage_rows",
    "summarize",
    "table1",
]

#: (stage, mode, generation); ``None``: the fixed-gain benchmark.
STAGES: tuple[tuple[str, str, int | None], ...] = (
    ("No optimization", "fixed", None),
    ("1st gen. unconstrained", "unconstrained", 0),
    ("10th gen. unconstrained", "unconstrained", 9),
    ("1st gen. constrained", "constrained", 0),
    ("10th gen. constrained", "constrained", 9),
)
#: The paper's Table I: stage -> (tau_rms mean, sd [Nm], T_total mean, sd [s]).
PAPER_TABLE1: dict[str, tuple[float, float, float, float]] = {
    "No optimization": (0.15, 0.02, 4.86, 0.57),
    "1st gen. unconstrained": (0.13, 0.04, 5.48, 0.91),
    "10th gen. unconstrained": (0.09, 0.04, 4.53, 0.53),
    "1st gen. constrained": (0.14, 0.02, 5.23, 0.73),
    "10th gen. constrained": (0.12, 0.02, 4.83, 0.66),
}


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

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        for key in ("tau_rms", "T_total"):
            d[key] = d[key] if math.isfinite(d[key]) else None
        return d


def _int_or_none(text: str | None) -> int | None:
    try:
        return int(text) if text not in (None, "") else None
    except ValueError:
        return None


def summarize(logs: Sequence[MovementLog], root: str | Path) -> list[SummaryRow]:
    """One :class:`SummaryRow` per log, paths relative to ``root``."""
    root = Path(root)
    first: dict[str, str] = {}
    rows = []
    for log in logs:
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
                               copy_of=None if copy_of == rel else copy_of))
    return rows


def stage_rows(rows: Sequence[SummaryRow], stage: str,
               benchmark_movements: tuple[int, int] | None = None) -> list[int]:
    """Indices of the movements of a Table I stage (module docstring)."""
    spec = {s: (m, g) for s, m, g in STAGES}
    if stage not in spec:
        raise ValueError(f"unknown stage {stage!r}")
    mode, gen = spec[stage]
    movement = [i for i, r in enumerate(rows) if r.kind == "movement" and r.subject]
    if gen is not None:
        return [i for i in movement if rows[i].mode == mode and rows[i].generation == gen]
    fixed = [i for i in movement if rows[i].mode == "fixed"]
    latest: dict[str, str] = {}
    for i in fixed:
        latest[rows[i].subject] = max(latest.get(rows[i].subject, ""), rows[i].session)
    out = [i for i in fixed if rows[i].session == latest[rows[i].subject]]
    if benchmark_movements is not None:
        lo, hi = benchmark_movements
        out = [i for i in out if rows[i].individual is not None and lo <= rows[i].individual <= hi]
    return out


def _mean_sd(x: np.ndarray) -> tuple[float | None, float | None]:
    if x.size == 0:
        return None, None
    return float(x.mean()), (float(x.std(ddof=1)) if x.size > 1 else None)


def table1(rows: Sequence[SummaryRow], benchmark_movements: tuple[int, int] | None = None
           ) -> list[dict]:
    """The paper's Table I from the logs: one dict per stage of :data:`STAGES`.

    Keys: ``stage``, ``n_movements``, ``n_subjects``, ``tau_rms_mean``, ``tau_rms_sd`` [Nm],
    ``T_total_mean``, ``T_total_sd`` [s] (``None`` where a stage has no movements), pooled over
    the movements of all subjects, sample sd.
    """
    out = []
    for stage, _, _ in STAGES:
        idx = stage_rows(rows, stage, benchmark_movements)
        tau = np.array([rows[i].tau_rms for i in idx])
        T = np.array([rows[i].T_total for i in idx])
        tm, ts = _mean_sd(tau)
        Tm, Ts = _mean_sd(T)
        out.append({"stage": stage, "n_movements": len(idx),
                    "n_subjects": len({rows[i].subject for i in idx}),
                    "tau_rms_mean": tm, "tau_rms_sd": ts, "T_total_mean": Tm, "T_total_sd": Ts})
    return out


def _subjects(rows: Sequence[SummaryRow], idx: Sequence[int]) -> list[str]:
    return sorted({rows[i].subject for i in idx})


def plot_fig5(rows: Sequence[SummaryRow], logs: Sequence[MovementLog], path: str | Path,
              benchmark_movements: tuple[int, int] | None = None, clip_s: float = 4.0,
              grid_s: float = 0.01) -> None:
    """The paper's Fig. 5 from the logs: mean +- sd torque profile per subject and stage.

    Each movement's torque is sampled on a common time grid (``grid_s`` [s], linear
    interpolation of the logged rows) from its start to ``clip_s`` [s] (the paper clipped at
    4 s); mean and sd over each subject's movements of the stage.
    """
    from matplotlib.figure import Figure

    grid = np.arange(0.0, clip_s + 0.5 * grid_s, grid_s)
    fig = Figure(figsize=(4.0 * len(STAGES), 3.4))
    axes = fig.subplots(1, len(STAGES), sharey=True)
    for ax, (stage, _, _) in zip(axes, STAGES, strict=True):
        idx = stage_rows(rows, stage, benchmark_movements)
        for j, subject in enumerate(_subjects(rows, idx)):
            mine = [i for i in idx if rows[i].subject == subject]
            prof = np.array([np.interp(grid, logs[i].t, logs[i].tau, right=np.nan)
                             for i in mine])
            m, s = np.nanmean(prof, axis=0), np.nanstd(prof, axis=0)
            color = f"C{j}"
            ax.plot(grid, m, color=color, label=f"{subject} (n={len(mine)})")
            ax.fill_between(grid, m - s, m + s, color=color, alpha=0.25, linewidth=0)
        ax.set_title(stage, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_ylabel("interaction torque [Nm]")
    fig.suptitle("Torque profiles from the rig logs (mean ± sd per subject), cf. the paper's "
                 "Fig. 5", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_fig6(rows: Sequence[SummaryRow], path: str | Path) -> None:
    """The paper's Fig. 6 from the logs, one row per mode (unconstrained, constrained).

    Left: mean +- sd of the gains (rig units) over each generation's five members, per
    subject; centre: the same for ``tau_rms`` [Nm] and ``T_total`` [s]; right: the tenth
    generation's gains in the Z-width plane (B_y, K_y in SI = rig units x 0.01 s).
    """
    from matplotlib.figure import Figure

    from wristsim.riglogs.format import RIG_GAIN_PERIOD_S

    fig = Figure(figsize=(14, 7.5))
    axes = fig.subplots(2, 3)
    for r, mode in enumerate(("unconstrained", "constrained")):
        mine = [i for i, x in enumerate(rows)
                if x.mode == mode and x.kind == "movement" and x.generation is not None]
        ax_g, ax_m, ax_z = axes[r]
        ax_t = ax_m.twinx()
        for j, subject in enumerate(_subjects(rows, mine)):
            sub = [i for i in mine if rows[i].subject == subject]
            gens = sorted({rows[i].generation for i in sub})
            def stat(key: str, g: int, sub=sub) -> tuple[float, float]:
                v = np.array([getattr(rows[i], key) for i in sub if rows[i].generation == g],
                             dtype=float)
                return float(np.nanmean(v)), float(np.nanstd(v, ddof=1)) if v.size > 1 else 0.0
            for key, ax, ls, lab in (("K_rig", ax_g, "-", "K"), ("B_rig", ax_g, "--", "B"),
                                     ("tau_rms", ax_m, "-", "tau_rms"),
                                     ("T_total", ax_t, "--", "T_total")):
                ms = np.array([stat(key, g) for g in gens])
                ax.errorbar(gens, ms[:, 0], yerr=ms[:, 1], color=f"C{j}", ls=ls, capsize=2,
                            marker="o", ms=3, label=f"{subject} {lab}")
            last = [i for i in sub if rows[i].generation == 9]
            ax_z.scatter([rows[i].B_rig * RIG_GAIN_PERIOD_S for i in last],
                         [rows[i].K_rig * RIG_GAIN_PERIOD_S for i in last], color=f"C{j}",
                         label=f"{subject}, 10th gen.")
        ax_g.set_ylabel("gain [rig units]")
        ax_g.set_title(f"{mode}: K (solid), B (dashed)", fontsize=10)
        ax_m.set_ylabel("tau_rms [Nm] (solid)")
        ax_t.set_ylabel("T_total [s] (dashed)")
        ax_m.set_title(f"{mode}: metrics per generation", fontsize=10)
        ax_z.set_xlabel("B_y [Nms/rad]")
        ax_z.set_ylabel("K_y [Nm/rad]")
        ax_z.set_title(f"{mode}: 10th generation gains", fontsize=10)
        for ax in (ax_g, ax_m, ax_z):
            ax.grid(alpha=0.3)
            ax.set_xlabel(ax.get_xlabel() or "generation")
        ax_g.legend(fontsize=6, ncol=2)
        ax_z.legend(fontsize=7)
    fig.suptitle("Optimization over the generations from the rig logs, cf. the paper's Fig. 6",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
