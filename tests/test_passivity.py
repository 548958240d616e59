"""Independent checks of :mod:`wristsim.passivity` (criteria ``paper``, ``exact``, ``sampled``),
:mod:`wristsim.continuous` and :mod:`wristsim.sampled`.

Nothing here is copied from the implementation: the continuous impedance is re-derived with
sympy from the block diagram (handler inertia ``J_h`` in front of the flange sensor; inertia
``J = k_r^2 J_rotor``, damping ``b`` and motor torque ``k_r u`` behind it; ``q_Y = H tau_s``;
PD on the error or on the measurement), the paper's eqs. 2 and 4 are typed in from the paper,
the sampled-data behaviour is checked against closed forms (virtual wall) and against a
time-domain simulation that steps the real controller (:class:`AdmittanceController`) under
imposed port motion and integrates the absorbed power exactly.

Tolerances are derived from float64 rounding (``EPS`` times the size of the terms that
cancel), from the transient left in a finite simulation window, from the frequency-grid
spacing, or from the order of the sampling error ``O(w T)``; each is explained where used.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp
from conftest import FIRST_READING

from wristsim import continuous as cont
from wristsim import passivity as ps
from wristsim import sampled as sd
from wristsim.config import load_config
from wristsim.control import AdmittanceController

BASE = load_config(FIRST_READING)
EPS = float(np.finfo(float).eps)
CASES = [("spring_damper", "error"), ("spring_damper", "measurement"),
         ("paper", "error"), ("paper", "measurement")]
CASE_IDS = [f"{f}-{d}" for f, d in CASES]
# controller inputs exactly as the analysis assumes: no noise, ideal encoder, no clamp in reach
IDEAL = {"sensor.noise_std": 0.0, "sensor.resolution": 0.0, "rig.encoder_counts_per_rev": 0,
         "rig.current_limit": 100.0}


def make(overrides: dict, form: str | None = None, der: str | None = None):
    """The default config with dotted overrides (and optionally the admittance case)."""
    over = dict(overrides)
    if form is not None:
        over["control.admittance_form"] = form
    if der is not None:
        over["control.derivative_on"] = der
    return BASE.with_overrides(over)


def rig_params(cfg):
    """(J behind the sensor, J_h in front, b, k_r, P, D) read from the config."""
    r, c = cfg.rig, cfg.control
    return (r.gear_ratio**2 * r.rotor_inertia, r.handler_inertia, r.damping, r.gear_ratio,
            c.kp, c.kd)


# --------------------------------------------------------------------------------------------
# The block diagram, derived symbolically
# --------------------------------------------------------------------------------------------

SJ, SJH, SB0, SKR, SP, SD, SB, SK = sp.symbols("J J_h b k_r P D B K", positive=True)
PARAMS = (SJ, SJH, SB0, SKR, SP, SD, SB, SK)
S = sp.symbols("s")
W = sp.symbols("omega", positive=True)


@functools.cache
def block_diagram(form: str, der: str) -> dict:
    """Solve the loop equations for ``Z = tau_h / (s q)`` and ``Re Z(jw) = R(w^2)/|Delta|^2``."""
    q = sp.Integer(1)                                        # Z is linear: normalise q(s) = 1
    tau_s, tau_h, u, q_y = sp.symbols("tau_s tau_h u q_Y")
    H = 1 / (SB * S + SK) if form == "spring_damper" else S / (SB * S + SK)
    pd = (SD * S + SP) * (q_y - q) if der == "error" else SP * (q_y - q) - SD * S * q
    eqs = [sp.Eq(tau_s, SJ * S**2 * q + SB0 * S * q - SKR * u),  # behind the sensor
           sp.Eq(tau_h, SJH * S**2 * q + tau_s),                 # handler in front of it
           sp.Eq(q_y, H * tau_s),                                # admittance
           sp.Eq(u, pd)]                                         # PD position loop
    sol = sp.solve(eqs, [tau_s, tau_h, u, q_y], dict=True)[0]
    Z = sp.cancel(sol[tau_h] / (S * q))
    Zc = sp.cancel(Z - SJH * S)               # J_h s is lossless; the rest carries Re Z
    num, den = sp.fraction(Zc)
    delta = sp.expand(sp.cancel(den / S))
    norm = delta.coeff(SK, 1)                 # scale Delta as "B s + K + ..."
    num, delta = sp.expand(num / norm), sp.expand(delta / norm)
    assert sp.expand(delta.coeff(SK, 1)) == 1
    d_jw = delta.subs(S, sp.I * W)
    d2 = sp.expand(d_jw * sp.conjugate(d_jw))
    R = sp.expand(sp.re(sp.expand(sp.expand(num.subs(S, sp.I * W) / (sp.I * W))
                                  * sp.conjugate(d_jw))))
    Rp = sp.Poly(R, W)
    assert Rp.degree() <= 4 and all(Rp.coeff_monomial(W**k) == 0 for k in (1, 3))
    abc = tuple(sp.expand(Rp.coeff_monomial(W**k)) for k in (4, 2, 0))   # a, b1, c
    d2p = sp.Poly(d2, W)
    d2c = tuple(sp.expand(d2p.coeff_monomial(W**k)) for k in (0, 2, 4))    # in x = w^2
    lam = functools.partial(sp.lambdify, modules="numpy")
    return {
        "Z": Z, "num": sp.Poly(num, S), "delta": sp.Poly(delta, S), "abc": abc,
        "f_zc": lam((*PARAMS, S), num / (S * delta)),
        "f_abc": [lam(PARAMS, e) for e in abc],
        # the same sums with every monomial made positive: the size of what cancels
        "f_abc_abs": [lam(PARAMS, sp.Add(*[abs(t) for t in sp.Add.make_args(e)]))
                      for e in abc],
        "f_d2": [lam(PARAMS, e) for e in d2c],
        "f_num": [lam(PARAMS, e) for e in sp.Poly(num, S).all_coeffs()],
        "f_delta": [lam(PARAMS, e) for e in sp.Poly(delta, S).all_coeffs()],
    }


def _bcast(f, args):
    shape = np.broadcast_shapes(*[np.shape(a) for a in args])
    return np.broadcast_to(np.asarray(f(*args), dtype=float), shape)


def my_abc(model, args, key="f_abc"):
    return [_bcast(f, args) for f in model[key]]


def my_d2(model, args, x):
    d0, d1, d2 = (_bcast(f, args) for f in model["f_d2"])
    return d0 + d1 * x + d2 * x**2


def horner_condition(coeffs, s):
    """Condition number of evaluating a polynomial (highest power first) at ``s``:
    ``sum_k |c_k| |s|^k / |p(s)|``."""
    c = np.asarray(coeffs, dtype=float)
    powers = np.abs(np.asarray(s))[..., None] ** np.arange(c.size - 1, -1, -1)
    return (np.abs(c) * powers).sum(-1) / np.abs(np.polyval(c, s))


def poly_roots(coeffs):
    """Roots of polynomials with coefficient arrays (..., n+1), highest first; NaN padded."""
    coeffs = np.asarray(coeffs, dtype=float)
    out = np.full((*coeffs.shape[:-1], coeffs.shape[-1] - 1), np.nan, dtype=complex)
    flat_c = coeffs.reshape(-1, coeffs.shape[-1])
    flat_o = out.reshape(-1, out.shape[-1])
    for i, c in enumerate(flat_c):
        r = np.roots(np.trim_zeros(c, "f"))
        flat_o[i, :r.size] = r
    return out


# --------------------------------------------------------------------------------------------
# 1. the "exact" criterion
# --------------------------------------------------------------------------------------------


def _dyadic(rng, lo, hi, denom=16):
    """A random multiple of 1/denom in [lo, hi]: exact in float64, so products stay exact."""
    return int(rng.integers(round(lo * denom), round(hi * denom) + 1)) / denom


@pytest.mark.parametrize(("form", "der"), CASES, ids=CASE_IDS)
def test_realpart_numerator_equals_symbolic_derivation(form, der):
    """``realpart_numerator`` is the sympy-derived (a, b1, c) as polynomials in all parameters.

    Checked in exact rational arithmetic at 40 random dyadic points (every float operation
    of the implementation is then exact: <= 4 factors of <= 12 significant bits each). Two
    different polynomials of degree <= 5 agree at a random point of a grid with >= 16 values
    per variable with probability <= 5/16 (Schwartz-Zippel); 40 points leave < 1e-20.
    """
    model = block_diagram(form, der)
    rng = np.random.default_rng(101)
    for _ in range(40):
        kr = float(2 ** rng.integers(0, 5))                    # power of two: J/kr^2 exact
        J = _dyadic(rng, 1 / 16, min(kr**2, 16.0))
        b, P, D = _dyadic(rng, 0, 10), _dyadic(rng, 1 / 16, 100), _dyadic(rng, 0, 10)
        B, K = _dyadic(rng, 1 / 16, 64), _dyadic(rng, 1 / 16, 64)
        cfg = make({"rig.gear_ratio": kr, "rig.rotor_inertia": J / kr**2,
                    "rig.handler_inertia": _dyadic(rng, 0, 1), "rig.damping": b,
                    "control.kp": P, "control.kd": D}, form, der)
        assert rig_params(cfg)[0] == J
        got = cont.realpart_numerator(cfg, B, K)
        vals = dict(zip(PARAMS, [sp.Rational(Fraction(v)) for v in (*rig_params(cfg), B, K)],
                        strict=True))
        for name, g, expr in zip(("a", "b1", "c"), got, model["abc"], strict=True):
            want = Fraction(str(expr.subs(vals)))
            assert Fraction(float(g)) == want, (name, dict(J=J, b=b, kr=kr, P=P, D=D, B=B, K=K))


def test_impedance_reduces_to_paper_eq2():
    """J_h = 0, b = 0, paper form, D on the error: ``impedance`` is eq. 2 coefficient by
    coefficient: ``[J s^2 + (D s + P) k_r](B s + K) / (s [D k_r s^2 + (B + P k_r) s + K])``."""
    rng = np.random.default_rng(7)
    for _ in range(25):
        kr, J = 10 ** rng.uniform(0, 1.5), 10 ** rng.uniform(-5, -2)
        P, D = 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-4, -1)
        B, K = 10 ** rng.uniform(-3, 1), 10 ** rng.uniform(-2, 2)
        cfg = make({"rig.gear_ratio": kr, "rig.rotor_inertia": J / kr**2,
                    "rig.handler_inertia": 0.0, "rig.damping": 0.0, "control.kp": P,
                    "control.kd": D}, "paper", "error")
        J = rig_params(cfg)[0]
        Z, poles = cont.impedance(cfg, B, K)
        num_eq2 = np.polymul([J, D * kr, P * kr], [B, K])
        den_eq2 = np.array([D * kr, B + P * kr, K, 0.0])
        num, den = np.asarray(Z.num_list[0][0]), np.asarray(Z.den_list[0][0])
        assert num.size == 4 and den.size == 4          # nothing cancelled
        scale = den[0] / den_eq2[0]
        # ``impedance`` multiplies the polynomials out (no cancellation, no root finding):
        # with b = 0, J_h = 0 every coefficient here is a sum of at most two products of
        # positive factors (J = k_r^2 J_rotor one more), on both sides, so each differs by at
        # most ~4 roundings per side plus the scale's: 10 EPS. s Delta's constant term is an
        # exact 0 on both sides. (Measured: identical.)
        np.testing.assert_allclose(den / scale, den_eq2, rtol=10 * EPS, atol=0)
        np.testing.assert_allclose(num / scale, num_eq2, rtol=10 * EPS, atol=0)
        want_poles = np.sort_complex(np.concatenate([[0.0], np.roots(den_eq2[:3])]))
        # a simple root r of p moves by EPS sum_k |c_k| |r|^k / |p'(r)| under a backward
        # stable root finder (companion eigenvalues, both sides); 16 times that per root
        c0, c1, c2 = den_eq2[:3]
        r = want_poles
        root_cond = EPS * (abs(c0) * abs(r)**2 + abs(c1) * abs(r) + abs(c2)) / abs(2 * c0 * r + c1)
        assert np.all(np.abs(np.sort_complex(poles) - want_poles) <= 16 * root_cond)


def _random_rigs(rng, n):
    """Wide log-uniform rigs; 20 % without damping, 10 % without D."""
    kr = 10 ** rng.uniform(0, 2, n)
    return {
        "J": 10 ** rng.uniform(-5, -1, n), "Jh": rng.uniform(0, 1e-2, n),
        "b": np.where(rng.random(n) < 0.2, 0.0, 10 ** rng.uniform(-5, 0, n)),
        "kr": kr, "P": 10 ** rng.uniform(-3, 1, n),
        "D": np.where(rng.random(n) < 0.1, 0.0, 10 ** rng.uniform(-5, 0, n)),
    }


@pytest.mark.parametrize(("form", "der"), CASES, ids=CASE_IDS)
def test_exact_against_dense_frequency_sweep(form, der):
    """``margin(..., "exact")`` has the sign of ``min_w Re Z(jw)`` on 1000 random rigs x 4 gains.

    Re Z(jw) is evaluated from the sympy-derived Z (and, for 25 rigs, from the
    python-control TF returned by ``impedance``) on a per-pair frequency sweep:

    - 2000 log-spaced points from 1e-3 x the smallest to 1e3 x the largest |root| of the
      numerator and denominator of Z (beyond them Re Z has reached its asymptotes), plus
    - the analytic points of the sympy-derived R(x) = a x^2 + b1 x + c: its vertex
      x* = -b1/(2a) and 2x1, 100x1 past its root x1 = -c/b1. R has at most one negative
      interval on x >= 0 and it contains x* (a > 0) or [x1, inf) (a = 0), so any negative
      Re Z is seen by the sweep, not only by luck of the grid.

    Excluded band: pairs whose swept minimum is within ``1e-9 sigma`` of 0 (sigma = largest
    |Re Z| on the sweep) or within 1e3 EPS |Z| (rounding of Re Z where Z is nearly
    reactive). The value of the margin is also checked against the sympy R/|Delta|^2.
    """
    model = block_diagram(form, der)
    seed = 1000 + CASES.index((form, der))
    rng = np.random.default_rng(seed)
    n, m = 1000, 4
    rig = _random_rigs(rng, n)
    B = 10 ** rng.uniform(-4, 2, (n, m))
    K = 10 ** rng.uniform(-3, 3, (n, m))
    margin = np.empty((n, m))
    z_tf = {}
    for i in range(n):
        cfg = make({"rig.gear_ratio": rig["kr"][i],
                    "rig.rotor_inertia": rig["J"][i] / rig["kr"][i] ** 2,
                    "rig.handler_inertia": rig["Jh"][i], "rig.damping": rig["b"][i],
                    "control.kp": rig["P"][i], "control.kd": rig["D"][i]}, form, der)
        rig["J"][i] = rig_params(cfg)[0]          # the value the config really holds
        margin[i] = ps.margin(cfg, B[i], K[i], "exact")
        if i < 25:
            z_tf[i] = [cont.impedance(cfg, B[i, j], K[i, j])[0] for j in range(m)]

    args = (*(np.broadcast_to(rig[k][:, None], (n, m)) for k in ("J", "Jh", "b", "kr", "P", "D")),
            B, K)
    a, b1, c = my_abc(model, args)
    num_c = np.stack([_bcast(f, args) for f in model["f_num"]], -1)
    den_c = np.stack([_bcast(f, args) for f in model["f_delta"]], -1)
    roots = np.abs(np.concatenate([poly_roots(num_c), poly_roots(den_c)], -1))
    roots = np.where(roots > 0, roots, np.nan)
    w_lo, w_hi = np.nanmin(roots, -1) * 1e-3, np.nanmax(roots, -1) * 1e3
    g = np.linspace(0.0, 1.0, 2000)
    w = np.exp(np.log(w_lo)[..., None] + np.log(w_hi / w_lo)[..., None] * g)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_star = np.where((a > 0) & (b1 < 0), -b1 / (2 * a), np.nan)
        x_1 = np.where(b1 < 0, -c / b1, np.nan)
        extra = np.sqrt(np.stack([x_star, 2 * x_1, 100 * x_1], -1))
    extra = np.where(np.isfinite(extra) & (extra > 0), extra, w_lo[..., None])
    w = np.concatenate([w, extra], -1)
    ex = tuple(np.asarray(v)[..., None] for v in args)
    zc = model["f_zc"](*ex, 1j * w)
    assert np.all(np.isfinite(zc))
    re = zc.real
    sigma = np.abs(re).max(-1)
    i_min = re.argmin(-1)
    re_min = re.min(-1)
    z_at = np.abs(np.take_along_axis(zc, i_min[..., None], -1)[..., 0])
    band = (np.abs(re_min) <= 1e-9 * sigma) | (np.abs(re_min) <= 1e3 * EPS * z_at)
    passive, swept = margin >= 0, re_min >= 0
    bad = (passive != swept) & ~band
    assert not bad.any(), (
        f"{bad.sum()} disagreements, e.g. "
        + str({k: v[np.argwhere(bad)[0][0]] for k, v in rig.items()})
        + f" B,K={B[bad][0]:.4g},{K[bad][0]:.4g} margin={margin[bad][0]:.4g} "
        f"swept min={re_min[bad][0]:.4g}")
    assert band.mean() < 0.01                       # the band really is thin
    assert 0.1 < passive.mean() < 0.9               # both verdicts well represented

    # the margin's value: Re Z at the minimiser of R (vertex, or x = 0), or the w -> inf
    # limit b1/d1 of (b1 x + c)/(d0 + d1 x) when R is linear and falling
    d_0, d_1, d_2 = (_bcast(f, args) for f in model["f_d2"])
    lin_neg = (a == 0) & (b1 < 0)
    x_m = np.where(np.isfinite(x_star), x_star, 0.0)
    r_m = a * x_m**2 + b1 * x_m + c
    d2_m = d_0 + d_1 * x_m + d_2 * x_m**2
    assert not np.any(lin_neg & (d_2 > 0))          # J > 0 here: never the degenerate case
    a_abs, b1_abs, c_abs = my_abc(model, args, "f_abc_abs")
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.where(lin_neg, b1 / d_1, r_m / d2_m)
        # rounding: EPS times the sum of the magnitudes of the monomials that cancel
        size = np.where(lin_neg, b1_abs / d_1,
                        (a_abs * x_m**2 + b1_abs * x_m + c_abs) / d2_m)
    np.testing.assert_array_less(np.abs(margin - want), 1e3 * EPS * size + 1e-300)

    # the python-control transfer function from ``impedance`` (Z1's polynomials multiplied
    # out, nothing cancelled) is the same rational function as the sympy-derived one, each
    # evaluated in float64. Horner's rule on a degree-n polynomial errs by at most
    # 2n EPS sum_k |c_k| |s|^k (complex arithmetic: twice that), i.e. 4n EPS kappa |p(s)| with
    # the evaluation's condition number kappa = sum_k |c_k| |s|^k / |p(s)|; n <= 4 here, and a
    # quotient adds the relative errors of its two polynomials. So the two values differ by
    # at most 16 EPS (kappa of the four polynomials, summed) |Z| (measured: <= 1.5 EPS kappa).
    for i, tfs in z_tf.items():
        for j, tf in enumerate(tfs):
            s_jw = 1j * w[i, j]
            z_got = tf(s_jw)
            kappa = (horner_condition(tf.num_list[0][0], s_jw)
                     + horner_condition(tf.den_list[0][0], s_jw)
                     + horner_condition(num_c[i, j], s_jw)
                     + horner_condition(den_c[i, j], s_jw))
            tol = 16 * EPS * kappa * np.abs(z_got)
            assert np.all(np.abs(z_got - zc[i, j] - rig["Jh"][i] * s_jw) <= tol)
            k = z_got.real.argmin()
            if abs(z_got.real[k]) > tol[k] and not band[i, j]:
                assert (z_got.real[k] >= 0) == passive[i, j]


def test_impedance_has_no_spurious_cancellations():
    """``impedance`` must return eq. (Z1), not an approximation of it.

    Minimal case: default rig, spring-damper, D on the measurement, B = 1, K = 1e4. The
    zero of (B s + K) at -1e4 and the pole of Delta at -(K + k_r P)/B = -10000.067 are
    6.7e-6 apart (relative) - distinct - but ``ct.minreal``'s default tolerance (1000
    sqrt(EPS) |z| = 1.5e-5 |z|) cancels them: the returned poles lack -10000.067 and
    Z(j 1e3) is off by 6.7e-6 relative (rounding would be ~1e-15). Cancel only exact
    common factors (e.g. ``minreal(tol=...)`` at rounding level, or no minreal).
    """
    cfg = make({}, "spring_damper", "measurement")
    model = block_diagram("spring_damper", "measurement")
    B, K = 1.0, 1.0e4
    Z, poles = cont.impedance(cfg, B, K)
    args = (*rig_params(cfg), B, K)
    w = np.logspace(1, 6, 11)
    z_ref = model["f_zc"](*args, 1j * w) + args[1] * 1j * w
    want_poles = np.concatenate([[0.0], poly_roots([f(*args) for f in model["f_delta"]])])
    assert poles.size == want_poles.size, (poles, want_poles)
    # degree <= 3 polynomials evaluated in float64: 1e-12 is ~1e4 x the rounding
    np.testing.assert_allclose(Z(1j * w), z_ref, rtol=1e-12)


# --------------------------------------------------------------------------------------------
# 2. the "paper" criterion
# --------------------------------------------------------------------------------------------


def test_paper_criterion_is_eq4_with_inertia_behind_the_sensor():
    """``margin(..., "paper")`` = ``B^2 D + K (J P - D^2 k_r)`` with J = k_r^2 J_rotor only."""
    rng = np.random.default_rng(3)
    for form, der in CASES:           # eq. 4 does not depend on the case: neither may this
        for _ in range(10):
            kr, Jr = 10 ** rng.uniform(0, 1.5), 10 ** rng.uniform(-6, -3)
            P, D = 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-4, -1)
            cfg = make({"rig.gear_ratio": kr, "rig.rotor_inertia": Jr,
                        "rig.handler_inertia": 10 ** rng.uniform(-4, -2),
                        "rig.damping": 10 ** rng.uniform(-3, -1), "control.kp": P,
                        "control.kd": D}, form, der)
            B = 10 ** rng.uniform(-3, 1, 50)
            K = 10 ** rng.uniform(-3, 2, 50)
            J = kr**2 * Jr
            eq4 = B**2 * D + K * (J * P - D**2 * kr)
            terms = B**2 * D + K * (J * P + D**2 * kr)
            np.testing.assert_array_less(np.abs(ps.margin(cfg, B, K, "paper") - eq4),
                                         8 * EPS * terms)
            # the handler inertia (in front of the sensor) must not enter
            J_wrong = J + cfg.rig.handler_inertia
            assert np.abs(K * (J_wrong - J) * P).min() > 1e3 * EPS * terms.max()


def test_eq4_passive_while_low_frequency_damping_is_negative():
    """Paper form, D on the error, b = 0, K < P^2 k_r / D: eq. 4 holds but Re Z(jw) < 0.

    Default rig (J = 3.5^2 x 5.42e-5 = 6.64e-4 kg m^2, P = 0.01925, D = 0.00385, k_r = 3.5):
    P^2 k_r / D = 0.337 Nm/rad. With B = 0.5, K = 0.1: eq. 4 = 9.6e-4 - 3.9e-6 > 0. The
    rendered damping at w -> 0 is k_r (D - P^2 k_r / K) = -0.0319 Nms/rad (from eq. 2:
    Re Z(0) = R(0)/K^2 with R(0) = k_r K (D K - P^2 k_r)).
    """
    cfg = make({"rig.handler_inertia": 0.0, "rig.damping": 0.0}, "paper", "error")
    J, _, _, kr, P, D = rig_params(cfg)
    B, K = 0.5, 0.1
    assert K < P**2 * kr / D
    assert B**2 * D + K * (J * P - D**2 * kr) > 0
    assert ps.is_passive(cfg, B, K, "paper")
    Z, _ = cont.impedance(cfg, B, K)
    limit = kr * (D - P**2 * kr / K)
    assert limit < -0.03
    # the stated limit is the block diagram's R(0)/|Delta(0)|^2
    model = block_diagram("paper", "error")
    args = (*rig_params(cfg), B, K)
    _, _, c = (float(v) for v in my_abc(model, args))
    np.testing.assert_allclose(limit, c / float(my_d2(model, args, 0.0)), rtol=1e-12)
    for w in (1e-4, 1e-3, 1e-2):
        z = Z(1j * w)
        assert z.real < 0
        # and the TF's Re Z(jw) is R(w^2)/|Delta(jw)|^2 (Z ~ 1/w here: rounding ~ EPS |Z|)
        a, b1, c = (float(v) for v in my_abc(model, args))
        want = (a * w**4 + b1 * w**2 + c) / float(my_d2(model, args, w**2))
        assert abs(z.real - want) <= 1e3 * EPS * abs(z)
    assert not ps.is_passive(cfg, B, K, "exact")


# --------------------------------------------------------------------------------------------
# 3. "sampled" against the continuous behaviour as the rate rises
# --------------------------------------------------------------------------------------------

RATES = (100.0, 1000.0, 10000.0)


@pytest.mark.parametrize(("form", "der"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize("kd", [0.0, 0.00385])
@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_impedance_converges_to_continuous_first_order(form, der, kd, delay):
    """At fixed w, ``Z_T(w) - Z(jw) = O(T)`` (hold, backward difference, one-sample sensor
    path and delay each contribute ``-s T/2``-type terms; Tustin is O(T^2)).

    With e(T) = c1 T + c2 T^2 the observed order between rates r and 10 r is
    ``1 + log10((1 + c2 T)/(1 + c2 T/10))``; dimensionally ``|c2/c1| <~ w_max``, the largest
    of w and the |poles|/|zeros| of Z, so the order must lie within
    ``log10(1 + 2 w_max T)`` of 1.
    """
    model = block_diagram(form, der)
    w = np.array([0.3, 3.0, 10.0])
    for B, K in ((0.5, 1.0), (0.01, 0.1)):
        errs = []
        for rate in RATES:
            cfg = make({"control.kd": kd, "control.rate_hz": rate,
                        "control.delay_samples": delay}, form, der)
            args = (*rig_params(cfg), B, K)
            z_c = model["f_zc"](*args, 1j * w) + args[1] * 1j * w
            errs.append(np.abs(sd.sampled_impedance(cfg, B, K, w) - z_c))
        num_c = [f(*args) for f in model["f_num"]]
        den_c = [f(*args) for f in model["f_delta"]]
        w_max = max(np.abs(np.roots(np.trim_zeros(np.asarray(num_c, float), "f"))).max(),
                    np.abs(np.roots(np.trim_zeros(np.asarray(den_c, float), "f"))).max(),
                    w.max())
        for i in range(len(RATES) - 1):
            order = np.log10(errs[i] / errs[i + 1])
            tol = np.log10(1 + 2 * w_max / RATES[i])
            assert np.all(np.abs(order - 1) <= tol), (B, K, RATES[i], order, tol)


def _bisect_boundary(fn, lo, hi, rel=1e-10):
    """Boundary of ``fn(x) >= 0`` between a failing ``lo`` and a passing ``hi`` (geometric)."""
    assert fn(hi) and not fn(lo)
    while hi / lo > 1 + rel:
        mid = math.sqrt(lo * hi)
        if fn(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def _top_boundary(fn, lo, hi, n=600):
    """Scan a log grid from the top; bisect the highest passive/non-passive change."""
    grid = np.logspace(np.log10(lo), np.log10(hi), n)
    ok = fn(grid)
    assert ok[-1], "top of the scan is not passive"
    i = n - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    assert i > 0, "whole scan passive"
    return _bisect_boundary(lambda x: bool(fn(np.array([x]))[0]), grid[i - 1], grid[i])


def test_sampled_boundary_converges_to_exact_line_first_order():
    """Spring-damper, D on the measurement, b = 0.1 above the digital-PD limit, K = 0.01:
    the exact boundary is the vertical line ``B = J P k_r / (b + k_r D)`` (eq. R2, derived
    above); the sampled one approaches it from above with an O(T) gap."""
    model = block_diagram("spring_damper", "measurement")
    gaps = []
    rates = (1000.0, 3162.2776601683795, 10000.0)
    for rate in rates:
        cfg = make({"rig.damping": 0.1, "control.rate_hz": rate, "control.delay_samples": 0},
                   "spring_damper", "measurement")
        J, _, b, kr, P, D = rig_params(cfg)
        b_line = J * P * kr / (b + kr * D)
        # check the line against the sympy b1 = B (B beta - J P k_r) at it
        _, b1_, _ = my_abc(model, (*rig_params(cfg), b_line, 0.01))
        assert abs(float(b1_)) < 1e3 * EPS * b_line**2 * (b + kr * D)
        _, hi = _top_boundary(lambda B, cfg=cfg: ps.margin(cfg, B, 0.01, "sampled") >= 0,
                              1e-6, 1e2)
        gaps.append(hi - b_line)
    gaps = np.array(gaps)
    assert np.all(gaps > 0) and np.all(np.diff(gaps) < 0)
    order = np.log10(gaps[:-1] / gaps[1:]) / np.log10(np.asarray(rates[1:]) / rates[:-1])
    # first order in T: the O(T^2)/O(T) correction is ~ w_c T with w_c ~ 100 rad/s (the
    # fastest corner of Z here), i.e. <= 0.1 at 1 kHz; log10(1.1)/log10(sqrt(10)) = 0.08
    np.testing.assert_allclose(order, 1.0, atol=0.15)
    assert gaps[-1] < 0.02 * b_line


@pytest.mark.parametrize(("form", "der"), CASES, ids=CASE_IDS)
def test_digital_pd_without_damping_is_never_passive(form, der):
    """kd > 0 and b = 0: no gain pair is passive at any rate, with or without delay
    (the backward-difference D behind a hold has Re Z_T < 0 near Nyquist)."""
    B = np.logspace(-4, 4, 33)[:, None]
    K = np.logspace(-3, 3, 13)[None, :]
    for rate in (100.0, 316.0, 1000.0, 3160.0, 10000.0):
        for delay in (0, 1):
            cfg = make({"rig.damping": 0.0, "control.rate_hz": rate,
                        "control.delay_samples": delay}, form, der)
            assert cfg.control.kd > 0
            m = ps.margin(cfg, B, K, "sampled")
            assert np.all(m < 0), (rate, delay, np.argwhere(m >= 0)[:3])


def _wall_re(b, kr, P, D, T, d, w):
    """Single-sinusoid Re Z_T of the pure virtual wall H(z) = P + D (1 - z^-1)/T, ZOH,
    d samples delay: ``b - k_r Re[z^-d (1 - z^-1) H(z)] / (w^2 T)``, z = e^{jwT}.
    For d = 0: ``b - k_r (1 - cos wT)(P T - 2 D cos wT)/(wT)^2``."""
    zi = np.exp(-1j * w * T)
    one_minus = -np.expm1(-1j * w * T)          # 1 - z^-1 without cancellation at small wT
    return b - kr * (zi**d * one_minus * (P + D * one_minus / T)).real / (w**2 * T)


@pytest.mark.parametrize("der", ["error", "measurement"])
@pytest.mark.parametrize("rate", [100.0, 1000.0, 10000.0])
@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("kd", [0.0, 0.00385])
def test_virtual_wall_limit_flips_at_the_single_sinusoid_bound(der, rate, delay, kd):
    """Spring-damper form, B huge (the force path vanishes as 1/B): the sampled margin is the
    virtual wall's closed form on the criterion's grid, and its sign flips at ``b* = max_w``
    of the wall's active term; for D = 0 that is Colgate & Schenkel's ``k_r P T/2`` (w -> 0).
    (The paper form keeps A(-1) = 1/B, so its sensed-inertia path near Nyquist ~ J/(B T^2)
    needs B beyond what the stability check resolves; the simulation test covers it.)"""
    form = "spring_damper"
    T = 1.0 / rate
    K = 10.0
    B2 = 1e8                     # K T / B >= 1e-11: the admittance pole stays resolvable
    cfg0 = make({"control.kd": kd, "control.rate_hz": rate, "control.delay_samples": delay,
                 "rig.damping": 0.0}, form, der)
    _, _, _, kr, P, D = rig_params(cfg0)
    w_grid = sd.sampled_frequencies(cfg0)
    assert w_grid.min() > 0 and w_grid.max() < np.pi / T
    # b* from a dense grid of my own on (0, pi/T]
    theta = np.concatenate([np.logspace(-6, -1, 2000) * np.pi,
                            np.linspace(0.1, 1, 20001) * np.pi])
    b_star = -_wall_re(0.0, kr, P, D, T, delay, theta / T).min()
    assert b_star > 0
    if kd == 0 and delay == 0:
        np.testing.assert_allclose(b_star, kr * P * T / 2, rtol=1e-9)
    if delay == 0:                # single-sinusoid bound below Colgate's k_r (P T/2 + D)
        assert b_star <= kr * (P * T / 2 + D) * (1 + 1e-12)
    # Force-path residue, from U - U_wall = C_tau (S + k_r z^-1 C_p)/(1 + k_r z^-1 C_tau):
    # |dZ| <= k_r |hold| |C_tau| (|S| + k_r |C_p|) / (w (1 - k_r |C_tau|)), with
    # |C_tau| <= max(|C_p|, P) |A| and A my own Tustin map of Y_c(s). It is largest at the
    # lowest grid frequency, ~ (k_r P)^2 / (B w^2): <~ 1e-4 b* for B = 1e8.
    # The residue bound below is loose at the lowest frequencies (it grows as 1/w while the
    # force path's real part does not): apply it from 1e-4 pi/T up; the margin's agreement
    # with `want` below then also shows that the grid's lower part adds no lower minimum.
    w_grid = w_grid[w_grid >= 1e-4 * np.pi / T]
    zi = np.exp(-1j * w_grid * T)
    s_t = 2 / T * (1 - zi) / (1 + zi)
    A = 1 / (B2 * s_t + K)
    c_p = P + D * (1 - zi) / T
    c_tau = np.maximum(np.abs(c_p), P) * np.abs(A)
    J = rig_params(cfg0)[0]
    hold = np.abs((1 - zi) / (1j * w_grid * T))
    for b in (0.5 * b_star, 2 * b_star):
        cfg = cfg0.with_overrides({"rig.damping": b})
        want = _wall_re(b, kr, P, D, T, delay, w_grid).min()
        got = float(ps.margin(cfg, B2, K, "sampled"))
        s_abs = np.abs(-J * w_grid**2 + 1j * b * w_grid)
        resid = kr * hold * c_tau * (s_abs + kr * np.abs(c_p)) / (w_grid * (1 - kr * c_tau))
        assert resid.max() < 1e-3 * b_star
        assert abs(got - want) <= resid.max() + 1e-9 * b_star
    # the flip: the criterion's grid misses the exact maximiser by at most half a grid step
    # (w -> 0 end: 1e-4 pi/T, where the D = 0 term is within (1e-4 pi)^2/12 of its limit;
    # Nyquist end: 0.45/128 of pi/T, a stationary point: relative change ~ 1e-4)
    for eps, sign in ((1e-2, 1), (-1e-2, -1)):
        cfg = cfg0.with_overrides({"rig.damping": b_star * (1 + eps)})
        assert np.sign(ps.margin(cfg, B2, K, "sampled")) == sign


def test_sampled_stability_check_resolves_slow_admittance_pole():
    """B = 1e12, K = 1 at 100 Hz: the admittance pole (B - K T/2)/(B + K T/2) = 1 - 1e-14 is
    stable and the force path negligible (a stiff PD servo), yet ``margin`` returns -inf.
    The tolerance 1 - 1e-12 in ``_loop_stable`` is absolute; B/(K T) > 1e12 trips it."""
    cfg = make({"rig.damping": 0.1}, "spring_damper", "measurement")
    assert np.isfinite(ps.margin(cfg, 1e6, 1.0, "sampled"))
    assert np.isfinite(ps.margin(cfg, 1e12, 1.0, "sampled"))


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_single_sinusoid_criterion_is_weaker_than_colgate(rate):
    """The documented limit of the ``sampled`` criterion (a design decision, see the
    passivity module docstring): it tests single sinusoids, the experiment the probe runs.
    Colgate & Schenkel (1997): a sampled PD wall is passive only if
    ``b > k_r P T/2 + k_r D``. The ``sampled`` criterion accepts b = 0.6 k_r D (B huge, so
    the force path is negligible): it uses the single-sinusoid kernel 1/(wT)^2 where the
    passivity bound has 1/(2(1 - cos wT)), up to pi^2/4 weaker at Nyquist. The simulated
    two-tone motion below (w and its alias 2 pi/T - w) extracts energy from that rig while
    every single tone is absorbed. If this test fails, the criterion changed: update the
    docstring and docs/passivity.md, which state this gap.
    """
    T = 1.0 / rate
    cfg = make({**IDEAL, "control.rate_hz": rate, "control.delay_samples": 0},
               "spring_damper", "measurement")
    _, _, _, kr, _, D = rig_params(cfg)
    cfg = cfg.with_overrides({"rig.damping": 0.6 * kr * D})
    B, K = 1e7, 10.0           # force path negligible; K T / B well inside what is resolved
    n_win, p = 1000, 480                             # w = 0.96 Nyquist, alias at 1.04
    phases = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    tones = np.stack([np.full_like(phases, p), np.full_like(phases, n_win - p)], -1)
    amp = np.full_like(tones, 1e-4)
    ph = np.stack([np.zeros_like(phases), phases], -1)
    res = simulate_imposed_motion(cfg, np.full(phases.size, B), np.full(phases.size, K),
                                  tones, amp, ph, n_win, 3)
    power = res["energy"][-1] / (n_win * T)
    margin = float(ps.margin(cfg, B, K, "sampled"))
    assert margin >= 0, "single sinusoids: b = 0.6 k_r D is above (4/pi^2) k_r D"
    assert power.min() < 0, (
        f"the two-tone motion should get energy out of the rig (b = 0.6 k_r D < Colgate's "
        f"k_r (P T/2 + D)); least power {power.min():.3g} W")


@pytest.mark.parametrize("form", ["spring_damper", "paper"])
def test_inertia_feedback_raises_sampled_boundary_with_rate(form):
    """D on the error, b = 0.1 (well above the digital-PD limit): the sampled B boundary at
    fixed K grows with the rate, as ~1/T (spring-damper: Tustin's (1 + z^-1) leaves the
    sensed J w^2 ~ 1/T^2 times T/B) or ~1/T^2 (paper form: A(-1) = 1/B does not vanish), and a
    sensor low-pass lowers it."""
    K = 1.0
    bounds, filtered = [], []
    for rate in (100.0, 1000.0, 10000.0):
        cfg = make({"rig.damping": 0.1, "control.rate_hz": rate, "control.delay_samples": 0},
                   form, "error")
        _, hi = _top_boundary(lambda B, cfg=cfg: ps.margin(cfg, B, K, "sampled") >= 0,
                              1e-6, 1e7)
        bounds.append(hi)
        cfg_f = cfg.with_overrides({"sensor.cutoff_hz": 30.0})
        _, hi_f = _top_boundary(lambda B, cfg=cfg_f: ps.margin(cfg, B, K, "sampled") >= 0,
                                1e-7, 1e7)
        filtered.append(hi_f)
    bounds, filtered = np.array(bounds), np.array(filtered)
    assert np.all(np.diff(bounds) > 0)
    assert np.all(filtered < bounds)
    # the continuous boundary stays put, far below: spring-damper passive for every B
    # (k_r D^2 >= J P), paper form from B ~ 0.07
    if form == "spring_damper":
        assert np.all(ps.is_passive(cfg, np.logspace(-7, 3, 200), K, "exact"))
    else:
        _, exact_bound = _top_boundary(lambda B: ps.margin(cfg, B, K, "exact") >= 0, 1e-7, 1e3)
        assert bounds[0] > 10 * exact_bound
    # scaling between 1 and 10 kHz: corrections O(P T/D, K T/B, k_r D/B) <~ 15 %
    expo = np.log10(bounds[2] / bounds[1])
    assert abs(expo - (1.0 if form == "spring_damper" else 2.0)) < 0.1


@pytest.mark.parametrize("der", ["error", "measurement"])
def test_sampled_inherits_low_frequency_non_passivity(der):
    """As w T -> 0 the sampled loop is the continuous one (Z_T -> Z), so a negative
    ``Re Z(0) = R(0)/|Delta(0)|^2 = (K (b + k_r D) - P^2 k_r^2)/K`` (paper form,
    K < P^2 k_r^2/(b + k_r D)) must make ``sampled`` non-passive too. With a large B the
    negative band moves below the criterion's lowest frequency (1e-4 pi/T) and the margin
    comes out positive while ``sampled_impedance`` itself is negative there."""
    cfg = make({"rig.damping": 0.02, "control.rate_hz": 100.0, "control.delay_samples": 0},
               "paper", der)
    _, _, b, kr, P, D = rig_params(cfg)
    K = 0.01
    re0 = (K * (b + kr * D) - P**2 * kr**2) / K
    assert re0 < -0.4
    for B in (1e2, 1e3):
        # below the corner K/B (1e-5 rad/s for B = 1e3), where Re Z(jw) ~ Re Z(0)
        w_low = np.array([1e-8, 1e-7])
        re_t = sd.sampled_impedance(cfg, B, K, w_low).real
        assert np.all(re_t < 0.5 * re0)              # the sampled loop is not passive
        assert ps.margin(cfg, B, K, "sampled") < 0, (B, float(ps.margin(cfg, B, K, "sampled")))


# --------------------------------------------------------------------------------------------
# 4. "sampled" against a time-domain simulation of the controller
# --------------------------------------------------------------------------------------------


def simulate_imposed_motion(cfg, B, K, p, amp, phase, n_win, n_windows, kick=None):
    """Step :class:`AdmittanceController` under imposed port motion and integrate the power.

    World ``i`` moves as ``q(t) = sum_j amp[i,j] sin(w[i,j] t + phase[i,j])`` with
    ``w = 2 pi p / (n_win T)`` (p integer: a window of ``n_win`` ticks holds whole periods of
    every tone and of every sum/difference of tones). At tick k the controller reads
    ``theta_k = q(kT)`` and ``tau_k = J qdd(kT) + b qd(kT) - k_r u_held`` (``u_held`` = the
    torque it returned at the previous tick); the port torque over ``[kT, (k+1)T)`` is
    ``tau_h = (J_h + J) qdd + b qd - k_r u_new``. Its work is integrated in closed form per
    tick: ``(J_h + J) [qd^2/2] + b int qd^2 dt - k_r u_new [q]`` (no quadrature error).

    Returns per-window energy [J], sum of |terms| (for the rounding bound), RMS and peak
    of the commanded torque, and the tone frequencies.
    """
    T = cfg.control.period
    J, Jh, b, kr, _, _ = rig_params(cfg)
    Jt = J + Jh
    p, amp, phase = (np.asarray(v, dtype=float) for v in (p, amp, phase))
    w = 2 * np.pi * p / (n_win * T)
    ctrl = AdmittanceController(cfg, B, K)
    n = ctrl.n
    kick = np.zeros(n) if kick is None else np.asarray(kick, dtype=float)
    # pairwise tone products for the exact damping integral
    wi, wj = w[:, :, None], w[:, None, :]
    cij = (amp * w)[:, :, None] * (amp * w)[:, None, :] / 2
    dw, sw = wi - wj, wi + wj
    dph, sph = phase[:, :, None] - phase[:, None, :], phase[:, :, None] + phase[:, None, :]
    same = dw == 0

    def motion(t):
        arg = w * t + phase
        s, c = np.sin(arg), np.cos(arg)
        return (amp * s).sum(-1), (amp * w * c).sum(-1), -(amp * w * w * s).sum(-1)

    def damping_work(t0, t1):
        with np.errstate(divide="ignore", invalid="ignore"):
            f_d = np.where(same, (t1 - t0) * np.cos(dph),
                           (np.sin(dw * t1 + dph) - np.sin(dw * t0 + dph)) / dw)
        f_s = (np.sin(sw * t1 + sph) - np.sin(sw * t0 + sph)) / sw
        return b * (cij * (f_d + f_s)).sum((-1, -2))

    energy = np.zeros((n_windows, n))
    absum = np.zeros((n_windows, n))
    sq = np.zeros((n_windows, n))
    peak = np.zeros((n_windows, n))
    held = np.zeros(n)
    q0, qd0, qdd0 = motion(0.0)
    for k in range(n_windows * n_win):
        t0, t1 = k * T, (k + 1) * T
        tau = J * qdd0 + b * qd0 - kr * held
        if k == 0:
            tau = tau + kick
        held = ctrl.step(q0, tau)
        q1, qd1, qdd1 = motion(t1)
        e_kin = 0.5 * Jt * (qd1**2 - qd0**2)
        e_dmp = damping_work(t0, t1)
        e_mot = -kr * held * (q1 - q0)
        win = k // n_win
        energy[win] += e_kin + e_dmp + e_mot
        absum[win] += np.abs(e_kin) + np.abs(e_dmp) + np.abs(e_mot)
        sq[win] += held**2
        np.maximum(peak[win], np.abs(held), out=peak[win])
        q0, qd0, qdd0 = q1, qd1, qdd1
    return {"energy": energy, "absum": absum, "rms": np.sqrt(sq / n_win), "peak": peak, "w": w}


# gain grids: B over 8 decades; K where each case has both verdicts with modes that settle
# within the simulated windows (spring-damper/measurement: boundary B ~ J P k_r/beta at low
# K; paper forms: passive only at large B, slow pole K/(B + k_r P) needs a stiff K)
SIM_K_GRIDS = {("spring_damper", "error"): [0.3, 3.0, 30.0],
               ("spring_damper", "measurement"): [0.003, 0.03, 1.0],
               ("paper", "error"): [30.0, 1e3, 3e4],
               ("paper", "measurement"): [30.0, 1e3, 3e4]}
SIM_CONFIGS = [(rate, delay, form, der) for rate in (1000.0, 100.0) for delay in (0, 1)
               for form, der in CASES]


@pytest.mark.parametrize(("rate", "delay", "form", "der"), SIM_CONFIGS,
                         ids=[f"{int(r)}Hz-d{d}-{f}-{e}" for r, d, f, e in SIM_CONFIGS])
def test_sampled_matches_time_domain_simulation(rate, delay, form, der):
    """Per-frequency ``Re Z_T`` and the passivity verdict agree with the simulated controller.

    Worlds: 13 B x 3 K gain pairs x (16 log-spaced whole-window frequencies + the window
    frequency nearest to the criterion's arg-min + one world with q = 0 and a torque kick).
    The kick world measures the slowest mode: r = RMS ratio of its last two windows. r < 1/2
    => the last window's transient error is <= |E_last - E_prev| r/(1 - r) <= |dE|; r > 2 or
    a torque at the drive's clamp => unstable; otherwise the pair is inconclusive (slow).
    Tolerance per frequency: 2 max(|dE_last|, r |dE_prev|) (transient) + n_win EPS sum|terms|
    (summation rounding) + 1e3 EPS |Z_T| / (w T) (cancellation in 1 - e^{-jwT} of the
    reference), all normalised by the window's ``|w Q|^2 T_win / 2``.
    """
    damping = 0.1 if form == "paper" else 0.02          # keeps the paper boundaries in reach
    cfg = make({**IDEAL, "control.rate_hz": rate, "control.delay_samples": delay,
                "rig.damping": damping}, form, der)
    T = cfg.control.period
    n_win, n_windows = (1000, 6) if rate >= 1000 else (400, 6)
    # paper forms: passive only for large B, and their slow pole K/(B + k_r P) must
    # settle within a window, so they get stiffer K (a grid choice, not a tolerance)
    K_grid = SIM_K_GRIDS[(form, der)]
    Bs, Ks = np.meshgrid(np.logspace(-4, 4, 13), K_grid, indexing="ij")
    Bs, Ks = Bs.ravel(), Ks.ravel()
    n_pairs = Bs.size
    margin = ps.margin(cfg, Bs, Ks, "sampled")
    w_crit = sd.sampled_frequencies(cfg)
    arg_min = w_crit[sd.sampled_impedance(cfg, Bs, Ks, w_crit).real.argmin(-1)]
    p_min = np.clip(np.round(arg_min * n_win * T / (2 * np.pi)), 1, n_win // 2 - 1)
    p_log = np.unique(np.round(np.logspace(0, np.log10(n_win // 2 - 1), 16)))
    p = np.concatenate([np.broadcast_to(p_log, (n_pairs, p_log.size)), p_min[:, None],
                        np.ones((n_pairs, 1))], 1)
    n_f = p.shape[1]
    Q = 1e-6                                            # rad: far from the torque clamp
    amp = np.full(p.shape, Q)
    amp[:, -1] = 0.0
    kick = np.zeros(p.shape)
    kick[:, -1] = 1e-9
    res = simulate_imposed_motion(cfg, np.repeat(Bs, n_f), np.repeat(Ks, n_f),
                                  p.reshape(-1, 1), amp.reshape(-1, 1),
                                  np.zeros((p.size, 1)), n_win, n_windows, kick.ravel())
    E = res["energy"].reshape(n_windows, n_pairs, n_f)
    absum = res["absum"].reshape(n_windows, n_pairs, n_f)
    rms = res["rms"].reshape(n_windows, n_pairs, n_f)
    peak = res["peak"].reshape(n_windows, n_pairs, n_f)
    w = res["w"].reshape(n_pairs, n_f)
    t_max = cfg.rig.torque_constant * cfg.rig.current_limit

    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(rms[-2, :, -1] > 0, rms[-1, :, -1] / rms[-2, :, -1], 0.0)
    unstable = (r > 2) | (peak[:, :, -1].max(0) >= 0.99 * t_max)
    stable = (r < 0.5) & ~unstable
    # no clamping in the sinusoid worlds of stable pairs: the loop stayed linear
    assert np.all(peak[:, stable, :-1] < 0.1 * t_max)

    # stability: the criterion's -inf is exactly the simulated divergence
    conclusive = stable | unstable
    assert np.array_equal(np.isinf(margin)[conclusive], unstable[conclusive])

    ws = w[:, :-1]
    norm = n_win * T * (Q * ws) ** 2 / 2
    re_sim = E[-1, :, :-1] / norm
    z_ref = np.stack([sd.sampled_impedance(cfg, Bs[i], Ks[i], ws[i]) for i in range(n_pairs)])
    d_last = np.abs(E[-1, :, :-1] - E[-2, :, :-1])
    d_prev = np.abs(E[-2, :, :-1] - E[-3, :, :-1])
    tol = (2 * np.maximum(d_last, r[:, None] * d_prev) + n_win * EPS * absum[-1, :, :-1]) / norm
    tol = tol + 1e3 * EPS * np.abs(z_ref) / (ws * T)
    err = np.abs(re_sim - z_ref.real)
    assert np.all(err[stable] <= tol[stable]), float((err / tol)[stable].max())
    assert stable.sum() >= 5

    # verdict on pairs away from the boundary: the simulation's own minimum over its
    # frequencies against the sign of the margin. Band: 5 % of the damping scale b + k_r kd.
    scale = damping + cfg.rig.gear_ratio * cfg.control.kd
    far = np.isfinite(margin) & (np.abs(margin) > 0.05 * scale) & stable
    sim_passive = re_sim.min(-1) >= 0
    assert np.array_equal(sim_passive[far], margin[far] >= 0)
    assert (margin[far] >= 0).sum() >= 3 and (margin[far] < 0).sum() + unstable.sum() >= 3
    # and the arg-min world reproduces the margin to the grid offset: same sign whenever
    # the margin is away from the band
    assert np.all(np.sign(re_sim[far, -1]) == np.sign(margin[far]))


# --------------------------------------------------------------------------------------------
# 5. the boundary: flips under +-epsilon and zwidth against bisection
# --------------------------------------------------------------------------------------------

BOUNDARY_CONFIGS = {
    "default": ({}, None, None),
    "sd-err-1k": ({"rig.damping": 0.1, "control.rate_hz": 1000.0, "control.delay_samples": 0},
                  "spring_damper", "error"),
    "paper-err-1k": ({"rig.damping": 0.1, "control.rate_hz": 1000.0,
                      "control.delay_samples": 0}, "paper", "error"),
    "paper-meas-100": ({"rig.damping": 0.1, "control.delay_samples": 1}, "paper",
                       "measurement"),
    "sd-err-lowD": ({"rig.damping": 1e-3, "control.kd": 1e-4, "control.rate_hz": 1000.0},
                    "spring_damper", "error"),
}


def _flip_and_zwidth(cfg, criterion, K, lo, hi):
    n_B = 400
    zw = ps.zwidth(cfg, criterion, K_values=[K], B_range=(lo, hi), n_B=n_B)
    scan = np.logspace(np.log10(lo), np.log10(hi), 2400)
    verdicts = ps.is_passive(cfg, scan, K, criterion)
    if np.all(verdicts):                                   # no boundary in the range
        assert zw.passive.all() and zw.B_min[0] == pytest.approx(lo, rel=1e-12)
        return None, zw
    if not np.any(verdicts):
        # nothing passive at this K: the paper form's low-frequency condition (R3, R4)
        # K >= P^2 k_r^2 / beta fails, whatever B; sampled inherits it as w -> 0
        _, _, b, kr, P, D = rig_params(cfg)
        assert cfg.control.admittance_form == "paper" and K < P**2 * kr**2 / (b + kr * D)
        assert not zw.passive.any() and np.isnan(zw.B_min[0])
        return None, zw
    _, hi_b = _top_boundary(lambda B: ps.margin(cfg, B, K, criterion) >= 0, lo, hi, 2400)
    B_star = hi_b
    eps = 1e-6                    # >> the bisection width 1e-10, << any feature of margin(B)
    assert ps.is_passive(cfg, B_star * (1 + eps), K, criterion)
    assert not ps.is_passive(cfg, B_star * (1 - eps), K, criterion)
    step = (hi / lo) ** (1 / (n_B - 1))
    B_min = zw.B_min[0]
    assert B_min / step * (1 - 1e-9) < B_star <= B_min * (1 + 1e-9), (B_star, B_min, step)
    return B_star, zw


@pytest.mark.parametrize("name", list(BOUNDARY_CONFIGS))
@pytest.mark.parametrize("K", [0.01, 0.1, 1.0, 10.0])
def test_sampled_boundary_flips_and_matches_zwidth(name, K):
    over, form, der = BOUNDARY_CONFIGS[name]
    cfg = make(over, form, der)
    _flip_and_zwidth(cfg, "sampled", K, 1e-6, 1e6)


@pytest.mark.parametrize("name", list(BOUNDARY_CONFIGS))
@pytest.mark.parametrize("K", [0.1, 1.0, 10.0])
def test_paper_boundary_flips_at_eq4_root(name, K):
    over, form, der = BOUNDARY_CONFIGS[name]
    cfg = make(over, form, der)
    J, _, _, kr, P, D = rig_params(cfg)
    B_star, _ = _flip_and_zwidth(cfg, "paper", K, 1e-6, 1e6)
    if D**2 * kr <= J * P:            # eq. 4 then holds for every B: no boundary
        assert B_star is None
    else:
        np.testing.assert_allclose(B_star, math.sqrt(K * (D**2 * kr - J * P) / D), rtol=1e-9)


def test_exact_boundaries_flip_and_match_zwidth():
    # spring-damper, D on the measurement: the vertical line B = J P k_r / beta (R2)
    cfg = make({}, "spring_damper", "measurement")
    J, _, b, kr, P, D = rig_params(cfg)
    for K in (0.1, 1.0, 10.0):
        B_star, _ = _flip_and_zwidth(cfg, "exact", K, 1e-7, 1e3)
        np.testing.assert_allclose(B_star, J * P * kr / (b + kr * D), rtol=1e-9)
    # paper, D on the error, K above P^2 k_r^2 / beta: a boundary in B from b1 and the
    # discriminant; compare with the sympy R's own sign change
    cfg = make({"rig.damping": 0.0, "rig.handler_inertia": 0.0}, "paper", "error")
    model = block_diagram("paper", "error")
    for K in (1.0, 10.0):
        B_star, _ = _flip_and_zwidth(cfg, "exact", K, 1e-6, 1e3)
        for B, passive in ((B_star * (1 + 1e-6), True), (B_star * (1 - 1e-6), False)):
            a, b1, c = (float(v) for v in my_abc(model, (*rig_params(cfg), B, K)))
            r_min = c if b1 >= 0 else c - b1**2 / (4 * a)
            assert (r_min >= 0) == passive
    # spring-damper, D on the error, small D: passive below and above an interval of B
    # (b1(B) = beta B^2 + (beta k_r D - J P k_r) B + D J K k_r has two positive roots)
    over, form, der = BOUNDARY_CONFIGS["sd-err-lowD"]
    cfg = make(over, form, der)
    J, _, b, kr, P, D = rig_params(cfg)
    beta = b + kr * D
    K = 0.1
    roots = np.sort(np.roots([beta, beta * kr * D - J * P * kr, D * J * K * kr]).real)
    B_star, zw = _flip_and_zwidth(cfg, "exact", K, 1e-6, 1e3)
    np.testing.assert_allclose(B_star, roots[1], rtol=1e-9)
    assert not zw.monotone[0] and zw.passive[0, 0]
    _, hi_b = _bisect_boundary(lambda B: not ps.is_passive(cfg, B, K, "exact"),
                                  roots[0] / 2, np.sqrt(roots[0] * roots[1]))
    np.testing.assert_allclose(hi_b, roots[0], rtol=1e-9)
    # paper form, D on the measurement: the boundary is K = P^2 k_r^2 / beta, for every B
    cfg = make({}, "paper", "measurement")
    J, _, b, kr, P, D = rig_params(cfg)
    K_star = P**2 * kr**2 / (b + kr * D)
    for B in (1e-3, 1.0, 1e3):
        assert ps.is_passive(cfg, B, K_star * (1 + 1e-9), "exact")
        assert not ps.is_passive(cfg, B, K_star * (1 - 1e-9), "exact")


# --------------------------------------------------------------------------------------------
# 6. vectorisation and input validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("criterion", ps.CRITERIA)
@pytest.mark.parametrize(("form", "der"), CASES, ids=CASE_IDS)
def test_margin_broadcasts_like_the_scalar_loop(criterion, form, der):
    cfg = make({"control.rate_hz": 500.0}, form, der)
    B = np.logspace(-3, 1, 7)[:, None]
    K = np.logspace(-2, 1.5, 5)[None, :]
    m = ps.margin(cfg, B, K, criterion)
    assert m.shape == (7, 5)
    loop = np.array([[float(ps.margin(cfg, b, k, criterion)) for k in K[0]] for b in B[:, 0]])
    # same formulas, but a batched matrix product may sum in another order (BLAS
    # blocking). At the sampled grid's lowest frequency w0 (1e-6 of Nyquist) the terms
    # (1 - z^-1) ~ w0 T cancel, so rounding is amplified by 1/(w0 T): allow 10 EPS times that
    # for `sampled`, ~1e3 EPS relative otherwise; -inf must match exactly
    w0T = sd.sampled_frequencies(cfg)[0] / cfg.control.rate_hz
    rtol = 10 * EPS / w0T if criterion == "sampled" else 1e3 * EPS
    np.testing.assert_allclose(m, loop, rtol=rtol, atol=0)
    near0 = np.abs(loop) < 1e-12
    np.testing.assert_array_equal(ps.is_passive(cfg, B, K, criterion)[~near0], (loop >= 0)[~near0])
    np.testing.assert_allclose(ps.margin(cfg, B[:, 0], 1.0, criterion),
                               [float(ps.margin(cfg, b, 1.0, criterion)) for b in B[:, 0]],
                               rtol=rtol, atol=0)
    assert np.ndim(ps.margin(cfg, 0.5, 1.0, criterion)) == 0


@pytest.mark.parametrize("criterion", [*ps.CRITERIA, None])
@pytest.mark.parametrize(("B", "K"), [(0.0, 1.0), (-1.0, 1.0), (np.nan, 1.0), (np.inf, 1.0),
                                      (1.0, 0.0), (1.0, -2.0), (1.0, np.nan), (1.0, np.inf),
                                      ([0.5, 0.0], 1.0), ([[0.5], [np.nan]], [[1.0, 2.0]])])
def test_margin_rejects_bad_gains(criterion, B, K):
    with pytest.raises(ValueError, match="B"):
        ps.margin(BASE, B, K, criterion)


def test_margin_rejects_unknown_criterion():
    for bad in ("Exact", "colgate", ""):
        with pytest.raises(ValueError, match="criterion"):
            ps.margin(BASE, 0.5, 1.0, bad)


def test_gain_grid_is_log_spaced_over_the_box():
    """Both ends of the optimizer's box included, equal ratios between neighbours."""
    o = BASE.optim
    B, K = ps.gain_grid(BASE, 7, 4)
    assert B.shape == (7,) and K.shape == (4,)
    np.testing.assert_allclose([B[0], B[-1], K[0], K[-1]], [o.B_min, o.B_max, o.K_min, o.K_max],
                               rtol=4 * EPS)
    for v in (B, K):
        ratio = v[1:] / v[:-1]
        np.testing.assert_allclose(ratio, ratio[0], rtol=16 * EPS)
    B5, K5 = ps.gain_grid(BASE, 5)
    assert B5.shape == K5.shape == (5,)
    # the Z-width's default stiffnesses are the grid's
    np.testing.assert_array_equal(ps.zwidth(BASE, "paper", n_B=8).K, ps.gain_grid(BASE, 60)[1])
