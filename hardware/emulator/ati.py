"""The emulated ATI Net CAN OEM: strain gauges from the simulated torque, opcodes, status.

The emulated sensor has a fixed calibration: ``M = 0.5 C`` with ``C`` the orthonormal 6x6
DCT-II matrix (well conditioned and fully coupled, so that a driver that ignores the matrix
or the bias fails), 2000 counts per N, 8000 counts per N m, units N and N m, gauge offsets
of a few hundred counts (what the software bias must remove). A torque ``tau`` [Nm] becomes
the wrench ``(0, 0, 0, 0, 0, torque_sign tau)``, eq. (G1): ``sg = round(M^-1 (FT *
counts_per_unit)) + offset``, clipped to int16 (a clipped gauge sets status bit 15, as a
saturated sensor does). The driver's ``FT = M (sg - bias) / counts_per_unit`` then differs
from the simulated torque only by the rounding of each gauge: at most
``0.5 sum_j |M_5j| / 8000`` N m in Tz.

Requests are answered from the simulated rig's latest SYNC sample; before the first SYNC of
a movement the handler is at rest and the torque is zero.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import canopen
import numpy as np

from hardware.ati import (
    OP_ACTIVE_CAL,
    OP_CALIBRATION,
    OP_COUNTS,
    OP_FIRMWARE,
    OP_READ_SG,
    OP_READ_SG2,
    OP_SERIAL,
    OP_UNITS,
    SG_FIRST,
    SG_SECOND,
    STATUS_ERROR,
    frame_id,
)
from wristsim.config import Config

if TYPE_CHECKING:
    from hardware.emulator import EmulatedRig

__all__ = ["COUNTS_PER_FORCE", "COUNTS_PER_TORQUE", "AtiEmulator", "emulated_matrix"]

COUNTS_PER_FORCE = 2000          #: counts per N
COUNTS_PER_TORQUE = 8000         #: counts per N m
GAUGE_OFFSETS = np.array([312, -145, 88, -401, 236, -57], dtype=float)
SERIAL = b"EMU00001"
FIRMWARE = (3, 1, 7)


def emulated_matrix() -> np.ndarray:
    """``0.5 C`` (C: orthonormal DCT-II, 6x6), rounded to float32 as it travels on the bus."""
    n = np.arange(6)
    c = np.sqrt(2.0 / 6.0) * np.cos(np.pi * (2 * n[None, :] + 1) * n[:, None] / 12.0)
    c[0] /= np.sqrt(2.0)
    return (0.5 * c).astype(np.float32).astype(float)


class AtiEmulator:
    """The sensor side of the emulated rig (see the module notes)."""

    def __init__(self, network: canopen.Network, cfg: Config, bench: EmulatedRig) -> None:
        self.network, self.bench, self.cfg = network, bench, cfg
        self.base = cfg.hardware.sensor_base_id
        self.sign = cfg.hardware.torque_sign
        self.matrix = emulated_matrix()
        self.inverse = np.linalg.inv(self.matrix)
        self.active_calibration = 0
        self.requests = 0
        self._memo: tuple[float, tuple[int, ...], int] | None = None   # the last gauges
        for op in (OP_READ_SG, OP_CALIBRATION, OP_SERIAL, OP_ACTIVE_CAL, OP_COUNTS, OP_UNITS,
                   OP_FIRMWARE):
            network.subscribe(frame_id(self.base, op), self._on_request)

    def gauges(self, tau: float) -> tuple[tuple[int, ...], int]:
        """Strain gauges and status of a handler torque ``tau`` [Nm], eq. (G1)."""
        ft = np.zeros(6)
        ft[5] = self.sign * tau * COUNTS_PER_TORQUE
        raw = np.rint(self.inverse @ ft + GAUGE_OFFSETS)
        status = STATUS_ERROR if np.any(np.abs(raw) > 32767) else 0
        return tuple(int(v) for v in np.clip(raw, -32768, 32767)), status

    def gauges_of(self, tau: float) -> tuple[tuple[int, ...], int]:
        """:meth:`gauges` of ``tau``, kept for the next request (the emulated drive calls this
        right after each sample, while the master waits for its next slot, so that the
        request is answered without the arithmetic)."""
        memo = self._memo
        if memo is None or memo[0] != tau:
            sg, status = self.gauges(tau)
            self._memo = memo = (tau, sg, status)
        return memo[1], memo[2]

    def _reply(self, op: int, data: bytes) -> None:
        self.network.send_message(frame_id(self.base, op), data)

    def _on_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        op = can_id & 0xF
        if op == OP_READ_SG:
            if data:                       # a reply of another sensor, not a request
                return
            self._read_sg()
        elif op == OP_CALIBRATION and len(data) == 1 and data[0] < 6:
            row = self.matrix[data[0]].astype(">f4")
            for j in range(0, 6, 2):
                self._reply(OP_CALIBRATION, row[j:j + 2].tobytes())
        elif op == OP_COUNTS:
            self._reply(OP_COUNTS, struct.pack(">ii", COUNTS_PER_FORCE, COUNTS_PER_TORQUE))
        elif op == OP_UNITS:
            self._reply(OP_UNITS, bytes([2, 3]))            # N, N m
        elif op == OP_SERIAL:
            self._reply(OP_SERIAL, SERIAL)
        elif op == OP_ACTIVE_CAL and len(data) == 1:
            self.active_calibration = data[0]
            self._reply(OP_ACTIVE_CAL, bytes([data[0]]))
        elif op == OP_FIRMWARE:
            self._reply(OP_FIRMWARE, struct.pack(">BBH", *FIRMWARE))

    def _read_sg(self) -> None:
        bench = self.bench
        tick, faults = bench.session_tick, bench.faults
        self.requests += 1
        if faults.active("sensor-silence", tick):
            return
        sim = bench.sim
        tau = sim.sample_value[2] if sim is not None and bench.movement_tick >= 0 else 0.0
        if faults.active("absurd-torque", tick):
            tau = 1.25 * self.cfg.hardware.torque_limit
        sg, status = self.gauges_of(tau)
        if faults.onset("corrupt-frame", tick):
            self._reply(OP_READ_SG, SG_FIRST.pack(status, sg[0], sg[2], sg[4])[:5])
            return
        if faults.active("corrupt-frame", tick):
            status |= STATUS_ERROR
        self._reply(OP_READ_SG, SG_FIRST.pack(status, sg[0], sg[2], sg[4]))
        self._reply(OP_READ_SG2, SG_SECOND.pack(sg[1], sg[3], sg[5]))
