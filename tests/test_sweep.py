"""Sweeps: the run grid, the ledger and Parquet file, kills of the driver and of workers.

Real parts throughout: the real simulator on worker processes (a local process pool and a
Dask ``LocalCluster``), real SIGKILLs, the real SQLite ledger and Parquet file. The sweeps
are tiny (4 subjects, 2 generations x 2 individuals, 2 benchmark movements, a 0.3 s hold in
each target instead of 2 s: these tests check durability, not the task) so that the kill
tests stay within a minute or two on a shared 2-core machine.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pyarrow.parquet as pq
import pytest
from conftest import FIRST_READING

from optim.ledger import Ledger
from optim.repair import NoPassivePoint
from optim.scale.parquet import PARQUET_COLUMNS
from optim.scale.report import table_rows, write_report
from optim.scale.spec import SweepError, SweepSpec
from optim.scale.sweep import open_sweep, run_sweep
from wristsim.config import MODES, criterion_matters, load_config
from wristsim.table1 import bootstrap_mean_ci

SPEC_ARGS = ["--subjects", "4", "--generations", "2", "--pop", "2", "--group-runs", "3",
             "--traces", "none", "--set", "optim.fixed_movements=2", "--set", "task.hold_time=0.3"]
SPEC = SweepSpec(subjects=4, generations=2, pop=2, group_runs=3, traces="none")
#: 4 subjects x (2 benchmark + 2 x 2 unconstrained + 2 x 2 constrained) movements
N_MOVEMENTS = 4 * (2 + 4 + 4)


def _cfg():
    return load_config(overrides={"optim.fixed_movements": 2, "task.hold_time": 0.3})


def _rows(path: Path) -> list[tuple]:
    with sqlite3.connect(path) as db:
        return db.execute(
            "SELECT s.population, s.subject, s.seed, s.mode, s.criterion, s.optimizer, "
            "e.generation, e.individual, e.B, e.K, e.tau_rms, e.T_total, e.reason "
            "FROM evaluations e JOIN sweep_runs s ON s.run_id = e.run_id "
            "ORDER BY s.population, s.subject, s.seed, s.mode, s.criterion, s.optimizer, "
            "e.generation, e.individual").fetchall()


def _count(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        with sqlite3.connect(path, timeout=1.0) as db:
            return db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:        # not created yet
        return 0


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, list[tuple]]:
    """The sweep run uninterrupted, in this process."""
    out = tmp_path_factory.mktemp("ref")
    res = run_sweep(out, SPEC, _cfg(), processes=0)
    assert res.movements == N_MOVEMENTS
    return out, _rows(out / "ledger.sqlite")


def test_run_grid_follows_the_spec():
    spec = SweepSpec(subjects=3, populations=("healthy", "impaired"), seeds=2,
                     modes=("fixed", "unconstrained", "constrained", "penalty"),
                     criteria=("paper", "sampled"), optimizers=("nsga2", "random"))
    keys = spec.run_keys(base_seed=7)
    assert len(keys) == len(set(keys))
    per_subject_seed = [k for k in keys if k[:3] == ("healthy", 0, 7)]
    # one benchmark and one unconstrained run; constrained and penalty NSGA-II per criterion;
    # random search only constrained, per criterion
    assert sorted((k[3], k[4], k[5]) for k in per_subject_seed) == sorted([
        ("fixed", "paper", "fixed"), ("unconstrained", "paper", "nsga2"),
        ("constrained", "paper", "nsga2"), ("constrained", "sampled", "nsga2"),
        ("penalty", "paper", "nsga2"), ("penalty", "sampled", "nsga2"),
        ("constrained", "paper", "random"), ("constrained", "sampled", "random")])
    assert len(keys) == 3 * 2 * 2 * 8
    assert {k[2] for k in keys} == {7, 8}
    # subject-major: every population's subject 0 before any subject 1
    first_1 = next(i for i, k in enumerate(keys) if k[1] == 1)
    assert {k[0] for k in keys[:first_1]} == {"healthy", "impaired"}


def test_one_rule_decides_which_modes_run_once_for_every_criterion():
    assert [m for m in MODES if not criterion_matters(m)] == ["fixed", "unconstrained"]
    with pytest.raises(ValueError, match="unknown mode"):
        criterion_matters("sideways")
    spec = SweepSpec(subjects=1, modes=MODES, criteria=("paper", "exact", "sampled"))
    for mode in MODES:
        crits = {k[4] for k in spec.run_keys(1) if k[3] == mode}
        assert crits == ({"paper", "exact", "sampled"} if criterion_matters(mode)
                         else {"paper"}), mode


def test_the_ledger_owns_the_sweep_tables(tmp_path):
    """A new sweep's spec and config are in the ledger's ``sweep_meta`` (created with the
    ledger's schema), its grid in ``sweep_runs``; a box without passive gains is refused
    before the ledger is written."""
    with Ledger(tmp_path / "empty.sqlite") as ledger:
        assert ledger.sweep_meta() == {} and ledger.sweep_runs() == {}
        assert ledger.sweep_evaluation_count() == 0 and ledger.estimate_rows("healthy", 0) == []
    spec = SweepSpec(subjects=1, modes=("fixed", "constrained"), generations=1, pop=2)
    sw = open_sweep(tmp_path, spec, _cfg(), resume=False)
    with sw.ledger as ledger:
        meta = ledger.sweep_meta()
        assert SweepSpec(**meta["spec"]) == spec and meta["config"] == sw.cfg.to_dict()
        assert [tuple(r[k] for k in ("population", "subject", "mode", "optimizer"))
                for r in ledger.sweep_runs().values()] == [("healthy", 0, "fixed", "fixed"),
                                                           ("healthy", 0, "constrained",
                                                            "nsga2")]
        assert [r["status"] for r in ledger.runs()] == ["running", "running"]
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(NoPassivePoint, match="no gains in the box"):
        open_sweep(bad, dataclasses.replace(spec, criteria=("sampled",)),
                   _cfg().with_overrides({"rig.damping": 0.0}), resume=False)
    assert list(bad.iterdir()) == []


@pytest.mark.parametrize("kwargs, message", [
    ({"subjects": 0}, "subjects must be an integer >= 1"),
    ({"populations": ("martians",)}, "unknown population"),
    ({"modes": ("sideways",)}, "unknown mode"),
    ({"criteria": ("vibes",)}, "unknown criterion"),
    ({"optimizers": ("hill-climb",)}, "unknown optimizer"),
    ({"traces": "some"}, "traces must be"),
])
def test_bad_spec_is_refused(kwargs, message):
    with pytest.raises(SweepError, match=message):
        SweepSpec(**kwargs)


def test_cli_bad_input_is_one_error_line_and_writes_nothing(tmp_path, capsys):
    from wristsim.cli.main import main

    out = tmp_path / "none"
    for args, message in ((["--subjects", "2", "--optimizers", "gradient"],
                           "unknown optimizer"),
                          (["--subjects", "2", "--config", str(FIRST_READING), "--set",
                            "rig.damping=0"],
                           "no gains in the box"),
                          (["--resume"], "no ledger.sqlite"),
                          (["--subjects", "2", "--workers", "2", "--processes", "2"],
                           "choose one of")):
        assert main(["sweep", "--out", str(out), *args]) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
        assert not out.exists()


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _listening(procs: list[psutil.Process]) -> set[str]:
    addrs = set()
    for p in procs:
        try:
            for c in p.net_connections(kind="inet"):
                if c.status == psutil.CONN_LISTEN:
                    addrs.add(c.laddr.ip)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return addrs


def _wait_for(path: Path, proc: subprocess.Popen, n: int, timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and _count(path) < n and time.monotonic() < deadline:
        time.sleep(0.05)


def _kill_all(procs: list[psutil.Process]) -> None:
    for p in procs:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass


def test_dask_sweep_resumes_after_sigkill_of_driver_and_of_a_worker(tmp_path, reference):
    """4 subjects on a 2-worker LocalCluster: the driver is SIGKILLed mid-sweep, then a
    worker is SIGKILLed mid-batch of the resumed sweep; the result is the uninterrupted one,
    every movement once, and nothing listens on anything but 127.0.0.1."""
    _, expected = reference
    out = tmp_path / "killed"
    ledger = out / "ledger.sqlite"
    cmd = [sys.executable, "-m", "wristsim", "sweep", "--out", str(out), "--workers", "2"]
    # 1: kill the driver once some (not all) movements are committed
    proc = subprocess.Popen(cmd + SPEC_ARGS, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    seen: list[psutil.Process] = []
    addrs: set[str] = set()
    deadline = time.monotonic() + 240
    while proc.poll() is None and _count(ledger) < 6 and time.monotonic() < deadline:
        kids = _descendants(proc.pid)
        seen += kids
        addrs |= _listening([psutil.Process(proc.pid), *kids])
        time.sleep(0.1)
    assert proc.poll() is None, "the sweep ended before the driver could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _kill_all(seen)                  # the workers of the killed driver's cluster
    n_at_kill = _count(ledger)
    assert 0 < n_at_kill < N_MOVEMENTS
    # 2: resume; SIGKILL one Dask worker process while a batch is on it
    proc = subprocess.Popen([*cmd, "--resume"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _wait_for(ledger, proc, n_at_kill + 4)
    workers = [p for p in _descendants(proc.pid)
               if "spawn_main" in " ".join(p.cmdline()) and p.children() == []]
    addrs |= _listening([psutil.Process(proc.pid), *_descendants(proc.pid)])
    killed_worker = False
    if proc.poll() is None and workers:
        time.sleep(0.3)
        workers[0].kill()
        killed_worker = True
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert killed_worker, "the resumed sweep ended before a worker could be killed"
    assert "sweep done" in stdout and "movements/s" in stdout
    assert _rows(ledger) == expected          # nothing lost, nothing duplicated, same values
    assert addrs and addrs <= {"127.0.0.1"}, addrs
    with sqlite3.connect(ledger) as db:
        assert db.execute("SELECT COUNT(*) FROM events WHERE text='resumed'").fetchone()[0] \
            == 12                              # each of the 12 runs resumed once
    table = pq.read_table(out / "evaluations.parquet")
    assert table.num_rows == N_MOVEMENTS
    assert tuple(table.column_names) == PARQUET_COLUMNS


def test_local_pool_redoes_the_batch_of_a_killed_worker(tmp_path, reference):
    _, expected = reference
    out = tmp_path / "pool"
    ledger = out / "ledger.sqlite"
    proc = subprocess.Popen([sys.executable, "-m", "wristsim", "sweep", "--out", str(out),
                             "--processes", "2", *SPEC_ARGS], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _wait_for(ledger, proc, 4)
    workers = [p for p in _descendants(proc.pid) if "spawn_main" in " ".join(p.cmdline())]
    assert proc.poll() is None and workers, "the sweep ended before a worker could be killed"
    time.sleep(0.3)
    workers[0].kill()
    _stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert _rows(ledger) == expected


def test_parquet_holds_every_ledger_movement(reference):
    out, expected = reference
    t = pq.read_table(out / "evaluations.parquet").to_pylist()
    assert len(t) == len(expected) == N_MOVEMENTS
    got = sorted((r["population"], r["subject"], r["seed"], r["mode"], r["criterion"],
                  r["optimizer"], r["generation"], r["individual"], r["B"], r["K"],
                  r["tau_rms"], r["T_total"], r["reason"]) for r in t)
    assert got == sorted(expected)
    assert {r["mode"] for r in t} == {"fixed", "unconstrained", "constrained"}
    assert all(r["passive"] for r in t if r["mode"] == "constrained")


def test_bootstrap_interval_matches_the_normal_theory():
    """For n normal samples the 95 % interval of the mean is about +-1.96 sd / sqrt(n)."""
    rng = np.random.default_rng(5)
    x = rng.normal(2.0, 0.5, size=400)
    m, lo, hi = bootstrap_mean_ci(x, np.random.default_rng(1), n_boot=4000)
    assert m == pytest.approx(x.mean(), rel=1e-12)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    # the percentile bootstrap's Monte Carlo error with 4000 resamples is a few percent
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1)
    assert lo < m < hi
    again = bootstrap_mean_ci(x, np.random.default_rng(1), n_boot=4000)
    assert again == (m, lo, hi)
    # constant data: a zero-width interval; NaN entries are ignored per column
    m, lo, hi = bootstrap_mean_ci(np.array([[1.0, np.nan], [1.0, 3.0]]),
                                  np.random.default_rng(0), n_boot=100)
    assert m.tolist() == [1.0, 3.0] and lo[0] == hi[0] == 1.0


def test_report_tables_from_the_ledger(tmp_path, reference):
    out, rows = reference
    files = write_report(out, tmp_path, n_boot=200)
    for name in ("table1_ci.md", "rates.md", "fig6_healthy"):
        assert files[name].stat().st_size > 0
    md = files["table1_ci.md"].read_text()
    assert md.count("| healthy |") == 5
    spec_rows = table_rows(SPEC, [
        {**dict(zip(("population", "subject", "seed", "mode", "criterion", "optimizer",
                     "generation", "individual", "B", "K", "tau_rms", "T_total", "reason"),
                    r, strict=True)), "passive": True, "unstable": False} for r in rows],
        np.random.default_rng(0), 200)
    fixed = spec_rows[0]
    assert fixed["stage"] == "No optimization" and fixed["tau_rms_change_pct"] == 0.0
    bench = np.mean([np.mean([r[10] for r in rows if r[3] == "fixed" and r[1] == s])
                     for s in range(4)])
    assert fixed["tau_rms_mean"] == pytest.approx(bench, rel=1e-12)
    for r in spec_rows:
        assert r["tau_rms_lo"] <= r["tau_rms_mean"] <= r["tau_rms_hi"]
        assert r["subjects"] == 4


@pytest.fixture(scope="module")
def traced(tmp_path_factory) -> Path:
    """A sweep that keeps the traces of its stages (2 subjects, 20 stage movements)."""
    out = tmp_path_factory.mktemp("traced")
    spec = SweepSpec(subjects=2, generations=2, pop=2, group_runs=3, traces="stages")
    assert run_sweep(out, spec, _cfg(), processes=0).movements == 2 * (2 + 4 + 4)
    return out


STAGE_LABELS = ["No optimization", "1st gen. unconstrained", "last gen. unconstrained",
                "1st gen. constrained", "last gen. constrained"]


def test_report_figures_show_what_they_plot(traced, tmp_path):
    from matplotlib.collections import PolyCollection

    figs: dict = {}
    files = write_report(traced, tmp_path, n_boot=100, figures=figs)
    assert set(figs) == {"fig5_healthy", "fig6_healthy"}
    assert files["fig5_healthy"].stat().st_size > 10_000
    fig5 = figs["fig5_healthy"]
    assert fig5.get_suptitle() == "healthy: measured torque per stage"
    assert [ax.get_title() for ax in fig5.axes] == STAGE_LABELS
    assert fig5.axes[0].get_ylabel() == "measured torque [Nm]"
    for ax in fig5.axes:
        assert ax.get_xlabel() == "time [s]" and len(ax.lines) == 1
        assert len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 1
        assert [t.get_text() for t in ax.texts] == ["2 subjects, 95 % CI"]
    fig6 = figs["fig6_healthy"]
    assert [ax.get_ylabel() for ax in fig6.axes] == [
        "$B_y$ [Nms/rad]", "$K_y$ [Nm/rad]", r"$\tau_{rms}$ [Nm]", "$T_{total}$ [s]"]
    assert fig6.get_suptitle().startswith("healthy: 2 subjects, mean over subjects")
    for ax in fig6.axes:
        assert ax.get_xlabel() == "generation"
        assert [ln.get_label() for ln in ax.lines] == ["unconstrained", "constrained (client)"]
        assert len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 2
        assert all(list(ln.get_xdata()) == [1, 2] for ln in ax.lines)
    assert "no stored trace" not in files["table1_ci.md"].read_text()


def test_report_counts_and_says_missing_traces(traced, tmp_path):
    """A stage movement whose trace is not in the ledger is counted and named, in the
    figure's panel and under the table; any other failure to read a trace stops the report."""
    from optim.ledger import LedgerError

    src = tmp_path / "src"
    shutil.copytree(traced, src)
    db = sqlite3.connect(src / "ledger.sqlite")
    key = db.execute("SELECT t.run_id, t.generation, t.individual FROM traces t JOIN sweep_runs "
                     "s ON s.run_id = t.run_id WHERE s.mode = 'constrained' AND t.generation = "
                     "2 ORDER BY t.run_id LIMIT 1").fetchone()
    db.execute("DELETE FROM traces WHERE run_id=? AND generation=? AND individual=?", key)
    db.commit()
    figs: dict = {}
    (tmp_path / "rep1").mkdir()
    files = write_report(src, tmp_path / "rep1", n_boot=100, figures=figs)
    notes = {ax.get_title(): [t.get_text() for t in ax.texts] for ax in figs["fig5_healthy"].axes}
    assert notes["last gen. constrained"] == ["2 subjects, 95 % CI; 1 of 4 traces missing"]
    assert all(v == ["2 subjects, 95 % CI"] for k, v in notes.items()
               if k != "last gen. constrained")
    md = files["table1_ci.md"].read_text()
    assert "Fig. 5 (healthy): 1 of 20 stage movements have no stored trace" in md
    # the tables do not depend on the traces
    (tmp_path / "ref").mkdir()
    ref = write_report(traced, tmp_path / "ref", n_boot=100)
    assert files["table1_ci.csv"].read_text() == ref["table1_ci.csv"].read_text()
    # a trace that is there but unreadable is an error, not a missing trace
    db.execute("UPDATE traces SET data = x'00' WHERE run_id=? AND generation=1", key[:1])
    db.commit()
    db.close()
    (tmp_path / "rep2").mkdir()
    with pytest.raises(Exception) as err:
        write_report(src, tmp_path / "rep2", n_boot=100)
    assert not isinstance(err.value, LedgerError)
