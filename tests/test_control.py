"""The discrete controller and the sensor model: discretization, limits, reset, encoder, noise.

The controller (:class:`wristsim.control.AdmittanceController`) must be the discrete system
that the ``sampled`` passivity criterion analyses: its steady-state response to sampled
sinusoids is compared with the criterion's own transfer functions
(``sampled._loop_polynomials``), for every form, derivative placement, delay and filter.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wristsim import sampled
from wristsim.config import load_config
from wristsim.control import AdmittanceController, sensor_filter_alpha
from wristsim.noise import WorldNoise
from wristsim.sim.sensor import SensorModel

EPS = np.finfo(float).eps
FORMS = ("spring_damper", "paper")
DERIVATIVES = ("measurement", "error")


def _cfg(**overrides):
    return load_config(overrides=overrides)


def _eval_zinv(coeffs: np.ndarray, zinv: complex | np.ndarray) -> np.ndarray:
    """Polynomial in z^-1 with coefficients (..., n) (z^0 first) at z^-1 = ``zinv``."""
    return np.sum(coeffs * np.power.outer(zinv, np.arange(coeffs.shape[-1])), axis=-1)


# -- the controller is the system the sampled criterion analyses -----------------------------

# Per world: a frequency (rad per sample) and the phasors of the angle and torque inputs. The
# inputs are independent: (Q, 0), (0, T0) and (Q, T0) separate C_theta from C_tau and check
# superposition. Frequencies span slow to just below Nyquist.
_W_T = (0.02, 0.4, 1.3, 2.8)
_Q = 0.05 * np.exp(0.4j)          # rad
_T0 = 0.04 * np.exp(-1.1j)        # Nm
_INPUTS = ((_Q, 0.0), (0.0, _T0), (_Q, _T0))


@pytest.mark.parametrize("form,derivative", list(itertools.product(FORMS, DERIVATIVES)))
@pytest.mark.parametrize("delay", [0, 1, 2])
@pytest.mark.parametrize("cutoff_hz", [0.0, 20.0])
def test_steady_state_matches_criterion_transfer_functions(form, derivative, delay, cutoff_hz):
    cfg = _cfg(**{"control.admittance_form": form, "control.derivative_on": derivative,
                  "control.delay_samples": delay, "sensor.cutoff_hz": cutoff_hz,
                  "rig.current_limit": 100.0})               # no clipping in this test
    T, kp, kd = cfg.control.period, cfg.control.kp, cfg.control.kd
    gains = [(0.05, 1.0), (0.2, 0.5)]
    worlds = [(B, K, wT, Q, T0) for B, K in gains for wT in _W_T for Q, T0 in _INPUTS]
    B = np.array([w[0] for w in worlds])
    K = np.array([w[1] for w in worlds])
    z = np.exp(1j * np.array([w[2] for w in worlds]))
    Q = np.array([w[3] for w in worlds], dtype=complex)
    T0 = np.array([w[4] for w in worlds], dtype=complex)

    # The criterion's discrete transfer functions, evaluated at each world's z.
    tau_num, tau_den, cp = sampled._loop_polynomials(cfg, B, K)
    zinv = 1.0 / z
    c_tau = np.array([_eval_zinv(tau_num[i], zinv[i]) / _eval_zinv(tau_den[i], zinv[i])
                      for i in range(len(worlds))])
    c_theta = _eval_zinv(cp, zinv)
    U = c_tau * T0 - c_theta * Q                                   # u_k = Re(U z^k)

    # Transient bound from the poles: only the filter (pole alpha) and the admittance
    # (pole p = -a1/a0) have memory; they start from zero instead of their steady state.
    # With rho = max(alpha, |p|), the admittance-output error is at most
    # rho^(k+1) |Y| + (k+1) rho^k (|b0|+|b1|)/|a0| |TF| (a geometric sum of the filter's
    # error through the admittance), and the PD adds at most a factor G over two samples.
    alpha = sensor_filter_alpha(cutoff_hz, T)
    a0, a1 = B + K * T / 2, K * T / 2 - B                      # eq. (C2), both forms
    p = -a1 / a0
    rho = np.maximum(np.abs(p), alpha)
    F = (1 - alpha) / (1 - alpha * zinv)
    if form == "spring_damper":
        A = (T / 2) * (1 + zinv) / (a0 + a1 * zinv)
        adm_in = T / np.abs(a0)                                    # (|b0| + |b1|) / |a0|
    else:
        A = (1 - zinv) / (a0 + a1 * zinv)
        adm_in = 2.0 / np.abs(a0)
    TF, Y = np.abs(F * T0), np.abs(A * F * T0)
    G = kp + 2 * kd / T if derivative == "error" else kp
    n_ticks = int(np.max(np.ceil(np.log(1e-15) / np.log(rho)))) + 60
    k = np.arange(n_ticks)[:, None]
    transient = G * ((k + 1) * rho ** np.maximum(k - 1, 0) * (Y + adm_in * TF) + rho**k * Y)
    # The backward difference starts from theta_{-1} = e_{-1} = 0 (reset) instead of the
    # sinusoid's previous sample: a one-tick kick of at most D/T (|Q| + |Y|) at k = 0.
    transient[0] += kd / T * (np.abs(Q) + Y)
    # Round-off: each recursion step adds a few ulps of its terms, amplified by the IIR
    # memory 1/(1 - rho); the phasors' arguments k w T carry k ulps of phase.
    scale = G * (Y + adm_in * TF) / (1 - rho) + (kp + 2 * kd / T) * np.abs(Q) + np.abs(U)
    roundoff = 64 * EPS * scale * (1 + np.abs(np.angle(z)) * k)

    ctrl = AdmittanceController(cfg, B, K)
    out = np.empty((n_ticks, len(worlds)))
    for i in range(n_ticks):
        zk = z**i
        out[i] = ctrl.step((Q * zk).real, (T0 * zk).real)
    # the output at tick k is u_{k-d}
    expected = (U * z ** (k - delay)).real
    err = np.abs(out - expected)
    tol = roundoff + np.where(k >= delay, np.roll(transient, delay, axis=0), np.inf)
    assert np.all(np.abs(out) < cfg.rig.max_motor_torque)         # really unclipped
    tail = slice(n_ticks - 50, n_ticks)                            # settled: round-off only
    assert np.all(err[tail] <= tol[tail]), float(np.max(err[tail] / tol[tail]))
    assert np.all(err[delay:] <= tol[delay:])
    # before the delay line fills, the output is exactly zero
    np.testing.assert_array_equal(out[:delay], 0.0)


# -- the spring-damper form is the trapezoidal update of B dy/dt + K y = tau ----------------

@pytest.mark.parametrize("form", FORMS)
def test_admittance_is_the_trapezoidal_update(form):
    # Tustin = trapezoidal rule: B (y_k - y_{k-1})/T + K (y_k + y_{k-1})/2 equals
    # (tau_k + tau_{k-1})/2 for 1/(B s + K), and (tau_k - tau_{k-1})/T for s/(B s + K),
    # to round-off, for any input (here random torques; filter off).
    cfg = _cfg(**{"control.admittance_form": form})
    T = cfg.control.period
    B, K = np.array([0.5, 0.01, 3e-3]), np.array([1.0, 0.01, 5.0])
    ctrl = AdmittanceController(cfg, B, K)
    rng = np.random.default_rng(0)
    tau = rng.normal(0.0, 0.3, size=(400, 3))
    y = np.empty_like(tau)
    for k in range(len(tau)):
        ctrl.step(np.zeros(3), tau[k])
        y[k] = ctrl.q_ref
    lhs = B * (y[1:] - y[:-1]) / T + K * (y[1:] + y[:-1]) / 2
    rhs = ((tau[1:] + tau[:-1]) / 2 if form == "spring_damper"
           else (tau[1:] - tau[:-1]) / T)
    # round-off: a few ulps of the largest term, B |y| / T, K |y| or the right side (y itself
    # is exact to a few ulps: the recursion is stable, |p| < 1)
    ymax = np.abs(y).max(axis=0)
    scale = B * ymax / T + K * ymax + np.abs(rhs).max(axis=0)
    assert np.all(np.abs(lhs - rhs) <= 64 * EPS * scale)


def _step_response_error(rate_hz: float, B: float, K: float, tau0: float) -> float:
    """max_k |y_k - y(t_k + T/2)|, y the exact solution of B y' + K y = tau0 step."""
    cfg = _cfg(**{"control.rate_hz": rate_hz})
    T = cfg.control.period
    ctrl = AdmittanceController(cfg, B, K)
    n = int(np.ceil(10 * B / K / T))
    y = np.empty(n)
    for k in range(n):
        ctrl.step(0.0, tau0)
        y[k] = ctrl.q_ref[0]
    # The samples are 0 before t = 0 and tau0 from t = 0 on; the trapezoid of the first
    # interval integrates tau0 T / 2, i.e. the trapezoidal rule sees the step at t = -T/2.
    t = np.arange(n) * T + T / 2
    exact = tau0 / K * (1.0 - np.exp(-K * t / B))
    return float(np.max(np.abs(y - exact)))


def test_spring_damper_step_response_is_second_order_accurate():
    # With x = K T / B, the trapezoidal solution is y_k = tau0/K (1 - p^k/(1 + x/2)),
    # p = (1 - x/2)/(1 + x/2). Expanding ln p = -x - x^3/12 + O(x^5) and
    # -ln(1 + x/2) = -x/2 + x^2/8 + O(x^3), its error against the continuous solution is
    # tau0/K e^{-(k+1/2)x} (k x^3/12 - x^2/8) + O(x^3). The two terms have opposite signs,
    # so its size is at most tau0/K max(x^2/8, x^2/(12 e)) = tau0/K x^2/8 (k x e^{-k x} <=
    # 1/e), reached at k = 0; (1 + x) covers the O(x^3) rest. A first-order scheme
    # (backward Euler, or the step taken at t = 0) would be off by ~ x/2 tau0/K.
    B, K, tau0 = 0.2, 1.0, 0.3
    errors = []
    for rate in (100.0, 200.0):
        x = K / (rate * B)
        bound = tau0 / K * x**2 / 8 * (1 + x)
        err = _step_response_error(rate, B, K, tau0)
        assert err <= bound
        errors.append(err)
    # O(T^2): halving T divides the error by 4 (up to the O(x) relative correction)
    assert 4 / 1.2 <= errors[0] / errors[1] <= 4 * 1.2


# -- drive limit, reset ----------------------------------------------------------------------

@pytest.mark.parametrize("delay", [0, 2])
def test_current_limit_clips_at_kt_imax(delay):
    cfg = _cfg(**{"control.delay_samples": delay})
    big = cfg.with_overrides({"rig.current_limit": 100.0})
    u_max = cfg.rig.torque_constant * cfg.rig.current_limit
    B, K = np.full(3, 0.05), np.full(3, 1.0)
    clipped, free = AdmittanceController(cfg, B, K), AdmittanceController(big, B, K)
    rng = np.random.default_rng(3)
    # angle jumps of up to 2 rad per tick: D dtheta/T reaches ~0.8 Nm, well beyond
    # k_t I_max = 0.173 Nm and below the unclipped controller's 3.85 Nm
    theta = rng.uniform(-1.0, 1.0, size=(200, 3))
    tau = rng.normal(0.0, 1.0, size=(200, 3))
    a = np.array([clipped.step(th, tq) for th, tq in zip(theta, tau, strict=True)])
    b = np.array([free.step(th, tq) for th, tq in zip(theta, tau, strict=True)])
    assert np.abs(b).max() > 2 * u_max and np.abs(b).max() < big.rig.max_motor_torque
    np.testing.assert_array_equal(a, np.clip(b, -u_max, u_max))
    assert a.max() == u_max and a.min() == -u_max          # the limit is reached, both ways


@pytest.mark.parametrize("derivative", DERIVATIVES)
@pytest.mark.parametrize("delay", [0, 1, 2])
def test_reset_gives_zero_output_at_rest(derivative, delay):
    cfg = _cfg(**{"control.derivative_on": derivative, "control.delay_samples": delay,
                  "sensor.cutoff_hz": 20.0})
    ctrl = AdmittanceController(cfg, [0.05, 0.5], [1.0, 0.1])
    rng = np.random.default_rng(4)
    for _ in range(50):                                   # arbitrary history
        ctrl.step(rng.normal(0.0, 0.3, 2), rng.normal(0.0, 0.3, 2))
    ctrl.reset()
    out = np.array([ctrl.step(np.zeros(2), np.zeros(2)) for _ in range(delay + 20)])
    np.testing.assert_array_equal(out, 0.0)
    np.testing.assert_array_equal(ctrl.q_ref, 0.0)
    # At rest at theta0: no derivative kick; the admittance reference is 0, so the only
    # output is the P term -P theta0, constant from the first undelayed tick.
    theta0 = np.array([0.3, -0.2])
    ctrl.reset(theta0)
    out = np.array([ctrl.step(theta0, np.zeros(2)) for _ in range(delay + 20)])
    np.testing.assert_array_equal(out[:delay], 0.0)
    np.testing.assert_array_equal(out[delay:], np.broadcast_to(-cfg.control.kp * theta0,
                                                               out[delay:].shape))


def test_controller_rejects_bad_gains():
    cfg = _cfg()
    for B, K in ((0.0, 1.0), (1.0, 0.0), (-1.0, 1.0), (np.nan, 1.0)):
        with pytest.raises(ValueError):
            AdmittanceController(cfg, B, K)


# -- the sensor model ------------------------------------------------------------------------

def test_encoder_quantizes_to_counts_at_the_handler():
    cfg = _cfg(**{"sensor.noise_std": 0.0})
    cpr, kr = cfg.rig.encoder_counts_per_rev, cfg.rig.gear_ratio
    step = 2 * np.pi / (cpr * kr)                       # one count of the motor encoder
    # 2 pi / (2000 qc x 3.5) = 0.898 mrad at the handler
    assert step == pytest.approx(0.898e-3, abs=0.5e-6)
    sm = SensorModel(cfg, np.random.default_rng(0))
    q = np.linspace(-1.0, 1.0, 100_003)
    theta, tau = sm.measure(q, np.zeros_like(q))
    counts = theta / step
    # theta = n step, then theta / step: two roundings, so |counts - n| <= 2 EPS |n|; theta
    # is q to the nearest count, up to its own rounding EPS |theta|
    assert np.all(np.abs(counts - np.round(counts)) <= 2 * EPS * np.abs(counts))
    assert np.all(np.abs(theta - q) <= step / 2 + 2 * EPS * (np.abs(q) + step))
    assert np.all(np.diff(theta) >= 0)                  # a staircase
    n_levels = np.unique(np.round(counts)).size
    assert abs(n_levels - 2.0 / step) <= 2
    np.testing.assert_array_equal(tau, 0.0)
    ideal = SensorModel(_cfg(**{"rig.encoder_counts_per_rev": 0}), np.random.default_rng(0))
    np.testing.assert_array_equal(ideal.measure(q, q)[0], q)


def test_torque_resolution_quantizes():
    cfg = _cfg(**{"sensor.noise_std": 0.0, "sensor.resolution": 0.01})
    sm = SensorModel(cfg, np.random.default_rng(0))
    tau = np.linspace(-0.5, 0.5, 10_001)
    _, meas = sm.measure(np.zeros_like(tau), tau)
    # meas = n 0.01, then meas / 0.01: two roundings (|.| <= 2 EPS |n|); meas is tau to the
    # nearest 0.01 Nm up to the roundings of tau / 0.01 and of n 0.01
    n = meas / 0.01
    assert np.all(np.abs(n - np.round(n)) <= 2 * EPS * np.abs(n))
    assert np.all(np.abs(meas - tau) <= 0.005 + 4 * EPS * (np.abs(tau) + 0.01))


def test_torque_noise_comes_only_from_the_injected_generator():
    cfg = _cfg(**{"sensor.noise_std": 1e-3})
    n = 200_000
    tau = np.linspace(-1.0, 1.0, n)
    q = np.zeros(n)

    def draw(seed, tau_in=tau):
        np.random.seed(seed + 1000)  # noqa: NPY002 -- the legacy global state must not matter
        return SensorModel(cfg, np.random.default_rng(seed)).measure(q, tau_in)[1] - tau_in

    a, b = draw(7), draw(7)
    np.testing.assert_array_equal(a, b)                       # same seed, same noise
    assert not np.array_equal(a, draw(8))                     # another seed, other noise
    # additive and independent of the signal: same seed, other torques, same noise
    np.testing.assert_allclose(draw(7, 0.5 * tau), a, rtol=0, atol=4 * EPS)
    # statistics: sample std of n normals has relative sd 1/sqrt(2n); mean has sd s/sqrt(n)
    s = cfg.sensor.noise_std
    assert abs(a.std() / s - 1.0) <= 5 / np.sqrt(2 * n)
    assert abs(a.mean()) <= 5 * s / np.sqrt(n)
    # white: lag-1 autocorrelation within 5 sd (1/sqrt(n)) of 0
    assert abs(np.corrcoef(a[1:], a[:-1])[0, 1]) <= 5 / np.sqrt(n)
    # no noise: the generator is not touched
    quiet = _cfg(**{"sensor.noise_std": 0.0})
    g = np.random.default_rng(1)
    before = g.bit_generator.state
    np.testing.assert_array_equal(SensorModel(quiet, g).measure(q, tau)[1], tau)
    assert g.bit_generator.state == before


def test_torque_noise_per_world_streams():
    # With per-world streams, world i's noise depends on its own generator only.
    cfg = _cfg(**{"sensor.noise_std": 1e-3})
    seeds = [11, 12, 13]
    both = SensorModel(cfg, WorldNoise([np.random.default_rng(s) for s in seeds]))
    alone = SensorModel(cfg, WorldNoise([np.random.default_rng(seeds[1])]))
    a = np.array([both.measure(np.zeros(3), np.zeros(3))[1] for _ in range(600)])
    b = np.array([alone.measure(np.zeros(1), np.zeros(1))[1] for _ in range(600)])
    np.testing.assert_array_equal(a[:, 1], b[:, 0])
