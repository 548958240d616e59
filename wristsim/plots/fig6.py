"""The paper's Fig. 6, one implementation: gains and metrics per generation.

:func:`fig6` draws one row of panels per mode (or one row for all), one line per group (a
subject, a run, or a family of runs) in each panel (:class:`Panel`: which metrics, on which
axes, with which labels), and optionally the groups' last generation on a gain plane
(:class:`GainPlane`, e.g. the Z-width plane with the passivity boundaries). A group's line is
a :class:`Curve` per metric, its spread drawn as error bars (``band=False``: mean +- sd,
:func:`sd_curves`) or as a band (``band=True``: a CI over subjects, :func:`ci_curves`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from wristsim.plots.zwidth import zwidth_axes
from wristsim.table1 import bootstrap_mean_ci, unit_means
from wristsim.table1 import field as record_field

__all__ = ["Curve", "GainPlane", "Group", "Panel", "ci_curves", "fig6", "sd_curves"]


@dataclass(frozen=True)
class Curve:
    """One metric per generation: centre and lower/upper edge of its spread (its unit)."""

    generation: np.ndarray
    center: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class Group:
    """One line of every panel: a label, a :class:`Curve` per metric and, for the gain plane,
    the last generation's points (``x``, ``y`` keys of :class:`GainPlane`, ``unstable``)."""

    label: str
    curves: Mapping[str, Curve]
    last: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Panel:
    """One panel per row: ``metrics`` on its axis (solid, then dashed), ``twin`` dashed on a
    second y axis; ``{row}`` in ``title`` is replaced by the row's name."""

    metrics: tuple[str, ...]
    ylabel: str
    title: str = ""
    twin: tuple[str, ...] = ()
    twin_ylabel: str = ""
    log: bool = False
    legend: bool = False


@dataclass(frozen=True)
class GainPlane:
    """The last panel of a row: the groups' last generation in the Z-width plane (``K`` and
    ``B`` keys of :attr:`Group.last` [Nm/rad, Nms/rad], in the project's one orientation,
    :func:`wristsim.plots.zwidth.zwidth_axes`), crosses for unstable movements;
    ``boundaries`` maps a label to ``(K, B, colour)`` curves; ``label_points``: the groups'
    points in the legend."""

    title: str = ""
    log: bool = False
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    boundaries: Mapping[str, tuple[np.ndarray, np.ndarray, Any]] = field(default_factory=dict)
    legend_loc: str = "best"
    label_points: bool = True


def sd_curves(records: Sequence[Any], metrics: Sequence[str]) -> dict[str, Curve]:
    """Per generation, mean -+ sample sd of each metric over the records (NaN ignored; sd 0
    for a single record)."""
    gens = np.array(sorted({record_field(r, "generation") for r in records}))
    out = {}
    for key in metrics:
        ms = []
        for g in gens:
            v = np.array([record_field(r, key) for r in records
                          if record_field(r, "generation") == g], dtype=float)
            s = float(np.nanstd(v, ddof=1)) if np.sum(np.isfinite(v)) > 1 else 0.0
            ms.append((float(np.nanmean(v)), s))
        m = np.array([a for a, _ in ms])
        s = np.array([b for _, b in ms])
        out[key] = Curve(gens, m, m - s, m + s)
    return out


def ci_curves(records: Sequence[Any], metrics: Sequence[str], units: Sequence[Any],
              generations: Sequence[int], rng: np.random.Generator, n_boot: int = 2000
              ) -> dict[str, Curve]:
    """Per generation, the mean over ``units`` (subjects) of each subject's mean and its
    bootstrap CI (one resample per metric, in order, over all generations at once)."""
    gens = np.asarray(generations)
    out = {}
    for key in metrics:
        per = np.array([unit_means([r for r in records if record_field(r, "generation") == g],
                                   key, units) for g in gens]).T
        m, lo, hi = bootstrap_mean_ci(per, rng, n_boot)
        out[key] = Curve(gens, m, lo, hi)
    return out


def _line(ax: Axes, c: Curve, color: str, dashed: bool, band: bool, label: str) -> None:
    style = {"color": color, "marker": "s" if dashed else "o", "ms": 3,
             "ls": "--" if dashed else "-", "label": label}
    if band:
        ax.plot(c.generation, c.center, **style)
        ax.fill_between(c.generation, c.lo, c.hi, color=color, alpha=0.25)
    else:
        yerr = np.vstack([c.center - c.lo, c.hi - c.center])
        ax.errorbar(c.generation, c.center, yerr=yerr, capsize=2, **style)


def _metric_panel(ax: Axes, panel: Panel, groups: Sequence[Group], row: str,
                  band: bool) -> list[Axes]:
    tw = ax.twinx() if panel.twin else None
    for i, g in enumerate(groups):
        n = len(panel.metrics) + len(panel.twin)
        for j, key in enumerate((*panel.metrics, *panel.twin)):
            if key not in g.curves:
                continue
            target = ax if j < len(panel.metrics) else tw
            label = g.label if n == 1 else f"{g.label}: {key}"
            _line(target, g.curves[key], f"C{i}", j > 0, band, label)
    if panel.log:
        ax.set_yscale("log")
    ax.set_ylabel(panel.ylabel)
    if tw is not None:
        tw.set_ylabel(panel.twin_ylabel)
    if panel.title:
        ax.set_title(panel.title.format(row=row), fontsize=10)
    if panel.legend and groups:
        ax.legend(fontsize=6, ncol=2)
    return [ax] if tw is None else [ax, tw]


def _plane(ax: Axes, plane: GainPlane, groups: Sequence[Group], row: str) -> None:
    for label, (x, y, color) in plane.boundaries.items():
        ax.plot(x, y, color=color, lw=1.5, label=label)
    for i, g in enumerate(groups):
        if "K" not in g.last:
            continue
        x, y = np.asarray(g.last["K"]), np.asarray(g.last["B"])
        bad = np.asarray(g.last.get("unstable", np.zeros(x.size, bool)), dtype=bool)
        ax.scatter(x[~bad], y[~bad], color=f"C{i}", s=25,
                   label=g.label if plane.label_points else None)
        ax.scatter(x[bad], y[bad], color=f"C{i}", marker="x", s=40)
    zwidth_axes(ax, log=plane.log)
    if plane.xlim is not None:
        ax.set_xlim(*plane.xlim)
    if plane.ylim is not None:
        ax.set_ylim(*plane.ylim)
    if plane.title:
        ax.set_title(plane.title.format(row=row), fontsize=10)
    ax.legend(fontsize=7, loc=plane.legend_loc)
    ax.grid(True, alpha=0.3)


def fig6(rows: Mapping[str, Sequence[Group]], panels: Sequence[Panel],
         path: str | Path | None = None, *, band: bool = False,
         plane: GainPlane | None = None, title: str = "") -> Figure:
    """The paper's Fig. 6 (module docstring).

    Parameters
    ----------
    rows : mapping of str to sequence of Group
        One row of panels per entry (e.g. per mode), its groups one line each.
    panels : sequence of Panel
        The per-generation panels of each row, left to right.
    path : str or Path, optional
        Where the PNG goes (nothing is written without one).
    band : bool
        Spread as bands (CIs) instead of error bars (sds).
    plane : GainPlane, optional
        A last panel per row with the last generation's gains.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    ncol = len(panels) + (plane is not None)
    wide = 4.0 if plane is None else 5.0
    fig = Figure(figsize=(wide * ncol, (3.8 if plane is None else 4.2) * max(len(rows), 1)),
                 layout="constrained")
    axes = fig.subplots(max(len(rows), 1), ncol, squeeze=False)
    for row_axes, (row, groups) in zip(axes, rows.items(), strict=False):
        for ax, panel in zip(row_axes, panels, strict=False):
            _metric_panel(ax, panel, groups, row, band)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlabel("generation")
            ax.grid(True, alpha=0.3)
        if plane is not None:
            _plane(row_axes[-1], plane, groups, row)
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig
