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

__all__ = ["DURATION_GRID", "VigorPlanner", "effort_per_amplitude", "minimum_jerk_spectrum"]

FloatArray = NDArray[np.float64]

#: Durations on which the cost (V1) is evaluated [s] (log-spaced; refined by a parabola).
DURATION_GRID: FloatArray = np.geomspace(0.1, 8.0, 160)


@lru_cache(maxsize=1)
def minimum_jerk_spectrum(n_nu: int = 2400, nu_max: float = 200.0
                          ) -> tuple[FloatArray, FloatArray]:
    """``(nu, |S'(nu)|^2)`` of the unit minimum-jerk velocity ``30 u^2 (1 - u)^2``, ``u`` in
    [0, 1], at ``nu >= 0`` [rad per movement duration].

    ``S'(nu) = integral_0^1 30 u^2 (1 - u)^2 e^{-j nu u} du``; it decays as ``nu^-3`` (the
    profile's third derivative jumps at the ends), so ``nu_max = 200`` leaves a tail of the
    effort integrand (``~ nu^-2`` for an inertia) below 1 % of the total.
    """
    # from 1e-6: below it the integrand, which tends to (k_total T)^2, adds < 1e-6 of e(T)
    nu = np.geomspace(1e-6, nu_max, n_nu)
    # trapezoid on 4001 points: nu_max du = 0.05 rad per step
    u = np.linspace(0.0, 1.0, 4001)
    profile = 30.0 * u**2 * (1.0 - u) ** 2
    spec = np.trapezoid(profile * np.exp(-1j * np.outer(nu, u)), u, axis=1)
    return nu, np.abs(spec) ** 2


def effort_per_amplitude(T: ArrayLike, felt: Callable[[FloatArray], np.ndarray]) -> FloatArray:
    """``e(T)`` of eq. (V2) [Nm^2 / (rad^2 s)]: the torque-change effort of a minimum-jerk
    movement of unit amplitude [rad] lasting ``T`` [s] through the impedance ``felt(omega)``.

    ``felt`` maps angular frequencies [rad/s] of shape ``(..., n_T, n_nu)`` to the complex
    impedance [Nms/rad]; the result has shape ``(..., n_T)``.
    """
    T = np.asarray(T, dtype=float)
    nu, s2 = minimum_jerk_spectrum()
    omega = nu / T[:, None]
    z2 = np.abs(felt(omega)) ** 2
    # both signs of nu: twice the integral over nu > 0
    return 2.0 * np.trapezoid(nu**2 * z2 * s2, nu, axis=-1) / (2.0 * np.pi * T**3)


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
        Jw, bw, kw, B, K = (np.asarray(a, dtype=float)[:, None, None] for a in np.broadcast_arrays(
            hand_inertia, wrist_damping, wrist_stiffness, B, K))
        T = DURATION_GRID

        def felt(b_y: FloatArray, k_y: FloatArray) -> Callable[[FloatArray], np.ndarray]:
            def z(omega: FloatArray) -> np.ndarray:
                s = 1j * omega
                return Jw * s + bw + kw / s + impedance_at(cfg, b_y, k_y, omega)
            return z

        #: ``e(T)`` per world on :data:`DURATION_GRID`, at the world's gains, shape (N, n_T)
        self.effort = effort_per_amplitude(T, felt(B, K))
        bench = effort_per_amplitude(T, felt(np.full_like(B, cfg.optim.fixed_B),
                                             np.full_like(K, cfg.optim.fixed_K)))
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
