"""The emulated rig in a child process, on a CAN bus between the two processes.

``hardware.interface = "unix"`` (``--interface unix``): :class:`EmulatorProcess` starts
``python -m hardware.emulator.process`` as a child, which runs the same
:class:`hardware.emulator.EmulatedRig` (the emulated EPOS and Net CAN, the simulated movement
behind them) on a :class:`hardware.localbus.UnixSocketBus` to the master. The master's
:class:`hardware.rig.CanRig` talks to it over real CANopen frames as to a rig on a wire; the
emulators' work (their Python and the MuJoCo step of each period) runs in the child, on
another core when there is one, and is not counted in the loop's cycle.

Two channels join parent and child, both local to the host: the CAN bus (an abstract-namespace
``AF_UNIX`` ``SOCK_SEQPACKET`` socket the parent listens on) and a control connection
(a socket pair inherited by the child, pickled requests and answers) through which the
parent attaches each simulated movement and asks what the emulator saw (the frames the
master sent, the faults' onsets, the drive's state) -- what a test reads from the in-process
emulator's attributes, under the same names (:attr:`EmulatorProcess.recorder`,
:attr:`EmulatorProcess.faults`, :attr:`EmulatorProcess.epos`).

The child dies with its parent (:func:`wristsim.children.set_parent_death_signal` between
``fork`` and ``exec``, :func:`wristsim.children.watch_parent` in the child), and ends by
itself when the control connection closes.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import os
import socket
import subprocess
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from hardware.emulator.faults import Fault
from hardware.localbus import UnixSocketBus, listen
from wristsim.children import set_parent_death_signal, watch_parent
from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.sim.subjects import Subjects

__all__ = ["EmulatorProcess", "EmulatorProcessError"]

_START_TIMEOUT_S = 60.0          # the child imports the simulator (MuJoCo) before it answers
_REPLY_TIMEOUT_S = 30.0
_channels = itertools.count()


class EmulatorProcessError(OSError):
    """The emulator's child process did not start, or stopped answering."""


class _Recorder:
    """The child's :class:`hardware.emulator.FrameRecorder`, asked over the control link."""

    def __init__(self, owner: EmulatorProcess) -> None:
        self._owner = owner

    def snapshot(self) -> list:
        return self._owner._ask("frames")

    def current_commands(self, node_id: int) -> list[tuple[int, int, int]]:
        return self._owner._ask("current_commands", node_id)


class _Faults:
    """The child's fault schedule: ``started`` (kind -> session tick of its onset)."""

    def __init__(self, owner: EmulatorProcess) -> None:
        self._owner = owner

    @property
    def started(self) -> dict[str, int]:
        return self._owner._ask("fault_onsets")


class _Epos:
    """The child's emulated drive: its CiA 402 ``state``."""

    def __init__(self, owner: EmulatorProcess) -> None:
        self._owner = owner

    @property
    def state(self) -> str:
        return self._owner._ask("drive_state")


class EmulatorProcess:
    """The emulated rig in a child process (see the module notes).

    Parameters
    ----------
    cfg : Config
        As for :class:`hardware.emulator.EmulatedRig` (``hardware.interface`` is ``unix``).
    faults : sequence of Fault
        Faults the child injects.
    rt_priority : int, optional
        Run the child (its bus's receive thread: the devices' answers) under ``SCHED_FIFO``
        at this priority with its memory locked, when it may: devices on a wire answer in
        their own time, not when the host's scheduler lets them. None: normal scheduling.

    Attributes
    ----------
    bus : UnixSocketBus
        The master's end of the CAN bus (give it to :class:`hardware.rig.CanRig`).
    recorder, faults, epos
        The child's frame recorder (``snapshot()``, ``current_commands(node_id)``), fault
        schedule (``started``) and drive (``state``), asked over the control connection.
    """

    def __init__(self, cfg: Config, faults: Sequence[Fault] = (),
                 rt_priority: int | None = None) -> None:
        channel = f"{cfg.hardware.channel}-{os.getpid()}-{next(_channels)}"
        server = listen(channel)
        parent_end, child_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self._control = Connection(parent_end.detach())
        self.proc: subprocess.Popen | None = None
        self.bus: UnixSocketBus | None = None
        try:
            fd = child_end.fileno()
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "hardware.emulator.process", "--control-fd", str(fd),
                 "--parent-pid", str(os.getpid())],
                pass_fds=(fd,), stdin=subprocess.DEVNULL,
                preexec_fn=functools.partial(set_parent_death_signal, os.getpid()))
            child_end.close()
            self._control.send((cfg, list(faults), channel, rt_priority))
            server.settimeout(_START_TIMEOUT_S)
            try:
                conn, _ = server.accept()
            except TimeoutError:
                raise EmulatorProcessError("the emulated rig's process did not connect to "
                                           f"the bus within {_START_TIMEOUT_S:g} s") from None
            conn.settimeout(None)
            self.bus = UnixSocketBus(channel=channel, sock=conn)
            #: what the child's scheduling is (:class:`hardware.realtime.RealtimeStatus`)
            self.scheduling = self._wait("ready", _START_TIMEOUT_S)
        except BaseException:
            child_end.close()
            self.close()
            raise
        finally:
            server.close()
        self.recorder, self.faults, self.epos = _Recorder(self), _Faults(self), _Epos(self)

    # -- the control connection ---------------------------------------------------------------
    def _wait(self, what: str, timeout: float) -> Any:
        if not self._control.poll(timeout):
            raise EmulatorProcessError(f"the emulated rig's process did not answer "
                                       f"({what}) within {timeout:g} s")
        try:
            status, value = self._control.recv()
        except (EOFError, OSError):
            raise EmulatorProcessError("the emulated rig's process ended "
                                       f"(exit status {self.proc.poll()})") from None
        if status == "error":
            raise EmulatorProcessError(f"the emulated rig's process failed: {value}")
        return value

    def _ask(self, request: str, *args: Any) -> Any:
        try:
            self._control.send((request, args))
        except OSError:
            raise EmulatorProcessError("the emulated rig's process ended "
                                       f"(exit status {self.proc.poll()})") from None
        return self._wait(request, _REPLY_TIMEOUT_S)

    # -- what the session asks ------------------------------------------------------------------
    @property
    def session_tick(self) -> int:
        """SYNCs the child's drive has counted since it started, less one."""
        return self._ask("session_tick")

    def start_movement(self, subject: Subjects, rng: np.random.Generator | Sequence[SeedLike],
                       gains: tuple[float, float] | None = None) -> int:
        """As :meth:`hardware.emulator.EmulatedRig.start_movement`, in the child (``rng`` is
        sent there: a generator passed in is not advanced in this process)."""
        return self._ask("start_movement", subject, rng, gains)

    def attach(self, sim: None) -> None:
        """Drive no movement (the devices answer from rest); only None can be attached from
        here (a simulated movement is made in the child: :meth:`start_movement`)."""
        if sim is not None:
            raise TypeError("the child makes its own simulated movement: use start_movement")
        self._ask("attach_none")

    def fault_onsets(self) -> dict[str, int]:
        """The session tick each injected fault began (those begun so far)."""
        return self._ask("fault_onsets")

    def close(self) -> None:
        """End the child (it closes its end of the bus) and wait for it."""
        try:
            self._control.send(("close", ()))
        except OSError:
            pass
        if self.proc is not None:
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._control.close()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(control: Connection) -> int:
    """The child: the emulated rig on the bus, answering the parent until it closes."""
    from hardware.emulator import EmulatedRig
    from hardware.realtime import RealtimeScheduling

    cfg, faults, channel, rt_priority = control.recv()
    # before any thread starts: the bus's receive thread inherits the policy
    rt = RealtimeScheduling(rt_priority).__enter__()
    try:
        bench = EmulatedRig(cfg, faults, bus=UnixSocketBus(channel=channel))
    except Exception as exc:
        control.send(("error", f"{type(exc).__name__}: {exc}"))
        return 1
    handlers = {
        "frames": lambda: bench.recorder.snapshot(),
        "current_commands": lambda node_id: bench.recorder.current_commands(node_id),
        "fault_onsets": lambda: bench.fault_onsets(),
        "drive_state": lambda: bench.epos.state,
        "session_tick": lambda: bench.session_tick,
        "start_movement": lambda subject, rng, gains: bench.start_movement(subject, rng, gains),
        "attach_none": lambda: bench.attach(None),
    }
    control.send(("ok", rt.status))
    try:
        while True:
            try:
                request, args = control.recv()
            except (EOFError, OSError):
                break
            if request == "close":
                break
            try:
                control.send(("ok", handlers[request](*args)))
            except Exception as exc:
                control.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        try:
            bench.close()
        except Exception:
            pass
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the child process (started by :class:`EmulatorProcess`)."""
    ap = argparse.ArgumentParser(description="the emulated rig's child process")
    ap.add_argument("--control-fd", type=int, required=True)
    ap.add_argument("--parent-pid", type=int, required=True)
    args = ap.parse_args(argv)
    watch_parent(args.parent_pid)          # the backstop of the parent-death signal
    return _serve(Connection(args.control_fd))


if __name__ == "__main__":
    sys.exit(main())
