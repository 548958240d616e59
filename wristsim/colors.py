"""Colours shared by the PNG figures (matplotlib) and the Rerun views, one definition each.

Values are 8-bit RGB (Rerun's form); :func:`mpl` gives matplotlib's 0-1 form. The named
matplotlib colours (``tab:*``) and the viridis samples are matplotlib's own, rounded to 8 bits
(``tests/test_viz.py`` checks them against matplotlib); the rest are this project's choices for
the Rerun views' marks, grids and labels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BOUNDARY_PALETTE",
    "CRITERION_COLORS",
    "GRID_MAJOR",
    "GRID_MINOR",
    "LABEL_BOX",
    "NOT_PASSIVE",
    "PARETO",
    "PASSIVE",
    "SERIES_COLORS",
    "UNSTABLE",
    "VIRIDIS_SAMPLES",
    "generation_colors",
    "mpl",
]

RGB = tuple[int, int, int]

#: One colour per passivity criterion (matplotlib's tab:blue, tab:green, tab:red, tab:olive,
#: tab:purple).
CRITERION_COLORS: dict[str, RGB] = {
    "paper": (31, 119, 180), "exact": (44, 160, 44), "sampled": (214, 39, 40),
    "client": (188, 189, 34), "coupled": (148, 103, 189)}
#: Boundaries of criteria without a colour of their own, in turn (matplotlib's tab:purple,
#: tab:brown, tab:pink, tab:cyan).
BOUNDARY_PALETTE: tuple[RGB, ...] = ((148, 103, 189), (140, 86, 75), (227, 119, 194),
                                     (23, 190, 207))
#: Movement series q, target, tau_meas, tau_motor, tau_human (matplotlib's tab:blue, tab:gray,
#: tab:red, tab:green, tab:purple).
SERIES_COLORS: tuple[RGB, ...] = ((31, 119, 180), (127, 127, 127), (214, 39, 40),
                                  (44, 160, 44), (148, 103, 189))
#: Matplotlib's ``viridis`` colormap at 0, 1/4, 1/2, 3/4 and 1 (purple to yellow).
VIRIDIS_SAMPLES: tuple[RGB, ...] = ((68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98),
                                    (253, 231, 37))
#: Halo under an unstable individual.
UNSTABLE: RGB = (220, 20, 20)
#: Halo under a current individual inside the passivity boundary.
PASSIVE: RGB = (0, 200, 80)
#: Halo under a current individual outside the passivity boundary.
NOT_PASSIVE: RGB = (255, 150, 0)
#: The Pareto set's line and dots.
PARETO: RGB = (230, 230, 230)
#: Grid lines at the major ticks (decades, or 1, 2, 5 x 10^n).
GRID_MAJOR: RGB = (95, 95, 95)
#: Grid lines at the minor ticks (2..9 x each decade).
GRID_MINOR: RGB = (40, 40, 40)
#: Label boxes of tick values and axis titles (Rerun picks a contrasting text colour).
LABEL_BOX: RGB = (45, 45, 45)


def mpl(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """An 8-bit RGB colour as matplotlib's 0-1 RGB tuple."""
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0)


def generation_colors(gen: NDArray[np.int64], g_max: int) -> NDArray[np.uint8]:
    """Viridis colours of generations ``0..g_max`` (0: purple, ``g_max``: yellow), (n, 3).

    Each channel is interpolated linearly in :data:`VIRIDIS_SAMPLES` at ``x = gen / g_max``
    (``x = 1`` when ``g_max = 0``), ``rgb(x) = interp(x, [0, 1/4, 1/2, 3/4, 1], samples)``,
    and rounded to 8 bits.
    """
    samples = np.array(VIRIDIS_SAMPLES, dtype=float)
    x = gen / g_max if g_max > 0 else np.ones(gen.shape)
    xp = np.linspace(0.0, 1.0, len(samples))
    rgb = np.stack([np.interp(x, xp, samples[:, c]) for c in range(3)], axis=-1)
    return np.round(rgb).astype(np.uint8).reshape(-1, 3)
