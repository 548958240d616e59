r"""The verdict of :mod:`wristsim.friction`: passive for every sinusoid of speed <= V?

A gain pair is *passive for every sinusoid of velocity amplitude <= V within the range of
motion* when the robot absorbs energy (eq. (F5) of :mod:`wristsim.friction`) under every
``q = (v / w) sin(w t + phi)`` with ``v <= V``, ``v / w <= rig.range_of_motion`` and ``w``
below the controller's Nyquist frequency, eq. (F6),

.. math::

    \min_{w,\,\phi,\,0 < v \le \min(V,\ w q_{max})} \frac{P(v, w, \phi)}{v} \ge 0,

searched on a grid (:func:`velocity_passivity`). :func:`box_share` gives the share of the
optimizer's gain box that passes, for the friction in the loop, for its describing-function
equivalent and for no friction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.friction import (
    FrictionLaw,
    commensurate_frequencies,
    coulomb_equivalent_damping,
    reversal_phase,
    sinusoid_power,
)
from wristsim.passivity import gain_grid
from wristsim.sampled import sampled_frequencies, sampled_impedance

__all__ = ["AMPLITUDE_FRACTIONS", "FRICTION_MODES", "REVERSAL_FRACTIONS", "VelocityPassivity",
           "box_share", "velocity_passivity"]

FloatArray = NDArray[np.float64]


#: How friction enters :func:`velocity_passivity`: the law behind the sensor in the loop
#: (``"coulomb"``), its describing-function equivalent added to the viscous damping
#: (``"equivalent"``, ``b + b_eq(v)`` at each amplitude ``v``, eq. (F1)), or none (``"off"``).
FRICTION_MODES: tuple[str, ...] = ("coulomb", "equivalent", "off")
#: Where the friction law's reversals fall between ticks (fractions of a period): both sides of
#: each place where the sampled sign pattern changes (0 and 1/2) and the middles between them.
REVERSAL_FRACTIONS: tuple[float, ...] = (1e-6, 0.25, 0.5 - 1e-6, 0.5 + 1e-6, 0.75, 1 - 1e-6)
#: Amplitudes of each frequency, as fractions of the largest one it allows (eq. (F6)).
AMPLITUDE_FRACTIONS: tuple[float, ...] = (1e-6, 0.5, 1.0)


@dataclass(frozen=True)
class VelocityPassivity:
    """Verdict per gain pair: passive for every sinusoid of velocity amplitude <= V (eq. (F6)).

    Attributes
    ----------
    B, K : ndarray (N,)
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    velocity_amplitude : float
        ``V`` [rad/s].
    friction : str
        One of :data:`FRICTION_MODES`.
    margin_nm : ndarray (N,)
        Smallest ``P / v`` over the sinusoids tried [W/(rad/s) = Nm]; ``>= 0``: passive.
    w, v, phase, mean_power_w : ndarray (N,)
        The worst sinusoid: frequency [rad/s], velocity amplitude [rad/s], phase [rad] of
        ``q = (v/w) sin(w t + phase)``, and its mean absorbed power [W].
    saturated : ndarray of bool (N,)
        The drive's current limit was reached at some sinusoid tried.
    n_sinusoids : int
        Sinusoids tried per gain pair.
    """

    B: FloatArray
    K: FloatArray
    velocity_amplitude: float
    friction: str
    margin_nm: FloatArray
    w: FloatArray
    v: FloatArray
    phase: FloatArray
    mean_power_w: FloatArray
    saturated: NDArray[np.bool_]
    n_sinusoids: int

    @property
    def passive(self) -> NDArray[np.bool_]:
        """The robot absorbed energy under every sinusoid tried."""
        return self.margin_nm >= 0.0


def velocity_passivity(cfg: Config, B: ArrayLike, K: ArrayLike, velocity_amplitude: float,
                       friction: str = "coulomb", *, law: FrictionLaw | None = None,
                       targeted: bool = True, farey_order: int = 16,
                       slowest_ticks: int = 1000, n_slow: int = 12,
                       reversal_fractions: tuple[float, ...] = REVERSAL_FRACTIONS,
                       amplitude_fractions: tuple[float, ...] = AMPLITUDE_FRACTIONS
                       ) -> VelocityPassivity:
    """Is each gain pair passive for every sinusoid of velocity amplitude <= V? Eq. (F6).

    The sinusoids: the frequencies of :func:`commensurate_frequencies` (``farey_order``,
    ``slowest_ticks``, ``n_slow``) and, with ``targeted``, two per pair near the ``sampled``
    criterion's worst frequencies (:func:`_frequency_table`); at each, the amplitudes
    ``v = c v_max`` for ``c`` in ``amplitude_fractions`` with ``v_max = min(V, w q_max)``,
    ``q_max`` = ``rig.range_of_motion`` (the motion stays between the stops); at each, the
    phases that put the friction law's reversals at ``reversal_fractions`` of the ticks'
    spacing past a tick (:func:`reversal_phase`). The verdict, eq. (F6): ``min P / v >= 0``
    over all of them.

    Why these amplitudes: while the drive does not saturate the loop is linear in the motion
    and in the sampled friction, and for a sign law (``band_rad_s = 0``) the friction's pattern
    does not depend on ``v``; then ``P(v) / v = v R(w) / 2 + F_c g(w, phi)`` is affine in
    ``v`` and its least value on ``(0, v_max]`` is at an end: ``1e-6 v_max`` stands for
    ``v -> 0`` (where the sampled friction alone decides), ``v_max`` for the other end; ``v_max
    / 2`` checks the straight line. With a band law or saturation the grid is a sample.

    Parameters
    ----------
    cfg : Config
    B, K : array_like (N,)
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    velocity_amplitude : float
        ``V`` [rad/s], > 0.
    friction : {"coulomb", "equivalent", "off"}
        :data:`FRICTION_MODES`.
    law : FrictionLaw, optional
        The law of ``"coulomb"``; default :meth:`FrictionLaw.coulomb` (ideal, from ``cfg``).
        Without a friction law (``"equivalent"``, ``"off"``) the loop is linear and the phase
        does not change the mean power: only the first of ``reversal_fractions`` is run.
    """
    if friction not in FRICTION_MODES:
        raise ValueError(f"unknown friction mode {friction!r}; known: {', '.join(FRICTION_MODES)}")
    V = float(velocity_amplitude)
    if not (np.isfinite(V) and V > 0):
        raise ValueError("velocity amplitude must be finite and > 0 rad/s")
    B = np.atleast_1d(np.asarray(B, dtype=float))
    K = np.atleast_1d(np.asarray(K, dtype=float))
    B, K = np.broadcast_arrays(B, K)
    law = FrictionLaw.coulomb(cfg) if law is None else law
    if friction != "coulomb":           # no friction law: the phase does not matter
        law, reversal_fractions = FrictionLaw(0.0), reversal_fractions[:1]
    p, m = _frequency_table(cfg, B, K, V, targeted, farey_order, slowest_ticks, n_slow)
    w = 2.0 * np.pi * p / (m * cfg.control.period)                               # (N, F)
    v_max = np.minimum(V, w * cfg.rig.range_of_motion)
    c = np.asarray(amplitude_fractions, dtype=float)
    f = np.asarray(reversal_fractions, dtype=float)
    # worlds (pair, frequency, reversal, amplitude)
    shape = (B.size, w.shape[1], f.size, c.size)
    i, j, k, n = np.indices(shape, sparse=True)
    v = v_max[i, j] * c[n]
    phase = reversal_phase(m[i, j], f[k], np.arctan(w[i, j] * law.lead_s))
    damping = cfg.rig.damping
    if friction == "equivalent":
        damping = cfg.rig.damping + coulomb_equivalent_damping(cfg.rig.coulomb_friction, v)
    res = sinusoid_power(cfg, B[i], K[i], v, p[i, j], m[i, j], phase, friction=law,
                         damping=damping)
    power = res.mean_power_w.reshape(shape)
    per_v = (power / np.broadcast_to(v, shape)).reshape(B.size, -1)
    worst = np.argmin(per_v, axis=1)
    i_w, i_f, i_c = np.unravel_index(worst, shape[1:])
    rows = np.arange(B.size)
    w_worst, m_worst = w[rows, i_w], m[rows, i_w]
    return VelocityPassivity(
        B=B.copy(), K=K.copy(), velocity_amplitude=V, friction=friction,
        margin_nm=per_v[rows, worst], w=w_worst, v=v_max[rows, i_w] * c[i_c],
        phase=reversal_phase(m_worst, f[i_f], np.arctan(w_worst * law.lead_s)),
        mean_power_w=power.reshape(B.size, -1)[rows, worst],
        saturated=res.saturated.reshape(B.size, -1).any(axis=1),
        n_sinusoids=int(np.prod(shape[1:])))


#: Largest period [ticks] of the targeted frequencies' fractions ``p/m``: within
#: ``1/(2 m 100)`` of the sampled criterion's worst frequency, 0.03 rad/s or better at 100 Hz.
TARGET_MAX_TICKS: int = 100


def _frequency_table(cfg: Config, B: FloatArray, K: FloatArray, V: float, targeted: bool,
                     farey_order: int, slowest_ticks: int, n_slow: int
                     ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(p, m)`` per pair, shape (N, F): the common grid, and with ``targeted`` the fractions
    nearest the ``sampled`` criterion's worst frequency at the configured damping and at
    ``b + b_eq(V)`` (where the linear loop returns most, without and with friction's
    describing function), so that the grid does not step over a narrow dip."""
    p, m = commensurate_frequencies(cfg, farey_order, slowest_ticks, n_slow)
    p, m = np.tile(p, (B.size, 1)), np.tile(m, (B.size, 1))
    if not targeted:
        return p, m
    grid = sampled_frequencies(cfg)
    extra_b = float(coulomb_equivalent_damping(cfg.rig.coulomb_friction, V)) \
        if cfg.rig.coulomb_friction > 0 else 0.0
    cols = []
    for b in (cfg.rig.damping, cfg.rig.damping + extra_b):
        c = cfg.with_overrides({"rig.damping": b})
        w_star = grid[np.argmin(sampled_impedance(c, B, K, grid).real, axis=-1)]
        x = np.clip(w_star * cfg.control.period / (2 * np.pi), 1.0 / TARGET_MAX_TICKS,
                    0.5 - 1.0 / TARGET_MAX_TICKS)
        fr = [Fraction(float(xi)).limit_denominator(TARGET_MAX_TICKS) for xi in x]
        cols.append([(q.numerator, q.denominator) if 0 < 2 * q.numerator < q.denominator
                     else (1, 3) for q in fr])
    tp = np.array([[pm[0] for pm in col] for col in cols], dtype=np.int64).T
    tm = np.array([[pm[1] for pm in col] for col in cols], dtype=np.int64).T
    return np.concatenate([p, tp], axis=1), np.concatenate([m, tm], axis=1)


def box_share(cfg: Config, velocity_amplitudes: Sequence[float], friction: str = "coulomb",
              n_B: int = 12, n_K: int = 12, **kwargs) -> tuple[FloatArray, list[VelocityPassivity]]:
    """Share of the optimizer's box passive for every sinusoid of speed <= V, per ``V``.

    The box is the log grid :func:`wristsim.passivity.gain_grid` (``n_B`` by ``n_K``); ``kwargs``
    go to :func:`velocity_passivity`. Returns the shares (fractions of the grid, one per ``V``)
    and the verdicts.
    """
    Bg, Kg = np.meshgrid(*gain_grid(cfg, n_B, n_K))
    results = [velocity_passivity(cfg, Bg.ravel(), Kg.ravel(), V, friction, **kwargs)
               for V in velocity_amplitudes]
    return np.array([float(r.passive.mean()) for r in results]), results
