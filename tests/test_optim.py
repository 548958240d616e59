"""The optimizer: passive boundaries, determinism, durable resume, the CLI's main jobs."""

from __future__ import annotations

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest
from conftest import FIRST_READING

from optim.evaluator import EvalOutcome, EvalRequest, SimEvaluator
from optim.ledger import LEDGER_NAME, Ledger, LedgerError
from optim.paper.compare import STAGES
from optim.repair import NoPassivePoint
from optim.runner import (
    ConfigMismatch,
    ResumeError,
    Run,
    check_start,
    drive,
    resume_config,
    subject_record,
)
from wristsim.config import Config, load_config
from wristsim.passivity import margin
from wristsim.sim.populations import sample_subjects

SMALL = {"optim.generations": 3, "optim.pop_size": 4}


class AnalyticEvaluator:
    """A deterministic, instant evaluator for properties of the optimizer itself.

    It is not the simulator: it maps gains to smooth, conflicting objectives (low gains lower
    the torque but lengthen the movement) so that NSGA-II has something to optimize, and it
    lets the passivity properties be checked over many seeds in seconds. The same properties
    are checked with the real simulator on fewer seeds below.
    """

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        for r in requests:
            x, y = np.log10(r.B), np.log10(r.K)
            yield EvalOutcome(r, float(1.0 + x + y + 10), float(5.0 + 1.0 / (1.0 + (x + 5)**2)
                                                               + 0.1 * (y + 4)**2),
                              False, "", True)


def _subject(seed: int = 1) -> dict:
    return subject_record(sample_subjects(np.random.default_rng(seed), 1, "healthy"),
                          "healthy", seed, 0)


def _evals(ledger: Ledger, run_id: int) -> list[tuple]:
    return [(r["generation"], r["individual"], r["B"], r["K"], r["tau_rms"], r["T_total"],
             r["reason"]) for r in ledger.evaluations(run_id)]


@pytest.mark.parametrize("repair", ["resample", "project"])
def test_constrained_never_evaluates_a_non_passive_controller(tmp_path, repair):
    cfg = load_config(
        FIRST_READING, overrides={**SMALL, "optim.generations": 6, "optim.repair": repair})
    ledger = Ledger(tmp_path / "ledger.sqlite")
    for criterion in ("paper", "exact", "sampled"):
        runs = [Run.create(ledger, cfg, "constrained", criterion, seed, _subject())
                for seed in range(12)]
        drive(runs, AnalyticEvaluator())
        rows = [e for r in runs for e in ledger.evaluations(r.run_id)]
        assert len(rows) == 12 * 6 * 4
        B, K = (np.array([e[k] for e in rows]) for k in ("B", "K"))
        # recomputed here, not read from the ledger's own verdict
        assert np.all(margin(cfg, B, K, criterion) >= 0), criterion
        assert all(e["passive"] for e in rows)


def test_unconstrained_evaluates_non_passive_controllers_when_the_box_allows(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    o = cfg.optim
    Bg, Kg = np.meshgrid(np.logspace(np.log10(o.B_min), np.log10(o.B_max), 30),
                         np.logspace(np.log10(o.K_min), np.log10(o.K_max), 30))
    frac = np.mean(margin(cfg, Bg, Kg) < 0)
    assert 0.05 < frac < 0.95, "the default box must hold passive and non-passive gains"
    ledger = Ledger(tmp_path / "ledger.sqlite")
    runs = [Run.create(ledger, cfg, "unconstrained", "sampled", s, _subject()) for s in range(8)]
    drive(runs, AnalyticEvaluator())
    rows = [e for r in runs for e in ledger.evaluations(r.run_id)]
    assert any(not e["passive"] for e in rows)


def test_constrained_in_the_simulator_for_both_repairs(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    runs = []
    for repair in ("resample", "project"):
        cfg = load_config(FIRST_READING, overrides={**SMALL, "optim.repair": repair})
        runs += [Run.create(ledger, cfg, "constrained", "sampled", s, _subject(s))
                 for s in (3, 4)]
    drive(runs, SimEvaluator(load_config(FIRST_READING, overrides=SMALL), keep_traces=False))
    rows = [e for r in runs for e in ledger.evaluations(r.run_id)]
    assert len(rows) == 4 * 3 * 4
    cfg = load_config(FIRST_READING)
    B, K = (np.array([e[k] for e in rows]) for k in ("B", "K"))
    assert np.all(margin(cfg, B, K, "sampled") >= 0)
    assert not any(e["unstable"] for e in rows)


def test_same_seed_same_evaluations(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    out = []
    for name in ("a", "b"):
        ledger = Ledger(tmp_path / f"{name}.sqlite")
        run = Run.create(ledger, cfg, "constrained", "sampled", 5, _subject())
        drive([run], SimEvaluator(cfg, keep_traces=False))
        out.append(_evals(ledger, run.run_id))
    assert out[0] == out[1]
    ledger = Ledger(tmp_path / "c.sqlite")
    run = Run.create(ledger, cfg, "constrained", "sampled", 6, _subject())
    drive([run], SimEvaluator(cfg, keep_traces=False))
    assert _evals(ledger, run.run_id) != out[0]


def test_penalty_mode_uses_pymoo_constraints(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    ledger = Ledger(tmp_path / "ledger.sqlite")
    run = Run.create(ledger, cfg, "penalty", "sampled", 2, _subject())
    drive([run], AnalyticEvaluator())
    assert run.problem.n_ieq_constr == 1
    G = run.algorithm.pop.get("G")
    m = margin(cfg, *run.space.decode(run.algorithm.pop.get("X")), "sampled")
    np.testing.assert_array_equal(G[:, 0] <= 0, m >= 0)


def test_resume_refusals(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    ledger = Ledger(tmp_path / "ledger.sqlite")
    run = Run.create(ledger, cfg, "constrained", "sampled", 1, _subject())
    drive([run], AnalyticEvaluator())
    with pytest.raises(LedgerError, match=r"run 99 is not in"):
        Run.resume(ledger, 99)
    other = load_config(FIRST_READING, overrides={**SMALL, "control.kp": 0.03})
    with pytest.raises(ConfigMismatch, match=r"control\.kp"):
        Run.resume(ledger, run.run_id, other)
    forced = Run.resume(ledger, run.run_id, other, force=True)
    assert any("control.kp" in e for e in ledger.events(run.run_id))
    assert forced.finished
    with pytest.raises(ResumeError, match="can only raise"):
        Run.resume(ledger, run.run_id, generations=2)


def test_generations_raised_on_resume_continue_a_finished_run(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    la, lb = Ledger(tmp_path / "a.sqlite"), Ledger(tmp_path / "b.sqlite")
    ra = Run.create(la, cfg, "constrained", "sampled", 7, _subject())
    drive([ra], AnalyticEvaluator())
    assert ra.finished and la.run(ra.run_id)["status"] == "finished"
    drive([Run.resume(la, ra.run_id, generations=5)], AnalyticEvaluator())
    rb = Run.create(lb, load_config(FIRST_READING, overrides={**SMALL, "optim.generations": 5}),
                    "constrained", "sampled", 7, _subject())
    drive([rb], AnalyticEvaluator())
    assert _evals(la, ra.run_id) == _evals(lb, rb.run_id)


def test_box_without_passive_point_is_refused(tmp_path):
    cfg = load_config(FIRST_READING, overrides={**SMALL, "rig.damping": 0.0})
    ledger = Ledger(tmp_path / "ledger.sqlite")
    with pytest.raises(NoPassivePoint, match="no gains in the box"):
        Run.create(ledger, cfg, "constrained", "sampled", 1, _subject())
    assert ledger.runs() == []


def test_the_box_check_is_computed_once_per_physics_box_and_criterion(tmp_path):
    from optim import repair

    cfg = load_config(FIRST_READING, overrides=SMALL)
    repair._passive_fraction.cache_clear()
    with Ledger(tmp_path / "l") as ledger:
        for seed in range(3):       # runs of other seeds and modes: the same box, one grid
            Run.create(ledger, cfg, "constrained", "sampled", seed, _subject())
        check_start(cfg.with_overrides({"optim.mode": "penalty"}), "constrained", "sampled")
    assert repair._passive_fraction.cache_info().misses == 1
    assert 0 < repair.check_box_has_passive(cfg, "sampled") < 1
    repair.check_box_has_passive(cfg, "paper")
    repair.check_box_has_passive(cfg.with_overrides({"rig.damping": 0.5}), "sampled")
    repair.check_box_has_passive(cfg.with_overrides({"optim.K_max": 5.0}), "sampled")
    assert repair._passive_fraction.cache_info().misses == 4


def test_resume_config_is_the_snapshot_then_the_file_then_the_overrides(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    (tmp_path / "c.toml").write_text("[control]\nkp = 0.02\n[optim]\npop_size = 6\n")
    got = resume_config(cfg.to_dict(), tmp_path / "c.toml", {"optim.pop_size": 7})
    assert (got.control.kp, got.optim.pop_size, got.optim.generations) == (0.02, 7, 3)
    old = {k: v for k, v in cfg.to_dict().items() if k != "human"}
    assert resume_config(old) == resume_config(cfg) == cfg


# -- the command line: real processes ----------------------------------------------------

def _wristsim(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wristsim", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("args, message", [
    (["--mode", "sideways"], "invalid choice"),
    (["--criterion", "vibes"], "invalid choice"),
    (["--pop", "0"], "optim.pop_size"),
    (["--generations", "-1"], "optim.generations"),
    (["--config", str(FIRST_READING), "--set", "rig.damping=0"], "no gains in the box"),
    (["--population", "martians"], "unknown population"),
])
def test_bad_input_errors_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    proc = _wristsim("optimize", "--out", str(out), *args)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert not out.exists()


def test_resume_of_unknown_run_is_refused(tmp_path):
    proc = _wristsim("optimize", "--out", str(tmp_path / "none"), "--resume", "3")
    assert proc.returncode == 2 and "no ledger.sqlite" in proc.stderr


def _has_run(path: Path) -> bool:
    if not path.exists():
        return False
    with sqlite3.connect(path) as db:
        try:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] > 0
        except sqlite3.OperationalError:          # killed before the schema was written
            return False


def _n_evaluations(path: Path) -> int:
    if not _has_run(path):
        return 0
    with sqlite3.connect(path) as db:
        return db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]


def _kill_and_resume(out: Path, args: list[str], rng: np.random.Generator,
                     targets: Sequence[int]) -> int:
    """SIGKILL the run repeatedly, resuming each time; return how many kills hit a live run.

    The first kill comes at a random moment of start-up (imports, ledger creation); each
    later one once the ledger holds ``target`` evaluations, plus a random 0-0.4 s so that it
    lands anywhere in the next batch, the checkpoint or the figures.
    """
    cmd = [sys.executable, "-m", "wristsim", "optimize", "--out", str(out), *args]
    ledger = out / "ledger.sqlite"
    kills = 0
    for target in [None, *targets]:
        extra = ["--resume", "1"] if _has_run(ledger) else []
        proc = subprocess.Popen(cmd + extra, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        if target is None:
            time.sleep(rng.uniform(0.5, 3.0))
        else:
            deadline = time.monotonic() + 300
            while (proc.poll() is None and _n_evaluations(ledger) < target
                   and time.monotonic() < deadline):
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 0.4))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
    extra = ["--resume", "1"] if _has_run(ledger) else []
    done = subprocess.run(cmd + extra, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return kills


def _ledger_rows(path: Path) -> list[tuple]:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT generation, individual, B, K, tau_rms, T_total, reason "
                          "FROM evaluations ORDER BY generation, individual").fetchall()


def test_sigkill_at_random_points_resumes_to_the_uninterrupted_result(tmp_path):
    args = ["--generations", "4", "--pop", "4", "--seed", "11"]
    ref = _wristsim("optimize", "--out", str(tmp_path / "ref"), *args)
    assert ref.returncode == 0, ref.stderr
    expected = _ledger_rows(tmp_path / "ref" / "ledger.sqlite")
    assert len(expected) == 16
    rng = np.random.default_rng(2024)
    targets = sorted(rng.choice(np.arange(1, 16), size=3, replace=False))
    out = tmp_path / "killed"
    kills = _kill_and_resume(out, args, rng, targets)
    assert kills >= 2
    got = _ledger_rows(out / "ledger.sqlite")
    assert got == expected
    with sqlite3.connect(out / "ledger.sqlite") as db:
        (n_resumed,) = db.execute("SELECT COUNT(*) FROM events WHERE text='resumed'").fetchone()
    assert n_resumed >= 1


def test_optimize_writes_ledger_figures_and_recording(tmp_path):
    out = tmp_path / "opt"
    proc = _wristsim("optimize", "--out", str(out), "--generations", "2", "--pop", "3")
    assert proc.returncode == 0, proc.stderr
    for name in ("ledger.sqlite", "run1.rrd", "run1_fig6.png", "run1_fig5.png"):
        assert (out / name).stat().st_size > 0, name
    lines = [ln for ln in proc.stderr.splitlines() if "gen" in ln and "non-passive" in ln]
    assert len(lines) == 2
    assert "| generation | individual |" in proc.stdout


def test_compare_end_to_end_table(tmp_path):
    out = tmp_path / "cmp"
    proc = _wristsim("compare", "--out", str(out), "--subjects", "2", "--generations", "2",
                     "--pop", "3")
    assert proc.returncode == 0, proc.stderr
    with (out / "table1.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    stages = [r["stage"] for r in rows]
    assert stages == ["No optimization", "1st gen. unconstrained", "last gen. unconstrained",
                      "1st gen. constrained", "last gen. constrained"]
    cfg = load_config(FIRST_READING)
    movements = {r["stage"]: int(r["movements"]) for r in rows}
    assert movements["No optimization"] == 2 * cfg.optim.fixed_movements
    assert all(movements[s] == 2 * 3 for s in stages[1:])
    for r in rows:
        assert 0 < float(r["tau_rms_mean"]) and 0 < float(r["T_total_mean"])
    constrained = [r for r in rows if "constrained" in r["stage"] and "un" not in r["stage"]]
    assert all(int(r["non_passive"]) == 0 for r in constrained)
    # the counts are the stage's own movements, recounted here from the ledger
    with Ledger(out / LEDGER_NAME) as ledger:
        runs = {m: [r for r in range(1, 7) if ledger.run(r)["mode"] == m]
                for m in ("fixed", "unconstrained", "constrained")}
        for r, st in zip(rows, STAGES, strict=True):
            last = st.generation == "last"
            gen = ledger.run(runs[st.mode][0])["generations"] if last else 1
            evs = [e for run_id in runs[st.mode] for e in ledger.evaluations(run_id, gen)]
            assert int(r["movements"]) == len(evs)
            assert int(r["non_passive"]) == sum(not e["passive"] for e in evs), st.label
            assert int(r["unstable"]) == sum(bool(e["unstable"]) for e in evs), st.label
    md = (out / "table1.md").read_text()
    assert md.count("\n| ") >= 6 and "tau_rms [Nm]" in md
    for name in ("fig5.png", "fig6.png", "recording.rrd", "ledger.sqlite"):
        assert (out / name).stat().st_size > 0


def test_optimize_recording_holds_every_movement_of_the_ledger(tmp_path):
    """The run's .rrd, read back, has one movement row per ledger trace sample, the three
    boundary curves, and every evaluated individual in the Z-width view."""
    from rerun.chunk import RrdReader

    out = tmp_path / "opt"
    proc = _wristsim("optimize", "--out", str(out), "--generations", "2", "--pop", "3")
    assert proc.returncode == 0, proc.stderr
    ledger = Ledger(out / "ledger.sqlite")
    rows = ledger.evaluations(1)
    samples = sum(ledger.trace(1, r["generation"], r["individual"])["t"].size for r in rows)
    n_rows: dict[str, int] = {}
    points_last_gen = []
    for chunk in RrdReader(out / "run1.rrd").stream():
        if chunk.is_static:
            n_rows.setdefault(chunk.entity_path, 0)
            continue
        rb = chunk.to_record_batch()
        n_rows[chunk.entity_path] = n_rows.get(chunk.entity_path, 0) + rb.num_rows
        if chunk.entity_path == "/zwidth/run1/evaluated" and "Points2D:positions" in \
                rb.schema.names:
            for g, pts in zip(rb.column("generation").to_pylist(),
                              rb.column("Points2D:positions").to_pylist(), strict=True):
                points_last_gen.append((g, len(pts)))
    assert n_rows["/movement/run1"] == samples
    for crit in ("paper", "exact", "sampled"):
        assert f"/zwidth/run1/boundary/{crit}" in n_rows
    assert "/objectives/run1/pareto" in n_rows
    assert max(points_last_gen)[1] == len(rows) == 6


def test_cli_resume_applies_changes_to_the_snapshot_and_refuses_them_unless_forced(tmp_path):
    out = tmp_path / "opt"
    assert _wristsim("optimize", "--out", str(out), "--generations", "1", "--pop", "3"
                     ).returncode == 0
    # the snapshot (pop 3) is the base: only the --set key differs
    proc = _wristsim("optimize", "--out", str(out), "--resume", "1", "--set", "control.kp=0.03")
    assert proc.returncode == 2
    assert "control.kp: 0.3998 -> 0.03" in proc.stderr and "pop_size" not in proc.stderr
    proc = _wristsim("optimize", "--out", str(out), "--resume", "1", "--generations", "0")
    assert proc.returncode == 2 and "error:" in proc.stderr
    # the snapshot's task stays: a population's calibrated one is not slipped in on resume
    proc = _wristsim("optimize", "--out", str(out), "--resume", "1", "--population-task")
    assert proc.returncode == 2
    assert "--population-task does not apply to --resume" in proc.stderr
    proc = _wristsim("optimize", "--out", str(out), "--resume", "1", "--set", "control.kp=0.03",
                     "--force", "--generations", "2")
    assert proc.returncode == 0, proc.stderr
    ledger = Ledger(out / "ledger.sqlite")
    events = ledger.events(1)
    assert any("forced resume" in e and "control.kp" in e for e in events)
    assert len(ledger.evaluations(1)) == 6


def test_forced_resume_cannot_change_what_the_run_is(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    ledger = Ledger(tmp_path / "ledger.sqlite")
    run = Run.create(ledger, cfg, "constrained", "exact", 3, _subject())
    assert ledger.run(run.run_id)["config"]["passivity"]["criterion"] == "exact"
    for key, value in (("passivity.criterion", "paper"), ("optim.mode", "unconstrained"),
                       ("optim.seed", 4), ("optim.pop_size", 5)):
        other = Config.from_dict(ledger.run(run.run_id)["config"]).with_overrides({key: value})
        with pytest.raises(ConfigMismatch, match=key.replace(".", r"\.")):
            Run.resume(ledger, run.run_id, other, force=True)


def test_subjects_sharing_a_seed_scatter_independently(tmp_path):
    """Runs of one ``compare`` share the optimizer seed, hence each individual's noise seed
    (common random numbers); the movement-to-movement scatter is keyed by the subject too, so
    two subjects with the same parameters but different identities make different movements
    at the same gains and seed."""
    cfg = load_config(FIRST_READING, overrides={"optim.generations": 1, "optim.pop_size": 2})
    subjects = sample_subjects(np.random.default_rng(4), 1, "paper-2021")
    assert subjects.has_scatter()
    recs = [subject_record(subjects, "paper-2021", 4, 0),
            {**subject_record(subjects, "paper-2021", 4, 0), "index": 1}]
    with Ledger(tmp_path / "l") as ledger:
        runs = [Run.create(ledger, cfg, "fixed", "sampled", 9, rec) for rec in recs]
        reqs = [run.requests() for run in runs]
    a, b = reqs[0][0], reqs[1][0]
    assert a.seed == b.seed and a.scatter_seed != b.scatter_seed
    out = list(SimEvaluator(cfg, keep_traces=False).evaluate([a, b]))
    assert out[0].tau_rms != out[1].tau_rms
    same = list(SimEvaluator(cfg, keep_traces=False).evaluate([a, a]))
    assert same[0].tau_rms == same[1].tau_rms


def test_a_run_stored_before_an_added_config_section_resumes_unforced(tmp_path):
    """A ledger written before ``[human]`` (or ``[hardware]``) existed resumes without
    ``--force`` and without a config-change event: the snapshot gets the sections' shipped
    defaults, which are what ran."""
    import json

    cfg = load_config(FIRST_READING, overrides=SMALL)
    with Ledger(tmp_path / "l") as ledger:
        run = Run.create(ledger, cfg, "constrained", "sampled", 3, _subject())
        old = {k: v for k, v in cfg.to_dict().items() if k not in ("human", "hardware")}
        ledger.db.execute("UPDATE runs SET config=? WHERE id=?", (json.dumps(old), run.run_id))
        ledger.db.commit()
        again = Run.resume(ledger, run.run_id)
        assert again.cfg == cfg
        assert not any("forced resume" in e for e in ledger.events(run.run_id))


# -- the ledger's schema: version 1 files open migrated and resume --------------------------

#: The schema of version 1, verbatim: ``--allow-non-passive`` was an event text, not a column.
V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    mode TEXT NOT NULL, criterion TEXT NOT NULL, seed INTEGER NOT NULL,
    subject TEXT NOT NULL, config TEXT NOT NULL, config_digest TEXT NOT NULL,
    schema_version INTEGER NOT NULL, status TEXT NOT NULL,
    generations INTEGER NOT NULL, pop_size INTEGER NOT NULL, created REAL NOT NULL);
CREATE TABLE evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id), generation INTEGER NOT NULL,
    individual INTEGER NOT NULL, B REAL NOT NULL, K REAL NOT NULL,
    passive INTEGER NOT NULL, margin REAL, tau_rms REAL NOT NULL, T_total REAL NOT NULL,
    unstable INTEGER NOT NULL, reason TEXT NOT NULL, completed INTEGER NOT NULL,
    seed TEXT NOT NULL, created REAL NOT NULL,
    PRIMARY KEY (run_id, generation, individual));
CREATE TABLE traces (
    run_id INTEGER NOT NULL, generation INTEGER NOT NULL, individual INTEGER NOT NULL,
    data BLOB NOT NULL, PRIMARY KEY (run_id, generation, individual));
CREATE TABLE checkpoints (
    run_id INTEGER NOT NULL, generation INTEGER NOT NULL, algorithm BLOB NOT NULL,
    created REAL NOT NULL, PRIMARY KEY (run_id, generation));
CREATE TABLE events (run_id INTEGER NOT NULL, created REAL NOT NULL, text TEXT NOT NULL);
INSERT INTO meta VALUES ('schema_version', '1');
"""
V1_ALLOW = "rig: --allow-non-passive: controllers the criterion calls non-passive may run"


def _v1_copy(src: Path, dst: Path, allow: set[int]) -> Path:
    """A version-1 ledger file ``dst`` holding the runs of ledger ``src`` (allow events for
    the runs in ``allow``, as version 1 wrote them)."""
    with sqlite3.connect(dst) as db:
        db.executescript(V1_SCHEMA)
        db.execute("ATTACH ? AS src", (str(src),))
        db.execute("INSERT INTO runs SELECT id, mode, criterion, seed, subject, config, "
                   "config_digest, 1, status, generations, pop_size, created FROM src.runs")
        for table in ("evaluations", "traces", "checkpoints", "events"):
            db.execute(f"INSERT INTO {table} SELECT * FROM src.{table}")
        db.executemany("INSERT INTO events VALUES (?, 0.0, ?)", [(i, V1_ALLOW) for i in allow])
    return dst


def test_a_version_1_ledger_opens_migrated_and_resumes(tmp_path):
    cfg = load_config(FIRST_READING, overrides=SMALL)
    with Ledger(tmp_path / "ref.sqlite") as ledger:
        ref = Run.create(ledger, cfg, "constrained", "sampled", 3, _subject())
        drive([ref], AnalyticEvaluator())
        expected = _evals(ledger, ref.run_id)
    with Ledger(tmp_path / "cut.sqlite") as ledger:
        for mode in ("constrained", "unconstrained"):
            cut = Run.create(ledger, cfg.with_overrides({"optim.generations": 1}), mode,
                             "sampled", 3, _subject())
            drive([cut], AnalyticEvaluator())
    old = _v1_copy(tmp_path / "cut.sqlite", tmp_path / "v1.sqlite", allow={2})
    with Ledger(old) as ledger:
        runs = ledger.runs()
        assert [(r["id"], r["mode"], r["status"], r["allow_non_passive"]) for r in runs] == [
            (1, "constrained", "finished", False), (2, "unconstrained", "finished", True)]
        assert runs[0]["config"] == ledger.run(1)["config"]
        resumed = Run.resume(ledger, 1, generations=3)
        drive([resumed], AnalyticEvaluator())
        assert _evals(ledger, 1) == expected
    with Ledger(old) as ledger, sqlite3.connect(old) as db:      # opened again: no-op
        assert [r["allow_non_passive"] for r in ledger.runs()] == [False, True]
        assert db.execute("SELECT value FROM meta").fetchall() == [("2",)]
    with sqlite3.connect(old) as db:
        db.execute("UPDATE meta SET value='7'")
    with pytest.raises(LedgerError, match="schema version 7"):
        Ledger(old)


def test_a_version_1_rig_run_resumes_with_its_allow_non_passive(tmp_path):
    """The rig's ``--allow-non-passive`` comes from the run's column, migrated from the
    version-1 event: a run that had it resumes without the flag, one that had not is refused."""
    from hardware.loop import NonPassiveRefused
    from hardware.optimize import rig_optimize

    cfg = load_config(
        FIRST_READING, overrides={"hardware.heartbeat_consumer_ms": 500, "task.timeout": 0.2,
                                 "optim.mode": "unconstrained", "optim.pop_size": 2,
                                 "optim.generations": 1})
    rig_optimize(tmp_path / "new", cfg, allow_non_passive=True, realtime=False)
    for allow in (True, False):
        out = tmp_path / f"v1-{allow}"
        out.mkdir()
        with sqlite3.connect(_v1_copy(tmp_path / "new" / LEDGER_NAME, out / LEDGER_NAME,
                                      allow={1} if allow else set())) as db:
            db.execute("DELETE FROM events WHERE text LIKE 'rig: --allow%' AND created > 0")
        if allow:
            assert rig_optimize(out, resume=1, realtime=False) == 1
        else:
            with pytest.raises(NonPassiveRefused, match="--allow-non-passive"):
                rig_optimize(out, resume=1, realtime=False)
