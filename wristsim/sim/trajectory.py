"""The minimum-jerk plan of the human model's virtual trajectory, eq. (H1) of
:mod:`wristsim.sim.human` (Flash & Hogan 1985), from any start state to an endpoint at rest."""

from __future__ import annotations

import numpy as np

__all__ = ["minimum_jerk"]


def minimum_jerk(t: np.ndarray, t0: np.ndarray, duration: np.ndarray, x0: np.ndarray,
                 v0: np.ndarray, a0: np.ndarray, x_end: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of the minimum-jerk plan, eq. (H1) of the module.

    Parameters
    ----------
    t, t0, duration : ndarray
        Time, plan start and plan duration [s]; broadcast together. Before ``t0`` the plan is
        evaluated at ``t0``; after ``t0 + duration`` it rests at ``x_end``.
    x0, v0, a0 : ndarray
        Start position [rad], velocity [rad/s] and acceleration [rad/s^2].
    x_end : ndarray
        End position [rad] (reached at rest: zero velocity and acceleration).

    Returns
    -------
    x, xd, xdd : ndarray
        [rad], [rad/s], [rad/s^2].
    """
    T = np.asarray(duration, dtype=float)
    s = np.clip((np.asarray(t, dtype=float) - t0) / T, 0.0, 1.0)
    D = x_end - x0
    V = v0 * T
    A = a0 * T * T
    c3 = 10.0 * D - 6.0 * V - 1.5 * A
    c4 = -15.0 * D + 8.0 * V + 1.5 * A
    c5 = 6.0 * D - 3.0 * V - 0.5 * A
    x = x0 + s * (V + s * (0.5 * A + s * (c3 + s * (c4 + s * c5))))
    xd = (V + s * (A + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / T
    xdd = (A + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / (T * T)
    done = s >= 1.0
    x = np.where(done, x_end, x)
    xd = np.where(done, 0.0, xd)
    xdd = np.where(done, 0.0, xdd)
    return x, xd, xdd
