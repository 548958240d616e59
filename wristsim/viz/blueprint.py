"""The Rerun blueprint of an optimization recording: which views, where, and what they show.

Left: the movement as two time-series views, ``"angle"`` and ``"torque"``, against
:data:`TIMELINE`; right: the 2D planes ``"zwidth"`` and ``"objectives"``
(:mod:`wristsim.viz.axes`) and the ``"legend"`` (:data:`LEGEND`). The five movement series
(:data:`MOVEMENT_SERIES`) are the instances of one ``Scalars`` entity; each time-series view
shows some of them through a view-level ``SeriesLines.visible_series`` default (hidden series
stay listed, greyed, in each legend).
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from wristsim.viz.axes import BOX_H, BOX_W

__all__ = ["LEGEND", "MOVEMENT_SERIES", "TIMELINE", "VIEWS", "blueprint"]

#: Series names of a movement entity, in instance order: fields of the simulator's
#: ``wristsim.sim.movements.Trace`` (the trace schema lives there; this is the view's choice
#: of them).
MOVEMENT_SERIES: tuple[str, ...] = ("q", "target", "tau_meas", "tau_motor", "tau_human")

#: The timeline the viewer opens on: the movements' time since their start [s].
TIMELINE = "sim_time"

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

#: Which of :data:`MOVEMENT_SERIES` the angle view shows.
_ANGLE_VISIBLE = [True, True, False, False, False]
#: Which of :data:`MOVEMENT_SERIES` the torque view shows.
_TORQUE_VISIBLE = [False, False, True, True, True]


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
        As :class:`~wristsim.viz.logger.RerunLogger`'s: the 2D planes' second coordinate
        grows upwards.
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
    below, above = 0.24 * BOX_H, 0.12 * BOX_H
    y_range = [-BOX_H - above, below] if y_up else [-below, BOX_H + above]
    bounds = rrb.VisualBounds2D(x_range=[-0.2 * BOX_W, 1.04 * BOX_W], y_range=y_range)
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
