r"""Rendered impedance and passivity boundaries (Z-width) of the admittance-controlled rig.

Model (SI at the handler axis; see :mod:`wristsim.config` for where the sensor sits):
handler inertia ``J_h`` in front of the flange torque sensor; behind it the reflected rotor
inertia ``J = k_r^2 J_rotor``, viscous damping ``b`` and the motor torque ``k_r u``. The
sensor reads ``tau_s = J s^2 q + b s q - k_r u``; the port torque is
``tau_h = J_h s^2 q + tau_s``. The admittance shifts the position reference,
``q_Y = H(s) tau_s`` with ``H = 1/(B s + K)`` (``spring_damper``) or ``s/(B s + K)``
(``paper``), and the PD loop is ``u = (D s + P)(q_Y - q)`` (``derivative_on = "error"``) or
``u = P (q_Y - q) - D s q`` (``"measurement"``). Eliminating ``u`` gives, eq. (Z1),

.. math::

    Z(s) = \frac{\tau_h}{s q} = J_h s + \frac{(J s^2 + (b + k_r D) s + k_r P)(B s + K)}
                                         {s\, \Delta(s)},

with :math:`\Delta = B s + K + C_\tau(s) h(s)`, :math:`h = 1` (spring-damper) or
:math:`s` (paper), :math:`C_\tau = k_r (D s + P)` (error) or :math:`k_r P` (measurement).
For the paper form, derivative on the error, ``J_h = b = 0`` this is the paper's eq. 2.

Exact continuous-time condition (criterion ``"exact"``)
-------------------------------------------------------
``Z`` is positive real iff it has no RHP poles, its pole at ``s = 0`` has a positive residue
and :math:`\operatorname{Re} Z(j\omega) \ge 0` for all ``omega``. ``Delta`` has positive
coefficients of degree <= 2, so it is Hurwitz; the residue at 0 is
``k_r P K / Delta(0) > 0``. ``J_h s`` is lossless and drops out of ``Re Z``. Writing
``x = omega^2`` and ``beta = b + k_r D``,

.. math::

    \operatorname{Re} Z(j\omega) = \frac{R(x)}{|\Delta(j\omega)|^2},
    \qquad R(x) = a x^2 + b_1 x + c,

with (derived symbolically in ``tests/test_passivity.py``, eq. (E1)-(E4)):

- spring-damper, error (E1): ``a = 0``,
  ``b_1 = B [beta (B + k_r D) - J P k_r] + D J K k_r``,
  ``c = B P^2 k_r^2 + beta K^2 + b K P k_r``. Passive iff ``b_1 >= 0``, which holds for
  every positive ``B, K`` when ``k_r D^2 >= J P`` (inner-loop damping ratio >= 1/2, ``b = 0``).
- spring-damper, measurement (E2): ``a = 0``, ``b_1 = B (B beta - J P k_r)``,
  ``c > 0``. Passive iff ``B >= J P k_r / beta``: a vertical line in the Z-width plane.
- paper, error (E3): ``a = B D J k_r``,
  ``b_1 = B^2 beta + B P b k_r + K (J P k_r - D k_r beta)``,
  ``c = K (K beta - P^2 k_r^2)``. Passive iff ``c >= 0`` and (``b_1 >= 0`` or
  ``b_1^2 <= 4 a c``). The paper's eq. 4 is ``b_1 > 0`` (with ``b = 0``, divided by
  ``k_r``); it ignores ``c``: for ``K < P^2 k_r^2 / beta`` the rendered damping at low
  frequency, ``R(0)/K^2 = beta - P^2 k_r^2 / K``, is negative although eq. 4 may hold.
- paper, measurement (E4): ``a = 0``, ``b_1 > 0``, ``c = K (K beta - P^2 k_r^2)``.
  Passive iff ``K >= P^2 k_r^2 / beta``.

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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import CRITERIA, Config
from wristsim.control import admittance_coefficients, sensor_filter_alpha

if TYPE_CHECKING:  # python-control costs ~2 s to import; only impedance() needs it
    import control as ct

__all__ = [
    "CRITERIA",
    "ZWidth",
    "boundary_curves",
    "impedance",
    "imposed_motion_poles",
    "is_passive",
    "margin",
    "realpart_numerator",
    "sampled_frequencies",
    "sampled_impedance",
    "zwidth",
]

FloatArray = NDArray[np.float64]


def _plant(cfg: Config) -> tuple[float, float, float, float, float, float]:
    rig, c = cfg.rig, cfg.control
    return (rig.reflected_rotor_inertia, rig.handler_inertia, rig.damping, rig.gear_ratio,
            c.kp, c.kd)


def impedance(cfg: Config, B: float, K: float) -> tuple[ct.TransferFunction, np.ndarray]:
    """Continuous rendered impedance ``Z(s) = tau_h / qdot`` [Nms/rad], eq. (Z1), and its poles.

    Parameters
    ----------
    cfg : Config
        Rig and controller (``control.admittance_form``, ``control.derivative_on``).
    B, K : float
        Admittance damping B_y [Nms/rad] and stiffness K_y [Nm/rad].

    Returns
    -------
    Z : control.TransferFunction
    poles : ndarray of complex
    """
    import control as ct

    J, Jh, b, kr, P, D = _plant(cfg)
    # polynomials in s, highest power first; Z = (Jh s * s Delta + N) / (s Delta)
    h = [1.0] if cfg.control.admittance_form == "spring_damper" else [1.0, 0.0]
    c_tau = [kr * D, kr * P] if cfg.control.derivative_on == "error" else [kr * P]
    delta = np.polyadd([B, K], np.polymul(c_tau, h))
    num = np.polymul([J, b + kr * D, kr * P], [B, K])
    den = np.polymul([1.0, 0.0], delta)
    num = np.polyadd(np.polymul([Jh, 0.0], den), num)
    Z = ct.tf(np.trim_zeros(num, "f"), np.trim_zeros(den, "f"))
    return Z, Z.poles()


def realpart_numerator(cfg: Config, B: ArrayLike, K: ArrayLike
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Coefficients ``(a, b1, c)`` of ``R(x)``, ``Re Z(jw) = R(w^2)/|Delta(jw)|^2``, eqs. (E1)-(E4).

    Broadcasts over ``B`` [Nms/rad] and ``K`` [Nm/rad].
    """
    J, _, b, kr, P, D = _plant(cfg)
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    beta = b + kr * D
    zero = np.zeros_like(B)
    form, der = cfg.control.admittance_form, cfg.control.derivative_on
    if form == "spring_damper" and der == "error":                                  # (E1)
        a = zero
        b1 = B * (beta * (B + kr * D) - J * P * kr) + D * J * K * kr
        c = B * P**2 * kr**2 + beta * K**2 + b * K * P * kr
    elif form == "spring_damper":                                                   # (E2)
        a = zero
        b1 = B * (B * beta - J * P * kr)
        c = B * P**2 * kr**2 + beta * K**2 + beta * K * P * kr
    elif der == "error":                                                            # (E3)
        a = B * D * J * kr
        b1 = B**2 * beta + B * P * b * kr + K * (J * P * kr - D * kr * beta)
        c = K * (K * beta - P**2 * kr**2)
    else:                                                                           # (E4)
        a = zero
        b1 = B**2 * beta + B * P * kr * (b + D * kr) + J * K * P * kr
        c = K * (K * beta - P**2 * kr**2)
    return a, b1, c


def _delta_abs2(cfg: Config, B: FloatArray, K: FloatArray, x: FloatArray) -> FloatArray:
    """``|Delta(j w)|^2`` at ``x = w^2``."""
    _, _, _, kr, P, D = _plant(cfg)
    w = np.sqrt(x)
    h = 1.0 if cfg.control.admittance_form == "spring_damper" else 1j * w
    c_tau = kr * (1j * w * D + P) if cfg.control.derivative_on == "error" else kr * P
    return np.abs(1j * w * B + K + c_tau * h) ** 2


def _exact_dip(cfg: Config, B: FloatArray, K: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(x*, Re Z(j sqrt(x*)))`` with ``x* = argmin_{x >= 0} R(x)`` of a quadratic ``R``."""
    a, b1, c = realpart_numerator(cfg, B, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_star = np.where((a > 0) & (b1 < 0), -b1 / (2 * a), 0.0)
    r_min = c + b1 * x_star + a * x_star**2
    return x_star, r_min / _delta_abs2(cfg, B, K, x_star)


def _exact_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
    """``Re Z(j w*)`` [Nms/rad] at ``w*^2 = argmin_{x >= 0} R(x)``: sign-exact margin."""
    a, b1, _ = realpart_numerator(cfg, B, K)
    _, out = _exact_dip(cfg, B, K)
    # linear R with a negative slope: Re Z decreases monotonically to b1 / d2, where
    # |Delta(jw)|^2 = d2 w^2 + ...; that limit is the infimum (and is < 0)
    lin_neg = (a <= 0) & (b1 < 0)
    return np.where(lin_neg, b1 / _delta_lead(cfg, B), out)


def _delta_lead(cfg: Config, B: FloatArray) -> FloatArray:
    """``d2`` in ``|Delta(jw)|^2 = d2 w^2 + O(1)`` for the first-order ``Delta`` cases."""
    _, _, _, kr, P, D = _plant(cfg)
    if cfg.control.admittance_form == "spring_damper":
        return (B + kr * D) ** 2 if cfg.control.derivative_on == "error" else B**2
    return (B + kr * P) ** 2


def _paper_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
    """Left side of the paper's eq. 4, ``B^2 D + K (J P - D^2 k_r)`` [motor-side units]."""
    J, _, _, kr, P, D = _plant(cfg)
    return B**2 * D + K * (J * P - D**2 * kr)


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
    _, _, _, _, P, D = _plant(cfg)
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
    J, Jh, b, kr, _, _ = _plant(cfg)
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


def _sampled_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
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
        re = np.minimum(re, c / _delta_abs2(cfg, flat_B[sl], flat_K[sl], zero))
        # and the continuous dip of R (paper form, D on the error) if it lies below the grid
        x_star, dip = _exact_dip(cfg, flat_B[sl], flat_K[sl])
        re = np.where(np.sqrt(x_star) < w[0], np.minimum(re, dip), re)
        tau_num, tau_den, _ = _loop_polynomials(cfg, flat_B[sl], flat_K[sl])
        out[sl] = np.where(_loop_stable(cfg, tau_num, tau_den), re, -np.inf)
    return out.reshape(B.shape)


def margin(cfg: Config, B: ArrayLike, K: ArrayLike, criterion: str | None = None
           ) -> FloatArray:
    """Passivity margin of admittance gains; ``margin >= 0`` exactly when passive.

    Parameters
    ----------
    cfg : Config
    B, K : array_like
        Admittance damping B_y [Nms/rad] and stiffness K_y [Nm/rad], broadcast together.
    criterion : {"paper", "exact", "sampled"}, optional
        Default ``cfg.passivity.criterion``.

        - ``"paper"``: the left side of eq. 4, ``B^2 D + K (J P - D^2 k_r)`` with ``J`` the
          inertia behind the sensor (units Nm^2 s^2/rad^2 kg... as in the paper; only its
          sign is meaningful). The paper's strict ``> 0`` becomes ``>= 0`` here.
        - ``"exact"``: ``Re Z(j w*)`` [Nms/rad] where ``w*`` minimizes the numerator ``R``
          of ``Re Z`` (module docstring, eqs. (E1)-(E4)); its sign is exact.
        - ``"sampled"``: ``min_w Re Z_T(w)`` [Nms/rad], eq. (S2), ``-inf`` if the
          imposed-motion loop is unstable.

    Returns
    -------
    ndarray of float, the broadcast shape of B and K.
    """
    criterion = cfg.passivity.criterion if criterion is None else criterion
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    if np.any(~np.isfinite(B)) or np.any(~np.isfinite(K)) or np.any(B <= 0) or np.any(K <= 0):
        raise ValueError("B [Nms/rad] and K [Nm/rad] must be finite and > 0")
    if criterion == "paper":
        return _paper_margin(cfg, B, K)
    if criterion == "exact":
        return _exact_margin(cfg, B, K)
    if criterion == "sampled":
        return _sampled_margin(cfg, B, K)
    raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(CRITERIA)}")


def is_passive(cfg: Config, B: ArrayLike, K: ArrayLike, criterion: str | None = None
               ) -> NDArray[np.bool_]:
    """``margin(cfg, B, K, criterion) >= 0``, broadcast over ``B`` and ``K``."""
    return margin(cfg, B, K, criterion) >= 0.0


@dataclass(frozen=True)
class ZWidth:
    """Passive region of one criterion in the (K_y, B_y) plane.

    Attributes
    ----------
    K : ndarray, shape (nK,)
        Admittance stiffness values [Nm/rad].
    B_grid : ndarray, shape (nB,)
        Log-spaced admittance damping values [Nms/rad] the region was evaluated on.
    passive : ndarray of bool, shape (nK, nB)
    B_min : ndarray, shape (nK,)
        Lowest ``B`` above which every grid value is passive [Nms/rad]; NaN if the top of
        the grid is not passive. Where ``monotone`` is False the region has holes above
        ``B_min``'s complement: use ``passive``.
    monotone : ndarray of bool, shape (nK,)
        True where the passive set is exactly ``B >= B_min`` on the grid.
    """

    criterion: str
    K: FloatArray
    B_grid: FloatArray
    passive: NDArray[np.bool_]
    B_min: FloatArray
    monotone: NDArray[np.bool_]


def zwidth(cfg: Config, criterion: str | None = None, K_values: ArrayLike | None = None,
           B_range: tuple[float, float] | None = None, n_B: int = 400) -> ZWidth:
    """The passivity boundary in the (K_y, B_y) plane: lowest passive B_y for each K_y.

    Parameters
    ----------
    cfg : Config
    criterion : str, optional
        ``"paper"``, ``"exact"`` or ``"sampled"``; default ``cfg.passivity.criterion``.
    K_values : array_like, optional
        Stiffnesses [Nm/rad]; default 60 log-spaced values over the optimizer's box.
    B_range : (float, float), optional
        ``B`` grid bounds [Nms/rad]; default the optimizer's box widened 10x each way.
    n_B : int
        ``B`` grid size (log-spaced).
    """
    criterion = cfg.passivity.criterion if criterion is None else criterion
    o = cfg.optim
    K = (np.logspace(np.log10(o.K_min), np.log10(o.K_max), 60) if K_values is None
         else np.atleast_1d(np.asarray(K_values, dtype=float)))
    lo, hi = B_range if B_range is not None else (o.B_min / 10, o.B_max * 10)
    B_grid = np.logspace(np.log10(lo), np.log10(hi), n_B)
    passive = is_passive(cfg, B_grid[None, :], K[:, None], criterion)
    # first index from the top where a non-passive value appears
    rev = passive[:, ::-1]
    n_top = np.where(rev.all(axis=1), n_B, np.argmin(rev, axis=1))   # passive run at the top
    B_min = np.where(n_top > 0, B_grid[np.clip(n_B - n_top, 0, n_B - 1)], np.nan)
    monotone = passive.sum(axis=1) == n_top
    return ZWidth(criterion, K, B_grid, passive, B_min, monotone)


def boundary_curves(cfg: Config, n_B: int = 300
                    ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Each criterion's boundary over the optimizer's box (Z-width lower edge).

    Returns ``{criterion: (K [Nm/rad], lowest passive B [Nms/rad], NaN where none)}`` for
    every criterion of :data:`CRITERIA`, on :func:`zwidth`'s grid with ``n_B`` B values.
    """
    return {c: (z.K, z.B_min) for c in CRITERIA for z in [zwidth(cfg, c, n_B=n_B)]}
