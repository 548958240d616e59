r"""The continuous-time rendered impedance of the rig and its passivity criteria ("exact", "paper").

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

with (derived symbolically in ``tests/test_passivity.py``, eqs. (R1)-(R4)):

- spring-damper, error (R1): ``a = 0``,
  ``b_1 = B [beta (B + k_r D) - J P k_r] + D J K k_r``,
  ``c = B P^2 k_r^2 + beta K^2 + b K P k_r``. Passive iff ``b_1 >= 0``, which holds for
  every positive ``B, K`` when ``k_r D^2 >= J P`` (inner-loop damping ratio >= 1/2, ``b = 0``).
- spring-damper, measurement (R2): ``a = 0``, ``b_1 = B (B beta - J P k_r)``,
  ``c > 0``. Passive iff ``B >= J P k_r / beta``: a vertical line in the Z-width plane.
- paper, error (R3): ``a = B D J k_r``,
  ``b_1 = B^2 beta + B P b k_r + K (J P k_r - D k_r beta)``,
  ``c = K (K beta - P^2 k_r^2)``. Passive iff ``c >= 0`` and (``b_1 >= 0`` or
  ``b_1^2 <= 4 a c``). The paper's eq. 4 is ``b_1 > 0`` (with ``b = 0``, divided by
  ``k_r``); it ignores ``c``: for ``K < P^2 k_r^2 / beta`` the rendered damping at low
  frequency, ``R(0)/K^2 = beta - P^2 k_r^2 / K``, is negative although eq. 4 may hold.
- paper, measurement (R4): ``a = 0``, ``b_1 > 0``, ``c = K (K beta - P^2 k_r^2)``.
  Passive iff ``K >= P^2 k_r^2 / beta``.

The paper's criterion (``"paper"``) is the left side of its eq. 4,
``B^2 D + K (J P - D^2 k_r)`` with ``J`` the inertia behind the sensor (:func:`paper_margin`).
The sampled-data criterion is :mod:`wristsim.sampled`; the criteria are chosen, and the Z-width
drawn, in :mod:`wristsim.passivity`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config

if TYPE_CHECKING:  # python-control costs ~2 s to import; only impedance() needs it
    import control as ct

__all__ = ["delta_abs2", "exact_dip", "exact_margin", "impedance", "impedance_at", "paper_margin",
           "plant_parameters", "realpart_numerator"]

FloatArray = NDArray[np.float64]


def plant_parameters(cfg: Config) -> tuple[float, float, float, float, float, float]:
    """``(J, J_h, b, k_r, P, D)``: the inertia behind the sensor [kg m^2], the handler's in
    front of it [kg m^2], the damping behind it [Nms/rad], the gear ratio [-] and the inner
    loop's motor-side P [Nm/rad] and D [Nms/rad]."""
    rig, c = cfg.rig, cfg.control
    return (rig.reflected_rotor_inertia, rig.handler_inertia, rig.damping, rig.gear_ratio,
            c.kp, c.kd)


def impedance(cfg: Config, B: float, K: float) -> tuple[ct.TransferFunction, np.ndarray]:
    """Continuous rendered impedance ``Z(s) = tau_h / qvel`` [Nms/rad], eq. (Z1), and its poles.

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

    J, Jh, b, kr, P, D = plant_parameters(cfg)
    # polynomials in s, highest power first; Z = (Jh s * s Delta + N) / (s Delta)
    h = [1.0] if cfg.control.admittance_form == "spring_damper" else [1.0, 0.0]
    c_tau = [kr * D, kr * P] if cfg.control.derivative_on == "error" else [kr * P]
    delta = np.polyadd([B, K], np.polymul(c_tau, h))
    num = np.polymul([J, b + kr * D, kr * P], [B, K])
    den = np.polymul([1.0, 0.0], delta)
    num = np.polyadd(np.polymul([Jh, 0.0], den), num)
    Z = ct.tf(np.trim_zeros(num, "f"), np.trim_zeros(den, "f"))
    return Z, Z.poles()


def impedance_at(cfg: Config, B: ArrayLike, K: ArrayLike, omega: ArrayLike) -> np.ndarray:
    """Eq. (Z1) evaluated at ``s = j omega``: ``Z(j omega) = tau_h / qvel`` [Nms/rad], complex.

    The vectorized counterpart of :func:`impedance` (the same polynomials, no
    ``TransferFunction``); broadcasts over ``B`` [Nms/rad], ``K`` [Nm/rad] and ``omega``
    [rad/s] (``omega != 0``: the pole at ``s = 0``).
    """
    J, Jh, b, kr, P, D = plant_parameters(cfg)
    B, K, w = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float),
                                  np.asarray(omega, dtype=float))
    s = 1j * w
    h = 1.0 if cfg.control.admittance_form == "spring_damper" else s
    c_tau = kr * (D * s + P) if cfg.control.derivative_on == "error" else kr * P
    delta = B * s + K + c_tau * h
    return Jh * s + (J * s * s + (b + kr * D) * s + kr * P) * (B * s + K) / (s * delta)


def realpart_numerator(cfg: Config, B: ArrayLike, K: ArrayLike
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Coefficients ``(a, b1, c)`` of ``R(x)``, ``Re Z(jw) = R(w^2)/|Delta(jw)|^2``, eqs. (R1)-(R4).

    Broadcasts over ``B`` [Nms/rad] and ``K`` [Nm/rad].
    """
    J, _, b, kr, P, D = plant_parameters(cfg)
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    beta = b + kr * D
    zero = np.zeros_like(B)
    form, der = cfg.control.admittance_form, cfg.control.derivative_on
    if form == "spring_damper" and der == "error":                                  # (R1)
        a = zero
        b1 = B * (beta * (B + kr * D) - J * P * kr) + D * J * K * kr
        c = B * P**2 * kr**2 + beta * K**2 + b * K * P * kr
    elif form == "spring_damper":                                                   # (R2)
        a = zero
        b1 = B * (B * beta - J * P * kr)
        c = B * P**2 * kr**2 + beta * K**2 + beta * K * P * kr
    elif der == "error":                                                            # (R3)
        a = B * D * J * kr
        b1 = B**2 * beta + B * P * b * kr + K * (J * P * kr - D * kr * beta)
        c = K * (K * beta - P**2 * kr**2)
    else:                                                                           # (R4)
        a = zero
        b1 = B**2 * beta + B * P * kr * (b + D * kr) + J * K * P * kr
        c = K * (K * beta - P**2 * kr**2)
    return a, b1, c


def delta_abs2(cfg: Config, B: FloatArray, K: FloatArray, x: FloatArray) -> FloatArray:
    """``|Delta(j w)|^2`` at ``x = w^2`` [rad^2/s^2], eq. (Z1)'s
    ``Delta = B s + K + C_tau(s) h(s)`` at ``s = j w``, [(Nm/rad)^2]."""
    _, _, _, kr, P, D = plant_parameters(cfg)
    w = np.sqrt(x)
    h = 1.0 if cfg.control.admittance_form == "spring_damper" else 1j * w
    c_tau = kr * (1j * w * D + P) if cfg.control.derivative_on == "error" else kr * P
    return np.abs(1j * w * B + K + c_tau * h) ** 2


def exact_dip(cfg: Config, B: FloatArray, K: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(x*, Re Z(j sqrt(x*)))`` with ``x* = argmin_{x >= 0} R(x)`` [rad^2/s^2] of a quadratic
    ``R`` (eqs. (R1)-(R4)): ``x* = -b_1 / (2 a)`` where ``a > 0 > b_1``, else 0; [Nms/rad]."""
    a, b1, c = realpart_numerator(cfg, B, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_star = np.where((a > 0) & (b1 < 0), -b1 / (2 * a), 0.0)
    r_min = c + b1 * x_star + a * x_star**2
    return x_star, r_min / delta_abs2(cfg, B, K, x_star)


def exact_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
    """``Re Z(j w*)`` [Nms/rad] at ``w*^2 = argmin_{x >= 0} R(x)``: sign-exact margin."""
    a, b1, _ = realpart_numerator(cfg, B, K)
    _, out = exact_dip(cfg, B, K)
    # linear R with a negative slope: Re Z decreases monotonically to b1 / d2, where
    # |Delta(jw)|^2 = d2 w^2 + ...; that limit is the infimum (and is < 0)
    lin_neg = (a <= 0) & (b1 < 0)
    return np.where(lin_neg, b1 / _delta_lead(cfg, B), out)


def _delta_lead(cfg: Config, B: FloatArray) -> FloatArray:
    """``d2`` in ``|Delta(jw)|^2 = d2 w^2 + O(1)`` for the first-order ``Delta`` cases."""
    _, _, _, kr, P, D = plant_parameters(cfg)
    if cfg.control.admittance_form == "spring_damper":
        return (B + kr * D) ** 2 if cfg.control.derivative_on == "error" else B**2
    return (B + kr * P) ** 2


def paper_margin(cfg: Config, B: FloatArray, K: FloatArray) -> FloatArray:
    """Left side of the paper's eq. 4, ``B^2 D + K (J P - D^2 k_r)`` [motor-side units]."""
    J, _, _, kr, P, D = plant_parameters(cfg)
    return B**2 * D + K * (J * P - D**2 * kr)
