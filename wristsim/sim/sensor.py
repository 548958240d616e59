"""The simulated encoder and torque sensor: what the controller's inputs look like on the rig.

Simulator only: on the rig the hardware provides these effects. The simulator's plants
(:mod:`wristsim.sim.movements`, :mod:`wristsim.sim.probe`) pass the true handler angle and
flange torque through :class:`SensorModel` before the controller sees them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.noise import WorldNoise

__all__ = ["SensorModel"]

FloatArray = NDArray[np.float64]


@dataclass
class SensorModel:
    """What the controller's inputs look like on the rig: encoder and torque-sensor effects.

    Used by the simulator only (on the rig the hardware provides them). The encoder
    quantizes the motor angle to ``rig.encoder_counts_per_rev`` counts per motor revolution
    (``rig.encoder_step`` = ``2 pi / (cpr k_r)`` rad at the handler); the torque sample gets
    white noise of ``sensor.noise_std`` [Nm] from the injected generator (or per-world
    :class:`~wristsim.noise.WorldNoise`) and is quantized to ``sensor.resolution`` [Nm].
    """

    cfg: Config
    rng: np.random.Generator | WorldNoise | None

    def __post_init__(self) -> None:
        self.angle_step = self.cfg.rig.encoder_step          # [rad], 0: ideal encoder

    def measure(self, q: ArrayLike, tau: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Encoder angle [rad] and torque sample [Nm] from the true angle and flange torque."""
        q = np.asarray(q, dtype=float)
        tau = np.asarray(tau, dtype=float)
        theta = np.round(q / self.angle_step) * self.angle_step if self.angle_step else q
        s = self.cfg.sensor
        if s.noise_std > 0.0:
            tau = tau + s.noise_std * self.rng.standard_normal(tau.shape)
        if s.resolution > 0.0:
            tau = np.round(tau / s.resolution) * s.resolution
        return theta, tau
