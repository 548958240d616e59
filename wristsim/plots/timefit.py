"""The movement-time fit's figures: slopes with their CIs, logged beside simulated; the
movements that carry the slopes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_adaptation_profile", "plot_influence", "plot_slopes"]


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


def plot_influence(K: np.ndarray, residual: np.ndarray, groups: Sequence[tuple[str, str]],
                   pooled: dict, robustness: dict, path: str | Path) -> None:
    """Which movements carry the ``K_y`` slope (``logs timefit --influence-figure``).

    Left: ``T_total`` less every other term of eq. (T1) (partial residuals) against ``K_y``,
    per subject and mode, with the pooled slope and the slope over the split range. Right:
    the ``K_y`` and ``B_y`` slopes with their CIs after dropping the ``k`` movements that pull
    each furthest from 0.

    Parameters
    ----------
    K, residual : ndarray
        Per movement, ``K_y`` [Nm/rad] and the partial residual [s]
        (:func:`wristsim.riglogs.timefit_robust.partial_residuals`).
    groups : sequence of (str, str)
        Per movement, (subject, mode).
    pooled : dict
        The pooled fit, :meth:`~wristsim.riglogs.timefit.TimeFit.as_dict`.
    robustness : dict
        ``logs timefit --robustness``'s entry for the logged fit.
    path : str or Path
        PNG to write.
    """
    x, r = np.asarray(K, dtype=float), np.asarray(residual, dtype=float)
    fig = Figure(figsize=(11.0, 4.4))
    ax, bx = fig.subplots(1, 2)
    marks = {"constrained": "o", "unconstrained": "^"}
    subjects = sorted({g[0] for g in groups})
    for i, s in enumerate(subjects):
        for mode, mk in marks.items():
            sel = np.array([g == (s, mode) for g in groups])
            if sel.any():
                ax.scatter(x[sel], r[sel], s=16, marker=mk, color=f"C{i}", alpha=0.7,
                           label=f"{s} {mode}")
    grid = np.linspace(0.0, float(x.max()), 50)
    mean_r, mean_x = float(np.mean(r)), float(np.mean(x))
    b = pooled["slopes"]["K_y"]["estimate"]
    ax.plot(grid, mean_r + b * (grid - mean_x), "k-", lw=1.2, label=f"pooled {b:+.2f} s/(Nm/rad)")
    sp = robustness.get("split")
    if sp is not None:
        bs = sp["fit"]["slopes"]["K_y"]["estimate"]
        below = x <= sp["threshold"]
        gx = grid[grid <= sp["threshold"]]
        ax.plot(gx, float(np.mean(r[below])) + bs * (gx - float(np.mean(x[below]))), "k--",
                lw=1.2, label=f"K_y <= {sp['threshold']:.2f}: {bs:+.2f}")
        ax.axvline(sp["threshold"], color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("K_y [Nm/rad]")
    ax.set_ylabel("T_total less the other terms [s]")
    ax.set_title("the movements behind the K_y slope", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    for j, (term, fits) in enumerate(robustness["without_most_influential"].items()):
        k = np.array([f["k"] for f in fits]) + (j - 0.5) * 0.15
        est = np.array([f["estimate"] for f in fits])
        err = [est - np.array([f["ci_low"] for f in fits]),
               np.array([f["ci_high"] for f in fits]) - est]
        bx.errorbar(k, est, yerr=err, fmt="o", color=f"C{j + 2}", capsize=3,
                    label=f"{term} [{pooled['slopes'][term]['unit']}]")
    bx.axhline(0.0, color="k", lw=0.8)
    bx.set_xlabel("movements dropped (those that pull the slope furthest from 0)")
    bx.set_title(f"the slopes without them ({pooled['level']:.0%} CIs)", fontsize=10)
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_adaptation_profile(profiles: Mapping[str, dict], path: str | Path) -> None:
    """Eq. (S1)'s profile deviance against the learning rate ``b``, one curve per fit (pooled,
    then each subject), each marked at its best rate, with the 95 % threshold (3.84) and
    each fit's eq. (T1) (``K_y`` linear) as a dotted level; ``profiles``: ``name ->``
    :func:`wristsim.riglogs.sessions.adaptation_profile` output."""
    fig = Figure(figsize=(10.0, 4.4), layout="constrained")
    ax = fig.subplots()
    for i, (name, p) in enumerate(profiles.items()):
        color = f"C{i}"
        lo, hi = p["interval_95"]
        ax.plot(p["rates"], p["deviance"], color=color,
                label=f"{name} (n {p['n']}): best b {p['best_rate']:.2f}, 95 % {lo:.2f}-{hi:.2f}")
        ax.plot([p["best_rate"]], [0.0], "o", color=color)
        ax.axhline(p["linear_K_y_deviance"], color=color, ls=":", lw=1)
    ax.axhline(3.84, color="0.4", ls="--", lw=1, label="95 % threshold (3.84)")
    ax.set(xlabel="learning rate b of eq. (A1) (retention 1)",
           ylabel="profile deviance D(b)", ylim=(-10, 30),
           title="Does T_total follow the stiffness the session taught? (dotted: K_y linear)")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.savefig(path, dpi=110)
