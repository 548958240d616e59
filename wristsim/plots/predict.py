"""The prediction figure: simulated against logged metrics at each logged movement's gains."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["plot_prediction"]


def plot_prediction(rows: Sequence[dict], path: str | Path) -> None:
    """Scatter of predicted vs logged ``tau_rms`` [Nm] and ``T_total`` [s], coloured by subject
    and mode: the rows of :func:`wristsim.riglogs.predict.score` (keys ``subject``, ``mode``,
    ``tau_rms``, ``tau_rms_sim``, ``T_total``, ``T_total_sim``)."""

    fig = Figure(figsize=(11, 4.8))
    axes = fig.subplots(1, 2)
    keys = sorted({(r["subject"], r["mode"]) for r in rows})
    for ax, m, unit in zip(axes, ("tau_rms", "T_total"), ("Nm", "s"), strict=True):
        for j, key in enumerate(keys):
            mine = [r for r in rows if (r["subject"], r["mode"]) == key]
            ax.scatter([r[m] for r in mine], [r[f"{m}_sim"] for r in mine], s=12,
                       color=f"C{j}", label=f"{key[0]} {key[1]}")
        lo = min(min(r[m] for r in rows), min(r[f"{m}_sim"] for r in rows))
        hi = max(max(r[m] for r in rows), max(r[f"{m}_sim"] for r in rows))
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8, label="sim = log")
        ax.set_xlabel(f"{m} logged [{unit}]")
        ax.set_ylabel(f"{m} simulated [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Prediction at each logged movement's gains (nothing fitted to these logs)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
