"""Tables and figures of optimization runs, read from the ledger.

- :func:`generation_stats`: mean and sd of gains and metrics per generation (the
  per-generation progress line, :func:`progress_line`).
- :func:`fig6_from_rows`: the paper's Fig. 6 for one or more modes (gains per generation,
  metrics per generation, last generation on the Z-width plane), drawn by
  :func:`wristsim.plots.fig6.fig6`.
- :func:`fig5_from_ledger`: the paper's Fig. 5 (mean and sd of the measured torque
  profiles), drawn by :func:`wristsim.plots.fig5.fig5`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from optim.ledger import Ledger
from wristsim.colors import CRITERION_COLORS, mpl
from wristsim.config import Config
from wristsim.passivity import boundary_curves
from wristsim.plots.fig5 import Profiles, fig5, resample
from wristsim.plots.fig6 import GainPlane, Group, Panel, fig6, sd_curves

__all__ = [
    "fig5_from_ledger",
    "fig6_from_rows",
    "fig6_panels",
    "generation_stats",
    "ledger_profiles",
    "progress_line",
    "zwidth_plane",
]


def generation_stats(rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """Per generation: mean/sd of B, K, tau_rms, T_total; counts of non-passive, unstable."""
    gens = np.array(sorted({r["generation"] for r in rows}))
    out: dict[str, list] = {k: [] for k in ("generation", "n", "non_passive", "unstable")}
    for key in ("B", "K", "tau_rms", "T_total"):
        out[f"{key}_mean"], out[f"{key}_sd"] = [], []
    for g in gens:
        sel = [r for r in rows if r["generation"] == g]
        out["generation"].append(g)
        out["n"].append(len(sel))
        out["non_passive"].append(sum(not r["passive"] for r in sel))
        out["unstable"].append(sum(r["unstable"] for r in sel))
        for key in ("B", "K", "tau_rms", "T_total"):
            v = np.array([r[key] for r in sel], dtype=float)
            out[f"{key}_mean"].append(v.mean())
            out[f"{key}_sd"].append(v.std(ddof=1) if v.size > 1 else 0.0)
    return {k: np.asarray(v) for k, v in out.items()}


def progress_line(rows: Sequence[Mapping[str, Any]], generation: int, generations: int,
                  label: str = "") -> str:
    """One line per generation: mean +- sd of gains and metrics, non-passive and unstable."""
    s = generation_stats([r for r in rows if r["generation"] == generation])
    width = 20
    filled = round(width * generation / max(generations, 1))
    bar = "#" * filled + "-" * (width - filled)
    return (f"[{bar}] {label}gen {generation:>3}/{generations}  "
            f"B {s['B_mean'][0]:.3g}+-{s['B_sd'][0]:.2g} Nms/rad  "
            f"K {s['K_mean'][0]:.3g}+-{s['K_sd'][0]:.2g} Nm/rad  "
            f"tau_rms {s['tau_rms_mean'][0]:.4f}+-{s['tau_rms_sd'][0]:.4f} Nm  "
            f"T_total {s['T_total_mean'][0]:.2f}+-{s['T_total_sd'][0]:.2f} s  "
            f"non-passive {s['non_passive'][0]}  unstable {s['unstable'][0]}")


def fig6_panels(log: bool) -> tuple[Panel, ...]:
    """Fig. 6's per-generation panels for ledger rows (gains, metrics) [SI units]; the gains
    on a log axis when the search is (``optim.log_scale``)."""
    return (
        Panel(("B", "K"), "$B_y$ [Nms/rad] (o), $K_y$ [Nm/rad] (s)",
              "{row}: gains per generation", log=log, legend=True),
        Panel(("tau_rms",), r"$\tau_{rms}$ [Nm] (o, solid)", "{row}: metrics per generation",
              twin=("T_total",), twin_ylabel="$T_{total}$ [s] (s, dashed)"),
    )


def zwidth_plane(cfg: Config, title: str = "{row}: last generation on the Z-width plane"
                 ) -> GainPlane:
    """The Z-width plane of ``cfg``'s search box with every criterion's boundary, on log axes
    when the search is (``optim.log_scale``), else linear."""
    o = cfg.optim
    pad_K, pad_B = 0.05 * (o.K_max - o.K_min), 0.05 * (o.B_max - o.B_min)
    lims = (((o.K_min, o.K_max), (o.B_min / 2, o.B_max * 2)) if o.log_scale else
            ((max(o.K_min - pad_K, 0.0), o.K_max + pad_K),
             (max(o.B_min - pad_B, 0.0), o.B_max + pad_B)))
    return GainPlane(title, log=o.log_scale, xlim=lims[0], ylim=lims[1],
                     boundaries={f"{crit} boundary": (K, B_min, mpl(CRITERION_COLORS[crit]))
                                 for crit, (K, B_min) in boundary_curves(cfg).items()},
                     legend_loc="lower right", label_points=True)


def fig6_from_rows(cfg: Config,
                   modes: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]
                                  | Sequence[Sequence[Mapping[str, Any]]]],
                   path: str | Path | None = None, title: str = "Fig. 6") -> Figure:
    """The paper's Fig. 6: one row per mode; each mode its runs' evaluation rows, by label
    (e.g. ``"subject 0"``; a plain list of runs is labelled ``run <ID>``).

    Left: B and K per generation (mean +- sd over the population, one line per run); centre:
    tau_rms and T_total per generation; right: the last generation of every run on the
    Z-width plane with the paper, exact and sampled boundaries (dots: the last generation,
    crosses: unstable). ``title`` heads the figure, with what the bars show.
    """
    rows: dict[str, list[Group]] = {}
    for mode, runs in modes.items():
        labelled = (runs.items() if isinstance(runs, Mapping)
                    else ((f"run {r[0]['run_id']}" if r else "", r) for r in runs))
        rows[mode] = []
        for label, r in labelled:
            if not r:
                continue
            last_gen = max(e["generation"] for e in r)
            last = [e for e in r if e["generation"] == last_gen]
            rows[mode].append(Group(
                label, sd_curves(r, ("B", "K", "tau_rms", "T_total")),
                {k: np.array([e[k] for e in last]) for k in ("B", "K", "unstable")}))
    return fig6(rows, fig6_panels(cfg.optim.log_scale), path, plane=zwidth_plane(cfg),
                title=f"{title}: gains and metrics per generation (mean +- sd over each "
                      "generation's individuals), last generation on the Z-width plane")


def ledger_profiles(ledger: Ledger, pairs: Sequence[tuple[int, int]], horizon_s: float = 8.0
                    ) -> Profiles:
    """The stored torque traces of the movements of ``(run_id, generation)`` pairs, on the
    grid of the first trace's period up to ``horizon_s`` [s]."""
    series, t_grid = [], None
    for run_id, gen in pairs:
        for r in ledger.evaluations(run_id, gen):
            tr = ledger.trace(run_id, gen, r["individual"])
            T = float(tr["t"][1] - tr["t"][0]) if tr["t"].size > 1 else 0.01
            t_grid = np.arange(0.0, horizon_s, T) if t_grid is None else t_grid
            series.append(resample(tr["t"], tr["tau_meas"], t_grid))
    t_grid = np.zeros(0) if t_grid is None else t_grid
    return Profiles(t_grid, np.array(series).reshape(len(series), t_grid.size))


def fig5_from_ledger(ledger: Ledger, stages: Mapping[str, Sequence[tuple[int, int]]],
                     path: str | Path | None = None, horizon_s: float = 8.0) -> Figure:
    """The paper's Fig. 5: mean and sd of measured torque [Nm] over time per stage.

    ``stages`` maps a label to ``(run_id, generation)`` pairs whose movements are pooled;
    each movement's trace ends at its last sample (:func:`ledger_profiles`).
    """
    return fig5({label: ledger_profiles(ledger, pairs, horizon_s)
                 for label, pairs in stages.items()}, path)
