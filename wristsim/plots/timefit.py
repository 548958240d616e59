"""The movement-time fit's figure: slopes with their CIs, logged beside simulated."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["plot_slopes"]


def plot_slopes(fits: Mapping[str, Mapping[str, dict]], path: str | Path) -> None:
    """One panel per slope (``K_y``, ``B_y``, ``generation``): estimate and CI per fit.

    Parameters
    ----------
    fits : mapping
        ``source -> fit name -> fit``: the source (e.g. ``"logged"``, ``"simulated"``) one
        colour, the fit names (``"pooled"``, then the subjects) the x positions; each fit a
        :meth:`wristsim.riglogs.timefit.TimeFit.as_dict` (``slopes``: ``estimate``,
        ``ci_low``, ``ci_high``, ``unit``; ``level``, ``response``).
    path : str or Path
        PNG to write.
    """
    sources = list(fits)
    names = list(dict.fromkeys(n for s in sources for n in fits[s]))
    terms = list(dict.fromkeys(t for s in sources for f in fits[s].values()
                               for t in f["slopes"]))
    fig = Figure(figsize=(4.0 * len(terms), 4.2))
    axes = fig.subplots(1, len(terms), squeeze=False)[0]
    width = 0.7 / max(len(sources), 1)
    for ax, term in zip(axes, terms, strict=True):
        unit, labelled = "", set()
        for j, source in enumerate(sources):
            for i, name in enumerate(names):
                fit = fits[source].get(name)
                if fit is None or term not in fit["slopes"]:
                    continue
                c = fit["slopes"][term]
                unit = c["unit"]
                x = i + (j - (len(sources) - 1) / 2) * width
                ax.errorbar([x], [c["estimate"]],
                            yerr=[[c["estimate"] - c["ci_low"]], [c["ci_high"] - c["estimate"]]],
                            fmt="o", color=f"C{j}", capsize=4,
                            label=None if source in labelled
                            else f"{source} ({fit['response']})")
                labelled.add(source)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xticks(range(len(names)), names)
        ax.set_title(f"{term} slope [{unit}]", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    level = next(iter(next(iter(fits.values())).values()))["level"]
    axes[0].legend(fontsize=8)
    fig.suptitle(f"T_total on the gains, intercept per (subject, mode): slopes with "
                 f"{level:.0%} CIs", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
