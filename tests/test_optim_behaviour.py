"""What the optimizer's modes do to a population, on problems whose answer is known.

The evaluators here are real implementations of :class:`optim.protocol.Evaluator` with
analytic objectives on the gain space (no simulator): the claims are about NSGA-II, the
penalty and the repair, driven through the real runner and ledger. Each claim is tested
over independent seeds with a sign test: under the null hypothesis (the mode makes no
difference) each seed's comparison is won with probability at most 1/2, so the number of
wins is stochastically below Binomial(S, 1/2); the test asks for the smallest number of wins
whose tail probability is below ``ALPHA`` (a false alarm rate of at most ``ALPHA`` per test).
Nothing is tuned: the threshold follows from ``S`` and ``ALPHA``.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest
from conftest import FIRST_READING
from pymoo.core.repair import Repair
from pymoo.indicators.hv import HV
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from scipy import stats

from optim.ledger import Ledger
from optim.protocol import EvalOutcome, EvalRequest
from optim.runner import Run, UnsafeController, drive, subject_record
from optim.space import GainSpace
from wristsim.config import load_config
from wristsim.passivity import margin
from wristsim.sim.populations import sample_subjects

ALPHA = 1e-3
SEEDS = 12                       # wins_needed(12) = 12: P(Binomial(12, 1/2) = 12) = 2.4e-4
POP, GENERATIONS = 10, 15


@pytest.fixture
def ledger_dir(tmp_path):
    """A folder for the ledgers, in RAM where the machine has /dev/shm.

    The ledger commits every movement with ``synchronous=FULL``; on this machine's disk that
    costs ~9 ms per movement, most of these tests' time. The durability itself is tested by
    killing real processes (tests/test_optim.py); here it is the same SQLite code either way.
    """
    shm = Path("/dev/shm")
    if shm.is_dir():
        path = Path(tempfile.mkdtemp(prefix="wristsim-test-", dir=shm))
        yield path
        shutil.rmtree(path, ignore_errors=True)
    else:
        yield tmp_path


def wins_needed(n: int, alpha: float = ALPHA) -> int:
    """Smallest k with P(Binomial(n, 1/2) >= k) <= alpha."""
    k = int(stats.binom.isf(alpha, n, 0.5)) + 1
    assert stats.binom.sf(k - 1, n, 0.5) <= alpha < stats.binom.sf(k - 2, n, 0.5)
    return k


def _subject() -> dict:
    return subject_record(sample_subjects(np.random.default_rng(1), 1, "healthy"),
                          "healthy", 1, 0)


class TwoCentres:
    """Bi-objective problem with a known front on ``z = (log10 B, log10 K)``.

    ``f1 = |z - a|^2``, ``f2 = |z - c|^2`` (reported as ``tau_rms`` and ``T_total``). Every
    point off the segment ``[a, c]`` is dominated by its projection onto it, so the Pareto set
    is the segment and the front is ``sqrt f1 + sqrt f2 = L``, ``L = |c - a|``, i.e.
    ``f2 = (L - sqrt f1)^2`` for ``f1`` in ``[0, L^2]``. Its hypervolume up to the reference
    point ``(r, r)``, ``r >= L^2``, is ``r^2 - int_0^{L^2} (L - sqrt u)^2 du = r^2 - L^4 / 6``.
    """

    def __init__(self, a: Sequence[float], c: Sequence[float]) -> None:
        self.a, self.c = np.asarray(a, float), np.asarray(c, float)
        self.L = float(np.linalg.norm(self.c - self.a))
        self.seen: list[EvalRequest] = []

    def objectives(self, B: np.ndarray, K: np.ndarray) -> np.ndarray:
        z = np.stack([np.log10(B), np.log10(K)], -1)
        return np.stack([((z - self.a) ** 2).sum(-1), ((z - self.c) ** 2).sum(-1)], -1)

    def hypervolume(self, r: float) -> float:
        assert r >= self.L**2
        return r**2 - self.L**4 / 6

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        self.seen.extend(requests)
        for q in requests:
            f1, f2 = self.objectives(np.array([q.B]), np.array([q.K]))[0]
            yield EvalOutcome(q, float(f1), float(f2), False, "", True)


# A short front inside the box (log10 B in [-4, 0], log10 K in [-3, 1]): B from 1e-3 to
# 3.2e-3 Nms/rad, K from 0.01 to 0.032 Nm/rad. NSGA-II has to find it and spread along it;
# a uniform search of the box rarely lands near it.
LOW, HIGH = (-3.0, -2.0), (-2.5, -1.5)
# The corner of the box that every objective of the penalty tests pulls towards: B = 1e-4
# Nms/rad, K = 1e-3 Nm/rad, non-passive under every criterion (the table of
# docs/simulator.md: the digital force loop is unstable there)
CORNER = (-4.0, -3.0)


def test_the_known_front_and_its_hypervolume():
    """The analytic front dominates every point of a dense grid, and pymoo's HV of a dense
    sample of it converges to ``r^2 - L^4/6`` (so the closed form and the indicator agree)."""
    prob = TwoCentres(LOW, HIGH)
    space = GainSpace.from_config(load_config(FIRST_READING))
    X = space.sample(np.random.default_rng(0), 20000)
    F = prob.objectives(*space.decode(X))
    # no sampled point lies below the front: sqrt f1 + sqrt f2 >= L (triangle inequality)
    assert np.all(np.sqrt(F).sum(-1) >= prob.L * (1 - 1e-12))
    r = 1.5 * prob.L**2
    t = np.linspace(0, 1, 4001)
    front = np.stack([(t * prob.L) ** 2, ((1 - t) * prob.L) ** 2], -1)
    hv = HV(ref_point=np.array([r, r]))(front)
    # a staircase under a convex curve through 4001 points: missing area <= L^4 / 4000
    assert prob.hypervolume(r) - prob.L**4 / 4000 <= hv <= prob.hypervolume(r)


def _nondominated(F: np.ndarray) -> np.ndarray:
    return F[NonDominatedSorting().do(F, only_non_dominated_front=True)]


def test_nsga2_beats_random_search_on_the_same_budget(ledger_dir):
    """Hypervolume gap to the known front after POP x GENERATIONS movements: NSGA-II (the
    runner's unconstrained mode) against as many uniform draws of the search box."""
    cfg = load_config(
        FIRST_READING, overrides={"optim.pop_size": POP, "optim.generations": GENERATIONS})
    prob = TwoCentres(LOW, HIGH)
    r = 1.5 * prob.L**2
    hv = HV(ref_point=np.array([r, r]))
    ledger = Ledger(ledger_dir / "ledger.sqlite")
    # the criterion only labels the movements of an unconstrained run: the cheap exact one
    runs = [Run.create(ledger, cfg, "unconstrained", "exact", s, _subject())
            for s in range(SEEDS)]
    drive(runs, prob)
    budget = POP * GENERATIONS
    assert len(prob.seen) == SEEDS * budget
    space = GainSpace.from_config(cfg)
    gap_nsga, gap_random = [], []
    for i, run in enumerate(runs):
        rows = ledger.evaluations(run.run_id)
        assert len(rows) == budget
        F = np.array([[e["tau_rms"], e["T_total"]] for e in rows])
        gap_nsga.append(prob.hypervolume(r) - hv(_nondominated(F)))
        # random search: its own independent stream (seeds disjoint from the runs')
        Fr = prob.objectives(*space.decode(space.sample(np.random.default_rng(1000 + i),
                                                        budget)))
        gap_random.append(prob.hypervolume(r) - hv(_nondominated(Fr)))
    gap_nsga, gap_random = np.array(gap_nsga), np.array(gap_random)
    assert np.all(gap_nsga >= 0) and np.all(gap_random >= 0)     # nothing beats the front
    wins = int(np.sum(gap_nsga < gap_random))
    assert wins >= wins_needed(SEEDS), (wins, gap_nsga, gap_random)


PULL = TwoCentres(CORNER, (CORNER[0] + 0.5, CORNER[1] + 0.5))
# the exact criterion (closed form, cheap): non-passive below B = J P k_r / beta = 1.37e-3
# Nms/rad at every K, 29 % of the box in log10 B
PULL_CRITERION = "exact"


PULL_GENERATIONS = 10            # the unconstrained runs are all non-passive by then


def _pull_runs(folder: Path, mode: str, seeds: range) -> tuple[Ledger, list[Run]]:
    cfg = load_config(
        FIRST_READING, overrides={"optim.pop_size": POP, "optim.generations": PULL_GENERATIONS})
    ledger = Ledger(folder / f"{mode}.sqlite")
    runs = [Run.create(ledger, cfg, mode, PULL_CRITERION, s, _subject()) for s in seeds]
    # both objectives pull towards the box's low corner, deep in the non-passive region
    drive(runs, TwoCentres(PULL.a, PULL.c))
    return ledger, runs


def _non_passive_share(ledger: Ledger, run: Run, generation: int, cfg) -> float:
    rows = ledger.evaluations(run.run_id, generation)
    B, K = (np.array([e[k] for e in rows]) for k in ("B", "K"))
    # recomputed, not the ledger's verdict
    return float(np.mean(margin(cfg, B, K, PULL_CRITERION) < 0))


def test_penalty_mode_steers_the_population_to_passive_gains(ledger_dir):
    """An objective that pulls into the non-passive corner: the unconstrained runs follow it,
    the penalty runs (pymoo's constrained domination on ``G = -tanh(margin / scale)``) do not.

    - Movements of the last generation: fewer non-passive in every penalty run than in the
      unconstrained run it is paired with (independent seeds; sign test).
    - The surviving population (what NSGA-II breeds from) of every penalty run is passive:
      constrained domination ranks any feasible individual above every infeasible one, so
      once parents and offspring hold ``pop_size`` passive individuals, no non-passive one
      survives. The offspring it evaluates still cross the boundary (the population sits on
      it, pulled by the objectives): unlike the repair, the penalty does not keep non-passive
      controllers from being run.
    """
    cfg = load_config(FIRST_READING)
    lp, penalty = _pull_runs(ledger_dir, "penalty", range(SEEDS))
    lu, unconstrained = _pull_runs(ledger_dir, "unconstrained", range(SEEDS, 2 * SEEDS))
    last = PULL_GENERATIONS
    last_p = np.array([_non_passive_share(lp, r, last, cfg) for r in penalty])
    last_u = np.array([_non_passive_share(lu, r, last, cfg) for r in unconstrained])
    first_u = np.array([_non_passive_share(lu, r, 1, cfg) for r in unconstrained])
    # the pull is real: without the penalty the non-passive share grows from the first
    # generation (a random draw of the box, before any selection) to the last
    assert int(np.sum(last_u > first_u)) >= wins_needed(SEEDS), (first_u, last_u)
    wins = int(np.sum(last_p < last_u))
    assert wins >= wins_needed(SEEDS), (wins, last_p, last_u)
    for r in penalty:
        survivors = margin(cfg, *r.space.decode(r.algorithm.pop.get("X")), PULL_CRITERION)
        assert survivors.size == POP and np.all(survivors >= 0), (r.run_id, survivors)


class LeakyRepair(Repair):
    """A tampered repair: lets every individual through, and remembers what it let through."""

    def __init__(self) -> None:
        super().__init__()
        self.passed: list[np.ndarray] = []

    def _do(self, problem, X, **kwargs):
        self.passed.append(np.array(X, dtype=float, copy=True))
        return X


def _tamper(run: Run) -> LeakyRepair:
    leak = LeakyRepair()
    alg = run.algorithm
    alg.repair = alg.initialization.repair = alg.mating.repair = leak
    return leak


@pytest.mark.parametrize("after_generations", [0, 1, 3])
def test_runner_stops_a_non_passive_controller_the_repair_let_through(ledger_dir,
                                                                       after_generations):
    """Tamper with a constrained run's repair (initial population, or offspring after some
    honest generations): the runner raises UnsafeController, the evaluator never sees a
    non-passive request and the ledger holds none.

    Seed 6 with the pull to the corner: the tampered repair's first batch already holds a
    non-passive individual in each case (asserted below, else the test would prove nothing).
    """
    cfg = load_config(FIRST_READING, overrides={"optim.pop_size": POP, "optim.generations": 6})
    ledger = Ledger(ledger_dir / "ledger.sqlite")
    run = Run.create(ledger, cfg, "constrained", "sampled", 6, _subject())
    prob = TwoCentres(PULL.a, PULL.c)                           # pulls to non-passive gains
    for _ in range(after_generations):
        for outcome in prob.evaluate(run.requests()):
            run.record(outcome)
        run.close_generation()
    leak = _tamper(run)
    with pytest.raises(UnsafeController, match="let a non-passive controller through"):
        drive([run], prob)
    # stopped at the first generation bred through the tampered repair ...
    assert run.done_generations == after_generations
    # ... which really let a non-passive controller through: recomputed from what it returned
    X = np.concatenate(leak.passed)
    assert np.any(margin(cfg, *run.space.decode(X), "sampled") < 0)
    seen = prob.seen
    assert len(seen) == POP * after_generations
    if seen:
        B, K = np.array([q.B for q in seen]), np.array([q.K for q in seen])
        assert np.all(margin(cfg, B, K, "sampled") >= 0)
    rows = ledger.evaluations(run.run_id)
    assert len(rows) == POP * after_generations
    assert all(e["passive"] for e in rows)
    assert ledger.run(run.run_id)["status"] != "finished"
