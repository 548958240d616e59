"""The simulator against analytic references: rig impedance, time-step convergence,
determinism, per-world reproducibility, the passivity boundary and MuJoCo warnings.

``python tests/test_sim.py`` prints the instability table (gains, passive?, unstable worlds
of 20 default-population subjects, reasons) as Markdown, for docs/simulator.md.
"""

from __future__ import annotations

import collections
import dataclasses
import sys
import types

import mujoco
import numpy as np
import pytest
from conftest import FIRST_READING, HEALTHY_FIRST_READING
from mujoco import batch as mjbatch

import wristsim.sim.engine
from wristsim import continuous, passivity
from wristsim.config import load_config
from wristsim.control import AdmittanceController
from wristsim.sim.engine import SceneBatch, closed_loop
from wristsim.sim.movements import run_movements, substeps_per_tick
from wristsim.sim.paired import BoxMovements, box_movements, compare_metrics, paired_metrics
from wristsim.sim.populations import sample_subjects
from wristsim.sim.probe import probe
from wristsim.sim.sensor import SensorModel
from wristsim.sim.subjects import Subjects

#: Seed of the default population used by the population tests and the table.
SEED = 20240611
LINEAR = {"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0}
EPS = float(np.finfo(float).eps)


def _linear_cfg(**overrides):
    return load_config(FIRST_READING, overrides={**LINEAR, **overrides})


def _warning_counts(batch: mjbatch.Batch) -> np.ndarray:
    """Per world, the number of MuJoCo warnings of each kind, (nsim, mjNWARNING)."""
    return np.asarray(batch.warning)[..., 1]          # mjWarningStat = (lastinfo, number)


# == a. rig-only frequency response ==========================================================
#
# The port torque tau_h acts on the handler body (xfrc_applied, so the flange sensor sees
# it); the controller runs every tick exactly as in wristsim.sim.movements (forward at the
# tick, sensor model, controller.step, zero-order hold over the substeps). Z_sim(w) =
# tau_h / qdot at the fundamental, over whole periods after the transient.
#
# Error bound. Model the digital loop as the continuous one (wristsim.continuous, eq. Z1) with
# the motor torque delayed: the sample-and-hold delays it by T/2, the computation by d T,
# and the backward difference of the D term by another T/2, so the P path is late by
# (d + 1/2) T and the D path by (d + 1) T; Tustin's admittance adds no delay (its frequency
# warping is O((w T)^2)). Write the continuous impedance with the two paths scaled by
# E_P = e^{-s delta_P}, E_D = e^{-s delta_D}:
#
#     tau_s = (J s^2 + b s) q - k_r u,   u = E_P (P-part) + E_D (D-part)
#     Z(E_P, E_D) = J_h s + (J s^2 + b s + k_r C_theta) / (s (1 + k_r C_tau))
#
# (C_theta = P E_P + D s E_D; C_tau = C_theta A for "error", P E_P A for "measurement";
# A = 1/(B s + K) or s/(B s + K)). To first order,
#
#     |Z_sim - Z| <= w delta_P |dZ/dE_P| + w delta_D |dZ/dE_D|
#                 <= w (d + 1) T (|dZ/dE_P| + |dZ/dE_D|) = w (d + 1) T S(w) |Z|,
#
# S the sensitivity computed below from the analytic model. The second-order remainder is
# covered by a factor (1 + w (d + 1) T); the physics step (semi-implicit Euler: velocity and
# position half a step apart, the port torque held over a step) adds O(w dt); the transient
# left after 8 time constants of the slowest mode is e^-8 ~ 3e-4 of an O(1) ratio (1e-3).

def _z_model(cfg, B, K, s, e_p=1.0, e_d=1.0):
    rig, c = cfg.rig, cfg.control
    J, J_h, b, kr = rig.reflected_rotor_inertia, rig.handler_inertia, rig.damping, rig.gear_ratio
    P, D = c.kp, c.kd
    A = 1 / (B * s + K) if c.admittance_form == "spring_damper" else s / (B * s + K)
    c_theta = P * e_p + D * s * e_d
    c_tau = c_theta * A if c.derivative_on == "error" else P * e_p * A
    return J_h * s + (J * s**2 + b * s + kr * c_theta) / (s * (1 + kr * c_tau))


def _z_condition(cfg, B, K, Z, w):
    """Summed condition numbers of evaluating ``Z(jw)`` both ways: ``sum |terms| / |sum|`` of
    the transfer function's numerator and denominator (Horner) and of ``_z_model``'s two sums
    (``J s^2 + b s + k_r C_theta`` and ``1 + k_r C_tau``)."""
    s = 1j * w

    def horner(c):
        c = np.asarray(c, dtype=float)
        powers = np.abs(s)[:, None] ** np.arange(c.size - 1, -1, -1)
        return (np.abs(c) * powers).sum(-1) / np.abs(np.polyval(c, s))

    rig, c = cfg.rig, cfg.control
    J, b, kr = rig.reflected_rotor_inertia, rig.damping, rig.gear_ratio
    A = 1 / (B * s + K) if c.admittance_form == "spring_damper" else s / (B * s + K)
    c_theta = c.kp + c.kd * s
    c_tau = c_theta * A if c.derivative_on == "error" else c.kp * A
    top = J * s**2 + b * s + kr * c_theta
    model = ((np.abs(J * s**2) + np.abs(b * s) + kr * (c.kp + np.abs(c.kd * s))) / np.abs(top)
             + (1 + np.abs(kr * c_tau)) / np.abs(1 + kr * c_tau))
    return horner(Z.num_list[0][0]) + horner(Z.den_list[0][0]) + model


def _sensitivity(cfg, B, K, w):
    """S(w) = (|dZ/dE_P| + |dZ/dE_D|) / |Z| at E = 1 (Z is analytic in E: a difference)."""
    s = 1j * w
    z = _z_model(cfg, B, K, s)
    h = 1e-7
    d_p = (_z_model(cfg, B, K, s, 1 + h, 1) - z) / h
    d_d = (_z_model(cfg, B, K, s, 1, 1 + h) - z) / h
    return (np.abs(d_p) + np.abs(d_d)) / np.abs(z)


class _ControllerBank:
    """G controllers (one config each) side by side over consecutive slices of the worlds."""

    def __init__(self, ctrls, width):
        self.ctrls, self.width = ctrls, width
        self.u_peak = np.zeros(len(ctrls))

    def step(self, theta, tau):
        u = np.empty(theta.shape)
        for g, c in enumerate(self.ctrls):
            sl = slice(g * self.width, (g + 1) * self.width)
            u[sl] = c.step(theta[sl], tau[sl])
            self.u_peak[g] = max(self.u_peak[g], np.abs(u[sl]).max())
        return u


class _ForcedRig:
    """The rig under a sinusoidal port torque on the handler, as a closed-loop plant."""

    def __init__(self, cfg, ww, t0, t1, amplitude):
        self.scene = sc = SceneBatch(cfg, "rig", ww.size)
        self.sensors = SensorModel(cfg, np.random.default_rng(0))
        self.xfrc = sc.bind("xfrc_applied")
        self.ww, self.t0, self.t1, self.amplitude = ww, t0, t1, amplitude
        self.T, self.dt = cfg.control.period, cfg.sim.timestep
        self.spec = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
        self.motor_col = sc.idx.motor_control_column(self.spec)
        self.torque_col = sc.idx.handler_torque_column(self.spec)
        self.control = np.zeros((ww.size, sc.n_sub, mujoco.mj_stateSize(sc.model, self.spec)))
        self.sub = np.arange(sc.n_sub) * self.dt
        self.f_tau = np.zeros(ww.size, complex)
        self.f_vel = np.zeros(ww.size, complex)

    def sense(self, k):
        sc = self.scene
        sc.idx.set_handler_torque(self.xfrc, self.amplitude * np.sin(self.ww * k * self.T))
        sc.batch.forward()                               # sensor at the tick, held command
        return self.sensors.measure(sc.idx.handler_angle(sc.qpos),
                                    sc.idx.interaction_torque(sc.sensordata))

    def actuate(self, k, u):
        sc, ww, dt = self.scene, self.ww, self.dt
        t = k * self.T
        t_mid = t + self.sub + dt / 2                    # the torque of substep j is held
        tau_h = self.amplitude * np.sin(ww[:, None] * t_mid)  # over it: sample at its midpoint
        self.control[:, :, self.motor_col] = u[:, None]
        self.control[:, :, self.torque_col] = tau_h
        rec = sc.rollout(np.arange(ww.size), self.control, self.spec, ("qvel",))
        v = rec["qvel"][:, :, sc.idx.motor_dof]          # velocity at the end of substep j
        t_sub = t + self.sub
        window = (t_sub >= self.t0[:, None] - 1e-9) & (t_sub < self.t1[:, None] - 1e-9)
        self.f_tau += np.sum(np.where(window, tau_h * np.exp(-1j * ww[:, None] * t_mid), 0), 1)
        self.f_vel += np.sum(np.where(window, v * np.exp(-1j * ww[:, None] * (t_sub + dt)), 0),
                             1)
        return True


def _rig_frequency_response(groups, w, amplitude=0.05, periods=2):
    """Z_sim at frequencies ``w`` for each (cfg, B, K) group; one batch, one rate.

    Returns Z_sim (G, F) and the largest |u| per group (to check the drive never clips).
    """
    cfg = groups[0][0]
    nw, G = len(w), len(groups)
    ctrls, settle = [], []
    for c, B, K in groups:
        assert c.rig == cfg.rig and c.sim == cfg.sim and c.control.rate_hz == cfg.control.rate_hz
        ctrls.append(AdmittanceController(c, B, K, n=nw))
        Z, _ = continuous.impedance(c, B, K)
        slowest = np.min(-Z.zeros().real)                # force-driven modes: zeros of Z
        assert slowest > 0, "the continuous rig under a torque source is unstable"
        settle.append(8.0 / slowest)
    ww = np.tile(w, G)
    period = 2 * np.pi / ww
    t0 = np.ceil(np.repeat(settle, nw) / period) * period
    t1 = t0 + periods * period
    plant = _ForcedRig(cfg, ww, t0, t1, amplitude)
    bank = _ControllerBank(ctrls, nw)
    closed_loop(plant, bank, int(np.ceil(t1.max() / cfg.control.period)) + 1)
    assert not plant.scene.warning_counts().any()
    return (plant.f_tau / plant.f_vel).reshape(G, nw), bank.u_peak


# Gains per (form, derivative). The paper form with the derivative on the error needs a large
# B: its sampled force loop (the sensor reads the handler inertia's share of the motor torque,
# fed back through D (1 - z^-1)/T A(z), ~ (P + 2D/T)/B at Nyquist) makes the free rig unstable
# at 100 Hz for the box's B <= 1 Nms/rad; the continuous model is fine, so it is no test of
# the low-frequency agreement.
_FR_CASES = [("spring_damper", "measurement", 0.5, 1.0), ("spring_damper", "error", 0.5, 1.0),
             ("paper", "measurement", 0.5, 1.0), ("paper", "error", 5.0, 10.0)]


def test_rig_frequency_response_matches_continuous_impedance():
    base = _linear_cfg()
    rate = base.control.rate_hz
    w = np.array([2.0, 5.0, 15.0])
    assert w.max() <= 0.05 * np.pi * rate
    groups = []
    for form, der, B, K in _FR_CASES:
        for d in (0, 1, 2):
            groups.append((base.with_overrides({"control.admittance_form": form,
                                                "control.derivative_on": der,
                                                "control.delay_samples": d}), B, K))
    z_sim, u_peak = _rig_frequency_response(groups, w)
    assert np.all(u_peak < base.rig.max_motor_torque)     # linear: the drive never clipped
    for (c, B, K), zs in zip(groups, z_sim, strict=True):
        Z, _ = continuous.impedance(c, B, K)
        z_ref = np.array([complex(Z(1j * x)) for x in w])
        # two float64 evaluations of one rational function (impedance's multiplied-out
        # polynomials, Horner; the block-diagram form above): each errs by a few EPS times
        # its condition number; 16 EPS times their sum (measured: <= 2 EPS)
        np.testing.assert_array_less(np.abs(_z_model(c, B, K, 1j * w) - z_ref),
                                     16 * EPS * _z_condition(c, B, K, Z, w) * np.abs(z_ref))
        x = w * (c.control.delay_samples + 1) * c.control.period
        bound = x * _sensitivity(c, B, K, w) * (1 + x) + w * c.sim.timestep + 1e-3
        err = np.abs(zs - z_ref) / np.abs(z_ref)
        label = (c.control.admittance_form, c.control.derivative_on, c.control.delay_samples)
        assert np.all(err <= bound), (label, err, bound)
        # Sharper: the delayed continuous model itself (P path late by (d + 1/2) T, D path
        # by (d + 1) T) explains the discrepancy. What remains is second order in w T (the
        # hold's and the difference's sinc magnitudes, (w T)^2 / 24 each, and Tustin's
        # warping, (w T)^2 / 12, times a sensitivity S: bounded by (w T)^2 S), the physics
        # step (w dt) and the transient (1e-3).
        T, d, s = c.control.period, c.control.delay_samples, 1j * w
        z_delayed = _z_model(c, B, K, s, np.exp(-s * (d + 0.5) * T), np.exp(-s * (d + 1) * T))
        rest = np.abs(zs - z_delayed) / np.abs(z_ref)
        rest_bound = (w * T) ** 2 * _sensitivity(c, B, K, w) + w * c.sim.timestep + 1e-3
        assert np.all(rest <= rest_bound), (label, rest, rest_bound)
        assert np.all(rest < err), (label, rest, err)


def test_rig_error_shrinks_linearly_with_the_sample_time():
    # 100 Hz vs 1 kHz, delay 0, same physical frequencies; dt = 0.05 ms so that the physics
    # step's O(w dt) share is <= dt / T_1kHz = 5 % of the 1 kHz error. The error is w T S
    # (1 + O(w T)): the ratio is 10 within (w T_100Hz + dt / T_1kHz) ~ 0.1 relative; allow
    # twice that.
    w = np.array([3.0, 5.0])
    errs = {}
    for rate in (100.0, 1000.0):
        c = _linear_cfg(**{"control.rate_hz": rate, "control.delay_samples": 0,
                           "sim.timestep": 5e-5})
        B, K = c.optim.fixed_B, c.optim.fixed_K
        zs, u_peak = _rig_frequency_response([(c, B, K)], w)
        assert u_peak[0] < c.rig.max_motor_torque
        Z, _ = continuous.impedance(c, B, K)
        z_ref = np.array([complex(Z(1j * x)) for x in w])
        errs[rate] = np.abs(zs[0] - z_ref) / np.abs(z_ref)
    slack = 2 * (w * 0.01 + 5e-5 / 1e-3)
    ratio = errs[100.0] / errs[1000.0]
    assert np.all(np.abs(ratio / 10.0 - 1.0) <= slack), ratio


# == b. time-step convergence ================================================================

def test_timestep_convergence():
    # Re-measured on the shipped defaults (the identified rig, the open scene, 2 ms step, the
    # step scripts/convergence_timestep.py chose): halving sim.timestep (2 -> 1 ms; the 10 ms
    # period stays a whole number of steps) changes tau_rms by at most 1.45e-3 (median
    # 8.3e-5, relative) and T_total by at most one period (4 of the 40 movements) for 20
    # default-population subjects at the benchmark and at a client-passive pair (at 1 ms
    # against 0.5 ms, with the welded scene: 7.8e-4 and 1 of 40). Asserted as before: 2e-3 and
    # one controller period (T_total is a whole number of periods, a threshold crossing that
    # moves by a hair moves it by T).
    cfg = load_config()
    assert cfg.sim.timestep == 2e-3
    n = 20
    subjects = sample_subjects(np.random.default_rng(1), n, "healthy")
    pairs = [(cfg.optim.fixed_B, cfg.optim.fixed_K), (0.3, 0.039)]
    assert list(passivity.is_passive(cfg, *np.array(pairs).T)) == [False, True]
    B = np.repeat([p[0] for p in pairs], n)
    K = np.repeat([p[1] for p in pairs], n)
    subj = subjects.take(np.tile(np.arange(n), len(pairs)))
    seeds = [(1, i) for i in range(len(B))]
    out = []
    for dt in (cfg.sim.timestep, cfg.sim.timestep / 2):
        c = cfg.with_overrides({"sim.timestep": dt})
        assert substeps_per_tick(c) * dt == pytest.approx(c.control.period)
        out.append(run_movements(c, B, K, subj, seeds, record=False, nthread=2).metrics)
    coarse, fine = out
    assert coarse.completed.all() and fine.completed.all()
    T = cfg.control.period
    assert np.all(np.abs(coarse.tau_rms / fine.tau_rms - 1) < 2e-3)
    assert np.all(np.abs(coarse.T_total - fine.T_total) <= T + 1e-9)


# == b2. the open-chain scene against the welded one =========================================

def test_open_scene_gives_the_welded_scenes_metrics():
    # The default scene (open chains, the grip an actuator on a tendon, the forearm fixed by
    # the tree) against the welded one (scene.xml: the forearm welded to the world), the same
    # movements (subjects, gains across the box, noise seeds): per movement at most 1 % in
    # tau_rms and 0.02 s (two periods) in T_total, the bounds, and the same unstable
    # verdicts. What is left between the scenes is the integration of the grip's damping
    # (implicit as a joint's, explicit as an actuator's: O(b_g dt / J) per step) and the weld's
    # compliance (3.7e-5 rad under 10 Nm, models/wrist_rig/README.md). Measured on 400
    # movements at 2 ms (scripts/equivalence_scene.py, another seed): median 0.0094 %, p95
    # 0.043 %, max 1.4 % in tau_rms, max 0.01 s; the one movement above 1 % is a stick-slip
    # movement below the Coulomb friction at the box's low-gain corner, which moves by 7.6 %
    # between 2 and 0.25 ms in the open scene itself (docs/simulator.md). 100 movements here.
    cfg = load_config()
    assert cfg.sim.scene == "open"
    welded = cfg.with_overrides({"sim.scene": "welded"})
    mv = box_movements(cfg, 100, np.random.default_rng(SEED))
    a, b = paired_metrics([cfg, welded], mv, nthread=2)
    d = compare_metrics(a, b)
    assert d.completed_mismatch == 0 and d.d_tau.size >= 95
    assert d.d_tau.max() <= 0.01
    assert d.d_T.max() <= 2 * cfg.control.period + 1e-9
    assert d.verdict_mismatch == 0
    # the scenes differ at all (else the bounds would be vacuous): by more than round-off
    assert d.d_tau.max() > 1e-9
    # verdicts where some movements go unstable: the first-reading preset's non-passive pairs
    # (test d below: 'corner B_min, K_min' and 'low B, low K' make every subject unstable)
    first = load_config(FIRST_READING)
    subjects = sample_subjects(np.random.default_rng(SEED), 8, "healthy")
    pairs = NON_PASSIVE_PAIRS[:3]
    B = np.repeat([p[0] for p in pairs], 8)
    K = np.repeat([p[1] for p in pairs], 8)
    unstable = BoxMovements(subjects.take(np.tile(np.arange(8), len(pairs))), B, K,
                            [(SEED, i) for i in range(B.size)])
    a, b = paired_metrics([first, first.with_overrides({"sim.scene": "welded"})], unstable,
                          nthread=2)
    assert b.unstable.sum() >= 16
    np.testing.assert_array_equal(a.unstable, b.unstable)
    np.testing.assert_array_equal(a.reason, b.reason)


# == c. determinism and per-world reproducibility ============================================

def _metrics_equal(a, b, i=slice(None), j=slice(None)):
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name)[i], getattr(b, f.name)[j], f.name)


def test_same_seed_same_metrics_and_traces():
    cfg = load_config(FIRST_READING)
    subjects = sample_subjects(np.random.default_rng(SEED), 4, "healthy")
    B, K = [0.5, 3e-3, 1e-4, 0.05], [1.0, 1e-3, 1e-3, 0.3]   # incl. an unstable pair
    runs = [run_movements(cfg, B, K, subjects, np.random.default_rng(5), nthread=nt)
            for nt in (1, 1, 2)]
    for r in runs[1:]:
        _metrics_equal(runs[0].metrics, r.metrics)
        for f in dataclasses.fields(r.trace):
            np.testing.assert_array_equal(getattr(runs[0].trace, f.name),
                                          getattr(r.trace, f.name), f.name)
    other = run_movements(cfg, B, K, subjects, np.random.default_rng(6), record=False)
    assert not np.array_equal(other.metrics.tau_rms, runs[0].metrics.tau_rms)


@pytest.mark.parametrize(("population", "scatter"), [(HEALTHY_FIRST_READING, False),
                                                   ("healthy", True)], ids=["first", "healthy"])
def test_a_world_alone_equals_the_same_world_in_a_batch(population, scatter):
    # With one seed per world, world i alone (N = 1, the same code path) reproduces world i of
    # an N-world batch exactly: metrics and its trace while it runs. Noise on (sensor and
    # motor), encoder on; with healthy (calibrated), the movement-to-movement scatter on too.
    cfg = load_config(FIRST_READING)
    assert cfg.sensor.noise_std > 0
    subjects = sample_subjects(np.random.default_rng(SEED), 4, population)
    assert np.all(subjects.noise_coefficient > 0)
    assert subjects.has_scatter() == scatter
    B, K = np.array([0.5, 3e-3, 1e-4, 0.05]), np.array([1.0, 1e-3, 1e-3, 0.3])
    seeds = [(SEED, 7, i) for i in range(4)]
    batch = run_movements(cfg, B, K, subjects, seeds)
    for i in (0, 2, 3):
        alone = run_movements(cfg, B[i], K[i], subjects.take([i]), [seeds[i]])
        _metrics_equal(alone.metrics, batch.metrics, 0, slice(i, i + 1))
        m = int(alone.trace.active[0].sum())
        for f in ("q", "qvel", "tau_meas", "tau_motor", "tau_human", "energy"):
            np.testing.assert_array_equal(getattr(alone.trace, f)[0, :m],
                                          getattr(batch.trace, f)[i, :m], f)
    # A Generator seeds world i with its i-th spawned child, whatever N is: world 0 alone
    # and world 0 of the batch agree; the batch composition around it does not matter.
    g_batch = run_movements(cfg, B, K, subjects, np.random.default_rng(3), record=False)
    g_alone = run_movements(cfg, B[0], K[0], subjects.take([0]), np.random.default_rng(3),
                            record=False)
    _metrics_equal(g_alone.metrics, g_batch.metrics, 0, slice(0, 1))
    swapped = subjects.take([0, 2, 1, 3])
    g_swap = run_movements(cfg, B[[0, 2, 1, 3]], K[[0, 2, 1, 3]], swapped,
                           np.random.default_rng(3), record=False)
    _metrics_equal(g_swap.metrics, g_batch.metrics, [0, 3], [0, 3])
    # the noise matters (else the equalities above would be vacuous)
    quiet = run_movements(cfg.with_overrides({"sensor.noise_std": 0.0}), B[0], K[0],
                          _without_motor_noise(subjects.take([0])), [seeds[0]],
                          record=False)
    assert quiet.metrics.tau_rms[0] != batch.metrics.tau_rms[0]


def _without_motor_noise(subjects: Subjects) -> Subjects:
    fields = subjects.to_dict()
    fields["noise_coefficient"] = np.zeros(len(subjects))
    return Subjects(**fields)


# == d. the default box, the criterion, and instability ======================================

#: Gain pairs of the instability table: (B [Nms/rad], K [Nm/rad], where in the box).
PASSIVE_PAIRS = [
    (1.0, 10.0, "corner B_max, K_max"),
    (1.0, 1e-3, "corner B_max, K_min"),
    (1e-4, 10.0, "corner B_min, K_max"),
    (0.5, 1.0, "the fixed benchmark"),
    (3e-3, 1e-3, "near the boundary, K_min (1.5x its B_min)"),
    (1e-4, 1.0, "near the boundary, B_min"),
]
NON_PASSIVE_PAIRS = [
    (1e-4, 1e-3, "corner B_min, K_min"),
    (3e-4, 3e-2, "low B, low K"),
    (1e-3, 1e-3, "low B, K_min"),
    (1e-3, 0.1, "low B, mid K"),
    (1e-4, 0.3, "B_min, mid K"),
]
#: More pairs for the full (slow) table.
EXTRA_PAIRS = [
    (0.1, 0.1, "passive, mid box"), (0.01, 0.01, "passive, low"),
    (1e-3, 1.0, "passive, near boundary"), (1e-4, 1e-2, "non-passive"),
    (1e-4, 0.1, "non-passive"), (1e-3, 0.3, "non-passive, near boundary"),
]


def instability_table(pairs=None, n_subjects: int = 20, seed: int = SEED,
                      population: str = "healthy", nthread: int = 2) -> list[dict]:
    """Run ``n_subjects`` subjects (``sample_subjects(default_rng(seed), n, population)``) at
    each gain pair with the default config; one row per pair.

    Each row: ``B``, ``K``, ``where``, ``margin`` (default criterion), ``passive``,
    ``n_unstable``, ``reasons`` (Counter of end reasons; ``""`` = completed), ``n``.
    """
    cfg = load_config(FIRST_READING)
    pairs = PASSIVE_PAIRS + NON_PASSIVE_PAIRS if pairs is None else pairs
    subjects = sample_subjects(np.random.default_rng(seed), n_subjects, population)
    P = len(pairs)
    B = np.repeat([p[0] for p in pairs], n_subjects)
    K = np.repeat([p[1] for p in pairs], n_subjects)
    subj = subjects.take(np.tile(np.arange(n_subjects), P))
    seeds = [(seed, int(p), s) for p in range(P) for s in range(n_subjects)]
    m = run_movements(cfg, B, K, subj, seeds, record=False, nthread=nthread).metrics
    margins = passivity.margin(cfg, [p[0] for p in pairs], [p[1] for p in pairs])
    rows = []
    for p, pair in enumerate(pairs):
        sl = slice(p * n_subjects, (p + 1) * n_subjects)
        rows.append({"B": pair[0], "K": pair[1], "where": pair[2] if len(pair) > 2 else "",
                     "margin": float(margins[p]), "passive": bool(margins[p] >= 0),
                     "n_unstable": int(m.unstable[sl].sum()), "n": n_subjects,
                     "reasons": collections.Counter(str(r) for r in m.reason[sl])})
    return rows


def instability_markdown(rows: list[dict]) -> str:
    cfg = load_config(FIRST_READING)
    lines = [f"Criterion `{cfg.passivity.criterion}`; {rows[0]['n']} subjects of the default "
             f"population (seed {SEED}); margin in Nms/rad (-inf: the imposed-motion loop is "
             "unstable).", "",
             "| B_y [Nms/rad] | K_y [Nm/rad] | where | margin | passive? | unstable | "
             "reasons |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        reasons = ", ".join(f"{(k or 'completed')}: {v}" for k, v in sorted(r["reasons"].items()))
        lines.append(f"| {r['B']:g} | {r['K']:g} | {r['where']} | {r['margin']:.3g} | "
                     f"{'yes' if r['passive'] else 'no'} | {r['n_unstable']} / {r['n']} | "
                     f"{reasons} |")
    return "\n".join(lines)


def test_default_box_holds_passive_and_non_passive_gains():
    cfg = load_config(FIRST_READING)
    o = cfg.optim
    Bg, Kg = np.meshgrid(np.logspace(np.log10(o.B_min), np.log10(o.B_max), 25),
                         np.logspace(np.log10(o.K_min), np.log10(o.K_max), 25))
    passive = passivity.is_passive(cfg, Bg, Kg)              # default criterion
    assert passive.any() and (~passive).any()
    for B, K, _ in PASSIVE_PAIRS + NON_PASSIVE_PAIRS:
        assert o.B_min <= B <= o.B_max and o.K_min <= K <= o.K_max


def _check_table(rows):
    # near-boundary passive pairs keep a margin: at least 5 % of the physical damping scale
    cfg = load_config(FIRST_READING)
    scale = cfg.rig.damping + cfg.rig.gear_ratio * cfg.control.kd
    for r in rows:
        if r["passive"]:
            assert r["margin"] >= 0.05 * scale, r
            assert r["n_unstable"] == 0, r
    assert any(r["n_unstable"] > 0 for r in rows if not r["passive"])


def test_no_passive_gains_go_unstable_and_some_non_passive_do():
    rows = instability_table()
    print("\n" + instability_markdown(rows))
    assert {r["passive"] for r in rows} == {True, False}
    assert [r["passive"] for r in rows] == [True] * len(PASSIVE_PAIRS) + [False] * len(
        NON_PASSIVE_PAIRS)
    _check_table(rows)


@pytest.mark.slow
def test_instability_table_full():
    rows = instability_table(PASSIVE_PAIRS + NON_PASSIVE_PAIRS + EXTRA_PAIRS)
    print("\n" + instability_markdown(rows))
    _check_table(rows)


# == e. no MuJoCo warnings in any scene ======================================================

@pytest.fixture
def batch_spy(monkeypatch):
    """Real MuJoCo batches, as the engine creates them for wristsim.sim.movements and .probe."""
    made: list[mjbatch.Batch] = []

    def make(*args, **kwargs):
        b = mjbatch.Batch(*args, **kwargs)
        made.append(b)
        return b

    spy = types.SimpleNamespace(Batch=make)
    monkeypatch.setattr(wristsim.sim.engine, "mjbatch", spy)
    return made


def test_no_mujoco_warnings_in_any_scene(batch_spy):
    # "scene": movements of 6 subjects, passive and unstable gains (the unstable ones drive
    # the handler hardest); "probe": imposed motion; "rig": checked inside the frequency
    # response helper above.
    cfg = load_config(FIRST_READING)
    subjects = sample_subjects(np.random.default_rng(SEED), 6, "healthy")
    B = [0.5, 3e-3, 1e-4, 3e-4, 1e-4, 1.0]
    K = [1.0, 1e-3, 1e-3, 3e-2, 10.0, 1e-3]
    r = run_movements(cfg, B, K, subjects, np.random.default_rng(1), record=False)
    assert r.metrics.unstable.any()
    probe(cfg, [0.05, 1e-3], [1.0, 0.1], ticks_per_period=(3, 10), targeted=False,
          rng=np.random.default_rng(2))
    assert len(batch_spy) == 2
    for b in batch_spy:
        counts = _warning_counts(b)
        assert counts.shape == (b.nsim, mujoco.mjtWarning.mjNWARNING.value)
        assert not counts.any(), {mujoco.mjtWarning(i).name: int(counts[:, i].sum())
                                  for i in range(counts.shape[1]) if counts[:, i].any()}


if __name__ == "__main__":
    full = "--full" in sys.argv
    pairs = PASSIVE_PAIRS + NON_PASSIVE_PAIRS + (EXTRA_PAIRS if full else [])
    print(instability_markdown(instability_table(pairs)))
