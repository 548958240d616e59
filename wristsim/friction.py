r"""Passivity with Coulomb friction in the loop: energy under imposed sinusoids of given speed.

The ``sampled`` criterion (:mod:`wristsim.sampled`) is linear: it has the viscous damping
``rig.damping`` behind the sensor but not the Coulomb friction ``rig.coulomb_friction``. This
module imposes ``q(t) = (V / w) sin(w t + phi)`` at the port (velocity amplitude ``V``) and
runs the sampled loop in the time domain with the friction where the rig has it, behind the
sensor: the sensor measures it and the admittance responds to it.

The loop, per controller tick ``k`` (``t_k = k T``), with the one controller
(:class:`wristsim.control.AdmittanceController`, eqs. (C1)-(C4)) vectorized over worlds:

- encoder ``theta_k = q(t_k)``; torque sample, eq. (F4),
  ``tau_k = J qdd(t_k) + b qd(t_k) + f(qd(t_k), qdd(t_k)) - k_r u_{k-1}``, with ``J`` the
  inertia behind the sensor and ``u_{k-1}`` the motor command held over the last period;
- ``u_k = controller.step(theta_k, tau_k)`` (delayed by ``d`` periods and clipped by the drive,
  eq. (C4)), held by a zero-order hold over ``[t_k, t_{k+1})``.

The port's motion is imposed, so the plant behind the sensor has no state of its own: what
happens between two ticks is the work done on it, integrated exactly (the limit of any
integration step far below the period). Over whole periods of the motion the inertias return
what they store, and the mean power the robot absorbs is, eq. (F5),

.. math::

    P = \frac{b V^2}{2} + P_f(V, w) - \frac{k_r}{N T}\sum_{k} u_k \,[q(t_{k+1}) - q(t_k)],

summed over the ``N`` ticks of the window (whole periods). The friction law, eq. (F2), is

.. math::

    f(v, a) = F_c\,\mathrm{sat}\!\left(\frac{v + \tau_f a}{v_s}\right)
    \quad (v_s = 0:\ F_c\,\mathrm{sign}(v + \tau_f a)),

ideal Coulomb friction for ``v_s = tau_f = 0`` (what ``wristsim sysid`` identifies: a sign law
fitted where the handler moves); a band ``v_s`` and a lead ``tau_f`` describe a regularized
friction such as MuJoCo's soft ``frictionloss`` constraint
(:func:`wristsim.sim.probe.mujoco_friction_law`). Along the motion ``v + tau_f a`` is a
sinusoid of amplitude ``A = V sqrt(1 + (w tau_f)^2)`` leading the velocity by
``psi = atan(w tau_f)``, so its mean power is, eq. (F3),

.. math::

    P_f = F_c V \cos\psi\, H(v_s / A),\quad
    H(r) = \frac{1}{2\pi}\int_0^{2\pi} \mathrm{sat}\!\left(\frac{\cos x}{r}\right)\cos x\,dx
         = \begin{cases} 2/\pi & r = 0\\
           \frac{1}{2\pi}\left[4\sin x_0 + \frac{2}{r}\left(\frac{\pi}{2} - x_0\right)
           - \frac{\sin 2 x_0}{r}\right],\ x_0 = \arccos r & 0 < r < 1\\
           1/(2r) & r \ge 1. \end{cases}

For the ideal law ``P_f = 2 F_c V / pi``: Coulomb friction's describing-function equivalent,
eq. (F1), ``b_eq(V) = 4 F_c / (pi V)``, dissipates as much per cycle
(:func:`coulomb_equivalent_damping`). What (F5) adds to that is the controller's response to the
friction it measures.

Frequencies are commensurate with the controller, ``w = 2 pi p / (m T)`` (``p/m`` in lowest
terms, ``0 < p/m < 1/2``): the sampled loop's steady state then repeats every ``m`` ticks, and
the window is one such period after the transient (``settle_time_constants`` time constants of
the slowest imposed-motion pole, :func:`wristsim.sampled.imposed_motion_poles`; the friction is
an input of the linear loop and adds no pole). The steady state depends on where the velocity
reversals fall between the ticks (the sampled friction's sign pattern): :func:`reversal_phase`
places them, and :func:`wristsim.friction_passivity.velocity_passivity` searches over it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.control import AdmittanceController
from wristsim.sampled import imposed_motion_poles

__all__ = ["FrictionLaw", "SinusoidPower", "commensurate_frequencies",
           "coulomb_equivalent_damping", "reversal_phase", "sinusoid_power"]

FloatArray = NDArray[np.float64]


def coulomb_equivalent_damping(coulomb_friction: float, velocity_amplitude: ArrayLike
                               ) -> FloatArray:
    """Viscous damping [Nms/rad] dissipating as much per cycle as Coulomb friction [Nm] at a
    sinusoidal velocity amplitude [rad/s], eq. (F1): ``4 F_c / (pi V)``."""
    V = np.asarray(velocity_amplitude, dtype=float)
    if np.any(V <= 0):
        raise ValueError("velocity amplitude must be > 0 rad/s")
    return 4.0 * coulomb_friction / (np.pi * V)


@dataclass(frozen=True)
class FrictionLaw:
    """Friction behind the sensor, eq. (F2): ``f = F_c sat((v + lead_s a) / band_rad_s)``.

    Attributes
    ----------
    coulomb_nm : float
        ``F_c`` [Nm], >= 0.
    band_rad_s : float
        ``v_s`` [rad/s]: below it the law is viscous, ``F_c / v_s`` [Nms/rad]; 0: a sign law.
    lead_s : float
        ``tau_f`` [s]: the law acts on ``v + tau_f a``, i.e. reverses ``tau_f`` early.
    """

    coulomb_nm: float
    band_rad_s: float = 0.0
    lead_s: float = 0.0

    def __post_init__(self) -> None:
        if min(self.coulomb_nm, self.band_rad_s, self.lead_s) < 0:
            raise ValueError("friction, band and lead must be >= 0")

    @classmethod
    def coulomb(cls, cfg: Config) -> FrictionLaw:
        """Ideal Coulomb friction of the configured rig, ``rig.coulomb_friction sign(v)``."""
        return cls(cfg.rig.coulomb_friction)

    def torque(self, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """Friction torque [Nm] at velocity ``v`` [rad/s] and acceleration ``a`` [rad/s^2]."""
        x = np.asarray(v, dtype=float) + self.lead_s * np.asarray(a, dtype=float)
        if self.band_rad_s == 0.0:
            return self.coulomb_nm * np.sign(x)
        return self.coulomb_nm * np.clip(x / self.band_rad_s, -1.0, 1.0)

    def mean_power(self, velocity_amplitude: ArrayLike, w: ArrayLike) -> FloatArray:
        """Mean power [W] the friction dissipates under ``qd = V cos(w t)``, eq. (F3)."""
        V = np.asarray(velocity_amplitude, dtype=float)
        wt = np.asarray(w, dtype=float) * self.lead_s
        cos_psi = 1.0 / np.sqrt(1.0 + wt**2)
        if self.band_rad_s == 0.0:
            return self.coulomb_nm * V * cos_psi * (2.0 / np.pi)
        with np.errstate(divide="ignore"):
            r = np.where(V > 0, self.band_rad_s * cos_psi / np.where(V > 0, V, 1.0), np.inf)
        rc = np.clip(r, 1e-300, 1.0)
        x0 = np.arccos(rc)
        inside = (4 * np.sin(x0) + (2 / rc) * (np.pi / 2 - x0) - np.sin(2 * x0) / rc) / (2 * np.pi)
        with np.errstate(divide="ignore"):
            H = np.where(r < 1.0, inside, 0.5 / r)
        return self.coulomb_nm * V * cos_psi * H


def commensurate_frequencies(cfg: Config, farey_order: int = 16, slowest_ticks: int = 1000,
                             n_slow: int = 12) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """A frequency grid from near the controller's Nyquist frequency down to slow motion.

    ``(p, m)``: ``w = 2 pi p / (m T)`` [rad/s] with ``p/m`` in lowest terms. Every fraction
    ``0 < p/m < 1/2`` with ``m <= farey_order`` (a Farey sequence: dense up to ``7/15`` of the
    sampling rate for order 16), then ``1/m`` for ``n_slow`` log-spaced periods ``m`` from
    ``farey_order + 1`` to ``slowest_ticks`` ticks. Sorted by frequency, descending.
    """
    if farey_order < 3 or slowest_ticks <= farey_order or n_slow < 1:
        raise ValueError("need farey_order >= 3 and slowest_ticks > farey_order, n_slow >= 1")
    pairs = {(p // np.gcd(p, m), m // np.gcd(p, m)) for m in range(3, farey_order + 1)
             for p in range(1, m) if 2 * p < m}
    slow = np.unique(np.round(np.geomspace(farey_order + 1, slowest_ticks, n_slow)).astype(int))
    pairs |= {(1, int(m)) for m in slow}
    ordered = sorted(pairs, key=lambda pm: -pm[0] / pm[1])
    p, m = (np.array(v, dtype=np.int64) for v in zip(*ordered, strict=True))
    return p, m


def reversal_phase(m: ArrayLike, fraction: ArrayLike, lead_angle: ArrayLike = 0.0) -> FloatArray:
    """Phase ``phi`` [rad] of ``q = Q sin(w t + phi)`` that puts the reversals of the friction
    law's argument (``v + tau_f a``, leading the velocity by ``lead_angle`` = ``atan(w tau_f)``)
    ``fraction`` of the ticks' angular spacing past a tick (``0 < fraction < 1``).

    With ``w T = 2 pi p / m`` the ticks fall, modulo one motion period, on every multiple of
    ``2 pi / m`` of the motion's angle; the reversals at ``w t + phi + psi = pi/2 (mod pi)``.
    Which ticks see which sign (the sampled friction's pattern) depends on ``fraction`` only.
    For even ``m`` both reversals of a period sit ``fraction`` past a tick's angle, for odd
    ``m`` the second sits ``fraction + 1/2`` (mod 1) past one. For ``p = 1`` the angle is time:
    the reversal comes ``fraction`` of a period after a tick.
    """
    m = np.asarray(m, dtype=float)
    return (np.pi / 2 - np.asarray(lead_angle, dtype=float)
            - 2 * np.pi * np.asarray(fraction, dtype=float) / m)


@dataclass(frozen=True)
class SinusoidPower:
    """Mean power absorbed under imposed sinusoids, eq. (F5), one entry per world.

    Attributes
    ----------
    mean_power_w : ndarray
        ``P`` [W]; negative: the robot generates energy.
    saturated : ndarray of bool
        The drive's current limit was reached in the window (the loop was not linear).
    settle_ticks, window_ticks : ndarray of int
        Ticks of the transient and of the window (``m`` ticks: one steady-state period).
    """

    mean_power_w: FloatArray
    saturated: NDArray[np.bool_]
    settle_ticks: NDArray[np.int64]
    window_ticks: NDArray[np.int64]


def _settle_ticks(cfg: Config, B: FloatArray, K: FloatArray, m: NDArray[np.int64],
                  n_tc: float, cap_s: float) -> NDArray[np.int64]:
    """Whole steady-state periods covering ``n_tc`` time constants of the slowest pole."""
    T = cfg.control.period
    pairs, inverse = np.unique(np.stack([B, K], axis=1), axis=0, return_inverse=True)
    rho = np.abs(imposed_motion_poles(cfg, pairs[:, 0], pairs[:, 1])).max(axis=-1)
    rho = rho[inverse.ravel()]
    with np.errstate(divide="ignore"):
        tau = np.where(rho < 1.0, -T / np.log(np.clip(rho, 1e-300, 1.0)), np.inf)
    settle = np.clip(n_tc * tau, 10 * T, cap_s)
    return (np.ceil(settle / (m * T)) * m).astype(np.int64)


def _run(cfg: Config, B, K, V, w, phase, b, friction: FrictionLaw, settle, window, p, m
         ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Step one group of worlds through transient and window; (mean power, saturated).

    The motion's angle at tick ``k`` is ``2 pi ((p k) mod m) / m + phi``: exact in integers,
    so the reversals sit where :func:`reversal_phase` put them however long the run.
    """
    rig, T = cfg.rig, cfg.control.period
    J, kr = rig.reflected_rotor_inertia, rig.gear_ratio
    u_max = rig.max_motor_torque * (1.0 - 1e-9)
    Q = V / w
    ctrl = AdmittanceController(cfg, B, K)
    ctrl.reset(Q * np.sin(phase))
    u = np.zeros(B.size)
    work = np.zeros(B.size)
    saturated = np.zeros(B.size, dtype=bool)
    end = settle + window
    step = 2.0 * np.pi / m
    x_next = phase.copy()
    s_next = np.sin(x_next)
    for k in range(int(end.max())):
        x, s = x_next, s_next
        x_next = step * ((p * (k + 1)) % m) + phase
        s_next = np.sin(x_next)
        qd, qdd = V * np.cos(x), -V * w * s
        tau = J * qdd + b * qd + friction.torque(qd, qdd) - kr * u                # (F4)
        u = ctrl.step(Q * s, tau)
        live = (k >= settle) & (k < end)
        work -= live * (kr * Q) * u * (s_next - s)                                 # (F5)
        saturated |= live & (np.abs(u) >= u_max)
    span = window * T
    mean = work / span + 0.5 * b * V**2 + friction.mean_power(V, w)               # (F5)
    return mean, saturated


def sinusoid_power(cfg: Config, B: ArrayLike, K: ArrayLike, velocity_amplitude: ArrayLike,
                   p: ArrayLike, m: ArrayLike, phase: ArrayLike = 0.0,
                   friction: FrictionLaw | None = None, damping: ArrayLike | None = None,
                   settle_time_constants: float = 12.0,
                   settle_cap_s: float = 30.0) -> SinusoidPower:
    """Mean power the robot absorbs under ``q = (V/w) sin(w t + phi)``, eqs. (F4)-(F5).

    Parameters
    ----------
    cfg : Config
        The rig, controller and sensor filter; the sensors are ideal (no noise, no encoder
        quantization).
    B, K : array_like
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    velocity_amplitude : array_like
        ``V`` [rad/s], > 0.
    p, m : array_like of int
        The frequency ``w = 2 pi p / (m T)`` [rad/s], ``0 < p/m < 1/2``, lowest terms.
    phase : array_like
        ``phi`` [rad].
    friction : FrictionLaw, optional
        Default: ideal Coulomb friction of ``rig.coulomb_friction`` (:meth:`FrictionLaw.coulomb`).
    damping : array_like, optional
        Viscous damping behind the sensor ``b`` [Nms/rad]; default ``rig.damping``.
    settle_time_constants : float
        Transient left out before the window, in time constants of the slowest imposed-motion
        pole (12: ``e^-12 = 6e-6`` of the initial transient remains), capped at
        ``settle_cap_s`` [s].

    All array arguments broadcast together; the result has their broadcast shape, flattened.
    Worlds are run in groups of similar length, so slow frequencies do not hold fast ones.
    """
    friction = FrictionLaw.coulomb(cfg) if friction is None else friction
    damping = cfg.rig.damping if damping is None else damping
    arrays = np.broadcast_arrays(*(np.asarray(a) for a in (B, K, velocity_amplitude, p, m,
                                                             phase, damping)))
    B, K, V, ph, b = (np.asarray(a, dtype=float).ravel() for a in
                      (arrays[0], arrays[1], arrays[2], arrays[5], arrays[6]))
    p, m = (np.asarray(a, dtype=np.int64).ravel() for a in (arrays[3], arrays[4]))
    if np.any(V <= 0) or not np.all(np.isfinite(V)):
        raise ValueError("velocity amplitudes must be finite and > 0 rad/s")
    if np.any(p < 1) or np.any(2 * p >= m) or np.any(np.gcd(p, m) != 1):
        raise ValueError("frequencies p/m must be fractions in lowest terms in (0, 1/2)")
    w = 2.0 * np.pi * p / (m * cfg.control.period)
    settle = _settle_ticks(cfg, B, K, m, settle_time_constants, settle_cap_s)
    window = m.copy()
    mean, sat = np.empty(B.size), np.zeros(B.size, dtype=bool)
    order = np.argsort(settle + window, kind="stable")
    length = (settle + window)[order]
    # groups whose longest run is at most twice their shortest
    cuts = [0]
    for i in range(1, order.size):
        if length[i] > 2 * length[cuts[-1]]:
            cuts.append(i)
    cuts.append(order.size)
    for a, z in itertools.pairwise(cuts):
        ids = order[a:z]
        mean[ids], sat[ids] = _run(cfg, B[ids], K[ids], V[ids], w[ids], ph[ids], b[ids],
                                   friction, settle[ids], window[ids], p[ids], m[ids])
    return SinusoidPower(mean_power_w=mean, saturated=sat, settle_ticks=settle,
                         window_ticks=window)
