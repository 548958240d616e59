"""Fault injection on the emulated rig: ``--fault KIND[@SECONDS]``.

``SECONDS`` is emulated movement time counted over the session (the SYNCs the emulated drive
has seen since the emulator started, times the control period), so a fault can be placed in
the first movement (``@0.3``) or a later one. Kinds:

- ``sensor-silence``: the sensor stops answering strain-gauge requests;
- ``heartbeat-loss``: the drive stops producing its heartbeat;
- ``drive-fault``: the drive enters FAULT (EMCY 0x2310, over-current) and drops the current;
- ``corrupt-frame``: one strain-gauge reply of the wrong length, then status bit 15 (error)
  on every later reading;
- ``absurd-torque``: the sensor reports 1.25 x ``hardware.torque_limit``;
- ``encoder-jump``: the position actual value jumps by 1000 qc (0.9 rad at the handler);
- ``rx-exception``: the drive sends a TPDO 1 of 3 bytes, which the master's receive path
  cannot decode: its receive thread dies with the exception.

The emulated drive counts a SYNC only while a movement runs, at most
:func:`wristsim.sim.task.movement_ticks` of them per movement: a fault whose onset lies
beyond the last SYNC the session's movements can take would never be injected, and
:func:`check_reachable` refuses it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "Fault", "FaultSchedule", "check_reachable", "parse_fault"]

FAULT_KINDS = ("sensor-silence", "heartbeat-loss", "drive-fault", "corrupt-frame",
               "absurd-torque", "encoder-jump", "rx-exception")


@dataclass(frozen=True)
class Fault:
    """One fault: its kind and onset [s of emulated time in the session]."""

    kind: str
    at_s: float


def parse_fault(text: str) -> Fault:
    """Parse ``KIND[@SECONDS]`` (default onset 0.5 s); ValueError names what is wrong."""
    kind, _, at = text.partition("@")
    if kind not in FAULT_KINDS:
        raise ValueError(f"--fault {text!r}: unknown kind {kind!r}; known: "
                         + ", ".join(FAULT_KINDS))
    try:
        at_s = float(at) if at else 0.5
    except ValueError:
        raise ValueError(f"--fault {text!r}: SECONDS must be a number") from None
    if not at_s >= 0.0:
        raise ValueError(f"--fault {text!r}: SECONDS must be >= 0")
    return Fault(kind, at_s)


def check_reachable(faults: list[Fault] | tuple[Fault, ...], period_s: float,
                    session_ticks: int, what: str) -> None:
    """Refuse faults whose onset lies beyond the session's last possible SYNC.

    Parameters
    ----------
    faults : sequence of Fault
    period_s : float
        Control period [s] (one SYNC per period).
    session_ticks : int
        The most SYNCs the session can take (movements x movement ticks); session ticks
        ``0 .. session_ticks - 1``.
    what : str
        The session, for the message (e.g. ``"one movement of at most 0.4 s"``).

    Raises
    ------
    ValueError
        A fault's onset tick ``round(at_s / period_s)`` is ``>= session_ticks``.
    """
    last = (session_ticks - 1) * period_s
    for f in faults:
        if round(f.at_s / period_s) >= session_ticks:
            raise ValueError(f"--fault {f.kind}@{f.at_s:g}: the session ({what}) ends by "
                             f"{last:.6g} s of movement time, so the fault would never "
                             f"happen; give SECONDS <= {last:.6g}")


class FaultSchedule:
    """Which faults are active at a session tick; remembers the tick each one began."""

    def __init__(self, faults: list[Fault], period_s: float) -> None:
        self.faults = list(faults)
        self.onset_tick = {f.kind: round(f.at_s / period_s) for f in self.faults}
        self.started: dict[str, int] = {}

    def active(self, kind: str, tick: int) -> bool:
        """Whether ``kind`` is active at session tick ``tick`` (records its first tick)."""
        start = self.onset_tick.get(kind)
        if start is None or tick < start:
            return False
        self.started.setdefault(kind, tick)
        return True

    def onset(self, kind: str, tick: int) -> bool:
        """True exactly at the tick ``kind`` begins."""
        return self.active(kind, tick) and self.started[kind] == tick
