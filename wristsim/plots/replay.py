"""The replay figure: a log's angle and velocity beside the rig model's replay of it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_replay"]


def plot_replay(result: Any, path: str | Path, window_s: float, title: str = "") -> None:
    """Logged vs replayed angle [rad] and velocity [rad/s] (PNG), window starts marked.

    ``result`` is a :class:`wristsim.riglogs.replay.ReplayResult` (arrays ``t``, ``q_log``,
    ``q_sim``, ``v_log``, ``v_sim``; ``velocity_nrmse``, ``position_rmse``); ``window_s`` [s]
    the replay's window length (the re-anchoring period of the replay)."""

    fig = Figure(figsize=(9, 5.5))
    ax_q, ax_v = fig.subplots(2, 1, sharex=True)
    ax_q.plot(result.t, result.q_log, label="logged", color="k", lw=1.2)
    ax_q.plot(result.t, result.q_sim, label="replayed", color="C1", lw=1.0)
    ax_v.plot(result.t, result.v_log, label="logged (smoothed angle derivative)", color="k",
              lw=1.2)
    ax_v.plot(result.t, result.v_sim, label="replayed", color="C1", lw=1.0)
    for t in np.arange(result.t[0], result.t[-1], window_s):
        for ax in (ax_q, ax_v):
            ax.axvline(t, color="0.7", lw=0.6, ls=":")
    ax_q.set_ylabel("angle [rad]")
    ax_v.set_ylabel("velocity [rad/s]")
    ax_v.set_xlabel("time [s]")
    ax_q.legend(fontsize=8)
    ax_v.legend(fontsize=8)
    ax_q.set_title(title or f"replay: velocity NRMSE {result.velocity_nrmse:.3f}, "
                   f"position RMSE {result.position_rmse * 1e3:.2f} mrad", fontsize=10)
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
