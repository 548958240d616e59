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
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "Fault", "FaultSchedule", "parse_fault"]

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
