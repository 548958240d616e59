"""The emulated rig: an EPOS 24/5 and an ATI Net CAN OEM on a python-can ``virtual`` bus.

:class:`EmulatedRig` joins the bus (its own ``canopen.Network`` on the same virtual channel
as the master), runs both emulated devices on it and drives them from a
:class:`hardware.rig.SimRig`, one per movement (:meth:`EmulatedRig.attach`). Every frame the
master sends is recorded with the emulator's SYNC count (:class:`FrameRecorder`), so that
tests can check what went on the bus: the CiA 402 sequences, that no current set value was
ever sent, how many periods a stop took.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import can
import canopen
import numpy as np

from hardware.emulator.ati import AtiEmulator
from hardware.emulator.epos import EposEmulator
from hardware.emulator.faults import FAULT_KINDS, Fault, FaultSchedule, parse_fault
from hardware.epos_objects import RPDO1_FORMAT
from hardware.rig import SimRig
from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.sim.subjects import Subjects

__all__ = ["FAULT_KINDS", "EmulatedRig", "Fault", "Frame", "FrameRecorder", "current_commands",
           "parse_fault"]


@dataclass(frozen=True)
class Frame:
    """One frame the master sent, with the emulator's session tick when it arrived."""

    tick: int
    timestamp: float
    can_id: int
    data: bytes


class FrameRecorder(can.Listener):
    """Keeps every frame the emulator's bus receives (the master's frames)."""

    def __init__(self, bench: EmulatedRig) -> None:
        self.bench = bench
        self.frames: list[Frame] = []
        self.lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        tick = self.bench.session_tick    # listeners run after the devices: a SYNC is counted
        with self.lock:
            self.frames.append(Frame(tick, msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def snapshot(self) -> list[Frame]:
        with self.lock:
            return list(self.frames)

    def current_commands(self, node_id: int) -> list[tuple[int, int, int]]:
        """``(tick, current set value [mA], controlword)`` of every RPDO 1 frame."""
        return current_commands(self.snapshot(), node_id)


def current_commands(frames: list[Frame], node_id: int) -> list[tuple[int, int, int]]:
    """``(tick, current set value [mA], controlword)`` of every RPDO 1 frame of ``frames``
    (the frames the master sent, :class:`FrameRecorder`)."""
    out = []
    for f in frames:
        if f.can_id == 0x200 + node_id and len(f.data) == RPDO1_FORMAT.size:
            ma, cw = RPDO1_FORMAT.unpack(f.data)
            out.append((f.tick, ma, cw))
    return out


class EmulatedRig:
    """Both emulated devices on the virtual bus, driven by one simulated rig per movement.

    Parameters
    ----------
    cfg : Config
        ``hardware.interface`` must be ``virtual``; ``hardware.channel`` is shared with the
        master (:class:`hardware.rig.CanRig`).
    faults : list of Fault
        Faults to inject (see :mod:`hardware.emulator.faults`).
    bus : can.BusABC, optional
        A bus already connected to the master (the emulated rig in a child process,
        :mod:`hardware.emulator.process`); default: python-can's ``virtual`` bus on
        ``hardware.channel``, in the master's process.

    Attributes
    ----------
    faults : FaultSchedule
        The injected faults; ``faults.started[kind]`` is the session tick each one began.
    recorder : FrameRecorder
        Every frame the master sent.
    epos, ati : EposEmulator, AtiEmulator
        The two devices.
    """

    def __init__(self, cfg: Config, faults: list[Fault] | tuple[Fault, ...] = (),
                 bus: can.BusABC | None = None) -> None:
        hw = cfg.hardware
        if bus is None and hw.interface != "virtual":
            raise ValueError(f"the emulated rig runs on the virtual interface, not "
                             f"{hw.interface!r}")
        self.cfg = cfg
        self.session_tick = -1            # SYNCs seen since the emulator started, less one
        self.movement_tick = -1           # SYNCs seen in the current movement, less one
        self.sim: SimRig | None = None
        self.stepped = True               # the running period's physics is done
        self.faults = FaultSchedule(list(faults), cfg.control.period)
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.05
        self.recorder = FrameRecorder(self)
        self.network.listeners.append(self.recorder)
        # the devices subscribe before the bus is read: no frame of the master is missed
        self.epos = EposEmulator(self.network, cfg, self)
        self.ati = AtiEmulator(self.network, cfg, self)
        if bus is None:
            self.network.connect(interface="virtual", channel=hw.channel, bitrate=hw.bitrate,
                                 receive_own_messages=False)
        else:
            self.network.connect()
        self.epos.power_on()

    def attach(self, sim: SimRig | None) -> None:
        """Drive the devices from ``sim`` from the next SYNC on (one simulated movement)."""
        self.sim = sim
        self.movement_tick = -1
        self.stepped = True
        if sim is not None:                # the first tick's sample, ready for its SYNC
            sim.sample(0)
            self.movement_tick = 0

    def start_movement(self, subject: Subjects, rng: np.random.Generator | Sequence[SeedLike],
                       gains: tuple[float, float] | None = None) -> int:
        """Drive the devices from a new simulated movement of ``subject`` (seeded by ``rng``,
        as for :class:`hardware.rig.SimRig`, which the movement's ``gains`` go to) from the
        next SYNC on.

        Returns
        -------
        int
            The session tick of the movement's first SYNC.
        """
        self.attach(SimRig(self.cfg, subject, rng, gains))
        return self.session_tick + 1

    def fault_onsets(self) -> dict[str, int]:
        """The session tick each injected fault began (those begun so far)."""
        return dict(self.faults.started)

    def close(self) -> None:
        self.epos.node.nmt.stop_heartbeat()
        self.network.disconnect()

    def __enter__(self) -> EmulatedRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
