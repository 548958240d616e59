"""Tables and figures of optimization runs, read from the ledger.

- :func:`generation_stats`: mean and sd of gains and metrics per generation (Fig. 6 left and
  centre; the per-generation progress line).
- :func:`generation_figure`: the paper's Fig. 6 for one or more modes (gains per generation,
  metrics per generation, last generation on the Z-width plot).
- :func:`torque_figure`: the paper's Fig. 5 (mean and sd of the measured torque profiles).
- :func:`bootstrap_mean_ci`: mean over subjects and its 95 % percentile-bootstrap interval;
  :func:`ci_generation_figure` and :func:`ci_torque_figure`: Figs. 6 and 5 with CI bands.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike

from optim.ledger import Ledger
from wristsim.colors import CRITERION_COLORS, mpl
from wristsim.config import Config
from wristsim.passivity import boundary_curves

__all__ = ["bootstrap_mean_ci", "ci_generation_figure", "ci_torque_figure", "generation_figure",
           "generation_stats", "progress_line", "torque_figure"]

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


def _boundaries(ax: Axes, cfg: Config) -> None:
    o = cfg.optim
    for crit, (K, B_min) in boundary_curves(cfg).items():
        ax.plot(K, B_min, color=mpl(CRITERION_COLORS[crit]), lw=1.5, label=f"{crit} boundary")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(o.K_min, o.K_max)
    ax.set_ylim(o.B_min / 2, o.B_max * 2)
    ax.set_xlabel("$K_y$ [Nm/rad]")
    ax.set_ylabel("$B_y$ [Nms/rad]")


def generation_figure(cfg: Config, modes: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]],
                      path: str | Path) -> None:
    """The paper's Fig. 6: one row per mode; each mode a list of runs' evaluation rows.

    Left: B and K per generation (mean +- sd over the population, one line per run); centre:
    tau_rms and T_total per generation; right: the last generation of every run on the
    Z-width plane with the paper, exact and sampled boundaries (crosses: unstable).
    """
    # bare Figures (no pyplot): the caller's matplotlib backend is left alone
    fig = Figure(figsize=(15, 4.2 * len(modes)), layout="constrained")
    axes = fig.subplots(len(modes), 3, squeeze=False)
    for row, (mode, runs) in zip(axes, modes.items(), strict=True):
        a_gain, a_met, a_z = row
        a_t = a_met.twinx()
        for i, rows in enumerate(runs):
            if not rows:
                continue
            s = generation_stats(rows)
            g = s["generation"]
            c = f"C{i}"
            a_gain.errorbar(g, s["B_mean"], s["B_sd"], color=c, marker="o", ms=3, capsize=2,
                            label=f"run {rows[0]['run_id']}: B_y")
            a_gain.errorbar(g, s["K_mean"], s["K_sd"], color=c, marker="s", ms=3, capsize=2,
                            ls="--", label=f"run {rows[0]['run_id']}: K_y")
            a_met.errorbar(g, s["tau_rms_mean"], s["tau_rms_sd"], color=c, marker="o", ms=3,
                           capsize=2)
            a_t.errorbar(g, s["T_total_mean"], s["T_total_sd"], color=c, marker="s", ms=3,
                         capsize=2, ls="--")
            last = [r for r in rows if r["generation"] == g.max()]
            ok = [r for r in last if not r["unstable"]]
            bad = [r for r in last if r["unstable"]]
            a_z.scatter([r["K"] for r in ok], [r["B"] for r in ok], color=c, s=25)
            a_z.scatter([r["K"] for r in bad], [r["B"] for r in bad], color=c, marker="x",
                        s=40)
        a_gain.set_yscale("log")
        a_gain.set_xlabel("generation")
        a_gain.set_ylabel("$B_y$ [Nms/rad] (o), $K_y$ [Nm/rad] (s)")
        a_gain.set_title(f"{mode}: gains per generation", fontsize=10)
        a_gain.legend(fontsize=6, ncol=2)
        a_met.set_xlabel("generation")
        a_met.set_ylabel(r"$\tau_{rms}$ [Nm] (o, solid)")
        a_t.set_ylabel("$T_{total}$ [s] (s, dashed)")
        a_met.set_title(f"{mode}: metrics per generation", fontsize=10)
        _boundaries(a_z, cfg)
        a_z.set_title(f"{mode}: last generation on the Z-width plane", fontsize=10)
        a_z.legend(fontsize=7, loc="lower right")
        for a in (a_gain, a_met, a_z):
            a.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)


def torque_figure(ledger: Ledger, stages: Mapping[str, Sequence[tuple[int, int]]],
                  path: str | Path, horizon_s: float = 8.0) -> None:
    """The paper's Fig. 5: mean and sd of measured torque over time per stage.

    ``stages`` maps a label to ``(run_id, generation)`` pairs whose movements are pooled;
    each movement's trace is held at its last value up to ``horizon_s`` [s].
    """
    fig = Figure(figsize=(3.6 * len(stages), 3.4), layout="constrained")
    axes = fig.subplots(1, len(stages), sharey=True, squeeze=False)
    for ax, (label, pairs) in zip(axes[0], stages.items(), strict=True):
        series = []
        t_grid = None
        for run_id, gen in pairs:
            for r in ledger.evaluations(run_id, gen):
                tr = ledger.trace(run_id, gen, r["individual"])
                T = float(tr["t"][1] - tr["t"][0]) if tr["t"].size > 1 else 0.01
                t_grid = np.arange(0.0, horizon_s, T) if t_grid is None else t_grid
                y = np.interp(t_grid, tr["t"], tr["tau_meas"], right=np.nan)
                series.append(y)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
        if not series:
            continue
        Y = np.array(series)
        finite = np.isfinite(Y)
        n = finite.sum(axis=0)
        keep = n >= max(2, (Y.shape[0] + 1) // 2)    # at least half the movements running
        Y0 = np.where(finite, Y, 0.0)
        mean = np.where(keep, Y0.sum(axis=0) / np.maximum(n, 1), np.nan)
        var = np.where(finite, (Y0 - mean) ** 2, 0.0).sum(axis=0) / np.maximum(n - 1, 1)
        sd = np.where(keep, np.sqrt(var), np.nan)
        ax.plot(t_grid, mean, color="k", lw=1.2)
        ax.fill_between(t_grid, mean - sd, mean + sd, color="tab:blue", alpha=0.3)
        ax.text(0.02, 0.95, f"{Y.shape[0]} movements", transform=ax.transAxes, fontsize=7,
                va="top")
    axes[0][0].set_ylabel("measured torque [Nm]")
    fig.savefig(path, dpi=100)


# -- confidence intervals over subjects (the at-scale report, optim.scale.report) ----------------

def bootstrap_mean_ci(values: ArrayLike, rng: np.random.Generator, n_boot: int = 2000,
                      level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 and its percentile-bootstrap confidence interval.

    The rows of ``values`` are the independent units (subjects): each resample draws
    ``n`` rows with replacement (from ``rng``, the only randomness) and takes their mean
    (NaN entries ignored, e.g. movements already ended in a torque profile); the interval is
    the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the ``n_boot`` resampled
    means (Efron & Tibshirani, *An Introduction to the Bootstrap*, 1993, eq. 13.5).

    Parameters
    ----------
    values : array_like, shape (n,) or (n, m)
        One row per subject (any unit; the result has the same).
    rng : numpy.random.Generator
    n_boot : int
    level : float

    Returns
    -------
    mean, lo, hi : ndarray, shape () or (m,)
    """
    v = np.asarray(values, dtype=float)
    if v.ndim not in (1, 2) or v.shape[0] < 1:
        raise ValueError(f"bootstrap_mean_ci needs (n,) or (n, m) values, got {v.shape}")
    if n_boot < 1:
        raise ValueError("n_boot must be >= 1")
    v2 = v.reshape(v.shape[0], -1)
    n = v2.shape[0]
    finite = np.isfinite(v2)
    v0 = np.where(finite, v2, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        mean = v0.sum(axis=0) / finite.sum(axis=0)
        idx = rng.integers(0, n, size=(n_boot, n))
        # counts of each row per resample: the resampled mean is a weighted mean
        counts = np.zeros((n_boot, n))
        np.add.at(counts, (np.repeat(np.arange(n_boot), n), idx.ravel()), 1.0)
        boot = (counts @ v0) / (counts @ finite.astype(float))
        alpha = (1.0 - level) / 2.0
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns stay NaN
        lo = np.nanquantile(boot, alpha, axis=0) if n > 1 else mean.copy()
        hi = np.nanquantile(boot, 1.0 - alpha, axis=0) if n > 1 else mean.copy()
    shape = v.shape[1:]
    return mean.reshape(shape), lo.reshape(shape), hi.reshape(shape)


def ci_generation_figure(cfg: Config, curves: Mapping[str, Mapping[str, tuple]],
                         path: str | Path, title: str = "") -> None:
    """The paper's Fig. 6 over many subjects: per generation, mean over subjects with a 95 %
    CI band, one line per stage family (``curves[label][metric] = (gen, mean, lo, hi)``,
    metrics ``B`` [Nms/rad], ``K`` [Nm/rad], ``tau_rms`` [Nm], ``T_total`` [s])."""
    fig = Figure(figsize=(16, 3.8), layout="constrained")
    axes = fig.subplots(1, 4)
    units = {"B": "$B_y$ [Nms/rad]", "K": "$K_y$ [Nm/rad]", "tau_rms": r"$\tau_{rms}$ [Nm]",
             "T_total": "$T_{total}$ [s]"}
    for ax, metric in zip(axes, units, strict=True):
        for i, (label, c) in enumerate(curves.items()):
            g, m, lo, hi = c[metric]
            ax.plot(g, m, color=f"C{i}", marker="o", ms=3, label=label)
            ax.fill_between(g, lo, hi, color=f"C{i}", alpha=0.25)
        if metric in ("B", "K"):
            ax.set_yscale("log")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("generation")
        ax.set_ylabel(units[metric])
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)


def ci_torque_figure(panels: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, int]],
                     path: str | Path, title: str = "") -> None:
    """The paper's Fig. 5 over many subjects: per stage, the mean measured torque profile
    [Nm] over subjects with its 95 % CI band (``panels[label] = (t, mean, lo, hi, n)``)."""
    fig = Figure(figsize=(3.6 * max(len(panels), 1), 3.4), layout="constrained")
    axes = fig.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)
    for ax, (label, (t, m, lo, hi, n)) in zip(axes[0], panels.items(), strict=False):
        ax.plot(t, m, color="k", lw=1.2)
        ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.35)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
        ax.text(0.02, 0.95, f"{n} subjects, 95 % CI", transform=ax.transAxes, fontsize=7,
                va="top")
    axes[0][0].set_ylabel("measured torque [Nm]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
