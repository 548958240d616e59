"""Motor adaptation across a session: the robot stiffness a subject expects, movement by movement.

A subject who makes movement after movement against the robot learns its spring and
compensates it by feedforward (``expected_stiffness`` in :mod:`wristsim.sim.human`, eq. (H3)). The
learning is the single-state trial-by-trial model of motor adaptation [1]_ [2]_: with ``k_m``
the stiffness the subject expects during movement ``m`` and ``s_m`` the one the robot rendered,

``k_{m+1} = a k_m + b (s_m - k_m)``,   ``k_0`` given (0: a naive subject),        (A1)

``b`` the learning rate and ``a`` the retention (``config.human``). A subject may learn faster
or slower than the configured rate: its ``adaptation_rate_factor`` ``f`` (a population trait,
default 1) makes its rate ``min(a, f b)`` (the configuration keeps ``b <= a``). The rendered
stiffness is the static stiffness at the handler, the admittance spring in series with the inner
position loop (the motor-side torque ``kp e`` for a handler-side error ``e``, seen through the
gear ratio ``k_r``: ``k_r kp``, as in eq. (C3) of :mod:`wristsim.control` and eq. (Z1) of
:mod:`wristsim.continuous`, whose ``lim s Z(s)`` it is):

``s = 1 / (1 / K_y + 1 / (k_r kp))``.                                            (A2)

(With ``control.admittance_form = "paper"``, ``s/(B s + K)``, the admittance renders no static
spring and ``s = k_r kp``.)

The expectation depends only on the gains the subject met before, not on the outcomes, so a
session's expectations are known before its movements run: the optimizer's runs compute them
from the ledger (:meth:`optim.runner.Run.requests`) and a generation still runs as one batch.
This is an option for sensitivity studies (``human.adaptation_rate = 0`` turns it off, for every
subject whatever its factor), not a parameter fitted to anything.

References
----------
.. [1] Thoroughman, K. A., Shadmehr, R. (2000). Learning of action through adaptive
   combination of motor primitives. Nature 407, 742-747.
.. [2] Smith, M. A., Ghazizadeh, A., Shadmehr, R. (2006). Interacting adaptive processes with
   different timescales underlie short-term motor learning. PLoS Biol. 4(6), e179.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config

__all__ = ["expected_stiffness", "rendered_stiffness", "subject_rate"]


def rendered_stiffness(cfg: Config, K: ArrayLike) -> NDArray[np.float64]:
    """Static stiffness of the robot at the handler for admittance stiffness ``K`` [Nm/rad],
    eq. (A2) of the module."""
    inner = cfg.control.kp * cfg.rig.gear_ratio
    K = np.asarray(K, dtype=float)
    if cfg.control.admittance_form == "paper":   # s/(B s + K): no static spring of its own
        return np.full(K.shape, inner)
    return K * inner / (K + inner)


def subject_rate(cfg: Config, rate_factor: float = 1.0) -> float:
    """A subject's learning rate ``min(a, f b)`` [-] of eq. (A1): ``b`` =
    ``human.adaptation_rate`` times its ``adaptation_rate_factor`` ``f``, at most the retention
    ``a`` (so that the expectation never overshoots the rendered stiffness)."""
    if rate_factor < 0.0:
        raise ValueError(f"adaptation_rate_factor = {rate_factor:g}: must be >= 0")
    return min(cfg.human.adaptation_retention, cfg.human.adaptation_rate * float(rate_factor))


def expected_stiffness(cfg: Config, K: ArrayLike, k0: float = 0.0,
                       rate_factor: float = 1.0) -> NDArray[np.float64]:
    """The stiffness the subject expects during each movement of a session [Nm/rad], eq. (A1).

    Parameters
    ----------
    cfg : Config
        ``human.adaptation_rate`` (b), ``human.adaptation_retention`` (a) and the inner loop.
    K : array_like, shape (M,)
        Admittance stiffness of the session's movements, in the order they are made [Nm/rad].
    k0 : float
        Expectation before the first movement [Nm/rad].
    rate_factor : float
        The subject's ``adaptation_rate_factor`` (:func:`subject_rate`).

    Returns
    -------
    ndarray, shape (M,)
        ``k_m`` of every movement (``k_0 = k0``); all ``k0`` when the rate is 0.
    """
    a, b = cfg.human.adaptation_retention, subject_rate(cfg, rate_factor)
    s = rendered_stiffness(cfg, K)
    out = np.empty(s.shape)
    k = float(k0)
    for m, s_m in enumerate(s):
        out[m] = k
        if b > 0.0:
            k = a * k + b * (s_m - k)
    return out
