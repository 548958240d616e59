"""MJCF models and the model builder: compile, names, warnings, sensor, inertia, batches."""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from conftest import FIRST_READING
from mujoco import batch as mjbatch

from wristsim.config import load_config
from wristsim.sim.human import MuscleCommand
from wristsim.sim.mjcf import (
    HANDLER_INERTIA_FLOOR,
    MODEL_DIR,
    SCENES,
    SUBJECT_SCENES,
    WELD_TIME_CONSTANT_STEPS,
    build_model,
    build_spec,
)
from wristsim.sim.model import ModelError, WristModel, inertia_behind_sensor, set_subject_parameters
from wristsim.sim.populations import nominal_subjects, sample_subjects

EPS = np.finfo(float).eps

# Named MjModel object kinds and their counts (every one must have a name).
_KINDS = {
    "body": "nbody", "joint": "njnt", "geom": "ngeom", "site": "nsite", "camera": "ncam",
    "light": "nlight", "material": "nmat", "equality": "neq", "actuator": "nu",
    "sensor": "nsensor", "key": "nkey", "tendon": "ntendon", "texture": "ntex", "mesh": "nmesh",
}


@pytest.fixture(scope="module")
def cfg():
    return load_config(FIRST_READING)


@pytest.fixture(scope="module", params=list(SCENES))
def scene(request):
    return request.param


@pytest.fixture(scope="module")
def welded(cfg):
    """The first-reading config with the welded subject scene (``sim.scene = "welded"``)."""
    return cfg.with_overrides({"sim.scene": "welded"})


@pytest.fixture(scope="module", params=list(SUBJECT_SCENES))
def subject_cfg(request, cfg):
    """The first-reading config with each form of the subject's scene."""
    return cfg.with_overrides({"sim.scene": request.param})


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: data.warning[i].number
            for i in range(mujoco.mjtWarning.mjNWARNING.value) if data.warning[i].number}


def _body_z_angle(quat: np.ndarray) -> float:
    """Rotation angle about +z of a unit quaternion that turns about z only [rad]."""
    return 2.0 * float(np.arctan2(quat[3], quat[0]))


# -- compile, names, keyframe, placeholders --------------------------------------------------

def test_every_scene_compiles(cfg, scene):
    # The files load on their own (Menagerie habit) and through the builder.
    mujoco.MjModel.from_xml_path(str(MODEL_DIR / SCENES[scene]))
    model = build_model(cfg, scene)
    assert model.opt.timestep == cfg.sim.timestep


def test_both_subject_scenes_compile(subject_cfg):
    mujoco.MjModel.from_xml_path(str(MODEL_DIR / SUBJECT_SCENES[subject_cfg.sim.scene]))
    model = build_model(subject_cfg, "scene")
    idx = WristModel(model)
    assert idx.has_subject and idx.open_chain == (subject_cfg.sim.scene == "open")
    assert load_config().sim.scene == "open"               # the default


def test_every_element_named(cfg, scene):
    model = build_model(cfg, scene)
    for kind, count in _KINDS.items():
        for i in range(getattr(model, count)):
            assert getattr(model, kind)(i).name, f"{scene}: unnamed {kind} {i}"
    names = [model.body(i).name for i in range(model.nbody)]
    assert len(set(names)) == len(names)


def test_home_keyframe(cfg, scene):
    model = build_model(cfg, scene)
    data = mujoco.MjData(model)
    key = model.key("home").id
    mujoco.mj_resetDataKeyframe(model, data, key)
    np.testing.assert_array_equal(data.qpos, model.qpos0)
    np.testing.assert_array_equal(data.ctrl, 0.0)


def test_welded_tree_is_the_decided_one(welded):
    cfg = welded
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    parent = model.body_parentid
    assert parent[idx.shaft_body] == 0
    assert parent[idx.handler_body] == idx.shaft_body
    assert model.body_jntnum[idx.handler_body] == 0          # welded to the shaft
    assert parent[idx.hand_body] == idx.handler_body
    assert parent[idx.forearm_body] == idx.hand_body
    assert model.jnt_bodyid[idx.grip_joint] == idx.hand_body
    assert model.jnt_bodyid[idx.wrist_joint] == idx.forearm_body
    for j in range(model.njnt):                              # all coaxial hinges about +z
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(model.jnt_axis[j], [0.0, 0.0, 1.0])
    assert model.eq_type[idx.forearm_weld] == mujoco.mjtEq.mjEQ_WELD
    assert model.eq_obj1id[idx.forearm_weld] == idx.forearm_body
    assert model.eq_obj2id[idx.forearm_weld] == 0
    assert model.body_mass[idx.shaft_body] == 0.0            # nothing behind the sensor but
    np.testing.assert_array_equal(model.body_inertia[idx.shaft_body], 0.0)  # the armature


def test_open_tree_is_the_decided_one(cfg):
    # world -> shaft (motor) -> handler; world -> forearm (no joint) -> hand (wrist, about -z);
    # the grip a tendon of the two hinges; no equality closes a loop.
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    assert idx.open_chain
    parent = model.body_parentid
    assert parent[idx.shaft_body] == 0 and parent[idx.handler_body] == idx.shaft_body
    assert model.body_jntnum[idx.handler_body] == 0
    assert parent[idx.forearm_body] == 0 and model.body_jntnum[idx.forearm_body] == 0
    assert parent[idx.hand_body] == idx.forearm_body
    assert model.jnt_bodyid[idx.wrist_joint] == idx.hand_body
    np.testing.assert_array_equal(model.jnt_axis[idx.wrist_joint], [0.0, 0.0, -1.0])
    assert model.njnt == 2 and model.neq == 0
    # tendon lengths: q_g = hand angle - handler angle, q_w = hand angle (= -qpos[wrist])
    data = mujoco.MjData(model)
    data.qpos[idx.motor_qpos], data.qpos[idx.wrist_qpos] = 0.3, -0.5
    mujoco.mj_forward(model, data)
    hand = _body_z_angle(data.xquat[idx.hand_body])
    assert hand == pytest.approx(0.5, abs=1e-12) == idx.wrist_angle(data.qpos)
    assert data.ten_length[idx.grip_tendon] == pytest.approx(hand - 0.3, abs=1e-12)
    assert data.ten_length[idx.wrist_tendon] == pytest.approx(hand, abs=1e-12)


def test_xml_holds_placeholders_not_config_values():
    # The config's numbers must not be hand-copied into the MJCF: check the attributes the
    # builder owns still carry the neutral placeholders.
    root = ET.parse(MODEL_DIR / "wrist_rig.xml").getroot()
    motor_joint = root.find(".//default[@class='motor_joint']/joint")
    assert motor_joint.get("damping") == "0" and motor_joint.get("frictionloss") == "0"
    drive = root.find(".//default[@class='drive']/motor")
    assert drive.get("gear") == "1" and drive.get("armature") == "0"
    assert drive.get("ctrlrange") == "-1 1"
    inertial = root.find(".//body[@name='handler']/inertial")
    assert inertial.get("diaginertia") == "1 1 1"
    assert root.find("option").get("timestep") is None
    scene = ET.parse(MODEL_DIR / "scene.xml").getroot()   # subject values: per world
    assert scene.find(".//body[@name='hand']/inertial").get("diaginertia") == "1 1 1"
    for name in ("grip", "wrist"):
        joint = scene.find(f".//joint[@name='{name}']")
        assert joint.get("stiffness") == "0" and joint.get("damping") == "0"
    assert scene.find(".//joint[@name='wrist']").get("actuatorfrcrange") == "-1 1"
    assert scene.find(".//default[@class='cocontraction']/general").get("gainprm") == "0 0 0"


def test_config_values_applied(cfg):
    rig = cfg.rig
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    assert model.opt.timestep == cfg.sim.timestep
    assert model.dof_damping[idx.motor_dof] == rig.damping
    assert model.dof_frictionloss[idx.motor_dof] == rig.coulomb_friction
    assert model.jnt_limited[idx.motor_joint]
    np.testing.assert_array_equal(model.jnt_range[idx.motor_joint],
                                  [-rig.range_of_motion, rig.range_of_motion])
    assert model.actuator_gear[idx.motor_actuator, 0] == rig.gear_ratio
    assert model.actuator_armature[idx.motor_actuator] == rig.rotor_inertia
    np.testing.assert_array_equal(model.actuator_ctrlrange[idx.motor_actuator],
                                  [-rig.max_motor_torque, rig.max_motor_torque])
    assert model.body_inertia[idx.handler_body][2] == rig.handler_inertia
    # the scene's default subject is the healthy population's representative one
    nominal = nominal_subjects("healthy")
    assert model.body_inertia[idx.hand_body][2] == nominal.hand_inertia[0]
    np.testing.assert_array_equal(model.actuator_gainprm[idx.cocontraction_actuator, :3],
                                  [0.0, -nominal.cocontraction_stiffness[0],
                                   -nominal.cocontraction_damping[0]])
    limits = [-nominal.max_torque[0], nominal.max_torque[0]]
    assert idx.open_chain                                    # the default scene
    np.testing.assert_array_equal(model.actuator_biasprm[idx.grip_actuator, :3],
                                  [0.0, -nominal.grip_stiffness[0], -nominal.grip_damping[0]])
    assert model.tendon_actfrclimited[idx.wrist_tendon]
    np.testing.assert_array_equal(model.tendon_actfrcrange[idx.wrist_tendon], limits)
    assert model.neq == 0 and not model.jnt_actfrclimited.any()
    welded = build_model(cfg.with_overrides({"sim.scene": "welded"}), "scene")
    widx = WristModel(welded)
    assert welded.eq_solref[widx.forearm_weld][0] == WELD_TIME_CONSTANT_STEPS * cfg.sim.timestep
    assert welded.jnt_stiffness[widx.grip_joint] == nominal.grip_stiffness[0]
    assert welded.jnt_actfrclimited[widx.wrist_joint]
    np.testing.assert_array_equal(welded.jnt_actfrcrange[widx.wrist_joint], limits)


def test_unknown_scene_lists_known(cfg):
    with pytest.raises(ValueError, match="rig, scene, probe"):
        build_model(cfg, "nope")


def test_spec_is_editable(cfg):
    spec = build_spec(cfg, "rig")
    spec.joint("motor").damping[0] = 0.5
    assert spec.compile().dof_damping[0] == 0.5


# -- stepping without warnings ---------------------------------------------------------------

def test_random_stepping_raises_no_warning(cfg, scene):
    model = build_model(cfg, scene)
    idx = WristModel(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[idx.motor_actuator]
    dt = model.opt.timestep
    for k in range(4000):
        idx.set_motor_torque(data.ctrl, rng.uniform(lo, hi))
        if idx.has_subject:
            idx.set_muscle_torque(data.ctrl, rng.uniform(-10.0, 10.0))
        if idx.probe_mocap >= 0:
            idx.set_probe_angle(data.mocap_quat, 0.8 * np.sin(2 * np.pi * 1.5 * k * dt))
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))


# -- the flange sensor -----------------------------------------------------------------------

def _sensor_tolerance(*terms: np.ndarray) -> float:
    """Round-off bound for comparing two evaluations of a sum of these terms.

    The sensor (recursive Newton-Euler over the subtree, spatial transforms) and the
    prediction add the same O(1) number of products; 1e3 ulps of the largest magnitude bounds
    their difference generously. The simulator's stated accuracy, 1e-9 Nm, must hold too.
    """
    scale = max(1.0, *(float(np.max(np.abs(t))) for t in terms))
    tol = 1e3 * EPS * scale
    assert tol <= 1e-9
    return tol


def test_flange_sensor_rig_reads_inertia_minus_applied_torque(cfg):
    # Rig only, a body torque tau on the handler (xfrc_applied, a body-level force):
    # handler: J_h qacc = tau + tau_shaft, so flange_z = tau_shaft = J_h qacc - tau.
    model = build_model(cfg, "rig")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    j_h = model.body_inertia[idx.handler_body][2]
    sensor, pred = [], []
    for _ in range(3000):
        tau = rng.uniform(-2.0, 2.0)
        data.xfrc_applied[idx.handler_body, 5] = tau
        idx.set_motor_torque(data.ctrl, rng.uniform(-0.17, 0.17))
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)   # sensors, qacc and xfrc at the same state
        sensor.append(idx.flange_torque(data.sensordata))
        pred.append(j_h * idx.handler_acceleration(data.qacc) - tau)
    sensor, pred = np.array(sensor), np.array(pred)
    np.testing.assert_allclose(sensor, pred, rtol=0, atol=_sensor_tolerance(sensor, pred))


def test_flange_sensor_welded_scene_reads_inertia_and_grip_coupling(welded):
    cfg = welded
    # Scene: the grip joint's passive force f_g = qfrc_passive[grip] = -k_g q_g - b_g qd_g
    # acts +f_g on the hand (child) and -f_g on the handler (parent). Handler:
    # J_h qacc = tau_shaft - f_g, so flange_z = J_h qacc + f_g. Wrist spring, muscle and weld act
    # inside or beyond the hand and reach the handler only through the grip.
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    j_h = model.body_inertia[idx.handler_body][2]
    sensor, pred = [], []
    for _ in range(3000):
        idx.set_motor_torque(data.ctrl, rng.uniform(-0.17, 0.17))
        idx.set_muscle_torque(data.ctrl, rng.uniform(-10.0, 10.0))
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        sensor.append(idx.flange_torque(data.sensordata))
        pred.append(j_h * idx.handler_acceleration(data.qacc) + data.qfrc_passive[idx.grip_dof])
    sensor, pred = np.array(sensor), np.array(pred)
    assert np.std(sensor) > 1e-3                      # the coupling actually loaded the sensor
    np.testing.assert_allclose(sensor, pred, rtol=0, atol=_sensor_tolerance(sensor, pred))


def test_flange_sensor_open_scene_reads_inertia_and_grip_coupling(cfg):
    # Open scene: the grip's force on the hand, f_g = -k_g q_g - b_g qd_g with q_g the hand's
    # angle minus the handler's, acts -f_g on the handler: J_h qacc = tau_shaft - f_g, so the
    # flange reads J_h qacc + f_g, eq. (M1) as in the welded scene. f_g here from the state and
    # the subject's k_g, b_g (not from MuJoCo's actuator), the flange from the sensors.
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    nominal = nominal_subjects("healthy")
    k_g, b_g = nominal.grip_stiffness[0], nominal.grip_damping[0]
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    j_h = model.body_inertia[idx.handler_body][2]
    sensor, pred = [], []
    for _ in range(3000):
        idx.set_motor_torque(data.ctrl, rng.uniform(-0.17, 0.17))
        idx.set_muscle_torque(data.ctrl, rng.uniform(-10.0, 10.0))
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        q_g = idx.wrist_angle(data.qpos) - idx.handler_angle(data.qpos)
        qd_g = idx.wrist_velocity(data.qvel) - idx.handler_velocity(data.qvel)
        sensor.append(idx.flange_torque(data.sensordata))
        pred.append(j_h * idx.handler_acceleration(data.qacc) - k_g * q_g - b_g * qd_g)
    sensor, pred = np.array(sensor), np.array(pred)
    assert np.std(sensor) > 1e-3                      # the coupling actually loaded the sensor
    np.testing.assert_allclose(sensor, pred, rtol=0, atol=_sensor_tolerance(sensor, pred))
    # the body torque sensor alone misses the grip: it reads J_h qacc
    torque_z = data.sensordata[idx.flange_adr]
    assert torque_z == pytest.approx(j_h * idx.handler_acceleration(data.qacc), abs=1e-12)


def test_interaction_torque_sign(cfg):
    # Static: human pushes +tau on the handler, the motor holds it (k_r u = -tau): no motion,
    # the sensor reads -tau and interaction_torque reads +tau (what the handler transmits).
    model = build_model(cfg, "rig")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    tau = 0.3
    data.xfrc_applied[idx.handler_body, 5] = tau
    idx.set_motor_torque(data.ctrl, -tau / cfg.rig.gear_ratio)
    mujoco.mj_forward(model, data)
    assert abs(idx.handler_acceleration(data.qacc)) < 1e-12
    assert idx.interaction_torque(data.sensordata) == pytest.approx(tau, abs=1e-12)
    # Positive motor ctrl and positive muscle ctrl both turn the handler/hand toward +q.
    for form in SUBJECT_SCENES:
        scene = build_model(cfg.with_overrides({"sim.scene": form}), "scene")
        sidx = WristModel(scene)
        d = mujoco.MjData(scene)
        sidx.set_muscle_torque(d.ctrl, 1.0)
        mujoco.mj_forward(scene, d)
        assert sidx.wrist_velocity(d.qacc) > 0               # wrist angular acceleration
        # the hand in the world: the wrist angle (open: the forearm is the world's), or
        # the handler's angle plus the grip's (welded)
        hand = (sidx.wrist_velocity(d.qacc) if sidx.open_chain
                else sidx.handler_acceleration(d.qacc) + d.qacc[sidx.grip_dof])
        assert hand > 0
        d2 = mujoco.MjData(scene)
        sidx.set_motor_torque(d2.ctrl, 0.1)
        mujoco.mj_forward(scene, d2)
        assert sidx.handler_acceleration(d2.qacc) > 0


# -- inertia behind the sensor ---------------------------------------------------------------

@pytest.mark.parametrize("overrides", [{}, {"rig.handler_inertia": 0.0},
                                       {"rig.gear_ratio": 10.0, "rig.rotor_inertia": 1e-4}])
def test_inertia_behind_sensor_is_reflected_rotor(overrides):
    cfg = load_config(FIRST_READING, overrides=overrides)
    expected = cfg.rig.gear_ratio**2 * cfg.rig.rotor_inertia
    for scene in SCENES:
        model = build_model(cfg, scene)
        assert inertia_behind_sensor(model) == pytest.approx(expected, rel=1e-12)
    # Independent check from the response: at rest, a body torque tau on the handler
    # accelerates handler + everything behind it: qacc = tau / (J_h + J_behind).
    model = build_model(cfg, "rig")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    tau = 0.5
    data.xfrc_applied[idx.handler_body, 5] = tau
    mujoco.mj_forward(model, data)
    j_h = model.body_inertia[idx.handler_body][2]
    if not overrides.get("rig.handler_inertia", 1.0):
        assert j_h == HANDLER_INERTIA_FLOOR
    behind = tau / idx.handler_acceleration(data.qacc) - j_h
    # round-off: one division and one subtraction of O(J_total) numbers
    assert behind == pytest.approx(expected, rel=8 * EPS * (j_h + expected) / expected)


# -- the forearm weld and the probe ----------------------------------------------------------

def test_forearm_weld_holds_under_10_Nm(welded):
    cfg = welded
    # a subject strong enough for 10 Nm (the muscles saturate at max_torque)
    strong = nominal_subjects("healthy").to_dict()
    strong["max_torque"] = np.array([15.0])
    model = build_model(cfg, "scene", type(nominal_subjects())(**strong))
    idx = WristModel(model)
    data = mujoco.MjData(model)
    idx.set_muscle_torque(data.ctrl, 10.0)
    worst = 0.0
    for _ in range(round(3.0 / model.opt.timestep)):   # through the motor's end stop
        mujoco.mj_step(model, data)
        worst = max(worst, abs(_body_z_angle(data.xquat[idx.forearm_body])))
    # Quasi-static soft-constraint residual (MuJoCo's solref/solimp): d k r = (1 - d) a0 with
    # k = d / (dwidth^2 tc^2), d = solimp[0], a0 = torque / J_forearm. MuJoCo's diagonal
    # approximation of the constraint inertia can change R/A by O(1); allow a factor 4.
    tc = model.eq_solref[idx.forearm_weld][0]
    d0, dwidth = model.eq_solimp[idx.forearm_weld][:2]
    k = d0 / (dwidth**2 * tc**2)
    estimate = (1 - d0) / (d0 * k) * 10.0 / model.body_inertia[idx.forearm_body][2]
    assert worst <= 4 * estimate
    assert worst < 1e-4                                    # well under a milliradian
    assert _warnings(data) == {}


def test_probe_imposes_motion(cfg):
    model = build_model(cfg, "probe")
    idx = WristModel(model)
    data = mujoco.MjData(model)
    amp, freq, dt = 0.5, 1.0, model.opt.timestep
    err = []
    for k in range(round(3.0 / dt)):
        idx.set_probe_angle(data.mocap_quat, amp * np.sin(2 * np.pi * freq * k * dt))
        mujoco.mj_step(model, data)
        err.append(idx.handler_angle(data.qpos) - amp * np.sin(2 * np.pi * freq * k * dt))
    # The weld is a critically damped spring-damper on the reference: its ramp-following
    # error is b/k v = 2 dwidth tc / d0 v; v_max = 2 pi f amp. Skip the first period.
    tc = model.eq_solref[idx.probe_weld][0]
    d0, dwidth = model.eq_solimp[idx.probe_weld][:2]
    bound = 2 * dwidth * tc / d0 * 2 * np.pi * freq * amp
    assert np.max(np.abs(err[int(1.0 / dt):])) <= bound


# -- per-world subject parameters ------------------------------------------------------------

def _run(model, data, idx, u):
    out = np.empty((len(u), model.nq))
    for k, uk in enumerate(u):
        idx.set_muscle_torque(data.ctrl, uk)
        mujoco.mj_step(model, data)
        out[k] = data.qpos
    return out


def test_batch_subject_parameters_match_single_models(subject_cfg):
    model = build_model(subject_cfg, "scene")
    idx = WristModel(model)
    subjects = nominal_subjects("healthy", 2)
    fields = subjects.to_dict()
    fields["grip_stiffness"] = np.array([12.0, 80.0])
    subjects = type(subjects)(**fields)
    nstep = 2000
    u = 2.0 * np.sin(2 * np.pi * 2.0 * model.opt.timestep * np.arange(nstep))

    b = mjbatch.Batch(model, 2, 1)
    set_subject_parameters(b, subjects)
    ctrl, qpos = b.bind("ctrl"), b.bind("qpos")
    traj = np.empty((2, nstep, model.nq))
    for k in range(nstep):
        idx.set_muscle_torque(ctrl, u[k])
        b.step()
        traj[:, k] = qpos
    assert np.abs(traj[0] - traj[1]).max() > 1e-3          # different physics per world
    assert not b.warning[..., 1].any()

    for w in range(2):
        single = copy.copy(model)
        set_subject_parameters(single, subjects.take(w))
        np.testing.assert_array_equal(_run(single, mujoco.MjData(single), idx, u), traj[w])


def test_subject_parameters_reach_the_welded_physics(welded):
    cfg = welded
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    subjects = sample_subjects(np.random.default_rng(5), 3)
    b = mjbatch.Batch(model, 3, 1)
    set_subject_parameters(b, subjects)
    for w in range(3):
        mw = b.get_model(w)
        data = mujoco.MjData(mw)
        data.qpos[idx.grip_qpos] = 0.01
        data.qvel[idx.grip_dof] = 0.1
        data.qpos[idx.wrist_qpos] = -0.02
        data.qvel[idx.wrist_dof] = 0.3
        mujoco.mj_forward(mw, data)
        full = np.zeros((mw.nv, mw.nv))
        mujoco.mj_fullM(mw, data, full)
        # coaxial chain: M[grip, grip] = J_hand + J_forearm, M[wrist, wrist] = J_forearm
        j_hand = full[idx.grip_dof, idx.grip_dof] - full[idx.wrist_dof, idx.wrist_dof]
        assert j_hand == pytest.approx(subjects.hand_inertia[w], rel=1e-12)
        assert data.qfrc_spring[idx.grip_dof] == pytest.approx(
            -subjects.grip_stiffness[w] * 0.01, rel=1e-12)
        assert data.qfrc_damper[idx.grip_dof] == pytest.approx(
            -subjects.grip_damping[w] * 0.1, rel=1e-12)
        assert data.qfrc_spring[idx.wrist_dof] == pytest.approx(
            subjects.wrist_stiffness[w] * 0.02, rel=1e-12)
        assert data.qfrc_damper[idx.wrist_dof] == pytest.approx(
            -subjects.wrist_damping[w] * 0.3, rel=1e-12)


def test_subject_parameters_reach_the_open_physics(cfg):
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    subjects = sample_subjects(np.random.default_rng(5), 3)
    b = mjbatch.Batch(model, 3, 1)
    set_subject_parameters(b, subjects)
    for w in range(3):
        mw = b.get_model(w)
        data = mujoco.MjData(mw)
        data.qpos[idx.motor_qpos], data.qvel[idx.motor_dof] = 0.01, 0.1
        data.qpos[idx.wrist_qpos], data.qvel[idx.wrist_dof] = -0.02, 0.3
        mujoco.mj_forward(mw, data)
        full = np.zeros((mw.nv, mw.nv))
        mujoco.mj_fullM(mw, data, full)
        assert full[idx.wrist_dof, idx.wrist_dof] == pytest.approx(subjects.hand_inertia[w],
                                                                    rel=1e-12)
        assert full[idx.wrist_dof, idx.motor_dof] == 0.0       # two chains
        # q_g = 0.02 - 0.01, qd_g = -0.3 - 0.1: the grip actuator's force on the hand
        f_g = data.actuator_force[idx.grip_actuator]
        want = -subjects.grip_stiffness[w] * 0.01 - subjects.grip_damping[w] * (-0.4)
        assert f_g == pytest.approx(want, rel=1e-12)
        assert data.sensordata[idx.grip_force_adr] == f_g
        assert data.qfrc_spring[idx.wrist_dof] == pytest.approx(
            subjects.wrist_stiffness[w] * 0.02, rel=1e-12)
        assert data.qfrc_damper[idx.wrist_dof] == pytest.approx(
            -subjects.wrist_damping[w] * 0.3, rel=1e-12)
        np.testing.assert_array_equal(mw.tendon_actfrcrange[idx.wrist_tendon],
                                      [-subjects.max_torque[w], subjects.max_torque[w]])


def test_muscle_actuators_apply_eq_H3_at_every_state(subject_cfg):
    """MuJoCo's two muscle actuators on the hand are eq. (H3) of wristsim.sim.human.

    In a batch of three different subjects, at random wrist states and random commands (some
    beyond the saturation), the net muscle torque on the hand, ``-qfrc_actuator[wrist]`` (the
    hinge measures minus the wrist angle in both scenes; in the open one the grip is relaxed,
    so that only the muscles act on it), equals :meth:`MuscleCommand.torque` at the world's
    wrist angle and velocity: the impedance about the equilibrium is computed by MuJoCo from
    the current state, with the world's ``K_c, B_c`` and ``max_torque``. Both sides add the
    same few products of O(10 Nm) terms: 1e3 ulps of the largest term bounds their
    difference.
    """
    model = build_model(subject_cfg, "scene")
    idx = WristModel(model)
    subjects = sample_subjects(np.random.default_rng(8), 3, "impaired")
    b = mjbatch.Batch(model, 3, 1)
    set_subject_parameters(b, subjects)
    qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    qfrc_actuator = b.bind("qfrc_actuator")   # an output: registered before the calls
    rng = np.random.default_rng(9)
    saturated = 0
    for _ in range(200):
        qpos[:, idx.wrist_qpos] = rng.uniform(-1.0, 1.0, 3)
        qvel[:, idx.wrist_dof] = rng.uniform(-5.0, 5.0, 3)
        if idx.open_chain:      # the grip relaxed (the handler with the hand), so that the
            qpos[:, idx.motor_qpos] = -qpos[:, idx.wrist_qpos]  # wrist hinge carries the
            qvel[:, idx.motor_dof] = -qvel[:, idx.wrist_dof]    # muscles alone
        else:
            qpos[:, idx.grip_qpos] = rng.uniform(-0.1, 0.1, 3)
        command = MuscleCommand(
            feedforward=rng.uniform(-3.0, 3.0, 3), activation=rng.uniform(0.0, 1.5, 3),
            equilibrium=rng.uniform(-1.0, 1.0, 3), equilibrium_velocity=rng.uniform(-4, 4, 3),
            stiffness=subjects.cocontraction_stiffness, damping=subjects.cocontraction_damping,
            max_torque=subjects.max_torque)
        idx.set_muscle_command(ctrl, command)
        b.forward()
        got = -qfrc_actuator[:, idx.wrist_dof]
        q_w, qd_w = idx.wrist_angle(qpos), idx.wrist_velocity(qvel)
        want = command.torque(q_w, qd_w)
        scale = np.max(np.abs(command.drive) + command.activation * (
            command.stiffness * np.abs(q_w) + command.damping * np.abs(qd_w)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e3 * EPS * scale)
        saturated += int(np.sum(np.abs(want) == subjects.max_torque))
    assert saturated > 10                          # the clamp was exercised


def test_set_subject_parameters_checks(cfg):
    rig = build_model(cfg, "rig")
    with pytest.raises(ModelError, match="no subject"):
        set_subject_parameters(rig, nominal_subjects())
    scene = build_model(cfg, "scene")
    with pytest.raises(ValueError, match="2 subjects for 1"):
        set_subject_parameters(scene, nominal_subjects(n=2))
    with pytest.raises(TypeError):
        set_subject_parameters(object(), nominal_subjects())


def test_accessors_work_on_batch_arrays(cfg):
    model = build_model(cfg, "scene")
    idx = WristModel(model)
    b = mjbatch.Batch(model, 3, 1)
    qpos = b.bind("qpos")
    qpos[:, idx.motor_qpos] = [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(idx.handler_angle(qpos), [0.1, 0.2, 0.3])
    b.forward()
    assert idx.flange_torque(b.bind("sensordata")).shape == (3,)


def test_python_control_callback_gives_a_clear_error(cfg):
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        with pytest.raises(ModelError, match="mjcb_control"):
            build_model(cfg, "rig")
    finally:
        mujoco.set_mjcb_control(None)
    assert build_model(cfg, "rig").nq == 1
