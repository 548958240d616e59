"""Live and recorded views of an optimization run in Rerun (0.41).

:class:`RerunLogger` owns its own :class:`rerun.RecordingStream` (application id
``"wristsim"``) and writes to any combination of an ``.rrd`` file, a local web viewer it
hosts, and a running viewer it connects to. Entity layout (the view kind comes first so that
one blueprint serves every run of a recording, e.g. several runs compared side by side)::

    movement/<run>                       Scalars, 5 series per row: q, target [rad],
                                         tau_meas, tau_motor, tau_human [Nm];
                                         timelines sim_time, evaluation, generation
    zwidth/<run>/boundary/<criterion>    LineStrips2D (log10 K, log10 B), static
    zwidth/<run>/evaluated               Points2D, every individual so far, colour = generation
    zwidth/<run>/unstable                Points2D, red halo under the unstable ones
    zwidth/<run>/current                 Points2D, halo under the current generation
                                         (green: passive, orange: not passive)
    objectives/<run>/evaluated|unstable|current   the same in the (tau_rms [Nm], T_total [s])
                                         plane
    objectives/<run>/pareto              LineStrips2D + Points2D, non-dominated feasible set

Each movement is one ``send_columns`` call: Rerun 0.41 sends a column batch to a single
entity, so the five series are the five instances of one ``Scalars`` entity, and the
blueprint splits them into an angle view and a torque view with a view-level
``SeriesLines.visible_series`` default (hidden series stay listed, greyed, in each legend).
On the ``sim_time`` timeline all movements of a run overlay each other (every one starts at
0 s); Rerun has no way to filter one timeline by another, so pick the ``evaluation`` or
``generation`` timeline in the viewer to step through the Z-width and objective planes.

2D views in Rerun draw +y downwards; with ``y_up=True`` (default) each run's 2D subtree gets a
static ``Transform3D(scale=[1, -1, 1])`` so that B and T_total grow upwards. The logged
values are unchanged.

Serving: ``serve=True`` starts the ``rerun`` CLI shipped with rerun-sdk as a child process,
``rerun --serve-web --bind 127.0.0.1`` (gRPC proxy + web viewer, no window, no browser), and
streams to it over gRPC. The in-process pair ``serve_grpc()`` + ``serve_web_viewer()`` is
not used: in 0.41 ``serve_web_viewer`` binds 0.0.0.0 and cannot be stopped before the process
exits, and ``GrpcServerSink(port=0).uri`` reports port 0 instead of the bound port.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import socket
import subprocess
import tempfile
import time
import weakref
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Self
from urllib.parse import quote

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from wristsim.colors import CRITERION_COLORS

__all__ = ["MOVEMENT_SERIES", "RerunLogger"]

_log = logging.getLogger(__name__)

#: Series names of a movement entity, in instance order: fields of the simulator's
#: ``wristsim.sim.Trace`` (the trace schema lives there; this is the view's choice of them).
MOVEMENT_SERIES: tuple[str, ...] = ("q", "target", "tau_meas", "tau_motor", "tau_human")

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
_READY_TIMEOUT = 15.0       # [s] for the served viewer to start listening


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


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def _rerun_cli() -> Path:
    """The ``rerun`` binary shipped in the rerun-sdk wheel (package ``rerun_cli``)."""
    if "RERUN_CLI_PATH" in os.environ:
        return Path(os.environ["RERUN_CLI_PATH"])
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        raise RuntimeError("rerun-sdk's rerun_cli package (the rerun binary) is missing")
    exe = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.is_file():
        raise RuntimeError(f"no rerun binary at {exe}")
    return exe


def _stop_server(proc: subprocess.Popen[bytes], log: IO[bytes], close_log: bool = True) -> None:
    """Terminate the served viewer (SIGTERM, then SIGKILL after 5 s) and reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
    if close_log:
        log.close()


class RerunLogger:
    """Rerun recording of an optimization: movements, Z-width plane and objectives.

    Parameters
    ----------
    rrd : str or Path, optional
        Write the recording to this ``.rrd`` file (overwritten; finalized by :meth:`close`).
    serve : bool
        Host a gRPC proxy and a web viewer on 127.0.0.1 (child process, see the module
        docstring) and stream to it; the viewer's address is in :attr:`url`. No browser is
        opened. The servers stop in :meth:`close`.
    connect : str, optional
        Also stream to a running viewer or proxy at this gRPC URL, e.g.
        ``"rerun+http://127.0.0.1:9876/proxy"``.
    recording_id : str, optional
        Rerun recording id (default: a random UUID); fix it for reproducible files.
    grpc_port, web_port : int
        Ports for ``serve`` (0: pick a free one).
    y_up : bool
        Flip the 2D views so that their second coordinate grows upwards.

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
        self.y_up = y_up
        self._closed = False
        self._server: subprocess.Popen[bytes] | None = None
        self._server_finalizer: weakref.finalize | None = None
        self._n_evaluations = 0
        self._runs_movement: set[str] = set()
        self._runs_2d: set[str] = set()
        self._history: dict[str, dict[str, list[NDArray]]] = {}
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
            self.grpc_url = self._start_server(grpc_port, web_port)
            sinks.append(rr.GrpcSink(self.grpc_url))
        if connect is not None and connect != self.grpc_url:
            sinks.append(rr.GrpcSink(connect))
        try:
            self.recording.set_sinks(*sinks)
        except Exception:
            self._stop()
            raise

    # -- sinks ------------------------------------------------------------------------------
    def _start_server(self, grpc_port: int, web_port: int) -> str:
        grpc_port = grpc_port or _free_port()
        web_port = web_port or _free_port()
        log = tempfile.TemporaryFile()
        cmd = [str(_rerun_cli()), "--serve-web", "--bind", "127.0.0.1",
               "--port", str(grpc_port), "--web-viewer-port", str(web_port)]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT)
        self._server = proc
        self._server_finalizer = weakref.finalize(self, _stop_server, proc, log)
        deadline = time.monotonic() + _READY_TIMEOUT
        while not (_listening(grpc_port) and _listening(web_port)):
            if proc.poll() is not None or time.monotonic() > deadline:
                self._server_finalizer.detach()
                self._server_finalizer = None
                _stop_server(proc, log, close_log=False)
                log.seek(0)
                log_text = log.read().decode(errors="replace")[-2000:]
                log.close()
                raise RuntimeError(f"rerun viewer server did not start ({' '.join(cmd)}, "
                                   f"exit code {proc.returncode}):\n{log_text}")
            time.sleep(0.05)
        grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        self.url = f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}"
        _log.info("Rerun web viewer at %s", self.url)
        return grpc_url

    def _stop(self) -> None:
        if self._server_finalizer is not None:
            self._server_finalizer()          # runs _stop_server once
            self._server_finalizer = None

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
        self._stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- blueprint --------------------------------------------------------------------------
    def log_blueprint(self) -> None:
        """Send the default layout and make it active.

        Left: the movement as two time-series views (angle and target [rad]; measured,
        motor and human torque [Nm]); right: the 2D views "Z-width" (log10 K [Nm/rad],
        log10 B [Nms/rad]) and "objectives" (tau_rms [Nm], T_total [s]).
        """
        if not self.enabled:
            return
        blueprint = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.TimeSeriesView(
                        name="angle [rad]", origin="/movement",
                        defaults=[rr.SeriesLines.from_fields(visible_series=_ANGLE_VISIBLE)]),
                    rrb.TimeSeriesView(
                        name="torque [Nm]", origin="/movement",
                        defaults=[rr.SeriesLines.from_fields(visible_series=_TORQUE_VISIBLE)]),
                ),
                rrb.Vertical(
                    rrb.Spatial2DView(name="Z-width", origin="/zwidth"),
                    rrb.Spatial2DView(name="objectives", origin="/objectives"),
                ),
            ),
        )
        self.recording.send_blueprint(blueprint, make_active=True, make_default=True)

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

    def log_generation(self, run: str, generation: int, B: ArrayLike, K: ArrayLike,
                       tau_rms: ArrayLike, T_total: ArrayLike, unstable: ArrayLike,
                       passive: ArrayLike, pareto_front: ArrayLike | None = None) -> None:
        """Add one generation to the Z-width and objective views.

        Logged on the ``generation`` timeline (and on ``evaluation`` at the last movement
        logged so far). Each call re-sends the whole history of the run, so at any point in
        time the views show every individual evaluated up to that generation.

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
                                              ("gen", "zw", "obj", "unstable", "passive")})
        zw = np.column_stack([_log10(cols[1]), _log10(cols[0])])        # (log10 K, log10 B)
        obj = np.column_stack([cols[2], cols[3]])                       # (tau_rms, T_total)
        hist["gen"].append(np.full(m, generation, np.int64))
        hist["zw"].append(zw)
        hist["obj"].append(obj)
        hist["unstable"].append(flags[0])
        hist["passive"].append(flags[1])
        gen = np.concatenate(hist["gen"])
        unst = np.concatenate(hist["unstable"])
        colors = _generation_colors(gen, int(gen.max()))
        current_colors = np.where(flags[1][:, None], _PASSIVE, _NOT_PASSIVE).astype(np.uint8)

        self._init_2d(run)
        rec = self.recording
        rec.set_time("generation", sequence=generation)
        if self._n_evaluations:
            rec.set_time("evaluation", sequence=self._n_evaluations - 1)
        else:
            rec.disable_timeline("evaluation")
        rec.disable_timeline("sim_time")
        for view, key, current in (("zwidth", "zw", zw), ("objectives", "obj", obj)):
            pts = np.concatenate(hist[key])
            ok = np.isfinite(pts).all(axis=1)
            base = self._path(view, run)
            rec.log(f"{base}/evaluated",
                    rr.Points2D(pts[ok], colors=colors[ok], radii=rr.Radius.ui_points(3.0),
                                draw_order=30.0), strict=True)
            sel = ok & unst
            rec.log(f"{base}/unstable",
                    rr.Points2D(pts[sel], colors=[_RED] * int(sel.sum()),
                                radii=rr.Radius.ui_points(6.0), draw_order=25.0), strict=True)
            cur_ok = np.isfinite(current).all(axis=1)
            rec.log(f"{base}/current",
                    rr.Points2D(current[cur_ok], colors=current_colors[cur_ok],
                                radii=rr.Radius.ui_points(8.5), draw_order=20.0), strict=True)
            if view == "objectives" and pareto_front is not None:
                front = np.asarray(pareto_front, dtype=float).reshape(-1, 2)
                front = front[np.lexsort((front[:, 1], front[:, 0]))]
                rec.log(f"{base}/pareto",
                        rr.LineStrips2D([front] if len(front) >= 2 else [], colors=[_PARETO],
                                        radii=rr.Radius.ui_points(1.0), draw_order=28.0),
                        rr.Points2D(front, colors=[_PARETO] * len(front),
                                    radii=rr.Radius.ui_points(4.5), draw_order=29.0),
                        strict=True)

    # -- helpers ----------------------------------------------------------------------------
    @staticmethod
    def _path(view: str, run: str) -> str:
        return f"{view}/{rr.escape_entity_path_part(run)}"

    def _init_2d(self, run: str) -> None:
        """Static y-flip of a run's 2D subtrees (once per run)."""
        if run in self._runs_2d:
            return
        self._runs_2d.add(run)
        if self.y_up:
            for view in ("zwidth", "objectives"):
                self.recording.log(self._path(view, run), rr.Transform3D(scale=[1.0, -1.0, 1.0]),
                                   static=True, strict=True)
