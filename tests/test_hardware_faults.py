"""Every fault kind on the emulated rig: a zero current set value on the bus within two
periods, the reason on the movement, the ledger intact and the run able to continue; with the
emulated devices in this process (``virtual``) and in a child process on a bus between the
two (``unix``)."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest
from conftest import FIRST_READING

from hardware.emulator.faults import FAULT_KINDS, Fault, parse_fault
from hardware.evaluator import MovementAborted
from hardware.optimize import rig_optimize
from hardware.session import RigSession, stop_latency_periods
from optim.ledger import Ledger
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects

HW = {"hardware.heartbeat_consumer_ms": 500}      # see tests/test_hardware_loop.py
#: the emulated rig in this process, and in a child process (hardware.emulator.process)
INTERFACES = ("virtual", "unix")
REASON = {"sensor-silence": "sensor-timeout", "heartbeat-loss": "heartbeat-timeout",
          "drive-fault": "drive-fault", "corrupt-frame": "sensor-corrupt",
          "absurd-torque": "absurd-torque", "encoder-jump": "encoder-jump",
          "rx-exception": "rx-exception"}


def _meta(path):
    meta = {}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("# "):
                break
            key, _, value = line[2:].rstrip("\n").partition(": ")
            meta[key] = value
    return meta


@pytest.mark.parametrize("interface", INTERFACES)
@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_fault_stops_the_motor_within_two_periods_and_the_run_continues(tmp_path, kind,
                                                                        interface):
    assert set(REASON) == set(FAULT_KINDS)
    # The heartbeat watch needs the consumer time (500 ms here) of wall time to see the loss,
    # and the loop runs free (faster than real time, by how much depends on the machine): a
    # hold the subject cannot complete keeps the movement going until the watch stops it
    # (20 s of movement take about 2.5 s here, 4x the 0.7 s the detection needs).
    heartbeat = kind == "heartbeat-loss"
    timeout = 20.0 if heartbeat else 0.5
    cfg = load_config(FIRST_READING, overrides={**HW, "hardware.interface": interface,
                                 "task.timeout": timeout, "optim.pop_size": 2,
                                 "optim.generations": 1,
                                 **({"task.hold_time": 2 * timeout} if heartbeat else {})})
    T = cfg.control.period

    # 1. one movement, checked on the bus: the first zero current set value after which no
    #    current is commanded, counted from the fault's onset SYNC
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, [Fault(kind, 0.2)], realtime=False) as session:
        run = session.movement(0.5, 1.0, tmp_path / "one.csv", meta, subject=subject,
                               rng=[(1, 1, 0)])
        bench = session.bench
        injected = bench.faults.started[kind]       # the session tick the fault began
        cmds = bench.recorder.current_commands(cfg.hardware.epos_node_id)
    res = run.result
    assert res.stopped_by == REASON[kind]
    assert injected == round(0.2 / T)
    # the fault's onset on the bus: its injection; for a lost heartbeat the heartbeat event
    # (the consumer time ran out: the tick that saw it), which comes after the injection
    onset = injected if kind != "heartbeat-loss" else res.stop_tick
    assert res.stop_tick >= injected
    latency = stop_latency_periods(cmds, onset)
    assert latency is not None and latency <= 2
    assert run.stop_latency_periods == latency
    assert all(ma == 0 for tick, ma, _ in cmds if tick > onset + 1)
    m = _meta(tmp_path / "one.csv")
    assert m["stopped_by"] == REASON[kind] and m["source"] == "emulated-rig"

    # 2. in an optimization: the fault hits the second movement of the session
    out = tmp_path / "run"
    at = (round(timeout / T) + 1) * T + 0.2
    with pytest.raises(MovementAborted) as info:
        rig_optimize(out, cfg, faults=[Fault(kind, at)], realtime=False)
    assert info.value.reason == REASON[kind]
    assert (info.value.request.generation, info.value.request.individual) == (1, 1)
    assert _meta(info.value.log)["stopped_by"] == REASON[kind]
    assert info.value.log.name == "run1_g01_i01_stopped1.csv"      # kept beside the re-run
    with sqlite3.connect(out / "ledger.sqlite") as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Ledger(out / "ledger.sqlite") as ledger:
        first = ledger.evaluations(1)
        assert [(r["generation"], r["individual"]) for r in first] == [(1, 0)]
        assert any(REASON[kind] in e for e in ledger.events(1))
    # 3. the next session continues the run; the finished movement is not run again
    rig_optimize(out, resume=1, realtime=False)
    with Ledger(out / "ledger.sqlite") as ledger:
        rows = ledger.evaluations(1)
        assert [(r["generation"], r["individual"]) for r in rows] == [(1, 0), (1, 1)]
        assert rows[0] == first[0]
        assert ledger.run(1)["status"] == "finished"
    assert _meta(out / "logs" / "run1_g01_i01.csv")["stopped_by"] == ""
    assert _meta(out / "logs" / "run1_g01_i01_stopped1.csv")["stopped_by"] == REASON[kind]


def test_fault_option_parsing():
    assert parse_fault("drive-fault@1.5") == Fault("drive-fault", 1.5)
    assert parse_fault("sensor-silence") == Fault("sensor-silence", 0.5)
    for bad in ("nonsense", "drive-fault@x", "drive-fault@-1"):
        with pytest.raises(ValueError):
            parse_fault(bad)
