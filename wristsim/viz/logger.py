"""Live and recorded views of an optimization run in Rerun (rerun-sdk 0.46).

:class:`RerunLogger` owns its own :class:`rerun.RecordingStream` (application id
``"wristsim"``) and writes to any combination of an ``.rrd`` file, a local web viewer it
hosts (:class:`wristsim.viz.server.RerunServer`), and a running viewer it connects to.
Entity layout (the view kind comes first so that one blueprint serves every run of a
recording, e.g. several runs compared side by side)::

    movement/<run>                       Scalars, 5 series per row: q, target [rad],
                                         tau_meas, tau_motor, tau_human [Nm];
                                         timelines sim_time, evaluation, generation
    zwidth/axes/...                      the Z-width plane's frame, grid, ticks and titles
                                         (:mod:`wristsim.viz.axes`): decades of K and B
    zwidth/<run>/...                     the run's boundaries, evaluated, unstable and
                                         current individuals (:mod:`wristsim.viz.planes`)
    objectives/axes/..., objectives/<run>/...   the same, linear ticks at 1, 2 or 5 x 10^n
                                         in tau_rms [Nm] and T_total [s], and the run's
                                         Pareto set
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

The 2D planes are framed onto fixed view boxes (:mod:`wristsim.viz.axes`); the layout is
:func:`wristsim.viz.blueprint.blueprint`; the colours are those of :mod:`wristsim.colors`.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from wristsim.colors import SERIES_COLORS
from wristsim.viz.blueprint import LEGEND, MOVEMENT_SERIES, blueprint
from wristsim.viz.planes import Planes, entity_path
from wristsim.viz.server import RerunServer

__all__ = ["RerunLogger"]

_log = logging.getLogger(__name__)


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
        enabled = self.rrd is not None or serve or connect is not None
        self.recording = rr.RecordingStream("wristsim", recording_id=recording_id,
                                            default_enabled=enabled)
        self._planes = Planes(self.recording, y_up)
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
        path = entity_path("movement", run)
        if run not in self._runs_movement:
            self._runs_movement.add(run)
            self.recording.log(path, rr.SeriesLines(names=list(MOVEMENT_SERIES),
                                                    colors=list(SERIES_COLORS)),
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
        self._planes.log_boundaries(run, curves)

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
        self._planes.log_generation(run, generation, cols, flags, pareto_front,
                                    self._n_evaluations)
