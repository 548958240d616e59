"""Colours shared by the PNG figures (matplotlib) and the Rerun views, one definition each.

Values are 8-bit RGB (Rerun's form); :func:`mpl` gives matplotlib's 0-1 form.
"""

from __future__ import annotations

__all__ = ["CRITERION_COLORS", "mpl"]

#: One colour per passivity criterion (matplotlib's tab:blue, tab:green, tab:red).
CRITERION_COLORS: dict[str, tuple[int, int, int]] = {
    "paper": (31, 119, 180), "exact": (44, 160, 44), "sampled": (214, 39, 40)}


def mpl(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """An 8-bit RGB colour as matplotlib's 0-1 RGB tuple."""
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0)
