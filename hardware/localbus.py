"""A CAN bus between two processes of this host: python-can frames over a Unix-domain socket.

The emulated rig in a child process (:mod:`hardware.emulator.process`) and the master
(:class:`hardware.rig.CanRig`) are the two nodes of this bus, as the drive and the host are
on the rig's wire: every frame one side sends, the other receives, in order, and no side
receives its own. The socket is an ``AF_UNIX`` ``SOCK_SEQPACKET`` pair (connection-oriented,
reliable, one datagram per frame) bound in Linux's abstract namespace, so nothing is written
to the file system and nothing can leave the machine.

A frame on the socket is SocketCAN's ``struct can_frame``, 16 bytes (:data:`FRAME`): the
identifier with the extended, remote and error flags in its top bits, the data length, three
bytes of padding, eight data bytes. The receiver stamps each frame when it reads it
(``time.time()``, as a CAN interface stamps its frames).

When one side closes (or its process dies), the other sees a silent bus, as a node on a wire
whose peer is unplugged does: reads time out, frames sent are lost (:attr:`UnixSocketBus.
peer_closed` says so). The master then misses its replies and the drive its heartbeat, and
each stops on that, as on the rig.

Both sides may send from several threads (the heartbeat producers send from their own): one
``send`` is one datagram, which the kernel delivers whole. Reading is done by one thread at a
time (canopen's notifier thread, or the control loop's own thread while it runs cycles).
"""

from __future__ import annotations

import select
import socket
import struct
import threading
import time

import can

__all__ = ["FRAME", "UnixSocketBus", "listen"]

#: SocketCAN's ``struct can_frame``: can_id (with flags), len, 3 bytes padding, data[8]
FRAME = struct.Struct("=IB3x8s")
_EFF, _RTR, _ERR = 0x80000000, 0x40000000, 0x20000000
_EFF_MASK, _SFF_MASK = 0x1FFFFFFF, 0x7FF


def _address(channel: str) -> str:
    """The abstract-namespace address of a channel name (a leading NUL byte)."""
    return "\0wristsim-can-" + channel


def listen(channel: str) -> socket.socket:
    """Bind and listen on ``channel`` (the side that starts first, the master).

    Parameters
    ----------
    channel : str
        Name of the bus; unique on the host while it is open.

    Returns
    -------
    socket.socket
        The listening socket: :meth:`socket.socket.accept` gives the connection for
        :class:`UnixSocketBus` (``sock=``).
    """
    server = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    server.bind(_address(channel))
    server.listen(1)
    return server


class UnixSocketBus(can.BusABC):
    """One node of a two-node CAN bus over a Unix-domain socket (see the module notes).

    Parameters
    ----------
    channel : str
        The bus's name; the node connects to the side listening on it (:func:`listen`).
    sock : socket.socket, optional
        An accepted connection instead (the listening side).
    connect_timeout : float
        How long to wait for the listening side [s].
    """

    def __init__(self, channel: str = "", sock: socket.socket | None = None,
                 connect_timeout: float = 5.0, **kwargs: object) -> None:
        if sock is None:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            end = time.monotonic() + connect_timeout
            while True:
                try:
                    sock.connect(_address(channel))
                    break
                except (ConnectionRefusedError, FileNotFoundError) as exc:
                    if time.monotonic() > end:
                        sock.close()
                        raise can.CanInitializationError(
                            f"no CAN node listening on the local bus {channel!r}: {exc}"
                        ) from None
                    time.sleep(0.01)
        self._sock = sock
        self._rx = bytearray(FRAME.size)
        self._closed = False
        self._quiet = threading.Event()        # set by shutdown: ends a silent bus's wait
        #: the other node has closed its end: the bus is silent from now on
        self.peer_closed = False
        self.channel = channel
        self.channel_info = f"unix-socket CAN bus {channel!r}"
        super().__init__(channel=channel, **kwargs)

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send one frame (blocking: the peer's socket buffer holds many cycles)."""
        can_id = msg.arbitration_id
        if msg.is_extended_id:
            can_id = (can_id & _EFF_MASK) | _EFF
        else:
            can_id &= _SFF_MASK
        if msg.is_remote_frame:
            can_id |= _RTR
        if msg.is_error_frame:
            can_id |= _ERR
        data = bytes(msg.data[:8]) if msg.data else b""
        frame = FRAME.pack(can_id, len(data) if not msg.is_remote_frame else msg.dlc, data)
        if self.peer_closed:
            return
        try:
            self._sock.send(frame)
        except (BrokenPipeError, ConnectionResetError):
            self.peer_closed = True          # nobody on the bus: the frame is lost
        except OSError as exc:
            raise can.CanOperationError(f"{self.channel_info}: send failed: {exc}") from None

    def _silence(self, timeout: float | None) -> tuple[None, bool]:
        if timeout is None or timeout > 0:
            self._quiet.wait(timeout)
        return None, False

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.peer_closed:
            return self._silence(timeout)
        sock, buf = self._sock, self._rx
        try:
            n = sock.recv_into(buf, FRAME.size, socket.MSG_DONTWAIT)
        except BlockingIOError:
            if timeout is not None and timeout <= 0:
                return None, False
            try:
                ready, _, _ = select.select((sock,), (), (), timeout)
            except (OSError, ValueError) as exc:
                raise can.CanOperationError(f"{self.channel_info}: {exc}") from None
            if not ready:
                return None, False
            try:
                n = sock.recv_into(buf, FRAME.size, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return None, False
            except OSError as exc:
                raise can.CanOperationError(f"{self.channel_info}: {exc}") from None
        except OSError as exc:
            raise can.CanOperationError(f"{self.channel_info}: {exc}") from None
        if n == 0:
            self.peer_closed = True
            return self._silence(timeout)
        can_id, dlc, data = FRAME.unpack(buf)
        extended = bool(can_id & _EFF)
        remote = bool(can_id & _RTR)
        msg = can.Message(timestamp=time.time(),
                          arbitration_id=can_id & (_EFF_MASK if extended else _SFF_MASK),
                          is_extended_id=extended, is_remote_frame=remote,
                          is_error_frame=bool(can_id & _ERR), dlc=dlc,
                          data=None if remote else data[:dlc], channel=self.channel)
        return msg, False

    def shutdown(self) -> None:
        if not self._closed:
            self._closed = True
            self._quiet.set()
            try:
                self._sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._sock.close()
        super().shutdown()
