"""CAN bus load of one control cycle: the frames, their worst-case length, the load.

One cycle is SYNC (0 bytes), the strain-gauge request (0), TPDO 1 (8: position, current,
statusword), TPDO 2 (4: velocity), the two sensor replies (8 and 6) and RPDO 1 (4: current
set value, controlword). A standard (11-bit) data frame of ``n`` bytes is ``44 + 8 n`` bits
plus at most ``floor((34 + 8 n - 1) / 4)`` stuff bits (Davis, Burns, Bril, Lukkien 2007,
eq. 2; the 3-bit interframe space included in the 44), so the worst case is eq. (L1):
``bits(n) = 8 n + 44 + floor((33 + 8 n) / 4)``; without stuffing ``8 n + 44``.

A load above 1 (:func:`overload`) means the cycle's frames cannot all be on the bus within
one period: ``wristsim rig check`` warns about it, ``rig trial`` and ``rig optimize`` refuse
to run.
"""

from __future__ import annotations

__all__ = ["CYCLE_FRAMES", "bus_load", "cycle_bits", "frame_bits", "max_rate_hz", "overload"]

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


def overload(rate_hz: float, bitrate: int) -> str | None:
    """What is wrong when one cycle per period needs more than the bus (worst-case stuffing).

    Parameters
    ----------
    rate_hz : float
        Control rate (one cycle of :data:`CYCLE_FRAMES` per period) [Hz].
    bitrate : int
        CAN bit rate [bit/s].

    Returns
    -------
    str or None
        A sentence naming the load, the rate the bus allows and the bit rate the rate needs;
        None when the load is at most 100 %.
    """
    load = bus_load(rate_hz, bitrate)
    if load <= 1.0:
        return None
    return (f"{cycle_bits()} bits per cycle at {rate_hz:g} Hz need {100 * load:.0f} % of the "
            f"bus at {bitrate} bit/s: the bus carries at most {max_rate_hz(bitrate):.0f} Hz "
            f"(control.rate_hz) at this bit rate, {rate_hz:g} Hz needs at least "
            f"{cycle_bits() * rate_hz:.0f} bit/s (hardware.bitrate)")
