"""MJCF loading: build the rig, scene and probe models from ``models/wrist_rig`` and the config.

The XML files hold neutral placeholders for every value the validated config owns; the builder
(:func:`build_spec`, :func:`build_model`) sets them through :class:`mujoco.MjSpec` before
compiling, so the numbers exist once, in ``models/params/*.toml``:

=============================  ====================================================  ==========
MJCF attribute                 value                                                 unit
=============================  ====================================================  ==========
option timestep                ``sim.timestep``                                      s
joint ``motor`` damping        ``rig.damping``                                       Nms/rad
joint ``motor`` frictionloss   ``rig.coulomb_friction``                              Nm
joint ``motor`` range          ``+-rig.range_of_motion`` (limited)                   rad
actuator ``motor`` gear        ``rig.gear_ratio``                                    -
actuator ``motor`` armature    ``rig.rotor_inertia`` (MuJoCo adds gear^2 x it)       kg m^2
actuator ``motor`` ctrlrange   ``+-rig.torque_constant * rig.current_limit``         Nm (motor)
body ``handler`` inertia       ``rig.handler_inertia`` (floor                        kg m^2
                               :data:`HANDLER_INERTIA_FLOOR`)
weld solref time constant      :data:`WELD_TIME_CONSTANT_STEPS` x ``sim.timestep``   s
=============================  ====================================================  ==========

Sign conventions (derivation: ``models/wrist_rig/README.md``)
---------------------------------------------------------------
* Angles: ``q`` (the ``motor`` joint) is the handler angle, positive = flexion. The wrist angle
  of the subject (hand relative to forearm) is ``-qpos[wrist]``.
* ``ctrl[motor]`` is the motor-side torque [Nm]; the handler sees ``gear_ratio`` times it.
* ``ctrl[muscle]`` is the net wrist muscle torque on the hand [Nm], positive = flexion (+q);
  the actuator has gear -1 because the ``wrist`` joint measures the forearm relative to the hand.
* ``sensordata[flange_torque z]`` is the torque the shaft applies to the handler (subtree),
  about +z, so ``flange_z = J_h qacc_motor - tau_h`` where ``tau_h`` is the torque the human (or
  any body-level load) applies to the handler. :meth:`WristModel.interaction_torque` returns
  ``-flange_z``: the torque the handler transmits to the motor, positive in +q, which is what
  the admittance controller consumes.

References
----------
.. [1] MuJoCo documentation, XML reference: ``sensor/torque``, ``actuator/motor`` (armature),
   ``equality/weld``; MuJoCo 4.0.1.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from wristsim.config import MODELS_DIR, Config
from wristsim.sim.subjects import Subjects, nominal_subjects

__all__ = [
    "HANDLER_INERTIA_FLOOR",
    "MODEL_DIR",
    "NOMINAL_POPULATION",
    "SCENES",
    "WELD_TIME_CONSTANT_STEPS",
    "ModelError",
    "WristModel",
    "build_model",
    "build_spec",
    "inertia_behind_sensor",
    "set_subject_parameters",
]

MODEL_DIR: Path = MODELS_DIR / "wrist_rig"
#: Scene name -> MJCF file in :data:`MODEL_DIR`.
SCENES: dict[str, str] = {"rig": "wrist_rig.xml", "scene": "scene.xml", "probe": "probe.xml"}
#: Handler inertia used when ``rig.handler_inertia`` is 0 [kg m^2]: MuJoCo needs a positive
#: inertia on a body; 1e-9 is 6e-7 of the reflected rotor inertia, below any effect we measure.
HANDLER_INERTIA_FLOOR: float = 1.0e-9
#: Time constant of the forearm weld and of the probe weld, in time steps (MuJoCo recommends
#: solref time constants of at least 2 time steps for stability).
WELD_TIME_CONSTANT_STEPS: float = 2.0
#: Population whose representative subject the compiled "scene" carries by default.
NOMINAL_POPULATION: str = "healthy"

_MOUNT_PREFIX = "mount:"


class ModelError(RuntimeError):
    """The model files or MuJoCo behave differently from what the builder relies on."""


def _check_scene(scene: str) -> Path:
    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; known scenes: " + ", ".join(SCENES))
    return MODEL_DIR / SCENES[scene]


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        # MjSpec.compile() fails while a Python mjcb_control is installed: say why
        if mujoco.get_mjcb_control() is not None:
            raise ModelError("MjSpec.compile() failed while an mjcb_control callback is "
                             "installed (MuJoCo refuses Python callbacks there); remove it "
                             "with mujoco.set_mjcb_control(None) first") from exc
        raise


def _mount_subject(spec: mujoco.MjSpec) -> None:
    """Move the subject subtree (``hand`` under the world) onto the handler's ``grip_mount``.

    MJCF cannot nest an element into a body of an included file, so ``scene.xml`` declares the
    subject under the world; this attaches a deep copy (with the actuators, equalities and
    keyframes that reference it) at the site, deletes the original and restores the names.
    """
    spec.copy_during_attach = True
    spec.site("grip_mount").attach_body(spec.body("hand"), _MOUNT_PREFIX, "")
    spec.delete(spec.body("hand"))
    for key in list(spec.keys):
        if key.name.startswith(_MOUNT_PREFIX):
            spec.delete(key)
    def strip(name: str) -> str:
        return name[len(_MOUNT_PREFIX):] if name.startswith(_MOUNT_PREFIX) else name

    groups = (spec.bodies, spec.joints, spec.geoms, spec.sites, spec.actuators,
              spec.equalities, spec.sensors, spec.cameras, spec.lights)
    for group in groups:
        for element in group:
            element.name = strip(element.name)
    # references are by name in a spec: follow the renaming
    for eq in spec.equalities:
        eq.name1, eq.name2 = strip(eq.name1), strip(eq.name2)
    for act in spec.actuators:
        act.target = strip(act.target)
    for sensor in spec.sensors:
        sensor.objname, sensor.refname = strip(sensor.objname), strip(sensor.refname)


def _apply_rig(spec: mujoco.MjSpec, cfg: Config) -> None:
    rig = cfg.rig
    spec.option.timestep = cfg.sim.timestep
    joint = spec.joint("motor")
    joint.damping[0] = rig.damping
    joint.frictionloss = rig.coulomb_friction
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    joint.range = [-rig.range_of_motion, rig.range_of_motion]
    motor = spec.actuator("motor")
    motor.gear[0] = rig.gear_ratio
    motor.armature = rig.rotor_inertia
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    motor.ctrlrange = [-rig.max_motor_torque, rig.max_motor_torque]
    handler = spec.body("handler")
    j_h = max(rig.handler_inertia, HANDLER_INERTIA_FLOOR)
    handler.inertia = [j_h, j_h, j_h]
    for eq in spec.equalities:
        eq.solref = [WELD_TIME_CONSTANT_STEPS * cfg.sim.timestep, 1.0]


def _apply_subject_spec(spec: mujoco.MjSpec, subject: Subjects) -> None:
    if len(subject) != 1:
        raise ValueError(f"build_spec takes one subject, got {len(subject)}")
    j = float(subject.hand_inertia[0])
    spec.body("hand").inertia = [j, j, j]
    grip, wrist = spec.joint("grip"), spec.joint("wrist")
    grip.stiffness[0] = float(subject.grip_stiffness[0])
    grip.damping[0] = float(subject.grip_damping[0])
    wrist.stiffness[0] = float(subject.wrist_stiffness[0])
    wrist.damping[0] = float(subject.wrist_damping[0])


def build_spec(cfg: Config, scene: str = "scene", subject: Subjects | None = None
               ) -> mujoco.MjSpec:
    """The :class:`mujoco.MjSpec` of a scene with the config's values applied.

    Parameters
    ----------
    cfg : Config
        Validated configuration; ``rig.*`` and ``sim.timestep`` are applied (module docstring).
    scene : {"scene", "rig", "probe"}
        ``"rig"``: the robot alone; ``"scene"``: robot and subject; ``"probe"``: robot with the
        handler welded to a mocap body (imposed motion).
    subject : Subjects, optional
        One subject for the ``"scene"`` model's hand and joints; default: the representative
        subject of :data:`NOMINAL_POPULATION`. Per-world subjects go in later, without
        recompiling, through :func:`set_subject_parameters`.

    Returns
    -------
    mujoco.MjSpec
        Not compiled; edit further or call ``.compile()``.
    """
    path = _check_scene(scene)
    spec = mujoco.MjSpec.from_file(str(path))
    if scene == "scene":
        _mount_subject(spec)
        _apply_subject_spec(spec, subject if subject is not None
                            else nominal_subjects(NOMINAL_POPULATION))
    elif subject is not None:
        raise ValueError(f"scene {scene!r} has no subject; pass subject only for 'scene'")
    _apply_rig(spec, cfg)
    return spec


def build_model(cfg: Config, scene: str = "scene", subject: Subjects | None = None
                ) -> mujoco.MjModel:
    """Compile a scene with the config's values (see :func:`build_spec`).

    After compiling, checks that the inertia behind the sensor is the reflected rotor
    inertia ``gear_ratio**2 * rotor_inertia`` (config module docstring) to 1e-12 relative,
    which confirms MuJoCo's actuator-armature semantics.

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    ModelError
        Compiling failed while a Python ``mjcb_control`` is installed, or the compiled model
        breaks an assumption.
    ValueError
        Unknown scene.
    """
    model = _compile(build_spec(cfg, scene, subject))
    expected = cfg.rig.reflected_rotor_inertia
    got = inertia_behind_sensor(model)
    if abs(got - expected) > 1e-12 * max(expected, HANDLER_INERTIA_FLOOR):
        raise ModelError(f"inertia behind the sensor is {got!r} kg m^2, expected "
                         f"gear_ratio^2 * rotor_inertia = {expected!r} kg m^2")
    return model


def _get(arr: np.ndarray, adr: int, sign: float = 1.0) -> np.ndarray | float:
    """``sign * arr[..., adr]`` as a copy: a float for MjData arrays, (nsim,) for a batch."""
    value = arr[..., adr]
    return sign * float(value) if value.ndim == 0 else sign * value


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, required: bool) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0 and required:
        raise ModelError(f"the model has no {obj.name[6:].lower()} named {name!r}")
    return int(i)


@dataclass(frozen=True, init=False)
class WristModel:
    """Named ids and addresses of a compiled rig, scene or probe model (dm_control style).

    Construct with ``WristModel(model)``. The accessors take MjData arrays (``data.qpos``) or
    batch arrays with a leading world axis (``batch.bind("qpos")``) alike: they index the last
    axis and return copies (a float for MjData, an ``(nsim,)`` array for a batch); the
    ``set_*`` methods write in place.

    Attributes
    ----------
    model : mujoco.MjModel
    motor_joint, motor_qpos, motor_dof : int
        The ``motor`` hinge (handler angle ``q``): joint id, qpos address, dof address.
    motor_actuator, motor_ctrl : int
        The ``motor`` actuator id and its ctrl address (motor-side torque [Nm]).
    flange_sensor, flange_adr : int
        The ``flange_torque`` sensor id and the sensordata address of its z component.
    shaft_body, handler_body : int
    has_subject : bool
        Whether the model has the subject (``"scene"``). The subject ids are -1 otherwise.
    hand_body, forearm_body, grip_joint, grip_qpos, grip_dof : int
    wrist_joint, wrist_qpos, wrist_dof : int
    muscle_actuator, muscle_ctrl : int
    forearm_weld : int
        Equality id of ``forearm_fixed``.
    probe_body, probe_mocap, probe_weld : int
        The probe's mocap body id, mocap index and ``probe_drive`` equality (-1 if absent).
    """

    model: mujoco.MjModel
    motor_joint: int
    motor_qpos: int
    motor_dof: int
    motor_actuator: int
    motor_ctrl: int
    flange_sensor: int
    flange_adr: int
    shaft_body: int
    handler_body: int
    has_subject: bool
    hand_body: int
    forearm_body: int
    grip_joint: int
    grip_qpos: int
    grip_dof: int
    wrist_joint: int
    wrist_qpos: int
    wrist_dof: int
    muscle_actuator: int
    muscle_ctrl: int
    forearm_weld: int
    probe_body: int
    probe_mocap: int
    probe_weld: int

    def __init__(self, model: mujoco.MjModel) -> None:
        o = mujoco.mjtObj
        ids: dict[str, object] = {"model": model}
        ids["motor_joint"] = j = _id(model, o.mjOBJ_JOINT, "motor", True)
        ids["motor_qpos"] = int(model.jnt_qposadr[j])
        ids["motor_dof"] = int(model.jnt_dofadr[j])
        ids["motor_actuator"] = a = _id(model, o.mjOBJ_ACTUATOR, "motor", True)
        ids["motor_ctrl"] = int(model.actuator_ctrladr[a])
        ids["flange_sensor"] = s = _id(model, o.mjOBJ_SENSOR, "flange_torque", True)
        if model.sensor_type[s] != mujoco.mjtSensor.mjSENS_TORQUE or model.sensor_dim[s] != 3:
            raise ModelError("flange_torque must be a 3-axis torque sensor")
        ids["flange_adr"] = int(model.sensor_adr[s]) + 2
        ids["shaft_body"] = _id(model, o.mjOBJ_BODY, "shaft", True)
        ids["handler_body"] = _id(model, o.mjOBJ_BODY, "handler", True)
        hand = _id(model, o.mjOBJ_BODY, "hand", False)
        ids["has_subject"] = subject = hand >= 0
        ids["hand_body"] = hand
        ids["forearm_body"] = _id(model, o.mjOBJ_BODY, "forearm", subject)
        for name in ("grip", "wrist"):
            jj = _id(model, o.mjOBJ_JOINT, name, subject)
            ids[f"{name}_joint"] = jj
            ids[f"{name}_qpos"] = int(model.jnt_qposadr[jj]) if jj >= 0 else -1
            ids[f"{name}_dof"] = int(model.jnt_dofadr[jj]) if jj >= 0 else -1
        m = _id(model, o.mjOBJ_ACTUATOR, "muscle", subject)
        ids["muscle_actuator"] = m
        ids["muscle_ctrl"] = int(model.actuator_ctrladr[m]) if m >= 0 else -1
        ids["forearm_weld"] = _id(model, o.mjOBJ_EQUALITY, "forearm_fixed", subject)
        probe = _id(model, o.mjOBJ_BODY, "probe", False)
        ids["probe_body"] = probe
        ids["probe_mocap"] = int(model.body_mocapid[probe]) if probe >= 0 else -1
        ids["probe_weld"] = _id(model, o.mjOBJ_EQUALITY, "probe_drive", probe >= 0)
        for key, value in ids.items():
            object.__setattr__(self, key, value)

    def _need_subject(self) -> None:
        if not self.has_subject:
            raise ModelError("this model has no subject (build it with scene='scene')")

    def handler_angle(self, qpos: np.ndarray) -> np.ndarray | float:
        """Handler angle ``q`` [rad], positive = flexion."""
        return _get(qpos, self.motor_qpos)

    def handler_velocity(self, qvel: np.ndarray) -> np.ndarray | float:
        """Handler angular velocity [rad/s]."""
        return _get(qvel, self.motor_dof)

    def handler_acceleration(self, qacc: np.ndarray) -> np.ndarray | float:
        """Handler angular acceleration [rad/s^2]."""
        return _get(qacc, self.motor_dof)

    def wrist_angle(self, qpos: np.ndarray) -> np.ndarray | float:
        """The subject's wrist angle, hand relative to forearm [rad], positive = flexion."""
        self._need_subject()
        return _get(qpos, self.wrist_qpos, -1.0)

    def wrist_velocity(self, qvel: np.ndarray) -> np.ndarray | float:
        """The subject's wrist angular velocity [rad/s], positive = flexion."""
        self._need_subject()
        return _get(qvel, self.wrist_dof, -1.0)

    def flange_torque(self, sensordata: np.ndarray) -> np.ndarray | float:
        """Raw sensor z: torque the shaft applies to the handler's subtree about +z [Nm]."""
        return _get(sensordata, self.flange_adr)

    def interaction_torque(self, sensordata: np.ndarray) -> np.ndarray | float:
        """Torque the handler transmits to the motor, positive in +q [Nm]: ``-flange_z``.

        Static, with a massless handler, this is the torque the human applies to the handler.
        """
        return _get(sensordata, self.flange_adr, -1.0)

    def set_motor_torque(self, ctrl: np.ndarray, torque: np.ndarray | float) -> None:
        """Write the motor-side torque [Nm] into ``ctrl`` (MjData or batch array)."""
        ctrl[..., self.motor_ctrl] = torque

    def set_muscle_torque(self, ctrl: np.ndarray, torque: np.ndarray | float) -> None:
        """Write the wrist muscle torque on the hand [Nm], positive = flexion."""
        self._need_subject()
        ctrl[..., self.muscle_ctrl] = torque

    def set_handler_torque(self, xfrc_applied: np.ndarray, torque: np.ndarray | float) -> None:
        """Write an external torque about +z on the handler [Nm] (``xfrc_applied``)."""
        xfrc_applied[..., self.handler_body, 5] = torque

    def set_probe_angle(self, mocap_quat: np.ndarray, angle: np.ndarray | float) -> None:
        """Turn the probe (mocap body of the ``"probe"`` scene) to ``angle`` about +z [rad]."""
        if self.probe_mocap < 0:
            raise ModelError("this model has no probe (build it with scene='probe')")
        half = 0.5 * np.asarray(angle, dtype=float)
        quat = mocap_quat[..., self.probe_mocap, :]
        quat[..., 0] = np.cos(half)
        quat[..., 1] = 0.0
        quat[..., 2] = 0.0
        quat[..., 3] = np.sin(half)

    def state_column(self, spec: int, component: mujoco.mjtState, index: int = 0) -> int:
        """Column of element ``index`` of ``component`` in a state vector of ``spec``.

        The layout is ``mj_getState``'s (and ``rollout``'s ``control_spec``): the elementary
        components present in ``spec`` in the order of their bits, each
        ``mj_stateSize(model, component)`` wide.
        """
        bit = int(component)
        if bit & (bit - 1) or not spec & bit:
            raise ValueError(f"{component} is not one elementary component of spec {spec}")
        offset = sum(mujoco.mj_stateSize(self.model, 1 << i) for i in range(bit.bit_length() - 1)
                     if spec & (1 << i))
        return offset + index

    def motor_control_column(self, spec: int) -> int:
        """Column of the motor command (motor-side torque [Nm]) in a ``spec`` state vector."""
        return self.state_column(spec, mujoco.mjtState.mjSTATE_CTRL, self.motor_ctrl)

    def probe_quat_columns(self, spec: int) -> tuple[int, int]:
        """Columns of the probe's mocap quaternion ``w`` and ``z`` in a ``spec`` state vector."""
        if self.probe_mocap < 0:
            raise ModelError("this model has no probe (build it with scene='probe')")
        w = self.state_column(spec, mujoco.mjtState.mjSTATE_MOCAP_QUAT, 4 * self.probe_mocap)
        return w, w + 3

    def handler_torque_column(self, spec: int) -> int:
        """Column of the external torque about +z on the handler [Nm] (``xfrc_applied``)."""
        return self.state_column(spec, mujoco.mjtState.mjSTATE_XFRC_APPLIED,
                                 6 * self.handler_body + 5)

    @staticmethod
    def warning_counts(warning: np.ndarray) -> np.ndarray:
        """Warnings raised, all kinds summed: per world for a batch's ``warning`` array
        (``(nsim, mjNWARNING, 2)``, number in the last column), a scalar for ``data.warning``
        counts (``(mjNWARNING, 2)``)."""
        return np.asarray(warning)[..., 1].sum(axis=-1).astype(np.int64)

    def subtree(self, body: int) -> np.ndarray:
        """Ids of ``body`` and all its descendants."""
        parent = self.model.body_parentid
        inside = np.zeros(self.model.nbody, dtype=bool)
        inside[body] = True
        for b in range(body + 1, self.model.nbody):  # MuJoCo orders parents before children
            inside[b] = inside[parent[b]]
        return np.flatnonzero(inside)


def inertia_behind_sensor(model: mujoco.MjModel) -> float:
    """Total inertia behind the flange sensor, about the handler axis [kg m^2].

    Everything the motor joint moves except the handler's subtree: the shaft body, the joint
    armature and the actuator armature (times gear^2). Computed from MuJoCo's own mass matrix,
    ``M[motor, motor]`` at ``qpos0`` of a copy of the model in which the handler's subtree has
    zero mass and inertia (composite rigid body algorithm: the diagonal entry of a hinge is its
    armature plus the inertia of everything it carries about its axis).

    Parameters
    ----------
    model : mujoco.MjModel
        A rig, scene or probe model.

    Returns
    -------
    float
        For the models of :func:`build_model`, ``rig.gear_ratio**2 * rig.rotor_inertia``.
    """
    idx = WristModel(model)
    stripped = copy.copy(model)
    bodies = idx.subtree(idx.handler_body)
    stripped.body_mass[bodies] = 0.0
    stripped.body_inertia[bodies] = 0.0
    data = mujoco.MjData(stripped)
    mujoco.mj_kinematics(stripped, data)
    mujoco.mj_comPos(stripped, data)
    mujoco.mj_makeM(stripped, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(stripped, data, full)
    return float(full[idx.motor_dof, idx.motor_dof])


def _subject_values(idx: WristModel, subjects: Subjects
                    ) -> list[tuple[str, tuple[int | slice, ...], np.ndarray]]:
    """(model field, index within one world's field, per-world values) to write."""
    j = np.asarray(subjects.hand_inertia, dtype=float)
    return [
        ("body_inertia", (idx.hand_body, slice(None)), np.repeat(j[:, None], 3, axis=1)),
        ("jnt_stiffness", (idx.grip_joint,), subjects.grip_stiffness),
        ("dof_damping", (idx.grip_dof,), subjects.grip_damping),
        ("jnt_stiffness", (idx.wrist_joint,), subjects.wrist_stiffness),
        ("dof_damping", (idx.wrist_dof,), subjects.wrist_damping),
    ]


def set_subject_parameters(target: mjbatch.Batch | mujoco.MjModel, subjects: Subjects) -> None:
    """Write per-world subject parameters into a batch (or one model), without recompiling.

    Writes, for world ``i``: the hand's inertia (all three principal moments =
    ``hand_inertia[i]``, its mass stays on the axis), the ``grip`` joint's stiffness and
    damping, and the ``wrist`` joint's stiffness and damping; then runs ``mj_setConst`` (per
    world for a batch) so that the derived constants (constraint impedances, ``actuator_acc0``)
    follow. The other :class:`Subjects` fields belong to the human model.

    Parameters
    ----------
    target : mujoco.batch.Batch or mujoco.MjModel
        A batch of a ``"scene"`` model with ``nsim == len(subjects)`` (fields are expanded to
        per-world values with ``Batch.expand``), or a ``"scene"`` MjModel with
        ``len(subjects) == 1`` (edited in place).
    subjects : Subjects

    Raises
    ------
    ModelError
        The model has no subject.
    ValueError
        ``len(subjects)`` does not match the batch (or is not 1 for a model).
    """
    if isinstance(target, mjbatch.Batch):
        model, n = target.model, target.nsim
    elif isinstance(target, mujoco.MjModel):
        model, n = target, 1
    else:
        raise TypeError(f"target must be a mujoco.batch.Batch or mujoco.MjModel, "
                        f"got {type(target).__name__}")
    idx = WristModel(model)
    idx._need_subject()
    if len(subjects) != n:
        raise ValueError(f"{len(subjects)} subjects for {n} world(s)")
    values = _subject_values(idx, subjects)
    if isinstance(target, mjbatch.Batch):
        for name, where, vals in values:
            target.expand(name)[(slice(None), *where)] = vals
        target.set_const()
    else:
        for name, where, vals in values:
            getattr(model, name)[where] = vals[0]
        mujoco.mj_setConst(model, mujoco.MjData(model))

