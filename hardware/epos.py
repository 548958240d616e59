"""The Maxon EPOS 24/5 drive over CANopen (``canopen``): units, start-up, cycle, stop.

The objects it uses, their PDO layout and the object dictionary are in
:mod:`hardware.epos_objects` (shared with the emulator); the CiA 402 states and commands in
:mod:`hardware.cia402`. Units are converted here, at the edge (:class:`EposUnits`):
quadrature counts and rpm at the motor to rad and rad/s at the handler (``rig.gear_ratio``,
``rig.encoder_counts_per_rev``), mA to A.

``canopen`` traps handled here: ``BaseNode402.op_mode`` refuses Maxon's negative modes, so
0x6060 is written directly; a ``LocalNode`` (the emulator) sends no PDOs by itself; one
``can.Notifier`` per bus, so everything subscribes to the one ``canopen.Network``. The
cycle's TPDOs are not read through canopen's receive thread: the control loop reads them
itself (:class:`hardware.cycle.CycleBus` hands each one to :meth:`EposDriver.take`).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import canopen

from hardware.cia402 import (
    CW_DISABLE_OPERATION,
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    FAULT,
    OPERATION_ENABLED,
    READY_TO_SWITCH_ON,
    SWITCH_ON_DISABLED,
    SWITCHED_ON,
    statusword_state,
)
from hardware.epos_objects import (
    MODE_CURRENT,
    RPDO1_FORMAT,
    RPDO1_MAP,
    TPDO1_FORMAT,
    TPDO1_MAP,
    TPDO2_FORMAT,
    TPDO2_MAP,
    epos_object_dictionary,
)
from wristsim.config import Config

__all__ = ["DriveError", "DriveSample", "EposDriver", "EposUnits"]


def _nothing() -> None:
    pass


class DriveError(RuntimeError):
    """The drive did not answer, refused a command or did not reach a CiA 402 state."""


@dataclass(frozen=True)
class EposUnits:
    """Unit conversion at the edge: drive units (qc, rpm, mA) to SI at the handler.

    The one place where drive units become SI (and back): ``rad_per_qc`` is the encoder
    step ``rig.encoder_step`` = ``2 pi / (cpr k_r)`` [rad/qc]; ``rad_s_per_rpm = 2 pi /
    (60 k_r)`` [rad/s per rpm]; currents are mA on the bus, A everywhere else.

    Attributes
    ----------
    rad_per_qc : float
        Handler angle of one quadrature count [rad].
    rad_s_per_rpm : float
        Handler velocity of one motor rpm [rad/s].
    """

    rad_per_qc: float
    rad_s_per_rpm: float

    @classmethod
    def from_config(cls, cfg: Config) -> EposUnits:
        """The conversion of ``rig.gear_ratio`` and ``rig.encoder_counts_per_rev`` (> 0)."""
        rig = cfg.rig
        if rig.encoder_counts_per_rev <= 0:
            raise ValueError("the rig needs rig.encoder_counts_per_rev > 0 (quadrature counts)")
        return cls(rig.encoder_step, 2.0 * math.pi / (60.0 * rig.gear_ratio))

    def angle(self, qc: int) -> float:
        """Handler angle [rad] from the position actual value [qc, motor side]."""
        return qc * self.rad_per_qc

    def counts(self, angle_rad: float) -> int:
        """Position [qc] of a handler angle [rad] (nearest count)."""
        return round(angle_rad / self.rad_per_qc)

    def velocity(self, rpm: int) -> float:
        """Handler velocity [rad/s] from the velocity actual value [rpm, motor side]."""
        return rpm * self.rad_s_per_rpm

    def rpm(self, velocity_rad_s: float) -> int:
        """Velocity actual value [rpm] of a handler velocity [rad/s] (nearest rpm)."""
        return round(velocity_rad_s / self.rad_s_per_rpm)

    @staticmethod
    def amps(current_ma: int) -> float:
        """Motor current [A] of a drive current value [mA] (0x2030, 0x6078, 0x6410)."""
        return current_ma / 1000.0

    @staticmethod
    def milliamps(current_a: float) -> int:
        """The drive current value [mA, int16] nearest to ``current_a`` [A]."""
        return max(-32768, min(32767, round(current_a * 1000.0)))


@dataclass(frozen=True)
class DriveSample:
    """One cycle's TPDOs as the drive sent them, in drive units (:class:`EposUnits`
    converts them to SI).

    Attributes
    ----------
    position_qc : int
        Position actual value 0x6064 [qc, motor side].
    velocity_rpm : int
        Velocity actual value 0x606C [rpm, motor side].
    current_ma : int
        Current actual value 0x6078 [mA].
    statusword : int
        Statusword 0x6041.
    received : float
        ``time.monotonic()`` when the later of the two TPDOs arrived [s].
    """

    position_qc: int
    velocity_rpm: int
    current_ma: int
    statusword: int
    received: float


class EposDriver:
    """The EPOS 24/5 on a ``canopen.Network``: start-up, cyclic exchange, safe stop.

    Parameters
    ----------
    network : canopen.Network
        Connected network (one notifier per bus; the sensor driver shares it).
    cfg : Config
        ``hardware.epos_node_id``, ``hardware.heartbeat_producer_ms``, the unit conversion.
    sdo_timeout : float
        SDO response timeout [s].

    Notes
    -----
    Start-up (:meth:`configure`, then :meth:`enable`): NMT reset communication and wait for
    the boot-up; SDO: 0x6060 = -3 (current mode), 0x1017 heartbeat, 0x1016 (the drive
    watches this controller's heartbeat, which starts now), PDO mapping; NMT start;
    CiA 402 through the controlword (fault reset if the drive reports a fault, shutdown
    0x06, switch on 0x07, enable operation 0x0F), each step confirmed on the statusword.
    Cycle: TPDO 1 and 2 after each SYNC (:meth:`take`, :meth:`sample`), RPDO 1 with the
    current set value (:meth:`command`, one preallocated frame packed in place). Stop
    (:meth:`safe_stop`): current set value 0 at once, then quick stop 0x02, then disable
    voltage 0x00.
    """

    def __init__(self, network: canopen.Network, cfg: Config, sdo_timeout: float = 0.5) -> None:
        hw = cfg.hardware
        self.network, self.cfg, self.node_id = network, cfg, hw.epos_node_id
        self.units = EposUnits.from_config(cfg)
        self.node = canopen.RemoteNode(self.node_id, epos_object_dictionary(self.node_id))
        self.node.sdo.RESPONSE_TIMEOUT = sdo_timeout
        network.add_node(self.node)
        self.rpdo_cob = 0x200 + self.node_id
        self.tpdo1_cob, self.tpdo2_cob = 0x180 + self.node_id, 0x280 + self.node_id
        self._t1: tuple[int, int, int] | None = None      # this cycle's TPDO 1
        self._t2: int | None = None                       # this cycle's TPDO 2
        self._received = 0.0
        # the cycle's RPDO 1, allocated once and packed in place each period
        self._rpdo = can.Message(arbitration_id=self.rpdo_cob, data=bytearray(RPDO1_FORMAT.size),
                                 is_extended_id=False)
        self.last_heartbeat: float | None = None
        self.heartbeat_state: int | None = None
        self.emergencies: list[int] = []
        self.corrupt_frames = 0
        self.controlword = CW_DISABLE_VOLTAGE
        self.rx_error: BaseException | None = None
        #: called before every SDO exchange of this driver: the owner of the bus's reading
        #: (:class:`hardware.cycle.CycleBus`) hands it back to canopen's receive thread
        self.before_sdo: Callable[[], None] = _nothing
        self._hb_task = None
        self.heartbeat_on = False                  # this controller produces its heartbeat
        self._hb_period = hw.heartbeat_producer_ms / 1000.0
        self._hb_next = 0.0
        #: this controller's heartbeat frame (NMT state operational), allocated once
        self.heartbeat = can.Message(arbitration_id=0x700 + hw.master_node_id, data=b"\x05",
                                     is_extended_id=False)
        self._booted = threading.Event()           # a boot-up message came
        network.subscribe(0x700 + self.node_id, self._on_heartbeat)
        network.subscribe(0x80 + self.node_id, self._on_emcy)

    # -- heartbeat, EMCY (canopen's receive thread; in a cycle, the loop's) ------------
    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.last_heartbeat = time.monotonic()
        self.heartbeat_state = data[0] & 0x7F if data else None
        if self.heartbeat_state == 0:
            self._booted.set()

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) >= 2:
            self.emergencies.append(int.from_bytes(data[:2], "little"))

    def receive_failed(self, exc: BaseException) -> None:
        """Record a failure of the receive path (the first one is kept): a TPDO this driver
        cannot decode, or the bus raising while the loop reads it. The supervisor stops on
        it (``rx-exception``); canopen's listener would only have logged it."""
        if self.rx_error is None:
            self.rx_error = exc

    # -- start-up -----------------------------------------------------------------------
    def configure(self, boot_timeout: float = 2.0) -> None:
        """NMT reset, current mode, heartbeat and PDO mapping over SDO, then NMT start."""
        nmt = self.node.nmt
        self.before_sdo()
        try:
            # canopen's NmtMaster.wait_for_bootup misses a boot-up that comes before it starts
            # waiting (a drive that answers at once): the event is armed before the reset
            self._booted.clear()
            nmt.send_command(0x82)                      # reset communication
            if not self._booted.wait(boot_timeout):
                raise DriveError(f"EPOS node {self.node_id}: no boot-up message within "
                                 f"{boot_timeout:g} s of the NMT reset")
            sdo = self.node.sdo
            sdo[0x6060].raw = MODE_CURRENT              # written directly (see module notes)
            hw = self.cfg.hardware
            sdo[0x1017].raw = hw.heartbeat_producer_ms
            # the drive watches this controller's heartbeat: if the controller dies (even
            # SIGKILL), the drive faults and drops the current by itself
            sdo[0x1016][1].raw = (hw.master_node_id << 16) | hw.heartbeat_consumer_ms
            self._map(self.node.tpdo[1], TPDO1_MAP, trans_type=1)
            self._map(self.node.tpdo[2], TPDO2_MAP, trans_type=1)
            self._map(self.node.rpdo[1], RPDO1_MAP, trans_type=255)
            for n in (3, 4):
                self._disable(self.node.tpdo[n])
            for n in (2, 3, 4):
                self._disable(self.node.rpdo[n])
            if sdo[0x6061].raw != MODE_CURRENT:
                raise DriveError("the drive did not switch to current mode (0x6061 != -3)")
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError,
                canopen.nmt.NmtError) as exc:
            raise DriveError(f"EPOS node {self.node_id}: {exc}") from None
        self.stop_heartbeat()
        self.heartbeat_on = True
        self.resume_heartbeat_task()
        self.last_heartbeat = time.monotonic()
        nmt.send_command(0x01)                          # start remote node

    def stop_heartbeat(self) -> None:
        """Stop this controller's heartbeat (the drive then faults after its consumer time)."""
        self.heartbeat_on = False
        self.pause_heartbeat_task()

    def pause_heartbeat_task(self) -> None:
        """Stop the periodic task that sends this controller's heartbeat (the cycles send it
        from the loop's thread instead: :meth:`heartbeat_due`)."""
        if self._hb_task is not None:
            self._hb_task.stop()
            self._hb_task = None
            self._hb_next = time.monotonic()         # the loop sends the next one at once

    def resume_heartbeat_task(self) -> None:
        """Send this controller's heartbeat from a periodic task again (between movements)."""
        if self.heartbeat_on and self._hb_task is None:
            self._hb_task = self.network.send_periodic(self.heartbeat.arbitration_id, [0x05],
                                                       self._hb_period)
            self._hb_next = time.monotonic() + self._hb_period

    def heartbeat_due(self, now: float) -> bool:
        """Whether the loop should send :attr:`heartbeat` now (``time.monotonic()`` [s]):
        it is on, no periodic task sends it, and a heartbeat period has passed since the
        last one; the next one is then due a period later."""
        if not self.heartbeat_on or self._hb_task is not None or now < self._hb_next:
            return False
        self._hb_next = max(self._hb_next + self._hb_period, now)
        return True

    @staticmethod
    def _map(pdo: canopen.pdo.PdoMap, entries: tuple[tuple[int, int], ...],
             trans_type: int) -> None:
        pdo.read()
        pdo.clear()
        for index, bits in entries:
            pdo.add_variable(index, 0, bits)
        pdo.trans_type = trans_type
        pdo.enabled = True
        pdo.save()

    @staticmethod
    def _disable(pdo: canopen.pdo.PdoMap) -> None:
        pdo.read()
        pdo.enabled = False
        pdo.save()

    def statusword(self) -> int:
        """The statusword read over SDO (start-up and checks; the cycle uses TPDO 1)."""
        self.before_sdo()
        return int(self.node.sdo[0x6041].raw)

    def _controlword_sdo(self, cw: int, want: str, timeout: float = 0.5) -> None:
        self.controlword = cw
        self.node.sdo[0x6040].raw = cw
        end = time.monotonic() + timeout
        while True:
            state = statusword_state(self.statusword())
            if state == want:
                return
            if time.monotonic() > end:
                raise DriveError(f"controlword 0x{cw:02X}: drive in {state}, expected {want}")
            time.sleep(0.001)

    def enable(self) -> None:
        """CiA 402 up to OPERATION ENABLED (fault reset first if the drive is in FAULT)."""
        self.before_sdo()
        try:
            if statusword_state(self.statusword()) == FAULT:
                self.node.sdo[0x6040].raw = CW_DISABLE_VOLTAGE
                self._controlword_sdo(CW_FAULT_RESET, SWITCH_ON_DISABLED)    # rising bit 7
            self.command(0.0, CW_DISABLE_VOLTAGE)
            self._controlword_sdo(CW_SHUTDOWN, READY_TO_SWITCH_ON)
            self._controlword_sdo(CW_SWITCH_ON, SWITCHED_ON)
            self._controlword_sdo(CW_ENABLE_OPERATION, OPERATION_ENABLED)
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise DriveError(f"EPOS node {self.node_id}: {exc}") from None

    # -- cycle --------------------------------------------------------------------------
    def send_raw(self, can_id: int, data: bytes) -> None:
        """Send one frame on the bus (without ``Network.check``, which would raise a dead
        receive thread's exception before a stop frame could go out)."""
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        with self.network.send_lock:
            self.network.bus.send(msg)

    def send(self, msg: can.Message) -> None:
        """Send a prepared frame (as :meth:`send_raw`, without building it)."""
        with self.network.send_lock:
            self.network.bus.send(msg)

    def begin_cycle(self) -> None:
        """Start a cycle (just before its SYNC): the TPDOs of earlier cycles no longer count."""
        self._t1 = self._t2 = None

    def take(self, can_id: int, data: bytearray, received: float) -> bool:
        """Keep one received frame if it is one of this drive's TPDOs (the cycle's reader,
        :class:`hardware.cycle.CycleBus`, calls this in the loop's own thread).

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
            Whether the frame was a TPDO 1 or 2 of this drive (kept, or counted as a
            receive error if it cannot be decoded).
        """
        if can_id == self.tpdo1_cob:
            try:
                self._t1 = TPDO1_FORMAT.unpack(data)
            except struct.error as exc:
                self.receive_failed(exc)
            self._received = received
            return True
        if can_id == self.tpdo2_cob:
            try:
                (self._t2,) = TPDO2_FORMAT.unpack(data)
            except struct.error as exc:
                self.receive_failed(exc)
            self._received = received
            return True
        return False

    def cycle_done(self) -> bool:
        """Both TPDOs of the cycle are in, or the receive path failed (nothing more to wait
        for)."""
        return (self._t1 is not None and self._t2 is not None) or self.rx_error is not None

    def sample(self) -> DriveSample | None:
        """This cycle's TPDO 1 and 2, or None if they are not both in."""
        if self._t1 is None or self._t2 is None:
            return None
        pos, cur, sw = self._t1
        return DriveSample(pos, self._t2, cur, sw, self._received)

    def command(self, current_a: float, controlword: int | None = None) -> int:
        """Send RPDO 1: current set value [A -> mA] and controlword; returns the mA sent."""
        ma = self.units.milliamps(current_a)
        if controlword is not None:
            self.controlword = controlword
        RPDO1_FORMAT.pack_into(self._rpdo.data, 0, ma, self.controlword)
        self.send(self._rpdo)
        return ma

    def safe_stop(self) -> None:
        """Current set value 0 now, then quick stop, then disable voltage (all RPDO 1)."""
        self.command(0.0)
        self.command(0.0, CW_QUICK_STOP)
        self.command(0.0, CW_DISABLE_VOLTAGE)

    def shut_down(self) -> None:
        """Orderly end of a movement: current 0, disable operation, shutdown (CiA 402)."""
        self.command(0.0)
        self.command(0.0, CW_DISABLE_OPERATION)
        self.command(0.0, CW_SHUTDOWN)

    def receive_error(self) -> BaseException | None:
        """An exception in the receive path: a TPDO that failed to decode, or the one that
        stopped the bus's receive thread (``can.Notifier``); None while all is well."""
        if self.rx_error is not None:
            return self.rx_error
        notifier = self.network.notifier
        return None if notifier is None else notifier.exception

    def identity(self) -> dict[str, int]:
        """Identity, firmware and current limits read over SDO (for ``rig check``)."""
        self.before_sdo()
        sdo = self.node.sdo
        return {"device_type": int(sdo[0x1000].raw), "vendor_id": int(sdo[0x1018][1].raw),
                "product_code": int(sdo[0x1018][2].raw),
                "revision": int(sdo[0x1018][3].raw),
                "software_version": int(sdo[0x2003][1].raw),
                "hardware_version": int(sdo[0x2003][2].raw),
                "continuous_current_ma": int(sdo[0x6410][1].raw),
                "output_current_ma": int(sdo[0x6410][2].raw)}
