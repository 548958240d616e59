"""The rig interface and its two implementations: the simulated rig and the CAN rig.

A :class:`Rig` is sampled once per control tick (:meth:`Rig.read`: handler angle [rad],
velocity [rad/s], interaction torque [Nm], measured motor current [A], status) and then
commanded (:meth:`Rig.command_current`: motor current [A] to hold over the coming period).
The fixed-rate loop (:mod:`hardware.loop`) turns a rig into a plant of the project's one
per-tick loop, :func:`wristsim.tick.closed_loop`.

- :class:`SimRig`: the simulated movement (:class:`wristsim.sim.movements.MovementPlant`, one world,
  one subject) with an ideal drive. It is also what the emulated devices
  (:mod:`hardware.emulator`) sample on each SYNC and drive with the current their emulated
  drive produces.
- :class:`CanRig`: the real CAN stack (:class:`hardware.epos.EposDriver` on ``canopen``,
  :class:`hardware.ati.AtiDriver` on python-can), on the rig or against the emulator.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import can
import canopen
import numpy as np

from hardware.ati import STATUS_ERROR, AtiDriver, Calibration
from hardware.cia402 import (
    FAULT,
    FAULT_REACTION_ACTIVE,
    OPERATION_ENABLED,
    STATUSWORD,
    statusword_state,
)
from hardware.cycle import CycleBus
from hardware.epos import DriveSample, EposDriver
from hardware.interfaces import UNIX
from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.sim.subjects import Subjects

__all__ = ["FLAGS", "CanRig", "Rig", "RigReading", "SimRig"]


#: Bits of a cycle's ``flags`` (logged per row as an integer).
FLAGS = {
    "drive-timeout": 1 << 0,       # TPDOs of the cycle not in by the deadline
    "sensor-timeout": 1 << 1,      # strain-gauge replies not in by the deadline
    "sensor-corrupt": 1 << 2,      # a reply of the wrong length
    "sensor-error": 1 << 3,        # status bit 15
    "drive-fault": 1 << 4,         # statusword FAULT (or not OPERATION ENABLED while moving)
    "heartbeat-timeout": 1 << 5,   # no drive heartbeat within hardware.heartbeat_consumer_ms
    "rx-exception": 1 << 6,        # the bus's receive thread died
    "late": 1 << 7,                # the cycle started a whole period after its slot
    "stop": 1 << 8,                # the supervisor stopped the motor at this tick
}


@dataclass(frozen=True)
class RigReading:
    """One tick's measurements in SI at the handler.

    Attributes
    ----------
    q : handler angle [rad]; qvel : handler velocity [rad/s]; tau : interaction torque [Nm]
    current : measured motor current [A]; statusword : drive statusword (0 if none)
    flags : :data:`FLAGS` bits seen in this cycle
    """

    q: float
    qvel: float
    tau: float
    current: float
    statusword: int
    flags: int


class Rig(Protocol):
    """What the fixed-rate loop needs of a rig."""

    period: float            #: control period [s]
    #: Periods of lag between a tick's sample and the torque it produces that the rig has by
    #: itself (bus, drive); the loop adds only ``control.delay_samples`` less this
    own_delay_samples: int

    def open(self) -> None: ...
    def close(self) -> None: ...
    def enable(self) -> None: ...
    def angle_now(self) -> float:
        """Handler angle [rad] before a movement, without a cycle."""
        ...
    def read(self, k: int, deadline: float) -> RigReading:
        """Tick ``k``'s measurements; replies must be in by ``deadline`` (monotonic [s])."""
        ...
    def command_current(self, k: int, current_a: float) -> float:
        """Hold ``current_a`` [A] over the coming period; returns the current sent [A]."""
        ...
    def safe_stop(self) -> None:
        """Current set value 0 at once, then quick stop / disable."""
        ...
    def shut_down(self) -> None:
        """Orderly end of a movement: current 0, then disable."""
        ...
    def status(self) -> dict:
        """What the rig found (node state, firmware, calibration, bias)."""
        ...


class SimRig:
    """The simulated movement as a rig: one world, one subject, ideal drive.

    :meth:`sample` and :meth:`apply` are the device side used by the emulator (sample at a
    SYNC; apply a period's motor current); :meth:`read` and :meth:`command_current` the
    :class:`Rig` side (the same two calls, no bus).

    Parameters
    ----------
    cfg : Config
    subject : Subjects
        One subject.
    rng : Generator or sequence of one seed
        As for :func:`wristsim.sim.movements.run_movements` (same seed, same noise).
    gains : (float, float), optional
        The movement's ``(B_y, K_y)``, which the subject feels before it moves (needed with
        ``human.vigor``, :meth:`wristsim.sim.human.HumanModel.feel`).
    """

    def __init__(self, cfg: Config, subject: Subjects,
                 rng: np.random.Generator | Sequence[SeedLike],
                 gains: tuple[float, float] | None = None) -> None:
        from wristsim.sim.movements import MovementPlant  # MuJoCo only where a simulated rig runs

        if len(subject) != 1:
            raise ValueError(f"a simulated rig holds one subject, got {len(subject)}")
        self.cfg, self.period = cfg, cfg.control.period
        # an ideal drive: the configured lag is the controller's to add
        self.own_delay_samples = 0
        self.k_t = cfg.rig.torque_constant
        self.plant = MovementPlant(cfg, subject, rng, record=True, gains=gains)
        self.n_ticks = self.plant.n_ticks
        self._k = -1
        self._theta = float(self.plant.theta0[0])
        self._tau = 0.0
        self._qvel = 0.0
        self._current = 0.0
        self.finished = False

    # -- device side --------------------------------------------------------------------
    def sample(self, k: int) -> tuple[float, float, float]:
        """Encoder angle [rad], velocity [rad/s], torque sample [Nm] at tick ``k`` (once)."""
        if k != self._k and not self.finished:
            if k != self._k + 1:
                raise RuntimeError(f"simulated rig sampled at tick {k} after tick {self._k}")
            theta, tau = self.plant.sense(k)
            sc = self.plant.scene
            self._theta, self._tau = float(theta[0]), float(tau[0])
            self._qvel = float(np.atleast_1d(sc.idx.handler_velocity(sc.qvel))[0])
            self._k = k
        return self._theta, self._qvel, self._tau

    def apply(self, k: int, current_a: float) -> bool:
        """Hold motor current ``current_a`` [A] over tick ``k``'s period; False once finished."""
        self._current = current_a
        if self.finished or k != self._k:
            return not self.finished
        if not self.plant.actuate(k, np.array([self.k_t * current_a])):
            self.finished = True
        return not self.finished

    @property
    def sample_value(self) -> tuple[float, float, float]:
        """The latest sample: encoder angle [rad], velocity [rad/s], torque [Nm]."""
        return self._theta, self._qvel, self._tau

    @property
    def current(self) -> float:
        """The motor current [A] held over the last period."""
        return self._current

    # -- Rig side -----------------------------------------------------------------------
    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def enable(self) -> None:
        pass

    def angle_now(self) -> float:
        """The encoder angle [rad] before the movement (the controller's reset)."""
        return float(self.plant.theta0[0]) if self._k < 0 else self._theta

    def read(self, k: int, deadline: float) -> RigReading:
        theta, qvel, tau = self.sample(k)
        return RigReading(theta, qvel, tau, self._current, STATUSWORD[OPERATION_ENABLED], 0)

    def command_current(self, k: int, current_a: float) -> float:
        self.apply(k, current_a)
        return current_a

    def safe_stop(self) -> None:
        self._current = 0.0

    def shut_down(self) -> None:
        self._current = 0.0

    def status(self) -> dict:
        return {"rig": "simulated", "ticks": self._k + 1}


class CanRig:
    """The rig over CAN: the EPOS drive and the ATI sensor on one bus.

    Parameters
    ----------
    cfg : Config
        ``hardware`` (interface, channel, bitrate, ids, heartbeat) and the unit conversion.
    bias_samples : int
        Strain-gauge readings averaged for the software bias at :meth:`open`.
    bus : can.BusABC, optional
        A bus already connected (the emulated rig in a child process,
        :mod:`hardware.localbus`); default: python-can's ``hardware.interface`` and
        ``hardware.channel``.

    Notes
    -----
    The cycles (:meth:`read`, :meth:`command_current`) run on :class:`hardware.cycle.CycleBus`
    in the caller's thread; every call that needs SDO (:meth:`enable`, :meth:`angle_now`,
    :meth:`status`) hands the bus back to canopen's receive thread first, and :meth:`enable`
    takes it over again once the drive is enabled, so that the first tick does not wait for
    the receive thread to stop.
    """

    def __init__(self, cfg: Config, bias_samples: int = 32, bus: can.BusABC | None = None
                 ) -> None:
        self.cfg, self.period = cfg, cfg.control.period
        # control.delay_samples is the lag identified on the rig itself, whose code sent each
        # command at once: a real (or emulated) drive brings it, and adding it again in
        # software would double the loop's lag past what the criterion was computed for
        self.own_delay_samples = cfg.control.delay_samples
        self.bias_samples = bias_samples
        self.network: canopen.Network | None = None
        self._bus = bus
        self.cycle: CycleBus | None = None
        self.epos: EposDriver | None = None
        self.ati: AtiDriver | None = None
        self.calibration: Calibration | None = None
        self.offset_qc = 0
        self.enabled = False
        self._hb_timeout = cfg.hardware.heartbeat_consumer_ms / 1000.0
        self._opened_at = 0.0

    def open(self) -> None:
        """Connect, configure the drive (NMT, SDO, PDOs), read the sensor, take the bias.

        The handler's angle at this moment is its zero (the operator holds it at neutral).
        """
        hw = self.cfg.hardware
        net = canopen.Network(self._bus)
        # the receive thread's idle wake-up: a prompt disconnect, and a prompt hand-over of the
        # bus to the loop (CycleBus.own waits for the thread to see it is stopped)
        net.NOTIFIER_CYCLE = 0.02
        try:
            if self._bus is None and hw.interface == UNIX:
                raise ValueError(f"the {UNIX!r} interface is the emulated rig in a "
                                 "child process: a RigSession opens it")
            net.connect(interface=hw.interface, channel=hw.channel, bitrate=hw.bitrate)
        except (OSError, ValueError, ImportError, can.CanError) as exc:
            raise OSError(f"cannot open the CAN bus {hw.interface}:{hw.channel} at "
                          f"{hw.bitrate} bit/s: {exc}") from None
        self.network = net
        try:
            self.epos = EposDriver(net, self.cfg)
            self.ati = AtiDriver(net, self.cfg)
            self.epos.configure()
            self.offset_qc = int(self.epos.node.sdo[0x6064].raw)
            self.calibration = self.ati.read_calibration()
            self.cycle = CycleBus(net, self.epos, self.ati)
            self.ati.set_bias(self.cycle.sensor_readings(self.bias_samples))
            self.cycle.release()
        except BaseException:
            self.close()
            raise
        self._opened_at = time.monotonic()

    def close(self) -> None:
        if self.network is not None:
            try:
                if self.cycle is not None:
                    self.cycle.release()
                if self.epos is not None:
                    self.epos.node.nmt.send_command(0x80)        # back to pre-operational
                    self.epos.stop_heartbeat()
            except Exception:
                pass
            net, self.network = self.network, None
            try:
                net.disconnect()
            except Exception:
                # the receive thread's exception is re-raised by disconnect: it was seen
                pass

    def angle_now(self) -> float:
        """The handler angle [rad] now, read over SDO (no SYNC, no motion)."""
        self.cycle.release()
        qc = int(self.epos.node.sdo[0x6064].raw)
        return self.epos.units.angle(qc - self.offset_qc)

    def enable(self) -> None:
        """CiA 402 up to OPERATION ENABLED, current set value 0; then the cycles own the bus."""
        self.epos.enable()
        self.enabled = True
        self.cycle.own()

    def read(self, k: int, deadline: float) -> RigReading:
        epos, ati = self.epos, self.ati
        flags = 0
        self.cycle.exchange(deadline)                # SYNC, request, replies: this thread
        d: DriveSample | None = epos.sample()
        r = ati.reading()
        if epos.receive_error() is not None:
            flags |= FLAGS["rx-exception"]
        now = time.monotonic()
        last_hb = epos.last_heartbeat if epos.last_heartbeat is not None else self._opened_at
        if now - last_hb > self._hb_timeout:
            flags |= FLAGS["heartbeat-timeout"]
        nan = float("nan")
        q = qvel = current = nan
        sw = 0
        if d is None:
            flags |= FLAGS["drive-timeout"]
        else:
            u = epos.units
            q, qvel = u.angle(d.position_qc - self.offset_qc), u.velocity(d.velocity_rpm)
            current, sw = u.amps(d.current_ma), d.statusword
            state = statusword_state(sw)
            if state in (FAULT, FAULT_REACTION_ACTIVE) or (
                    self.enabled and state != OPERATION_ENABLED):
                flags |= FLAGS["drive-fault"]
        tau = nan
        if r is None:
            flags |= FLAGS["sensor-timeout"]
        else:
            if r.corrupt:
                flags |= FLAGS["sensor-corrupt"]
            elif r.status & STATUS_ERROR:
                flags |= FLAGS["sensor-error"]
            else:
                tau = r.torque
        return RigReading(q, qvel, tau, current, sw, flags)

    def command_current(self, k: int, current_a: float) -> float:
        return self.epos.units.amps(self.epos.command(current_a))

    def safe_stop(self) -> None:
        """Stop frames first; then the bus goes back to canopen's receive thread and the
        heartbeat to its periodic task (the movement is over: the operator may take long)."""
        if self.epos is not None and self.network is not None:
            self.epos.safe_stop()
            self.cycle.release()
        self.enabled = False

    def shut_down(self) -> None:
        """As :meth:`safe_stop`, with the orderly CiA 402 shut-down."""
        if self.epos is not None and self.network is not None:
            self.epos.shut_down()
            self.cycle.release()
        self.enabled = False

    def status(self) -> dict:
        """Node state, identity, firmware, calibration and bias (SDO reads; no motion)."""
        epos, cal = self.epos, self.calibration
        self.cycle.release()
        out = {"epos": {"node_id": epos.node_id,
                        "nmt_state": epos.node.nmt.state,
                        "cia402_state": statusword_state(epos.statusword()),
                        "heartbeat_ms": int(epos.node.sdo[0x1017].raw),
                        **epos.identity()}}
        if cal is not None:
            out["sensor"] = {"base_id": self.ati.base, "serial": cal.serial,
                             "firmware": ".".join(str(v) for v in cal.firmware),
                             "counts_per_force": cal.counts_per_force,
                             "counts_per_torque": cal.counts_per_torque,
                             "force_unit": cal.force_unit, "torque_unit": cal.torque_unit,
                             "calibration_matrix": cal.matrix.tolist(),
                             "bias_counts": [float(b) for b in self.ati.bias],
                             "tz_rounding_bound_nm": cal.tz_rounding_bound}
        return out
