"""The movement task's state machine and metrics, driven by constructed trajectories.

No MuJoCo: every test builds q(t), qdot(t) and tau(t) on the controller's tick grid and
derives the expected outcome from the task's documented rules (wristsim.sim.task docstring) and
the default parameters (models/params/task.toml), read from the config, never copied.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIRST_READING

from wristsim.config import load_config
from wristsim.sim.human import minimum_jerk
from wristsim.sim.task import REASONS, Task, energy_bound_exceeded, movement_ticks


@pytest.fixture(scope="module")
def cfg():
    return load_config(FIRST_READING)


def _drive(cfg, q, qd, tau, targets=None):
    """Run a Task over constructed signals of shape (N, n_ticks); return it."""
    q, qd, tau = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, tau))
    task = Task(cfg, q.shape[0], targets)
    T = cfg.control.period
    for k in range(q.shape[1]):
        task.update(k * T, q[:, k], qd[:, k], tau[:, k])
        if task.done.all():
            break
    return task


def _ticks(cfg, seconds):
    return round(seconds / cfg.control.period)


def _first(mask):
    """Index of the first True (the expected tick), or a clear failure."""
    idx = np.flatnonzero(mask)
    assert idx.size, "the constructed signal never meets the condition"
    return int(idx[0])


def _ramp_hold(t, t0, q0, q1, speed):
    """q moves from q0 at t0 to q1 at constant speed, then holds; returns q, qdot."""
    dur = abs(q1 - q0) / speed
    s = np.clip((t - t0) / dur, 0.0, 1.0)
    q = q0 + (q1 - q0) * s
    qd = np.where((t >= t0) & (t < t0 + dur), np.sign(q1 - q0) * speed, 0.0)
    return q, qd


def _two_holds(cfg, t, t_flex=0.303, t_ext=3.503, speed=1.6):
    """Flexion ramp at t_flex, hold; extension ramp at t_ext (after the first hold), hold."""
    c = cfg.task
    q1, qd1 = _ramp_hold(t, t_flex, 0.0, c.target_flexion, speed)
    q2, qd2 = _ramp_hold(t, t_ext, 0.0, c.target_extension - c.target_flexion, 2 * speed)
    return q1 + q2, qd1 + qd2


# -- completion and the hold -----------------------------------------------------------------

def test_completes_after_two_holds_at_the_expected_time(cfg):
    c, T = cfg.task, cfg.control.period
    t = np.arange(_ticks(cfg, c.timeout) + 1) * T
    q, qd = _two_holds(cfg, t)
    # Expected, from the rules: the marker enters the flexion band at the first tick with
    # |q - target| <= tolerance and must stay hold_time; the extension target then appears
    # and the same again. A hold that starts at tick k_in is complete at the first tick at
    # which hold_time has elapsed since then: k_in + hold_time / T.
    hold = _ticks(cfg, c.hold_time)
    k_in1 = _first(np.abs(q - c.target_flexion) <= c.tolerance)
    k_done1 = k_in1 + hold
    assert np.all(np.abs(q[k_in1:k_done1 + 1] - c.target_flexion) <= c.tolerance)
    k_in2 = k_done1 + 1 + _first(np.abs(q[k_done1 + 1:] - c.target_extension) <= c.tolerance)
    k_done2 = k_in2 + hold
    assert np.all(np.abs(q[k_in2:] - c.target_extension) <= c.tolerance)
    # the construction is what it says: the holds do not start at tick boundaries by luck
    assert k_in2 * T > 3.503 and k_done2 * T < c.timeout

    task = _drive(cfg, q, qd, np.zeros_like(q))
    m = task.metrics()
    assert m.completed[0] and not m.unstable[0] and m.reason[0] == ""
    # the hold must really have lasted hold_time in the band, not hold_time - T
    assert m.T_total[0] == pytest.approx(k_done2 * T, abs=1e-9), (
        f"T_total {m.T_total[0]:.4f} s, expected {k_done2 * T:.4f} s "
        f"(each hold of {c.hold_time} s starting at the first tick in the band)")
    assert m.t_end[0] == m.T_total[0]


def _flexion_hold(cfg):
    """A ramp into the flexion band and a hold there: ``(hold ticks, base q, base qd, tick of
    the first entry, an angle just outside the band)``."""
    c, T = cfg.task, cfg.control.period
    t = np.arange(_ticks(cfg, 2 * c.hold_time + 3.0)) * T
    base, base_d = _ramp_hold(t, 0.303, 0.0, c.target_flexion, 1.6)
    k_in = _first(np.abs(base - c.target_flexion) <= c.tolerance)
    return _ticks(cfg, c.hold_time), base, base_d, k_in, c.target_flexion + 1.1 * c.tolerance


def _first_hold_done(cfg, q, qd):
    """The tick at which each world (rows of q, qd) completes the first target."""
    T, n_w = cfg.control.period, q.shape[0]
    task = Task(cfg, n_w)
    done_at = np.full(n_w, -1)
    for k in range(q.shape[1]):
        task.update(k * T, q[:, k], qd[:, k], np.zeros(n_w))
        done_at = np.where((done_at < 0) & (task.phase >= 1), k, done_at)
    return done_at


def test_leaving_the_band_resets_the_dwell(cfg):
    # World 0 stays in the flexion band; world 1 is the same but steps just outside the band
    # for one tick after 150 ticks of dwell; world 2 steps out one tick before the hold
    # would complete. Whatever the hold convention, a reset means each interrupted world
    # completes the first hold exactly (tick of re-entry - tick of first entry) later.
    hold, base, base_d, k_in, out = _flexion_hold(cfg)
    q = np.tile(base, (3, 1))
    for w, k_out in ((1, k_in + 150), (2, k_in + hold - 1)):
        assert base[k_out] == cfg.task.target_flexion
        q[w, k_out] = out
    done_at = _first_hold_done(cfg, q, np.tile(base_d, (3, 1)))
    assert np.all(done_at > 0)
    assert done_at[1] - done_at[0] == 151
    assert done_at[2] - done_at[0] == hold


def test_the_games_gauge_drains_outside_the_band_and_never_below_empty(cfg):
    """``hold_rule = "gauge"``: outside the band the gauge drains one tick per tick (the game's
    0.04 per 0.05 s both ways), so an exit of m ticks after d ticks inside delays completion
    by 2 m ticks (m out, m to refill) when m <= d, and by m + d when the gauge runs empty
    (it then restarts from empty); a continuous hold would restart from the re-entry."""
    g = cfg.with_overrides({"task.hold_rule": "gauge"})
    hold, base, base_d, k_in, out = _flexion_hold(g)
    q = np.tile(base, (3, 1))
    # world 1: 20 ticks out after 50 in (delay 40); world 2: 80 out after 30 in (delay 110)
    for w, start, m in ((1, k_in + 50, 20), (2, k_in + 30, 80)):
        assert np.all(base[start:start + m] == g.task.target_flexion)
        q[w, start:start + m] = out
    qd = np.tile(base_d, (3, 1))
    done_at = _first_hold_done(g, q, qd)
    assert done_at[1] - done_at[0] == 2 * 20
    assert done_at[2] - done_at[0] == 80 + 30
    # a world that never leaves completes where the continuous hold does
    k_cont = _first_hold_done(cfg, q[:1], qd[:1])[0]
    assert k_cont == done_at[0] and k_cont - k_in == hold


def test_drawn_targets_are_uniform_within_the_spread_and_seeded(cfg):
    """``task.target_spread``: each world's two targets uniform within +-spread of the
    configured ones (the game's draw), from the world's own stream: the same seeds give the
    same targets whatever the batch; over 4000 worlds the mean and the sd are the uniform's
    within 4 standard errors, and no draw leaves the interval."""
    from wristsim.noise import world_streams
    from wristsim.sim.task import draw_targets

    spread = 0.0873
    g = cfg.with_overrides({"task.target_spread": spread})
    n = 4000
    tg = draw_targets(g, world_streams(list(range(n)), n, 1)[0])
    centre = np.array([g.task.target_flexion, g.task.target_extension])
    d = tg - centre
    assert np.all(np.abs(d) <= spread)
    sd = spread / np.sqrt(3.0)
    assert np.all(np.abs(d.mean(axis=0)) <= 4 * sd / np.sqrt(n))
    # the sample variance of a uniform: var(s^2) = (mu4 - sd^4) / n, mu4 = spread^4 / 5
    se_var = np.sqrt((spread**4 / 5 - sd**4) / n)
    assert np.all(np.abs(d.var(axis=0) - sd**2) <= 4 * se_var)
    again = draw_targets(g, world_streams(list(range(10, 20)), 10, 1)[0])
    np.testing.assert_array_equal(again, tg[10:20])
    fixed = draw_targets(cfg, world_streams(list(range(5)), 5, 1)[0])
    np.testing.assert_array_equal(fixed, np.tile(centre, (5, 1)))


def test_zero_hold_time_still_requires_reaching_the_target(cfg):
    # hold_time = 0 is allowed by the config schema ([0, 60] s): reaching the band completes
    # the target at once, but a marker that never reaches it must not complete anything.
    zero = cfg.with_overrides({"task.hold_time": 0.0})
    n = 50
    task = _drive(zero, np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n)))
    assert not task.metrics().completed[0]
    assert task.phase[0] == 0


# -- the torque metric -----------------------------------------------------------------------

def test_tau_rms_of_a_constant_torque_is_that_torque(cfg):
    # The RMS of tau(t) = c over [0, T_end] is |c| exactly, whatever T_end is.
    c, T = cfg.task, cfg.control.period
    t = np.arange(_ticks(cfg, c.timeout) + 1) * T
    q, qd = _two_holds(cfg, t)
    # constant torque: the observer's energy is tau0 (q - q0) >= -0.8 tau0 > -energy_bound
    tau0 = 0.0437
    tau = np.full_like(q, tau0)
    assert np.all(np.cumsum(T * tau * qd) > -c.energy_bound)
    m = _drive(cfg, q, qd, tau).metrics()
    assert m.completed[0]
    assert m.tau_rms[0] == pytest.approx(tau0, rel=1e-12)
    assert m.tau_rms_measured[0] == m.tau_rms[0]


def test_tau_rms_of_an_offset_sinusoid(cfg):
    # tau = a0 + a1 cos(2 pi t / P) over whole periods P: RMS^2 = a0^2 + a1^2 / 2. The
    # movement runs to the timeout (the marker never moves), whose duration is a whole
    # number of periods; the unpenalized RMS is tau_rms_measured.
    c, T = cfg.task, cfg.control.period
    period = 50 * T
    assert abs(c.timeout / period - round(c.timeout / period)) < 1e-9
    t = np.arange(_ticks(cfg, c.timeout) + 1) * T
    a0, a1 = 0.05, 0.2
    tau = a0 + a1 * np.cos(2 * np.pi * t / period)
    m = _drive(cfg, np.zeros_like(t), np.zeros_like(t), tau).metrics()
    assert m.reason[0] == "timeout"
    assert m.t_end[0] == pytest.approx(c.timeout, abs=1e-9)
    assert m.tau_rms_measured[0] == pytest.approx(np.sqrt(a0**2 + a1**2 / 2), rel=1e-9)


# -- instability detection -------------------------------------------------------------------

def _scenarios(cfg):
    """Constructed worlds: name -> (q, qdot, tau, expected reason, expected end tick)."""
    c, T = cfg.task, cfg.control.period
    n = _ticks(cfg, c.timeout) + 1
    t = np.arange(n) * T
    lim = cfg.rig.range_of_motion - c.rom_margin
    zero = np.zeros(n)
    out = {}

    # range of motion: a slow ramp (0.5 rad/s) that passes the flexion band in 0.32 s
    # (shorter than the hold) and reaches the stop margin
    v = 0.5
    q, qd = _ramp_hold(t, 0.0033, 0.0, 1.39, v)
    out["rom"] = (q, qd, zero, "range_of_motion", _first(np.abs(q) >= lim))

    # velocity: at rest, then 25 rad/s > velocity_limit from t = 1.0033 s
    qd = np.where(t >= 1.0033, 1.25 * c.velocity_limit, 0.0)
    q = np.cumsum(qd) * T
    out["velocity"] = (q, qd, zero, "velocity", _first(np.abs(qd) > c.velocity_limit))

    # oscillation: 5 Hz, 3 rad/s peak (q amplitude ~0.1 rad, far from the targets): the
    # oscillation_reversals-th sign change of qdot, all within oscillation_window
    f, V, phi = 5.0, 3.0 * c.oscillation_velocity, np.pi / 7
    qd = V * np.sin(2 * np.pi * f * t + phi)
    q = V / (2 * np.pi * f) * (np.cos(phi) - np.cos(2 * np.pi * f * t + phi))
    rev = np.flatnonzero(np.sign(qd[1:]) != np.sign(qd[:-1])) + 1
    k_osc = int(rev[c.oscillation_reversals - 1])
    assert (k_osc - rev[0]) * T <= c.oscillation_window
    out["oscillation"] = (q, qd, zero, "oscillation", k_osc)

    # energy: the robot returns power 0.077 W (tau qdot < 0) while moving slowly
    qd = np.full(n, 0.1)
    q = 0.1 * t
    tau = np.full(n, -0.77)
    energy = np.cumsum(T * tau * qd)
    out["energy"] = (q, qd, tau, "energy", _first(energy < -c.energy_bound))

    # timeout: nothing happens
    out["timeout"] = (zero, zero, zero, "timeout", n - 1)

    # first listed wins: at one tick several conditions start at once
    k0 = _ticks(cfg, 1.5)
    spike = (t == t[k0]).astype(float)
    q_rom = np.where(t >= t[k0], lim + 0.005, 0.0)
    out["rom+velocity+energy"] = (q_rom, 30.0 * spike, -100.0 * spike, "range_of_motion", k0)
    out["velocity+energy"] = (zero, 30.0 * spike, -100.0 * spike, "velocity", k0)
    q, qd, _, _, _ = out["oscillation"]
    kick = np.where(np.arange(n) == k_osc, -1000.0 * np.sign(qd), 0.0)
    assert T * kick[k_osc] * qd[k_osc] < -c.energy_bound
    out["oscillation+energy"] = (q, qd, kick, "oscillation", k_osc)
    tau_end = np.where(np.arange(n) == n - 1, -1000.0, 0.0)
    assert T * tau_end[-1] * 0.01 < -c.energy_bound
    out["energy+timeout"] = (zero, np.full(n, 0.01), tau_end, "energy", n - 1)
    return out


def test_each_stop_condition_triggers_at_its_tick_and_first_listed_wins(cfg):
    T = cfg.control.period
    sc = _scenarios(cfg)
    names = list(sc)
    q = np.stack([sc[k][0] for k in names])
    qd = np.stack([sc[k][1] for k in names])
    tau = np.stack([sc[k][2] for k in names])
    m = _drive(cfg, q, qd, tau).metrics()
    for i, name in enumerate(names):
        _, _, _, reason, k_end = sc[name]
        assert m.reason[i] == reason, name
        assert m.t_end[i] == pytest.approx(k_end * T, abs=1e-9), name
        assert m.unstable[i] == (reason != "timeout"), name
        assert not m.completed[i], name
    assert set(m.reason) <= set(REASONS)


def test_human_like_movements_are_not_oscillation(cfg):
    # (a) Minimum-jerk flexion and extension with holds and a 0.3 rad/s, 9 Hz physiological
    # tremor on top: it completes. (b) A slow 1 Hz back-and-forth at 2.5 rad/s peak (2
    # reversals per second) and (c) a 6 Hz tremor below oscillation_velocity both run to
    # the timeout without an oscillation stop.
    c, T = cfg.task, cfg.control.period
    n = _ticks(cfg, c.timeout) + 1
    t = np.arange(n) * T
    x1, v1, _ = minimum_jerk(t, 0.25, 0.6, 0.0, 0.0, 0.0, c.target_flexion)
    x2, v2, _ = minimum_jerk(t, 3.6, 0.8, 0.0, 0.0, 0.0, c.target_extension - c.target_flexion)
    w9 = 2 * np.pi * 9.0
    q_a = x1 + x2 + 0.3 / w9 * np.sin(w9 * t)
    qd_a = v1 + v2 + 0.3 * np.cos(w9 * t)
    assert np.abs(qd_a).max() > c.oscillation_velocity       # it does move fast
    w1 = 2 * np.pi * 1.0
    q_b, qd_b = 0.4 * np.sin(w1 * t), 0.4 * w1 * np.cos(w1 * t)
    assert np.abs(qd_b).max() > c.oscillation_velocity
    w6 = 2 * np.pi * 6.0
    V = 0.8 * c.oscillation_velocity
    q_c, qd_c = V / w6 * np.sin(w6 * t), V * np.cos(w6 * t)
    q = np.stack([q_a, q_b, q_c])
    qd = np.stack([qd_a, qd_b, qd_c])
    m = _drive(cfg, q, qd, np.zeros_like(q)).metrics()
    assert m.completed[0], m.reason[0]
    assert list(m.reason[1:]) == ["timeout", "timeout"]


def test_a_stopped_world_is_frozen(cfg):
    # After a world stops, later samples change neither its metrics nor its torque sum.
    T = cfg.control.period
    sc = _scenarios(cfg)
    q, qd, tau, _, k_end = sc["velocity"]
    task = _drive(cfg, q[None, :k_end + 1], qd[None, :k_end + 1], tau[None, :k_end + 1])
    before = task.metrics()
    for k in range(k_end + 1, k_end + 30):
        task.update(k * T, [0.8], [-50.0], [3.0])
    after = task.metrics()
    for field in ("tau_rms", "T_total", "t_end", "tau_rms_measured"):
        np.testing.assert_array_equal(getattr(after, field), getattr(before, field))
    assert after.reason[0] == before.reason[0] == "velocity"


# -- penalties -------------------------------------------------------------------------------

def test_penalties(cfg):
    c, T, rig = cfg.task, cfg.control.period, cfg.rig
    cap = rig.gear_ratio * rig.torque_constant * rig.current_limit   # k_r k_t I_max [Nm]
    sc = _scenarios(cfg)
    n = len(sc["timeout"][0])
    t = np.arange(n) * T
    q_ok, qd_ok = _two_holds(cfg, t)
    q_v, qd_v, _, _, k_v = sc["velocity"]
    big = 3.0 * cap                                   # measured RMS above the cap
    q = np.stack([q_ok, q_v, q_v, np.zeros(n)])
    qd = np.stack([qd_ok, qd_v, qd_v, np.zeros(n)])
    tau = np.stack([np.full(n, 0.05), np.zeros(n), np.full(n, big), np.full(n, 0.02)])
    assert np.all(np.cumsum(T * tau * qd, axis=1) > -c.energy_bound)   # observer quiet
    m = _drive(cfg, q, qd, tau).metrics()
    # completed: measured values, no penalty
    assert m.completed[0]
    assert m.T_total[0] == m.t_end[0] and m.tau_rms[0] == m.tau_rms_measured[0]
    # unstable with a small measured torque: T_total = timeout, tau_rms = cap
    assert m.reason[1] == "velocity" and m.unstable[1]
    assert m.T_total[1] == c.timeout
    assert m.t_end[1] == pytest.approx(k_v * T, abs=1e-9)
    assert m.tau_rms_measured[1] == 0.0 and m.tau_rms[1] == cap
    # unstable with a large measured torque: the measured one is kept
    assert m.reason[2] == "velocity"
    assert m.tau_rms_measured[2] > cap and m.tau_rms[2] == m.tau_rms_measured[2]
    # timeout: not unstable, but penalized the same way
    assert m.reason[3] == "timeout" and not m.unstable[3] and not m.completed[3]
    assert m.T_total[3] == c.timeout and m.tau_rms[3] == cap
    recs = m.as_records()
    assert [r["reason"] for r in recs] == ["", "velocity", "velocity", "timeout"]
    assert [r["unstable"] for r in recs] == [False, True, True, False]


def test_targets_must_fit_inside_the_range_of_motion(cfg):
    lim = cfg.rig.range_of_motion - cfg.task.rom_margin
    with pytest.raises(ValueError):
        Task(cfg, 1, [[lim, -0.5]])
    Task(cfg, 1, [[lim - cfg.task.tolerance - 0.01, -0.5]])


# -- the shared definitions: the energy bound and the tick count ------------------------------

def test_energy_bound_is_strictly_below_minus_the_bound(cfg):
    b = cfg.task.energy_bound
    assert energy_bound_exceeded(cfg, -b - 1e-12) is True
    assert energy_bound_exceeded(cfg, -b) is False              # reaching it is not enough
    assert energy_bound_exceeded(cfg, 0.0) is False
    np.testing.assert_array_equal(energy_bound_exceeded(cfg, [-2 * b, -b, b]),
                                  [True, False, False])
    # the task's "energy" stop is that test: a world returning energy at a constant rate
    # stops at the first tick the observer's E_k (eq. T2) is below -bound, not one earlier
    T = cfg.control.period
    n = _ticks(cfg, 2.0)
    tau, qd = np.full(n, -0.5), np.full(n, 1.0)
    energy = np.cumsum(T * tau * qd)
    k = _first(energy_bound_exceeded(cfg, energy))
    task = _drive(cfg, np.zeros(n), qd, tau)
    assert REASONS[task.reason_code[0]] == "energy"
    assert task.t_end[0] == pytest.approx(k * T, abs=1e-12)
    assert task.energy[0] < -b <= task.energy[0] + T * 0.5 + 1e-12


@pytest.mark.parametrize("timeout, rate", [(8.0, 100.0), (0.3, 100.0), (0.305, 100.0),
                                           (1.0, 333.0)])
def test_movement_ticks_cover_the_timeout_tick(timeout, rate):
    cfg = load_config(FIRST_READING, overrides={"task.timeout": timeout, "control.rate_hz": rate})
    T = cfg.control.period
    n = movement_ticks(cfg)
    # ticks 0 .. n-1: the last one is at or after the timeout, the one before it is not
    assert (n - 1) * T >= timeout - 1e-9 and (n - 2) * T < timeout
    # a movement that never ends otherwise times out within those ticks (at its last one or
    # the one before, where t >= timeout - T/2)
    task = Task(cfg, 1)
    for k in range(n):
        task.update(k * T, [0.0], [0.0], [0.0])
        if task.done[0]:
            break
    assert task.done[0] and REASONS[task.reason_code[0]] == "timeout" and k >= n - 2
