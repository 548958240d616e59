"""Figures as PNG files (matplotlib, no display): the Z-width plots.

:func:`zwidth_figure` draws the paper's Fig. 3 (eq. 4's boundary for several inner-loop
gain sets, passive region shaded) and a second panel comparing the boundaries of every
criterion of :data:`~wristsim.passivity.CRITERIA` (``paper``, ``exact``, ``sampled`` and the
rig optimizer's ``client`` curve ``K_y = c B_y^2``) of the configured rig, each in its colour
of :data:`~wristsim.colors.CRITERION_COLORS`; :func:`zwidth_curves` gives the same curves as
rows for a CSV file.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from wristsim.colors import CRITERION_COLORS, mpl
from wristsim.config import Config
from wristsim.passivity import CRITERIA, ZWidth, zwidth

__all__ = ["B_LABEL", "GAIN_SETS", "K_LABEL", "ZWidthCurve", "write_curves_csv",
           "zwidth_axes", "zwidth_curves", "zwidth_figure"]

#: The Z-width plane has one orientation in every figure of the project (and in the Rerun
#: view): the admittance stiffness K_y across, the admittance damping B_y up, both log scaled,
#: as in the paper's Fig. 3.
K_LABEL = "admittance stiffness $K_y$ [Nm/rad]"
B_LABEL = "admittance damping $B_y$ [Nms/rad]"


def zwidth_axes(ax: Axes, *, log: bool = True) -> None:
    """Label ``ax`` as the Z-width plane: ``K_y`` [Nm/rad] across, ``B_y`` [Nms/rad] up."""
    if log:
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel(K_LABEL)
    ax.set_ylabel(B_LABEL)

# Inner-loop gain sets of the first panel, as multiples of the configured (kp, kd):
# the paper's Fig. 3 varies P and D around the rig's values.
GAIN_SETS: tuple[tuple[float, float], ...] = ((1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (0.5, 0.5))


@dataclass(frozen=True)
class ZWidthCurve:
    """One boundary: criterion, inner-loop gains (motor side) and the region."""

    label: str
    kp: float       #: motor-side P [Nm/rad]
    kd: float       #: motor-side D [Nms/rad]
    region: ZWidth


def zwidth_curves(cfg: Config, criterion: str, K_values: np.ndarray | None = None
                  ) -> tuple[list[ZWidthCurve], list[ZWidthCurve]]:
    """Boundaries of both panels: (gain sets under ``criterion``, all criteria at cfg's gains)."""
    c = cfg.control
    panel1 = []
    for fp, fd in GAIN_SETS:
        kp, kd = c.kp * fp, c.kd * fd
        sub = cfg.with_overrides({"control.kp": kp, "control.kd": kd})
        label = f"P = {kp:.4g} Nm/rad, D = {kd:.4g} Nms/rad"
        panel1.append(ZWidthCurve(label, kp, kd, zwidth(sub, criterion, K_values)))
    panel2 = [ZWidthCurve(name, c.kp, c.kd, zwidth(cfg, name, K_values)) for name in CRITERIA]
    return panel1, panel2


def _draw(ax: Axes, curves: Sequence[ZWidthCurve], colors: Sequence, title: str,
          cfg: Config) -> None:
    for curve, color in zip(curves, colors, strict=True):
        z = curve.region
        # shade the passive cells of the evaluated grid, then draw the lower boundary
        ax.contourf(z.K, z.B_grid, z.passive.T.astype(float), levels=[0.5, 1.5],
                    colors=[color], alpha=0.12)
        ax.plot(z.K, z.B_min, color=color, lw=2, label=curve.label)
    o = cfg.optim
    ax.add_patch(Rectangle((o.K_min, o.B_min), o.K_max - o.K_min, o.B_max - o.B_min,
                               fill=False, ls="--", color="0.3", label="optimizer box"))
    zwidth_axes(ax)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(True, which="both", alpha=0.3)


def zwidth_figure(cfg: Config, path: str | Path, criterion: str = "paper",
                  K_values: np.ndarray | None = None,
                  overlay: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                  ) -> tuple[list[ZWidthCurve], list[ZWidthCurve]]:
    """Write the two-panel Z-width figure to ``path`` (PNG) and return its curves.

    Parameters
    ----------
    cfg : Config
    path : str or Path
    criterion : str
        Criterion of the first panel (the paper's Fig. 3 uses ``"paper"``, eq. 4).
    K_values : ndarray, optional
        Stiffness grid [Nm/rad].
    overlay : (K, B, passive), optional
        Empirical probe points drawn on the second panel (filled: passive, crosses: not).
    """
    panel1, panel2 = zwidth_curves(cfg, criterion, K_values)
    # a bare Figure: no pyplot, so the caller's matplotlib backend is left alone
    fig = Figure(figsize=(12, 5), layout="constrained")
    axes = fig.subplots(1, 2)
    c = cfg.control
    _draw(axes[0], panel1, [f"C{i}" for i in range(len(panel1))],
          f"Z-width under the '{criterion}' criterion for several (P, D)\n"
          "(shaded: passive; the paper's Fig. 3 is the 'paper' criterion)", cfg)
    _draw(axes[1], panel2, [mpl(CRITERION_COLORS[cv.label]) for cv in panel2],
          f"{' vs '.join(CRITERIA)}, rig defaults:\n{c.admittance_form}, D on "
          f"{c.derivative_on}, {c.rate_hz:g} Hz, delay {c.delay_samples}, "
          f"b = {cfg.rig.damping:g} Nms/rad", cfg)
    if overlay is not None:
        K, B, passive = (np.asarray(a) for a in overlay)
        axes[1].scatter(K[passive], B[passive], marker="o", color="k", s=18,
                        label="probe: absorbs energy")
        axes[1].scatter(K[~passive], B[~passive], marker="x", color="k", s=24,
                        label="probe: generates energy")
        axes[1].legend(fontsize=7, loc="lower right")
    fig.savefig(path, dpi=110)
    return panel1, panel2


def write_curves_csv(path: str | Path, panels: Sequence[Sequence[ZWidthCurve]]) -> None:
    """CSV with one row per (panel, curve, K): ``B_min`` [Nms/rad], NaN where none is passive."""
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["panel", "criterion", "kp_Nm_per_rad", "kd_Nms_per_rad", "K_Nm_per_rad",
                    "B_min_Nms_per_rad", "monotone"])
        for i, panel in enumerate(panels, start=1):
            for curve in panel:
                z = curve.region
                for k, b, m in zip(z.K, z.B_min, z.monotone, strict=True):
                    w.writerow([i, z.criterion, f"{curve.kp:.6g}", f"{curve.kd:.6g}",
                                f"{k:.6g}", f"{b:.6g}", int(m)])
