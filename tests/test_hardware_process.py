"""The rig loop's own cycle and the emulated rig in another process: the two-node bus over a
Unix-domain socket, the cycle read in the loop's thread (canopen's receive thread stopped),
the child that dies with its parent, the optional real-time scheduling."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import can
import numpy as np
import pytest

from hardware.cia402 import statusword_state
from hardware.localbus import UnixSocketBus, listen
from hardware.loop import run_movement
from hardware.realtime import RealtimeScheduling, probe
from hardware.session import RigSession
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects

HW = {"hardware.heartbeat_consumer_ms": 500}      # see tests/test_hardware_loop.py


def _pair(name: str) -> tuple[UnixSocketBus, UnixSocketBus]:
    server = listen(name)
    try:
        a = UnixSocketBus(channel=name)
        conn, _ = server.accept()
    finally:
        server.close()
    return a, UnixSocketBus(channel=name, sock=conn)


def test_the_local_bus_carries_every_frame_to_the_other_node_only():
    a, b = _pair(f"test-{os.getpid()}-frames")
    try:
        sent = [can.Message(arbitration_id=0x80, data=b"", is_extended_id=False),
                can.Message(arbitration_id=0x181, data=bytes(range(8)), is_extended_id=False),
                can.Message(arbitration_id=0x7F1, data=b"\x01\x02\x03", is_extended_id=False),
                can.Message(arbitration_id=0x1ABCDE0F, data=b"\xff", is_extended_id=True),
                can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1,
                            is_extended_id=False)]
        for m in sent:
            a.send(m)
        got = [b.recv(1.0) for _ in sent]
        for m, g in zip(sent, got, strict=True):
            assert g is not None
            assert (g.arbitration_id, g.is_extended_id, g.is_remote_frame, g.dlc) == (
                m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.dlc)
            assert bytes(g.data) == (b"" if m.is_remote_frame else bytes(m.data))
        assert a.recv(0.0) is None and b.recv(0.0) is None       # nobody hears itself
        b.send(sent[1])
        assert bytes(a.recv(1.0).data) == bytes(range(8))         # and the other way
        # a node whose peer is gone sees a silent bus: no frame, no exception
        b.shutdown()
        assert a.recv(0.05) is None and a.peer_closed
        a.send(sent[0])                                           # lost, as on an empty wire
    finally:
        a.shutdown()
        b.shutdown()


@pytest.mark.parametrize("interface", ("virtual", "unix"))
def test_the_cycles_are_read_in_the_loops_thread_and_sdo_gets_the_receive_thread_back(
        interface):
    """Once the drive is enabled no canopen receive thread runs: each cycle's SYNC goes out
    and its four replies come in through the caller's thread; an SDO call afterwards (the
    angle) starts a receive thread again, and the cycles stop it again."""
    cfg = load_config(overrides={**HW, "hardware.interface": interface})

    def receive_threads() -> int:
        """canopen receive threads running in this process (the in-process emulator's
        included: only the master's may come and go)."""
        return sum(1 for t in threading.enumerate() if t.name.startswith("Notifier")
                   and t.is_alive())

    with RigSession(cfg, realtime=True) as session:
        session.bench.attach(None)
        rig = session.rig
        with_master = receive_threads()                  # start-up: canopen reads the bus
        assert not rig.network.notifier.stopped
        rig.enable()
        assert receive_threads() == with_master - 1      # the cycles own it
        for k in range(5):
            r = rig.read(k, time.monotonic() + 1.0)
            assert r.flags == 0 and r.statusword != 0 and np.isfinite(r.tau)
            rig.command_current(k, 0.0)
        assert receive_threads() == with_master - 1
        assert rig.angle_now() == pytest.approx(0.0, abs=1e-9)   # SDO: a receive thread
        assert receive_threads() == with_master
        r = rig.read(5, time.monotonic() + 1.0)
        assert r.flags == 0 and receive_threads() == with_master - 1
        rig.shut_down()
        frames = session.bench.recorder.snapshot() if interface == "virtual" else None
    if frames is not None:                                # in-process: the SYNCs on the bus
        assert sum(1 for f in frames if f.can_id == 0x80) >= 6


@pytest.mark.parametrize("interface", ("virtual", "unix"))
def test_the_heartbeat_goes_on_between_movements(tmp_path, interface):
    """During the cycles the loop sends this controller's heartbeat itself; once a movement
    is over its periodic task sends it again, so that a pause between movements (the
    operator's) longer than the drive's consumer time does not fault the drive."""
    cfg = load_config(overrides={"hardware.heartbeat_consumer_ms": 200, "task.timeout": 0.2,
                                 "hardware.interface": interface})
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    with RigSession(cfg, realtime=False) as session:
        rig = session.rig
        session.bench.start_movement(subject, [(1, 1, 0)])
        res = run_movement(cfg, rig, 0.3, 0.039, theta0=rig.angle_now(), realtime=False)
        assert res.stopped_by == "" and res.n_ticks > 2
        time.sleep(0.6)                       # 3 x the consumer time, no SDO, no cycle
        r = rig.read(0, time.monotonic() + 1.0)     # the drive checks at this SYNC
        assert statusword_state(r.statusword) != "FAULT"
        assert session.bench.epos.state != "FAULT"
        assert 0x8130 not in rig.epos.emergencies


def test_the_emulated_rig_runs_in_another_process(tmp_path):
    cfg = load_config(overrides={**HW, "hardware.interface": "unix", "task.timeout": 0.3})
    threads_before = {t.ident for t in threading.enumerate()}
    with RigSession(cfg, realtime=False) as session:
        child = session.bench.proc
        assert child.pid != os.getpid() and child.poll() is None
        meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
                "criterion": cfg.passivity.criterion}
        run = session.movement(0.3, 0.039, tmp_path / "m.csv", meta,
                               subject=sample_subjects(np.random.default_rng(1), 1, "healthy"),
                               rng=[(1, 1, 0)])
        assert run.result.stopped_by == ""
        # the emulated drive, over there, counted this process's SYNCs: one per tick
        assert session.bench.session_tick == run.result.n_ticks - 1
        # and no emulator runs here: no virtual bus, one receive thread (the master's)
        new = [t for t in threading.enumerate() if t.ident not in threads_before]
        assert not any("Virtual" in t.name for t in new)
        assert len([t for t in new if t.name.startswith("Notifier")]) <= 1
    assert child.wait(10) == 0                       # it ends with the session


def test_the_emulator_process_dies_with_its_parent():
    """SIGKILL the process that started the emulated rig: its child goes too (the kernel's
    parent-death signal), leaving no process behind on the bus."""
    code = (
        "import sys, time\n"
        "from hardware.emulator.process import EmulatorProcess\n"
        "from wristsim.config import load_config\n"
        "cfg = load_config(overrides={'hardware.interface': 'unix'})\n"
        "bench = EmulatorProcess(cfg)\n"
        "print(bench.proc.pid, flush=True)\n"
        "time.sleep(300)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert _alive(child)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(30)
        end = time.monotonic() + 30            # a bound on the wait, not a measured time
        while _alive(child) and time.monotonic() < end:
            time.sleep(0.05)
        assert not _alive(child)
    finally:
        if parent.poll() is None:
            parent.kill()


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for a reaper does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_realtime_scheduling_is_taken_when_permitted_and_given_back():
    """What :func:`probe` says this process may use is what a movement's block gets; after
    the block the thread is back to its own policy (run in a thread of its own)."""
    may = probe()
    seen = {}

    def block() -> None:
        before = os.sched_getscheduler(0)
        with RealtimeScheduling(10) as rt:
            seen["inside"] = os.sched_getscheduler(0)
            seen["status"] = rt.status
        seen["before"], seen["after"] = before, os.sched_getscheduler(0)

    t = threading.Thread(target=block)
    t.start()
    t.join()
    status = seen["status"]
    assert status.sched_fifo == may.sched_fifo
    assert seen["inside"] == (os.SCHED_FIFO if status.sched_fifo else seen["before"])
    assert status.priority == (10 if status.sched_fifo else 0)
    assert bool(status.detail) == (not status.sched_fifo or not status.memory_locked)
    assert seen["after"] == seen["before"]
    with RealtimeScheduling(None) as rt:               # not asked for: nothing changes
        assert not rt.status.sched_fifo and os.sched_getscheduler(0) == seen["before"]
    with pytest.raises(ValueError):
        RealtimeScheduling(100)


def test_a_movement_takes_the_real_time_scheduling_the_process_may_use(tmp_path):
    """``rt_priority``: the loop's thread, and on ``unix`` the emulator's process, run under
    SCHED_FIFO when permitted (here the loop then polls for the replies); the log says what
    the loop got, and the movement is the same movement."""
    may = probe()
    cfg = load_config(overrides={**HW, "hardware.interface": "unix", "task.timeout": 0.3})
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    runs = []
    for prio in (None, 10):
        # free-running (the replies' deadline is then 1 s): a loaded host cannot make a
        # normally scheduled run miss a real-time deadline and so change the movement
        with RigSession(cfg, realtime=False, rt_priority=prio) as session:
            runs.append(session.movement(0.3, 0.039, tmp_path / f"{prio}.csv", meta,
                                         subject=subject, rng=[(1, 1, 0)]))
            child = session.bench.scheduling
        got = runs[-1].result.scheduling
        assert got.sched_fifo == (prio is not None and may.sched_fifo)
        assert child.sched_fifo == got.sched_fifo
        assert f"# scheduling: {got.describe()}" in (tmp_path / f"{prio}.csv").read_text()
    normal, fifo = (r.result for r in runs)
    assert normal.stopped_by == fifo.stopped_by == ""
    assert normal.n_ticks == fifo.n_ticks
    np.testing.assert_array_equal(normal.rows["current_cmd"], fifo.rows["current_cmd"])
