"""Vigor: a subject who chooses a movement's duration by weighing time against effort.

Switchable part of the human model (:class:`wristsim.sim.human.HumanOptions` ``vigor``): the
duration of a primary movement of amplitude ``A`` is the one that minimizes, eq. (V1),

``J(T) = lambda T^nu + A^2 e(T)``

a cost of time that grows as ``T^nu`` (Shadmehr, Huang & Ahmed 2016; Berret & Jean 2016: the
value of time sets movement vigor) plus the effort the subject expects for a minimum-jerk
movement through the impedance it feels, ``Z_f(s) = J_hand s + b_w + k_w / s + Z_r(s)``: its
own hand and passive wrist and the robot's port impedance ``Z_r`` (eq. (Z1) of
:mod:`wristsim.continuous`, the identified rig at the movement's gains ``B_y, K_y``; the
subject is assumed to feel the gains before it moves, as it holds the handle). The effort is
the torque-change cost of Uno, Kawato & Suzuki (1989), ``integral (d tau / dt)^2 dt``, which by
Parseval is, eq. (V2),

``A^2 e(T) = (A^2 / (2 pi T^3)) integral nu^2 |Z_f(j nu / T)|^2 |S'(nu)|^2 d nu``

with ``S'`` the Fourier transform of the unit minimum-jerk velocity profile
``30 u^2 (1 - u)^2`` on ``[0, 1]``. A squared-torque cost would make a stiffer load favour a
*shorter* movement (``integral (K q)^2 dt`` grows with ``T``); the torque-change cost makes
every element of the felt impedance favour a longer one.

The time weight ``lambda`` is set per subject so that at the benchmark gains
(``optim.fixed_B``, ``optim.fixed_K``) and the reference amplitude the chosen duration is the
subject's calibrated ``movement_duration`` (the benchmark calibration is kept): only ``nu``,
the curvature of the cost of time, is a free parameter of the mechanism.

What it predicts on the identified rig (``tests/test_vigor.py``, docs/simulator.md): at the
frequencies of a movement (3-10 rad/s) the robot's port impedance is set by ``B_y`` and by the
position loop in series; ``K_y`` moves ``|Z_r|`` by a few per cent, so the chosen duration
grows with ``B_y`` and hardly with ``K_y``.

References
----------
Shadmehr, R., Huang, H. J., Ahmed, A. A. (2016). A representation of effort in
decision-making and motor control. Curr. Biol. 26, 1929-1934.
Berret, B., Jean, F. (2016). Why don't we move slower? The value of time in the neural control
of action. J. Neurosci. 36, 1056-1070.
Uno, Y., Kawato, M., Suzuki, R. (1989). Formation and control of optimal trajectory in human
multijoint arm movement: minimum torque-change model. Biol. Cybern. 61, 89-101.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.continuous import impedance_at

__all__ = ["DURATION_GRID", "OMEGA_GRID", "VigorPlanner", "effort_per_amplitude",
           "minimum_jerk_spectrum"]

FloatArray = NDArray[np.float64]

#: Durations on which the cost (V1) is evaluated [s] (log-spaced; refined by a parabola).
DURATION_GRID: FloatArray = np.geomspace(0.1, 8.0, 160)


#: Angular frequencies of the effort integral (V2) [rad/s], log-spaced: from far below the
#: slowest movement's band (the integrand tends to ``(k_total)^2``, so the cut below adds
#: < 1e-6 of it) to far above the fastest one's (``|S'|^2 ~ nu^-6``).
OMEGA_GRID: FloatArray = np.geomspace(1e-6, 3e3, 4000)


def minimum_jerk_spectrum(nu: ArrayLike) -> np.ndarray:
    """``S'(nu) = integral_0^1 30 u^2 (1 - u)^2 e^{-j nu u} du``, the Fourier transform of the
    unit minimum-jerk velocity profile, complex, at ``nu >= 0`` [rad per movement duration].

    Closed form by repeated integration by parts, ``[-e^{-j nu u} sum_k p^(k)(u) /
    (j nu)^(k+1)]_0^1`` with ``p = 30 u^2 - 60 u^3 + 30 u^4``, for ``nu >= 0.5`` (it loses at
    most ``log10(720 / nu^5)`` < 5 of 16 digits there); below, the Taylor series of the moments
    ``m_k = integral u^k p du = 60 (k + 2)! / (k + 5)!`` to 16 terms (the next is below
    ``0.5^16 / 16!``). It decays as ``nu^-3``: ``p''`` is 60 at both ends.
    """
    nu = np.asarray(nu, dtype=float)
    out = np.empty(nu.shape, dtype=complex)
    big = nu >= 0.5
    s = 1j * nu[big]
    def antider(u: float) -> np.ndarray:
        p = (30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3,
             60 - 360 * u + 360 * u**2, -360 + 720 * u, 720.0)
        return -np.exp(-s * u) * sum(pk / s ** (k + 1) for k, pk in enumerate(p))
    out[big] = antider(1.0) - antider(0.0)
    small = nu[~big]
    term = np.ones_like(small, dtype=complex)
    acc = np.zeros_like(small, dtype=complex)
    fact = 1.0                                      # (k + 2)! / (k + 5)! as k grows
    for k in range(16):
        fact = 2.0 / 120.0 if k == 0 else fact * (k + 2) / (k + 5)
        acc += term * 60.0 * fact
        term = term * (-1j * small) / (k + 1)
    out[~big] = acc
    return out


@lru_cache(maxsize=4)
def _kernel(durations: tuple[float, ...]) -> FloatArray:
    """``|S'(omega T)|^2 d omega / pi`` on :data:`OMEGA_GRID` (trapezoid weights) for each
    duration ``T``, shape ``(n_T, n_omega)``: the world-independent half of eq. (V2)."""
    T = np.asarray(durations)[:, None]
    w = OMEGA_GRID
    weights = np.gradient(w)              # the trapezoid's weights on a non-uniform grid
    weights[0], weights[-1] = 0.5 * (w[1] - w[0]), 0.5 * (w[-1] - w[-2])
    return np.abs(minimum_jerk_spectrum(w * T)) ** 2 * weights / np.pi


def effort_per_amplitude(T: ArrayLike, felt: Callable[[FloatArray], np.ndarray]) -> FloatArray:
    """``e(T)`` of eq. (V2) [Nm^2 / (rad^2 s)]: the torque-change effort of a minimum-jerk
    movement of unit amplitude [rad] lasting ``T`` [s] through the impedance ``felt(omega)``,
    ``(1 / pi) integral_0^inf omega^2 |Z(j omega)|^2 |S'(omega T)|^2 d omega``.

    ``felt`` maps :data:`OMEGA_GRID` [rad/s], shape ``(n_omega,)``, to the complex impedance
    [Nms/rad] of ``m`` worlds, shape ``(m, n_omega)`` (or ``(n_omega,)`` for one); the result
    has shape ``(m, n_T)`` (or ``(n_T,)``).
    """
    T = np.atleast_1d(np.asarray(T, dtype=float))
    z = np.asarray(felt(OMEGA_GRID))
    integrand = OMEGA_GRID**2 * np.abs(z) ** 2
    return integrand @ _kernel(tuple(T)).T


class VigorPlanner:
    """Chosen durations of N subjects, eq. (V1), each with its felt impedance.

    Parameters
    ----------
    cfg : Config
        The rig and controller whose port impedance the subjects feel, and the benchmark gains
        ``optim.fixed_B, optim.fixed_K`` at which ``lambda`` is calibrated.
    B, K : array_like, shape (N,)
        The gains of each world's movement [Nms/rad], [Nm/rad].
    hand_inertia, wrist_damping, wrist_stiffness, movement_duration : array_like, shape (N,)
        The subjects' ``J_hand`` [kg m^2], ``b_w`` [Nms/rad], ``k_w`` [Nm/rad] and calibrated
        duration at the reference amplitude [s].
    reference_amplitude : float
        ``A_ref`` [rad] of ``movement_duration``.
    time_cost_exponent : float
        ``nu`` of eq. (V1) [-], > 0.
    """

    def __init__(self, cfg: Config, B: ArrayLike, K: ArrayLike, hand_inertia: ArrayLike,
                 wrist_damping: ArrayLike, wrist_stiffness: ArrayLike,
                 movement_duration: ArrayLike, reference_amplitude: float,
                 time_cost_exponent: float) -> None:
        if not time_cost_exponent > 0:
            raise ValueError(f"time_cost_exponent must be > 0, got {time_cost_exponent}")
        self.nu = float(time_cost_exponent)
        Jw, bw, kw, B, K = (np.asarray(a, dtype=float)[:, None] for a in np.broadcast_arrays(
            hand_inertia, wrist_damping, wrist_stiffness, B, K))
        T = DURATION_GRID

        def felt(b_y: FloatArray, k_y: FloatArray, j_h: FloatArray, b_h: FloatArray,
                 k_h: FloatArray) -> Callable[[FloatArray], np.ndarray]:
            def z(omega: FloatArray) -> np.ndarray:
                s = 1j * omega
                return j_h * s + b_h + k_h / s + impedance_at(cfg, b_y, k_y, omega)
            return z

        #: ``e(T)`` per world on :data:`DURATION_GRID` at the world's gains, (N, n_T)
        self.effort = effort_per_amplitude(T, felt(B, K, Jw, bw, kw))
        bench = effort_per_amplitude(T, felt(np.full_like(B, cfg.optim.fixed_B),
                                             np.full_like(K, cfg.optim.fixed_K), Jw, bw, kw))
        T_ref = np.asarray(movement_duration, dtype=float)
        # dJ/dT = 0 at T_ref for A_ref: lambda nu T^(nu-1) = -A_ref^2 e'(T_ref), e' on log T
        logT = np.log(T)
        de = np.array([np.interp(np.log(tr), logT, np.gradient(row, logT))
                       for tr, row in zip(T_ref, bench, strict=True)]) / T_ref
        if np.any(de >= 0):
            raise ValueError("the effort does not fall with the duration at movement_duration")
        self.time_weight = -reference_amplitude**2 * de / (self.nu * T_ref ** (self.nu - 1.0))

    def duration(self, amplitude: ArrayLike, sel: ArrayLike) -> FloatArray:
        """The chosen duration [s] of a movement of ``amplitude`` [rad] by worlds ``sel``,
        eq. (V1): the grid minimum of ``J(T)``, refined by the parabola through its
        neighbours in ``log T``."""
        sel = np.asarray(sel)
        A2 = np.asarray(amplitude, dtype=float) ** 2
        T = DURATION_GRID
        cost = (self.time_weight[sel, None] * T**self.nu
                + A2[:, None] * self.effort[sel])
        i = np.clip(np.argmin(cost, axis=1), 1, T.size - 2)
        rows = np.arange(sel.size)
        c0, c1, c2 = cost[rows, i - 1], cost[rows, i], cost[rows, i + 1]
        h = np.log(T[1] / T[0])
        curv = c0 - 2 * c1 + c2
        shift = np.where(curv > 0, 0.5 * (c0 - c2) / np.where(curv > 0, curv, 1.0), 0.0)
        return np.exp(np.log(T[i]) + np.clip(shift, -1, 1) * h)
