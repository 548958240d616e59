"""The commands as processes: Ctrl-C, SIGKILL, two runs on one folder, the served viewer.

Real parts only: ``wristsim`` run as a subprocess, real signals (SIGINT, SIGKILL), the real
``rerun`` viewer server and a real local process pool, the real SQLite ledger read back with
``sqlite3``. Children are found with :mod:`psutil` while their parent lives; once it is
SIGKILLed they must be gone (or be zombies waiting for a reaper: dead) within a few seconds.
"""

from __future__ import annotations

import os
import queue
import signal
import sqlite3
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import psutil
import pytest

from optim.lock import LOCK_NAME, FolderLock
from wristsim.viz.server import listening

SMALL_TASK = ["--set", "task.hold_time=0.3"]


def _wristsim(*args: str) -> list[str]:
    return [sys.executable, "-m", "wristsim", *args]


def _count(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        with sqlite3.connect(path, timeout=1.0) as db:
            return db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:            # not created yet
        return 0


def _wait_for_evaluations(path: Path, proc: subprocess.Popen, n: int,
                          timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and _count(path) < n and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    assert _count(path) >= n


class Lines:
    """A child's stderr, line by line, read on a thread (so that waiting can time out)."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def wait_for(self, text: str, timeout: float = 240) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if text in line:
                return line
        pytest.fail(f"no line with {text!r}; got {self.lines[-5:]}")

    def rest(self, timeout: float = 30) -> list[str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
        return self.lines


def _alive(p: psutil.Process) -> bool:
    """Whether any thread of ``p`` still runs. A killed multi-threaded process shows its
    leader as a zombie while its other threads (which may hold its sockets) are still being
    torn down: only a zombie with no thread left in ``/proc/PID/task`` is dead."""
    try:
        if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
            return True
        return len(os.listdir(f"/proc/{p.pid}/task")) > 1
    except (psutil.NoSuchProcess, FileNotFoundError, ProcessLookupError):
        return False


def _wait_dead(procs: list[psutil.Process], timeout: float = 5.0) -> list[psutil.Process]:
    """The processes still alive after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_alive(p) for p in procs):
        time.sleep(0.1)
    return [p for p in procs if _alive(p)]


def _ports(url: str) -> tuple[int, int]:
    web = urlsplit(url)
    grpc = urlsplit(parse_qs(web.query)["url"][0])
    return web.port, grpc.port


# -- Ctrl-C ------------------------------------------------------------------------------------

def test_ctrl_c_is_one_line_exit_130_and_the_run_resumes(tmp_path):
    out = tmp_path / "run"
    ledger = out / "ledger.sqlite"
    proc = subprocess.Popen(_wristsim("optimize", "--out", str(out), "--generations", "5",
                                      "--pop", "3", *SMALL_TASK),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_evaluations(ledger, proc, 4)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    # besides the per-generation progress lines ("[####----] gen ..."): one line
    assert [ln for ln in stderr.strip().splitlines() if not ln.startswith("[")] == [
        "interrupted"]
    assert not (out / LOCK_NAME).exists()                   # the folder's lock released
    with sqlite3.connect(ledger) as db:
        assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        n = db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    assert 4 <= n < 15
    done = subprocess.run(_wristsim("optimize", "--out", str(out), "--resume", "1"),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert _count(ledger) == 15


# -- two runs on one folder --------------------------------------------------------------------

def test_a_second_run_on_a_busy_folder_is_refused_with_one_line(tmp_path):
    out = tmp_path / "busy"
    ledger = out / "ledger.sqlite"
    first = subprocess.Popen(_wristsim("optimize", "--out", str(out), "--generations", "500",
                                       "--pop", "3", *SMALL_TASK),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_evaluations(ledger, first, 1)
        for args in (["optimize", "--out", str(out), "--generations", "1", "--pop", "2"],
                     ["optimize", "--out", str(out), "--resume", "1"],
                     ["compare", "--out", str(out), "--subjects", "1"]):
            second = subprocess.run(_wristsim(*args), capture_output=True, text=True,
                                    timeout=120)
            assert second.returncode == 2, second.stderr
            lines = second.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("error:"), lines
            assert f"another wristsim run (pid {first.pid}) is using this folder" in lines[0]
        assert first.poll() is None                         # the first run goes on
        with sqlite3.connect(ledger) as db:
            assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1
    finally:
        first.kill()
        first.wait()
    # the SIGKILLed run left its lock file, but the kernel released its lock
    assert (out / LOCK_NAME).read_text().strip() == str(first.pid)
    with FolderLock(out):
        assert (out / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert not (out / LOCK_NAME).exists()


# -- children die with their parent ------------------------------------------------------------

def test_sigkill_of_optimize_serve_takes_the_viewer_down(tmp_path):
    proc = subprocess.Popen(_wristsim("optimize", "--out", str(tmp_path / "o"), "--serve",
                                      "--generations", "50", "--pop", "4", *SMALL_TASK),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        url = Lines(proc.stderr).wait_for("Rerun web viewer: ").split(": ", 1)[1]
        web, grpc = _ports(url)
        assert listening(web) and listening(grpc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert any("rerun" in c.name() for c in children), children
    finally:
        proc.kill()
        proc.wait()
    assert _wait_dead(children) == []
    assert not listening(web) and not listening(grpc)


def test_sigkill_of_a_local_pool_sweep_takes_its_workers_down(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.Popen(_wristsim("sweep", "--out", str(out), "--processes", "2",
                                      "--subjects", "8", "--generations", "20", "--pop", "2",
                                      "--traces", "none", "--set", "optim.fixed_movements=2",
                                      *SMALL_TASK),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_evaluations(out / "ledger.sqlite", proc, 2)
        deadline = time.monotonic() + 60
        while True:             # the pool starts its workers as tasks come
            children = psutil.Process(proc.pid).children(recursive=True)
            workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
            if len(workers) == 2 or time.monotonic() > deadline or proc.poll() is not None:
                break
            time.sleep(0.1)
        assert len(workers) == 2 and proc.poll() is None, [c.cmdline() for c in children]
    finally:
        proc.kill()
        proc.wait()
    assert _wait_dead(children) == []


# -- the served viewer outlives a short run ----------------------------------------------------

def test_serve_keeps_serving_after_the_run_until_ctrl_c(tmp_path):
    proc = subprocess.Popen(_wristsim("optimize", "--out", str(tmp_path / "o"), "--serve",
                                      "--generations", "1", "--pop", "2", *SMALL_TASK),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        err = Lines(proc.stderr)
        url = err.wait_for("Rerun web viewer: ").split(": ", 1)[1]
        line = err.wait_for("keeps serving")
        assert url in line and "Ctrl-C" in line
        time.sleep(1.0)                             # the run is over: the viewer still serves
        web, grpc = _ports(url)
        assert listening(web) and listening(grpc)
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200
        server = [c for c in psutil.Process(proc.pid).children(recursive=True)
                  if "rerun" in c.name()]
        assert len(server) == 1
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        assert "stopped" in err.rest()[-1]
        assert "Traceback" not in "\n".join(err.lines)
        assert "wrote" in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert _wait_dead(server) == []
    assert not listening(web) and not listening(grpc)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_die_with_parent_in_a_grandchild(tmp_path):
    """The helper itself: a child arms it in its own child, then is SIGKILLed."""
    script = tmp_path / "parent.py"
    script.write_text(
        "import os, subprocess, sys, functools, time\n"
        "from wristsim.children import set_parent_death_signal\n"
        "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'],\n"
        "                     preexec_fn=functools.partial(set_parent_death_signal,"
        " os.getpid()))\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(120)\n")
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                              text=True, env={**os.environ})
    pid = int(parent.stdout.readline())
    child = psutil.Process(pid)
    assert _alive(child)
    parent.kill()
    parent.wait()
    assert _wait_dead([child]) == []
