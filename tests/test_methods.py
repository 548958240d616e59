"""Optimizers beside NSGA-II, hypervolume, and ``wristsim methods``.

The optimizer tests drive real runs (the runner, the ledger, pymoo/Optuna, the real
passivity criteria) with an evaluator whose objectives are a closed-form function of the
gains, so that what is tested (what the optimizers ask, refuse and resume) is fast and exact;
the command-line test runs the real simulator.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator, Sequence

import numpy as np
import pytest
from conftest import FIRST_READING

from optim.ledger import Ledger
from optim.optimizers import OptunaSearch, PassiveRandomSearch, expand_optimizers, factory
from optim.pareto import hypervolume, hypervolume_curve
from optim.protocol import EvalOutcome, EvalRequest
from optim.runner import Run, drive, subject_record
from optim.scale.methods import UnknownMethod, check_methods, methods_comparison
from wristsim.config import load_config
from wristsim.passivity import margin
from wristsim.sim.populations import sample_subjects

# -- hypervolume against areas worked out by hand -----------------------------------------

def test_hypervolume_of_one_point_is_its_rectangle():
    assert hypervolume([[1.0, 2.0]], [4.0, 5.0]) == pytest.approx(3.0 * 3.0)


def test_hypervolume_of_a_staircase_and_dominated_points():
    F = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]]
    # union of [1,4]x[3,4], [2,4]x[2,4], [3,4]x[1,4]: 3 + 2*2 ... by columns 1*1 + 1*2 + 1*3
    assert hypervolume(F, [4.0, 4.0]) == pytest.approx(1 * 1 + 1 * 2 + 1 * 3)
    # a dominated point, a duplicate, a NaN row and a point outside the box add nothing
    more = [*F, [2.5, 2.5], [2.0, 2.0], [np.nan, 0.0], [5.0, 0.5]]
    assert hypervolume(more, [4.0, 4.0]) == pytest.approx(6.0)
    assert hypervolume([[5.0, 5.0]], [4.0, 4.0]) == 0.0


def test_hypervolume_curve_is_monotone_and_ends_at_the_total():
    rng = np.random.default_rng(3)
    F = rng.random((30, 2))
    c = hypervolume_curve(F, [1.0, 1.0])
    assert np.all(np.diff(c) >= -1e-15)
    assert c[-1] == pytest.approx(hypervolume(F, [1.0, 1.0]))
    # Monte Carlo check of the area (1e5 points: standard error ~ 1.6e-3)
    U = rng.random((100_000, 2))
    dominated = (U[:, None, :] >= F[None, :, :]).all(axis=2).any(axis=1)
    assert c[-1] == pytest.approx(dominated.mean(), abs=6e-3)


# -- optimizers -----------------------------------------------------------------------------

class ClosedFormEvaluator:
    """Objectives from the gains alone: two conflicting bowls in log10 gains (no simulator).

    Records every request it is asked to run.
    """

    def __init__(self) -> None:
        self.asked: list[EvalRequest] = []

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        for q in requests:
            self.asked.append(q)
            b, k = np.log10(q.B), np.log10(q.K)
            yield EvalOutcome(q, float((b + 1.0) ** 2 + 0.1 * k ** 2),
                              float((b + 3.0) ** 2 + (k - 0.5) ** 2), False, "completed", True)


CFG = load_config(FIRST_READING, overrides={"optim.generations": 4, "optim.pop_size": 4})


def _subject() -> dict:
    return subject_record(sample_subjects(np.random.default_rng(1), 1, "healthy"), "healthy", 1,
                          0)


def _rows(ledger: Ledger, run_id: int) -> list[tuple]:
    return [(r["generation"], r["individual"], r["B"], r["K"], r["tau_rms"])
            for r in ledger.evaluations(run_id)]


@pytest.mark.parametrize("optimizer", ["random", "optuna-nsga2", "optuna-tpe"])
def test_constrained_optimizers_never_evaluate_a_non_passive_controller(tmp_path, optimizer):
    ledger = Ledger(tmp_path / "l.sqlite")
    run = Run.create(ledger, CFG, "constrained", "sampled", 3, _subject(), factory(optimizer))
    ev = ClosedFormEvaluator()
    drive([run], ev)
    assert len(ev.asked) == 16 == len(ledger.evaluations(run.run_id))
    m = margin(CFG, [q.B for q in ev.asked], [q.K for q in ev.asked], "sampled")
    assert np.all(m >= 0)
    # the box is about one third non-passive under this criterion: the optimizer did
    # propose there (and refused it) or sampled uniformly around it
    assert run.algorithm.proposals >= 16
    if optimizer.startswith("optuna"):
        trials = run.algorithm.study.trials
        assert len(trials) == run.algorithm.proposals == 16 + run.algorithm.refused
        refused = [t for t in trials if t.constraints["passivity"] > 0]
        assert len(refused) == run.algorithm.refused
        assert all(t.values == [1.0e3, 1.0e3] for t in refused)


def test_random_search_samples_the_passive_region_uniformly():
    alg = PassiveRandomSearch(CFG.with_overrides({"optim.pop_size": 400}), "sampled", 7)
    X = alg.ask().get("X")
    B, K = alg.space.decode(X)
    assert np.all(margin(CFG, B, K, "sampled") >= 0)
    # uniform over the passive region: the share of samples in the lower half of the log K
    # range is that half's share of the passive area (64 x 64 log grid; binomial sd of the
    # 400-sample share ~ 0.025)
    n = 64
    gB, gK = np.meshgrid(np.logspace(np.log10(CFG.optim.B_min), np.log10(CFG.optim.B_max), n),
                         np.logspace(np.log10(CFG.optim.K_min), np.log10(CFG.optim.K_max), n))
    passive = margin(CFG, gB, gK, "sampled") >= 0
    lower_share = passive[: n // 2].sum() / passive.sum()
    mid = np.sqrt(CFG.optim.K_min * CFG.optim.K_max)
    assert np.mean(K < mid) == pytest.approx(lower_share, abs=0.08)
    again = PassiveRandomSearch(CFG.with_overrides({"optim.pop_size": 400}), "sampled", 7)
    assert np.array_equal(again.ask().get("X"), X)


@pytest.mark.parametrize("optimizer", ["optuna-tpe", "optuna-nsga2", "random", "bo"])
def test_resumed_optimizer_asks_what_an_uninterrupted_one_asks(tmp_path, optimizer):
    ref_ledger = Ledger(tmp_path / "ref.sqlite")
    ref = Run.create(ref_ledger, CFG, "constrained", "sampled", 5, _subject(),
                     factory(optimizer))
    drive([ref], ClosedFormEvaluator())
    ledger = Ledger(tmp_path / "cut.sqlite")
    cut = Run.create(ledger, CFG.with_overrides({"optim.generations": 2}), "constrained",
                     "sampled", 5, _subject(), factory(optimizer))
    drive([cut], ClosedFormEvaluator())
    # a fresh Run object from the ledger's checkpoint (the pickled optimizer), then two more
    resumed = Run.resume(ledger, cut.run_id, generations=4, factory=factory(optimizer))
    drive([resumed], ClosedFormEvaluator())
    assert _rows(ledger, cut.run_id) == _rows(ref_ledger, ref.run_id)


def test_optuna_generation_cannot_be_checkpointed_half_told():
    alg = OptunaSearch(CFG, "sampled", 1, "tpe")
    alg.ask()
    import pickle

    with pytest.raises(RuntimeError, match="only after it was told"):
        pickle.dumps(alg)


def test_optimizer_names():
    assert expand_optimizers(["optuna", "nsga2"]) == ("optuna-nsga2", "optuna-tpe", "nsga2")
    with pytest.raises(ValueError, match="unknown optimizer"):
        expand_optimizers(["simplex"])


# -- the command ----------------------------------------------------------------------------

def test_methods_command_json(tmp_path):
    out = tmp_path / "m"
    proc = subprocess.run(
        [sys.executable, "-m", "wristsim", "methods", "--subjects", "2", "--budget", "4",
         "--grid", "3", "--repeats", "2", "--long", "8", "--processes", "0",
         "--out", str(out), "--json",
         "--methods", "nsga2,random,optuna,bo,nsga2-unconstrained",
         "--set", "optim.pop_size=2", "--set", "task.hold_time=0.3"],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    summary = report["summary"]
    assert [s["method"] for s in summary] == ["nsga2", "random", "optuna-nsga2", "optuna-tpe",
                                              "bo", "nsga2-unconstrained"]
    for s in summary:
        assert set(s) >= {"method", "subjects", "runs", "hv_fraction", "reached_90pct_share",
                          "movements_to_90pct_median", "non_passive_executed",
                          "refused_before_simulation", "hv_fraction_max"}
        assert s["subjects"] == 2 and s["runs"] == 2
        assert s["hv_fraction"]["4"]["median"] >= 0
        if s["method"] != "nsga2-unconstrained":
            assert s["non_passive_executed"] == 0
        if s["method"] in ("bo", "random", "nsga2"):
            assert s["refused_before_simulation"] == 0
    ref = report["reference"]
    assert ref["grid_points_kept"] + ref["grid_points_dropped"] == 9
    assert ref["repeats"] == 2 and ref["long_run_movements"] == 8
    rescored = ref["reference_rescored"]                # a second, independent estimate
    assert 0 < rescored["min"] <= rescored["median"] <= rescored["max"]
    assert [(t["first"], t["second"]) for t in report["paired_tests"]] == [("nsga2", "random"),
                                                                          ("nsga2", "bo")]
    for name in ("methods.json", "methods.md", "methods_hv.png", "evaluations.parquet",
                 "long/ledger.sqlite"):
        assert (out / name).stat().st_size > 0
    # every estimate has its repeats, each a fresh movement: not one of the methods' seeds
    from optim.scale.estimates import ESTIMATE_SEED_TAG

    with Ledger(out / "ledger.sqlite", create=False) as ledger:
        rows = ledger.estimate_rows("healthy", 0)
        assert rows and {r["repeat"] for r in rows} == {0, 1, 2, 3}   # 2, 3: the rescoring
        assert {r["repeat"] for r in rows if r["repeat"] >= 2} and all(
            r["B"] in {q["B"] for q in rows if q["repeat"] < 2} for r in rows)
        assert ESTIMATE_SEED_TAG > max(r["generation"] for r in ledger.evaluations())


def test_unknown_methods_are_an_error_and_bo_is_a_method(tmp_path, capsys):
    """An unknown method is one ``error:`` line, exit status 2, nothing written (the command
    and the library alike); ``bo`` is offered and accepted."""
    from optim.scale.cli import METHOD_NAMES
    from optim.scale.methods import METHODS
    from wristsim.cli.main import main

    assert tuple(METHODS) == METHOD_NAMES and "bo" in METHOD_NAMES
    out = tmp_path / "m"
    for methods, message in (("nsga2,simplex", "unknown method(s) simplex"),
                             ("bo,annealing", "unknown method(s) annealing")):
        assert main(["methods", "--out", str(out), "--methods", methods]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
        assert "bo" in lines[0]                                # offered
        assert not out.exists()
    with pytest.raises(UnknownMethod, match="simplex"):
        methods_comparison(CFG, out, ["random", "simplex"], n_subjects=1, budget=4, grid=3,
                           processes=0)
    assert not out.exists()
    assert check_methods(["optuna", "nsga2", "optuna-tpe", "bo"]) == (
        "optuna-nsga2", "optuna-tpe", "nsga2", "bo")


def test_optuna_is_a_dependency_not_an_option():
    import tomllib
    from pathlib import Path

    import optim.optimizers

    project = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())
    deps = project["project"]
    assert any(d.startswith("optuna") for d in deps["dependencies"])
    assert not any(d.startswith("optuna") for extra in deps["optional-dependencies"].values()
                   for d in extra)
    assert "find_spec" not in Path(optim.optimizers.__file__).read_text()


def test_analyse_scores_a_method_by_the_estimates_against_the_reference(tmp_path):
    """``_analyse`` on a real ledger: a run's movements, the estimates of the reference grid and
    of the run's gains (five repeats about a known mean each), against hypervolumes worked
    out here from the means."""
    from optim.scale.methods import _analyse

    def bowls(B, K):
        b, k = np.log10(B), np.log10(K)
        return (b + 1.0) ** 2 + 0.1 * k ** 2, (b + 3.0) ** 2 + (k - 0.5) ** 2

    ledger = Ledger(tmp_path / "l.sqlite")
    run = Run.create(ledger, CFG, "constrained", "sampled", 3, _subject(), factory("random"))
    ledger.add_sweep_run(run.run_id, ("healthy", 0, 3, "constrained", "sampled", "random"))
    drive([run], ClosedFormEvaluator())
    grid = [(10 ** b, 10 ** k) for b in (-2.0, -1.0) for k in (-1.0, 0.0, 0.5)]
    chosen = [(r["B"], r["K"]) for r in ledger.evaluations(run.run_id)[:10]]
    offsets = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) * 0.01        # mean 0: the estimate
    ledger.add_estimates(
        {"population": "healthy", "subject": 0, "B": B, "K": K, "repeat": r,
         "tau_rms": bowls(B, K)[0] + offsets[r], "T_total": bowls(B, K)[1] - offsets[r],
         "completed": True} for B, K in grid + chosen for r in range(5))
    rng = np.random.default_rng(0)
    B, K = (np.array(v) for v in zip(*grid, strict=True))
    summary, curves, facts = _analyse(ledger, ["random", "optuna-tpe"], 10, "sampled", (B, K),
                                      {}, 5, rng, 200)
    G = np.array([bowls(b, k) for b, k in grid])
    point = G.max(axis=0) + 0.05 * (G.max(axis=0) - G.min(axis=0))
    F = np.array([bowls(b, k) for b, k in chosen])
    c = curves["random"][0][0]
    assert c.shape == (10,)
    assert c[-1] == pytest.approx(hypervolume(F, point) / hypervolume(G, point), rel=1e-9)
    assert c[2] == pytest.approx(hypervolume(F[:3], point) / hypervolume(G, point), rel=1e-9)
    s = {x["method"]: x for x in summary}
    assert s["random"]["subjects"] == 1 and s["random"]["non_passive_executed"] == 0
    assert s["random"]["hv_fraction"]["10"]["median"] == pytest.approx(c[-1])
    assert s["optuna-tpe"]["runs"] == 0 and s["optuna-tpe"]["hv_fraction"] == {}
    assert facts["admissible_grid_points_median"] == len(grid)


def test_paired_tests_are_scipys_wilcoxon_with_the_rank_biserial_effect():
    """Per-subject means at the budget: the p-value is scipy's, ``r`` the rank-biserial
    correlation worked out by hand (7 of 8 subjects better, the worse one the smallest
    difference)."""
    from scipy import stats

    from optim.scale.scoring import paired_tests

    d = np.array([0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, -0.01])
    y = np.linspace(0.3, 0.6, 8)
    curves = {"nsga2": {s: [np.array([0.0, y[s] + d[s]])] for s in range(8)},
              "random": {s: [np.array([0.0, y[s]])] for s in range(8)}}
    t, = paired_tests(curves)
    assert (t["first"], t["second"], t["subjects"]) == ("nsga2", "random", 8)
    assert t["wilcoxon_p"] == pytest.approx(stats.wilcoxon(y + d, y).pvalue)
    # ranks of |d|: the -0.01 ranks 1, the others 2..8: W+ = 35, W- = 1
    assert t["rank_biserial"] == pytest.approx((35 - 1) / 36)
    assert t["median_difference"] == pytest.approx(np.median(d))
