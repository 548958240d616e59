"""The axes of the Rerun 2D planes: ticks, the frame that maps a plane onto its view box, the grid.

Rerun's 2D views keep one scale for both screen directions and draw +y downwards; their
optional rulers show the view's own coordinates, not log-scaled gains. The planes' coordinates
differ in range (decades of K and of B; newton-metres against seconds). Each plane therefore
has a *frame* (:class:`Frame`), the tick range that covers everything logged into it so far
(every run), and the static ``Transform3D`` of ``<plane>/axes`` and of every ``<plane>/<run>``
maps that frame onto a fixed view box of :data:`BOX_W` x :data:`BOX_H` view units (the
blueprint's visual bounds), with the second coordinate growing upwards (``y_up=True``). The
grid, tick labels and axis titles are drawn in the plane's own coordinates under
``<plane>/axes`` (:func:`log_axes`); all are re-sent (static) when the frame grows. The logged
values are unchanged: positions and hover read-outs are in the plane's units (log10 for the
Z-width plane).

Entities (all static)::

    zwidth/axes                          Transform3D (the plane's frame -> view box)
    zwidth/axes/grid, .../minor_grid     LineStrips2D at the decades of K and B; lighter
                                         ones at 2..9 x each decade
    zwidth/axes/x_ticks, y_ticks, titles Points2D whose labels are the tick values and
                                         the axis titles with units
    objectives/axes/...                  the same, linear ticks at 1, 2 or 5 x 10^n in
                                         tau_rms [Nm] and T_total [s] (minor_grid empty)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from wristsim.colors import GRID_MAJOR, GRID_MINOR, LABEL_BOX

__all__ = ["BOX_H", "BOX_W", "N_TICKS", "PLANES", "Frame", "Ticks", "decade_ticks",
           "frame_for", "linear_ticks", "log_axes"]

#: The 2D planes: entity root -> ((x title, log10 axis?), (y title, log10 axis?)).
PLANES: dict[str, tuple[tuple[str, bool], tuple[str, bool]]] = {
    "zwidth": (("stiffness K [Nm/rad]", True), ("damping B [Nms/rad]", True)),
    "objectives": (("tau_rms [Nm]", False), ("T_total [s]", False)),
}
#: Width of a plane's view box [view units].
BOX_W: float = 1.6
#: Height of a plane's view box [view units].
BOX_H: float = 1.0
#: About this many linear ticks per axis.
N_TICKS: int = 5


@dataclass(frozen=True)
class Ticks:
    """Ticks of one axis in plotted coordinates (log10 of the value on a log axis)."""

    major: tuple[float, ...]
    labels: tuple[str, ...]
    minor: tuple[float, ...] = ()

    @property
    def lo(self) -> float:
        """The lowest major tick (the frame's lower edge)."""
        return self.major[0]

    @property
    def hi(self) -> float:
        """The highest major tick (the frame's upper edge)."""
        return self.major[-1]


def decade_ticks(lo: float, hi: float) -> Ticks:
    """Decade ticks ``k`` covering ``[lo, hi]`` (log10 values), minor ticks at
    ``k + log10(m)``, ``m = 2..9`` (i.e. at ``m x 10^k``)."""
    k0, k1 = math.floor(lo), math.ceil(hi)
    if k1 == k0:
        k1 = k0 + 1
    ks = range(k0, k1 + 1)
    labels = tuple(f"{10.0 ** k:.{max(0, -k)}f}" for k in ks)
    minor = tuple(k + math.log10(m) for k in range(k0, k1) for m in range(2, 10))
    return Ticks(tuple(float(k) for k in ks), labels, minor)


def linear_ticks(lo: float, hi: float, n: int = N_TICKS) -> Ticks:
    """Ticks at multiples of a step ``m x 10^k`` (``m`` in 1, 2, 5) covering ``[lo, hi]``:
    the smallest such step ``>= (hi - lo) / n``, so about ``n`` steps."""
    if hi <= lo:                    # one value: a frame of +-50 % around it (+-0.5 around 0)
        half = 0.5 * (abs(lo) if lo != 0.0 else 1.0)
        lo, hi = lo - half, hi + half
    raw = (hi - lo) / n
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw * (1 - 1e-9))
    i0, i1 = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    values = tuple(float(np.round(i * step, decimals + 1)) for i in range(i0, i1 + 1))
    return Ticks(values, tuple(f"{v:.{decimals}f}" for v in values))


@dataclass(frozen=True)
class Frame:
    """A 2D plane's tick ranges and the map of its frame onto the view box."""

    x: Ticks
    y: Ticks
    y_up: bool

    def transform(self) -> rr.Transform3D:
        """``p_view = translation + scale * p`` maps the frame onto the view box:
        ``scale = (BOX_W / (x.hi - x.lo), -+BOX_H / (y.hi - y.lo))`` (``-`` with ``y_up``),
        ``translation = -scale * (x.lo, y.lo)``."""
        sx = BOX_W / (self.x.hi - self.x.lo)
        sy = (-1.0 if self.y_up else 1.0) * BOX_H / (self.y.hi - self.y.lo)
        return rr.Transform3D(translation=[-sx * self.x.lo, -sy * self.y.lo, 0.0],
                              scale=[sx, sy, 1.0])


def frame_for(plane: str, extent: NDArray[np.float64], y_up: bool) -> Frame:
    """The frame covering ``extent = [x_min, x_max, y_min, y_max]`` (plotted coordinates)."""
    (_, x_log), (_, y_log) = PLANES[plane]
    ticks = [(decade_ticks if log else linear_ticks)(float(extent[2 * i]),
                                                     float(extent[2 * i + 1]))
             for i, log in enumerate((x_log, y_log))]
    return Frame(ticks[0], ticks[1], y_up)


def log_axes(rec: rr.RecordingStream, plane: str, frame: Frame, run_paths: Sequence[str]
             ) -> None:
    """The frame's transform (``<plane>/axes`` and every run's ``run_paths``) and its grid,
    ticks and titles, all static."""
    transform = frame.transform()
    for path in run_paths:
        rec.log(path, transform, static=True, strict=True)
    axes = f"{plane}/axes"
    rec.log(axes, transform, static=True, strict=True)
    x, y = frame.x, frame.y
    (x_title, x_log), (y_title, y_log) = PLANES[plane]

    def lines(xs: tuple[float, ...], ys: tuple[float, ...]) -> list[list[list[float]]]:
        return ([[[v, y.lo], [v, y.hi]] for v in xs]
                + [[[x.lo, v], [x.hi, v]] for v in ys])

    rec.log(f"{axes}/grid",
            rr.LineStrips2D(lines(x.major, y.major), colors=[GRID_MAJOR],
                            radii=rr.Radius.ui_points(0.75), draw_order=1.0),
            static=True, strict=True)
    rec.log(f"{axes}/minor_grid",
            rr.LineStrips2D(lines(x.minor, y.minor), colors=[GRID_MINOR],
                            radii=rr.Radius.ui_points(0.35), draw_order=0.5),
            static=True, strict=True)
    dx, dy = x.hi - x.lo, y.hi - y.lo
    rec.log(f"{axes}/x_ticks",
            rr.Points2D([[v, y.lo - 0.05 * dy] for v in x.major], labels=list(x.labels),
                        colors=[LABEL_BOX], radii=rr.Radius.ui_points(0.1), show_labels=True),
            static=True, strict=True)
    rec.log(f"{axes}/y_ticks",
            rr.Points2D([[x.lo - 0.06 * dx, v] for v in y.major], labels=list(y.labels),
                        colors=[LABEL_BOX], radii=rr.Radius.ui_points(0.1), show_labels=True),
            static=True, strict=True)
    rec.log(f"{axes}/titles",
            rr.Points2D([[x.lo + 0.5 * dx, y.lo - 0.16 * dy],
                         [x.lo + 0.12 * dx, y.hi + 0.07 * dy]],
                        labels=[x_title + (" (log scale)" if x_log else "") + " \u2192",
                                "\u2191 " + y_title + (" (log scale)" if y_log else "")],
                        colors=[LABEL_BOX], radii=rr.Radius.ui_points(0.1), show_labels=True),
            static=True, strict=True)
