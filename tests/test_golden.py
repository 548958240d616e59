"""A golden Table I: ``wristsim compare`` for a fixed seed, pinned.

The command (run through :func:`wristsim.cli.main.main`, output folder with missing parents)::

    wristsim compare --subjects 2 --generations 2 --pop 3 --seed 1 --subject-seed 1 --out DIR

must reproduce ``tests/golden/table1_small.csv``: the stages and their counts exactly, the
means and standard deviations to the tolerance derived below. An accidental change of
behaviour (simulator, human model, controller, optimizer, repair, seeding, the table's
pooling) moves them far beyond it and fails.

What this test is, and is not. It is a regression detector: the golden file pins what one
platform computed (its CPU, libm, BLAS and MuJoCo build), and the comparison is exact there
up to the summation order of the table (below). It does not say the values are right: a
result that is wrong but stable passes it, and on another platform the simulation may round
differently from the first tick on and move the table beyond the tolerance with nothing
wrong; there, check the behaviour and regenerate. Two checks here do not depend on the
pinned numbers and fail a wrong result on any platform
(:func:`test_golden_table1_is_physically_plausible`): the constrained runs execute nothing
their criterion rejects, and the optimizers lower the torque below the fixed benchmark.

After a deliberate change of behaviour, regenerate the golden file with one command, from
the repository root, and commit it with the change that explains it::

    .venv/bin/python tests/test_golden.py --regen

Tolerance. Every movement's metrics are a deterministic function of its gains, subject and
seeds: :func:`test_movements_do_not_depend_on_threads_or_batch_order` re-simulates
a sample of the golden run's movements with two MuJoCo threads, in reversed batch order, and
finds them identical to the last bit (measured: zero spread; so were the tables of a run in a
separate process and of one in this process). What is left to floating point is the order in
which the table pools at most ``n = 10`` values into a mean and a standard deviation (numpy's
summation): the mean's
rounding is at most ``n EPS |mean|`` and the standard deviation's (of deviations computed
from that mean) at most ``2 n EPS |mean|`` in absolute terms. The tolerance is
``4 n EPS max|mean|`` of each quantity, ~6e-16 Nm and ~5e-14 s; a change of behaviour that
moves a single movement's torque by one part in 1e12 is caught.
"""

from __future__ import annotations

import contextlib
import csv
import io
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from optim.ledger import LEDGER_NAME, Ledger
from optim.protocol import scatter_seed
from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.sim.movements import run_movements
from wristsim.sim.subjects import Subjects

GOLDEN = Path(__file__).resolve().parent / "golden" / "table1_small.csv"
ARGV = ["compare", "--subjects", "2", "--generations", "2", "--pop", "3", "--seed", "1",
        "--subject-seed", "1"]
EPS = float(np.finfo(float).eps)
COUNTS = ("movements", "non_passive", "unstable")
VALUES = {"tau_rms": ("tau_rms_mean", "tau_rms_sd"), "T_total": ("T_total_mean", "T_total_sd")}


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def run_compare(out: Path) -> int:
    return main([*ARGV, "--out", str(out)])


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory) -> tuple[Path, str]:
    """The golden command, run once: its output folder and what it printed."""
    out = tmp_path_factory.mktemp("golden") / "x" / "y" / "z"    # missing parents
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
        code = run_compare(out)
    assert code == 0
    return out, printed.getvalue()


def test_golden_table1(golden_run):
    out, printed = golden_run
    assert out.is_dir()                              # created with its parents
    got, want = read_table(out / "table1.csv"), read_table(GOLDEN)
    assert list(got[0]) == list(want[0])             # same columns, same order
    assert [r["stage"] for r in got] == [r["stage"] for r in want]
    for g, w in zip(got, want, strict=True):
        for key in COUNTS:
            assert int(g[key]) == int(w[key]), (g["stage"], key)
    n = max(int(w["movements"]) for w in want)
    for keys in VALUES.values():
        scale = max(abs(float(w[keys[0]])) for w in want)
        tol = 4 * n * EPS * scale
        for g, w in zip(got, want, strict=True):
            for key in keys:
                assert abs(float(g[key]) - float(w[key])) <= tol, (
                    g["stage"], key, float(g[key]), float(w[key]), tol)
    # what the command prints is the table it wrote
    md = (out / "table1.md").read_text()
    assert md.strip() in printed


def test_golden_table1_is_physically_plausible(golden_run):
    """Checks of the golden run's own table that a wrong-but-stable result would fail.

    - The constrained stages execute no controller their criterion calls non-passive (the
      repair keeps every evaluated individual inside the boundary): ``non_passive == 0``.
    - The optimizers lower the torque: the last generation's mean ``tau_rms`` of both modes
      lies below the fixed benchmark's. Physically, the subject's interaction torque is set
      by the stiffness and damping the robot renders against the reach, and the fixed
      benchmark ``[B_y, K_y] = [0.5 Nms/rad, 1 Nm/rad]`` is stiffer and more damped than most
      of the log-uniform search box, so a search that minimizes ``tau_rms`` from a random
      first generation ends below it; a table where it does not has lost the objective, the
      gains or the rendering. (The fall from the first to the last generation is not
      asserted: with three individuals and two noisy generations it need not hold.)
    """
    out, _ = golden_run
    rows = {r["stage"]: r for r in read_table(out / "table1.csv")}
    for stage in ("1st gen. constrained", "last gen. constrained"):
        assert int(rows[stage]["non_passive"]) == 0, stage
    bench = float(rows["No optimization"]["tau_rms_mean"])
    for mode in ("unconstrained", "constrained"):
        last = float(rows[f"last gen. {mode}"]["tau_rms_mean"])
        assert last < bench, (mode, last, bench)


def test_movements_do_not_depend_on_threads_or_batch_order(golden_run):
    """The premise of the golden tolerance: movements of the golden run (every fourth, of
    all five stages' runs), simulated again with ``nthread=2`` in reversed batch order, give
    bit-identical metrics."""
    out, _ = golden_run
    cfg = load_config(overrides={"optim.seed": 1})
    with Ledger(out / LEDGER_NAME) as ledger:
        rows, subjects, scatter = [], [], []
        for run_id in range(1, 7):
            info = ledger.run(run_id)["subject"]
            for e in ledger.evaluations(run_id):
                rows.append(e)
                subjects.append(info["parameters"])
                # the default population scatters movement to movement: its seed, as drawn
                scatter.append(scatter_seed(tuple(e["seed"]), info.get("subject_seed", 0),
                                            info.get("index", 0)))
    assert len(rows) == 2 * (cfg.optim.fixed_movements + 2 * 2 * 3)
    rows, subjects, scatter = rows[::-4], subjects[::-4], scatter[::-4]
    batch = Subjects(**{k: [s[k] for s in subjects] for k in Subjects.field_names()})
    res = run_movements(cfg, [e["B"] for e in rows], [e["K"] for e in rows], batch,
                        [tuple(e["seed"]) for e in rows], record=False, nthread=2,
                        scatter_seeds=scatter)
    m = res.metrics
    assert len({e["run_id"] for e in rows}) == 6
    np.testing.assert_array_equal(m.tau_rms, [e["tau_rms"] for e in rows])
    np.testing.assert_array_equal(m.T_total, [e["T_total"] for e in rows])
    np.testing.assert_array_equal(m.unstable, [bool(e["unstable"]) for e in rows])


def regenerate() -> None:
    """Run the golden command and write its table1.csv to tests/golden/."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "compare"
        code = run_compare(out)
        if code != 0:
            raise SystemExit(code)
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "table1.csv", GOLDEN)
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--regen"]:
        raise SystemExit("usage: python tests/test_golden.py --regen")
    regenerate()
