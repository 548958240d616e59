"""The ATI Net CAN OEM force/torque interface (ATI Mini40 on the rig) over python-can.

Protocol (11-bit identifiers ``(base << 4) | opcode``; the rig used base 0x7F; multi-byte
values big endian):

======  ===========================  ==========================================================
opcode  request (data)               reply
======  ===========================  ==========================================================
0x0     read strain gauges (none)    two frames: opcode 0x0, 8 bytes = status u16, SG0, SG2,
                                     SG4 (i16); opcode 0x1, 6 bytes = SG1, SG3, SG5
0x2     calibration row (row 0-5)    three frames, opcode 0x2, 8 bytes each = two float32
                                     (row elements 0-1, 2-3, 4-5)
0x5     serial number (none)         opcode 0x5, 8 ASCII bytes
0x6     active calibration (index)   opcode 0x6, 1 byte: the index now active
0x7     counts per unit (none)       opcode 0x7, 8 bytes = counts per force, per torque (i32)
0x8     unit codes (none)            opcode 0x8, 2 bytes = force code, torque code
0xF     firmware version (none)      opcode 0xF, 4 bytes = major, minor (u8), build (u16)
======  ===========================  ==========================================================

The device has no bias opcode: the bias is taken in software at start-up (the mean strain
gauges at rest) and the force/torque is ``FT = M (sg - bias) / counts_per_unit`` (``M`` the
6x6 calibration matrix; rows 0-2 forces, 3-5 torques). Status bit 15 set means an error;
it is checked on every reading, as is every reply's length.

The driver shares the ``canopen.Network`` of the drive: the start-up replies arrive through
``network.subscribe`` (canopen's receive thread); the cycle's strain-gauge replies are read by
the control loop's own thread (:class:`hardware.cycle.CycleBus`, which hands each frame to
:meth:`AtiDriver.take`).
"""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass

import can
import canopen
import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config

__all__ = [
    "FORCE_UNITS_N",
    "OP_ACTIVE_CAL",
    "OP_CALIBRATION",
    "OP_COUNTS",
    "OP_FIRMWARE",
    "OP_READ_SG",
    "OP_READ_SG2",
    "OP_SERIAL",
    "OP_UNITS",
    "SG_FIRST",
    "SG_SECOND",
    "STATUS_ERROR",
    "TORQUE_UNITS_NM",
    "AtiDriver",
    "AtiReading",
    "Calibration",
    "SensorError",
    "frame_id",
]

OP_READ_SG, OP_READ_SG2, OP_CALIBRATION = 0x0, 0x1, 0x2
OP_SERIAL, OP_ACTIVE_CAL, OP_COUNTS, OP_UNITS, OP_FIRMWARE = 0x5, 0x6, 0x7, 0x8, 0xF
STATUS_ERROR = 0x8000                #: status bit 15: any error
SG_FIRST = struct.Struct(">Hhhh")    #: status, SG0, SG2, SG4
SG_SECOND = struct.Struct(">hhh")    #: SG1, SG3, SG5

#: ATI torque unit codes and their value in N m
TORQUE_UNITS_NM = {1: 0.1129848, 2: 1.3558179, 3: 1.0, 4: 1.0e-3, 5: 0.0980665, 6: 1.0e3}
#: ATI force unit codes and their value in N
FORCE_UNITS_N = {1: 4.4482216, 2: 1.0, 3: 4448.2216, 4: 1.0e3, 5: 9.80665, 6: 9.80665e-3}


class SensorError(RuntimeError):
    """The sensor did not answer at start-up, or answered something malformed."""


def frame_id(base: int, opcode: int) -> int:
    """11-bit identifier of an opcode: ``(base << 4) | opcode``."""
    return (base << 4) | opcode


@dataclass(frozen=True)
class Calibration:
    """What the sensor reports at start-up: matrix, counts per unit, units, identity."""

    matrix: NDArray[np.float64]       #: 6x6, rows Fx Fy Fz Tx Ty Tz
    counts_per_force: int
    counts_per_torque: int
    force_unit: int
    torque_unit: int
    serial: str
    firmware: tuple[int, int, int]

    @property
    def tz_rounding_bound(self) -> float:
        """Largest Tz error [N m] from rounding each gauge to a whole count:
        ``0.5 sum_j |M_5j| / counts_per_torque``."""
        return float(0.5 * np.abs(self.matrix[5]).sum() / self.counts_per_torque
                     * TORQUE_UNITS_NM[self.torque_unit])

    @property
    def per_count(self) -> NDArray[np.float64]:
        """``M / counts_per_unit`` in N and N m per gauge count (rows Fx .. Tz)."""
        scale = np.repeat([FORCE_UNITS_N[self.force_unit] / self.counts_per_force,
                           TORQUE_UNITS_NM[self.torque_unit] / self.counts_per_torque], 3)
        return self.matrix * scale[:, None]

    def wrench(self, sg: NDArray[np.float64], bias: NDArray[np.float64]) -> NDArray[np.float64]:
        """``FT = M (sg - bias) / counts_per_unit`` in N and N m."""
        return self.per_count @ (sg - bias)


@dataclass(frozen=True)
class AtiReading:
    """One strain-gauge reading: raw gauges, status, the handler torque [Nm] and its faults."""

    sg: tuple[int, ...]
    status: int
    torque: float             #: Tz less bias, in N m, with ``hardware.torque_sign``
    received: float           #: time.monotonic() of the second reply
    corrupt: bool             #: a reply of this cycle had the wrong length


class AtiDriver:
    """The Net CAN OEM on a ``canopen.Network``: start-up reads, bias, one reading per cycle.

    Parameters
    ----------
    network : canopen.Network
    cfg : Config
        ``hardware.sensor_base_id``, ``hardware.torque_sign``.
    """

    def __init__(self, network: canopen.Network, cfg: Config) -> None:
        self.network = network
        self.base = cfg.hardware.sensor_base_id
        self.sign = cfg.hardware.torque_sign
        self.cond = threading.Condition()
        self._replies: dict[int, list[bytes]] = {}
        self._first: tuple[int, int, int, int] | None = None      # this cycle's replies
        self._second: tuple[int, int, int] | None = None
        self._corrupt = False
        self._received = 0.0
        self.corrupt_frames = 0
        self.calibration: Calibration | None = None
        self._bias = np.zeros(6)
        self._tz_row: tuple[float, ...] = (0.0,) * 6     # torque_sign x Tz row of per_count
        self._tz_bias = 0.0                              # its product with the bias
        self.sg1_id = frame_id(self.base, OP_READ_SG)
        self.sg2_id = frame_id(self.base, OP_READ_SG2)
        #: the strain-gauge request, allocated once (sent every cycle)
        self.request = can.Message(arbitration_id=self.sg1_id, data=b"", is_extended_id=False)
        for op in (OP_CALIBRATION, OP_SERIAL, OP_ACTIVE_CAL, OP_COUNTS, OP_UNITS, OP_FIRMWARE):
            network.subscribe(frame_id(self.base, op), self._on_reply)

    # -- start-up replies (notifier thread) -------------------------------------------
    def _on_reply(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.cond:
            self._replies.setdefault(can_id & 0xF, []).append(bytes(data))
            self.cond.notify_all()

    # -- requests -----------------------------------------------------------------------
    def _send(self, op: int, data: bytes = b"") -> None:
        msg = can.Message(arbitration_id=frame_id(self.base, op), data=data,
                          is_extended_id=False)
        with self.network.send_lock:
            self.network.bus.send(msg)

    def _ask(self, op: int, data: bytes = b"", n: int = 1, timeout: float = 0.5) -> list[bytes]:
        with self.cond:
            self._replies[op] = []
        self._send(op, data)
        end = time.monotonic() + timeout
        with self.cond:
            while len(self._replies[op]) < n:
                left = end - time.monotonic()
                if left <= 0:
                    raise SensorError(f"ATI Net CAN base 0x{self.base:X}: no reply to opcode "
                                      f"0x{op:X} within {timeout:g} s")
                self.cond.wait(left)
            return self._replies[op][:n]

    def read_calibration(self) -> Calibration:
        """Read matrix, counts per unit, unit codes, serial and firmware (start-up)."""
        rows = []
        for row in range(6):
            frames = self._ask(OP_CALIBRATION, bytes([row]), n=3)
            if any(len(f) != 8 for f in frames):
                raise SensorError(f"calibration row {row}: replies of length "
                                  f"{[len(f) for f in frames]}, expected 8")
            rows.append([v for f in frames for v in struct.unpack(">ff", f)])
        (counts,) = self._ask(OP_COUNTS)
        (units,) = self._ask(OP_UNITS)
        (serial,) = self._ask(OP_SERIAL)
        (fw,) = self._ask(OP_FIRMWARE)
        if len(counts) != 8 or len(units) != 2 or len(fw) != 4:
            raise SensorError("malformed counts-per-unit, unit-code or firmware reply")
        cpf, cpt = struct.unpack(">ii", counts)
        if cpf <= 0 or cpt <= 0:
            raise SensorError(f"counts per unit must be > 0, got {cpf}, {cpt}")
        if units[0] not in FORCE_UNITS_N or units[1] not in TORQUE_UNITS_NM:
            raise SensorError(f"unknown unit codes {units[0]}, {units[1]}")
        major, minor, build = struct.unpack(">BBH", fw)
        self.calibration = Calibration(np.array(rows, dtype=float), cpf, cpt, units[0], units[1],
                                       serial.decode("ascii", "replace").strip("\x00 "),
                                       (major, minor, build))
        self._prepare_torque()
        return self.calibration

    # -- cycle (the loop's own thread, through hardware.cycle.CycleBus) -----------------
    def begin_cycle(self) -> None:
        """Start a cycle (just before its request): earlier replies no longer count."""
        self._first = self._second = None
        self._corrupt = False

    def take(self, can_id: int, data: bytearray, received: float) -> bool:
        """Keep one received frame if it is a strain-gauge reply of this sensor.

        Parameters
        ----------
        can_id : int
            The frame's identifier.
        data : bytearray
            Its data.
        received : float
            ``time.monotonic()`` when it was read [s].

        Returns
        -------
        bool
            Whether the frame was this sensor's (a reply, kept or counted corrupt if of the
            wrong length; or another master's empty request, ignored).
        """
        if can_id == self.sg1_id:
            if not data:
                return True                     # another master's request, not a reply
            if len(data) == SG_FIRST.size:
                self._first = SG_FIRST.unpack(data)
            else:
                self.corrupt_frames += 1
                self._corrupt = True
        elif can_id == self.sg2_id:
            if len(data) == SG_SECOND.size:
                self._second = SG_SECOND.unpack(data)
            else:
                self.corrupt_frames += 1
                self._corrupt = True
        else:
            return False
        self._received = received
        return True

    def cycle_done(self) -> bool:
        """Both replies are in, or one was corrupt (nothing more to wait for)."""
        return self._corrupt or (self._first is not None and self._second is not None)

    def reading(self) -> AtiReading | None:
        """This cycle's two replies as a reading; None if one is missing (and none corrupt)."""
        if self._corrupt:
            return AtiReading((), STATUS_ERROR, float("nan"), self._received, True)
        if self._first is None or self._second is None:
            return None
        status, s0, s2, s4 = self._first
        s1, s3, s5 = self._second
        sg = (s0, s1, s2, s3, s4, s5)
        return AtiReading(sg, status, self.torque(sg), self._received, False)

    @property
    def bias(self) -> NDArray[np.float64]:
        """The software bias [counts] (:meth:`set_bias`)."""
        return self._bias

    @bias.setter
    def bias(self, value: NDArray[np.float64]) -> None:
        self._bias = np.asarray(value, dtype=float)
        self._prepare_torque()

    def _prepare_torque(self) -> None:
        # the cycle needs Tz only: the Tz row of the calibration's per-count matrix, once
        if self.calibration is not None:
            row = self.sign * self.calibration.per_count[5]
            self._tz_row = tuple(float(v) for v in row)
            self._tz_bias = float(row @ self._bias)

    def torque(self, sg: tuple[int, ...]) -> float:
        """Handler torque [Nm] of a strain-gauge reading (bias removed, ``torque_sign``): the
        Tz of :meth:`Calibration.wrench` (its row alone, in plain Python: no array per cycle).
        """
        r = self._tz_row
        return (r[0] * sg[0] + r[1] * sg[1] + r[2] * sg[2] + r[3] * sg[3] + r[4] * sg[4]
                + r[5] * sg[5]) - self._tz_bias

    def set_bias(self, readings: list[AtiReading]) -> NDArray[np.float64]:
        """The software bias: the mean strain gauges of ``readings`` taken at rest (start-up;
        :meth:`hardware.cycle.CycleBus.sensor_readings` takes them).

        Raises
        ------
        SensorError
            A reading is missing, corrupt or has the error bit.
        """
        if not readings or any(r is None or r.corrupt or r.status & STATUS_ERROR
                               for r in readings):
            raise SensorError("no valid strain-gauge reading while taking the bias")
        self.bias = np.mean(np.array([r.sg for r in readings], dtype=float), axis=0)
        return self.bias
