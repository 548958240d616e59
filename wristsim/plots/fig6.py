"""The paper's Fig. 6, one implementation: gains and metrics per generation.

:func:`fig6` draws one row of panels per mode (or one row for all), one line per group (a
subject, a run, or a family of runs) in each panel (:class:`Panel`: which metrics, on which
axes, with which labels), and optionally the groups' last generation on a gain plane
(:class:`GainPlane`, e.g. the Z-width plane with the passivity boundaries). A group's line is
a :class:`Curve` per metric, its spread drawn as error bars (``band=False``: mean +- sd,
:func:`sd_curves`) or as a band (``band=True``: a CI over subjects, :func:`ci_curves`).

On a log axis a spread whose lower edge is at or below zero (an sd larger than the mean) is
drawn down to the panel's bottom edge, its floor (a tenth of its smallest positive value):
a bar that runs into the bottom of the panel reaches below it. The
groups' colours skip those of the gain plane's boundaries, so that a run is never the colour
of a boundary; the plane's legend names the boundaries, the groups' dots and the markers.
Beyond :data:`MAX_LEGEND_GROUPS` groups (e.g. 20 subjects) the groups are not named in the
legends, which would cover the panels: the lines stay, one colour per group in turn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from wristsim.plots.zwidth import zwidth_axes
from wristsim.table1 import bootstrap_mean_ci, unit_means
from wristsim.table1 import field as record_field

__all__ = ["MAX_LEGEND_GROUPS", "Curve", "GainPlane", "Group", "Panel", "ci_curves", "fig6",
           "sd_curves"]

#: The most groups a legend names (more would cover the panel).
MAX_LEGEND_GROUPS = 6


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


#: The groups' colours, in turn (matplotlib's tab10), less those of the plane's boundaries.
_PALETTE = tuple(f"C{i}" for i in range(10))


def _palette(plane: GainPlane | None) -> list[str]:
    """The groups' colours: :data:`_PALETTE` without any colour a boundary is drawn in."""
    taken = [to_rgb(c) for _, _, c in (plane.boundaries.values() if plane else ())]
    free = [c for c in _PALETTE
            if all(np.abs(np.subtract(to_rgb(c), t)).max() > 0.08 for t in taken)]
    return free or list(_PALETTE)


def _floor(curves: Sequence[Curve]) -> float:
    """A tenth of the smallest positive value of the curves: a log axis' bottom edge, where
    the spreads that reach zero or below end."""
    v = np.concatenate([np.r_[c.center, c.lo, c.hi] for c in curves] or [np.ones(1)])
    v = v[np.isfinite(v) & (v > 0)]
    return float(v.min()) / 10 if v.size else 1e-12


def _line(ax: Axes, c: Curve, color: str, dashed: bool, band: bool, label: str,
          floor: float | None = None) -> None:
    style = {"color": color, "marker": "s" if dashed else "o", "ms": 3,
             "ls": "--" if dashed else "-", "label": label}
    lo = c.lo if floor is None else np.where(c.lo > floor, c.lo, floor)
    if band:
        ax.plot(c.generation, c.center, **style)
        ax.fill_between(c.generation, lo, c.hi, color=color, alpha=0.25)
    else:
        yerr = np.vstack([np.maximum(c.center - lo, 0.0), c.hi - c.center])
        ax.errorbar(c.generation, c.center, yerr=yerr, capsize=2, **style)


def _metric_panel(ax: Axes, panel: Panel, groups: Sequence[Group], row: str,
                  band: bool, colors: Sequence[str]) -> list[Axes]:
    tw = ax.twinx() if panel.twin else None
    floor = (_floor([g.curves[k] for g in groups for k in panel.metrics if k in g.curves])
             if panel.log else None)
    for i, g in enumerate(groups):
        n = len(panel.metrics) + len(panel.twin)
        for j, key in enumerate((*panel.metrics, *panel.twin)):
            if key not in g.curves:
                continue
            left = j < len(panel.metrics)
            label = g.label if n == 1 else f"{g.label}: {key}"
            _line(ax if left else tw, g.curves[key], colors[i % len(colors)], j > 0, band,
                  label, floor if left else None)
    if panel.log:
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
    ax.set_ylabel(panel.ylabel)
    if tw is not None:
        tw.set_ylabel(panel.twin_ylabel)
    if panel.title:
        ax.set_title(panel.title.format(row=row), fontsize=10)
    if panel.legend and 0 < len(groups) <= MAX_LEGEND_GROUPS:
        ax.legend(fontsize=6, ncol=2)
    return [ax] if tw is None else [ax, tw]


def _plane(ax: Axes, plane: GainPlane, groups: Sequence[Group], row: str,
           colors: Sequence[str]) -> None:
    handles = [ax.plot(x, y, color=color, lw=1.5, label=label)[0]
               for label, (x, y, color) in plane.boundaries.items()]
    any_points = False
    for i, g in enumerate(groups):
        if "K" not in g.last:
            continue
        color = colors[i % len(colors)]
        x, y = np.asarray(g.last["K"]), np.asarray(g.last["B"])
        bad = np.asarray(g.last.get("unstable", np.zeros(x.size, bool)), dtype=bool)
        dots = ax.scatter(x[~bad], y[~bad], color=color, s=25, label=g.label)
        ax.scatter(x[bad], y[bad], color=color, marker="x", s=40)
        any_points = any_points or x.size > 0
        if plane.label_points and len(groups) <= MAX_LEGEND_GROUPS:
            handles.append(dots)
    if any_points:      # what the markers mean, in grey: the colours name the groups
        handles += [Line2D([], [], color="0.4", marker="o", ls="", label="last generation"),
                    Line2D([], [], color="0.4", marker="x", ls="", label="unstable")]
    zwidth_axes(ax, log=plane.log)
    if plane.xlim is not None:
        ax.set_xlim(*plane.xlim)
    if plane.ylim is not None:
        ax.set_ylim(*plane.ylim)
    if plane.title:
        ax.set_title(plane.title.format(row=row), fontsize=10)
    ax.legend(handles=handles, fontsize=7, loc=plane.legend_loc)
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
    colors = _palette(plane)
    for row_axes, (row, groups) in zip(axes, rows.items(), strict=False):
        for ax, panel in zip(row_axes, panels, strict=False):
            _metric_panel(ax, panel, groups, row, band, colors)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_xlabel("generation")
            ax.grid(True, alpha=0.3)
        if plane is not None:
            _plane(row_axes[-1], plane, groups, row, colors)
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig
