"""Stepping at the controller rate: the one per-tick loop and the MuJoCo batch it drives.

Every closed loop of the project has the same shape. At controller tick ``k`` (period
``T = 1/control.rate_hz``) the plant is sensed (encoder angle [rad], torque sample [Nm]), the
one controller (:class:`wristsim.control.AdmittanceController`) turns both into a motor-side
torque [Nm], and the plant holds that torque for one period (zero-order hold) while its
physics advances. :func:`closed_loop` (defined in :mod:`wristsim.tick`, which imports no
MuJoCo, so that a rig host runs it without the simulator; re-exported here) is that loop;
the simulated movements (:class:`wristsim.sim.movements.MovementPlant`), the imposed-motion energy
probe (:mod:`wristsim.sim.probe`) and the hardware loop are its plants.

:class:`SceneBatch` is the MuJoCo side shared by the simulator's plants: N worlds of one
compiled scene in a :class:`mujoco.batch.Batch`, with named views and the two ways of
advancing one period (all inputs held, or per-substep inputs through ``rollout``).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import batch as mjbatch
from numpy.typing import NDArray

from wristsim.config import Config, ConfigError
from wristsim.sim.mjcf import build_model
from wristsim.sim.model import WristModel, set_subject_parameters
from wristsim.sim.subjects import Subjects
from wristsim.tick import Controller, Plant, closed_loop

__all__ = ["Controller", "Plant", "SceneBatch", "closed_loop", "substeps_per_tick"]

FloatArray = NDArray[np.float64]


def substeps_per_tick(cfg: Config) -> int:
    """Physics steps per controller period; the period must be a whole number of steps."""
    ratio = cfg.control.period / cfg.sim.timestep
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * ratio:
        raise ConfigError(f"control period {cfg.control.period:g} s is not a whole number of "
                          f"sim.timestep = {cfg.sim.timestep:g} s")
    return n


class SceneBatch:
    """N worlds of one scene (``"scene"``, ``"rig"`` or ``"probe"``) in a MuJoCo batch.

    Parameters
    ----------
    cfg : Config
    scene : str
        Which model :func:`wristsim.sim.mjcf.build_model` compiles.
    n : int
        Number of worlds.
    subjects : Subjects, optional
        One subject per world (scene ``"scene"``): written into each world's parameters, and
        the worlds start at the ``home`` keyframe.
    nthread : int
        Threads of the batch (results do not depend on it).

    Attributes
    ----------
    model : mujoco.MjModel
    idx : WristModel
        Named ids and accessors of ``model``.
    batch : mujoco.batch.Batch
    n, n_sub : int
        Worlds, and physics steps per controller period.
    qpos, qvel, ctrl, sensordata : ndarray
        Live views of the batch, shape ``(n, ...)``.
    """

    def __init__(self, cfg: Config, scene: str, n: int, subjects: Subjects | None = None,
                 nthread: int = 1) -> None:
        if n < 1:
            raise ValueError(f"a batch needs at least one world, got {n}")
        self.n_sub = substeps_per_tick(cfg)
        self.model = build_model(cfg, scene)
        self.idx = WristModel(self.model)
        self.n = n
        self.batch = mjbatch.Batch(self.model, n, nthread)
        if subjects is not None:
            if len(subjects) != n:
                raise ValueError(f"{len(subjects)} subjects for {n} worlds")
            set_subject_parameters(self.batch, subjects)
        home = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        if home >= 0:
            self.batch.reset(keyframe=home)
        else:
            self.batch.reset()
        self.qpos, self.qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self.ctrl, self.sensordata = self.batch.bind("ctrl"), self.batch.bind("sensordata")

    def bind(self, name: str) -> np.ndarray:
        """A live ``(n, ...)`` view of one MjData field (``"mocap_quat"``, ``"xfrc_applied"``)."""
        return self.batch.bind(name)

    def hold(self, ids: NDArray[np.int64] | Sequence[int]) -> None:
        """Advance worlds ``ids`` one controller period with ``ctrl`` held (zero-order hold).

        The batch steps with ``stage=mjSTAGE_ACC``: afterwards the acceleration-dependent
        torque sensor is current and still sees the command held over the last period, as the
        rig's sensor does when it is sampled at the next tick.
        """
        self.batch.step(ids=np.asarray(ids), nstep=self.n_sub,
                        stage=mujoco.mjtStage.mjSTAGE_ACC.value)

    def rollout(self, ids: NDArray[np.int64], control: np.ndarray, control_spec: int,
                record: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Advance worlds ``ids`` one period with per-substep inputs ``control`` (n_ids, n_sub, .).

        Columns of ``control`` follow ``control_spec`` (``mj_getState`` layout; find them with
        :meth:`WristModel.state_column`). Returns the recorded fields, shape (n_ids, n_sub, .).
        """
        return self.batch.rollout(self.n_sub, control=control, control_spec=control_spec,
                                  record=record, ids=ids)

    def warning_counts(self) -> NDArray[np.int64]:
        """Per world, the number of MuJoCo warnings raised so far (all kinds)."""
        return self.idx.warning_counts(self.batch.warning)
