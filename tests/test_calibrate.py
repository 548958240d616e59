"""Calibration and prediction on synthetic benchmark logs from a known population.

``healthy`` subjects make synthetic benchmark movements at the preset's fixed gains and at known
task targets (``wristsim.riglogs.synthetic``); ``calibrate`` sees only those logs. It must (a) bring
the simulated benchmark means inside the logs' 95 % CIs, and (b) recover the known targets:
the measured plateau of a movement is where the subject held inside the band, within the
band's half-width ``task.tolerance`` of the target, and the calibrated target is the measured
mean times ``s_a``, so it must land within one tolerance of the truth.
``predict`` must then return, for each logged movement, the mean of its simulated subjects.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import HEALTHY_FIRST_READING

from wristsim.cli.main import main
from wristsim.config import MODELS_DIR, load_config
from wristsim.riglogs.benchmark_task import (
    SETTLE,
    TASK_PHASES,
    measure_simulated,
    measure_task,
)
from wristsim.riglogs.calibrate import (
    _percentile_of_logged,
    calibrate,
    calibrated_task,
    logged_cis,
    write_population,
)
from wristsim.riglogs.spread import variance_components
from wristsim.riglogs.synthetic import simulate_logs
from wristsim.riglogs.writer import write_movement_log
from wristsim.sim.populations import load_population, sample_subjects

PRESET = MODELS_DIR / "params" / "presets" / "paper-2021.toml"
TRUE_FLEXION, TRUE_EXTENSION = 0.30, -0.15


@pytest.fixture(scope="module")
def truth():
    """12 benchmark movements of 4 first-reading ``healthy`` subjects (no scatter: the truth
    the checks below were derived on) at known task targets."""
    cfg = load_config(PRESET, overrides={"task.target_flexion": TRUE_FLEXION,
                                         "task.target_extension": TRUE_EXTENSION})
    who = np.repeat(np.arange(4), 3)
    worlds = sample_subjects(np.random.default_rng(5), 4, HEALTHY_FIRST_READING).take(who)
    logs = simulate_logs(cfg, cfg.optim.fixed_B, cfg.optim.fixed_K, worlds,
                         list(range(len(worlds))))
    return cfg, "healthy", logs, [f"S{i}" for i in who]


def test_calibrate_recovers_the_known_targets(truth, tmp_path, capsys):
    cfg, _, logs, who = truth
    lines: list[str] = []
    result = calibrate(cfg, logs, who, n_subjects=4, n_movements=3, seed=1,
                       progress=lines.append)
    assert capsys.readouterr() == ("", "")           # a library prints nothing itself
    assert len(lines) == result.iterations and lines[0].startswith("calibrate 1: s_a 1.000")
    assert result.passed
    for name in ("tau_rms", "T_total"):
        c = result.compare[name]
        assert c["logged_ci"][0] <= c["sim_mean"] <= c["logged_ci"][1]
    tol = cfg.task.tolerance
    assert result.task["target_flexion"] == pytest.approx(TRUE_FLEXION, abs=tol)
    assert result.task["target_extension"] == pytest.approx(TRUE_EXTENSION, abs=tol)
    # the logged CIs are the bootstrap's, from the generator seeded by `seed` (default)
    m = measure_task(logs, who)
    cis = logged_cis(m, np.random.default_rng(1))
    assert [result.compare[k]["logged_ci"] for k in ("tau_rms", "T_total")] == [
        cis["tau_rms"], cis["T_total"]]
    # the measured plateaus themselves lie within the band of the targets they held
    assert np.all(np.abs(m.flexion - TRUE_FLEXION) <= tol)
    out = tmp_path / "cal.toml"
    write_population(out, result, name="cal", provenance="test")
    assert load_population(out).parameters["reaction_time"].loc == pytest.approx(
        result.parameters["reaction_time"]["mean"], rel=1e-12)
    # the task targets it was calibrated with are read back as config keys
    assert calibrated_task(out) == {f"task.{k}": v for k, v in result.task.items()}


def test_a_simulated_benchmark_is_measured_as_its_log(truth):
    """The calibration measures its simulated benchmark as the logs are measured: the same
    simulated movements, once as the rig would have logged them (``simulate_logs``) and once as
    the calibration sees them (``measure_simulated``), give the same task phases to the
    float; and it reports the last iteration's simulated measurement, whose metrics are the
    ones its comparison used."""
    from wristsim.sim.movements import run_movements

    cfg, _, logs, who = truth
    # an ideal encoder, so that the log holds the simulated angle itself, not its counts
    ideal = cfg.with_overrides({"rig.encoder_counts_per_rev": 0})
    worlds = sample_subjects(np.random.default_rng(5), 4, HEALTHY_FIRST_READING).take(
        np.repeat(np.arange(4), 3))
    seeds = list(range(len(worlds)))
    trial = run_movements(ideal, ideal.optim.fixed_B, ideal.optim.fixed_K, worlds, seeds,
                          record=True)
    logged = measure_task(simulate_logs(ideal, ideal.optim.fixed_B, ideal.optim.fixed_K,
                                        worlds, seeds), who)
    simulated = measure_simulated(trial, who)
    for name in TASK_PHASES:
        np.testing.assert_array_equal(getattr(simulated, name), getattr(logged, name))
    # the log's duration is its last row's time; the simulation's metric is the end tick's, the
    # tick after the last one recorded (wristsim.sim.task: the hold completes there)
    np.testing.assert_allclose(simulated.T_total, logged.T_total + cfg.control.period,
                               rtol=0, atol=1e-9)
    result = calibrate(cfg, logs, who, n_subjects=4, n_movements=3, seed=1)
    assert result.iterations > 1      # so that "the last iteration's" is a claim that can fail
    assert result.simulated.T_total.size == 12
    assert result.compare["T_total"]["sim_mean"] == float(result.simulated.T_total.mean())
    assert result.compare["tau_rms"]["sim_mean"] == float(result.simulated.tau_rms.mean())
    with pytest.raises(ValueError, match="without their trace"):
        measure_simulated(run_movements(cfg, 0.5, 1.0, worlds.take([0]), [0], record=False),
                          ["S0"])


def test_the_simulated_benchmark_does_not_depend_on_its_batches(monkeypatch):
    """The calibration simulates its benchmark in batches (so that the traces it measures stay
    small); every world has its own seed, so batches of 5 give what one batch gives."""
    from wristsim.riglogs import calibrate as calibration
    from wristsim.sim.populations import POPULATIONS_DIR

    cfg = load_config(PRESET)
    who = np.repeat(np.arange(3), 4).astype(str)
    pop = POPULATIONS_DIR / "healthy.toml"
    whole = calibration._simulate(cfg, pop, {}, 3, 4, 7)
    monkeypatch.setattr(calibration, "SIMULATE_CHUNK", 5)
    batched = calibration._simulate(cfg, pop, {}, 3, 4, 7)
    for name in ("tau_rms", "T_total", "reaction", "rise", "flexion", "dwell_flexion"):
        np.testing.assert_array_equal(getattr(batched, name), getattr(whole, name))
    assert batched.subject.tolist() == who.tolist()


def _one_session(tmp_path, logs) -> Path:
    """``logs`` written as one subject's benchmark session, movements 0, 1, ... in order."""
    root = tmp_path / "logs"
    root.mkdir()
    for i, log in enumerate(logs):
        meta = {**log.metadata, "subject": "S0", "mode": "fixed", "generation": "0",
                "individual": str(i)}
        write_movement_log(root / f"m{i}.csv", type(log)(**{**log.__dict__, "metadata": meta}))
    return root


def test_predict_averages_the_simulated_subjects(truth, tmp_path, capsys):
    _, pop, logs, _ = truth
    root = _one_session(tmp_path, logs[:2])
    assert main(["predict", str(root), "--population", str(pop), "--subjects", "10",
                 "--config", str(PRESET), "--json", "--out", str(tmp_path / "p.png")]) == 0
    captured = capsys.readouterr()
    rows = json.loads(captured.out)
    assert len(rows) == 2
    # same gains, same simulated subjects: the same prediction for both movements
    assert rows[0]["tau_rms_sim"] == rows[1]["tau_rms_sim"] > 0
    assert rows[0]["T_total_sim"] > 2 * load_config(PRESET).task.hold_time
    assert "scores" in json.loads(captured.err.strip().splitlines()[-1])
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_predict_gives_an_adapting_subject_its_sessions_history(truth, tmp_path, capsys):
    """With motor adaptation (eq. (A1)) a session's first movement is a naive subject's and its
    second, at the same gains, expects what the first taught (``b s(K)``, eq. (A2)): ``predict``
    must simulate each with its own expectation (the same as ``predict_gains`` given it), so
    the two predictions differ where without adaptation they are equal."""
    from wristsim.riglogs.predict import predict_gains
    from wristsim.sim.adaptation import rendered_stiffness

    _, pop, logs, _ = truth
    root = _one_session(tmp_path, logs[:2])
    b = 0.5
    assert main(["predict", str(root), "--population", str(pop), "--subjects", "10",
                 "--config", str(PRESET), "--set", f"human.adaptation_rate={b}", "--json",
                 "--out", str(tmp_path / "p.png")]) == 0
    rows = sorted(json.loads(capsys.readouterr().out), key=lambda r: r["individual"])
    cfg = load_config(PRESET, overrides={"human.adaptation_rate": b})
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    k1 = b * float(rendered_stiffness(cfg, K))
    pred = predict_gains(cfg, [B, B], [K, K], pop, n_subjects=10, expected_stiffness=[0.0, k1])
    assert [r["tau_rms_sim"] for r in rows] == pred.tau_rms.tolist()
    assert [r["T_total_sim"] for r in rows] == pred.T_total.tolist()
    assert rows[0]["tau_rms_sim"] != rows[1]["tau_rms_sim"]
    with pytest.raises(ValueError, match=r"shape \(2,\) for 1 gain pairs and 10 subjects"):
        predict_gains(cfg, [B], [K], pop, n_subjects=10, expected_stiffness=[0.0, k1])


def _with_rate_factors(tmp_path) -> Path:
    """``healthy`` with subjects who learn at rates of their own: ``adaptation_rate_factor``
    lognormal, median 1, geometric sd 3."""
    from wristsim.sim.populations import POPULATIONS_DIR

    pop = tmp_path / "learners.toml"
    pop.write_text((POPULATIONS_DIR / "healthy.toml").read_text()
                   + '\n[parameters.adaptation_rate_factor]\ndistribution = "lognormal"\n'
                   'median = 1.0\ngsd = 3.0\nbounds = [0.1, 10.0]\n')
    return pop


def test_predict_gives_each_subject_the_expectation_its_own_rate_gives(truth, tmp_path, capsys):
    """Subjects who learn at rates of their own (``adaptation_rate_factor``): a session's second
    movement at the benchmark's gains is predicted with subject j expecting
    ``min(a, f_j b) s(K)`` after the first (eq. (A1), (A2)), the same as ``predict_gains``
    given that per-subject matrix; and the calibration's simulated sessions give each subject
    its own rate's expectations."""
    from wristsim.riglogs.calibrate import _benchmark_expectations
    from wristsim.riglogs.predict import predict_gains, prediction_subjects
    from wristsim.sim.adaptation import rendered_stiffness, subject_rate

    _, _, logs, _ = truth
    root = _one_session(tmp_path, logs[:2])
    pop = _with_rate_factors(tmp_path)
    b = 0.2
    assert main(["predict", str(root), "--population", str(pop), "--subjects", "10",
                 "--config", str(PRESET), "--set", f"human.adaptation_rate={b}", "--json"]) == 0
    rows = sorted(json.loads(capsys.readouterr().out), key=lambda r: r["individual"])
    cfg = load_config(PRESET, overrides={"human.adaptation_rate": b})
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    factors = prediction_subjects(str(pop), 10, 0).adaptation_rate_factor
    assert np.ptp(factors) > 0
    s = float(rendered_stiffness(cfg, K))
    k = np.array([[0.0] * 10, [subject_rate(cfg, f) * s for f in factors]])
    pred = predict_gains(cfg, [B, B], [K, K], str(pop), n_subjects=10, expected_stiffness=k)
    assert [r["T_total_sim"] for r in rows] == pred.T_total.tolist()
    assert [r["tau_rms_sim"] for r in rows] == pred.tau_rms.tolist()
    # subject j's own column: what it does when every subject expects what j's rate gives
    for j in (0, int(np.argmax(factors))):
        alone = predict_gains(cfg, [B], [K], str(pop), n_subjects=10,
                              expected_stiffness=np.full((1, 10), k[1, j]))
        assert alone.T_total_by_subject[0, j] == pred.T_total_by_subject[1, j]
    with pytest.raises(ValueError, match="rates of their own"):   # one for all would drop them
        predict_gains(cfg, [B], [K], str(pop), n_subjects=10, expected_stiffness=[b * s])
    # the calibration's sessions use them: the same subjects at a factor of 1 move otherwise
    from wristsim.riglogs.calibrate import _simulate

    ones = tmp_path / "ones.toml"
    ones.write_text(pop.read_text().replace('distribution = "lognormal"\nmedian = 1.0\n'
                                            'gsd = 3.0\nbounds = [0.1, 10.0]',
                                            'distribution = "constant"\nvalue = 1.0'))
    own, alike = (_simulate(cfg, p, {}, 3, 2, 0).T_total for p in (pop, ones))
    assert np.array_equal(own[::2], alike[::2])          # naive first movements: the same
    assert not np.array_equal(own[1::2], alike[1::2])    # the second: each its own rate
    subjects = prediction_subjects(str(pop), 3, 0)
    got = _benchmark_expectations(cfg, subjects, 4).reshape(3, 4)
    rates = np.array([subject_rate(cfg, f) for f in subjects.adaptation_rate_factor])
    np.testing.assert_allclose(got[:, 0], 0.0)                    # naive at the first movement
    np.testing.assert_allclose(got[:, 1], rates * s, rtol=1e-14)   # one step of (A1) from 0
    np.testing.assert_allclose(got[:, 2], rates * s + rates * (s - rates * s), rtol=1e-14)


def test_predict_gives_a_waning_subject_its_sessions_delay(truth, tmp_path, capsys):
    """With waning attention (``human.slowing_per_movement`` d) a session's second movement is
    predicted with every simulated subject's reaction time d longer than at its first, the
    same gains: ``predict`` must match ``predict_gains`` given that delay. The movement has two
    reactions (flexion, then extension target), each moving the rest of the movement later, so
    the mean ``T_total`` grows by 2 d; the motor and sensor noise then fall on other ticks, and
    where a hold finishes moves by the within-subject scatter of the hold's end, which the
    mean over the simulated subjects bounds by a few control periods."""
    from wristsim.riglogs.predict import predict_gains

    _, pop, logs, _ = truth
    root = _one_session(tmp_path, logs[:2])
    d = 0.05
    assert main(["predict", str(root), "--population", str(pop), "--subjects", "10",
                 "--config", str(PRESET), "--set", f"human.slowing_per_movement={d}",
                 "--json"]) == 0
    rows = sorted(json.loads(capsys.readouterr().out), key=lambda r: r["individual"])
    cfg = load_config(PRESET, overrides={"human.slowing_per_movement": d})
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    pred = predict_gains(cfg, [B, B], [K, K], pop, n_subjects=10, reaction_delay=[0.0, d])
    assert [r["T_total_sim"] for r in rows] == pred.T_total.tolist()
    assert [r["tau_rms_sim"] for r in rows] == pred.tau_rms.tolist()
    assert pred.T_total[1] - pred.T_total[0] == pytest.approx(
        2 * d, abs=3 * cfg.control.period)
    with pytest.raises(ValueError, match="1 values for 2 gain pairs"):
        predict_gains(cfg, [B, B], [K, K], pop, n_subjects=10, reaction_delay=[d])


def test_planned_duration_inverts_a_minimum_jerk_rise():
    """A flexion reach that is one rest-to-rest minimum-jerk plan of duration ``D`` after a
    reaction ``r`` (eq. (H1), the human model's own trajectory), then a hold and a return to
    the extension target, sampled at 1 kHz: the measured 10-90 % rise is
    ``MIN_JERK_RISE_FRACTION D`` (s = 0.2466 to 0.7534 of the plan, the roots of the
    polynomial), the measured reaction ``r + 0.2466 D``, and ``planned_durations`` gives back
    ``D`` at the reach's amplitude (eq. (H2)); each to the sampling's 1 ms."""
    from types import SimpleNamespace

    from wristsim.riglogs.benchmark_task import MIN_JERK_RISE_FRACTION, planned_durations
    from wristsim.sim.human import DURATION_EXPONENT, REFERENCE_AMPLITUDE
    from wristsim.sim.trajectory import minimum_jerk

    dt, r, D, flex, ext = 1e-3, 0.3, 0.9, 0.25, -0.12
    t = np.arange(0.0, 5.0, dt)
    zero = np.zeros_like(t)
    up = minimum_jerk(t, r, D, zero + ext, zero, zero, zero + flex)[0]
    down = minimum_jerk(t, 2.8, D, zero + flex, zero, zero, zero + ext)[0]
    q = np.where(t < 2.8, up, down)
    m = measure_task([SimpleNamespace(t=t, q=q, tau_rms=0.1, T_total=float(t[-1]))], ["S"])
    assert MIN_JERK_RISE_FRACTION == pytest.approx(0.5067, abs=1e-4)
    assert m.rise[0] == pytest.approx(MIN_JERK_RISE_FRACTION * D, abs=2 * dt)
    assert m.reaction[0] == pytest.approx(r + 0.2466 * D, abs=2 * dt)
    amplitude = m.flexion[0] - m.extension[0]
    assert planned_durations(m)[0] * (amplitude / REFERENCE_AMPLITUDE) ** DURATION_EXPONENT \
        == pytest.approx(D, abs=3 * dt)


def test_population_task_sets_the_targets_the_population_was_calibrated_with(truth, tmp_path,
                                                                           capsys):
    """``--population-task`` gives a command the task targets a calibrated population file
    records (what ``--set task.target_*=...`` by hand did): the same prediction; ``--set``
    still wins; a population that records none is a usage error naming the option."""
    import argparse

    from wristsim.cli.common import UsageError, config_from_args

    cfg, _, logs, who = truth
    result = calibrate(cfg, logs, who, n_subjects=4, n_movements=3, seed=1)
    pop = tmp_path / "cal.toml"
    write_population(pop, result, name="cal", provenance="test")
    root = _one_session(tmp_path, logs[:2])
    by_hand = [f"--set=task.{k}={v!r}" for k, v in result.task.items()]
    common = ["predict", str(root), "--population", str(pop), "--subjects", "10", "--config",
              str(PRESET), "--json"]
    assert main([*common, *by_hand]) == 0
    expected = json.loads(capsys.readouterr().out)
    assert main([*common, "--population-task"]) == 0
    assert json.loads(capsys.readouterr().out) == expected

    def args(population, *sets):
        return argparse.Namespace(config=str(PRESET), set=list(sets), population=population,
                                  population_task=True)

    got = config_from_args(args(str(pop), "task.target_flexion=0.31"))
    assert got.task.target_flexion == 0.31
    assert got.task.target_extension == result.task["target_extension"]
    with pytest.raises(UsageError, match="--population-task: impaired records no task"):
        config_from_args(args("impaired"))


def test_measure_task_recovers_the_hold(tmp_path):
    """The extension hold measured from synthetic logs is the simulated task's hold.

    With a band of half-width ``tol`` the hold timer starts when the marker enters the band,
    and the log ends within a tick of the hold's completion: ``t_end - t_in`` lies in
    ``[H - T, H + T]``, ``t_in`` the first logged angle in the band, ``T`` the tick. The
    measurement cannot see the band: it starts when the hand comes within :data:`SETTLE` of
    its plateau, a distance ``D`` from where it entered the band (up to ``2 tol``: the plateau
    may lie anywhere in the band). A hand that enters at its plateau (``D <= SETTLE``) is at
    most a few ticks apart between the two (the last 0.01 rad of a minimum-jerk approach of
    0.45 rad over about 0.9 s takes ~0.03 s): the measured hold lies in ``[H - 0.1 s, H + T]``.
    A hand that settles farther in creeps the rest of the way as the admittance yields to the
    subject's held equilibrium, no slower than the admittance's own relaxation (time constant
    ``tau_Y = B_y / K_y``: the human's impedance in parallel only speeds it), so it comes within
    ``SETTLE`` of its plateau at most ``tau_Y ln(D / SETTLE)`` later: the measured hold is at
    least ``H - 0.1 s - tau_Y ln(D / SETTLE)``.
    """
    hold, tol = 1.35, 0.03
    cfg = load_config(PRESET, overrides={"task.hold_time": hold, "task.tolerance": tol,
                                         "task.target_flexion": TRUE_FLEXION,
                                         "task.target_extension": TRUE_EXTENSION})
    worlds = sample_subjects(np.random.default_rng(3), 6, HEALTHY_FIRST_READING)
    logs = simulate_logs(cfg, cfg.optim.fixed_B, cfg.optim.fixed_K, worlds, list(range(6)))
    ok = [i for i, log in enumerate(logs) if log.metadata["reason"] == ""]
    assert len(ok) >= 4
    m = measure_task([logs[i] for i in ok], [f"S{i}" for i in ok])
    T = cfg.control.period
    tau_y = cfg.optim.fixed_B / cfg.optim.fixed_K
    for j, i in enumerate(ok):
        t, q = logs[i].t, logs[i].q
        k_in = np.flatnonzero((t > t[np.argmax(q)]) & (np.abs(q - TRUE_EXTENSION) <= tol))[0]
        assert hold - T - 1e-9 <= t[-1] - t[k_in] <= hold + T + 1e-9
        creep = tau_y * np.log(max(1.0, abs(q[k_in] - m.extension[j]) / SETTLE))
        assert m.hold_extension[j] >= hold - 0.1 - creep, (i, m.hold_extension[j], creep)
    assert np.all(m.hold_extension <= hold + T + 1e-9), m.hold_extension
    # the flexion dwell adds the subject's reaction to the extension target
    assert SETTLE < tol
    assert np.all(m.dwell_flexion >= hold - 0.1 + worlds.reaction_time[ok])


def test_a_spread_needs_repeated_movements(truth):
    """One movement per subject has no within-subject spread: calibrate says so instead of
    writing a NaN (or the largest allowed) scatter."""
    cfg, _, logs, who = truth
    with pytest.raises(ValueError, match="within-subject spread needs"):
        calibrate(cfg, [logs[0], logs[3]], [who[0], who[3]], n_subjects=2, n_movements=2,
                  progress=None)


def test_logged_cis_are_a_seeded_bootstrap_of_the_mean(truth):
    """The 95 % CI of the logged mean: a percentile bootstrap over the movements, as wide as
    the normal approximation it replaced up to the bootstrap's plug-in sd and Monte Carlo
    error, and the same for the same generator."""
    _, _, logs, who = truth
    m = measure_task(logs, who)
    a = logged_cis(m, np.random.default_rng(4))
    assert a == logged_cis(m, np.random.default_rng(4)) != logged_cis(m, np.random.default_rng(5))
    for key in ("tau_rms", "T_total"):
        x = getattr(m, key)
        lo, hi = a[key]
        assert lo < x.mean() < hi
        half = 1.959963984540054 * x.std(ddof=1) / np.sqrt(x.size)
        assert (hi - lo) / 2 == pytest.approx(half, rel=0.2)


def test_predict_gains_is_silent_unless_given_progress(truth, capsys):
    from wristsim.riglogs.predict import predict_gains

    cfg, pop, _, _ = truth
    lines: list[str] = []
    pred = predict_gains(cfg, [0.5], [1.0], pop, n_subjects=10, chunk=6, progress=lines.append)
    assert capsys.readouterr() == ("", "")
    assert lines == ["predict: 6/10 simulated movements", "predict: 10/10 simulated movements"]
    again = predict_gains(cfg, [0.5], [1.0], pop, n_subjects=10, chunk=6)
    assert capsys.readouterr() == ("", "")
    assert again.tau_rms.tolist() == pred.tau_rms.tolist()
    assert pred.T_total_by_subject.shape == (1, 10)          # the mean is over these subjects
    assert pred.T_total[0] == pytest.approx(pred.T_total_by_subject[0].mean(), rel=1e-12)


def test_under_drawn_targets_the_targets_carry_the_scatter(truth, tmp_path):
    """With the game's drawn targets (task.target_spread > 0) the calibrated population gets
    no aim scatter (the logged plateaus' scatter is the targets'), the task's centres and
    spread are scaled by s_a together, and a base population's mechanism parameters (here the
    impedance adaptation) pass through unchanged."""
    cfg, _, logs, who = truth
    base = tmp_path / "base.toml"
    text = (MODELS_DIR / "populations" / "healthy.toml").read_text()
    base.write_text(text + '\n[parameters.settled_cocontraction]\ndistribution = "constant"'
                    '\nvalue = 0.4\n')
    game = cfg.with_overrides({"task.target_spread": 0.05, "task.hold_rule": "gauge"})
    result = calibrate(game, logs, who, base=str(base), n_subjects=4, n_movements=3, seed=1,
                       max_iterations=2)
    assert result.parameters["aim_scatter"] == {"distribution": "constant", "value": 0.0}
    assert result.parameters["settled_cocontraction"] == {"distribution": "constant",
                                                          "value": 0.4}
    s_a = result.scales["s_a"]
    t = game.task
    assert result.task == pytest.approx({"target_flexion": s_a * t.target_flexion,
                                         "target_extension": s_a * t.target_extension,
                                         "target_spread": s_a * 0.05}, rel=1e-12)
    fixed = calibrate(cfg, logs, who, base=str(base), n_subjects=4, n_movements=3, seed=1,
                      max_iterations=1)
    assert fixed.parameters["aim_scatter"]["value"] > 0       # fixed targets: the aim scatters
    assert "target_spread" not in fixed.task


def test_the_spreads_are_variance_components_and_the_check_like_for_like(truth):
    """By default each simulated subject makes as many movements as a logged one (3 here); the
    population's between-subject spreads are eq. (V1)'s of the measured reaction, planned
    duration and hold amplitude (times their scales, above the floors), not the sds of the
    subject means, which carry the movements' scatter once more."""
    from wristsim.riglogs.benchmark_task import planned_durations

    cfg, _, logs, who = truth
    result = calibrate(cfg, logs, who, n_subjects=4, seed=1, max_iterations=1)
    assert result.movements_per_subject == 3
    m, sc, p = measure_task(logs, who), result.scales, result.parameters
    assert p["reaction_time"]["sd"] == pytest.approx(
        max(sc["s_h"] * variance_components(m.reaction, m.subject).between, 0.005), rel=1e-12)
    assert p["movement_duration"]["gsd"] == pytest.approx(max(np.exp(
        sc["s_h"] * variance_components(np.log(planned_durations(m)), m.subject).between),
        1.02), rel=1e-12)
    assert p["aim_gain"]["gsd"] == pytest.approx(max(np.exp(
        sc["s_g"] * variance_components(np.log(m.flexion - m.extension), m.subject).between),
        1.01), rel=1e-12)
    for name in ("tau_rms", "T_total"):
        assert 0.0 <= result.compare[name]["logged_sd_subjects_percentile"] <= 1.0


def test_the_logged_spread_is_placed_among_as_many_simulated_subjects():
    """Simulated subject means 0, 0, 10, 10 and two logged subjects: of the six pairs, two
    have an sd of 0 and four of 7.07, so a logged sd of 1 (or 6) sits at the 1/3 quantile (2000
    draws, 4 binomial standard errors)."""
    sim = np.repeat([0.0, 0.0, 10.0, 10.0], 3)
    who = np.repeat(np.arange(4), 3).astype(str)
    share = _percentile_of_logged(sim, who, 1.0, 2, np.random.default_rng(3))
    assert share == pytest.approx(1 / 3, abs=4 * np.sqrt(2 / 9 / 2000))
    assert _percentile_of_logged(sim, who, 8.0, 2, np.random.default_rng(3)) == 1.0
    # the sample sd (ddof 1): a mixed pair's is 7.07, above 6 (with ddof 0 it would be 5)
    share = _percentile_of_logged(sim, who, 6.0, 2, np.random.default_rng(3))
    assert share == pytest.approx(1 / 3, abs=4 * np.sqrt(2 / 9 / 2000))


def test_a_band_narrower_than_the_aims_keeps_aim_gain_at_1(truth):
    """Where the band cannot hold two between-subject sds of the hold amplitude, the plateaus
    show the band, not the aim: aim_gain is 1 for everyone and its scale is not fitted. Where
    it can (the preset's 0.2 rad band), aim_gain has the amplitude's spread."""
    from wristsim.riglogs.calibrate import band_holds_the_aims

    cfg, _, logs, who = truth
    m = measure_task(logs, who)
    spread = m.by_subject("amplitude").between
    assert spread > 0 and band_holds_the_aims(cfg.task.tolerance, m)
    narrow = cfg.with_overrides({"task.tolerance": 1.9 * spread})
    assert not band_holds_the_aims(narrow.task.tolerance, m)
    assert band_holds_the_aims(2.1 * spread, m)
    held = calibrate(narrow, logs, who, n_subjects=4, seed=1, max_iterations=2)
    assert held.parameters["aim_gain"] == {"distribution": "constant", "value": 1.0}
    assert held.scales["s_g"] == 1.0
    wide = calibrate(cfg, logs, who, n_subjects=4, seed=1, max_iterations=1)
    assert wide.parameters["aim_gain"]["distribution"] == "lognormal"
    assert wide.parameters["aim_gain"]["gsd"] > 1.0


def test_fewer_simulated_subjects_than_logged_ones_is_refused(truth):
    """The logged spread over 4 subjects cannot be placed among 3 simulated ones: refused
    before anything is simulated."""
    cfg, _, logs, who = truth
    with pytest.raises(ValueError, match="at least as many as the 4 logged"):
        calibrate(cfg, logs, who, n_subjects=3, seed=1)
