"""The batched simulator: N movements in lock-step, one world per (subject, gains) pair.

Each world is the ``scene`` model (rig + subject, :mod:`wristsim.model`) in a
:class:`mujoco.batch.Batch`. Every controller tick (period ``T = 1/control.rate_hz``):

1. read the handler angle, velocity and the flange torque at the current state (the batch
   steps with ``stage=mjSTAGE_ACC``, so the acceleration-dependent torque sensor is current
   and still sees the command held over the last period, as the rig's sensor does);
2. pass them through the sensor model (:class:`wristsim.control.SensorModel`: encoder
   quantization, torque noise) to the one controller
   (:class:`wristsim.control.AdmittanceController`) and to the task
   (:class:`wristsim.task.Task`);
3. evaluate the human motor model (:class:`wristsim.human.HumanModel`) on the wrist angle;
4. write both torques to ``ctrl`` and step the physics ``T / sim.timestep`` times (zero-order
   hold in between). Finished worlds are no longer stepped.

N = 1 runs the same code.

Time step
---------
``sim.timestep`` defaults to 0.5 ms: halving it changes ``tau_rms`` and ``T_total`` of the
default population by well under 1 % (``tests/test_sim.py::test_timestep_convergence``
checks it on every run). The stiffest element is the grip coupling (up to ~100 Nm/rad on a
hand of ~3e-3 kg m^2, ~30 Hz), integrated by MuJoCo's semi-implicit Euler with implicit
joint damping.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mjbatch
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config, ConfigError
from wristsim.control import AdmittanceController, SensorModel
from wristsim.human import HumanModel, HumanOptions
from wristsim.model import WristModel, build_model, set_subject_parameters
from wristsim.noise import SeedLike, world_streams
from wristsim.subjects import Subjects
from wristsim.task import MovementMetrics, Task

__all__ = ["Trace", "TrialResult", "run_movements", "substeps_per_tick"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Trace:
    """Per-tick signals of every world, shape ``(N, n_ticks)`` (``t``: ``(n_ticks,)``).

    Attributes
    ----------
    t : time [s]
    q, qdot : handler angle [rad] and velocity [rad/s]
    target : current target [rad]
    tau_meas : measured flange torque, the controller's input [Nm]
    tau_motor : motor torque at the handler, ``k_r`` times the held command [Nm]
    tau_human : net wrist muscle torque [Nm]
    energy : passivity observer, energy into the robot through the flange [J]
    active : whether the movement was still running at this tick
    """

    t: FloatArray
    q: FloatArray
    qdot: FloatArray
    target: FloatArray
    tau_meas: FloatArray
    tau_motor: FloatArray
    tau_human: FloatArray
    energy: FloatArray
    active: NDArray[np.bool_]


@dataclass(frozen=True)
class TrialResult:
    """Metrics (and optionally traces) of N simulated movements.

    ``mujoco_warnings`` counts, per world, the warnings MuJoCo raised (all kinds); a
    non-zero count means the physics of that world is not to be trusted.
    """

    B: FloatArray
    K: FloatArray
    metrics: MovementMetrics
    trace: Trace | None
    mujoco_warnings: NDArray[np.int64]


def substeps_per_tick(cfg: Config) -> int:
    """Physics steps per controller period; the period must be a whole number of steps."""
    ratio = cfg.control.period / cfg.sim.timestep
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * ratio:
        raise ConfigError(f"control period {cfg.control.period:g} s is not a whole number of "
                          f"sim.timestep = {cfg.sim.timestep:g} s")
    return n


def run_movements(cfg: Config, B: ArrayLike, K: ArrayLike, subjects: Subjects,
                  rng: np.random.Generator | Sequence[SeedLike], *, record: bool = True,
                  nthread: int = 1,
                  human_options: HumanOptions | None = None) -> TrialResult:
    """Simulate one movement per world (subject ``i`` with gains ``B[i], K[i]``).

    Parameters
    ----------
    cfg : Config
    B, K : array_like, shape (N,) or scalar
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    subjects : Subjects
        N subjects (or 1, broadcast to every world).
    rng : numpy.random.Generator or sequence of seeds
        The only randomness (sensor noise, motor noise), split into independent per-world
        streams (:func:`wristsim.noise.world_streams`): with one seed per world, a world's
        movement does not depend on the batch it runs in. Same seeds, same result.
    record : bool
        Keep the per-tick :class:`Trace`.
    nthread : int
        Threads of the MuJoCo batch (results do not depend on it).
    human_options : HumanOptions, optional

    Returns
    -------
    TrialResult
    """
    B = np.atleast_1d(np.asarray(B, dtype=float))
    K = np.atleast_1d(np.asarray(K, dtype=float))
    n = int(np.broadcast_shapes(B.shape, K.shape, (len(subjects),))[0])
    B, K = np.broadcast_to(B, (n,)).copy(), np.broadcast_to(K, (n,)).copy()
    if len(subjects) == 1 and n > 1:
        subjects = subjects.take(np.zeros(n, dtype=int))
    if len(subjects) != n:
        raise ValueError(f"{len(subjects)} subjects for {n} worlds")
    n_sub = substeps_per_tick(cfg)
    T = cfg.control.period
    kr = cfg.rig.gear_ratio

    model = build_model(cfg, "scene")
    idx = WristModel(model)
    batch = mjbatch.Batch(model, n, nthread)
    set_subject_parameters(batch, subjects)
    home = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    batch.reset(keyframe=home)
    qpos, qvel = batch.bind("qpos"), batch.bind("qvel")
    ctrl, sens = batch.bind("ctrl"), batch.bind("sensordata")

    rng_sensor, rng_human = world_streams(rng, n, 2)
    controller = AdmittanceController(cfg, B, K)
    sensors = SensorModel(cfg, rng_sensor)
    human = HumanModel(subjects, rng_human, human_options)
    task = Task(cfg, n, np.stack([subjects.target_flexion, subjects.target_extension], 1))
    q0 = idx.handler_angle(qpos)
    controller.reset(sensors.measure(q0, np.zeros(n))[0])
    human.reset(idx.wrist_angle(qpos))

    n_ticks = int(np.ceil(cfg.task.timeout / T)) + 1
    if record:
        buf = {k: np.zeros((n, n_ticks)) for k in
               ("q", "qdot", "target", "tau_meas", "tau_motor", "tau_human", "energy")}
        act_buf = np.zeros((n, n_ticks), dtype=bool)
    ids = np.arange(n)
    k = 0
    for k in range(n_ticks):
        t = k * T
        q = idx.handler_angle(qpos)
        qd = idx.handler_velocity(qvel)
        theta, tau_m = sensors.measure(q, idx.interaction_torque(sens))
        task.update(t, q, qd, tau_m)
        active = task.active
        u = controller.step(theta, tau_m)
        h = human(t, idx.wrist_angle(qpos), idx.wrist_velocity(qvel), task.target,
                  task.in_band)
        if record:
            for key, val in (("q", q), ("qdot", qd), ("target", task.target),
                             ("tau_meas", tau_m), ("tau_motor", kr * u), ("tau_human", h),
                             ("energy", task.energy)):
                buf[key][:, k] = val
            act_buf[:, k] = active
        if not active.any():
            break
        idx.set_motor_torque(ctrl, u)
        idx.set_muscle_torque(ctrl, h)
        batch.step(ids=ids[active], nstep=n_sub, stage=mujoco.mjtStage.mjSTAGE_ACC.value)
    trace = None
    if record:
        m = k + 1
        trace = Trace(t=np.arange(m) * T, active=act_buf[:, :m],
                      **{key: val[:, :m] for key, val in buf.items()})
    warnings = np.asarray(batch.warning)[..., 1].sum(axis=-1).astype(np.int64)
    return TrialResult(B=B, K=K, metrics=task.metrics(), trace=trace, mujoco_warnings=warnings)
