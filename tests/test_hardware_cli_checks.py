"""What ``wristsim rig trial|optimize|check`` refuse before the bus opens, and what they say.

A refused command prints one ``error:`` line and exits with status 2 before anything runs or
is written. "Before the bus opens" is shown with ``--interface socketcan`` on a channel that
does not exist: had the check let the command through, opening the bus would have failed
with exit status 1. The rest run on the emulated rig (python-can's virtual bus).
"""

from __future__ import annotations

import argparse
import json
import os
import stat

import pytest

import hardware.cli
from hardware.cli import DEFAULT_TRIAL_LOG, EXIT_STOPPED, register
from wristsim.cli.common import seed_int
from wristsim.cli.main import main

FAST = ["--set", "task.timeout=0.4", "--set", "hardware.heartbeat_consumer_ms=500"]
VIRTUAL = ["--interface", "virtual", "--auto", *FAST]
#: a bus that cannot be opened here: a command that got past its checks exits with 1
NO_BUS = ["--interface", "socketcan", "--channel", "nosuchcan0", "--auto", *FAST]
TRIAL = ["rig", "trial", "--gains", "0.5", "1.0"]


def _refused(capsys, args: list[str], message: str) -> None:
    code = main(args)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (args, err)
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], lines
    assert out == ""


def _files(root) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def test_trial_refuses_a_log_it_cannot_write_before_the_bus_opens(tmp_path, capsys,
                                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    (tmp_path / "folder.csv").mkdir()
    before = _files(tmp_path)
    cases = [
        (str(tmp_path), "is a folder"),
        (str(tmp_path / "folder.csv"), "is a folder"),
        (str(tmp_path / "a-file" / "x.csv"), "exists and is not a folder"),
        ("/proc/x.csv", "cannot create a file in the folder /proc"),
        (str(tmp_path / "x.txt"), "expected a file ending in .csv"),
    ]
    if os.geteuid() != 0:                   # root writes in any folder
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        before = _files(tmp_path)
        cases.append((str(locked / "x.csv"), "not writable"))
    for log, message in cases:
        _refused(capsys, [*TRIAL, *NO_BUS, "--log", log], message)
    assert _files(tmp_path) == before
    # the same path check lets a writable log through to the bus (which is not there)
    assert main([*TRIAL, *NO_BUS, "--log", str(tmp_path / "ok.csv")]) == 1
    assert "cannot open the CAN bus" in capsys.readouterr().err


def test_faults_that_cannot_happen_are_refused(tmp_path, capsys):
    """A trial is one movement of at most ``task.timeout`` (ticks 0 .. 40 at 100 Hz and 0.4
    s); an optimization at most generations x pop movements."""
    log = tmp_path / "f.csv"
    for at in ("100", "0.41"):
        _refused(capsys, [*TRIAL, *VIRTUAL, "--log", str(log), "--fault", f"drive-fault@{at}"],
                 "would never happen")
    out = tmp_path / "run"
    _refused(capsys, ["rig", "optimize", *VIRTUAL, "--generations", "1", "--pop", "2",
                      "--out", str(out), "--fault", "drive-fault@0.83"], "2 movements")
    assert not log.exists() and not out.exists()
    # the last tick a movement can take is reachable: the fault is injected there
    code = main([*TRIAL, *VIRTUAL, "--log", str(log), "--json", "--fault", "drive-fault@0.4"])
    out_text, err = capsys.readouterr()
    assert code == EXIT_STOPPED, err
    assert json.loads(out_text)["stopped_by"] == "drive-fault"


def test_a_resumed_session_counts_only_the_movements_left(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["rig", "optimize", *VIRTUAL, "--generations", "1", "--pop", "2", "--out", str(out)]
    assert main([*args, "--fault", "drive-fault@0.5"]) == 1         # the second movement
    capsys.readouterr()
    resume = ["rig", "optimize", "--interface", "virtual", "--auto", "--out", str(out),
              "--resume", "1"]
    _refused(capsys, [*resume, "--fault", "drive-fault@0.41"], "1 movement of at most")
    assert main(resume) == 0


def test_every_seed_option_is_a_seed(capsys):
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="command"), {})
    rig = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    commands = next(a for a in rig.choices["rig"]._actions
                    if isinstance(a, argparse._SubParsersAction)).choices
    seeds = [(name, a.dest) for name, p in commands.items() for a in p._actions
             if "seed" in a.dest]
    assert ("trial", "seed") in seeds and ("optimize", "subject_seed") in seeds
    for name, p in commands.items():
        for a in p._actions:
            if "seed" in a.dest:
                assert a.type is seed_int, (name, a.dest)
    for args in ([*TRIAL, "--seed", "-1"], [*TRIAL, "--subject-seed", "-1"],
                 ["rig", "optimize", "--seed", "-1"], ["rig", "optimize", "--subject-seed",
                                                       "-2"]):
        with pytest.raises(SystemExit) as info:
            main([*args, *NO_BUS])
        assert info.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:") and "negative" in err[0]


def test_every_option_has_a_help_line_and_the_exit_statuses_are_documented(capsys):
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers(dest="command"), {})
    rig = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    commands = next(a for a in rig.choices["rig"]._actions
                    if isinstance(a, argparse._SubParsersAction)).choices
    assert set(commands) == {"trial", "optimize", "check"}
    for name, p in commands.items():
        for a in p._actions:
            assert a.help and a.help.strip(), (name, a.option_strings or a.dest)
        assert "exit status" in p.epilog, name
    assert f"{EXIT_STOPPED} the supervisor stopped the movement" in commands["trial"].epilog
    assert "3 (:data:`EXIT_STOPPED`" in hardware.cli.__doc__


def test_a_stopped_trial_exits_3_and_marks_its_penalties(tmp_path, capsys):
    log = tmp_path / "s.csv"
    code = main([*TRIAL, *VIRTUAL, "--log", str(log), "--json",
                 "--fault", "sensor-silence@0.2"])
    out, err = capsys.readouterr()
    assert code == EXIT_STOPPED == 3, err
    row = json.loads(out)
    assert row["stopped_by"] == "sensor-timeout" and row["penalized"] is True
    assert row["T_total"] == 0.4                                 # task.timeout: a penalty
    assert row["T_total_measured"] == pytest.approx(0.2)         # the stop, at the fault
    assert row["tau_rms_measured"] < row["tau_rms"]              # the torque-cap penalty
    assert "# stopped_by: sensor-timeout" in log.read_text()
    code = main([*TRIAL, *VIRTUAL, "--log", str(log), "--fault", "sensor-silence@0.2"])
    out, _ = capsys.readouterr()
    assert code == 3 and "penalties; measured: tau_rms" in out
    # a movement the supervisor let run: status 0; timed out, so its values are penalties too
    code = main([*TRIAL, *VIRTUAL, "--log", str(log), "--json"])
    row = json.loads(capsys.readouterr().out)
    assert code == 0 and row["stopped_by"] is None
    assert row["penalized"] is (not row["completed"])
    assert row["T_total_measured"] == pytest.approx(0.4)


def test_bus_load_above_the_bus_warns_in_check_and_refuses_a_movement(tmp_path, capsys):
    code = main(["rig", "check", "--interface", "virtual", "--bitrate", "12345", "--json",
                 "--set", "hardware.heartbeat_consumer_ms=500"])
    out, err = capsys.readouterr()
    assert code == 0
    warning = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and "538 %" in warning[0] and "12345 bit/s" in warning[0]
    bus = json.loads(out)["bus"]
    assert bus["overloaded"] is True and bus["load"] > 5
    code = main(["rig", "check", "--interface", "virtual", "--json",
                 "--set", "hardware.heartbeat_consumer_ms=500"])
    out, err = capsys.readouterr()
    assert code == 0 and "warning" not in err and json.loads(out)["bus"]["overloaded"] is False
    log = tmp_path / "never.csv"
    fast = ["--set", "control.rate_hz=1000"]
    _refused(capsys, [*TRIAL, *NO_BUS, *fast, "--log", str(log)], "266 % of the bus")
    _refused(capsys, [*TRIAL, *NO_BUS, "--bitrate", "12345", "--log", str(log)], "538 %")
    _refused(capsys, ["rig", "optimize", *NO_BUS, *fast, "--out", str(tmp_path / "run")],
             "250000 bit/s")
    assert _files(tmp_path) == []


def test_trial_without_log_never_overwrites_one(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / DEFAULT_TRIAL_LOG).write_text("an earlier trial\n")
    names = []
    for _ in range(2):
        code = main([*TRIAL, *VIRTUAL, "--json"])
        out, err = capsys.readouterr()
        assert code == 0, err
        names.append(json.loads(out)["log"])
    assert names == ["rig-trial-2.csv", "rig-trial-3.csv"]
    assert (tmp_path / DEFAULT_TRIAL_LOG).read_text() == "an earlier trial\n"
    code = main([*TRIAL, *VIRTUAL])
    out, _ = capsys.readouterr()
    assert code == 0 and out.strip().splitlines()[-1] == "log: rig-trial-4.csv"
    old = os.umask(0o022)
    try:
        main([*TRIAL, *VIRTUAL])
        capsys.readouterr()
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "rig-trial-5.csv").stat().st_mode) == 0o644
