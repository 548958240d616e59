"""A tick's motor command of the human model and the muscle torque it makes, eq. (H3) of
:mod:`wristsim.sim.human`: the part held over the tick and the impedance that acts on the
current state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MuscleCommand"]


@dataclass(frozen=True)
class MuscleCommand:
    """A tick's motor command of N subjects, held until the next tick (eq. (H3)).

    Every attribute has shape ``(n,)``; the torque it makes depends on the current wrist
    angle and velocity (:meth:`torque`).

    Attributes
    ----------
    feedforward : ndarray
        The plan's active torque with its noise [Nm],
        ``tau_ff = (1 + c n) [(J_hand + J_load) xdd + (k_w + k_exp) x + b_w xd]``.
    activation : ndarray
        Co-contraction level ``a = g (1 + c n)`` [-] (``g`` = 1 or ``rest_cocontraction``).
    equilibrium, equilibrium_velocity : ndarray
        The planned equilibrium ``x`` [rad] and its velocity ``xd`` [rad/s] at the tick.
    stiffness, damping : ndarray
        The subjects' co-contraction ``K_c`` [Nm/rad] and ``B_c`` [Nms/rad] at full level.
    max_torque : ndarray
        The subjects' saturation ``tau_max`` [Nm].
    """

    feedforward: np.ndarray
    activation: np.ndarray
    equilibrium: np.ndarray
    equilibrium_velocity: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    max_torque: np.ndarray

    @property
    def drive(self) -> np.ndarray:
        """``tau_ff + a (K_c x + B_c xd)`` [Nm]: the torque at ``q = qd = 0`` before the
        saturation, the part of eq. (H3) that does not depend on the state (MuJoCo's
        ``muscle`` actuator control; the ``cocontraction`` actuator adds
        ``-a (K_c q + B_c qd)``)."""
        return self.feedforward + self.activation * (
            self.stiffness * self.equilibrium + self.damping * self.equilibrium_velocity)

    def torque(self, q: np.ndarray | float, qd: np.ndarray | float) -> np.ndarray:
        """Net muscle torque on the hand at wrist angle ``q`` [rad] and velocity ``qd``
        [rad/s], eq. (H3): ``sat(tau_max, tau_ff + a [K_c (x - q) + B_c (xd - qd)])`` [Nm].

        A plant evaluates it at each integration step (MuJoCo's actuators do, each step).
        """
        tau = self.feedforward + self.activation * (
            self.stiffness * (self.equilibrium - q)
            + self.damping * (self.equilibrium_velocity - qd))
        return np.clip(tau, -self.max_torque, self.max_torque)
