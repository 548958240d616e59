"""CAN bus load of one control cycle: the frames, their worst-case length, the load.

One cycle is SYNC (0 bytes), the strain-gauge request (0), TPDO 1 (8: position, current,
statusword), TPDO 2 (4: velocity), the two sensor replies (8 and 6) and RPDO 1 (4: current
set value, controlword). A standard (11-bit) data frame of ``n`` bytes is ``44 + 8 n`` bits
plus at most ``floor((34 + 8 n - 1) / 4)`` stuff bits (Davis, Burns, Bril, Lukkien 2007,
eq. 2; the 3-bit interframe space included in the 44), so the worst case is eq. (L1):
``bits(n) = 8 n + 44 + floor((33 + 8 n) / 4)``; without stuffing ``8 n + 44``.
"""

from __future__ import annotations

__all__ = ["CYCLE_FRAMES", "bus_load", "cycle_bits", "frame_bits", "max_rate_hz"]

#: (name, data bytes) of every frame of one control cycle
CYCLE_FRAMES = (("SYNC", 0), ("F/T request", 0), ("TPDO 1", 8), ("TPDO 2", 4),
                ("F/T reply 1", 8), ("F/T reply 2", 6), ("RPDO 1", 4))


def frame_bits(n_bytes: int, stuffed: bool = True) -> int:
    """Bits on the wire of one standard data frame of ``n_bytes`` bytes, eq. (L1)."""
    base = 8 * n_bytes + 44
    return base + ((33 + 8 * n_bytes) // 4 if stuffed else 0)


def cycle_bits(stuffed: bool = True) -> int:
    """Bits of one control cycle (:data:`CYCLE_FRAMES`)."""
    return sum(frame_bits(n, stuffed) for _, n in CYCLE_FRAMES)


def bus_load(rate_hz: float, bitrate: int, stuffed: bool = True) -> float:
    """Fraction of the bus one cycle per period takes at ``rate_hz`` and ``bitrate`` [bit/s]."""
    return cycle_bits(stuffed) * rate_hz / bitrate


def max_rate_hz(bitrate: int, stuffed: bool = True) -> float:
    """The control rate [Hz] at which the cycle's frames fill the bus."""
    return bitrate / cycle_bits(stuffed)
