r"""The sampled passivity boundary of the identified rig, and what its Coulomb friction does.

Left panel: the ``sampled`` criterion's boundary (``B_min`` over ``K``) for the viscous
damping's estimate and CI and for the lag one period either side, with the logged gains; and
the time-domain verdict of :mod:`wristsim.friction_passivity` on a grid of the box: passive for
every sinusoid of velocity amplitude <= V within the range of motion, with the Coulomb friction
in the loop (behind the sensor: measured by it, answered by the admittance).

Right panel (:func:`velocity_share_curves`, :func:`draw_velocity_shares`): the passive share of
the box against ``V``, three ways: the friction in the loop (eq. (F6)); its describing-function
equivalent ``b + 4 F_c / (pi v)`` at each amplitude ``v <= V`` (eq. (F1)), also behind the
sensor, in the same time-domain check; and the describing-function argument as it was made
before, the ``sampled`` criterion with ``rig.damping`` raised by ``b_eq(V)`` at the one
amplitude ``V`` (blind to smaller motions, to the sampled friction's sign pattern and to the
drive's limit).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wristsim.config import Config
from wristsim.friction import coulomb_equivalent_damping
from wristsim.friction_passivity import box_share
from wristsim.passivity import gain_grid, is_passive, zwidth
from wristsim.plots.zwidth import zwidth_axes

__all__ = ["DEFAULT_VELOCITY_AMPLITUDES", "draw_velocity_shares", "plot_boundary_uncertainty",
           "velocity_share_curves"]

#: Velocity amplitudes [rad/s] of the share curves: slow oscillations to the logs' fast ones.
DEFAULT_VELOCITY_AMPLITUDES: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0, 1.1, 1.2, 1.3, 1.5, 2.0,
                                                  3.0, 4.0)

#: Curve key -> legend label of :func:`velocity_share_curves`.
SHARE_LABELS: dict[str, str] = {
    "coulomb": "Coulomb friction in the loop (time domain)",
    "equivalent": "its describing-function equivalent $b + 4F_c/(\\pi v)$, $v \\leq V$ "
                  "(time domain)",
    "former": "former argument: sampled criterion at $b + 4F_c/(\\pi V)$ (one amplitude)",
}


def velocity_share_curves(cfg: Config, velocity_amplitudes: Sequence[float] =
                          DEFAULT_VELOCITY_AMPLITUDES, n: int = 12) -> dict:
    """Passive share of the box against the velocity amplitude, three ways (module docstring).

    Returns
    -------
    dict
        ``"V"`` (the amplitudes [rad/s]), ``"coulomb"``, ``"equivalent"``, ``"former"`` (shares
        in [0, 1] of an ``n`` x ``n`` log grid of the box, :func:`wristsim.passivity.gain_grid`),
        ``"grid"`` (``(B, K)`` of the grid, flattened) and ``"verdicts"`` (mode ->
        :class:`~wristsim.friction_passivity.VelocityPassivity` per amplitude).
    """
    V = np.asarray(velocity_amplitudes, dtype=float)
    out: dict = {"V": V, "verdicts": {}}
    for mode in ("coulomb", "equivalent"):
        out[mode], out["verdicts"][mode] = box_share(cfg, V, mode, n, n)
    Bg, Kg = (a.ravel() for a in np.meshgrid(*gain_grid(cfg, n, n)))
    out["grid"] = (Bg, Kg)
    former = []
    for v in V:
        b = cfg.rig.damping + float(coulomb_equivalent_damping(cfg.rig.coulomb_friction, v))
        former.append(float(is_passive(cfg.with_overrides({"rig.damping": b}), Bg, Kg,
                                       "sampled").mean()))
    out["former"] = np.array(former)
    return out


def draw_velocity_shares(ax, curves: dict, title: str | None = None) -> None:
    """Draw :func:`velocity_share_curves` on a matplotlib axis (shares in %)."""
    styles = {"coulomb": ("C3", "-", "o"), "equivalent": ("C0", "-", "s"),
              "former": ("0.45", "--", "")}
    for key, (color, ls, marker) in styles.items():
        ax.plot(curves["V"], 100 * np.asarray(curves[key]), color=color, ls=ls, marker=marker,
                ms=4, label=SHARE_LABELS[key])
    ax.set_xlabel("velocity amplitude $V$ [rad/s]: every sinusoid of $v \\leq V$ within the "
                  "stops")
    ax.set_ylabel("passive share of the search box [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=10)


def _draw_sampled_cases(ax, cfg: Config, damping_ci: tuple[float, float]) -> dict:
    """The ``sampled`` boundary for the damping's estimate and CI ends and the lag +-1 period;
    label -> passive share of the box (a 60 x 40 log grid)."""
    o = cfg.optim
    Bg, K = gain_grid(cfg, 60, 40)
    b0, d0 = cfg.rig.damping, cfg.control.delay_samples
    cases: list[tuple[str, dict, str, str]] = [
        (f"sampled, b = {b0:.4g} (estimate), lag {d0}", {}, "k", "-")]
    for b in damping_ci:
        cases.append((f"sampled, b = {max(b, 0):.4g} (CI end)", {"rig.damping": max(b, 0.0)},
                      "0.5", "--"))
    for d in (d0 - 1, d0 + 1):
        if d >= 0:
            cases.append((f"sampled, lag {d}", {"control.delay_samples": d}, "C3", ":"))
    shares = {}
    for label, over, color, ls in cases:
        c = cfg.with_overrides({**over, "passivity.criterion": "sampled"})
        z = zwidth(c, "sampled", K_values=K, B_range=(o.B_min / 10, o.B_max * 10))
        ax.plot(K, z.B_min, color=color, ls=ls, label=label)
        box = zwidth(c, "sampled", K_values=K, B_range=(o.B_min, o.B_max), n_B=Bg.size)
        shares[label] = float(box.passive.mean())
    return shares


def _draw_grid_verdict(ax, curves: dict, velocity: float) -> None:
    """The friction-in-the-loop verdict on the share curves' grid at the amplitude nearest
    ``velocity`` [rad/s]."""
    i = int(np.argmin(np.abs(curves["V"] - velocity)))
    ok = curves["verdicts"]["coulomb"][i].passive
    gB, gK = curves["grid"]
    ax.scatter(gK[ok], gB[ok], s=22, facecolors="none", edgecolors="C2", zorder=2,
               label=f"passive, friction in the loop, every $v \\leq$ {curves['V'][i]:g} rad/s")
    ax.scatter(gK[~ok], gB[~ok], s=8, color="0.6", marker=".", zorder=2,
               label="not passive there (time domain)")


def plot_boundary_uncertainty(cfg: Config, path: str | Path, *, damping_ci: tuple[float, float],
                              velocity_amplitudes: Sequence[float] = DEFAULT_VELOCITY_AMPLITUDES,
                              grid_velocity: float = 1.0,
                              points: dict[str, np.ndarray] | None = None) -> dict:
    """Sampled boundary under the evidence's uncertainty and the friction's time-domain verdict
    (PNG, two panels; module docstring).

    Parameters
    ----------
    cfg : Config
        The identified rig (``rig.damping`` the estimate, ``rig.coulomb_friction``,
        ``control.delay_samples`` the lag).
    path : str or Path
    damping_ci : (float, float)
        CI of the viscous damping [Nms/rad] (clipped at 0).
    velocity_amplitudes : sequence of float
        Amplitudes ``V`` [rad/s] of the share curves.
    grid_velocity : float
        The ``V`` [rad/s] whose verdict the left panel shows on the grid (one of
        ``velocity_amplitudes``).
    points : dict, optional
        Label -> array (n, 2) of logged gains ``(B_y, K_y)`` in SI to overlay.

    Returns
    -------
    dict
        Label -> passive share of the optimizer's box (fraction of a log grid).
    """
    from matplotlib.figure import Figure

    o = cfg.optim
    fig = Figure(figsize=(13, 5.2), layout="constrained")
    ax, ax_share = fig.subplots(1, 2, width_ratios=(1.1, 1.0))
    shares = _draw_sampled_cases(ax, cfg, damping_ci)
    curves = velocity_share_curves(cfg, velocity_amplitudes)
    names = {"coulomb": "time domain, friction in the loop, every v <= {v:g} rad/s",
             "equivalent": "time domain, its describing-function equivalent, every v <= {v:g} "
                           "rad/s",
             "former": "former argument, sampled at b + b_eq({v:g} rad/s)"}
    for key, name in names.items():
        for v, s in zip(curves["V"], curves[key], strict=True):
            shares[name.format(v=v)] = float(s)
    _draw_grid_verdict(ax, curves, grid_velocity)
    for j, (label, pts) in enumerate((points or {}).items()):
        pts = np.asarray(pts, dtype=float)
        ax.scatter(pts[:, 1], pts[:, 0], s=14, marker="xo"[j % 2], color=f"C{j + 5}",
                   label=label, zorder=3)
    zwidth_axes(ax)
    ax.set_xlim(o.K_min, o.K_max)
    ax.set_ylim(o.B_min / 10, o.B_max * 10)
    ax.set_title("Sampled boundary of the identified rig (passive: above a curve; no gain of "
                 "the box is)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    draw_velocity_shares(ax_share, curves, f"Coulomb friction {cfg.rig.coulomb_friction:.3g} Nm "
                         "behind the sensor: the box's passive share")
    fig.savefig(path, dpi=110)
    return shares
