"""The 2D planes of a Rerun recording: the Z-width plane and the objectives plane of each run.

Entities (``<run>`` escaped; the axes are :mod:`wristsim.viz.axes`'s)::

    zwidth/<run>                         static Transform3D, the same as zwidth/axes
    zwidth/<run>/boundary/<criterion>    LineStrips2D (log10 K, log10 B), static
    zwidth/<run>/evaluated               Points2D, every individual so far, colour =
                                         generation, label (shown on hover) = its gains
                                         and objectives
    zwidth/<run>/unstable                Points2D, red halo under the unstable ones
    zwidth/<run>/current                 Points2D, halo under the current generation
                                         (green: passive, orange: not passive), the
                                         same hover labels
    objectives/<run>/evaluated|unstable|current   the same in the (tau_rms [Nm], T_total [s])
                                         plane
    objectives/<run>/pareto              LineStrips2D + Points2D, the caller's Pareto set
                                         (label shown on hover = its objectives)

A generation is logged on ``generation``, on ``evaluation`` (the last movement logged so far)
and on ``sim_time`` at ``generation`` nanoseconds (one distinct instant each, so that a hover
read-out names one row).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike, NDArray

from wristsim.colors import (
    BOUNDARY_PALETTE,
    CRITERION_COLORS,
    NOT_PASSIVE,
    PARETO,
    PASSIVE,
    UNSTABLE,
    generation_colors,
)
from wristsim.viz.axes import Frame, frame_for, log_axes
from wristsim.viz.blueprint import TIMELINE

__all__ = ["Planes", "entity_path"]


def entity_path(view: str, run: str) -> str:
    """The entity of ``run`` in ``view``: ``<view>/<run>`` with the run label escaped."""
    return f"{view}/{rr.escape_entity_path_part(run)}"


# -- finite data and labels ---------------------------------------------------------------
def _log10(x: ArrayLike) -> NDArray[np.float64]:
    """``log10`` with NaN (no warning) for non-positive or non-finite input."""
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.log10(np.where(x > 0, x, np.nan))
    return np.where(np.isfinite(y), y, np.nan)


def _finite_runs(xy: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Split an (n, 2) polyline at non-finite rows; keep pieces of >= 2 points."""
    ok = np.isfinite(xy).all(axis=1)
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [xy[a:b] for a, b in zip(starts, stops, strict=True) if b - a >= 2]


def _point_label(g: int, b: float, k: float, tau: float, t_total: float) -> str:
    """Hover text of one evaluated individual."""
    return (f"gen {g}: K {k:.3g} Nm/rad, B {b:.3g} Nms/rad, "
            f"tau_rms {tau:.3g} Nm, T_total {t_total:.2f} s")


class Planes:
    """The 2D planes of one recording: each run's history, the planes' frames and the marks.

    Parameters
    ----------
    recording : rerun.RecordingStream
    y_up : bool
        Draw the planes with their second coordinate growing upwards.
    """

    def __init__(self, recording: rr.RecordingStream, y_up: bool) -> None:
        self.recording = recording
        self.y_up = y_up
        self._runs_2d: list[str] = []
        self._history: dict[str, dict[str, list[NDArray]]] = {}
        self._extent: dict[str, NDArray[np.float64]] = {}
        self._frame: dict[str, Frame] = {}

    def log_boundaries(self, run: str,
                       curves: Mapping[str, tuple[ArrayLike, ArrayLike]]) -> None:
        """Passivity boundaries ``{criterion: (K [Nm/rad], B [Nms/rad])}`` in the Z-width
        plane (static), as (log10 K, log10 B) split at NaN or non-positive values."""
        self._init_2d(run)
        for i, (name, (K, B)) in enumerate(curves.items()):
            xy = np.column_stack([_log10(K).reshape(-1), _log10(B).reshape(-1)])
            color = CRITERION_COLORS.get(name, BOUNDARY_PALETTE[i % len(BOUNDARY_PALETTE)])
            strips = _finite_runs(xy)
            self.recording.log(
                f"{entity_path('zwidth', run)}/boundary/{rr.escape_entity_path_part(name)}",
                rr.LineStrips2D(strips, colors=[color] * len(strips), labels=[name] * len(strips),
                                radii=rr.Radius.ui_points(1.5), draw_order=10.0),
                static=True, strict=True)
            self._grow("zwidth", xy)

    def log_generation(self, run: str, generation: int, cols: list[NDArray[np.float64]],
                       flags: list[NDArray[np.bool_]], pareto_front: ArrayLike | None,
                       n_evaluations: int) -> None:
        """One generation, ``cols = [B, K, tau_rms, T_total]`` and ``flags = [unstable,
        passive]`` (equal lengths), on both planes with the run's history and ``pareto_front``
        (``n_evaluations``: movements logged so far)."""
        zw, obj, labels = self._append_history(run, generation, cols, flags[0])
        front = None
        if pareto_front is not None:
            front = np.asarray(pareto_front, dtype=float).reshape(-1, 2)
            front = front[np.lexsort((front[:, 1], front[:, 0]))]
        hist = self._history[run]
        gen = np.concatenate(hist["gen"])
        marks = {"colors": generation_colors(gen, int(gen.max())),
                 "unstable": np.concatenate(hist["unstable"]),
                 "labels": np.concatenate(hist["label"]),
                 "current_colors": np.where(flags[1][:, None], PASSIVE,
                                            NOT_PASSIVE).astype(np.uint8),
                 "current_labels": labels}
        self._init_2d(run)
        self._grow("zwidth", zw)
        self._grow("objectives", obj if front is None else np.concatenate([obj, front]))
        self._set_generation_time(generation, n_evaluations)
        for view, key, current in (("zwidth", "zw", zw), ("objectives", "obj", obj)):
            base = entity_path(view, run)
            self._log_marks(base, np.concatenate(hist[key]), current, **marks)
            if view == "objectives" and front is not None:
                self._log_pareto(base, front)
        self.recording.reset_time()

    def _append_history(self, run: str, generation: int, cols: list[NDArray[np.float64]],
                        unstable: NDArray[np.bool_]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray]:
        """Add a generation ``cols = [B, K, tau_rms, T_total]`` to ``run``'s history; return
        its plane coordinates ``(log10 K, log10 B)``, ``(tau_rms, T_total)`` and labels."""
        m = cols[0].size
        hist = self._history.setdefault(run, {k: [] for k in
                                              ("gen", "zw", "obj", "unstable", "label")})
        zw = np.column_stack([_log10(cols[1]), _log10(cols[0])])        # (log10 K, log10 B)
        obj = np.column_stack([cols[2], cols[3]])                       # (tau_rms, T_total)
        labels = np.array([_point_label(generation, *v) for v in zip(*cols, strict=True)],
                          dtype=object)
        hist["gen"].append(np.full(m, generation, np.int64))
        hist["zw"].append(zw)
        hist["obj"].append(obj)
        hist["unstable"].append(unstable)
        hist["label"].append(labels)
        return zw, obj, labels

    def _set_generation_time(self, generation: int, n_evaluations: int) -> None:
        """Log on ``generation``, on ``evaluation`` at the last movement logged so far and at
        ``sim_time`` = ``generation`` ns (module docstring)."""
        rec = self.recording
        rec.set_time("generation", sequence=generation)
        if n_evaluations:
            rec.set_time("evaluation", sequence=n_evaluations - 1)
        else:
            rec.disable_timeline("evaluation")
        # one distinct instant per generation (g ns): the latest generation shows at any
        # cursor past the first microsecond, and a hover names one row, not "logged N times"
        rec.set_time(TIMELINE, duration=np.timedelta64(generation, "ns"))

    def _log_marks(self, base: str, pts: NDArray[np.float64], current: NDArray[np.float64], *,
                   colors: NDArray[np.uint8], unstable: NDArray[np.bool_], labels: NDArray,
                   current_colors: NDArray[np.uint8], current_labels: NDArray) -> None:
        """A plane's evaluated dots (colour = generation), unstable and current halos."""
        rec = self.recording
        ok = np.isfinite(pts).all(axis=1)
        rec.log(f"{base}/evaluated",
                rr.Points2D(pts[ok], colors=colors[ok], radii=rr.Radius.ui_points(3.5),
                            labels=list(labels[ok]), show_labels=False,
                            draw_order=30.0), strict=True)
        sel = ok & unstable
        rec.log(f"{base}/unstable",
                rr.Points2D(pts[sel], colors=[UNSTABLE] * int(sel.sum()),
                            radii=rr.Radius.ui_points(6.0), draw_order=25.0), strict=True)
        cur_ok = np.isfinite(current).all(axis=1)
        rec.log(f"{base}/current",
                rr.Points2D(current[cur_ok], colors=current_colors[cur_ok],
                            radii=rr.Radius.ui_points(8.5), draw_order=20.0,
                            labels=list(current_labels[cur_ok]), show_labels=False),
                strict=True)

    def _log_pareto(self, base: str, front: NDArray[np.float64]) -> None:
        """The Pareto set as a line and dots in the objectives plane."""
        self.recording.log(
            f"{base}/pareto",
            rr.LineStrips2D([front] if len(front) >= 2 else [], colors=[PARETO],
                            radii=rr.Radius.ui_points(1.0), draw_order=28.0),
            rr.Points2D(front, colors=[PARETO] * len(front),
                        radii=rr.Radius.ui_points(4.5), draw_order=29.0,
                        labels=[f"Pareto: tau_rms {a:.3g} Nm, T_total {b:.2f} s"
                                for a, b in front], show_labels=False),
            strict=True)

    def _init_2d(self, run: str) -> None:
        """Register a run's 2D subtrees; give them the planes' current frames."""
        if run in self._runs_2d:
            return
        self._runs_2d.append(run)
        for plane, frame in self._frame.items():
            self.recording.log(entity_path(plane, run), frame.transform(), static=True,
                               strict=True)

    def _grow(self, plane: str, xy: NDArray[np.float64]) -> None:
        """Widen ``plane``'s extent to the finite rows of ``xy``; re-send a changed frame."""
        ok = np.isfinite(xy).all(axis=1)
        if not ok.any():
            return
        pts = xy[ok]
        new = np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])
        old = self._extent.get(plane)
        if old is not None:
            new = np.array([min(old[0], new[0]), max(old[1], new[1]),
                            min(old[2], new[2]), max(old[3], new[3])])
        self._extent[plane] = new
        frame = frame_for(plane, new, self.y_up)
        if frame == self._frame.get(plane):
            return
        self._frame[plane] = frame
        log_axes(self.recording, plane, frame, [entity_path(plane, run) for run in self._runs_2d])

