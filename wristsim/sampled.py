r"""The sampled-data passivity criterion (``"sampled"``): the rig's loop as it runs, at period T.

The continuous model and its criteria are :mod:`wristsim.continuous` (eq. (Z1)); the criteria
are chosen, and the Z-width drawn, in :mod:`wristsim.passivity`.

Sampled-data condition (criterion ``"sampled"``)
------------------------------------------------
The rig runs :class:`wristsim.control.AdmittanceController` at period ``T`` with a
zero-order hold and ``d`` periods of delay. Impose the port motion ``q = Q e^{j w t}``
(the harshest passive environment: an infinitely stiff grip). The encoder samples
``theta_k = Q z^k`` with ``z = e^{j w T}``; the sensor samples
``tau_k = S Q z^k - k_r u_{k-1-d}`` with ``S = -J w^2 + j b w`` (it reads the motor-side
inertia and damping plus the command held over the previous period). With the controller's
own discrete transfer functions (:mod:`wristsim.control`: filter ``F``, admittance ``A``,
``C_p = P + D (1 - z^{-1})/T``), ``u = C_tau tau - C_theta theta`` where
``C_tau = C_p A F`` (error) or ``P A F`` (measurement) and ``C_theta = C_p``. So, eq. (S1),

.. math::

    \frac{U}{Q} = \frac{C_\tau S - C_\theta}{1 + k_r z^{-1-d} C_\tau}.

The held torque's component at ``w`` is ``k_r z^{-d} U (1 - e^{-j w T})/(j w T)``; its
other components lie at ``w + 2 pi m / T`` and carry no mean power against a sinusoid at
``w < pi/T``. The mean power absorbed at the port is therefore
``|w Q|^2 Re Z_T(w) / 2`` with, eq. (S2),

.. math::

    Z_T(w) = J_{tot} j w + b - \frac{k_r z^{-d}}{j w}\,\frac{1 - e^{-j w T}}{j w T}\,
             \frac{U}{Q}.

The criterion is: the imposed-motion loop ``1 + k_r z^{-1-d} C_tau`` (with ``A`` and ``F``)
is stable, and ``min_w Re Z_T(w) >= 0`` on ``n_frequencies`` points in ``(0, pi/T)``
(:func:`sampled_frequencies`) and in the limit ``w -> 0``, where ``Z_T -> Z``. ``margin``
is that minimum [Nms/rad]: a negative margin is the extra physical damping at the handler
that would make the controller absorb energy at every frequency (``-inf`` when the
imposed-motion loop is unstable).

Why single sinusoids (a design decision). This is exactly what the simulator's probe
measures (:mod:`wristsim.sim.probe`) and what the optimizer's boundary needs. It is a
*necessary* condition for sampled-data passivity, not a sufficient one: a motion made of
several tones that alias onto the same sampled frequency (``w`` and ``2 pi/T - w``) can
extract energy where every single tone is absorbed. For the position path alone the worst
case is Colgate & Schenkel's condition, whose kernel ``T / (2 (1 - cos wT))`` replaces this
criterion's ``1 / (w^2 T)``; for a PD wall it needs ``b > k_r P T/2 + k_r D`` where this
criterion needs about ``(4/pi^2) k_r D`` (``tests/test_passivity.py`` shows the two-tone
energy leak in that band). With the torque sensor sampled ideally the multi-tone worst case
has no finite bound at all (motion between samples can make the sampled inertial torque
arbitrarily large), so a rigorous worst-case boundary needs the sensor's continuous-time
anti-alias dynamics, which are not modelled.

How ``sampled`` relates to ``exact``: as ``T -> 0`` the delay and the hold vanish and
``Z_T -> Z`` at every fixed ``w``, but not uniformly up to Nyquist: (i) the backward-
difference D term with the hold leaves a negative ``Re Z_T`` near ``pi/T`` that does not
shrink with ``T`` (Colgate & Schenkel: a digital PD needs ``b > k_r P T/2 + k_r D``
roughly), so with ``kd > 0`` and small ``b`` nothing is passive at any rate; (ii) the
sensor's sample of the inertia behind it, ``J w^2``, grows as ``1/T^2`` near Nyquist and
is fed back through the admittance, so low ``B`` becomes non-passive, the more so the
faster the loop runs, unless the sensor low-pass (``sensor.cutoff_hz``) removes it.
``tests/test_passivity.py`` shows both.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.continuous import delta_abs2, exact_dip, plant_parameters, realpart_numerator
from wristsim.control import admittance_coefficients, sensor_filter_alpha

__all__ = ["imposed_motion_poles", "sampled_frequencies", "sampled_impedance", "sampled_margin"]

FloatArray = NDArray[np.float64]


def _polymul(p: FloatArray, q: FloatArray) -> FloatArray:
    """Product of polynomials in ``z^-1`` stored as (..., deg+1) coefficient arrays."""
    n = p.shape[-1] + q.shape[-1] - 1
    out = np.zeros((*np.broadcast_shapes(p.shape[:-1], q.shape[:-1]), n))
    for i in range(p.shape[-1]):
        out[..., i:i + q.shape[-1]] += p[..., i:i + 1] * q
    return out


def _polyadd(p: FloatArray, q: FloatArray) -> FloatArray:
    n = max(p.shape[-1], q.shape[-1])
    shape = (*np.broadcast_shapes(p.shape[:-1], q.shape[:-1]), n)
    out = np.zeros(shape)
    out[..., :p.shape[-1]] += p
    out[..., :q.shape[-1]] += q
    return out


def _loop_polynomials(cfg: Config, B: FloatArray, K: FloatArray):
    """Numerators/denominators in ``z^-1`` of ``C_tau`` and ``C_theta`` (shape (..., n))."""
    _, _, _, _, P, D = plant_parameters(cfg)
    T = cfg.control.period
    b0, b1, a0, a1 = admittance_coefficients(cfg.control.admittance_form, B, K, T)
    alpha = sensor_filter_alpha(cfg.sensor.cutoff_hz, T)
    A_num = np.stack([b0, b1], axis=-1)
    A_den = np.stack([a0, a1], axis=-1)
    F_num = np.array([1.0 - alpha])
    F_den = np.array([1.0, -alpha])
    Cp = np.array([P + D / T, -D / T])
    gain = Cp if cfg.control.derivative_on == "error" else np.array([P])
    tau_num = _polymul(_polymul(A_num, F_num), gain)
    tau_den = _polymul(A_den, F_den)
    return tau_num, tau_den, Cp


def _loop_roots(cfg: Config, tau_num: FloatArray, tau_den: FloatArray) -> np.ndarray:
    """Roots in ``z`` of ``den + k_r z^{-1-d} num``: the imposed-motion loop's poles."""
    kr, d = cfg.rig.gear_ratio, cfg.control.delay_samples
    shifted = np.concatenate([np.zeros((*tau_num.shape[:-1], 1 + d)), kr * tau_num], axis=-1)
    char = _polyadd(tau_den, shifted)          # coefficients of z^0, z^-1, ... ; poly in z
    monic = char[..., 1:] / char[..., :1]
    n = monic.shape[-1]
    comp = np.zeros((*monic.shape[:-1], n, n))
    comp[..., 0, :] = -monic
    if n > 1:
        idx = np.arange(n - 1)
        comp[..., idx + 1, idx] = 1.0
    return np.linalg.eigvals(comp)


def _loop_stable(cfg: Config, tau_num: FloatArray, tau_den: FloatArray) -> NDArray[np.bool_]:
    """All imposed-motion poles strictly inside the unit circle."""
    return np.all(np.abs(_loop_roots(cfg, tau_num, tau_den)) < 1.0, axis=-1)


def imposed_motion_poles(cfg: Config, B: ArrayLike, K: ArrayLike) -> np.ndarray:
    """Poles in ``z`` of the sampled loop under imposed port motion, shape (..., n).

    They are the poles of eq. (S1): the filter, the admittance and the force feedback of the
    sensor through the delay. Stable iff all ``|z| < 1``; the slowest sets how long a probe
    must settle (time constant ``-T / ln max|z|``).
    """
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    tau_num, tau_den, _ = _loop_polynomials(cfg, B, K)
    return _loop_roots(cfg, tau_num, tau_den)


def _eval_poly(p: FloatArray, zinv: np.ndarray) -> np.ndarray:
    """Evaluate (..., n) coefficient arrays in ``z^-1`` at the (F,) points ``zinv``."""
    powers = zinv[:, None] ** np.arange(p.shape[-1])            # (F, n)
    return p @ powers.T                                         # (..., F)


def sampled_frequencies(cfg: Config, n: int | None = None) -> FloatArray:
    """The sampled criterion's frequency grid [rad/s]: log-spaced from 1e-6 to 0.1 of the
    Nyquist frequency, then linear up to just below it (the D term's activity peaks there)."""
    n = cfg.passivity.n_frequencies if n is None else n
    w_nyq = np.pi * cfg.control.rate_hz
    n_log = n // 2
    low = np.logspace(-6, -1, n_log, endpoint=False)
    high = np.linspace(0.1, 1.0, n - n_log, endpoint=False) + 0.9 / (2 * (n - n_log))
    return w_nyq * np.concatenate([low, high])


def sampled_impedance(cfg: Config, B: ArrayLike, K: ArrayLike, w: ArrayLike
                      ) -> np.ndarray:
    """Effective impedance ``Z_T(w)`` [Nms/rad] of the sampled loop, eq. (S2).

    Broadcasts ``B``, ``K`` (shape (...)) against the frequencies ``w`` [rad/s] (shape (F,));
    returns complex (..., F).
    """
    J, Jh, b, kr, _, _ = plant_parameters(cfg)
    T, d = cfg.control.period, cfg.control.delay_samples
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    w = np.atleast_1d(np.asarray(w, dtype=float))
    tau_num, tau_den, Cp = _loop_polynomials(cfg, B, K)
    zinv = np.exp(-1j * w * T)
    c_tau = _eval_poly(tau_num, zinv) / _eval_poly(tau_den, zinv)
    c_theta = _eval_poly(Cp, zinv)
    S = -J * w**2 + 1j * b * w
    U = (c_tau * S - c_theta) / (1.0 + kr * zinv ** (1 + d) * c_tau)             # (S1)
    hold = (1.0 - zinv) / (1j * w * T)
    return (J + Jh) * 1j * w + b - kr * zinv**d * hold * U / (1j * w)            # (S2)


def sampled_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
    """``min_w Re Z_T(w)`` [Nms/rad], eq. (S2), over :func:`sampled_frequencies` and the
    continuous limit ``w -> 0``; ``-inf`` where the imposed-motion loop is unstable."""
    w = sampled_frequencies(cfg)
    flat_B, flat_K = B.reshape(-1), K.reshape(-1)
    out = np.empty(flat_B.shape)
    chunk = max(1, 2_000_000 // w.size)          # bound the (pairs x frequencies) workspace
    for i in range(0, flat_B.size, chunk):
        sl = slice(i, i + chunk)
        re = sampled_impedance(cfg, flat_B[sl], flat_K[sl], w).real.min(axis=-1)
        # w -> 0: the delays and the hold vanish and Z_T -> Z; include the continuous limit
        # Re Z(0+) = R(0) / |Delta(0)|^2 so that slow non-passivity below the grid counts
        _, _, c = realpart_numerator(cfg, flat_B[sl], flat_K[sl])
        zero = np.zeros_like(c)
        re = np.minimum(re, c / delta_abs2(cfg, flat_B[sl], flat_K[sl], zero))
        # and the continuous dip of R (paper form, D on the error) if it lies below the grid
        x_star, dip = exact_dip(cfg, flat_B[sl], flat_K[sl])
        re = np.where(np.sqrt(x_star) < w[0], np.minimum(re, dip), re)
        tau_num, tau_den, _ = _loop_polynomials(cfg, flat_B[sl], flat_K[sl])
        out[sl] = np.where(_loop_stable(cfg, tau_num, tau_den), re, -np.inf)
    return out.reshape(B.shape)
