"""Bad input to optim's and scale's commands: one ``error:`` line, exit status 2, nothing
written, and no work done first.

In this process through :func:`wristsim.cli.main.main` (an argparse error exits through
``SystemExit(2)``, which :func:`_run` turns into its status), on real folders and real
SQLite files; a second process holds a folder's lock where a test needs one.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optim.ledger import LEDGER_NAME, SCHEMA_VERSION, Ledger, LedgerError
from optim.limits import COMPARE_MAX_SUBJECTS, MAX_BOOTSTRAP, SWEEP_MAX_SUBJECTS
from optim.lock import LOCK_NAME, FolderBusy, FolderLock
from wristsim.cli.main import _parser, main


def _run(capsys, *argv: str) -> tuple[int, list[str]]:
    """``wristsim ARGV`` in this process: (exit status, stderr lines); stdout must be empty."""
    try:
        code = main(list(argv))
    except SystemExit as exc:           # argparse's errors
        code = exc.code
    out, err = capsys.readouterr()
    assert out == ""
    return code, err.strip().splitlines()


def _files(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(path.rglob("*"))}


def _refused(capsys, tmp_path: Path, argv: list[str], message: str) -> None:
    before = _files(tmp_path)
    code, lines = _run(capsys, *argv)
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert message in lines[0], lines[0]
    assert _files(tmp_path) == before                       # nothing written


def _optimize_ledger(folder: Path) -> None:
    """A folder as ``optimize`` leaves it: a ledger with one run and its movements."""
    folder.mkdir()
    with Ledger(folder / LEDGER_NAME) as led:
        run = led.create_run("constrained", "sampled", 1, {"index": 0}, {}, "d", 1, 2)
        for i in range(2):
            led.add_evaluation({"run_id": run, "generation": 1, "individual": i, "B": 0.01,
                                "K": 0.1, "passive": True, "margin": 0.1, "tau_rms": 0.05,
                                "T_total": 5.0, "unstable": False, "reason": "",
                                "completed": True, "seed": (1, 1, i)})


def _foreign(path: Path) -> bytes:
    """Another program's SQLite database (rollback journal, a table of its own)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)")
    db.execute("INSERT INTO notes (text) VALUES ('not yours')")
    db.commit()
    db.close()
    return path.read_bytes()


# -- report ------------------------------------------------------------------------------------

def test_report_of_a_folder_that_is_not_a_sweep(capsys, tmp_path):
    _optimize_ledger(tmp_path / "opt")
    _refused(capsys, tmp_path, ["report", str(tmp_path / "opt")], "is not a sweep folder")
    _refused(capsys, tmp_path, ["report", str(tmp_path / "opt"), "--out",
                                str(tmp_path / "elsewhere")], "is not a sweep folder")
    _refused(capsys, tmp_path, ["report", str(tmp_path / "none")], "no ledger.sqlite")


@pytest.mark.parametrize("value, message", [
    ("0", "--bootstrap must be >= 1"), ("-5", "--bootstrap must be >= 1"),
    (str(MAX_BOOTSTRAP + 1), f"--bootstrap must be <= {MAX_BOOTSTRAP}")])
def test_bootstrap_out_of_range_is_refused_before_any_work(capsys, tmp_path, value, message):
    _optimize_ledger(tmp_path / "opt")
    _refused(capsys, tmp_path, ["report", str(tmp_path / "opt"), "--bootstrap", value],
             message)
    # sweep --report: refused before the sweep, not after it
    t0 = time.monotonic()
    _refused(capsys, tmp_path, ["sweep", "--out", str(tmp_path / "s"), "--subjects", "1",
                                "--report", "--bootstrap", value], message)
    assert time.monotonic() - t0 < 5


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--subjects", "0"], "--subjects must be >= 1"),
    (["sweep", "--seeds", "0"], "--seeds must be >= 1"),
    (["sweep", "--group-runs", "0"], "--group-runs must be >= 1"),
    (["sweep", "--processes", "-1"], "--processes must be >= 0"),
    (["sweep", "--workers", "0"], "--workers must be >= 1"),
    (["methods", "--budget", "0"], "--budget must be >= 1"),
    (["methods", "--grid", "1"], "--grid must be >= 2"),
    (["methods", "--grid", "100000"], "--grid must be <= 200"),
    (["methods", "--population", "martians"], "unknown population"),
    (["optimize", "--resume", "0"], "--resume must be >= 1"),
])
def test_counts_out_of_range(capsys, tmp_path, argv, message):
    _refused(capsys, tmp_path, [*argv, "--out", str(tmp_path / "o")], message)


# -- limits --------------------------------------------------------------------------------------

@pytest.mark.parametrize("command, limit", [("compare", COMPARE_MAX_SUBJECTS),
                                            ("sweep", SWEEP_MAX_SUBJECTS),
                                            ("methods", SWEEP_MAX_SUBJECTS)])
def test_subjects_above_the_limit_are_refused_at_once(capsys, tmp_path, command, limit):
    t0 = time.monotonic()
    _refused(capsys, tmp_path, [command, "--subjects", "1000000000", "--out",
                                str(tmp_path / "o")], f"--subjects must be <= {limit}")
    assert time.monotonic() - t0 < 5                        # no subject drawn
    help_text = _help(command)["--subjects"]
    assert f"1 to {limit}" in help_text


# -- Rerun and Dask addresses --------------------------------------------------------------------

@pytest.mark.parametrize("url", ["notaurl", "http://127.0.0.1:9876/proxy",
                                 "rerun+http://127.0.0.1:9876/", "rerun+http://:9876/proxy",
                                 "rerun+http://127.0.0.1:99999/proxy"])
def test_optimize_connect_url_is_checked_first(capsys, tmp_path, url):
    _refused(capsys, tmp_path, ["optimize", "--out", str(tmp_path / "o"), "--connect", url,
                                "--generations", "1", "--pop", "2"], "expected rerun+http://")


@pytest.mark.parametrize("address", ["notaurl", "tcp://127.0.0.1", "tcp://127.0.0.1:99999",
                                     "http://127.0.0.1:8786", "tcp://:8786"])
def test_sweep_scheduler_form_is_checked_first(capsys, tmp_path, address):
    for command in ("sweep", "methods"):
        _refused(capsys, tmp_path, [command, "--out", str(tmp_path / "o"), "--scheduler",
                                    address], "expected tcp://HOST:PORT")


def test_an_unreachable_scheduler_fails_fast_and_leaves_nothing(capsys, tmp_path):
    out = tmp_path / "o"
    for argv in (["sweep", "--subjects", "1"], ["methods", "--subjects", "1"]):
        t0 = time.monotonic()
        _refused(capsys, tmp_path, [*argv, "--out", str(out), "--scheduler",
                                    "tcp://127.0.0.1:1"], "no Dask scheduler reachable")
        assert time.monotonic() - t0 < 10
    assert not out.exists()         # nothing that would block the next plain run


# -- a database that is not a wristsim ledger ----------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["optimize", "--resume", "1"],
    ["optimize", "--resume", "1", "--set", "control.kp=0.02", "--force"],
    ["optimize", "--generations", "1", "--pop", "2"],
    ["compare", "--subjects", "1", "--generations", "1", "--pop", "2"],
    ["sweep", "--resume"],
])
def test_another_programs_database_is_refused_untouched(capsys, tmp_path, argv):
    out = tmp_path / "theirs"
    original = _foreign(out / LEDGER_NAME)
    _refused(capsys, tmp_path, [*argv, "--out", str(out)], "is not a wristsim ledger")
    assert (out / LEDGER_NAME).read_bytes() == original
    assert sorted(p.name for p in out.iterdir()) == [LEDGER_NAME]


def test_readers_refuse_another_programs_database(capsys, tmp_path):
    out = tmp_path / "theirs"
    original = _foreign(out / LEDGER_NAME)
    _refused(capsys, tmp_path, ["report", str(out)], "is not a wristsim ledger")
    _refused(capsys, tmp_path, ["table1-ci", str(out)], "is not a wristsim ledger")
    assert (out / LEDGER_NAME).read_bytes() == original


def test_the_ledger_opens_only_its_own_files(tmp_path):
    foreign = tmp_path / "foreign.sqlite"
    original = _foreign(foreign)
    for create in (True, False):
        with pytest.raises(LedgerError, match="not a wristsim ledger"):
            Ledger(foreign, create=create)
    assert foreign.read_bytes() == original
    text = tmp_path / "notes.sqlite"
    text.write_text("plain text, not a database, long enough to have a header" * 4)
    with pytest.raises(LedgerError, match="not a wristsim ledger"):
        Ledger(text)
    # a newer wristsim's ledger: refused untouched too
    newer = tmp_path / "newer.sqlite"
    Ledger(newer).close()
    with sqlite3.connect(newer) as db:
        db.execute("UPDATE meta SET value=? WHERE key='schema_version'",
                   (str(SCHEMA_VERSION + 1),))
    db.close()
    stamp = newer.read_bytes()
    with pytest.raises(LedgerError, match=f"schema version {SCHEMA_VERSION + 1}"):
        Ledger(newer)
    assert newer.read_bytes() == stamp
    # missing or empty: a new ledger when asked to create one, else refused
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    with pytest.raises(LedgerError, match="no ledger"):
        Ledger(empty, create=False)
    with pytest.raises(LedgerError, match="no ledger"):
        Ledger(tmp_path / "missing.sqlite", create=False)
    assert not (tmp_path / "missing.sqlite").exists() and empty.stat().st_size == 0
    with Ledger(empty) as led:
        assert led.runs() == []
    with Ledger(empty, create=False) as led:
        assert led.runs() == []


# -- seeds ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("command, option", [
    ("optimize", "--seed"), ("optimize", "--subject-seed"), ("compare", "--seed"),
    ("compare", "--subject-seed"), ("sweep", "--subject-seed"), ("methods", "--subject-seed")])
def test_negative_seeds_name_their_option(capsys, tmp_path, command, option):
    _refused(capsys, tmp_path, [command, "--out", str(tmp_path / "o"), option, "-1"],
             f"argument {option}: -1 is negative")
    _refused(capsys, tmp_path, [command, "--out", str(tmp_path / "o"), option, "x"],
             f"argument {option}: 'x' is not an integer")


# -- a folder in use -----------------------------------------------------------------------------

def test_a_folder_locked_by_another_process_is_refused(capsys, tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom optim.lock import FolderLock\n"
         f"with FolderLock({str(out)!r}):\n    print('held', flush=True)\n    time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for argv in (["optimize", "--generations", "1", "--pop", "2"],
                     ["compare", "--subjects", "1"],
                     ["sweep", "--subjects", "1", "--processes", "0"]):
            _refused(capsys, tmp_path, [*argv, "--out", str(out)],
                     f"another wristsim run (pid {holder.pid}) is using this folder")
        with pytest.raises(FolderBusy):
            FolderLock(out).__enter__()
    finally:
        holder.kill()
        holder.wait()
    with FolderLock(out), FolderLock(out):          # free again; re-entrant in one process
        assert (out / LOCK_NAME).exists()
    assert not (out / LOCK_NAME).exists()


# -- help ----------------------------------------------------------------------------------------

COMMANDS = ("optimize", "compare", "table1-ci", "sweep", "report", "methods")


def _help(command: str) -> dict[str, str]:
    """Every option of ``command`` and its help line."""
    parser, _ = _parser()
    sub = next(a for a in parser._actions if hasattr(a, "choices") and a.choices
               and command in a.choices).choices[command]
    return {(a.option_strings or [a.dest])[-1]: a.help for a in sub._actions}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_a_help_line(command):
    missing = [opt for opt, text in _help(command).items() if not text]
    assert not missing, f"{command}: {missing}"


def test_help_states_the_real_defaults_and_names():
    from optim.scale.cli import METHOD_NAMES
    from optim.scale.methods import METHODS

    assert "DIR/run<ID>.rrd" in _help("optimize")["--rrd"]
    assert "Ctrl-C" in _help("optimize")["--serve"]
    assert "DIR/recording.rrd" in _help("compare")["--rrd"]
    assert METHOD_NAMES == tuple(METHODS)
    text = _help("methods")["--methods"]
    assert all(name in text for name in METHODS), text
