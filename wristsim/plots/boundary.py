r"""The sampled passivity boundary of the identified rig, and how it moves within the evidence.

Coulomb friction is not viscous damping. Under the imposed sinusoidal port motion of the
sampled criterion, ``q = A sin(w t)`` with velocity amplitude ``V = A w``, Coulomb friction
``F_c sign(qvel)`` dissipates ``4 F_c A`` per cycle and a viscous damper ``b`` dissipates
``pi b w A^2 = pi b V A``; they dissipate the same when, eq. (F1),

.. math::

    b_{eq}(V) = \frac{4 F_c}{\pi V}

(the describing function of Coulomb friction). The friction thus adds ``b_eq`` to the physical
damping for oscillations of velocity amplitude ``V`` and less for larger ones: a gain pair the
sampled criterion calls non-passive at damping ``b`` but passive at ``b + b_eq(V)`` can
oscillate only with a velocity amplitude above ``V`` (below it friction dissipates more than
the loop generates). :func:`plot_boundary_uncertainty` draws the boundary for the damping's CI,
for ``b + b_eq(V)`` at several ``V``, and for the lag one period either side.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wristsim.config import Config
from wristsim.passivity import gain_grid, zwidth
from wristsim.plots.zwidth import zwidth_axes

__all__ = ["coulomb_equivalent_damping", "plot_boundary_uncertainty"]


def coulomb_equivalent_damping(coulomb_friction: float, velocity_amplitude: float) -> float:
    """Viscous damping [Nms/rad] dissipating as much per cycle as Coulomb friction [Nm] at a
    sinusoidal velocity amplitude [rad/s], eq. (F1): ``4 F_c / (pi V)``."""
    if velocity_amplitude <= 0:
        raise ValueError("velocity amplitude must be > 0 rad/s")
    return 4.0 * coulomb_friction / (np.pi * velocity_amplitude)


def plot_boundary_uncertainty(cfg: Config, path: str | Path, *, damping_ci: tuple[float, float],
                              coulomb_friction: float,
                              velocity_amplitudes: Sequence[float] = (0.5, 1.0, 2.0),
                              points: dict[str, np.ndarray] | None = None) -> dict:
    """Sampled boundary (``B_min`` over ``K``) under the evidence's uncertainty (PNG).

    Parameters
    ----------
    cfg : Config
        The identified rig (``rig.damping`` the estimate, ``control.delay_samples`` the lag).
    path : str or Path
    damping_ci : (float, float)
        CI of the viscous damping [Nms/rad] (clipped at 0).
    coulomb_friction : float
        Identified Coulomb friction [Nm].
    velocity_amplitudes : sequence of float
        Oscillation velocity amplitudes [rad/s] for eq. (F1).
    points : dict, optional
        Label -> array (n, 2) of logged gains ``(B_y, K_y)`` in SI to overlay.

    Returns
    -------
    dict
        Curve label -> passive share of the optimizer's box (fraction of a log grid).
    """
    from matplotlib.figure import Figure

    o = cfg.optim
    Bg, K = gain_grid(cfg, 60, 40)
    b0 = cfg.rig.damping
    d0 = cfg.control.delay_samples
    cases: list[tuple[str, dict, str, str]] = [
        (f"b = {b0:.4g} (estimate), lag {d0}", {}, "k", "-")]
    for b in damping_ci:
        cases.append((f"b = {max(b, 0):.4g} (CI end)", {"rig.damping": max(b, 0.0)}, "0.5", "--"))
    for d in (d0 - 1, d0 + 1):
        if d >= 0:
            cases.append((f"lag {d}", {"control.delay_samples": d}, "C3", ":"))
    for j, v in enumerate(velocity_amplitudes):
        beq = coulomb_equivalent_damping(coulomb_friction, v)
        cases.append((f"b + b_eq(V = {v:g} rad/s) = {b0 + beq:.3g}",
                      {"rig.damping": b0 + beq}, f"C{j}", "-"))
    fig = Figure(figsize=(7.5, 5.2))
    ax = fig.subplots()
    shares = {}
    for label, over, color, ls in cases:
        c = cfg.with_overrides({**over, "passivity.criterion": "sampled"}) if over else \
            cfg.with_overrides({"passivity.criterion": "sampled"})
        z = zwidth(c, "sampled", K_values=K, B_range=(o.B_min / 10, o.B_max * 10))
        ax.plot(K, z.B_min, color=color, ls=ls, label=label)
        box = zwidth(c, "sampled", K_values=K, B_range=(o.B_min, o.B_max), n_B=Bg.size)
        shares[label] = float(box.passive.mean())
    for j, (label, pts) in enumerate((points or {}).items()):
        pts = np.asarray(pts, dtype=float)
        ax.scatter(pts[:, 1], pts[:, 0], s=14, marker="xo"[j % 2], color=f"C{j + 5}",
                   label=label, zorder=3)
    zwidth_axes(ax)
    ax.set_xlim(o.K_min, o.K_max)
    ax.set_ylim(o.B_min / 10, o.B_max * 10)
    ax.set_title("Sampled passivity boundary of the identified rig (passive: above a curve)",
                 fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return shares
