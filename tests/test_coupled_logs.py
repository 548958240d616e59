"""``wristsim logs coupled``: the coupled criterion on logged gains and the blow-up rule (L1),
on synthetic logs with known truth: simulated movements, a growing oscillation, a run noisy
throughout and a step in the high-frequency torque."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.coupled import coupled_verdict
from wristsim.riglogs.coupled_logs import GROWTH_RATIO, blew_up, hf_growth
from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.synthetic import simulate_logs
from wristsim.riglogs.writer import write_movement_log
from wristsim.sim.populations import sample_subjects

CFG = load_config()
T = CFG.control.period


def _log(tau: np.ndarray, qvel: np.ndarray | None = None) -> MovementLog:
    n = tau.size
    t = np.arange(n) * T
    return MovementLog(t=t, q=np.zeros(n), qvel=np.zeros(n) if qvel is None else qvel,
                       tau=tau, current=None, current_cmd=None, period=np.full(n, T))


def test_a_growing_oscillation_blows_up_and_noise_or_a_step_does_not():
    rng = np.random.default_rng(0)
    n = 500                                          # 5 s at 100 Hz
    t = np.arange(n) * T
    noise = 0.001 * rng.standard_normal(n)
    # an oscillation at 8 Hz growing by rho = 1.02 per period from 1 mNm
    growing = noise + 1e-3 * 1.02 ** np.arange(n) * np.sin(2 * np.pi * 8 * t)
    assert blew_up(CFG, _log(growing))
    assert hf_growth(_log(growing)) == pytest.approx(1.02**100, rel=0.15)
    # ten times the noise throughout (the noisy shared run): not a blow-up
    assert not blew_up(CFG, _log(10 * noise))
    assert hf_growth(_log(10 * noise)) == pytest.approx(1.0, abs=0.3)
    # a step at 2 s (a subject gripping harder once moving) stays a step
    step = noise * np.where(t < 2.0, 1.0, 8.0)
    assert not blew_up(CFG, _log(step))
    # a velocity above the task's limit is a blow-up whatever the torque
    fast = np.zeros(n)
    fast[-3] = 1.5 * CFG.task.velocity_limit
    assert blew_up(CFG, _log(noise, fast))
    assert GROWTH_RATIO < 1.02**100 and GROWTH_RATIO > 1.5


def test_logs_coupled_on_simulated_logs(tmp_path, capsys):
    """Every simulated movement is reported once with the criterion's own verdict; copies
    are left out; the figure is written; nothing blew up in these stable movements."""
    B, K = [0.5, 0.1, 0.6], [1.0, 0.05, 0.15]
    subjects = sample_subjects(np.random.default_rng(1), 3, "healthy")
    logs = simulate_logs(CFG, B, K, subjects, [11, 12, 13])
    for i, lg in enumerate(logs):
        write_movement_log(tmp_path / f"m{i}.csv", lg)
    fig = tmp_path / "fig" / "logged.png"
    assert main(["logs", "coupled", str(tmp_path), "--json", "--controller", "all",
                 "--figure", str(fig)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 3 and fig.stat().st_size > 10_000
    want = coupled_verdict(CFG, np.array(B), np.array(K)).margin
    got = {(r["B_y"], r["K_y"]): r for r in rows}
    for b, k, m in zip(B, K, want, strict=True):
        r = got[(b, k)]
        assert r["margin"] == pytest.approx(float(m), rel=1e-12)
        assert r["false_alarm"] == (m < 0 and not r["blew_up"])
        assert len(r["worst_human"]) == 5


def test_logs_coupled_bad_figure_path_is_one_error(tmp_path, capsys):
    assert main(["logs", "coupled", str(tmp_path), "--figure", str(tmp_path / "f.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
