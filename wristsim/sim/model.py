"""Named ids and accessors of a compiled rig, scene or probe model, and per-world subjects.

The models are built by :mod:`wristsim.sim.mjcf` (:func:`~wristsim.sim.mjcf.build_model`);
:class:`WristModel` names their ids and addresses and reads or writes the simulator's
signals in the conventions below; :func:`set_subject_parameters` writes per-world subjects
into a compiled model or batch without recompiling.

Sign conventions (derivation: ``models/wrist_rig/README.md``)
---------------------------------------------------------------
* Angles: ``q`` (the ``motor`` joint) is the handler angle, positive = flexion. The wrist angle
  of the subject (hand relative to forearm) is ``-qpos[wrist]``.
* ``ctrl[motor]`` is the motor-side torque [Nm]; the handler sees ``gear_ratio`` times it.
* ``ctrl[muscle]`` is a wrist muscle torque on the hand [Nm], positive = flexion (+q); the
  actuator has gear -1 because the ``wrist`` joint measures the forearm relative to the hand, so
  its length is the wrist angle ``q_w`` (hand relative to forearm).
* ``ctrl[cocontraction]`` is the co-contraction level ``a`` [-]: the ``cocontraction`` actuator
  (gear -1, affine gain ``gainprm = (0, -K_c, -B_c)`` per subject) puts
  ``-a (K_c q_w + B_c qdot_w)`` on the hand, evaluated by MuJoCo at every physics step. With
  ``ctrl[muscle] = tau_ff + a (K_c x + B_c xdot)`` the two are the human model's eq. (H3),
  ``tau_ff + a [K_c (x - q_w) + B_c (xdot - qdot_w)]``, about the planned equilibrium ``x``
  (:meth:`WristModel.set_muscle_command`); the ``wrist`` joint clamps their sum to
  ``+-max_torque`` (``actuatorfrcrange``), the saturation of eq. (H3), also every step.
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

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from wristsim.sim.human import MuscleCommand
from wristsim.sim.subjects import Subjects

__all__ = ["ModelError", "WristModel", "inertia_behind_sensor", "set_subject_parameters"]


class ModelError(RuntimeError):
    """The model files or MuJoCo behave differently from what the builder relies on."""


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
    open_chain : bool
        The subject's scene is the open one (``sim.scene = "open"``: forearm fixed, grip an
        actuator on a tendon) rather than the welded one.
    hand_body, forearm_body, grip_joint, grip_qpos, grip_dof : int
        ``grip_*``: the welded scene's grip hinge (-1 in the open scene).
    wrist_joint, wrist_qpos, wrist_dof : int
    grip_tendon, wrist_tendon, grip_actuator, grip_force_adr : int
        The open scene's tendons ``grip`` (``q_g`` = hand minus handler angle) and ``wrist``
        (``q_w``), the grip's actuator and the sensordata address of its force ``grip_force``
        (all -1 in the welded scene).
    muscle_actuator, muscle_ctrl : int
    cocontraction_actuator, cocontraction_ctrl : int
        The co-contraction impedance actuator and its ctrl address (module docstring).
    forearm_weld : int
        Equality id of ``forearm_fixed`` (-1 in the open scene).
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
    open_chain: bool
    hand_body: int
    forearm_body: int
    grip_joint: int
    grip_qpos: int
    grip_dof: int
    wrist_joint: int
    wrist_qpos: int
    wrist_dof: int
    grip_tendon: int
    wrist_tendon: int
    grip_actuator: int
    grip_force_adr: int
    muscle_actuator: int
    muscle_ctrl: int
    cocontraction_actuator: int
    cocontraction_ctrl: int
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
        ids["grip_tendon"] = _id(model, o.mjOBJ_TENDON, "grip", False)
        ids["open_chain"] = open_chain = subject and ids["grip_tendon"] >= 0
        for name, required in (("grip", subject and not open_chain), ("wrist", subject)):
            jj = _id(model, o.mjOBJ_JOINT, name, required)
            ids[f"{name}_joint"] = jj
            ids[f"{name}_qpos"] = int(model.jnt_qposadr[jj]) if jj >= 0 else -1
            ids[f"{name}_dof"] = int(model.jnt_dofadr[jj]) if jj >= 0 else -1
        ids["wrist_tendon"] = _id(model, o.mjOBJ_TENDON, "wrist", open_chain)
        ids["grip_actuator"] = _id(model, o.mjOBJ_ACTUATOR, "grip", open_chain)
        gs = _id(model, o.mjOBJ_SENSOR, "grip_force", open_chain)
        if gs >= 0 and (model.sensor_type[gs] != mujoco.mjtSensor.mjSENS_ACTUATORFRC
                        or model.sensor_objid[gs] != ids["grip_actuator"]):
            raise ModelError("grip_force must be the actuatorfrc sensor of the grip actuator")
        ids["grip_force_adr"] = int(model.sensor_adr[gs]) if gs >= 0 else -1
        m = _id(model, o.mjOBJ_ACTUATOR, "muscle", subject)
        ids["muscle_actuator"] = m
        ids["muscle_ctrl"] = int(model.actuator_ctrladr[m]) if m >= 0 else -1
        c = _id(model, o.mjOBJ_ACTUATOR, "cocontraction", subject)
        ids["cocontraction_actuator"] = c
        ids["cocontraction_ctrl"] = int(model.actuator_ctrladr[c]) if c >= 0 else -1
        # the actuator's length must be the wrist angle q_w: gear -1 on the wrist joint
        # (welded) or gear +1 on the wrist tendon (open; the tendon's length is q_w)
        trn = ((mujoco.mjtTrn.mjTRN_TENDON, ids["wrist_tendon"], 1.0) if open_chain
               else (mujoco.mjtTrn.mjTRN_JOINT, ids["wrist_joint"], -1.0))
        if c >= 0 and (model.actuator_gaintype[c] != mujoco.mjtGain.mjGAIN_AFFINE
                       or model.actuator_biastype[c] != mujoco.mjtBias.mjBIAS_NONE
                       or model.actuator_gainprm[c, 0] != 0.0
                       or model.actuator_trntype[c] != trn[0]
                       or model.actuator_trnid[c, 0] != trn[1]
                       or model.actuator_gear[c, 0] != trn[2]):
            raise ModelError("cocontraction must be an actuator of length q_w (gear -1 on the "
                             "wrist joint, or +1 on the wrist tendon) with an affine gain "
                             "(0, -K_c, -B_c) and no bias")
        ids["forearm_weld"] = _id(model, o.mjOBJ_EQUALITY, "forearm_fixed",
                                  subject and not open_chain)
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
        """Handler angular acceleration [rad/s^2]. Public, as the angle and velocity are: for
        dynamics checks (e.g. the flange sensor against ``J_h qacc``) without the dof layout."""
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
        """Flange sensor z: torque the shaft applies to the handler about +z [Nm].

        The ``flange_torque`` sensor's z; in the open scene plus ``grip_force``, the grip's
        joint-space force that the body-level sensor does not see (eq. (M1),
        ``J_h qacc + f_g``, in both scenes: ``models/wrist_rig/README.md``).
        """
        if self.grip_force_adr < 0:
            return _get(sensordata, self.flange_adr)
        value = sensordata[..., self.flange_adr] + sensordata[..., self.grip_force_adr]
        return float(value) if value.ndim == 0 else value

    def interaction_torque(self, sensordata: np.ndarray) -> np.ndarray | float:
        """Torque the handler transmits to the motor, positive in +q [Nm]: ``-flange_z``.

        Static, with a massless handler, this is the torque the human applies to the handler.
        """
        return -self.flange_torque(sensordata)

    def set_motor_torque(self, ctrl: np.ndarray, torque: np.ndarray | float) -> None:
        """Write the motor-side torque [Nm] into ``ctrl`` (MjData or batch array)."""
        ctrl[..., self.motor_ctrl] = torque

    def set_muscle_torque(self, ctrl: np.ndarray, torque: np.ndarray | float) -> None:
        """Write a wrist muscle torque on the hand [Nm], positive = flexion, with no
        co-contraction (``ctrl[cocontraction] = 0``): an open-loop torque, held as written."""
        self._need_subject()
        ctrl[..., self.muscle_ctrl] = torque
        ctrl[..., self.cocontraction_ctrl] = 0.0

    def set_muscle_command(self, ctrl: np.ndarray, command: MuscleCommand) -> None:
        """Write the human model's command of a tick (:class:`wristsim.sim.human.MuscleCommand`).

        ``ctrl[muscle] = command.drive`` = ``tau_ff + a (K_c x + B_c xdot)`` [Nm] and
        ``ctrl[cocontraction] = a`` [-]: MuJoCo then applies eq. (H3) of
        :mod:`wristsim.sim.human`, ``tau_ff + a [K_c (x - q_w) + B_c (xdot - qdot_w)]`` clamped to
        ``+-max_torque``, at every physics step until the next write, with the world's
        ``K_c, B_c, max_torque`` as :func:`set_subject_parameters` wrote them (the command's
        subjects must be the worlds').
        """
        self._need_subject()
        ctrl[..., self.muscle_ctrl] = command.drive
        ctrl[..., self.cocontraction_ctrl] = command.activation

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
        """Column of the external torque about +z on the handler [Nm] (``xfrc_applied``):
        public, the ``rollout`` counterpart of :meth:`set_handler_torque`."""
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
        For the models of :func:`~wristsim.sim.mjcf.build_model`,
        ``rig.gear_ratio**2 * rig.rotor_inertia``.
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
    tau_max = np.asarray(subjects.max_torque, dtype=float)
    limits = np.stack([-tau_max, tau_max], axis=1)
    cc = idx.cocontraction_actuator
    common = [
        ("body_inertia", (idx.hand_body, slice(None)), np.repeat(j[:, None], 3, axis=1)),
        ("jnt_stiffness", (idx.wrist_joint,), subjects.wrist_stiffness),
        ("dof_damping", (idx.wrist_dof,), subjects.wrist_damping),
        ("actuator_gainprm", (cc, 1), -np.asarray(subjects.cocontraction_stiffness)),
        ("actuator_gainprm", (cc, 2), -np.asarray(subjects.cocontraction_damping)),
    ]
    if idx.open_chain:
        return [*common,
                ("actuator_biasprm", (idx.grip_actuator, 1), -np.asarray(subjects.grip_stiffness)),
                ("actuator_biasprm", (idx.grip_actuator, 2), -np.asarray(subjects.grip_damping)),
                ("tendon_actfrcrange", (idx.wrist_tendon, slice(None)), limits)]
    return [*common,
            ("jnt_stiffness", (idx.grip_joint,), subjects.grip_stiffness),
            ("dof_damping", (idx.grip_dof,), subjects.grip_damping),
            ("jnt_actfrcrange", (idx.wrist_joint, slice(None)), limits)]


def set_subject_parameters(target: mjbatch.Batch | mujoco.MjModel, subjects: Subjects) -> None:
    """Write per-world subject parameters into a batch (or one model), without recompiling.

    Writes, for world ``i``: the hand's inertia (all three principal moments =
    ``hand_inertia[i]``, its mass stays on the axis), the grip's stiffness and damping (the
    welded scene's ``grip`` joint; the open scene's ``grip`` actuator, ``biasprm[1:3] = -k_g,
    -b_g``), the ``wrist`` joint's stiffness and damping, the co-contraction stiffness and
    damping into the ``cocontraction`` actuator's gain (``gainprm[1:3] = -K_c, -B_c``) and the
    muscles' torque limit ``+-max_torque`` into the ``actuatorfrcrange`` of the ``wrist`` joint
    (welded) or tendon (open); then
    runs ``mj_setConst`` (per world for a batch) so that the derived constants (constraint
    impedances, ``actuator_acc0``) follow. The other :class:`Subjects` fields belong to the
    human model (:mod:`wristsim.sim.human`).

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

