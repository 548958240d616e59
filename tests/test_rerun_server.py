"""The served Rerun web viewer (wristsim.viz.server): a real ``rerun`` child process."""

from __future__ import annotations

import socket
import urllib.request
from urllib.parse import parse_qs, urlsplit

import pytest

from wristsim.viz.server import RerunServer, listening, rerun_cli


def test_serves_on_localhost_and_stops():
    server = RerunServer()
    assert server.process is None and not server.running
    with server:
        assert server.running
        web = urlsplit(server.url)
        assert (web.scheme, web.hostname, web.port) == ("http", "127.0.0.1", server.web_port)
        assert parse_qs(web.query)["url"] == [server.grpc_url]
        assert server.grpc_url == f"rerun+http://127.0.0.1:{server.grpc_port}/proxy"
        assert listening(server.grpc_port) and listening(server.web_port)
        with urllib.request.urlopen(server.url, timeout=10) as resp:     # the viewer's page
            assert resp.status == 200
        with pytest.raises(RuntimeError, match="twice"):
            server.start()
    assert server.process.returncode is not None                        # reaped
    assert not server.running
    assert not listening(server.grpc_port) and not listening(server.web_port)
    server.stop()                                                       # idempotent


@pytest.mark.parametrize("busy_port", ["web_port", "grpc_port"])
def test_reports_a_busy_port(busy_port):
    # another program listens on one port: the child binds the other one, then fails; a
    # check of the two ports alone would take that moment for a running server
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        server = RerunServer(**{busy_port: busy.getsockname()[1]})
        with pytest.raises(RuntimeError, match="Address already in use"):
            server.start()
        assert server.process.returncode is not None    # the child is gone, not orphaned
        other = server.grpc_port if busy_port == "web_port" else server.web_port
        assert not listening(other)


def test_refuses_a_missing_recording(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording"):
        RerunServer(recordings=[tmp_path / "absent.rrd"])


def test_cli_override(monkeypatch, tmp_path):
    assert rerun_cli().is_file()
    monkeypatch.setenv("RERUN_CLI_PATH", str(tmp_path / "rerun"))
    assert rerun_cli() == tmp_path / "rerun"
    with pytest.raises(FileNotFoundError):          # the override names no binary
        RerunServer().start()
