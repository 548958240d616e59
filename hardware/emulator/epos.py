"""The emulated EPOS 24/5: a ``canopen.LocalNode`` with the objects the driver uses.

It answers SDO with the object dictionary of :func:`hardware.epos.epos_object_dictionary`,
follows NMT (boot-up after a reset, heartbeat from 0x1017 on its own clock; it faults with
EMCY 0x8130 when the master's heartbeat, watched through 0x1016:01, is overdue at a SYNC --
the real drive watches it on its own clock), runs the CiA 402
state machine on every controlword (SDO or RPDO), and while OPERATIONAL:

1. on the first RPDO after a SYNC (or at the next SYNC if none came) it holds a current
   set value over the period: the one that came ``control.delay_samples`` periods before,
   the lag identified on the real rig (whose code added none; the master does not add it
   either, :attr:`hardware.rig.CanRig.own_delay_samples`), through the drive's current loop
   (a first-order lag of time
   constant ``hardware.drive_lag``; the period mean of the lagged current is what the
   simulated motor receives, its end value the next "current actual"; no current unless
   OPERATION ENABLED), steps the simulated rig (:class:`hardware.rig.SimRig`) one period and
   samples the next tick -- during the master's wait for its next slot, so that the device
   answers the SYNC at once;
2. on each SYNC it sends every enabled synchronous TPDO with the objects the master mapped
   (a ``LocalNode`` sends no PDOs by itself).

Drive lag, eq. (E1): over a period T from ``i_0`` towards the set value ``i_s``,
``i(T) = i_s + (i_0 - i_s) e^{-T/tau}`` and the mean is
``i_s + (i_0 - i_s) (tau/T) (1 - e^{-T/tau})``.
"""

from __future__ import annotations

import math
import struct
import time
from collections import deque
from typing import TYPE_CHECKING

import canopen

from hardware.cia402 import (
    DISABLE_VOLTAGE,
    ENABLE_OPERATION,
    FAULT,
    OPERATION_ENABLED,
    QUICK_STOP,
    QUICK_STOP_ACTIVE,
    READY_TO_SWITCH_ON,
    SHUTDOWN,
    STATUSWORD,
    SWITCH_ON,
    SWITCH_ON_DISABLED,
    SWITCHED_ON,
    controlword_command,
)
from hardware.epos import EposUnits
from hardware.epos_objects import MODE_CURRENT, epos_object_dictionary
from wristsim.config import Config

if TYPE_CHECKING:
    from hardware.emulator import EmulatedRig

__all__ = ["EposEmulator", "drive_lag_step"]

_FORMATS = {0x2030: "h", 0x6040: "H", 0x6041: "H", 0x6064: "i", 0x606C: "i", 0x6078: "h",
            0x2062: "i", 0x6060: "b", 0x6061: "b"}
_EMCY_HEARTBEAT = 0x8130         # CiA 301: life guard or heartbeat error


def drive_lag_step(i0: float, i_set: float, period_s: float, tau_s: float
                   ) -> tuple[float, float]:
    """Mean and end current [A] of the current loop over one period, eq. (E1).

    Parameters
    ----------
    i0 : float
        Current at the start of the period [A].
    i_set : float
        Current set value held over the period [A].
    period_s : float
        The period T [s].
    tau_s : float
        Time constant of the current loop [s]; 0: no lag.

    Returns
    -------
    mean, end : float
        The period mean and the end value of the current [A].
    """
    if tau_s <= 0.0:
        return i_set, i_set
    decay = math.exp(-period_s / tau_s)
    return (i_set + (i0 - i_set) * (tau_s / period_s) * (1.0 - decay),
            i_set + (i0 - i_set) * decay)


class EposEmulator:
    """The drive side of the emulated rig (see the module notes)."""

    def __init__(self, network: canopen.Network, cfg: Config, bench: EmulatedRig) -> None:
        hw = cfg.hardware
        self.cfg, self.bench, self.network = cfg, bench, network
        self.node_id = hw.epos_node_id
        self.units = EposUnits.from_config(cfg)
        self.period, self.lag = cfg.control.period, hw.drive_lag
        self.node = canopen.LocalNode(self.node_id, epos_object_dictionary(self.node_id))
        network.add_node(self.node)
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x80, self._on_sync)
        self.state = SWITCH_ON_DISABLED
        self.states: list[tuple[int, str]] = []   # (session tick, state) on every change
        self.controlword = 0
        self.current_set_ma = 0
        # the set values of the last d + 1 periods: the rig's identified lag, eq. (C4)
        self._set_history: deque[int] = deque([0] * (cfg.control.delay_samples + 1),
                                              maxlen=cfg.control.delay_samples + 1)
        self.current_a = 0.0                      # actual current at the last SYNC
        self.mode = 1
        self.position_offset_qc = 0
        self._tpdos: list[tuple[int, struct.Struct, tuple[int, ...]]] = []
        self._rpdos: dict[int, tuple[struct.Struct, tuple[int, ...]]] = {}
        self.master_id, self.master_timeout = 0, 0.0
        self.master_heartbeat: float | None = None

    def power_on(self) -> None:
        """Power-on, once the bus is connected: boot-up message, then pre-operational."""
        self.node.nmt.send_command(0x81)
        self.node.nmt.send_command(0x80)

    # -- CiA 402 ------------------------------------------------------------------------
    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self.states.append((self.bench.session_tick, state))

    def apply_controlword(self, cw: int) -> None:
        """One controlword through the CiA 402 state machine (device side,
        :mod:`hardware.cia402`)."""
        prev, self.controlword = self.controlword, cw
        s = self.state
        if s == FAULT:
            if cw & 0x80 and not prev & 0x80:                   # fault reset: rising bit 7
                self._set_state(SWITCH_ON_DISABLED)
            return
        command = controlword_command(cw)
        if command == DISABLE_VOLTAGE:
            self._set_state(SWITCH_ON_DISABLED)
        elif command == QUICK_STOP:
            if s == OPERATION_ENABLED:
                self._set_state(QUICK_STOP_ACTIVE)
            elif s != QUICK_STOP_ACTIVE:
                self._set_state(SWITCH_ON_DISABLED)
        elif command == SHUTDOWN:
            if s in (SWITCH_ON_DISABLED, SWITCHED_ON, OPERATION_ENABLED):
                self._set_state(READY_TO_SWITCH_ON)
        elif command == SWITCH_ON:                              # switch on / disable operation
            if s in (READY_TO_SWITCH_ON, OPERATION_ENABLED):
                self._set_state(SWITCHED_ON)
        elif command == ENABLE_OPERATION:
            if s == SWITCHED_ON and self.mode == MODE_CURRENT:
                self._set_state(OPERATION_ENABLED)

    def fault(self, code: int = 0x2310) -> None:
        """Enter FAULT: the bridge turns off and an EMCY frame (``code``) goes out."""
        self._set_state(FAULT)
        self.network.send_message(0x80 + self.node_id, struct.pack("<HB5x", code, 0x01))

    @property
    def statusword(self) -> int:
        """The statusword (0x6041) of the current CiA 402 state."""
        return STATUSWORD[self.state]

    # -- SDO ----------------------------------------------------------------------------
    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == 0x6040:
            self.apply_controlword(struct.unpack("<H", data)[0])
        elif index == 0x6060:
            self.mode = struct.unpack("<b", data)[0]
        elif index == 0x2030:
            self.current_set_ma = struct.unpack("<h", data)[0]

    def _on_read(self, index: int, subindex: int, od) -> int | None:
        if index == 0x6041:
            return self.statusword
        if index in (0x6060, 0x6061):
            return self.mode
        if index == 0x6064:
            return self._position_qc()
        if index == 0x606C:
            return self._velocity_rpm()
        if index == 0x6078:
            return self.units.milliamps(self.current_a)
        if index == 0x6040:
            return self.controlword
        return None

    # -- NMT ----------------------------------------------------------------------------
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        cmd, node = data[0], data[1]
        if node not in (0, self.node_id):
            return
        if cmd in (0x81, 0x82):                     # reset node / communication
            for index in list(self.node.data_store):
                if 0x1000 <= index < 0x2000:
                    del self.node.data_store[index]
            self._tpdos, self._rpdos = [], {}
            self.node.nmt.stop_heartbeat()
            self.node.nmt.send_command(cmd)         # boot-up message
            self.node.nmt.send_command(0x80)        # pre-operational
            self.current_set_ma = 0
            if self.state != FAULT:
                self._set_state(SWITCH_ON_DISABLED)
        elif cmd == 0x01:                           # start: PDOs as the master mapped them
            self._read_pdo_config()
            consumer = int(self.node.sdo[0x1016][1].raw)
            self.master_id, self.master_timeout = consumer >> 16, (consumer & 0xFFFF) / 1e3
            self.master_heartbeat = None
            if self.master_id:
                self.network.subscribe(0x700 + self.master_id, self._on_master_heartbeat)

    def _on_master_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.master_heartbeat = time.monotonic()

    def master_lost(self) -> bool:
        """Consumer heartbeat (0x1016:01): the master's heartbeat, once seen, is overdue."""
        return (self.master_timeout > 0 and self.master_heartbeat is not None
                and time.monotonic() - self.master_heartbeat > self.master_timeout)

    def _read_pdo_config(self) -> None:
        sdo = self.node.sdo
        self._tpdos, self._rpdos = [], {}
        for n in range(4):
            for com, mapping, is_tx in ((0x1800 + n, 0x1A00 + n, True),
                                        (0x1400 + n, 0x1600 + n, False)):
                cob = int(sdo[com][1].raw)
                if cob & 0x80000000:
                    continue
                entries = [int(sdo[mapping][s].raw) for s in
                           range(1, int(sdo[mapping][0].raw) + 1)]
                indices = tuple(e >> 16 for e in entries)
                fmt = struct.Struct("<" + "".join(_FORMATS[i] for i in indices))
                if is_tx:
                    if int(sdo[com][2].raw) == 1:   # synchronous, every SYNC
                        self._tpdos.append((cob & 0x7FF, fmt, indices))
                else:
                    self._rpdos[cob & 0x7FF] = (fmt, indices)
                    self.network.subscribe(cob & 0x7FF, self._on_rpdo)

    def advance(self) -> None:
        """Step the simulated rig over the running period with the current set value
        through the current loop, eq. (E1), and sample the next tick (once per period)."""
        bench = self.bench
        driving = self.state == OPERATION_ENABLED
        self._set_history.append(self.current_set_ma if driving else 0)
        i_set = self.units.amps(self._set_history[0]) if driving else 0.0
        if self.state in (SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, FAULT):
            i_mean = i_end = 0.0                     # bridge off
        else:
            limit = self.units.amps(self.node.sdo[0x6410][2].raw)
            i_set = max(-limit, min(limit, i_set))
            i_mean, i_end = drive_lag_step(self.current_a, i_set, self.period, self.lag)
        sim = bench.sim
        if sim is not None and bench.movement_tick >= 0:
            sim.apply(bench.movement_tick, i_mean)
            bench.movement_tick += 1
            sim.sample(bench.movement_tick)
            bench.ati.gauges_of(sim.sample_value[2])     # the sensor's next reply, ready
        self.current_a = i_end
        bench.stepped = True

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL" or can_id not in self._rpdos:
            return
        fmt, indices = self._rpdos[can_id]
        if len(data) != fmt.size:
            return                                   # a real EPOS ignores a short RPDO
        for index, value in zip(indices, fmt.unpack(bytes(data)), strict=True):
            if index == 0x2030:
                self.current_set_ma = value
            elif index == 0x6040:
                self.apply_controlword(value)
        if not self.bench.stepped:
            # the period's command is in: step the physics now, while the master waits for
            # the next slot, so that the next SYNC is answered at once
            self.advance()

    # -- cycle --------------------------------------------------------------------------
    def _position_qc(self) -> int:
        sim = self.bench.sim
        theta = sim.sample_value[0] if sim is not None else 0.0
        return self.units.counts(theta) + self.position_offset_qc

    def _velocity_rpm(self) -> int:
        sim = self.bench.sim
        return self.units.rpm(sim.sample_value[1]) if sim is not None else 0

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        bench = self.bench
        bench.session_tick += 1
        tick, faults = bench.session_tick, bench.faults
        if faults.onset("drive-fault", tick):
            self.fault()
        elif self.master_lost() and self.state != FAULT:
            self.fault(_EMCY_HEARTBEAT)
        if faults.onset("heartbeat-loss", tick):
            self.node.nmt.stop_heartbeat()
        if faults.onset("encoder-jump", tick):
            self.position_offset_qc += 1000
        if not bench.stepped:
            self.advance()                            # no RPDO came: the held set value
        sim = bench.sim
        if sim is not None and bench.movement_tick < 0:
            bench.movement_tick = 0
            sim.sample(0)
        bench.stepped = False                         # the new period runs
        # the synchronous TPDOs
        if faults.onset("rx-exception", tick):
            self.network.send_message(0x180 + self.node_id, b"\x00\x00\x00")
            return
        values = {0x6041: self.statusword, 0x6064: self._position_qc(),
                  0x606C: self._velocity_rpm(), 0x6078: self.units.milliamps(self.current_a),
                  0x6061: self.mode}
        for cob, fmt, indices in self._tpdos:
            self.network.send_message(cob, fmt.pack(*(values[i] for i in indices)))
