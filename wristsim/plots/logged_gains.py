"""The logged gains on the identified rig's Z-width plane, with the boundaries that bound them.

:func:`logged_gains_figure` draws, in the project's one orientation of the plane
(:func:`wristsim.plots.zwidth.zwidth_axes`, linear over the optimizer's box), the boundaries
of the criteria named (``coupled``'s stable region shaded) and every logged gain pair by
mode; the pairs the ``coupled`` criterion rejects are ringed, blown-up movements crossed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from wristsim.colors import CRITERION_COLORS, mpl
from wristsim.config import Config
from wristsim.passivity import zwidth
from wristsim.plots.zwidth import zwidth_axes

__all__ = ["MODE_MARKERS", "logged_gains_figure"]

#: Marker per logged mode (the benchmark, the two searches).
MODE_MARKERS = {"fixed": "*", "unconstrained": "s", "constrained": "o"}


def logged_gains_figure(cfg: Config, B: ArrayLike, K: ArrayLike, modes: Sequence[str],
                        rejected: ArrayLike, blown_up: ArrayLike, path: str | Path,
                        criteria: Sequence[str] = ("exact", "client", "coupled"),
                        title: str = "") -> Figure:
    """Logged gains [Nms/rad, Nm/rad] on the plane with ``criteria``'s boundaries; written to
    ``path`` (PNG)."""
    B, K = np.asarray(B, float), np.asarray(K, float)
    rejected, blown_up = np.asarray(rejected, bool), np.asarray(blown_up, bool)
    o = cfg.optim
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax = fig.subplots()
    K_grid = np.linspace(o.K_min, o.K_max, 40)
    for crit in criteria:
        z = zwidth(cfg, crit, K_values=K_grid, B_range=(o.B_min / 2, o.B_max * 2),
                   n_B=120 if crit == "coupled" else 400)
        color = mpl(CRITERION_COLORS[crit])
        ax.plot(z.K, z.B_min, color=color, lw=1.8, label=f"{crit} boundary")
        if crit == "coupled":
            ax.fill_between(z.K, z.B_min, o.B_max * 2, color=color, alpha=0.12,
                            label="coupled-stable")
    modes = np.asarray(modes)
    for mode, marker in MODE_MARKERS.items():
        sel = modes == mode
        if sel.any():
            ax.scatter(K[sel], B[sel], marker=marker, s=60 if marker == "*" else 22,
                       color="0.25", label=f"logged, {mode} ({int(sel.sum())})", zorder=3)
    if rejected.any():
        ax.scatter(K[rejected], B[rejected], s=110, facecolors="none",
                   edgecolors=mpl(CRITERION_COLORS["coupled"]), lw=1.5, zorder=4,
                   label=f"rejected by coupled, ran stably ({int((rejected & ~blown_up).sum())})")
    if blown_up.any():
        ax.scatter(K[blown_up], B[blown_up], marker="x", s=70, color="k", zorder=5,
                   label=f"blew up ({int(blown_up.sum())})")
    zwidth_axes(ax, log=False)
    ax.set_xlim(0.0, o.K_max * 1.05)
    ax.set_ylim(0.0, o.B_max * 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
    if title:
        ax.set_title(title, fontsize=9)
    fig.savefig(path, dpi=110)
    return fig
