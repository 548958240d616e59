"""Passivity with Coulomb friction in the loop (:mod:`wristsim.friction`,
:mod:`wristsim.friction_passivity`): the fast sampled-loop version against closed forms, the
``sampled`` criterion and the MuJoCo energy probe; and what friction behind the sensor does
against its describing-function equivalent.

All on the defaults (the identified rig: 100 Hz, 3 periods of lag, b = 0.0017 Nms/rad, F_c =
0.0325 Nm behind the sensor) with ideal sensors, as the criterion assumes.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from mujoco import batch as mjbatch

import wristsim.sim.engine
from wristsim.config import load_config
from wristsim.friction import (
    FrictionLaw,
    commensurate_frequencies,
    coulomb_equivalent_damping,
    reversal_phase,
    sinusoid_power,
)
from wristsim.friction_passivity import velocity_passivity
from wristsim.passivity import gain_grid
from wristsim.sampled import sampled_impedance
from wristsim.sim.probe import mujoco_friction_law, probe

LINEAR = {"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0}
CFG = load_config(overrides=LINEAR)
T = CFG.control.period
#: Gain pairs: the benchmark, the box's four corners' neighbourhood (low B low K, high B high
#: K) and one inside.
PAIRS = np.array([(0.5, 1.0), (0.05, 0.01), (0.2, 0.1), (1.0, 1.6)])


def _quadrature_power(law: FrictionLaw, V: float, w: float, n: int = 400_000) -> float:
    """Mean of f(qd, qdd) qd over one period of qd = V cos(w t), midpoint rule."""
    t = (np.arange(n) + 0.5) / n * 2 * np.pi / w
    qd, qdd = V * np.cos(w * t), -V * w * np.sin(w * t)
    return float(np.mean(law.torque(qd, qdd) * qd))


@pytest.mark.parametrize("law", [FrictionLaw(0.0325), FrictionLaw(0.0325, band_rad_s=0.02),
                                 FrictionLaw(0.0325, lead_s=0.0095),
                                 FrictionLaw(0.0325, band_rad_s=0.0232, lead_s=0.0095)])
@pytest.mark.parametrize("V", [0.01, 0.3, 4.0])
def test_friction_power_closed_form_matches_quadrature(law, V):
    """Eq. (F3). The midpoint rule on n = 4e5 points: each of the sign law's two jumps of
    2 F_c per period costs at most 2 F_c V / n of the mean (a band's kinks less)."""
    n = 400_000
    for w in (2.0, 60.0, 290.0):
        assert law.mean_power(V, w) == pytest.approx(_quadrature_power(law, V, w, n),
                                                     abs=4 * law.coulomb_nm * V / n)
    # the sign law's mean power is the describing function's, eq. (F1)
    ideal = FrictionLaw(law.coulomb_nm)
    beq = coulomb_equivalent_damping(law.coulomb_nm, V)
    assert ideal.mean_power(V, 10.0) == pytest.approx(0.5 * beq * V**2, rel=1e-12)


def test_reversal_phase_puts_the_reversals_where_asked():
    """The reversals of ``v + tau_f a``, found on the motion itself, lie ``fraction`` of the
    angular spacing of the ticks (``2 pi / m``) past a tick's angle: for ``p = 1``, that
    fraction of a period after a tick."""
    law = FrictionLaw(0.0325, lead_s=0.0095)
    for p, m in ((1, 3), (2, 5), (1, 8), (3, 16), (1, 36)):
        w = 2 * np.pi * p / (m * T)
        for f in (0.1, 0.3, 0.85):
            phi = reversal_phase(m, f, np.arctan(w * law.lead_s))
            fine = np.linspace(0, m * T, 200_000, endpoint=False)  # one steady-state period
            arg = np.cos(w * fine + phi) - law.lead_s * w * np.sin(w * fine + phi)
            crossings = fine[:-1][np.diff(np.signbit(arg).astype(int)) != 0]
            frac = (w * crossings * m / (2 * np.pi)) % 1.0
            expected = np.array([f] if m % 2 == 0 else [f, (f + 0.5) % 1.0])
            dist = np.abs((frac[:, None] - expected[None, :] + 0.5) % 1.0 - 0.5).min(axis=1)
            # the grid resolves a crossing to one step, p m / 2e5 of the angular spacing
            assert crossings.size == 2 * p and np.all(dist <= 1.01 * p * m / 2e5), (p, m, f)


def test_without_friction_the_fast_loop_is_the_sampled_criterion():
    """Friction 0: the loop is linear and (F5) must be ``V^2 Re Z_T(w) / 2`` of eq. (S2) at
    every grid frequency. What is left is the transient after 12 time constants of the slowest
    pole, e^-12 = 6e-6 of the initial one; allow 1e-4 of |Z_T| V^2 / 2."""
    p, m = commensurate_frequencies(CFG)
    w = 2 * np.pi * p / (m * T)
    V = 0.2                                    # small: the drive never saturates
    for B, K in PAIRS:
        r = sinusoid_power(CFG, B, K, V, p, m, 0.4, friction=FrictionLaw(0.0))
        assert not r.saturated.any()
        z = sampled_impedance(CFG, B, K, w)
        assert np.all(np.abs(r.mean_power_w - 0.5 * V**2 * z.real) <= 1e-4 * 0.5 * V**2
                      * np.abs(z)), (B, K)


def test_power_over_amplitude_is_affine_for_a_sign_law():
    """Below saturation the loop is linear in the motion and in the sampled friction, whose
    sign pattern does not depend on the amplitude: ``P(v) / v`` is affine in ``v`` (the
    argument of eq. (F6)), to round-off."""
    p, m = np.array([1, 2, 1, 1]), np.array([3, 7, 16, 40])
    v = np.array([1e-4, 0.05, 0.1])
    for B, K in PAIRS:
        r = sinusoid_power(CFG, B, K, v[:, None], p[None, :], m[None, :], 0.3)
        assert not r.saturated.any()
        per_v = r.mean_power_w.reshape(3, -1) / v[:, None]
        line = per_v[0] + (per_v[2] - per_v[0]) * (v[1] - v[0]) / (v[2] - v[0])
        scale = np.abs(per_v).max()
        assert np.all(np.abs(per_v[1] - line) <= 1e-8 * scale)


# == the fast version against the MuJoCo probe ==============================================
#
# The probe (wristsim.sim.probe) imposes the motion through a stiff weld and has the friction
# as MuJoCo's soft frictionloss constraint, eq. (P3): a saturated viscous law of band v_s leading
# the velocity by 1/b_ref (both from the constraint's time constant, 0.02 s by default: 9.5 ms,
# 0.023 rad/s). The fast version is given the motion the probe's handler made (amplitude and
# phase of its velocity phasor) and the probe's friction law. The phases are chosen so that the
# law's reversals fall a quarter or half of a tick away from every tick (the sampled friction
# jumps by 2 F_c where a reversal crosses a tick, and one physics step can move it across).
#
# Error bound of the probe, first order in the physics step dt:
# - the linear loop: J w^2 dt (tests/test_probe.py: the weld and the stiff weld spring) plus
#   k_r P dt / 2: the probe sums tau (v_n + v_{n+1}) / 2, and with semi-implicit Euler the
#   position moves by v_{n+1} dt, so the velocity it uses is half a step early; against the
#   torque of the position loop (stiffness at most k_r P) that renders k_r P dt / 2 of
#   spurious damping; both times v^2 / 2;
# - the friction: MuJoCo resolves its reversals to a physics step (the constraint is evaluated
#   at each step's start, and the discrete lead differs from 1/b_ref by up to dt/2): shifting
#   the friction's fundamental by w dt changes its power, and what the controller does with
#   it, by at most (2/pi) F_c v w dt;
# - the transient left after 8 time constants, e^-8 = 3e-4: allow 1e-3 of |P|.

TICKS = (3, 5, 8, 16, 36)


def _bound(cfg, v, w, P):
    J, kr = cfg.rig.reflected_rotor_inertia, cfg.rig.gear_ratio
    dt, Fc = cfg.sim.timestep, cfg.rig.coulomb_friction
    return (0.5 * v**2 * (J * w**2 + 0.5 * kr * cfg.control.kp) * dt
            + 2 / np.pi * Fc * v * w * dt + 1e-3 * np.abs(P))


def _probe_between_ticks(cfg, V, law, friction_timeconst_s=None):
    """The probe with the law's reversals at 1/2 (even m) or 1/4, 3/4 (odd m) of a tick,
    aimed in two passes (the handler lags the probe by a few ms); returns the probe result, the
    fast version's power for the same motion, and the reversal fractions obtained."""
    m = np.array(TICKS)
    w = 2 * np.pi / (m * cfg.control.period)
    psi = np.arctan(w * law.lead_s)
    aim = reversal_phase(m, np.where(m % 2, 0.25, 0.5), psi)
    kw = dict(ticks_per_period=TICKS, targeted=False, velocity_amplitude=V,
              friction_timeconst_s=friction_timeconst_s)
    first = probe(cfg, PAIRS[:, 0], PAIRS[:, 1], phase=aim, **kw)
    r = probe(cfg, PAIRS[:, 0], PAIRS[:, 1], phase=2 * aim - np.angle(first.velocity), **kw)
    v, ph = np.abs(r.velocity), np.angle(r.velocity)
    frac = ((np.pi / 2 - psi - ph) * m / (2 * np.pi)) % 1.0
    fast = sinusoid_power(cfg, PAIRS[:, :1], PAIRS[:, 1:], v, 1, m, ph, friction=law)
    return r, fast.mean_power_w.reshape(r.w.shape), frac, v


@pytest.fixture
def batches(monkeypatch):
    """The real MuJoCo batches the probe creates (to read their warning counters)."""
    made = []

    def make(*args, **kwargs):
        made.append(mjbatch.Batch(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(wristsim.sim.engine, "mjbatch", types.SimpleNamespace(Batch=make))
    return made


@pytest.mark.parametrize("V", [0.25, 1.0, 3.0])
def test_probe_with_a_stiff_friction_constraint_converges_to_the_sign_law(V, batches):
    """With the friction constraint's time constant at 2 physics steps, MuJoCo's law (P3)
    leads by 0.95 dt and has a band of 0.0023 rad/s at dt = 1 ms: it tends to the sign law as
    dt -> 0. The fast version with the ideal law then agrees within the bound, and halving dt
    halves the deviation (first order; median ratio <= 0.6, none above 0.85) wherever it is
    above a tenth of the bound."""
    errs = []
    for dt in (2e-3, 1e-3):             # two whole fractions of the 10 ms period, 2:1
        cfg = CFG.with_overrides({"sim.timestep": dt})
        tc = 2 * dt
        r, fast, frac, v = _probe_between_ticks(cfg, V, FrictionLaw.coulomb(cfg), tc)
        assert not r.saturated.any()
        frac = np.where(np.array(TICKS) % 2, frac % 0.5, frac)
        assert np.all(np.abs(frac - np.where(np.array(TICKS) % 2, 0.25, 0.5)) < 0.15)
        err = np.abs(r.mean_power - fast)
        bound = _bound(cfg, v, r.w, fast)
        assert np.all(err <= bound), (err / bound)
        errs.append((err, bound))
    # the stiff friction constraint (2 steps) raises no MuJoCo warning
    assert batches and not any(np.asarray(b.warning)[..., 1].any() for b in batches)
    (e2, _), (e1, b1) = errs
    visible = e2 > 0.1 * b1
    assert visible.sum() >= 4
    ratio = e1[visible] / e2[visible]
    # first order: 1/2, with what does not shrink with dt (the transient) on top
    assert np.median(ratio) <= 0.6 and ratio.max() <= 0.85, ratio


@pytest.mark.parametrize("V", [0.25, 1.0, 3.0])
def test_probe_with_mujocos_friction_matches_the_fast_version_with_its_law(V):
    """The default constraint (0.02 s): the fast version with :func:`mujoco_friction_law`
    agrees with the probe within the bound; with the ideal sign law it does not (MuJoCo's
    friction reverses 9.5 ms early, a phase lead of atan(w 9.5 ms): 63 degrees at 209 rad/s,
    so it dissipates less than Coulomb friction and generates energy before each reversal)."""
    law = mujoco_friction_law(CFG)
    assert law.lead_s == pytest.approx(0.95 * 0.02 / 2, rel=1e-12)
    r, fast, _, v = _probe_between_ticks(CFG, V, law)
    assert not r.saturated.any()
    bound = _bound(CFG, v, r.w, fast)
    assert np.all(np.abs(r.mean_power - fast) <= bound), np.abs(r.mean_power - fast) / bound
    m = np.array(TICKS)
    ideal = sinusoid_power(CFG, PAIRS[:, :1], PAIRS[:, 1:], v, 1, m, np.angle(r.velocity))
    gap = np.abs(r.mean_power - ideal.mean_power_w.reshape(r.w.shape))
    # where the lead is large (w tau_f >= 1: 3 and 5 ticks per period) the sign law misses the
    # probe by more than twice what MuJoCo's law does, at every pair (found: 3 to 50 times)
    lead = r.w * law.lead_s >= 1.0
    assert lead[:, :2].all()
    assert np.all(gap[lead] > 2 * np.abs(r.mean_power - fast)[lead]), gap / np.abs(
        r.mean_power - fast)


def test_mujoco_friction_law_is_what_the_probe_scene_does():
    """Eq. (P3) against MuJoCo itself: drag the probe's handler at constant speeds (no motor
    command); the flange torque minus b v is F_c min(1, v / v_s)."""
    import mujoco

    from wristsim.sim.mjcf import build_model
    from wristsim.sim.model import WristModel

    law = mujoco_friction_law(CFG)
    model = build_model(CFG, "probe")
    idx = WristModel(model)
    dt = model.opt.timestep
    for v in (1e-3, 0.5 * law.band_rad_s, 2 * law.band_rad_s, 0.3):
        data = mujoco.MjData(model)
        for n in range(400):                       # 0.4 s: 200 weld time constants
            idx.set_probe_angle(data.mocap_quat, v * (n + 1) * dt)
            mujoco.mj_step(model, data)
        f = idx.interaction_torque(data.sensordata) - CFG.rig.damping * v
        assert f == pytest.approx(float(law.torque(v, 0.0)), rel=1e-5)


# == friction in the loop against its describing function ===================================

@pytest.fixture(scope="module")
def box_verdicts():
    """Verdicts on a 5 x 5 log grid of the box at four speeds, friction in the loop and its
    describing-function equivalent."""
    Bg, Kg = (a.ravel() for a in np.meshgrid(*gain_grid(CFG, 5, 5)))
    out = {}
    for V in (0.5, 1.0, 2.0, 4.0):
        for mode in ("coulomb", "equivalent"):
            out[V, mode] = velocity_passivity(CFG, Bg, Kg, V, mode)
    return Bg, Kg, out


def test_the_equivalent_at_one_speed_is_the_sampled_criterion_with_more_damping():
    """The old argument (the sampled criterion with b + b_eq(V), ``rig.damping`` raised) and
    the time domain with the equivalent at ``v = V`` are the same linear loop on the same
    frequencies: the same mean power, to the transient's 1e-4 of |Z_T|."""
    p, m = commensurate_frequencies(CFG)
    w = 2 * np.pi * p / (m * T)
    V = 0.3                      # v = V everywhere: below w q_max down to the slowest grid w
    assert np.all(V <= w * CFG.rig.range_of_motion)
    beq = float(coulomb_equivalent_damping(CFG.rig.coulomb_friction, V))
    more = CFG.with_overrides({"rig.damping": CFG.rig.damping + beq})
    for B, K in PAIRS[:2]:
        r = velocity_passivity(CFG, B, K, V, "equivalent", amplitude_fractions=(1.0,),
                               reversal_fractions=(0.5,), targeted=False)
        z = sampled_impedance(more, B, K, w).real
        assert r.margin_nm[0] == pytest.approx(0.5 * V * z.min(), abs=1e-4 * 0.5 * V
                                               * np.abs(sampled_impedance(more, B, K, w)).max())


def test_friction_in_the_loop_is_close_to_its_describing_function(box_verdicts):
    """What the time domain says of the describing-function argument, on the identified rig.

    The sensor measures the friction and the admittance responds to it, but it measures a
    viscous damper behind it just the same: for a single sinusoid the loop is linear in the
    friction's sampled square wave, whose fundamental is the describing function's. They differ
    only through the sampled sign pattern (where the reversals fall between ticks). Found:
    neither passes any gain at 2 and 4 rad/s (the loop generates more than either dissipates);
    at 0.5 and 1 rad/s both pass most of the box and agree on most of it; where they differ
    the friction in the loop is the worse."""
    *_, out = box_verdicts
    for V in (2.0, 4.0):
        assert not out[V, "coulomb"].passive.any() and not out[V, "equivalent"].passive.any()
    for V in (0.5, 1.0):
        c, e = out[V, "coulomb"], out[V, "equivalent"]
        assert c.passive.mean() >= 0.6 and e.passive.mean() >= 0.6
        assert np.mean(c.passive == e.passive) >= 0.8
        assert not np.any(c.passive & ~e.passive)


def test_both_fail_at_small_amplitudes_where_the_sensed_damping_is_active(box_verdicts):
    """At the box's lowest B and K, every speed fails at v -> 0 with the friction in the loop
    and with its equivalent alike: there the sampled loop turns damping behind the sensor into
    negative damping at the port (d Re Z_T / d b < 0 near 17 rad/s, eq. (S2)), so the more a
    small motion is damped behind the sensor the more energy the port returns."""
    Bg, Kg, out = box_verdicts
    i = int(np.flatnonzero((Bg == Bg.min()) & (Kg == Kg.min()))[0])
    w = np.linspace(5.0, 60.0, 400)
    step = 1e-3
    d = (sampled_impedance(CFG.with_overrides({"rig.damping": CFG.rig.damping + step}),
                           Bg[i], Kg[i], w).real
         - sampled_impedance(CFG, Bg[i], Kg[i], w).real) / step
    assert d.min() < 0
    for V in (0.5, 1.0):
        for mode in ("coulomb", "equivalent"):
            r = out[V, mode]
            assert not r.passive[i] and r.v[i] < 1e-3 * V, (V, mode)
