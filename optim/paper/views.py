"""Rerun views of optimization runs: what ``optimize`` and ``compare`` stream and record.

Thin glue between the ledger's rows and :class:`wristsim.viz.logger.RerunLogger`: the blueprint and
each run's passivity boundaries, replay of a resumed run, and one generation at a time with
the run's Pareto set (:mod:`optim.pareto`) so far.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from optim.ledger import Ledger
from optim.pareto import pareto_front
from wristsim.config import Config
from wristsim.passivity import boundary_curves
from wristsim.viz.logger import RerunLogger
from wristsim.viz.server import RerunServer

__all__ = ["RunViews"]


class RunViews:
    """A Rerun logger for a set of runs, with the blueprint and each run's boundaries.

    Parameters
    ----------
    cfg : Config
        Whose boundaries are drawn (``wristsim.passivity.boundary_curves``).
    rrd : Path
        Recording file.
    labels : sequence of str
        Run labels (``run<ID>``), one Z-width and objectives view each.
    serve, connect
        Rerun's web viewer on 127.0.0.1, or a running viewer's URL.
    """

    def __init__(self, cfg: Config, rrd: Path, labels: Sequence[str] = (), serve: bool = False,
                 connect: str | None = None) -> None:
        self.viz = RerunLogger(rrd=rrd, serve=serve, connect=connect)
        self.viz.log_blueprint()
        curves = boundary_curves(cfg)
        for label in labels:
            self.viz.log_boundaries(label, curves)
        self._rows: dict[str, list[Mapping[str, Any]]] = {}

    @property
    def url(self) -> str | None:
        """The web viewer's URL when serving."""
        return self.viz.url

    def movement(self, label: str, generation: int, individual: int,
                 trace: Mapping[str, np.ndarray] | None) -> None:
        """One movement's time series (nothing without a trace)."""
        if trace is not None:
            self.viz.log_movement(label, generation, individual, trace)

    def generation(self, label: str, generation: int, rows: Sequence[Mapping[str, Any]]) -> None:
        """Generation ``generation``'s ledger ``rows`` on the Z-width and objective views."""
        history = self._rows.setdefault(label, [])
        history.extend(rows)
        self.viz.log_generation(label, generation,
                                *(np.array([r[k] for r in rows]) for k in
                                  ("B", "K", "tau_rms", "T_total", "unstable", "passive")),
                                pareto_front=pareto_front(history))

    def replay(self, ledger: Ledger, label: str, rows: Sequence[Mapping[str, Any]]) -> None:
        """Replay ledger rows (movements, then generation summaries) into the recording."""
        for g in sorted({r["generation"] for r in rows}):
            gen_rows = [r for r in rows if r["generation"] == g]
            for r in gen_rows:
                self.movement(label, g, r["individual"],
                              ledger.trace(r["run_id"], g, r["individual"]))
            self.generation(label, g, gen_rows)

    def close(self, keep_serving: bool = False) -> RerunServer | None:
        """Flush and close the recording; stop a served viewer, or with ``keep_serving``
        leave it running and return it (the caller stops it: :meth:`RerunServer.stop`)."""
        server = self.viz.server if keep_serving else None
        if server is not None:
            self.viz.server = None          # the logger's close must not stop it
        self.viz.close()
        return server
