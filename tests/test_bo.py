"""Bayesian optimization (optim.bayes, ``bo``): feasible-only suggestions, a real run in
MuJoCo through the runner and the ledger, and a real SIGKILL that resumes to the same next
suggestion. Needs the ``[bo]`` extra (BoTorch, CPU torch), which CI installs."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from optim.bayes import CANDIDATES, BayesianSearch, make_bo
from optim.evaluator import SimEvaluator
from optim.ledger import Ledger
from optim.optimizers import OPTIMIZERS, factory
from optim.runner import Run, drive, subject_record
from wristsim.config import load_config
from wristsim.passivity import margin
from wristsim.sim.populations import sample_subjects


def _subject(seed: int = 4) -> dict:
    return subject_record(sample_subjects(np.random.default_rng(seed), 1, "healthy"),
                          "healthy", seed, 0)


def test_candidates_are_exactly_the_passive_part_of_a_sobol_set():
    """Every candidate passes the criterion, and none of the Sobol points it rejected is among
    them: the acquisition can only pick gains the boundary accepts."""
    cfg = load_config()
    crit = cfg.passivity.criterion
    alg = BayesianSearch(cfg, crit, seed=7)
    B, K = alg.space.decode(alg.candidates)
    assert np.all(margin(cfg, B, K, crit) >= 0.0)
    assert 0 < len(alg.candidates) < CANDIDATES     # the boundary cuts the box here
    assert np.all((alg.candidates >= alg.space.xl) & (alg.candidates <= alg.space.xu))
    again = BayesianSearch(cfg, crit, seed=7)
    np.testing.assert_array_equal(again.candidates, alg.candidates)   # seeded


def test_bo_is_an_optimizer_of_the_constrained_mode_only():
    assert "bo" in OPTIMIZERS and factory("bo") is make_bo
    with pytest.raises(ValueError, match="constrained"):
        make_bo(load_config(), "unconstrained", "sampled", 0)


def test_a_bo_run_in_mujoco_executes_only_passive_distinct_controllers(tmp_path):
    """Four generations of five real simulated movements through the runner: every executed
    controller is passive (the ledger's own verdict), none repeats, nothing was refused, the
    suggestions after the first generation were timed, and they depart from the first
    (random) draw: the GP has learnt something to act on."""
    cfg = load_config(overrides={"optim.generations": 4, "optim.pop_size": 5})
    with Ledger(tmp_path / "bo") as ledger:
        run = Run.create(ledger, cfg, "constrained", cfg.passivity.criterion, 5, _subject(),
                         factory=make_bo)
        drive([run], SimEvaluator(cfg, keep_traces=False))
        rows = ledger.evaluations(run.run_id)
        alg = run.algorithm
    assert len(rows) == 20
    assert all(r["passive"] and r["margin"] >= 0 for r in rows)
    gains = {(round(r["B"], 12), round(r["K"], 12)) for r in rows}
    assert len(gains) == 20
    assert alg.refused == 0
    assert len(alg.suggest_seconds) == 4 and all(t >= 0 for t in alg.suggest_seconds)
    np.testing.assert_allclose(alg.F, [[r["tau_rms"], r["T_total"]] for r in rows])


_DRIVER = textwrap.dedent("""
    import sys
    import numpy as np
    from optim.bayes import make_bo
    from optim.evaluator import SimEvaluator
    from optim.ledger import Ledger
    from optim.runner import Run, drive, subject_record
    from wristsim.config import load_config
    from wristsim.sim.populations import sample_subjects

    cfg = load_config(overrides={"optim.generations": 4, "optim.pop_size": 5})
    subject = subject_record(sample_subjects(np.random.default_rng(4), 1, "healthy"),
                             "healthy", 4, 0)
    with Ledger(sys.argv[1]) as ledger:
        if ledger.runs():
            run = Run.resume(ledger, 1, factory=make_bo)
        else:
            run = Run.create(ledger, cfg, "constrained", cfg.passivity.criterion, 9, subject,
                             factory=make_bo)
        drive([run], SimEvaluator(cfg, keep_traces=False))
""")


def _rows(path: Path) -> list[tuple]:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT generation, individual, B, K, tau_rms, T_total "
                          "FROM evaluations ORDER BY generation, individual").fetchall()


def _count(path: Path, sql: str) -> int:
    if not path.exists():
        return 0
    try:
        with sqlite3.connect(path) as db:
            return db.execute(sql).fetchone()[0]
    except sqlite3.OperationalError:                 # the schema is not written yet
        return 0


def test_a_sigkilled_bo_run_resumes_to_the_same_suggestions(tmp_path):
    """A real SIGKILL once the run's second generation is checkpointed and its third under
    way; the resumed run (a new process: the GP refitted from the ledger's observations) asks
    for exactly the gains the uninterrupted run asked for, and ends with the same ledger."""
    driver = tmp_path / "driver.py"
    driver.write_text(_DRIVER)
    env = {**os.environ, "PYTHONHASHSEED": "0"}

    def run(folder: Path) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, str(driver), str(folder / "ledger.sqlite")],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)

    ref = tmp_path / "ref"
    ref.mkdir()
    proc = run(ref)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    expected = _rows(ref / "ledger.sqlite")
    assert len(expected) == 20

    killed = tmp_path / "killed"
    killed.mkdir()
    ledger = killed / "ledger.sqlite"
    proc = run(killed)
    deadline = time.monotonic() + 600
    while (proc.poll() is None and time.monotonic() < deadline
           and _count(ledger, "SELECT COUNT(*) FROM evaluations WHERE generation = 3") < 1):
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert _count(ledger, "SELECT COUNT(*) FROM checkpoints") >= 3   # set-up, gen 1, gen 2
    assert len(_rows(ledger)) < 20
    proc = run(killed)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert _rows(ledger) == expected
