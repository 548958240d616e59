"""``wristsim rig trial|optimize|check`` end to end on the emulated rig, the kill/resume of a
rig optimization, and a rig host without MuJoCo or Rerun."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wristsim.cli.main import main

#: short movements (the end-to-end tolerance test in test_hardware_loop runs a full one) and
#: the heartbeat allowance of the other hardware tests (one process, two busy cores)
FAST = ["--set", "task.timeout=0.4", "--set", "hardware.heartbeat_consumer_ms=500"]
#: the emulated rig in this process (python-can's virtual bus) and in a child process
#: (a bus over a Unix-domain socket, hardware.emulator.process)
INTERFACES = ("virtual", "unix")


def _wristsim(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wristsim", *args], capture_output=True,
                          text=True, timeout=timeout)


def _main(capsys, *args: str) -> tuple[int, str, str]:
    """The same command in this process (the entry point's code; no interpreter start)."""
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("interface", INTERFACES)
def test_rig_trial_json_and_fault(tmp_path, capsys, interface):
    log = tmp_path / "trial.csv"
    p = _wristsim("rig", "trial", "--gains", "0.5", "1.0", "--interface", interface, "--auto",
                  "--json", "--log", str(log), *FAST)
    assert p.returncode == 0, p.stderr
    row = json.loads(p.stdout)
    for key in ("tau_rms", "T_total", "unstable", "reason", "stopped_by",
                "stop_latency_periods", "log"):
        assert key in row
    assert row["stopped_by"] is None and row["stop_latency_periods"] is None
    assert row["reason"] == "timeout" and row["T_total"] == 0.4     # the short movement
    lines = log.read_text().splitlines()
    assert lines[0] == "# format: wristsim-movement-log 1"
    header = next(line for line in lines if not line.startswith("#"))
    assert header.split(",")[:5] == ["q [rad]", "qvel [rad/s]", "tau [Nm]", "i [mA]", "dt [ms]"]

    code, out, err = _main(capsys, "rig", "trial", "--gains", "0.5", "1.0", "--interface",
                           interface, "--auto", "--json", "--log", str(log), "--fault",
                           "drive-fault@0.1", *FAST)
    assert code == 3, err                         # the supervisor's stop has its own status
    row = json.loads(out)
    assert row["stopped_by"] == "drive-fault"
    assert 1 <= row["stop_latency_periods"] <= 2
    assert row["unstable"] is True and row["reason"] == "drive-fault"
    assert "# stopped_by: drive-fault" in log.read_text()


def test_rig_commands_refuse_bad_input_with_one_error_line(tmp_path, capsys):
    log = tmp_path / "never.csv"
    cases = [
        (["rig", "trial", "--gains", "1e-4", "1e-3", "--interface", "virtual", "--auto",
          "--log", str(log)], "not passive"),
        (["rig", "trial", "--gains", "0.5", "1", "--fault", "nonsense", "--interface",
          "virtual", "--log", str(log)], "unknown kind"),
        (["rig", "trial", "--gains", "0.5", "1", "--fault", "drive-fault", "--interface",
          "socketcan", "--log", str(log)], "emulated rig"),
        (["rig", "optimize", "--mode", "unconstrained", "--interface", "virtual", "--auto",
          "--out", str(tmp_path / "u")], "--allow-non-passive"),
        (["rig", "optimize", "--out", str(tmp_path / "none"), "--resume", "1"], "no ledger"),
    ]
    for args, message in cases:
        code, _, err = _main(capsys, *args)
        assert code == 2, (args, err)
        err = err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:") and message in err[0], err
    assert not log.exists()
    assert not (tmp_path / "u" / "ledger.sqlite").exists()


@pytest.mark.parametrize("interface", INTERFACES)
def test_rig_check_reports_both_devices_without_motion(capsys, interface):
    code, out, err = _main(capsys, "rig", "check", "--interface", interface, "--json",
                           "--set", "hardware.heartbeat_consumer_ms=500")
    assert code == 0, err
    s = json.loads(out)
    assert s["epos"]["vendor_id"] == 0xFB and s["epos"]["nmt_state"] == "OPERATIONAL"
    assert s["epos"]["cia402_state"] == "SWITCH ON DISABLED"          # never enabled
    assert s["epos"]["continuous_current_ma"] == 5000
    assert s["sensor"]["counts_per_torque"] == 8000 and len(s["sensor"]["bias_counts"]) == 6
    assert s["bus"]["cycles_incomplete"] == 0
    assert 0.2 < s["bus"]["load"] < 0.3                                 # 100 Hz, 250 kbit/s
    from hardware.realtime import probe  # what this process may use, reported

    assert s["realtime"] == probe().as_dict()


@pytest.mark.parametrize("interface", INTERFACES)
def test_a_stopped_rig_optimization_prints_the_resume_hint_with_its_run_id(tmp_path, capsys,
                                                                           interface):
    out = tmp_path / "run"
    args = ["rig", "optimize", "--interface", interface, "--auto", "--generations", "1",
            "--pop", "2", "--out", str(out), *FAST]
    code, _, err = _main(capsys, *args)                      # run 1, finished
    assert code == 0, err
    code, _, err = _main(capsys, *args, "--fault", "drive-fault@0.1")   # run 2, stopped
    assert code == 1
    err = err.strip().splitlines()[-1]
    assert err.startswith("error:") and "stopped by drive-fault" in err
    assert err.endswith(f"Continue with: wristsim rig optimize --out {out} --resume 2"), err
    code, _, err = _main(capsys, "rig", "optimize", "--interface", interface, "--auto",
                         "--out", str(out), "--resume", "2")
    assert code == 0, err
    with sqlite3.connect(out / "ledger.sqlite") as db:
        assert db.execute("SELECT id, status FROM runs ORDER BY id").fetchall() == [
            (1, "finished"), (2, "finished")]


def test_rig_subject_options_are_the_shared_ones():
    import argparse

    from hardware.cli import register

    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="command"), {})
    trial = ap.parse_args(["rig", "trial", "--gains", "1", "1"])
    assert (trial.population, trial.subject_seed, trial.seed) == ("healthy", 1, 0)
    opt = ap.parse_args(["rig", "optimize"])
    assert (opt.population, opt.subject_seed, opt.seed) == ("healthy", 1, None)
    opt = ap.parse_args(["rig", "optimize", "--population", "impaired", "--subject-seed", "3",
                         "--seed", "9", "--config", "c.toml", "--set", "a.b=1"])
    assert (opt.population, opt.subject_seed, opt.seed) == ("impaired", 3, 9)
    assert (opt.config, opt.set) == ("c.toml", ["a.b=1"])


def _n_evaluations(path: Path) -> int:
    if not path.exists():
        return 0
    with sqlite3.connect(path) as db:
        try:
            return db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
        except sqlite3.OperationalError:
            return 0


def _rows(path: Path) -> list[tuple]:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT generation, individual, B, K, tau_rms, T_total, reason, "
                          "created FROM evaluations ORDER BY generation, individual").fetchall()


@pytest.mark.parametrize("interface", INTERFACES)
def test_rig_optimization_killed_mid_run_resumes_without_repeating_a_movement(tmp_path,
                                                                             capsys,
                                                                             interface):
    args = ["rig", "optimize", "--interface", interface, "--auto", "--generations", "2",
            "--pop", "2", "--seed", "5", *FAST]
    # a resumed session takes the run's own config from the ledger (its snapshot)
    resume = ["rig", "optimize", "--interface", interface, "--auto", "--resume", "1"]
    code, _, err = _main(capsys, *args, "--out", str(tmp_path / "ref"))   # uninterrupted
    assert code == 0, err
    expected = [r[:7] for r in _rows(tmp_path / "ref" / "ledger.sqlite")]
    assert len(expected) == 4
    out = tmp_path / "killed"
    ledger = out / "ledger.sqlite"
    rng = np.random.default_rng(7)
    kills = 0
    for target in (1, 3):
        resuming = _n_evaluations(ledger) > 0
        before = _rows(ledger) if resuming else []
        proc = subprocess.Popen([sys.executable, "-m", "wristsim", *(resume if resuming
                                                                      else args),
                                 "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while (proc.poll() is None and _n_evaluations(ledger) < target
               and time.monotonic() < deadline):
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.3))          # anywhere in the next movement
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
        after = _rows(ledger)
        assert after[:len(before)] == before       # finished movements untouched
    logs_before = {p.name: p.stat().st_mtime_ns for p in (out / "logs").glob("*.csv")}
    rows_before = _rows(ledger)
    done = subprocess.run([sys.executable, "-m", "wristsim", *resume, "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert kills >= 1
    final = _rows(ledger)
    assert [r[:7] for r in final] == expected      # as if never interrupted
    assert final[:len(rows_before)] == rows_before  # not one finished movement run again
    for r in rows_before:
        name = f"run1_g{r[0]:02d}_i{r[1]:02d}.csv"
        assert (out / "logs" / name).stat().st_mtime_ns == logs_before[name]
    with sqlite3.connect(ledger) as db:
        assert db.execute("SELECT COUNT(*) FROM events WHERE text='resumed'").fetchone()[0] >= 1


def test_a_rig_host_needs_neither_mujoco_nor_rerun():
    """The loop, drivers, supervisor, evaluator and CLI import with both poisoned."""
    code = (
        "import sys\n"
        "sys.modules['mujoco'] = None\n"
        "sys.modules['rerun'] = None\n"
        "import hardware.loop, hardware.rig, hardware.epos, hardware.ati, hardware.supervisor\n"
        "import hardware.evaluator, hardware.session, hardware.optimize, hardware.cli\n"
        "import hardware.emulator, optim.protocol, optim.runner, optim.ledger\n"
        "import hardware.cycle, hardware.localbus, hardware.realtime, hardware.interfaces\n"
        "import hardware.emulator.process\n"
        "from wristsim.tick import closed_loop\n"
        "print('ok')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "ok"
