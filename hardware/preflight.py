"""Checks of a rig session before its bus opens: the bus load and the faults' onsets.

``wristsim rig trial`` and ``rig optimize`` call :func:`check_session` with the session's
config, its faults and the most movements it can take; what it refuses is bad input (one
``error:`` line, exit status 2, nothing run).
"""

from __future__ import annotations

from collections.abc import Sequence

from hardware.busload import overload
from hardware.emulator.faults import Fault, check_reachable
from wristsim.config import Config
from wristsim.errors import InputError
from wristsim.sim.task import movement_ticks

__all__ = ["SessionRefused", "check_session"]


class SessionRefused(InputError):
    """The session cannot run as asked (bus overloaded, a fault that would never happen)."""


def check_session(cfg: Config, faults: Sequence[Fault], movements: int) -> None:
    """Refuse a bus the control cycle overloads and faults the session cannot reach.

    Parameters
    ----------
    cfg : Config
        ``control.rate_hz``, ``hardware.bitrate``, ``task.timeout``.
    faults : sequence of Fault
        The emulated rig's faults (onsets in session time).
    movements : int
        The most movements the session can take (a trial: 1).

    Raises
    ------
    SessionRefused
        One cycle per period needs more than the bus (:func:`hardware.busload.overload`), or
        a fault's onset lies beyond the session's last possible tick
        (:func:`hardware.emulator.faults.check_reachable`).
    """
    if (problem := overload(cfg.control.rate_hz, cfg.hardware.bitrate)) is not None:
        raise SessionRefused(f"{problem}; refused before the bus opens")
    what = (f"{movements} movement{'s' if movements != 1 else ''} of at most "
            f"{cfg.task.timeout:g} s")
    try:
        check_reachable(tuple(faults), cfg.control.period, movements * movement_ticks(cfg),
                        what)
    except ValueError as exc:
        raise SessionRefused(str(exc)) from None
