"""The one per-tick loop of the project and the two protocols it joins.

At controller tick ``k`` (period ``T = 1/control.rate_hz``) the plant is sensed (encoder
angle [rad], torque sample [Nm]), the one controller
(:class:`wristsim.control.AdmittanceController`) turns both into a motor-side torque [Nm],
and the plant holds that torque for one period (zero-order hold). The simulator's plants
(:mod:`wristsim.sim.movements`, :mod:`wristsim.sim.probe`) and the hardware loop (``hardware``)
run on :func:`closed_loop`. This module imports neither MuJoCo nor anything else heavy: a rig host
needs no simulator to run it (:mod:`wristsim.sim.engine` re-exports it beside the MuJoCo batch).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["Controller", "Plant", "closed_loop"]

FloatArray = NDArray[np.float64]


class Controller(Protocol):
    """Anything with the controller's tick: encoder angle and torque sample in, torque out."""

    def step(self, theta: FloatArray, tau: FloatArray) -> FloatArray: ...


class Plant(Protocol):
    """What :func:`closed_loop` drives: sensed at each tick, then actuated for one period."""

    def sense(self, k: int) -> tuple[FloatArray, FloatArray]:
        """Encoder angle [rad] and torque sample [Nm] at tick ``k`` (time ``k T``)."""
        ...

    def actuate(self, k: int, torque: FloatArray) -> bool:
        """Hold the motor-side torque [Nm] over ``[kT, (k+1)T)``; False when finished."""
        ...


def closed_loop(plant: Plant, controller: Controller, n_ticks: int) -> int:
    """Run the sampled loop for at most ``n_ticks`` ticks; return the ticks run.

    At tick ``k``: ``theta, tau = plant.sense(k)``; ``u = controller.step(theta, tau)``;
    ``plant.actuate(k, u)`` holds ``u`` for one period (zero-order hold, eq. (C4)). The loop
    stops after the first tick whose ``actuate`` returns False (the plant's physics is then not
    advanced past that tick).
    """
    for k in range(n_ticks):
        theta, tau = plant.sense(k)
        if not plant.actuate(k, controller.step(theta, tau)):
            return k + 1
    return n_ticks
