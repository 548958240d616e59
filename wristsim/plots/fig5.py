"""The paper's Fig. 5, one implementation: measured torque profiles per Table I stage.

One panel per stage (:class:`Profiles`: the stage's movements resampled on one time grid,
:func:`resample`); in each panel, :func:`fig5` draws one of

- ``spread="sd"``: the mean profile and a band of +- one sample sd over the stage's
  movements, where at least half of them (and at least two) are still running; with
  ``by_subject=True`` one such line and band per subject (the rig's logs);
- ``spread="ci"``: the mean over subjects of each subject's mean profile and its percentile
  bootstrap CI over subjects (:func:`wristsim.table1.bootstrap_mean_ci`; one resample per
  panel with data, panels in order, from the generator given).

A panel's note says how many movements or subjects it shows and, if any movements of the
stage have no stored profile, how many are missing.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wristsim.table1 import bootstrap_mean_ci

__all__ = ["Profiles", "fig5", "resample", "sd_band"]


@dataclass(frozen=True)
class Profiles:
    """The torque profiles of one stage on a common grid.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Time since the movement's start [s].
    tau : ndarray, shape (n, m)
        Measured torque of each movement [Nm]; NaN after the movement ended.
    subject : tuple
        The subject of each row (``n`` entries; needed by ``by_subject`` and ``spread="ci"``).
    missing : int
        Movements of the stage whose profile was not stored.
    """

    t: np.ndarray
    tau: np.ndarray
    subject: tuple = field(default=())
    missing: int = 0

    @property
    def n(self) -> int:
        """Number of profiles."""
        return int(np.shape(self.tau)[0]) if np.size(self.tau) else 0


def resample(t: np.ndarray, tau: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A movement's torque [Nm] at the times ``grid`` [s] (linear; NaN after its end)."""
    return np.interp(grid, t, tau, right=np.nan)


def sd_band(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and mean -+ sample sd of profiles (rows) where at least half of them, and at
    least two, are running (NaN elsewhere) [unit of ``tau``]."""
    Y = np.atleast_2d(np.asarray(tau, dtype=float))
    finite = np.isfinite(Y)
    n = finite.sum(axis=0)
    keep = n >= max(2, (Y.shape[0] + 1) // 2)
    Y0 = np.where(finite, Y, 0.0)
    mean = np.where(keep, Y0.sum(axis=0) / np.maximum(n, 1), np.nan)
    var = np.where(finite, (Y0 - mean) ** 2, 0.0).sum(axis=0) / np.maximum(n - 1, 1)
    sd = np.where(keep, np.sqrt(var), np.nan)
    return mean, mean - sd, mean + sd


def _by_subject(p: Profiles) -> dict[Any, np.ndarray]:
    """Rows per subject, subjects in order of first appearance."""
    if len(p.subject) != p.n:
        raise ValueError(f"Profiles: {p.n} rows but {len(p.subject)} subjects")
    out: dict[Any, list[int]] = {}
    for i, s in enumerate(p.subject):
        out.setdefault(s, []).append(i)
    return {s: np.asarray(p.tau)[rows] for s, rows in out.items()}


def _panel(ax: Axes, p: Profiles, spread: str, by_subject: bool,
           rng: np.random.Generator | None, n_boot: int, level: float) -> str:
    """Draw one panel's lines and bands; return its note."""
    if spread == "ci":
        groups = _by_subject(p)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # ticks after every movement
            per = np.array([np.nanmean(v, axis=0) for v in groups.values()])
        m, lo, hi = bootstrap_mean_ci(per, rng, n_boot, level)
        ax.plot(p.t, m, color="k", lw=1.2)
        ax.fill_between(p.t, lo, hi, color="tab:blue", alpha=0.35)
        return f"{per.shape[0]} subjects, {100 * level:g} % CI"
    if by_subject:
        for j, (s, rows) in enumerate(_by_subject(p).items()):
            m, lo, hi = sd_band(rows)
            ax.plot(p.t, m, color=f"C{j}", lw=1.2, label=f"{s} (n={rows.shape[0]})")
            ax.fill_between(p.t, lo, hi, color=f"C{j}", alpha=0.25, linewidth=0)
        ax.legend(fontsize=7, loc="lower left")
        return ""
    m, lo, hi = sd_band(p.tau)
    ax.plot(p.t, m, color="k", lw=1.2)
    ax.fill_between(p.t, lo, hi, color="tab:blue", alpha=0.3)
    return f"{p.n} movements"


def fig5(panels: Mapping[str, Profiles], path: str | Path | None = None, *,
         spread: str = "sd", by_subject: bool = False, rng: np.random.Generator | None = None,
         n_boot: int = 500, level: float = 0.95, ylabel: str = "measured torque [Nm]",
         title: str = "") -> Figure:
    """The paper's Fig. 5: one panel per stage (module docstring).

    Parameters
    ----------
    panels : mapping of str to Profiles
        Stage label (the panel's title) -> its profiles, in the panels' order.
    path : str or Path, optional
        Where the PNG goes (nothing is written without one).
    spread : {"sd", "ci"}
    by_subject : bool
        With ``spread="sd"``: one line and band per subject.
    rng : numpy.random.Generator, optional
        Required for ``spread="ci"``.
    n_boot : int
    level : float
        Coverage of the CI.
    ylabel, title : str
        The torque axis' label; the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if spread not in ("sd", "ci"):
        raise ValueError(f"spread must be sd or ci, got {spread!r}")
    if spread == "ci" and rng is None:
        raise ValueError("spread='ci' needs a random generator")
    # a bare Figure (no pyplot): the caller's matplotlib backend is left alone
    fig = Figure(figsize=(3.8 * max(len(panels), 1), 3.4), layout="constrained")
    axes = fig.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    for ax, (label, p) in zip(axes, panels.items(), strict=False):
        notes = [_panel(ax, p, spread, by_subject, rng, n_boot, level) if p.n else "no traces"]
        if p.missing:
            notes.append(f"{p.missing} of {p.n + p.missing} traces missing")
        note = "; ".join(n for n in notes if n)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
        if note:
            ax.text(0.02, 0.95, note, transform=ax.transAxes, fontsize=7, va="top")
    axes[0].set_ylabel(ylabel)
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig
