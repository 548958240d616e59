"""Synthetic movement logs: the simulator writes what the rig would log, with known parameters.

The tests of the log reader, the identification and the calibration use these instead of the
rig's own logs (which the project does not ship). One log per simulated world, in the fields of
:class:`wristsim.riglogs.format.MovementLog`:

- ``q``: the encoder angle the controller saw (the true angle quantized by
  :class:`wristsim.sim.sensor.SensorModel`, as the rig logs its encoder);
- ``qvel``: its backward difference over the period, the velocity the controller's D term
  used (``control.derivative_on = "measurement"``);
- ``tau``: the torque sample the controller saw (with the sensor model's noise);
- ``current``: the motor current that acted during the period (the command ``d`` periods old,
  clipped by the drive; the simulated drive is ideal, so measured = commanded);
- ``period``: the controller period; ``t``: tick times from 0.

The log ends at the tick where the movement ended.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, MovementLog
from wristsim.sim.sensor import SensorModel
from wristsim.sim.subjects import Subjects

__all__ = ["simulate_logs"]


def simulate_logs(cfg: Config, B: ArrayLike, K: ArrayLike, subjects: Subjects,
                  rng: np.random.Generator | Sequence[SeedLike],
                  metadata: Mapping[str, str] | None = None) -> list[MovementLog]:
    """Simulate one movement per world and return what the rig would have logged.

    Parameters
    ----------
    cfg : Config
    B, K : array_like
        Admittance damping [Nms/rad] and stiffness [Nm/rad] per world (SI).
    subjects : Subjects
    rng : Generator or sequence of seeds
        As for :func:`wristsim.sim.movements.run_movements`.
    metadata : mapping, optional
        Extra metadata for every log (e.g. ``subject``, ``mode``); the project format's
        required keys get defaults (``source = "sim"``).

    Returns
    -------
    list of MovementLog
        ``K_rig``/``B_rig`` are the SI gains over :data:`wristsim.riglogs.format.RIG_GAIN_PERIOD_S`.
    """
    from wristsim.sim.movements import run_movements

    result = run_movements(cfg, B, K, subjects, rng, record=True)
    tr = result.trace
    quantize = SensorModel(cfg.with_overrides({"sensor.noise_std": 0.0,
                                               "sensor.resolution": 0.0}), None)
    T = cfg.control.period
    scale = cfg.rig.gear_ratio * cfg.rig.torque_constant
    out = []
    for w in range(result.B.size):
        n = int(tr.active[w].sum())
        n = max(n, 2)
        theta = quantize.measure(tr.q[w, :n], np.zeros(n))[0]
        qvel = np.diff(theta, prepend=theta[0]) / T
        current = tr.tau_motor[w, :n] / scale
        meta = {"B_y [Nms/rad]": repr(float(result.B[w])),
                "K_y [Nm/rad]": repr(float(result.K[w])), "rate_hz": repr(cfg.control.rate_hz),
                "mode": "fixed", "generation": "0", "individual": str(w), "subject": "sim",
                "criterion": cfg.passivity.criterion, "passive": "true", "stopped_by": "",
                "source": "sim", "reason": str(result.metrics.reason[w])}
        meta.update(metadata or {})
        out.append(MovementLog(
            t=tr.t[:n].copy(), q=theta, qvel=qvel, tau=tr.tau_meas[w, :n].copy(),
            current=current, current_cmd=current.copy(), period=np.full(n, T),
            flags=np.zeros(n, dtype=np.int64), metadata=meta,
            K_rig=float(result.K[w]) / RIG_GAIN_PERIOD_S,
            B_rig=float(result.B[w]) / RIG_GAIN_PERIOD_S, K_y=float(result.K[w]),
            B_y=float(result.B[w]), path="", fmt="wristsim", n_burst=0))
    return out
