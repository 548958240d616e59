"""What a subject feels of the robot before it moves: the handler's spring and slow damping.

Internal models of a load are learned within a few movements and scaled to the load felt
(springs and viscous fields alike: Shadmehr and Mussa-Ivaldi 1994 [1]_; Wolpert and Kawato
1998 [2]_). The subject holds the handler before the movement and feels it; its feedforward
(eq. (H3) of :mod:`wristsim.sim.human`, 3c.) then expects

``k_exp = (1 - rho_k) k_session + rho_k s(K_y)``,                                   (H5)

``b_exp = rho_b Re Z(j w_s)``,                                                      (H6)

with ``s`` the robot's static stiffness at the handler (eq. (A2) of
:mod:`wristsim.sim.adaptation`), ``k_session`` the subject's ``expected_stiffness`` (a
session's adaptation, 0 = naive), ``Re Z`` the real part of the rendered impedance (eq. (Z1) of
:mod:`wristsim.continuous`) at :data:`SLOW_FREQUENCY` (its limit at 0: the damping felt at
slow speeds), and ``rho_k``, ``rho_b`` the subject's ``stiffness_compensation`` and
``damping_compensation`` (0 = the session's expectation alone, no felt damping).

References
----------
.. [1] Shadmehr, R., Mussa-Ivaldi, F. A. (1994). Adaptive representation of dynamics during
   learning of a motor task. J. Neurosci. 14(5), 3208-3224.
.. [2] Wolpert, D. M., Kawato, M. (1998). Multiple paired forward and inverse models for motor
   control. Neural Netw. 11(7-8), 1317-1329.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.continuous import impedance_at
from wristsim.sim.adaptation import rendered_stiffness
from wristsim.sim.subjects import Subjects

__all__ = ["SLOW_FREQUENCY", "felt_impedance"]

#: Frequency at which the felt handler damping of eq. (H6) is taken [rad/s]: slow enough that
#: ``Re Z(j w)`` is its limit at 0 to O(w^2).
SLOW_FREQUENCY: float = 1.0e-3


def felt_impedance(cfg: Config, subjects: Subjects, B: ArrayLike, K: ArrayLike
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The stiffness [Nm/rad] and damping [Nms/rad] each subject's feedforward expects at the
    gains ``B`` [Nms/rad], ``K`` [Nm/rad] (one per subject), eqs. (H5) and (H6)."""
    rho_k = subjects.stiffness_compensation
    k_exp = (1.0 - rho_k) * subjects.expected_stiffness + rho_k * rendered_stiffness(cfg, K)
    b_exp = subjects.damping_compensation * impedance_at(cfg, B, K, SLOW_FREQUENCY).real
    return np.asarray(k_exp, dtype=float), np.asarray(b_exp, dtype=float)
