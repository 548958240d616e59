"""Constants of the human motor model that every subject shares (:class:`HumanOptions`),
for :mod:`wristsim.sim.human`."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DURATION_EXPONENT", "HumanOptions"]

#: ``p`` of eq. (H2), the default :attr:`HumanOptions.duration_exponent` [-].
DURATION_EXPONENT: float = 0.5


@dataclass(frozen=True)
class HumanOptions:
    """Constants of the human motor model shared by all subjects.

    Attributes
    ----------
    duration_exponent : float
        ``p`` of eq. (H2), ``T(A) = T_move (A / A_ref)^p`` [-]. 0.5 approximates Fitts-type growth
        of duration with amplitude over the 0.1-2 rad range of this task.
    min_duration : float
        ``T_min`` of eq. (H2), shortest (corrective) submovement [s].
    rest_cocontraction : float
        Fraction of the co-contraction impedance before the first movement and while no
        target is shown [-].
    noise_time_constant : float
        Correlation time of the motor noise [s] (muscle force fluctuations are low-pass, on
        the order of a twitch contraction time).
    load_inertia : float
        Inertia the subject's internal model expects beyond its own hand [kg m^2]; 0 for a
        subject who has not adapted to the robot.
    vigor : bool
        Primary movements take the duration that weighs time against the effort expected
        through the felt impedance (:mod:`wristsim.sim.vigor`, eq. (V1)) instead of eq. (H2);
        needs a :class:`~wristsim.sim.vigor.VigorPlanner` (:meth:`HumanModel.feel`). Off by
        default: on the identified rig it makes the duration grow with ``B_y`` but not with
        ``K_y``, where the logged subjects' grew with ``K_y`` (docs/simulator.md).
    time_cost_exponent : float
        ``nu`` of eq. (V1), the curvature of the cost of time [-].
    band : float
        The task's band half-width [rad] (``task.tolerance``), for the ``edge_aim`` of 1b.
    """

    duration_exponent: float = DURATION_EXPONENT
    min_duration: float = 0.15
    rest_cocontraction: float = 0.25
    noise_time_constant: float = 0.04
    load_inertia: float = 0.0
    vigor: bool = False
    time_cost_exponent: float = 3.0
    band: float = 0.0
