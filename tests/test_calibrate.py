"""Calibration and prediction on synthetic benchmark logs from a known population.

``healthy`` subjects make synthetic benchmark movements at the preset's fixed gains and at known
task targets (``wristsim.synthetic``); ``calibrate`` sees only those logs. It must (a) bring
the simulated benchmark means inside the logs' 95 % CIs, and (b) recover the known targets:
the measured plateau of a movement is where the subject held inside the band, within the
band's half-width ``task.tolerance`` of the target, and the calibrated target is the measured
mean times ``s_a``, so it must land within one tolerance of the truth.
``predict`` must then return, for each logged movement, the mean of its simulated subjects.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from wristsim.calibrate import calibrate, measure_task, session_subjects, write_population
from wristsim.cli import main
from wristsim.config import MODELS_DIR, load_config
from wristsim.logs import write_movement_log
from wristsim.subjects import load_population
from wristsim.synthetic import simulate_logs

PRESET = MODELS_DIR / "params" / "presets" / "paper-2021.toml"
TRUE_FLEXION, TRUE_EXTENSION = 0.30, -0.15


@pytest.fixture(scope="module")
def truth():
    """12 benchmark movements of 4 ``healthy`` subjects at known task targets."""
    cfg = load_config(PRESET, overrides={"task.target_flexion": TRUE_FLEXION,
                                         "task.target_extension": TRUE_EXTENSION})
    worlds, who = session_subjects("healthy", 4, 3, np.random.default_rng(5))
    logs = simulate_logs(cfg, cfg.optim.fixed_B, cfg.optim.fixed_K, worlds,
                         list(range(len(worlds))))
    return cfg, "healthy", logs, [f"S{i}" for i in who]


def test_calibrate_recovers_the_known_targets(truth, tmp_path):
    cfg, _, logs, who = truth
    result = calibrate(cfg, logs, who, n_subjects=4, n_movements=3, seed=1, progress=None)
    assert result.passed
    for name in ("tau_rms", "T_total"):
        c = result.compare[name]
        assert c["logged_ci"][0] <= c["sim_mean"] <= c["logged_ci"][1]
    tol = cfg.task.tolerance
    assert result.task["target_flexion"] == pytest.approx(TRUE_FLEXION, abs=tol)
    assert result.task["target_extension"] == pytest.approx(TRUE_EXTENSION, abs=tol)
    # the measured plateaus themselves lie within the band of the targets they held
    m = measure_task(logs, who, cfg.task.hold_time)
    assert np.all(np.abs(m.flexion - TRUE_FLEXION) <= tol)
    out = tmp_path / "cal.toml"
    write_population(out, result, name="cal", provenance="test")
    assert load_population(out).parameters["reaction_time"].loc == pytest.approx(
        result.parameters["reaction_time"]["mean"], rel=1e-12)


def test_predict_averages_the_simulated_subjects(truth, tmp_path, capsys):
    _, pop, logs, _ = truth
    root = tmp_path / "logs"
    root.mkdir()
    for i, log in enumerate(logs[:2]):
        meta = {**log.metadata, "subject": "S0", "mode": "fixed", "generation": "0",
                "individual": str(i)}
        write_movement_log(root / f"m{i}.csv", type(log)(**{**log.__dict__, "metadata": meta}))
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
