"""Replay a movement log on the rig model: does the identified plant move as the rig did?

No human and no controller: the rig model (``"rig"`` scene of :mod:`wristsim.sim.mjcf`) is driven
with the logged measured current as the motor command (through the drive: ``k_t`` times the
current, clipped at ``rig.current_limit``) and with the logged interaction torque as an
external torque on the handler. The logged torque is the torque the handler transmits to the
motor, so the replay model has no inertia in front of the sensor (``rig.handler_inertia`` is set
to 0 here; the sensor cannot see it). Each row's inputs are held from its time to the next
row's (zero-order hold of the mean of the two samples, second-order accurate for the interval
mean), the physics advanced by whole ``sim.timestep`` steps. At the start of every window
(:data:`WINDOW_S`) the state is re-initialized from the log: the logged angle and the
Savitzky-Golay velocity of the logged angle (:func:`wristsim.riglogs.sysid.smooth_derivatives`).

Metrics: ``velocity_nrmse`` = RMS(replayed - reference velocity) / RMS(reference velocity)
over all rows of all windows, the reference being that smoothed velocity of the logged angle
(the drive's velocity column moves in 0.9 rad/s steps; its figure is reported too as
``velocity_nrmse_drive``), and ``position_rmse`` [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config
from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.sysid import smooth_derivatives
from wristsim.sim.mjcf import build_model
from wristsim.sim.model import WristModel

__all__ = ["WINDOW_S", "ReplayResult", "replay"]

FloatArray = NDArray[np.float64]

#: Length of a replay window [s]: re-initialized from the log at each window's start.
WINDOW_S: float = 1.0


@dataclass(frozen=True)
class ReplayResult:
    """Replayed angle [rad] and velocity [rad/s] per row, the references, and the metrics."""

    t: FloatArray
    q_log: FloatArray
    v_log: FloatArray
    q_sim: FloatArray
    v_sim: FloatArray
    velocity_nrmse: float
    velocity_nrmse_drive: float | None
    position_rmse: float
    n_windows: int

    def as_dict(self) -> dict:
        return {"velocity_nrmse": self.velocity_nrmse,
                "velocity_nrmse_drive": self.velocity_nrmse_drive,
                "position_rmse": self.position_rmse, "n_windows": self.n_windows,
                "n_rows": int(self.t.size)}


def replay(cfg: Config, log: MovementLog, window_s: float = WINDOW_S,
           torque_bias: float = 0.0) -> ReplayResult:
    """Replay ``log`` on the rig model of ``cfg`` (module docstring).

    Parameters
    ----------
    cfg : Config
        Rig parameters (inertia behind the sensor, damping, Coulomb friction, torque constant,
        current limit) and ``sim.timestep``.
    log : MovementLog
        Needs the measured current.
    window_s : float
        Re-initialization interval [s].
    torque_bias : float
        Constant torque [Nm] to subtract from the logged torque (the plant fit's ``bias``,
        eq. (I2) of :mod:`wristsim.riglogs.sysid`: what the sensor reads when nothing pushes).

    Raises
    ------
    ValueError
        The log has no measured current or fewer than two rows.
    """
    if log.current is None or len(log) < 2:
        raise ValueError(f"{log.path or 'log'}: replay needs the measured current and >= 2 rows")
    model = build_model(cfg.with_overrides({"rig.handler_inertia": 0.0}), "rig")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    dt = model.opt.timestep
    v_ref, _, _ = smooth_derivatives(log)
    i_lim = cfg.rig.current_limit
    motor = cfg.rig.torque_constant * np.clip(log.current, -i_lim, i_lim)
    motor_mid = 0.5 * (motor[:-1] + motor[1:])
    tau_mid = 0.5 * (log.tau[:-1] + log.tau[1:]) - torque_bias
    n = len(log)
    q_sim, v_sim = np.empty(n), np.empty(n)
    t0 = -np.inf
    n_windows = 0
    carry = 0.0                      # time owed to the physics, below one step [s]
    for k in range(n):
        if log.t[k] - t0 >= window_s - 1e-9:
            t0 = log.t[k]
            n_windows += 1
            mujoco.mj_resetData(model, data)
            data.qpos[idx.motor_qpos] = log.q[k]
            data.qvel[idx.motor_dof] = v_ref[k]
            mujoco.mj_forward(model, data)
            carry = 0.0
        q_sim[k] = idx.handler_angle(data.qpos)
        v_sim[k] = idx.handler_velocity(data.qvel)
        if k == n - 1:
            break
        idx.set_motor_torque(data.ctrl, motor_mid[k])
        idx.set_handler_torque(data.xfrc_applied, tau_mid[k])
        carry += log.t[k + 1] - log.t[k]
        steps = int(np.floor(carry / dt + 1e-9))
        carry -= steps * dt
        if steps:
            mujoco.mj_step(model, data, nstep=steps)
    rms = float(np.sqrt(np.mean(v_ref**2)))
    nrmse = float(np.sqrt(np.mean((v_sim - v_ref) ** 2))) / rms if rms > 0 else float("nan")
    drive = None
    if log.qvel is not None:
        rms_d = float(np.sqrt(np.mean(log.qvel**2)))
        drive = float(np.sqrt(np.mean((v_sim - log.qvel) ** 2))) / rms_d if rms_d > 0 else None
    return ReplayResult(t=log.t.copy(), q_log=log.q.copy(), v_log=v_ref, q_sim=q_sim,
                        v_sim=v_sim, velocity_nrmse=nrmse, velocity_nrmse_drive=drive,
                        position_rmse=float(np.sqrt(np.mean((q_sim - log.q) ** 2))),
                        n_windows=n_windows)
