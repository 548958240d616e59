"""Live and recorded views of an optimization run in Rerun (rerun-sdk 0.46).

:class:`RerunLogger` owns its own :class:`rerun.RecordingStream` (application id
``"wristsim"``) and writes to any combination of an ``.rrd`` file, a local web viewer it
hosts (:class:`wristsim.viz.server.RerunServer`), and a running viewer it connects to.
Entity layout (the view kind comes first so that one blueprint serves every run of a
recording, e.g. several runs compared side by side)::

    movement/<run>                       Scalars, 5 series per row: q, target [rad],
                                         tau_meas, tau_motor, tau_human [Nm];
                                         timelines sim_time, evaluation, generation
    zwidth/axes                          Transform3D (the plane's frame -> view box)
    zwidth/axes/grid, .../minor_grid     LineStrips2D at the decades of K and B; lighter
                                         ones at 2..9 x each decade
    zwidth/axes/x_ticks, y_ticks, titles Points2D whose labels are the tick values and
                                         the axis titles with units (all axes/ static)
    zwidth/<run>                         static Transform3D, the same as zwidth/axes
    zwidth/<run>/boundary/<criterion>    LineStrips2D (log10 K, log10 B), static
    zwidth/<run>/evaluated               Points2D, every individual so far, colour =
                                         generation, label (shown on hover) = its gains
                                         and objectives
    zwidth/<run>/unstable                Points2D, red halo under the unstable ones
    zwidth/<run>/current                 Points2D, halo under the current generation
                                         (green: passive, orange: not passive), the
                                         same hover labels
    objectives/axes/..., objectives/<run>   the same, linear ticks at 1, 2 or 5 x 10^n
                                         in tau_rms [Nm] and T_total [s] (minor_grid empty)
    objectives/<run>/evaluated|unstable|current   the same in the (tau_rms [Nm], T_total [s])
                                         plane
    objectives/<run>/pareto              LineStrips2D + Points2D, the caller's Pareto set
                                         (label shown on hover = its objectives)
    legend                               TextDocument (Markdown, static): what the marks
                                         of the planes mean

Timelines: the blueprint opens the viewer on ``sim_time``, where the angle and torque views
plot every movement of the run against the time since its start (all movements overlay,
each starts at 0 s). The 2D entities are logged on ``generation``, on ``evaluation`` (the
last movement logged so far) and on ``sim_time`` at ``generation`` nanoseconds (one
distinct instant each, so that a hover read-out names one row), so that on ``sim_time`` the
planes show the latest generation next to the movements; pick the ``generation`` timeline in the
time panel to step through the planes generation by generation (Rerun cannot filter one
timeline by another, so the movement views cannot follow the generation).

Each movement is one ``send_columns`` call: Rerun sends a column batch to a single entity,
so the five series are the five instances of one ``Scalars`` entity, and the blueprint
splits them into an angle view and a torque view with a view-level
``SeriesLines.visible_series`` default (hidden series stay listed, greyed, in each legend).

The 2D planes: Rerun's 2D views keep one scale for both screen directions and draw +y
downwards; their optional rulers show the view's own coordinates, not log-scaled gains.
The planes' coordinates differ in range (decades of K and of B; newton-metres against
seconds). Each plane therefore has a *frame*, the tick range that covers everything logged
into it so far (every run), and the static ``Transform3D`` of ``<plane>/axes`` and of every
``<plane>/<run>`` maps that frame onto a fixed view box of 1.6 x 1.0 view units (the
blueprint's visual bounds), with the second coordinate growing upwards (``y_up=True``).
The grid, tick labels and axis titles are drawn in the plane's own coordinates under
``<plane>/axes``; all are re-sent (static) when the frame grows. The logged values are
unchanged: positions and hover read-outs are in the plane's units (log10 for the Z-width
plane).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from wristsim.colors import CRITERION_COLORS
from wristsim.viz.server import RerunServer

__all__ = ["LEGEND", "MOVEMENT_SERIES", "PLANES", "TIMELINE", "VIEWS", "RerunLogger", "blueprint"]

_log = logging.getLogger(__name__)

#: Series names of a movement entity, in instance order: fields of the simulator's
#: ``wristsim.sim.movements.Trace`` (the trace schema lives there; this is the view's choice
#: of them).
MOVEMENT_SERIES: tuple[str, ...] = ("q", "target", "tau_meas", "tau_motor", "tau_human")

#: The timeline the viewer opens on: the movements' time since their start [s].
TIMELINE = "sim_time"

#: The 2D planes: entity root -> ((x title, log10 axis?), (y title, log10 axis?)).
PLANES: dict[str, tuple[tuple[str, bool], tuple[str, bool]]] = {
    "zwidth": (("stiffness K [Nm/rad]", True), ("damping B [Nms/rad]", True)),
    "objectives": (("tau_rms [Nm]", False), ("T_total [s]", False)),
}

#: The blueprint's views: key -> view name shown in the viewer.
VIEWS: dict[str, str] = {
    "angle": "angle q, target [rad] vs sim_time [s]",
    "torque": "torque tau_meas, tau_motor, tau_human [Nm] vs sim_time [s]",
    "zwidth": "Z-width: damping B [Nms/rad] vs stiffness K [Nm/rad]",
    "objectives": "objectives: T_total [s] vs tau_rms [Nm]",
    "legend": "legend",
}

#: What the marks of the 2D planes mean (the blueprint's "legend" text view, Markdown).
LEGEND = (
    "Dot colour = generation (first purple, last yellow); large halo = current generation "
    "(green: passive, orange: not passive); red halo = unstable; white line = Pareto set. "
    "Z-width lines: each passivity criterion's lowest passive B (passive above it). Hover a "
    "dot for its values. Time panel: `sim_time` for the movements, `generation` to step "
    "through the planes."
)

_SERIES_COLORS = [(31, 119, 180), (127, 127, 127), (214, 39, 40), (44, 160, 44),
                  (148, 103, 189)]
_ANGLE_VISIBLE = [True, True, False, False, False]
_TORQUE_VISIBLE = [False, False, True, True, True]
_PALETTE = [(148, 103, 189), (140, 86, 75), (227, 119, 194), (23, 190, 207)]
_VIRIDIS = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98),
                     (253, 231, 37)], dtype=float)
_RED = (220, 20, 20)
_PASSIVE = (0, 200, 80)
_NOT_PASSIVE = (255, 150, 0)
_PARETO = (230, 230, 230)
_GRID_MAJOR = (95, 95, 95)
_GRID_MINOR = (40, 40, 40)
_TEXT = (45, 45, 45)         # label box colour (Rerun picks a contrasting text colour)
_BOX_W = 1.6                # view box of a plane's frame [view units]
_BOX_H = 1.0
_N_TICKS = 5                # about this many linear ticks per axis


# -- colours and finite data --------------------------------------------------------------
def _generation_colors(gen: NDArray[np.int64], g_max: int) -> NDArray[np.uint8]:
    """Viridis-like RGB colours for generations ``0..g_max`` (0: purple, g_max: yellow)."""
    x = gen / g_max if g_max > 0 else np.ones(gen.shape)
    xp = np.linspace(0.0, 1.0, len(_VIRIDIS))
    rgb = np.stack([np.interp(x, xp, _VIRIDIS[:, c]) for c in range(3)], axis=-1)
    return np.round(rgb).astype(np.uint8).reshape(-1, 3)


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


# -- ticks --------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Ticks:
    """Ticks of one axis in plotted coordinates (log10 of the value on a log axis)."""

    major: tuple[float, ...]
    labels: tuple[str, ...]
    minor: tuple[float, ...] = ()

    @property
    def lo(self) -> float:
        return self.major[0]

    @property
    def hi(self) -> float:
        return self.major[-1]


def _decade_ticks(lo: float, hi: float) -> _Ticks:
    """Decade ticks covering ``[lo, hi]`` (log10 values), minor ticks at 2..9 x 10^k."""
    k0, k1 = math.floor(lo), math.ceil(hi)
    if k1 == k0:
        k1 = k0 + 1
    ks = range(k0, k1 + 1)
    labels = tuple(f"{10.0 ** k:.{max(0, -k)}f}" for k in ks)
    minor = tuple(k + math.log10(m) for k in range(k0, k1) for m in range(2, 10))
    return _Ticks(tuple(float(k) for k in ks), labels, minor)


def _linear_ticks(lo: float, hi: float, n: int = _N_TICKS) -> _Ticks:
    """Ticks at multiples of 1, 2 or 5 x 10^k covering ``[lo, hi]``, about ``n`` steps."""
    if hi <= lo:                    # one value: a frame of +-50 % around it (+-0.5 around 0)
        half = 0.5 * (abs(lo) if lo != 0.0 else 1.0)
        lo, hi = lo - half, hi + half
    raw = (hi - lo) / n
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw * (1 - 1e-9))
    i0, i1 = math.floor(lo / step + 1e-9), math.ceil(hi / step - 1e-9)
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    values = tuple(float(np.round(i * step, decimals + 1)) for i in range(i0, i1 + 1))
    return _Ticks(values, tuple(f"{v:.{decimals}f}" for v in values))


@dataclass(frozen=True)
class _Frame:
    """A 2D plane's tick ranges and the map of its frame onto the view box."""

    x: _Ticks
    y: _Ticks
    y_up: bool

    def transform(self) -> rr.Transform3D:
        """``p_view = translation + scale * p`` maps the frame onto the view box."""
        sx = _BOX_W / (self.x.hi - self.x.lo)
        sy = (-1.0 if self.y_up else 1.0) * _BOX_H / (self.y.hi - self.y.lo)
        return rr.Transform3D(translation=[-sx * self.x.lo, -sy * self.y.lo, 0.0],
                              scale=[sx, sy, 1.0])


def _frame_for(plane: str, extent: NDArray[np.float64], y_up: bool) -> _Frame:
    """The frame covering ``extent = [x_min, x_max, y_min, y_max]`` (plotted coordinates)."""
    (_, x_log), (_, y_log) = PLANES[plane]
    ticks = [(_decade_ticks if log else _linear_ticks)(float(extent[2 * i]),
                                                       float(extent[2 * i + 1]))
             for i, log in enumerate((x_log, y_log))]
    return _Frame(ticks[0], ticks[1], y_up)


def _point_label(g: int, b: float, k: float, tau: float, t_total: float) -> str:
    """Hover text of one evaluated individual."""
    return (f"gen {g}: K {k:.3g} Nm/rad, B {b:.3g} Nms/rad, "
            f"tau_rms {tau:.3g} Nm, T_total {t_total:.2f} s")


def blueprint(views: Sequence[str] | None = None, *, y_up: bool = True,
              collapse_panels: bool = False, timeline: str = TIMELINE) -> rrb.Blueprint:
    """The default layout, or a layout of some of its views only.

    Left: the movement as two time-series views, ``"angle"`` (q and target [rad]) and
    ``"torque"`` (measured, motor and human torque [Nm]), both against ``sim_time``
    [s]; right: the 2D planes ``"zwidth"`` (K [Nm/rad] vs B [Nms/rad], both on decade
    grids) and ``"objectives"`` (tau_rms [Nm] vs T_total [s]), each framed on its view
    box; below them the ``"legend"`` (:data:`LEGEND`). The time panel opens on the
    :data:`TIMELINE` ``sim_time``.

    Parameters
    ----------
    views : sequence of str, optional
        Keys of the views to keep (of :data:`VIEWS`), e.g. ``["zwidth"]`` for the
        Z-width plane alone; None keeps all of them.
    y_up : bool
        As :class:`RerunLogger`'s: the 2D planes' second coordinate grows upwards.
    collapse_panels : bool
        Hide the blueprint and selection panels (the views get the whole window).
    timeline : str
        The time panel's timeline (default :data:`TIMELINE`; ``"generation"`` steps
        through the planes).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    unknown = set(views or ()) - set(VIEWS)
    if unknown:
        raise ValueError(f"unknown views {sorted(unknown)}; known: {list(VIEWS)}")
    # room left of the frame and below it for the tick labels and the axis titles
    below, above = 0.24 * _BOX_H, 0.12 * _BOX_H
    y_range = [-_BOX_H - above, below] if y_up else [-below, _BOX_H + above]
    bounds = rrb.VisualBounds2D(x_range=[-0.2 * _BOX_W, 1.04 * _BOX_W], y_range=y_range)
    made: dict[str, rrb.View] = {
        "angle": rrb.TimeSeriesView(
            name=VIEWS["angle"], origin="/movement",
            defaults=[rr.SeriesLines.from_fields(visible_series=_ANGLE_VISIBLE)]),
        "torque": rrb.TimeSeriesView(
            name=VIEWS["torque"], origin="/movement",
            defaults=[rr.SeriesLines.from_fields(visible_series=_TORQUE_VISIBLE)]),
        "zwidth": rrb.Spatial2DView(name=VIEWS["zwidth"], origin="/zwidth",
                                    visual_bounds=bounds),
        "objectives": rrb.Spatial2DView(name=VIEWS["objectives"], origin="/objectives",
                                        visual_bounds=bounds),
        "legend": rrb.TextDocumentView(name=VIEWS["legend"], origin="/legend"),
    }
    time_panel = rrb.TimePanel(timeline=timeline, state="expanded")
    if views is not None:
        return rrb.Blueprint(rrb.Vertical(*(made[k] for k in views)), time_panel,
                             collapse_panels=collapse_panels)
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(made["angle"], made["torque"]),
                       rrb.Vertical(made["zwidth"], made["objectives"], made["legend"],
                                    row_shares=[10, 10, 3.5])),
        time_panel, collapse_panels=collapse_panels)


class RerunLogger:
    """Rerun recording of an optimization: movements, Z-width plane and objectives.

    Parameters
    ----------
    rrd : str or Path, optional
        Write the recording to this ``.rrd`` file (overwritten; finalized by :meth:`close`).
    serve : bool
        Host a gRPC proxy and a web viewer on 127.0.0.1 (a
        :class:`~wristsim.viz.server.RerunServer` child process) and stream to it; the
        viewer's address is in :attr:`url`. No browser is opened. The server stops in
        :meth:`close`.
    connect : str, optional
        Also stream to a running viewer or proxy at this gRPC URL, e.g.
        ``"rerun+http://127.0.0.1:9876/proxy"``.
    recording_id : str, optional
        Rerun recording id (default: a random UUID); fix it for reproducible files.
    grpc_port, web_port : int
        Ports for ``serve`` (0: pick a free one).
    y_up : bool
        Draw the 2D planes with their second coordinate growing upwards.

    Notes
    -----
    Any combination of ``rrd``, ``serve`` and ``connect`` works: the stream tees to all
    of them (``RecordingStream.set_sinks``). With none of them the logger is disabled and
    every call is a cheap no-op (Rerun would otherwise buffer the whole run in memory).

    Attributes
    ----------
    url : str or None
        Web viewer URL (with the gRPC source in its query) when serving, else None.
    grpc_url : str or None
        gRPC proxy URL of the served viewer, else None.
    server : RerunServer or None
        The served viewer's process supervisor when serving.
    rrd : Path or None
        The recording file.
    recording : rerun.RecordingStream
        The underlying stream.
    enabled : bool
        False when there is no sink (or ``RERUN=off``): then every call is a no-op.
    """

    def __init__(self, rrd: str | Path | None = None, *, serve: bool = False,
                 connect: str | None = None, recording_id: str | None = None,
                 grpc_port: int = 0, web_port: int = 0, y_up: bool = True) -> None:
        self.rrd = None if rrd is None else Path(rrd)
        self.url: str | None = None
        self.grpc_url: str | None = None
        self.server: RerunServer | None = None
        self.y_up = y_up
        self._closed = False
        self._n_evaluations = 0
        self._runs_movement: set[str] = set()
        self._runs_2d: list[str] = []
        self._history: dict[str, dict[str, list[NDArray]]] = {}
        self._extent: dict[str, NDArray[np.float64]] = {}
        self._frame: dict[str, _Frame] = {}
        enabled = self.rrd is not None or serve or connect is not None
        self.recording = rr.RecordingStream("wristsim", recording_id=recording_id,
                                            default_enabled=enabled)
        # False without sinks, or when the RERUN=off environment variable disables Rerun
        self.enabled: bool = bool(self.recording.is_enabled())
        if not self.enabled:
            return
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if self.rrd is not None:
            self.rrd.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(self.rrd))
        if serve:
            self.server = RerunServer(grpc_port, web_port).start()
            self.url, self.grpc_url = self.server.url, self.server.grpc_url
            sinks.append(rr.GrpcSink(self.grpc_url))
        if connect is not None and connect != self.grpc_url:
            sinks.append(rr.GrpcSink(connect))
        try:
            self.recording.set_sinks(*sinks)
        except Exception:
            if self.server is not None:
                self.server.stop()
            raise

    def close(self, flush_timeout: float = 30.0) -> None:
        """Flush all data, finalize the ``.rrd`` file and stop the served viewer.

        Parameters
        ----------
        flush_timeout : float
            Seconds to wait for pending data; a gRPC sink that cannot be reached is reported
            as a warning and does not keep the file from being finalized.
        """
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        try:
            self.recording.flush(timeout_sec=flush_timeout)
        except RuntimeError as err:         # e.g. an unreachable gRPC viewer
            _log.warning("Rerun flush incomplete: %s", err)
        self.recording.disconnect()         # writes the file footer, closes gRPC clients
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- blueprint --------------------------------------------------------------------------
    def log_blueprint(self) -> None:
        """Send the default layout (:func:`blueprint`), make it active; log its legend."""
        if not self.enabled:
            return
        self.recording.log("legend", rr.TextDocument(LEGEND, media_type="text/markdown"),
                           static=True, strict=True)
        self.recording.send_blueprint(blueprint(y_up=self.y_up), make_active=True,
                                      make_default=True)

    # -- movements --------------------------------------------------------------------------
    def log_movement(self, run: str, generation: int, individual: int,
                     trace: Mapping[str, ArrayLike]) -> int:
        """Log one movement's traces with a single ``send_columns`` call.

        Parameters
        ----------
        run : str
            Run label (an entity path part).
        generation, individual : int
            Which evaluation this is (the generation is an index of the chunk; the
            individual is not logged, see the returned evaluation index).
        trace : mapping of str to array, each shape (n,)
            ``t`` [s] since the movement start, ``q`` and ``target`` [rad], ``tau_meas``,
            ``tau_motor`` and ``tau_human`` [Nm]. Extra keys are ignored.

        Returns
        -------
        int
            The movement's value on the ``evaluation`` timeline (a running count over the
            whole recording, starting at 0).
        """
        missing = [k for k in ("t", *MOVEMENT_SERIES) if k not in trace]
        if missing:
            raise KeyError(f"trace lacks {missing}")
        t = np.asarray(trace["t"], dtype=float).reshape(-1)
        values = np.column_stack([np.asarray(trace[k], dtype=float).reshape(-1)
                                  for k in MOVEMENT_SERIES]) if t.size else np.empty((0, 5))
        if values.shape != (t.size, len(MOVEMENT_SERIES)):
            raise ValueError(f"trace series must all have t's length {t.size}")
        evaluation = self._n_evaluations
        self._n_evaluations += 1
        if not self.enabled:
            return evaluation
        path = self._path("movement", run)
        if run not in self._runs_movement:
            self._runs_movement.add(run)
            self.recording.log(path, rr.SeriesLines(names=list(MOVEMENT_SERIES),
                                                    colors=_SERIES_COLORS),
                               static=True, strict=True)
        if t.size == 0:
            return evaluation
        n = t.size
        self.recording.send_columns(
            path,
            indexes=[rr.TimeColumn("sim_time", duration=t),
                     rr.TimeColumn("evaluation", sequence=np.full(n, evaluation, np.int64)),
                     rr.TimeColumn("generation", sequence=np.full(n, generation, np.int64))],
            columns=rr.Scalars.columns(scalars=values),
            strict=True,
        )
        return evaluation

    # -- Z-width plane ----------------------------------------------------------------------
    def log_boundaries(self, run: str,
                       curves: Mapping[str, tuple[ArrayLike, ArrayLike]]) -> None:
        """Draw passivity boundaries in the Z-width view (static).

        Parameters
        ----------
        run : str
            Run label.
        curves : mapping of str to (K, B)
            Per criterion (e.g. ``"paper"``, ``"exact"``, ``"sampled"``) the stiffness
            ``K`` [Nm/rad] and the lowest passive damping ``B`` [Nms/rad], each shape (n,).
            Drawn as (log10 K, log10 B); NaN or non-positive values split the line.
        """
        if not self.enabled:
            return
        self._init_2d(run)
        for i, (name, (K, B)) in enumerate(curves.items()):
            xy = np.column_stack([_log10(K).reshape(-1), _log10(B).reshape(-1)])
            color = CRITERION_COLORS.get(name, _PALETTE[i % len(_PALETTE)])
            strips = _finite_runs(xy)
            self.recording.log(
                f"{self._path('zwidth', run)}/boundary/{rr.escape_entity_path_part(name)}",
                rr.LineStrips2D(strips, colors=[color] * len(strips), labels=[name] * len(strips),
                                radii=rr.Radius.ui_points(1.5), draw_order=10.0),
                static=True, strict=True)
            self._grow("zwidth", xy)

    def log_generation(self, run: str, generation: int, B: ArrayLike, K: ArrayLike,
                       tau_rms: ArrayLike, T_total: ArrayLike, unstable: ArrayLike,
                       passive: ArrayLike, pareto_front: ArrayLike | None = None) -> None:
        """Add one generation to the Z-width and objective views.

        Logged on the ``generation`` timeline, on ``evaluation`` at the last movement
        logged so far, and at ``sim_time`` = ``generation`` ns (see the module docstring). Each call
        re-sends the whole history of the run, so at any point in time the views show every
        individual evaluated up to that generation.

        Parameters
        ----------
        run : str
            Run label.
        generation : int
            Generation index.
        B : array_like, shape (m,)
            Admittance damping [Nms/rad].
        K : array_like, shape (m,)
            Admittance stiffness [Nm/rad].
        tau_rms : array_like, shape (m,)
            RMS human torque objective [Nm].
        T_total : array_like, shape (m,)
            Movement time objective [s].
        unstable : array_like of bool, shape (m,)
            Simulation went unstable.
        passive : array_like of bool, shape (m,)
            Gains inside the passivity boundary.
        pareto_front : array_like, shape (p, 2), optional
            ``(tau_rms [Nm], T_total [s])`` of the run's Pareto set so far, as the caller
            defines it (the optimizer's ``optim.pareto.pareto_set``); drawn as given, sorted
            by ``tau_rms``. None draws no front.
        """
        cols = [np.asarray(a, dtype=float).reshape(-1) for a in (B, K, tau_rms, T_total)]
        flags = [np.asarray(a).astype(bool).reshape(-1) for a in (unstable, passive)]
        m = cols[0].size
        if any(c.size != m for c in (*cols, *flags)):
            raise ValueError("log_generation arrays must have equal lengths")
        if not self.enabled:
            return
        hist = self._history.setdefault(run, {k: [] for k in
                                              ("gen", "zw", "obj", "unstable", "label")})
        zw = np.column_stack([_log10(cols[1]), _log10(cols[0])])        # (log10 K, log10 B)
        obj = np.column_stack([cols[2], cols[3]])                       # (tau_rms, T_total)
        labels = np.array([_point_label(generation, *v) for v in zip(*cols, strict=True)],
                          dtype=object)
        hist["gen"].append(np.full(m, generation, np.int64))
        hist["zw"].append(zw)
        hist["obj"].append(obj)
        hist["unstable"].append(flags[0])
        hist["label"].append(labels)
        gen = np.concatenate(hist["gen"])
        unst = np.concatenate(hist["unstable"])
        all_labels = np.concatenate(hist["label"])
        colors = _generation_colors(gen, int(gen.max()))
        current_colors = np.where(flags[1][:, None], _PASSIVE, _NOT_PASSIVE).astype(np.uint8)
        front = None
        if pareto_front is not None:
            front = np.asarray(pareto_front, dtype=float).reshape(-1, 2)
            front = front[np.lexsort((front[:, 1], front[:, 0]))]

        self._init_2d(run)
        self._grow("zwidth", zw)
        self._grow("objectives", obj if front is None else np.concatenate([obj, front]))
        rec = self.recording
        rec.set_time("generation", sequence=generation)
        if self._n_evaluations:
            rec.set_time("evaluation", sequence=self._n_evaluations - 1)
        else:
            rec.disable_timeline("evaluation")
        # one distinct instant per generation (g ns): the latest generation shows at any
        # cursor past the first microsecond, and a hover names one row, not "logged N times"
        rec.set_time(TIMELINE, duration=np.timedelta64(generation, "ns"))
        for view, key, current in (("zwidth", "zw", zw), ("objectives", "obj", obj)):
            pts = np.concatenate(hist[key])
            ok = np.isfinite(pts).all(axis=1)
            base = self._path(view, run)
            rec.log(f"{base}/evaluated",
                    rr.Points2D(pts[ok], colors=colors[ok], radii=rr.Radius.ui_points(3.5),
                                labels=list(all_labels[ok]), show_labels=False,
                                draw_order=30.0), strict=True)
            sel = ok & unst
            rec.log(f"{base}/unstable",
                    rr.Points2D(pts[sel], colors=[_RED] * int(sel.sum()),
                                radii=rr.Radius.ui_points(6.0), draw_order=25.0), strict=True)
            cur_ok = np.isfinite(current).all(axis=1)
            rec.log(f"{base}/current",
                    rr.Points2D(current[cur_ok], colors=current_colors[cur_ok],
                                radii=rr.Radius.ui_points(8.5), draw_order=20.0,
                                labels=list(labels[cur_ok]), show_labels=False), strict=True)
            if view == "objectives" and front is not None:
                rec.log(f"{base}/pareto",
                        rr.LineStrips2D([front] if len(front) >= 2 else [], colors=[_PARETO],
                                        radii=rr.Radius.ui_points(1.0), draw_order=28.0),
                        rr.Points2D(front, colors=[_PARETO] * len(front),
                                    radii=rr.Radius.ui_points(4.5), draw_order=29.0,
                                    labels=[f"Pareto: tau_rms {a:.3g} Nm, T_total {b:.2f} s"
                                            for a, b in front], show_labels=False),
                        strict=True)
        rec.reset_time()

    # -- helpers ----------------------------------------------------------------------------
    @staticmethod
    def _path(view: str, run: str) -> str:
        return f"{view}/{rr.escape_entity_path_part(run)}"

    def _init_2d(self, run: str) -> None:
        """Register a run's 2D subtrees; give them the planes' current frames."""
        if run in self._runs_2d:
            return
        self._runs_2d.append(run)
        for plane, frame in self._frame.items():
            self.recording.log(self._path(plane, run), frame.transform(), static=True,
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
        frame = _frame_for(plane, new, self.y_up)
        if frame == self._frame.get(plane):
            return
        self._frame[plane] = frame
        self._log_axes(plane, frame)

    def _log_axes(self, plane: str, frame: _Frame) -> None:
        """The frame's transform (axes and every run) and its grid, ticks and titles."""
        rec = self.recording
        transform = frame.transform()
        for run in self._runs_2d:
            rec.log(self._path(plane, run), transform, static=True, strict=True)
        axes = f"{plane}/axes"
        rec.log(axes, transform, static=True, strict=True)
        x, y = frame.x, frame.y
        (x_title, x_log), (y_title, y_log) = PLANES[plane]

        def lines(xs: tuple[float, ...], ys: tuple[float, ...]) -> list[list[list[float]]]:
            return ([[[v, y.lo], [v, y.hi]] for v in xs]
                    + [[[x.lo, v], [x.hi, v]] for v in ys])

        rec.log(f"{axes}/grid",
                rr.LineStrips2D(lines(x.major, y.major), colors=[_GRID_MAJOR],
                                radii=rr.Radius.ui_points(0.75), draw_order=1.0),
                static=True, strict=True)
        rec.log(f"{axes}/minor_grid",
                rr.LineStrips2D(lines(x.minor, y.minor), colors=[_GRID_MINOR],
                                radii=rr.Radius.ui_points(0.35), draw_order=0.5),
                static=True, strict=True)
        dx, dy = x.hi - x.lo, y.hi - y.lo
        rec.log(f"{axes}/x_ticks",
                rr.Points2D([[v, y.lo - 0.05 * dy] for v in x.major], labels=list(x.labels),
                            colors=[_TEXT], radii=rr.Radius.ui_points(0.1), show_labels=True),
                static=True, strict=True)
        rec.log(f"{axes}/y_ticks",
                rr.Points2D([[x.lo - 0.06 * dx, v] for v in y.major], labels=list(y.labels),
                            colors=[_TEXT], radii=rr.Radius.ui_points(0.1), show_labels=True),
                static=True, strict=True)
        rec.log(f"{axes}/titles",
                rr.Points2D([[x.lo + 0.5 * dx, y.lo - 0.16 * dy],
                             [x.lo + 0.12 * dx, y.hi + 0.07 * dy]],
                            labels=[x_title + (" (log scale)" if x_log else "") + " \u2192",
                                    "\u2191 " + y_title + (" (log scale)" if y_log else "")],
                            colors=[_TEXT], radii=rr.Radius.ui_points(0.1), show_labels=True),
                static=True, strict=True)
