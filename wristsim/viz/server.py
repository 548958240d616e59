"""A Rerun web viewer served on 127.0.0.1 by a supervised child process.

:class:`RerunServer` starts the ``rerun`` CLI shipped in the rerun-sdk wheel as
``rerun --serve-web --bind 127.0.0.1 --port <grpc> --web-viewer-port <web>`` (a gRPC proxy
plus the web viewer: no window, no browser), waits until both ports listen, and stops it
(SIGTERM, then SIGKILL after 5 s) in :meth:`RerunServer.stop`, on garbage collection or at
interpreter exit, whichever comes first. On Linux the child also dies with this process when
that is killed outright (SIGKILL: no exit handler runs): it is started with the parent-death
signal armed (:func:`wristsim.children.set_parent_death_signal`), so that no orphaned viewer
keeps listening on its ports.

The in-process pair ``rerun.serve_grpc()`` + ``rerun.serve_web_viewer()`` is not used: in
rerun-sdk 0.41 ``serve_web_viewer`` binds 0.0.0.0 and cannot be stopped before the process
exits, and ``GrpcServerSink(port=0).uri`` reports port 0 instead of the bound port.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
import os
import socket
import subprocess
import tempfile
import time
import weakref
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Self
from urllib.parse import quote, urlsplit

from wristsim.children import set_parent_death_signal

__all__ = ["GRPC_SCHEMES", "RerunServer", "check_grpc_url", "listening", "rerun_cli"]

_log = logging.getLogger(__name__)

_HOST = "127.0.0.1"
_READY_TIMEOUT_S = 15.0     # [s] for the served viewer to start listening
_STOP_TIMEOUT_S = 5.0       # [s] between SIGTERM and SIGKILL, and after SIGKILL
# the CLI's log lines once it has bound the web port and the gRPC port (rerun-sdk 0.46)
_READY_LINES = (b"Hosting a web-viewer at", b"Listening for gRPC connections on")


def _free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((_HOST, 0))
        return int(s.getsockname()[1])


#: The schemes of a Rerun viewer's gRPC URL (``rerun.GrpcSink``), e.g.
#: ``rerun+http://127.0.0.1:9876/proxy``.
GRPC_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def check_grpc_url(url: str) -> str:
    """A running viewer's gRPC URL as ``rerun.GrpcSink`` takes it, or a ValueError saying
    what is wrong: the scheme one of :data:`GRPC_SCHEMES`, a host, a valid port if one is
    given, and the path ``/proxy``."""
    expected = ("expected rerun+http://HOST:PORT/proxy (or rerun:// or rerun+https://), e.g. "
                "rerun+http://127.0.0.1:9876/proxy")
    try:
        parts = urlsplit(url)
        parts.port                          # noqa: B018 (raises on a bad port)
    except ValueError as exc:
        raise ValueError(f"{url}: {exc}; {expected}") from None
    if parts.scheme not in GRPC_SCHEMES or not parts.hostname or parts.path != "/proxy":
        raise ValueError(f"{url}: {expected}")
    return url


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:``port`` (0.2 s timeout).

    A port of the ephemeral range that nothing listens on can still "accept": the kernel may
    give the probe that very port as its source, and the socket connects to itself (TCP
    simultaneous open). Such a self-connection is not a listener."""
    try:
        with socket.create_connection((_HOST, port), timeout=0.2) as s:
            return s.getsockname() != s.getpeername()
    except OSError:
        return False


def rerun_cli() -> Path:
    """The ``rerun`` binary shipped in the rerun-sdk wheel (package ``rerun_cli``).

    The environment variable ``RERUN_CLI_PATH`` overrides it.

    Raises
    ------
    FileNotFoundError
        When the wheel carries no binary.
    """
    if "RERUN_CLI_PATH" in os.environ:
        return Path(os.environ["RERUN_CLI_PATH"])
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        raise FileNotFoundError("rerun-sdk's rerun_cli package (the rerun binary) is missing")
    exe = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.is_file():
        raise FileNotFoundError(f"no rerun binary at {exe}")
    return exe


def _terminate(proc: subprocess.Popen[bytes], log: IO[bytes]) -> None:
    """Terminate the child (SIGTERM, then SIGKILL), reap it and close its log file."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=_STOP_TIMEOUT_S)
    log.close()


class RerunServer:
    """The Rerun web viewer and gRPC proxy, served on 127.0.0.1 by a child process.

    Parameters
    ----------
    grpc_port, web_port : int
        TCP ports of the gRPC proxy and of the web viewer (0: pick a free one).
    recordings : sequence of Path
        ``.rrd`` files the server loads and serves to every viewer that connects, next to
        what SDKs stream to :attr:`grpc_url`.

    Attributes
    ----------
    grpc_port, web_port : int
        The ports in use.
    grpc_url : str
        Where a ``rerun.GrpcSink`` streams to, ``rerun+http://127.0.0.1:<grpc_port>/proxy``.
    url : str
        The web viewer's address with the gRPC source in its query; open it in a browser.
    process : subprocess.Popen or None
        The child process once started (its ``returncode`` is set once stopped).

    Examples
    --------
    >>> with RerunServer() as server:           # doctest: +SKIP
    ...     rr.set_sinks(rr.GrpcSink(server.grpc_url)); print(server.url)
    """

    def __init__(self, grpc_port: int = 0, web_port: int = 0,
                 recordings: Sequence[str | Path] = ()) -> None:
        self.recordings = [Path(p) for p in recordings]
        missing = [str(p) for p in self.recordings if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"no recording at {', '.join(missing)}")
        self.grpc_port = grpc_port or _free_port()
        self.web_port = web_port or _free_port()
        self.grpc_url = f"rerun+http://{_HOST}:{self.grpc_port}/proxy"
        self.url = f"http://{_HOST}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"
        self.process: subprocess.Popen[bytes] | None = None
        self._finalizer: weakref.finalize | None = None

    @property
    def running(self) -> bool:
        """Whether the child process is alive."""
        return self.process is not None and self.process.poll() is None

    def start(self, timeout_s: float = _READY_TIMEOUT_S) -> Self:
        """Start the child and wait until both ports accept connections.

        Parameters
        ----------
        timeout_s : float
            Seconds to wait for both ports [s].

        Returns
        -------
        RerunServer
            ``self``, serving.

        Raises
        ------
        RuntimeError
            If the child exits or does not listen within ``timeout_s``; the message carries
            the command and the end of its output (e.g. "Address already in use"). The child
            is stopped before raising.
        """
        if self.process is not None:
            raise RuntimeError("RerunServer.start called twice")
        cmd = [str(rerun_cli()), "--serve-web", "--bind", _HOST,
               "--port", str(self.grpc_port), "--web-viewer-port", str(self.web_port),
               *(str(p) for p in self.recordings)]
        log = tempfile.TemporaryFile()
        # the child dies with this process (Linux), even if this one is SIGKILLed
        die = (functools.partial(set_parent_death_signal, os.getpid()) if os.name == "posix"
               else None)
        # its own session: a Ctrl-C in the terminal reaches this process, which stops it
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, preexec_fn=die,
                                start_new_session=os.name == "posix")
        self.process = proc
        deadline = time.monotonic() + timeout_s
        while not self._ready(log):
            if proc.poll() is not None or time.monotonic() > deadline:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(timeout=_STOP_TIMEOUT_S)
                log.seek(0)
                log_text = log.read().decode(errors="replace")[-2000:]
                log.close()
                raise RuntimeError(f"rerun viewer server did not start ({' '.join(cmd)}, "
                                   f"exit code {proc.returncode}):\n{log_text}")
            time.sleep(0.05)
        # stop the child when this object is collected or the interpreter exits
        self._finalizer = weakref.finalize(self, _terminate, proc, log)
        _log.info("Rerun web viewer at %s", self.url)
        return self

    def _ready(self, log: IO[bytes]) -> bool:
        """The child says it bound both ports, and both accept connections.

        Ports alone are not enough: another program may hold one of them (the child then
        binds the other, fails and exits), so the child's own log lines count.
        ``os.pread`` reads the log without moving the offset the child writes at.
        """
        text = os.pread(log.fileno(), 1 << 16, 0)
        return (all(line in text for line in _READY_LINES)
                and listening(self.grpc_port) and listening(self.web_port)
                and self.process is not None and self.process.poll() is None)

    def wait(self, timeout_s: float | None = None) -> int | None:
        """Block until the child exits (or ``timeout_s`` [s] pass); its exit code, or None
        while it runs (and when it was never started)."""
        if self.process is None:
            return None
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        """Stop the child (SIGTERM, SIGKILL after 5 s) and reap it; idempotent."""
        if self._finalizer is not None:
            self._finalizer()               # runs _terminate once
            self._finalizer = None

    def __enter__(self) -> Self:
        return self.start() if self.process is None else self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
