"""Identification (``wristsim.riglogs.sysid``) and replay (``wristsim.riglogs.replay``) on
synthetic logs.

The simulator writes the logs (``wristsim.riglogs.synthetic``) with known controller and plant
parameters, set to the values the rig's logs show (P about 10.4 A/rad, D about 65 mA/(rad/s),
a lag of 3 periods, Coulomb friction of about 0.03 Nm) and a viscous damping big enough to be
measured.

Tolerances
----------
- Controller, eq. (I1): the log holds exactly the inputs the simulated controller saw (encoder
  angle, torque sample, the velocity its D term used) and the current it produced, and the
  candidate law ``spring_damper`` is the controller's own recursion: the regression is exact up
  to floating point (relative 1e-9), rows the drive clamped excepted (they are left out).
- Plant, eq. (I2), at a 1 kHz log: the motor command is held over ``[kT, (k+1)T)`` while the
  angle derivatives are centred at ``kT``, a lag of ``T/2``. At the fastest motion in the log,
  the rotor's mode against the subject's grip (``sqrt(k_grip / J)/(2 pi)`` <= 60 Hz for the
  population's grip stiffness <= 100 Nm/rad), ``omega T / 2 <= 0.19`` rad: the in-phase error
  of the inertial term is ``1 - cos(0.19) < 2 %``; its quadrature part ``sin(0.19) J omega^2``
  lands on the velocity regressor, where it is compared with ``b``: ``sin(omega T/2) J omega``
  is 5e-5 Nms/rad (0.5 % of ``b = 0.01``) at the movements' ~2 Hz but 0.016 Nms/rad at the
  grip mode's ~35 Hz, so the damping's error is the grip mode's share of the motion times
  160 %: the 20 % bound allows it an eighth. So: ``J`` and ``F_c`` within 5 %, ``b`` within
  20 %. At the rig's 100 Hz the lag is ten times larger and the estimates are
  biased (docs/against-the-paper.md).
- Replay at 1 kHz: the required bound, ``velocity_nrmse < 0.05``; the replay model has no
  inertia in front of the sensor (the logged torque is the transmitted one), so the synthetic
  truth has none either.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import FIRST_READING, HEALTHY_FIRST_READING

from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.riglogs.replay import replay
from wristsim.riglogs.synthetic import simulate_logs
from wristsim.riglogs.sysid import identify_controller, identify_plant
from wristsim.riglogs.writer import write_movement_log
from wristsim.sim.populations import sample_subjects

TRUTH = {"control.kp": 0.4, "control.kd": 0.0025, "control.delay_samples": 3,
         "rig.damping": 0.01, "rig.coulomb_friction": 0.03, "rig.handler_inertia": 0.0}
B = [0.5, 0.3, 0.8, 0.4]
K = [1.0, 0.5, 0.3, 2.0]


def _logs(rate_hz: float, n: int, **extra):
    cfg = load_config(FIRST_READING, overrides={**TRUTH, "control.rate_hz": rate_hz, **extra})
    subjects = sample_subjects(np.random.default_rng(3), n, HEALTHY_FIRST_READING)
    return cfg, simulate_logs(cfg, B[:n], K[:n], subjects, list(range(100, 100 + n)))


@pytest.fixture(scope="module")
def rig_rate():
    """100 Hz like the rig, sensor noise and encoder quantization on."""
    return _logs(100.0, 4)


@pytest.fixture(scope="module")
def fast_rate():
    """1 kHz, ideal encoder, no torque noise: the plant fit's and the replay's own accuracy."""
    return _logs(1000.0, 2, **{"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0})


def test_controller_law_gains_and_lag_recovered(rig_rate):
    cfg, logs = rig_rate
    fit = identify_controller(logs, cfg.rig.torque_constant,
                              current_limit=cfg.rig.current_limit)
    assert (fit.law, fit.gain_map, fit.delay_samples) == ("spring_damper", "SI", 3)
    assert fit.kp == pytest.approx(TRUTH["control.kp"], rel=1e-9)
    assert fit.kd == pytest.approx(TRUTH["control.kd"], rel=1e-9)
    assert fit.r2 == pytest.approx(1.0, abs=1e-9)
    # the runner-up candidates explain less
    others = {k: v for k, v in fit.r2_candidates.items() if k != "spring_damper/SI/3"}
    assert max(others.values()) < fit.r2
    # these movements push the drive to its clamp: without being told the limit, the fit
    # finds it as a plateau the law asks to exceed, and still recovers P
    assert any(np.sum(np.abs(lg.current) >= cfg.rig.current_limit) >= 100 for lg in logs)
    blind = identify_controller(logs, cfg.rig.torque_constant)
    assert blind.clamp_current == pytest.approx(cfg.rig.current_limit, rel=1e-12)
    assert blind.kp == pytest.approx(TRUTH["control.kp"], rel=1e-3)


def test_plant_recovered_at_1khz(fast_rate):
    cfg, logs = fast_rate
    fit = identify_plant(logs, cfg.rig.gear_ratio, cfg.rig.torque_constant)
    assert fit.inertia == pytest.approx(cfg.rig.reflected_rotor_inertia, rel=0.05)
    assert fit.coulomb_friction == pytest.approx(TRUTH["rig.coulomb_friction"], rel=0.05)
    assert fit.damping == pytest.approx(TRUTH["rig.damping"], rel=0.20)
    assert fit.r2 > 0.95
    assert abs(fit.bias) < 0.05 * TRUTH["rig.coulomb_friction"]


def test_replay_of_a_synthetic_log(fast_rate, tmp_path, capsys):
    cfg, logs = fast_rate
    result = replay(cfg, logs[0])
    assert result.velocity_nrmse < 0.05
    assert result.n_windows == int(np.ceil(logs[0].T_total + 1e-9))
    # the CLI reads the same log back from the project's format
    path = tmp_path / "m.csv"
    write_movement_log(path, logs[0])
    overrides = [f"--set={k}={v}" for k, v in TRUTH.items()] + ["--set=control.rate_hz=1000.0"]
    assert main(["replay", str(path), "--json", "--out", str(tmp_path / "r.png"),
                 "--config", str(FIRST_READING), *overrides]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["velocity_nrmse"] == pytest.approx(result.velocity_nrmse, rel=1e-6)
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_sysid_command_on_a_folder(rig_rate, tmp_path, capsys):
    _, logs = rig_rate
    for i, log in enumerate(logs):
        write_movement_log(tmp_path / f"m{i}.csv", log)
    # the logs were made on the first-reading rig (clamp 4.5 A): sysid reads its config
    assert main(["sysid", str(tmp_path), "--json", "--config", str(FIRST_READING)]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("inertia_behind_sensor", "damping", "coulomb_friction", "kp", "kd"):
        assert key in r and f"{key}_sd" in r and f"{key}_ci" in r
    assert r["admittance_law"] == "spring_damper" and r["delay_samples"] == 3
    assert r["kp"] == pytest.approx(TRUTH["control.kp"], rel=1e-9)
    assert 0 < r["plant_r2"] <= 1 and r["controller_r2"] == pytest.approx(1.0, abs=1e-9)
    # the per-file spread beside the median, and the configured clamp these movements reach
    P = TRUTH["control.kp"] / 0.0385 * 1e3
    assert r["P_mA_per_rad_p10_p90"] == pytest.approx([P, P], rel=1e-9)
    assert len(r["D_mA_per_rad_s_p10_p90"]) == 2 and r["controller_n_files"] == len(logs)
    assert r["current_limit"] == 4.5 and r["n_files_at_current_limit"] >= 1
    assert r["current_max_abs"] == pytest.approx(4.5, rel=1e-12)


def test_replay_refuses_a_log_without_current(tmp_path, capsys):
    path = tmp_path / "step.csv"
    path.write_text("q,tau,dt\n0,0.1,1.6e12\n0.01,0.1,10\n")
    assert main(["replay", str(path)]) == 2
    assert "no measured current" in capsys.readouterr().err


@pytest.mark.parametrize("V", [0.3, 1.0, 4.0])
def test_coulomb_equivalent_damping_dissipates_the_same_energy_per_cycle(V):
    """Eq. (F1): integrate both dissipations over one cycle of q = A sin(w t), V = A w."""
    from wristsim.friction import coulomb_equivalent_damping

    Fc, w = 0.0325, 2 * np.pi * 3.0
    t = np.linspace(0.0, 2 * np.pi / w, 200_001)
    qdot = V * np.cos(w * t)
    coulomb = np.trapezoid(Fc * np.sign(qdot) * qdot, t)
    b = coulomb_equivalent_damping(Fc, V)
    viscous = np.trapezoid(b * qdot**2, t)
    # trapezoid on 2e5 intervals: the sign jumps cost O(V dt) of the integral
    assert viscous == pytest.approx(coulomb, rel=1e-4)
