"""One control cycle's frames, sent and received in the control loop's own thread.

canopen reads the bus in a receive thread (``can.Notifier``) and hands every frame to its
subscribers: a cycle read that way costs a hand-over between threads for each reply (the
receive thread wakes, takes the GIL, calls back, notifies a condition; the loop thread wakes
and takes the GIL back). :class:`CycleBus` takes the bus over for the cycles instead: it stops
the receive thread (:meth:`CycleBus.own`), and each cycle (:meth:`CycleBus.exchange`) the
loop thread itself

1. reads what came in since the last cycle without waiting (a late reply of the previous
   cycle is dropped; heartbeats and EMCY go to their canopen subscribers, in this thread);
2. sends the SYNC and the strain-gauge request (frames allocated once), and this
   controller's heartbeat when it is due (the periodic task that sends it between movements
   is stopped: no other thread of this process wakes during the cycles);
3. reads the bus until the drive's two TPDOs (:meth:`hardware.epos.EposDriver.take`) and the
   sensor's two replies (:meth:`hardware.ati.AtiDriver.take`) are in, or the deadline passes.
   A thread under ``SCHED_FIFO`` (``--rt-priority``: the operator gave the loop a core) polls
   the bus for them instead of sleeping until one comes, which saves the wake-up; a normal
   thread sleeps.

SDO and NMT (start-up, ``angle_now``, the CiA 402 hand-shake) keep canopen's receive thread:
:meth:`CycleBus.release` starts a new one. An exception from the bus while the loop reads it
is the receive path failing, as the death of the receive thread was: the drive's
:meth:`hardware.epos.EposDriver.receive_error` reports it and the supervisor stops the motor.
"""

from __future__ import annotations

import os
import time

import can
import canopen

from hardware.ati import AtiDriver, AtiReading
from hardware.epos import EposDriver

__all__ = ["CycleBus"]


def _real_time() -> bool:
    """Whether the calling thread runs under SCHED_FIFO (:mod:`hardware.realtime`)."""
    return hasattr(os, "SCHED_FIFO") and os.sched_getscheduler(0) == os.SCHED_FIFO


class CycleBus:
    """The cycle's exchange on the bus of ``network`` (see the module notes).

    Parameters
    ----------
    network : canopen.Network
        Connected (its receive thread running).
    epos : EposDriver
        The drive (its TPDOs; its ``rx_error`` receives the bus's exceptions).
    ati : AtiDriver
        The sensor (its request frame and replies).
    """

    def __init__(self, network: canopen.Network, epos: EposDriver, ati: AtiDriver) -> None:
        self.network, self.epos, self.ati = network, epos, ati
        self.sync = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
        self.owned = False
        self.stale_frames = 0            #: replies that came after their cycle's deadline
        epos.before_sdo = self.release

    # -- who reads the bus ------------------------------------------------------------------
    def own(self) -> None:
        """Stop canopen's receive thread: from now on the caller's thread reads the bus."""
        if self.owned:
            return
        net = self.network
        notifier = net.notifier
        if notifier is not None:
            notifier.stop(net.NOTIFIER_SHUTDOWN_TIMEOUT)
            if notifier.exception is not None and self.epos.rx_error is None:
                self.epos.rx_error = notifier.exception
        self.epos.pause_heartbeat_task()       # the cycles send the heartbeat themselves
        self.owned = True

    def release(self) -> None:
        """Hand the bus back to a new canopen receive thread (SDO, NMT, start-up replies)."""
        if not self.owned:
            return
        net = self.network
        self._drain()
        net.notifier = can.Notifier(net.bus, net.listeners, net.NOTIFIER_CYCLE)
        self.epos.resume_heartbeat_task()
        self.owned = False

    # -- the cycle --------------------------------------------------------------------------
    def _dispatch(self, msg: can.Message, now: float) -> bool:
        """One frame: to the drive or the sensor (True) or to canopen's subscribers."""
        cid, data = msg.arbitration_id, msg.data
        if self.epos.take(cid, data, now) or self.ati.take(cid, data, now):
            return True
        self.network.notify(cid, data, msg.timestamp)
        return False

    def _drain(self) -> None:
        """Read what is already in without waiting; cycle frames are late ones, dropped."""
        bus, epos, ati, net = self.network.bus, self.epos, self.ati, self.network
        while True:
            try:
                msg = bus.recv(0.0)
            except Exception as exc:
                epos.receive_failed(exc)
                return
            if msg is None:
                return
            cid = msg.arbitration_id
            if cid in (epos.tpdo1_cob, epos.tpdo2_cob, ati.sg2_id) or (
                    cid == ati.sg1_id and msg.data):
                self.stale_frames += 1
                continue
            net.notify(cid, msg.data, msg.timestamp)

    def exchange(self, deadline: float, sync: bool = True) -> None:
        """One cycle: SYNC (if ``sync``) and the sensor request out, the replies in by
        ``deadline`` (``time.monotonic()`` [s]); then read them with
        :meth:`hardware.epos.EposDriver.sample` and :meth:`hardware.ati.AtiDriver.reading`.

        Parameters
        ----------
        deadline : float
            When to stop waiting for the replies (monotonic clock) [s].
        sync : bool
            Send the SYNC (False: the sensor only, e.g. the bias at start-up).
        """
        self.own()
        epos, ati = self.epos, self.ati
        self._drain()
        epos.begin_cycle()
        ati.begin_cycle()
        lock, bus = self.network.send_lock, self.network.bus
        try:
            with lock:
                if sync:
                    bus.send(self.sync)
                bus.send(ati.request)
                if epos.heartbeat_due(time.monotonic()):
                    bus.send(epos.heartbeat)
        except Exception as exc:
            epos.receive_failed(exc)
            return
        self.receive(deadline, sync)

    def receive(self, deadline: float, sync: bool = True) -> None:
        """Read the bus until the cycle's replies are in (the drive's too if ``sync``) or
        ``deadline`` (``time.monotonic()`` [s]) passes; the bus must be owned (:meth:`own`).
        """
        epos, ati, bus = self.epos, self.ati, self.network.bus
        monotonic = time.monotonic
        spin = _real_time()
        while not ((not sync or epos.cycle_done()) and ati.cycle_done()):
            left = deadline - monotonic()
            if left <= 0.0:
                return
            try:
                msg = bus.recv(0.0 if spin else left)
                if msg is None and spin:
                    continue
            except Exception as exc:
                epos.receive_failed(exc)
                return
            if msg is None:
                return
            self._dispatch(msg, monotonic())

    def sensor_readings(self, n: int, timeout: float = 0.5) -> list[AtiReading | None]:
        """``n`` strain-gauge readings without SYNC (the bias at start-up), each within
        ``timeout`` [s]."""
        out = []
        for _ in range(n):
            self.exchange(time.monotonic() + timeout, sync=False)
            out.append(self.ati.reading())
        return out
