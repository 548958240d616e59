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

The compiled models are read and written through :class:`wristsim.sim.model.WristModel`
(sign conventions there).

References
----------
.. [1] MuJoCo documentation, XML reference: ``sensor/torque``, ``actuator/motor`` (armature),
   ``equality/weld``; MuJoCo 4.0.1.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from wristsim.config import MODELS_DIR, Config
from wristsim.sim.model import ModelError, inertia_behind_sensor
from wristsim.sim.populations import nominal_subjects
from wristsim.sim.subjects import Subjects

__all__ = [
    "HANDLER_INERTIA_FLOOR",
    "MODEL_DIR",
    "NOMINAL_POPULATION",
    "SCENES",
    "SUBJECT_SCENES",
    "WELD_TIME_CONSTANT_STEPS",
    "build_model",
    "build_spec",
]

MODEL_DIR: Path = MODELS_DIR / "wrist_rig"
#: Scene name -> MJCF file in :data:`MODEL_DIR` (``"scene"``: the default ``sim.scene``'s).
SCENES: dict[str, str] = {"rig": "wrist_rig.xml", "scene": "open_scene.xml",
                          "probe": "probe.xml"}
#: ``sim.scene`` -> MJCF file of the subject's scene: the forearm fixed as a body, the grip
#: an actuator on a tendon (``"open"``, the default), or the forearm welded to the world.
SUBJECT_SCENES: dict[str, str] = {"open": "open_scene.xml", "welded": "scene.xml"}
#: Handler inertia used when ``rig.handler_inertia`` is 0 [kg m^2]: MuJoCo needs a positive
#: inertia on a body; 1e-9 is 6e-7 of the reflected rotor inertia, below any effect we measure.
HANDLER_INERTIA_FLOOR: float = 1.0e-9
#: Time constant of the forearm weld and of the probe weld, in time steps (MuJoCo recommends
#: solref time constants of at least 2 time steps for stability).
WELD_TIME_CONSTANT_STEPS: float = 2.0
#: Population whose representative subject the compiled "scene" carries by default.
NOMINAL_POPULATION: str = "healthy"

_MOUNT_PREFIX = "mount:"


def _check_scene(scene: str, cfg: Config) -> Path:
    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; known scenes: " + ", ".join(SCENES))
    if scene == "scene":
        return MODEL_DIR / SUBJECT_SCENES[cfg.sim.scene]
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
    wrist = spec.joint("wrist")
    wrist.stiffness[0] = float(subject.wrist_stiffness[0])
    wrist.damping[0] = float(subject.wrist_damping[0])
    tau_max = float(subject.max_torque[0])
    if spec.joint("grip") is not None:          # welded: the grip a joint, the clamp on it
        grip = spec.joint("grip")
        grip.stiffness[0] = float(subject.grip_stiffness[0])
        grip.damping[0] = float(subject.grip_damping[0])
        wrist.actfrcrange = [-tau_max, tau_max]
    else:                                       # open: the grip an actuator on a tendon
        grip = spec.actuator("grip")
        grip.biasprm[1] = -float(subject.grip_stiffness[0])
        grip.biasprm[2] = -float(subject.grip_damping[0])
        spec.tendon("wrist").actfrcrange = [-tau_max, tau_max]
    cc = spec.actuator("cocontraction")
    cc.gainprm[1] = -float(subject.cocontraction_stiffness[0])
    cc.gainprm[2] = -float(subject.cocontraction_damping[0])


def build_spec(cfg: Config, scene: str = "scene", subject: Subjects | None = None
               ) -> mujoco.MjSpec:
    """The :class:`mujoco.MjSpec` of a scene with the config's values applied.

    Parameters
    ----------
    cfg : Config
        Validated configuration; ``rig.*`` and ``sim.timestep`` are applied (module docstring).
    scene : {"scene", "rig", "probe"}
        ``"rig"``: the robot alone; ``"scene"``: robot and subject, in the form ``sim.scene``
        names (:data:`SUBJECT_SCENES`: ``"open"``, the forearm a fixed body and the grip an
        actuator on the tendon of the two hinge angles, or ``"welded"``, the subject mounted on
        the handler and the forearm welded to the world); ``"probe"``: robot with the handler
        welded to a mocap body (imposed motion).
    subject : Subjects, optional
        One subject for the ``"scene"`` model's hand, joints and muscle actuators (inertia, grip
        and wrist springs and dampers, co-contraction gain, torque limit; the values
        :func:`wristsim.sim.model.set_subject_parameters` writes); default: the representative
        subject of :data:`NOMINAL_POPULATION`. Per-world subjects go in later, without
        recompiling, through :func:`wristsim.sim.model.set_subject_parameters`.

    Returns
    -------
    mujoco.MjSpec
        Not compiled; edit further or call ``.compile()``.
    """
    path = _check_scene(scene, cfg)
    spec = mujoco.MjSpec.from_file(str(path))
    if scene == "scene":
        if cfg.sim.scene == "welded":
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
