"""The rig loop on the one per-tick loop: SimRig, the emulated rig end to end, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIRST_READING

from hardware.emulator.epos import drive_lag_step
from hardware.loop import GateVerdict, NonPassiveRefused, StartRefused, run_movement
from hardware.rig import SimRig
from hardware.session import RigSession
from wristsim.config import load_config
from wristsim.control import AdmittanceController
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects
from wristsim.sim.task import movement_ticks

SEED = (7, 1, 0)
#: The emulator shares one process (and two busy cores) with the master: a heartbeat thread
#: starved for longer than the rig's 150 ms would trip either side's heartbeat watch, so the
#: tests allow 500 ms (the heartbeat-loss test still checks the detection against it).
HW = {"hardware.heartbeat_consumer_ms": 500}
#: the emulated rig in this process (python-can's virtual bus) and in a child process (a bus
#: over a Unix-domain socket, hardware.emulator.process): real CANopen frames on both
INTERFACES = ("virtual", "unix")


def _subject(seed: int = 1):
    return sample_subjects(np.random.default_rng(seed), 1, "healthy")


def test_simrig_through_the_rig_loop_is_the_simulator(tmp_path):
    """closed_loop over RigPlant(SimRig) is run_movements: same plant, same controller."""
    cfg = load_config(FIRST_READING, overrides={"task.timeout": 3.0, **HW})
    subject = _subject()
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    ref = run_movements(cfg, B, K, subject, [SEED])
    sim = SimRig(cfg, subject, [SEED])
    res = run_movement(cfg, sim, B, K, theta0=sim.angle_now(), realtime=False)
    got = sim.plant.result(np.array([B]), np.array([K]))
    for key in ("tau_rms", "T_total", "t_end"):
        assert getattr(got.metrics, key)[0] == getattr(ref.metrics, key)[0]
    tr = ref.trace.movement(0)
    n = len(tr["t"])                  # the trace's active ticks; the rig logs the end tick too
    assert res.n_ticks == n + 1
    np.testing.assert_array_equal(res.rows["tau"][:n], tr["tau_meas"])
    # the commanded current is the controller's torque over k_t (the plant's record, x k_r)
    np.testing.assert_allclose(res.rows["current_cmd"][:n] * cfg.rig.torque_constant
                               * cfg.rig.gear_ratio, tr["tau_motor"], rtol=1e-12, atol=1e-15)
    assert res.stopped_by == ""


def test_pacing_to_real_time_does_not_change_the_movement():
    """The paced loop (sleep and spin to each slot) computes what the free-running one does;
    only when each tick starts differs (no wall-clock time is asserted)."""
    cfg = load_config(FIRST_READING, overrides={"task.timeout": 0.3})
    subject = _subject()
    runs = []
    for realtime in (False, True):
        sim = SimRig(cfg, subject, [SEED])
        runs.append(run_movement(cfg, sim, 0.5, 1.0, theta0=sim.angle_now(),
                                 realtime=realtime))
    free, paced = runs
    assert paced.n_ticks == free.n_ticks == 31 == movement_ticks(cfg)     # timed out
    assert SimRig(cfg, subject, [SEED]).n_ticks == movement_ticks(cfg)  # the simulator's
    for key in ("q", "qvel", "tau", "current_cmd"):
        np.testing.assert_array_equal(paced.rows[key], free.rows[key])
    assert paced.timing.n == 31


@pytest.mark.parametrize("interface", INTERFACES)
def test_movement_through_the_emulated_rig_matches_the_simulator(tmp_path, interface):
    """A full movement over CANopen against the emulated devices vs the direct simulator.

    The two differ only at the bus: the sensor reports whole strain-gauge counts (each
    torque sample off by at most the calibration's Tz rounding bound d_A), the drive takes
    whole mA (motor torque off by at most 0.5 mA k_t, d_I = 0.5e-3 k_t k_r at the handler),
    and the emulated current loop lags (first order, time constant tau_d: over a period it
    delivers the impulse of a command step Delta i less Delta i tau_d (1 - e^(-T/tau_d)),
    d_L = max |Delta i| k_t k_r tau_d / T). The encoder angle is the simulator's own
    quantized angle, exactly. With d = d_A + d_I + d_L per tick, a stable loop keeps the
    per-tick torque difference of the order of d: its RMS over the movement is asserted
    below G d with a loop-gain allowance G = 3, and |Delta tau_rms| <= RMS(Delta tau)
    (Minkowski). T_total is decided on the encoder angle in both (the rig's task on the
    angle from the bus, the simulator's on the true angle, within half an encoder step):
    equal within one period per target, 2 T.
    """
    cfg = load_config(FIRST_READING, overrides={**HW, "hardware.interface": interface})
    subject = _subject()
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    ref = run_movements(cfg, B, K, subject, [SEED])
    assert ref.metrics.completed[0]
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "healthy#1",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, realtime=False) as session:
        run = session.movement(B, K, tmp_path / "m.csv", meta, subject=subject, rng=[SEED])
        cal = session.rig.calibration
    res = run.result
    assert res.stopped_by == ""
    f = res.outcome_fields()
    assert f["completed"]
    T = cfg.control.period
    assert abs(f["T_total"] - ref.metrics.T_total[0]) <= 2 * T + 1e-9
    rig = cfg.rig
    d_a = cal.tz_rounding_bound
    d_i = 0.5e-3 * rig.torque_constant * rig.gear_ratio
    di = np.abs(np.diff(res.rows["current_cmd"]))
    d_l = np.nanmax(di) * rig.torque_constant * rig.gear_ratio * cfg.hardware.drive_lag / T
    d = d_a + d_i + d_l
    tr = ref.trace.movement(0)
    n = min(res.n_ticks, len(tr["t"]))
    diff_rms = float(np.sqrt(np.mean((res.rows["tau"][:n] - tr["tau_meas"][:n]) ** 2)))
    print(f"RMS torque difference {diff_rms:.3g} Nm; d_A {d_a:.3g}, d_I {d_i:.3g}, "
          f"d_L {d_l:.3g} Nm; tau_rms {f['tau_rms']:.6f} vs {ref.metrics.tau_rms[0]:.6f} Nm")
    assert diff_rms <= 3 * d, (diff_rms, d_a, d_i, d_l)
    assert abs(f["tau_rms"] - ref.metrics.tau_rms[0]) <= diff_rms + 1e-12
    assert abs(f["tau_rms"] - ref.metrics.tau_rms[0]) <= 3 * d


@pytest.mark.parametrize("interface", INTERFACES)
@pytest.mark.parametrize("delay", [1, 3])
def test_the_loops_lag_is_the_configured_one_on_the_bus_too(tmp_path, delay, interface):
    """On a CAN rig the configured ``control.delay_samples`` is the rig's own lag (the
    identified one), so the master must not add it again: it sends at once what the
    controller with no software delay computes from the tick's sample (within the drive's
    whole-mA rounding, 0.5 mA), and the drive brings the lag (the measured current, sampled
    at the SYNC after the period it was applied in, is the command of d + 1 rows before; the
    current loop's lag, e^(-T/tau_d) ~ e^-50, is below the mA rounding). Before this, the
    master queued d periods itself on top of the rig's own."""
    cfg = load_config(FIRST_READING, overrides={**HW, "control.delay_samples": delay,
                                                "task.timeout": 2.0,
                                                "hardware.interface": interface})
    B, K = cfg.optim.fixed_B, cfg.optim.fixed_K
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "healthy#1",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, realtime=False) as session:
        assert session.rig.own_delay_samples == delay
        run = session.movement(B, K, tmp_path / "m.csv", meta, subject=_subject(), rng=[SEED])
    rows = run.result.rows
    n = run.result.n_ticks - 1                       # the last row is the stop's
    ctrl = AdmittanceController(cfg, B, K, delay_samples=0)
    ctrl.reset(rows["q"][0])
    sent = np.array([ctrl.step(q, tau)[0] for q, tau in zip(rows["q"][:n], rows["tau"][:n],
                                                            strict=True)])
    sent /= cfg.rig.torque_constant
    assert np.abs(rows["current_cmd"][:n] - sent).max() <= 0.5e-3 + 1e-12
    assert np.ptp(rows["current_cmd"][:n]) > 0.02     # the command moved
    lag = delay + 1
    np.testing.assert_allclose(rows["current"][lag:n], rows["current_cmd"][:n - lag],
                               atol=0.5e-3 + 1e-12)
    assert np.abs(rows["current"][lag - 1:n - 1] - rows["current_cmd"][:n - lag]).max() > 0.005


def test_drive_lag_step_against_the_first_order_solution():
    """Eq. (E1) against a fine integration of di/dt = (i_s - i)/tau."""
    i0, i_s, T, tau = 0.3, -1.2, 0.01, 0.002
    t = np.linspace(0.0, T, 200001)
    i = i_s + (i0 - i_s) * np.exp(-t / tau)
    mean, end = drive_lag_step(i0, i_s, T, tau)
    assert end == pytest.approx(i[-1], rel=1e-12)
    assert mean == pytest.approx(np.trapezoid(i, t) / T, rel=1e-8)
    assert drive_lag_step(i0, i_s, T, 0.0) == (i_s, i_s)


@pytest.mark.parametrize("interface", INTERFACES)
def test_non_passive_gains_are_refused_before_any_frame(tmp_path, interface):
    """No current set value, not even a start-up frame, for a non-passive controller."""
    cfg = load_config(FIRST_READING, overrides={**HW, "hardware.interface": interface})
    B, K = 1e-4, 1e-3                   # outside the sampled boundary
    from wristsim.passivity import margin

    assert float(margin(cfg, B, K)) < 0
    subject = _subject()
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, realtime=False) as session:
        n_before = len(session.bench.recorder.snapshot())
        with pytest.raises(NonPassiveRefused):
            session.movement(B, K, tmp_path / "m.csv", meta, subject=subject, rng=[SEED])
        session.rig.angle_now()          # SDO round trip: every frame sent has been seen
        frames = session.bench.recorder.snapshot()[n_before:]
        rpdo = 0x200 + cfg.hardware.epos_node_id
        assert not [f for f in frames if f.can_id == rpdo]
        assert not [f for f in frames if f.can_id == 0x80]          # no SYNC either
        assert session.bench.epos.state == "SWITCH ON DISABLED"
    assert not (tmp_path / "m.csv").exists()


def test_start_away_from_neutral_is_refused():
    cfg = load_config(FIRST_READING, overrides={"hardware.start_tolerance": 0.01})
    subject = _subject()
    sim = SimRig(cfg, subject, [SEED])
    with pytest.raises(StartRefused):
        run_movement(cfg, sim, 0.5, 1.0, theta0=0.02, realtime=False)
    assert sim.plant._ticks == 0


def test_the_gains_are_checked_once_per_rig_movement(tmp_path, monkeypatch, capsys):
    """One passivity margin per movement: the session's (or the command line's, before the
    bus opens) is the one the loop refuses on and the log records."""
    import hardware.loop
    from wristsim.cli.main import main
    from wristsim.passivity import margin

    calls = []

    def counted(*args, **kw):                     # the real margin, counted
        calls.append(args[1:3])
        return margin(*args, **kw)

    monkeypatch.setattr(hardware.loop, "margin", counted)
    cfg = load_config(FIRST_READING, overrides={**HW, "task.timeout": 0.2})
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, realtime=False) as session:
        run = session.movement(0.5, 1.0, tmp_path / "m.csv", meta, subject=_subject(),
                               rng=[SEED])
    assert calls == [(0.5, 1.0)]
    assert run.margin == float(margin(cfg, 0.5, 1.0)) and run.result.stopped_by == ""
    calls.clear()
    code = main(["rig", "trial", "--gains", "0.5", "1.0", "--interface", "virtual", "--auto",
                 "--json", "--log", str(tmp_path / "t.csv"), "--set", "task.timeout=0.2",
                 "--set", "hardware.heartbeat_consumer_ms=500"])
    assert code == 0, capsys.readouterr().err
    assert calls == [(0.5, 1.0)]
    # a verdict passed in is still refused if not admitted (gains other than the configured
    # benchmark, which the gate lets through: tests/test_defaults.py), and must be on the
    # gains it is passed with
    sim = SimRig(cfg, _subject(), [SEED])
    rejected = GateVerdict(0.5, 1.1, cfg.passivity.criterion, -1e-3, False, False)
    with pytest.raises(NonPassiveRefused):
        run_movement(cfg, sim, 0.5, 1.1, theta0=0.0, realtime=False, verdict=rejected)
    passive = GateVerdict(0.5, 1.1, cfg.passivity.criterion, 1e-3, False, False)
    with pytest.raises(ValueError, match="not on"):
        run_movement(cfg, sim, 0.5, 1.0, theta0=0.0, realtime=False, verdict=passive)
    assert sim.plant._ticks == 0


def test_the_gate_is_one_verdict():
    """On the defaults (criterion client): the benchmark is rejected by the criterion yet
    admitted and marked (the one let through); a pair the criterion accepts is admitted
    unmarked; any other rejected pair is refused unless the operator allows it, and then it is
    admitted unmarked (the override is the operator's, not the benchmark's)."""
    from hardware.loop import gate

    cfg = load_config()
    B0, K0 = cfg.optim.fixed_B, cfg.optim.fixed_K
    bench = gate(cfg, B0, K0)
    assert not bench.passive and bench.benchmark and bench.let_through and bench.admitted
    assert "let through the gate" in bench.note and cfg.passivity.criterion in bench.note
    ok = gate(cfg, 0.6, 0.15)
    assert ok.passive and not ok.let_through and ok.note is None
    with pytest.raises(NonPassiveRefused, match="refused before any motion"):
        gate(cfg, 0.1, 1.0)
    forced = gate(cfg, 0.1, 1.0, allow_non_passive=True)
    assert not forced.passive and forced.admitted and not forced.let_through
    assert forced.note is None
    allowed_bench = gate(cfg, B0, K0, allow_non_passive=True)
    assert not allowed_bench.let_through            # allowed: not marked as let through
