"""The empirical Z-width: the simulator's energy probe against the sampled criterion.

:func:`wristsim.sim.probe.probe` imposes ``q = Q sin(w t)`` on the handler (probe weld) and
measures ``Re Z_sim(w)``, the mean absorbed power per unit damper; the ``sampled`` criterion
predicts it as ``Re Z_T(w)`` (:func:`wristsim.sampled.sampled_impedance`). Linear setting:
no sensor noise, ideal encoder.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIRST_READING

from wristsim import passivity, sampled
from wristsim.config import load_config
from wristsim.sim.probe import probe

LINEAR = {"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0}
#: Probe periods: the highest probe frequency (3 ticks, 2/3 of Nyquist), then at or below
#: half the Nyquist frequency (>= 4 controller periods).
TICKS = (3, 4, 6, 10, 25)


@pytest.fixture(scope="module")
def cfg():
    return load_config(FIRST_READING, overrides=LINEAR)


def _damping_scale(cfg) -> float:
    """The physical damping the loop renders at low frequency, b + k_r D [Nms/rad]."""
    return cfg.rig.damping + cfg.rig.gear_ratio * cfg.control.kd


def _deviation_bound(cfg, w) -> np.ndarray:
    """Bound on |Re Z_sim - Re Z_T| [Nms/rad] below Nyquist.

    The probe sums tau_n (v_n + v_{n+1})/2 dt over the physics steps (eq. P1). For the
    inertia J behind the sensor, semi-implicit Euler gives tau_n = J (v_{n+1} - v_n)/dt + ...,
    and the midpoint sum telescopes to Delta(J v^2 / 2), which vanishes over whole periods
    (with v_{n+1} alone it would leave (J/2) dt <qdd^2>, i.e. a spurious J w^2 dt / 2). What
    is left is first order in dt from the probe weld (time constant 2 dt) and the
    integration of the stiff weld spring; allow J w^2 dt for it. The transient left after
    the probe's 8 slowest time constants (e^-8 ~ 3e-4) and the window's round-off: 1 % of
    b + k_r D (the floor below which no convergence in dt can be seen).
    """
    J = cfg.rig.reflected_rotor_inertia
    return J * np.asarray(w) ** 2 * cfg.sim.timestep + 0.01 * _damping_scale(cfg)


def test_probe_matches_the_sampled_criterion_and_converges_in_dt(cfg):
    # Gains on both sides of the boundary (the error is a property of the plant model,
    # not of the gains); settling is fast for both (imposed-motion poles |z| < 0.75).
    B, K = np.array([0.05, 1e-3]), np.array([1.0, 0.1])
    assert np.all(np.abs(sampled.imposed_motion_poles(cfg, B, K)) < 0.81)
    errs = []
    # twice the default step, then the default (1 ms and 0.5 ms; both divide T = 10 ms)
    for dt in (2 * cfg.sim.timestep, cfg.sim.timestep):
        c = cfg.with_overrides({"sim.timestep": dt})
        r = probe(c, B, K, ticks_per_period=TICKS, targeted=False)
        assert not r.saturated.any()
        err = np.abs(r.re_z - r.re_z_predicted)
        errs.append(err)
        if dt == cfg.sim.timestep:
            bound = _deviation_bound(c, r.w)
            assert np.all(err <= bound), (err, bound)
    # first order in dt: halving it clearly shrinks the deviation wherever the dt-dependent
    # part dominates the floor (at least twice the floor of the bound)
    floor = 0.01 * _damping_scale(cfg)
    visible = errs[0] > 2 * floor
    assert visible.sum() >= 3, "the dt-dependent deviation must be visible somewhere"
    ratio = errs[1][visible] / errs[0][visible]
    assert np.all(ratio <= 0.7), ratio


def test_probe_agrees_with_the_criterion_on_passivity(cfg):
    # Passive by a clear margin (>= 15 % of b + k_r D): absorbs energy at every probe
    # frequency, the default grid from near Nyquist to slow movements plus the criterion's
    # worst frequency. Clearly non-passive (margin <= -0.01 Nms/rad, beyond the probe's
    # deviation bound at the pair's own worst frequency): generates energy somewhere.
    passive = [(0.05, 1.0), (0.1, 10.0)]
    active = [(5e-4, 0.1), (1e-3, 0.1), (2e-4, 0.2)]
    B = np.array([p[0] for p in passive + active])
    K = np.array([p[1] for p in passive + active])
    margin = passivity.margin(cfg, B, K, "sampled")
    n_p = len(passive)
    assert np.all(margin[:n_p] >= 0.15 * _damping_scale(cfg))
    assert np.all(np.isfinite(margin[n_p:])) and np.all(margin[n_p:] <= -0.01)
    # 0.02 rad: small enough that the strongest non-passive pair does not reach the
    # drive's current limit near Nyquist (the comparison is linear)
    r = probe(cfg, B, K, targeted=True, amplitude=0.02)
    assert not r.saturated.any()
    w_star = r.w[:, -1]                                   # each pair's targeted frequency
    assert np.all(r.re_z_predicted[n_p:, -1] + _deviation_bound(cfg, w_star[n_p:]) < 0)
    np.testing.assert_array_equal(r.passive, [True] * n_p + [False] * len(active))
    assert np.all(r.min_mean_power[:n_p] >= 0)
    assert np.all(r.mean_power[n_p:, -1] < 0)             # at the predicted worst frequency
    assert np.all(r.re_z[n_p:, -1] < 0)


def test_probe_is_silent_and_reports_progress_to_its_callback(cfg, capfd):
    """The library prints nothing; a ``progress`` callback gets ``(tick, n_ticks)`` every
    ``n_ticks // 20`` ticks from 0, and the result does not depend on it."""
    calls: list[tuple[int, int]] = []
    kwargs = {"ticks_per_period": (3,), "targeted": False, "periods": 1, "settle_cap_s": 0.5}
    quiet = probe(cfg, [0.05], [1.0], **kwargs)
    told = probe(cfg, [0.05], [1.0], progress=lambda k, n: calls.append((k, n)), **kwargs)
    out = capfd.readouterr()
    assert out.out == "" and out.err == ""
    np.testing.assert_array_equal(quiet.mean_power, told.mean_power)
    ticks, totals = zip(*calls, strict=True)
    (n,) = set(totals)
    assert list(ticks) == list(range(0, n, max(1, n // 20)))
