"""Motor adaptation across a session: eq. (A1)-(A2) of wristsim.sim.adaptation, its effect on the
human model, and the optimizer's runs computing it from their ledger."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import pytest

from optim.evaluator import EvalOutcome, EvalRequest
from optim.ledger import Ledger
from optim.runner import Run, drive, subject_record
from wristsim import continuous
from wristsim.config import load_config
from wristsim.sim.adaptation import expected_stiffness, rendered_stiffness
from wristsim.sim.human import HumanModel
from wristsim.sim.populations import nominal_subjects, sample_subjects
from wristsim.sim.subjects import Subjects


def test_constant_gains_converge_geometrically_to_the_learner_fixed_point():
    """Against a constant rendered stiffness ``s``, (A1) is linear with the closed form
    ``k_m = k* + (k_0 - k*) (a - b)^m``, ``k* = b s / (1 - a + b)``: it must agree to float
    rounding (a few ulps per step over 50 steps)."""
    cfg = load_config(overrides={"human.adaptation_rate": 0.2, "human.adaptation_retention": 0.97})
    K = np.full(50, 0.8)
    s = float(rendered_stiffness(cfg, 0.8))
    a, b = 0.97, 0.2
    k_star = b * s / (1 - a + b)
    m = np.arange(50)
    np.testing.assert_allclose(expected_stiffness(cfg, K, k0=0.05),
                               k_star + (0.05 - k_star) * (a - b) ** m, rtol=1e-12, atol=1e-15)
    # with full retention the subject learns the robot exactly
    full = load_config(overrides={"human.adaptation_rate": 0.2})
    assert expected_stiffness(full, K)[-1] == pytest.approx(s, rel=(0.8) ** 49 * 1.01)
    # shipped defaults: no adaptation, the expectation stays where it started
    np.testing.assert_array_equal(expected_stiffness(load_config(), K, k0=0.3), 0.3)


@pytest.mark.parametrize("form", ["spring_damper", "paper"])
@pytest.mark.parametrize("derivative_on", ["measurement", "error"])
def test_rendered_stiffness_is_the_static_limit_of_the_rendered_impedance(form, derivative_on):
    """Eq. (A2) against the block diagram's own impedance, eq. (Z1) of wristsim.continuous:
    the static stiffness is ``lim s Z(s)``, here ``j w Z(j w)`` at ``w`` = 1e-6 rad/s (the
    remainder is O(w) relative). Spring-damper: ``K_y`` in series with ``k_r kp`` (the inner
    loop's stiffness at the handler); the paper's ``s/(B s + K)`` renders no static spring of
    its own, so only the inner loop's."""
    cfg = load_config(overrides={"control.admittance_form": form,
                                 "control.derivative_on": derivative_on})
    K = np.array([1e-2, 0.5, 1.6, 50.0])
    w = 1e-6
    static = (1j * w * continuous.impedance_at(cfg, 0.5, K, w)).real
    np.testing.assert_allclose(rendered_stiffness(cfg, K), static, rtol=1e-5)
    inner = cfg.control.kp * cfg.rig.gear_ratio
    assert np.all(rendered_stiffness(cfg, K) <= inner * (1 + 1e-12))   # never stiffer


def test_expected_stiffness_is_compensated_by_feedforward():
    """At rest on the plan's endpoint (``q = x = 0.3`` rad, no target), (H3) of wristsim.sim.human
    gives ``(k_w + k_exp) x (1 + c n)``: the expected spring's torque is added, and with the
    same motor noise ``n`` nothing else changes."""
    base = nominal_subjects(n=2)
    adapted = Subjects(**{**base.to_dict(), "expected_stiffness": [0.0, 0.7]})
    q = np.full(2, 0.3)
    taus = []
    for subjects in (base, adapted):
        human = HumanModel(subjects, np.random.default_rng(0))
        human.reset(q0=0.3)
        taus.append(human(0.0, q, np.nan, False).torque(q, np.zeros(2)))
    ratio = (base.wrist_stiffness + np.array([0.0, 0.7])) / base.wrist_stiffness
    np.testing.assert_allclose(taus[1] / taus[0], ratio, rtol=1e-12)


class _Recorder:
    """Instant evaluator that keeps the requests (the property is in the requests)."""

    def __init__(self) -> None:
        self.requests: list[EvalRequest] = []

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]:
        for r in requests:
            self.requests.append(r)
            yield EvalOutcome(r, float(r.K + r.B), float(5 + 1 / r.K), False, "", True)


def test_a_run_is_one_session_and_its_ledger_gives_the_expectations(tmp_path):
    """Each request's subject expects what (A1) gives over the run's movements in
    (generation, individual) order, resumed runs included; without adaptation, 0."""
    overrides = {"optim.generations": 3, "optim.pop_size": 4, "human.adaptation_rate": 0.3}
    cfg = load_config(overrides=overrides)
    subject = subject_record(sample_subjects(np.random.default_rng(2), 1, "healthy"),
                             "healthy", 2, 0)
    rec = _Recorder()
    with Ledger(tmp_path / "a") as ledger:
        run = Run.create(ledger, cfg, "unconstrained", "sampled", 3, subject)
        drive([run], rec)
        rows = ledger.evaluations(run.run_id)
    K = np.array([r["K"] for r in rows])
    got = np.array([float(r.subject.expected_stiffness[0]) for r in rec.requests])
    np.testing.assert_allclose(got, expected_stiffness(cfg, K), rtol=1e-14)
    assert got[0] == 0.0 and np.all(got[1:] > 0)
    off = _Recorder()
    with Ledger(tmp_path / "b") as ledger:
        drive([Run.create(ledger, load_config(overrides={**overrides,
                                                         "human.adaptation_rate": 0.0}),
                          "unconstrained", "sampled", 3, subject)], off)
    assert all(float(r.subject.expected_stiffness[0]) == 0.0 for r in off.requests)
    # a run stopped after its first generation and resumed asks for the same expectations
    part = _Recorder()
    with Ledger(tmp_path / "c") as ledger:
        first = Run.create(ledger, load_config(overrides={**overrides, "optim.generations": 1}),
                           "unconstrained", "sampled", 3, subject)
        drive([first], part)
        drive([Run.resume(ledger, first.run_id, generations=3)], part)
    np.testing.assert_array_equal(
        [float(r.subject.expected_stiffness[0]) for r in part.requests], got)


def test_a_subject_learns_at_its_own_rate(tmp_path):
    """``adaptation_rate_factor`` f: the subject's rate is ``min(a, f b)`` (eq. (A1) written out
    by hand at that rate), 0 learns nothing, a factor past ``a / b`` is held at the retention,
    a negative one is refused; a run's requests carry the expectations its subject's own rate
    gives, not the configured rate's."""
    from wristsim.sim.adaptation import subject_rate

    cfg = load_config(overrides={"human.adaptation_rate": 0.3,
                                 "human.adaptation_retention": 0.9})
    assert subject_rate(cfg, 2.0) == pytest.approx(0.6, rel=1e-15)
    assert subject_rate(cfg, 5.0) == 0.9 and subject_rate(cfg, 0.0) == 0.0
    with pytest.raises(ValueError, match="must be >= 0"):
        subject_rate(cfg, -1.0)
    K = [0.2, 1.4, 0.7]
    s = rendered_stiffness(cfg, K)
    k1 = 0.6 * s[0]
    k2 = 0.9 * k1 + 0.6 * (s[1] - k1)
    np.testing.assert_allclose(expected_stiffness(cfg, K, rate_factor=2.0), [0.0, k1, k2],
                               rtol=1e-14)
    assert np.all(expected_stiffness(cfg, K, rate_factor=0.0) == 0.0)

    overrides = {"optim.generations": 2, "optim.pop_size": 4, "human.adaptation_rate": 0.3}
    cfg = load_config(overrides=overrides)
    base = sample_subjects(np.random.default_rng(2), 1, "healthy")
    fast = Subjects(**{**base.to_dict(), "adaptation_rate_factor": [2.0]})
    rec = _Recorder()
    with Ledger(tmp_path / "a") as ledger:
        run = Run.create(ledger, cfg, "unconstrained", "sampled", 3,
                         subject_record(fast, "healthy", 2, 0))
        drive([run], rec)
        K = np.array([r["K"] for r in ledger.evaluations(run.run_id)])
    got = np.array([float(r.subject.expected_stiffness[0]) for r in rec.requests])
    np.testing.assert_allclose(got, expected_stiffness(cfg, K, rate_factor=2.0), rtol=1e-14)
    assert np.abs(got - expected_stiffness(cfg, K))[1:].min() > 0   # not the configured rate's


def test_waning_attention_lengthens_each_reaction_by_the_configured_step(tmp_path):
    """``human.slowing_per_movement``: the m-th movement of a run (in (generation, individual)
    order, m from 0) asks for a subject whose reaction time is the subject's plus ``m`` steps,
    resumed runs included; shipped off, every request carries the subject's own."""
    overrides = {"optim.generations": 3, "optim.pop_size": 4,
                 "human.slowing_per_movement": 0.004}
    cfg = load_config(overrides=overrides)
    subject = subject_record(sample_subjects(np.random.default_rng(2), 1, "healthy"),
                             "healthy", 2, 0)
    rt0 = subject["parameters"]["reaction_time"]
    rec = _Recorder()
    with Ledger(tmp_path / "a") as ledger:
        run = Run.create(ledger, cfg.with_overrides({"optim.generations": 1}), "unconstrained",
                         "sampled", 3, subject)
        drive([run], rec)
        drive([Run.resume(ledger, run.run_id, generations=3)], rec)
    m = np.array([(r.generation - 1) * 4 + r.individual for r in rec.requests])
    np.testing.assert_array_equal(m, np.arange(12))
    got = np.array([float(r.subject.reaction_time[0]) for r in rec.requests])
    np.testing.assert_allclose(got, rt0 + 0.004 * m, rtol=0, atol=1e-15)
    off = _Recorder()
    with Ledger(tmp_path / "b") as ledger:
        drive([Run.create(ledger, load_config(overrides={"optim.generations": 2}),
                          "unconstrained", "sampled", 3, subject)], off)
    assert all(float(r.subject.reaction_time[0]) == rt0 for r in off.requests)


def _row(path: str, session: str, K: float, generation: int | None, individual: int | None,
         copy_of: str | None = None) -> dict:
    return {"path": path, "subject": "S1", "session": session, "B_y": 0.5, "K_y": K,
            "generation": generation, "individual": individual, "copy_of": copy_of}


def test_a_logged_movement_expects_what_its_own_session_taught():
    """Eq. (A1) over the logged sessions (wristsim.riglogs.sessions): each session starts naive,
    its movements in (generation, individual) order whatever the rows' order, rows without them
    after, a copy of a surviving member takes its original's expectation and is no movement
    of its own; against the recursion written out by hand."""
    from wristsim.riglogs.sessions import logged_expected_stiffness

    cfg = load_config(overrides={"human.adaptation_rate": 0.5, "human.adaptation_retention": 0.9})
    a, b = 0.9, 0.5
    s = {K: float(rendered_stiffness(cfg, K)) for K in (0.2, 1.4, 0.7, 1.0)}
    rows = [_row("run/g01_i00.csv", "run", 0.7, 1, 0),
            _row("run/g00_i01.csv", "run", 1.4, 0, 1),
            _row("day/m0.csv", "day", 1.0, 0, 0),
            _row("run/g00_i00.csv", "run", 0.2, 0, 0),
            _row("run/g01_i01.csv", "run", 1.4, 1, 1, copy_of="run/g00_i01.csv"),
            _row("run/other.csv", "run", 1.0, None, None),
            {**_row("day2/m0.csv", "day", 0.2, 0, 1), "subject": "S2"}]   # another's day
    k1 = b * s[0.2]                          # after g00_i00 (from k0 = 0)
    k2 = a * k1 + b * (s[1.4] - k1)          # after g00_i01
    k3 = a * k2 + b * (s[0.7] - k2)          # after g01_i00; the copy is not a movement
    expected = [k2, k1, 0.0, 0.0, k1, k3, 0.0]
    np.testing.assert_allclose(logged_expected_stiffness(cfg, rows), expected, rtol=1e-12)
    # without adaptation every subject is naive
    assert logged_expected_stiffness(load_config(), rows) == [0.0] * len(rows)
    with pytest.raises(ValueError, match=r"copy of run/gone\.csv"):
        logged_expected_stiffness(cfg, [*rows, _row("run/x.csv", "run", 1.0, 2, 0,
                                                    copy_of="run/gone.csv")])
    with pytest.raises(ValueError, match="no known gains"):
        logged_expected_stiffness(cfg, [{**rows[0], "K_y": None, "K_rig": None}])
    # the same order counts the movements each session made before (waning attention)
    from wristsim.riglogs.sessions import movements_before

    assert movements_before(rows) == [2, 1, 0, 0, 1, 3, 0]


def _synthetic_sessions(cfg, b_true: float, slope: float, noise_sd: float, seed: int
                        ) -> list[dict]:
    """Two subjects x two runs of 60 movements at random gains across the box, 5 per
    generation, whose ``T_total`` is eq. (S1) at learning rate ``b_true`` (retention 1):
    intercept per run, ``slope`` s per Nm/rad of mismatch, 0.3 s per Nms/rad of ``B_y``,
    0.04 s per generation, Gaussian noise of ``noise_sd`` s."""
    from wristsim.riglogs.sessions import logged_expected_stiffness

    rng = np.random.default_rng(seed)
    rows = []
    for subject in ("S1", "S2"):
        for mode in ("constrained", "unconstrained"):
            for m in range(60):
                rows.append({"path": f"{subject}/{mode}/g{m // 5:02d}_i{m % 5:02d}.csv",
                             "subject": subject, "mode": mode, "session": f"{subject}-{mode}",
                             "generation": m // 5, "individual": m % 5, "copy_of": None,
                             "kind": "movement", "stopped_by": None,
                             "K_y": float(np.exp(rng.uniform(np.log(0.02), np.log(1.5)))),
                             "B_y": float(rng.uniform(0.05, 1.0))})
    truth = load_config(overrides={"human.adaptation_rate": b_true})
    k = np.asarray(logged_expected_stiffness(truth, rows))
    s = rendered_stiffness(cfg, [r["K_y"] for r in rows])
    offset = {"S1 constrained": 5.0, "S1 unconstrained": 5.3, "S2 constrained": 4.6,
              "S2 unconstrained": 4.9}
    for r, mismatch in zip(rows, np.abs(s - k), strict=True):
        r["T_total"] = float(offset[f"{r['subject']} {r['mode']}"] + slope * mismatch
                             + 0.3 * r["B_y"] + 0.04 * r["generation"]
                             + noise_sd * rng.standard_normal())
    return rows


def test_the_adaptation_profile_finds_a_known_learning_rate():
    """Eq. (S1)'s profile on synthetic sessions with a known rate: without noise the model is
    exact at the true rate (RSS 0 there, so the best rate is the truth, on the grid); with
    noise of the logs' size (0.75 s residual sd) and their slope (3 s per Nm/rad), over 20
    draws, the 95 % profile interval excludes a naive subject in all and holds the truth in
    most (over 40 other draws, seeds 10-29 at both rates, 36), and the mismatch slope at the
    best rate is the true one within 3 SE."""
    from wristsim.riglogs.sessions import adaptation_profile

    cfg = load_config()
    rows = _synthetic_sessions(cfg, 0.3, 3.0, 0.0, seed=1)
    exact = adaptation_profile(cfg, rows)
    assert exact["best_rate"] == 0.3
    assert exact["mismatch_slope"][exact["rates"].index(0.3)] == pytest.approx(3.0, rel=1e-9)
    # a movement the fit leaves out (each session's first) still taught the next one: exact
    # with the whole history, not without it
    later = [r for r in rows if (r["generation"], r["individual"]) != (0, 0)]
    i = exact["rates"].index(0.3)
    assert adaptation_profile(cfg, later, history=rows)["mismatch_slope"][i] == pytest.approx(
        3.0, rel=1e-9)
    assert adaptation_profile(cfg, later)["mismatch_slope"][i] != pytest.approx(3.0, rel=1e-3)
    covered, slope_ok = 0, 0
    for b_true in (0.1, 0.5):
        for seed in range(2, 12):
            p = adaptation_profile(cfg, _synthetic_sessions(cfg, b_true, 3.0, 0.75, seed=seed))
            lo, hi = p["interval_95"]
            assert lo > 0.0, (b_true, seed, lo, hi)              # a naive subject excluded
            covered += lo <= b_true <= hi
            i = p["rates"].index(p["best_rate"])
            slope_ok += abs(p["mismatch_slope"][i] - 3.0) < 3 * p["mismatch_se"][i]
    # 20 draws of an interval whose coverage is about 0.9-0.95 (the chi-square calibration is
    # approximate): fewer than 15 would have a probability under 2 % at 0.9; fewer than 19
    # slopes within 3 SE (99.7 % each), under 0.2 %
    assert covered >= 15 and slope_ok >= 19, (covered, slope_ok)
    with pytest.raises(ValueError, match="needs movements"):
        adaptation_profile(cfg, [])
