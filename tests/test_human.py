"""The human motor model: minimum-jerk plans, reaching, fighting a stiff robot, determinism."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest
from conftest import FIRST_READING, GAME_TASK, HEALTHY_FIRST_READING
from scipy import linalg, optimize

from wristsim.config import load_config
from wristsim.sim.engine import SceneBatch
from wristsim.sim.human import (
    MIN_REACTION_TIME,
    REFERENCE_AMPLITUDE,
    SCATTER_DRAWS,
    HumanModel,
    HumanOptions,
    minimum_jerk,
)
from wristsim.sim.mjcf import build_model
from wristsim.sim.model import WristModel, set_subject_parameters
from wristsim.sim.populations import load_population, nominal_subjects, sample_subjects
from wristsim.sim.subjects import Subjects

CFG = load_config(FIRST_READING)
TARGET = CFG.task.target_flexion          # 0.8 rad
TOL = CFG.task.tolerance                  # 0.08 rad half-band
TICK = 1.0 / CFG.control.rate_hz          # the human is evaluated once per controller tick
DT = 1.0e-3                               # plant integration step of the numpy tests


def _with(subjects: Subjects, **fields: float) -> Subjects:
    values = subjects.to_dict()
    for name, value in fields.items():
        values[name] = np.full(len(subjects), value)
    return Subjects(**values)


def _s_at(fraction: float) -> float:
    """Normalized time at which the rest-to-rest minimum-jerk profile reaches ``fraction``."""
    return optimize.brentq(lambda s: 10 * s**3 - 15 * s**4 + 6 * s**5 - fraction, 0.0, 1.0,
                           xtol=1e-14)


def _simulate(subjects, *, j_robot=CFG.rig.handler_inertia, k_env=0.0, options=None, seed=0,
              t_end=4.0, target=TARGET, watch=None):
    """Rigid hand + robot inertia, passive wrist, an environment spring; the human's command
    at TICK (held), its torque (eq. (H3), the impedance on the current state) at every DT.

    ``J q'' = tau - (k_w + k_env) q - b_w q'``, semi-implicit Euler at DT.
    Returns the first time each world is inside the band, the angles and the torques; with a
    list ``watch``, every tick appends ``(q, plan endpoint, corrections so far, plan duration)``.
    """
    n = len(subjects)
    human = HumanModel(subjects, np.random.default_rng(seed), options)
    j = subjects.hand_inertia + j_robot
    q, qd = np.zeros(n), np.zeros(n)
    every = round(TICK / DT)
    steps = round(t_end / DT)
    reach = np.full(n, np.nan)
    qs, taus = np.empty((steps, n)), np.empty((steps, n))
    for k in range(steps):
        if k % every == 0:
            command = human(k * DT, q, target, np.abs(q - target) <= TOL)
            if watch is not None:
                watch.append((q.copy(), human._xe.copy(), human.corrections.copy(),
                              human._T.copy()))
        tau = command.torque(q, qd)
        acc = (tau - (subjects.wrist_stiffness + k_env) * q - subjects.wrist_damping * qd) / j
        qd = qd + DT * acc
        q = q + DT * qd
        inside = (np.abs(q - target) <= TOL) & np.isnan(reach)
        reach[inside] = (k + 1) * DT
        qs[k], taus[k] = q, tau
    return reach, qs, taus, human


# -- minimum jerk ----------------------------------------------------------------------------

def test_minimum_jerk_rest_to_rest_is_flash_hogan():
    s = np.linspace(0.0, 1.0, 101)
    x = minimum_jerk(s * 0.5, 0.0, 0.5, 0.2, 0.0, 0.0, 1.0)[0]
    np.testing.assert_allclose(x, 0.2 + 0.8 * (10 * s**3 - 15 * s**4 + 6 * s**5),
                               rtol=0, atol=8 * np.finfo(float).eps)


def test_minimum_jerk_boundary_conditions_and_derivatives():
    x0, v0, a0, xe, t0, T = 0.3, -1.2, 4.0, -0.7, 1.0, 0.4
    x, xd, xdd = minimum_jerk(np.array([t0, t0 + T, t0 + 2 * T]), t0, T, x0, v0, a0, xe)
    np.testing.assert_allclose([x[0], xd[0], xdd[0]], [x0, v0, a0], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose([x[1], xd[1], xdd[1]], [xe, 0, 0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal([x[2], xd[2], xdd[2]], [xe, 0.0, 0.0])
    # central differences: truncation h^2/6 max|f'''| plus round-off eps max|f| / h
    h = 1e-5
    t = np.linspace(t0 + 0.01, t0 + T - 0.01, 50)
    xp, xdp, _ = minimum_jerk(t + h, t0, T, x0, v0, a0, xe)
    xm, xdm, _ = minimum_jerk(t - h, t0, T, x0, v0, a0, xe)
    _, xd_, xdd_ = minimum_jerk(t, t0, T, x0, v0, a0, xe)
    tt = np.linspace(t0, t0 + T, 2001)
    jerk = np.gradient(minimum_jerk(tt, t0, T, x0, v0, a0, xe)[2], tt)
    snap = np.gradient(jerk, tt)
    eps = np.finfo(float).eps
    np.testing.assert_allclose((xp - xm) / (2 * h), xd_, rtol=0,
                               atol=2 * (h**2 / 6 * np.abs(jerk).max() + eps * 2 / h))
    np.testing.assert_allclose((xdp - xdm) / (2 * h), xdd_, rtol=0,
                               atol=2 * (h**2 / 6 * np.abs(snap).max() + eps * 50 / h))


# -- reaching with a transparent robot -------------------------------------------------------

def test_adapted_noise_free_subject_follows_its_plan():
    # With the exact internal model (J_load = the robot's inertia) and no noise, feedforward
    # cancels the plant in continuous time: q = x. Sampling at TICK with a zero-order hold delays
    # the torque by TICK/2 on average; integration adds DT. The band is entered when the plan
    # reaches (A - tol)/A of the amplitude: t = RT + s* T(A), to within TICK + DT.
    subjects = _with(nominal_subjects(HEALTHY_FIRST_READING), noise_coefficient=0.0)
    j_robot = CFG.rig.total_inertia
    reach, qs, _, _ = _simulate(subjects, j_robot=j_robot,
                                options=HumanOptions(load_inertia=j_robot))
    t_ideal = subjects.reaction_time[0] + _s_at((TARGET - TOL) / TARGET) * \
        subjects.movement_duration[0] * (TARGET / REFERENCE_AMPLITUDE) ** 0.5
    assert abs(reach[0] - t_ideal) <= TICK + DT
    assert qs[-1, 0] == pytest.approx(TARGET, abs=TOL / 10)


def test_healthy_subjects_reach_within_a_second():
    # Relaxed (naive: J_load = 0), noisy subjects with the handler's inertia only. The plan
    # ends at RT + T(A); the ideal entry is at RT + s* T with s* = 0.69, so the unmodelled
    # inertia may cost up to (1 - s*) T of lag; RT + T <= 0.3 + 0.8 s for this population.
    subjects = sample_subjects(np.random.default_rng(1), 200, HEALTHY_FIRST_READING)
    reach, qs, _, human = _simulate(subjects, t_end=2.0)
    assert not np.isnan(reach).any()
    plan_end = subjects.reaction_time + subjects.movement_duration
    assert np.all(reach <= plan_end)
    assert reach.max() < 1.0
    assert np.median(reach) < 0.7
    # they stay on target: within the band at the end, no worse than one band of overshoot
    assert np.all(np.abs(qs[-1] - TARGET) <= TOL)
    assert qs.max() < TARGET + 2 * TOL
    assert human.corrections.max() <= 1


def test_nothing_happens_before_the_reaction_time():
    subjects = nominal_subjects(HEALTHY_FIRST_READING)
    human = HumanModel(subjects, np.random.default_rng(0))
    rt = subjects.reaction_time[0]
    for t in np.arange(0.0, rt, TICK):
        assert human(t, 0.0, TARGET, False).torque(0.0, 0.0)[0] == 0.0   # resting at 0
    assert human(rt + 0.05, 0.0, TARGET, False).torque(0.0, 0.0)[0] > 0.0


# -- fighting the robot ----------------------------------------------------------------------

def test_a_stiff_environment_slows_but_does_not_stop_the_subject():
    subjects = nominal_subjects(HEALTHY_FIRST_READING)
    free, _, _, _ = _simulate(subjects)
    k_env = 5.0
    stiff, _, taus, human = _simulate(subjects, k_env=k_env, t_end=10.0)
    assert np.isfinite(stiff[0]) and stiff[0] > free[0] + subjects.visual_delay[0]
    assert human.corrections[0] >= 1                          # it re-planned to get there
    # static torque needed at the band's near edge: (k_w + k_env) (target - tol)
    need = (subjects.wrist_stiffness[0] + k_env) * (TARGET - TOL)
    assert np.abs(taus).max() >= need
    assert np.abs(taus).max() <= subjects.max_torque[0]


def test_saturation_at_max_voluntary_torque():
    subjects = _with(nominal_subjects(HEALTHY_FIRST_READING), max_torque=0.5)
    reach, _, taus, _ = _simulate(subjects, k_env=5.0, t_end=4.0)
    assert np.abs(taus).max() == pytest.approx(0.5)
    # 0.5 Nm cannot hold (k_w + k_env)(target - tol) = 4.5 Nm: the band is never reached
    assert np.isnan(reach[0])


# -- determinism -----------------------------------------------------------------------------

def test_same_generator_same_torques():
    subjects = sample_subjects(np.random.default_rng(2), 8, "impaired")
    a = _simulate(subjects, seed=5, t_end=1.5)[2]
    b = _simulate(subjects, seed=5, t_end=1.5)[2]
    c = _simulate(subjects, seed=6, t_end=1.5)[2]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_rejects_a_legacy_random_state():
    with pytest.raises(TypeError):
        HumanModel(nominal_subjects(), np.random.RandomState(0))  # type: ignore[arg-type]


# -- in the MuJoCo scene ---------------------------------------------------------------------

def _scene_run(subjects, t_end=2.0):
    model = build_model(CFG, "scene")
    set_subject_parameters(model, subjects)
    idx = WristModel(model)
    data = mujoco.MjData(model)
    human = HumanModel(subjects, np.random.default_rng(0))
    dt = model.opt.timestep
    every = round(TICK / dt)
    reach, qmax = np.nan, 0.0
    for k in range(round(t_end / dt)):
        if k % every == 0:   # motor at zero torque; the marker shows the handler angle
            q_marker = idx.handler_angle(data.qpos)
            command = human(data.time, idx.wrist_angle(data.qpos), TARGET,
                            abs(q_marker - TARGET) <= TOL)
            idx.set_muscle_command(data.ctrl, command)
        mujoco.mj_step(model, data)
        q = idx.handler_angle(data.qpos)
        qmax = max(qmax, abs(q))
        if np.isnan(reach) and abs(q - TARGET) <= TOL:
            reach = data.time
    warnings = [data.warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING.value)]
    return reach, qmax, idx.handler_angle(data.qpos), warnings


def test_scene_subject_reaches_with_the_motor_off():
    subjects = nominal_subjects(HEALTHY_FIRST_READING)
    reach, _, q_end, warnings = _scene_run(subjects)
    # robot inertia here: handler + reflected rotor (1.7e-3 kg m^2), plus the rig's damping
    assert reach < subjects.reaction_time[0] + subjects.movement_duration[0] < 1.0
    assert abs(q_end - TARGET) <= TOL
    assert not any(warnings)


def test_extreme_impaired_subject_is_stable_in_the_scene():
    # The stiffest hand: lightest, with the highest co-contraction and grip (the corner where a
    # per-tick hold of the impedance reached K_c h^2 / J_hand = 1 at 100 Hz).
    pop = load_population("impaired").parameters
    worst = {name: pop[name].hi for name in
             ("cocontraction_stiffness", "cocontraction_damping", "grip_stiffness",
              "noise_coefficient")}
    worst["hand_inertia"] = pop["hand_inertia"].lo
    subjects = _with(nominal_subjects("impaired"), **worst)
    # long enough to reach: impaired's timing is the calibrated healthy one's times its ratios
    # (reaction ~0.56 s, a 0.8 rad movement ~2.8 s)
    reach, qmax, _, warnings = _scene_run(subjects, t_end=6.0)
    assert not any(warnings)
    assert qmax < CFG.rig.range_of_motion
    assert np.isfinite(reach)


def test_movement_scatter_is_drawn_per_world_at_reset():
    """Aim, reaction and duration of the first primary follow 1b. with the reset's draws.

    The draws are the scatter generator's first ``3 * SCATTER_DRAWS`` normals per world in
    (movement, kind) order; an independent generator with the same seed reproduces them, and
    the plan must then be exactly the documented one (up to float rounding).
    """
    n = 5
    subjects = _with(nominal_subjects(HEALTHY_FIRST_READING, n=n), aim_gain=0.9, aim_scatter=0.04,
                     reaction_scatter=0.05, duration_scatter=0.3)
    human = HumanModel(subjects, np.random.default_rng(0),
                       scatter_rng=np.random.default_rng(42))
    z = np.random.default_rng(42).standard_normal((SCATTER_DRAWS, 3, n))[0]   # movement 0
    human(0.0, np.zeros(n), TARGET, False)
    onset = np.maximum(MIN_REACTION_TIME, subjects.reaction_time + 0.05 * z[1])
    np.testing.assert_allclose(human._onset, onset, rtol=0, atol=1e-15)
    human(1.0, np.zeros(n), TARGET, True)      # after every onset, no correction
    aim = 0.9 * TARGET + 0.04 * z[0]
    np.testing.assert_allclose(human._xe, aim, rtol=0, atol=1e-15)
    o = human.options
    duration = np.maximum(o.min_duration, subjects.movement_duration
                          * (np.abs(aim) / REFERENCE_AMPLITUDE) ** o.duration_exponent
                          * np.exp(0.3 * z[2]))
    np.testing.assert_allclose(human._T, duration, rtol=1e-12)
    assert np.all(human.primaries == 1)


def test_movement_scatter_has_the_subjects_spread():
    """Across 4000 worlds of one subject, the endpoints' sd is ``aim_scatter``.

    The sample sd of n normal draws has relative sd ``1/sqrt(2 (n-1))`` = 1.1 %; 5 of those
    bound a false alarm below 1e-6. Subjects without scatter draw nothing: their motor noise is
    that of a model built without a scatter generator.
    """
    n = 4000
    subjects = _with(nominal_subjects(HEALTHY_FIRST_READING, n=n), aim_scatter=0.05)
    human = HumanModel(subjects, np.random.default_rng(1), scatter_rng=np.random.default_rng(2))
    human(0.0, np.zeros(n), TARGET, False)
    human(1.0, np.zeros(n), TARGET, True)
    assert abs(human._xe.std(ddof=1) / 0.05 - 1) < 5 / np.sqrt(2 * (n - 1))
    assert abs(human._xe.mean() - TARGET) < 5 * 0.05 / np.sqrt(n)
    plain = nominal_subjects(HEALTHY_FIRST_READING, n=3)
    a = HumanModel(plain, np.random.default_rng(7), scatter_rng=np.random.default_rng(8))
    b = HumanModel(plain, np.random.default_rng(7))
    for t in (0.0, 0.5, 1.0):
        np.testing.assert_array_equal(a(t, np.zeros(3), TARGET, False).torque(0.0, 0.0),
                                      b(t, np.zeros(3), TARGET, False).torque(0.0, 0.0))


def test_worlds_without_reaction_scatter_keep_their_reaction_time_exactly():
    """The reaction clamp (``MIN_REACTION_TIME``) belongs to scattered reactions only: a world
    without reaction scatter reacts after its own ``reaction_time``, whatever its batch-mates."""
    base = nominal_subjects(n=2)
    subjects = Subjects(**{**base.to_dict(), "reaction_time": [0.01, 0.01],
                           "reaction_scatter": [0.0, 0.05]})
    human = HumanModel(subjects, np.random.default_rng(0), scatter_rng=np.random.default_rng(1))
    human(0.0, np.zeros(2), TARGET, False)
    assert human._onset[0] == 0.01
    assert human._onset[1] >= MIN_REACTION_TIME


# -- the hand's impedance is continuous ------------------------------------------------------

#: Inertia given to the handler and the forearm to hold them still [kg m^2] (see below).
J_FIXED = 1.0e6


def _euler_hand(J, k, b_joint, b_actuator, dt, n_steps, theta0):
    """The hand's free response under MuJoCo's semi-implicit Euler step, at every step [rad].

    ``v' = (J v - dt (k theta + b_actuator v)) / (J + dt b_joint)``, ``theta' = theta + dt v'``:
    the joint dampers (grip, wrist) implicit, the actuator's damping (co-contraction) explicit,
    the springs at the step's start (MuJoCo's ``Euler`` integrator).
    """
    a = -dt * k / (J + dt * b_joint)
    c = (J - dt * b_actuator) / (J + dt * b_joint)
    step = np.array([[1.0 + dt * a, dt * c], [a, c]])
    x, out = np.array([theta0, 0.0]), np.empty(n_steps + 1)
    out[0] = theta0
    for i in range(n_steps):
        x = step @ x
        out[i + 1] = x[0]
    return out


def _held_impedance_hand(J, k_passive, b_passive, K_c, B_c, h, n_ticks, theta0):
    """The same hand with the co-contraction held over each tick (the sampled-data loop of a
    per-tick human), exactly: ``x_{k+1} = (Phi - Gamma [K_c, B_c]) x_k`` with ``Phi, Gamma``
    the zero-order-hold discretization of the passive hand over ``h`` [rad], at the ticks."""
    a = np.array([[0.0, 1.0, 0.0], [-k_passive / J, -b_passive / J, 1.0 / J], [0.0, 0.0, 0.0]])
    m = linalg.expm(a * h)
    closed = m[:2, :2] - m[:2, 2:] @ np.array([[K_c, B_c]])
    x, out = np.array([theta0, 0.0]), np.empty(n_ticks + 1)
    out[0] = theta0
    for i in range(n_ticks):
        x = closed @ x
        out[i + 1] = x[0]
    return out


@pytest.mark.parametrize("form", ["open", "welded"])
@pytest.mark.parametrize("timestep", [1.0e-3, 5.0e-4])
def test_hand_impedance_is_continuous_on_a_fixed_handler(timestep, form):
    """The hand alone, co-contracted at the population's bound, decays as the continuous
    2nd-order system does, to within the physics step's own error; a per-tick hold does not.

    Fixture: the scene of the defaults (100 Hz ticks), the handler and the forearm given
    ``J_FIXED`` so that they stay put (with the hand's torque ``|tau| <= tau_w`` on them they turn
    by at most ``tau_w t^2 / (2 J_FIXED)`` ~ 1e-7 rad in the window), the subject the impaired
    population's corner of the hand's own sampled loop: lightest hand, largest co-contraction
    stiffness and damping (``K_c h^2 / J_hand`` = 1.0, ``B_c h / J_hand`` = 0.75), grip and
    passive wrist at their lower bounds (so that the co-contraction dominates), no noise and no
    scatter. The human model holds the target 0 at full co-contraction (its command: no torque
    at ``q = 0``, level 1) while the hand is released from ``theta0`` at rest, and its command
    is written each tick through :meth:`WristModel.set_muscle_command` as in the simulator.

    Reference: ``J theta'' + b theta' + k theta = 0`` with ``k = k_g + k_w + K_c``,
    ``b = b_g + b_w + B_c``: ``theta = theta0 e^(-s t) (cos w t + s/w sin w t)``, ``s = b/(2J)``,
    ``w = sqrt(k/J - s^2)``.

    Tolerance: MuJoCo's semi-implicit Euler at ``dt`` integrates that system with a first-order
    error; its exact step map (:func:`_euler_hand`) departs from the continuous solution by
    ``e_dt`` = max over the ticks (4.2e-3 rad of theta0 = 0.1 rad at 1 ms, half that at
    0.5 ms: first order in ``dt``). Allowed: ``e_dt`` + 1e-6 rad (the fixture's motion, above,
    and the round-off of a mass matrix conditioned ~1e9: MuJoCo and the map agree to ~1e-9).

    The old per-tick hold (the impedance evaluated at the tick and held, a sampled-data loop)
    departs by ``e_hold`` (:func:`_held_impedance_hand`, exact): 3.6e-2 rad, more than 8 times
    the tolerance at 1 ms. A second world runs that hold in the same fixture (the command's
    torque at the tick's state, written as an open-loop torque) and must fail the check.
    In the open scene (``sim.scene = "open"``) the grip is an actuator on a tendon: its damping
    is integrated explicitly, with the co-contraction's, and the forearm is fixed by the tree.
    """
    cfg = load_config(overrides={"sim.timestep": timestep, "sim.scene": form})
    pop = load_population("impaired").parameters
    lo = {name: pop[name].lo for name in ("hand_inertia", "grip_stiffness", "grip_damping",
                                          "wrist_stiffness", "wrist_damping")}
    hi = {name: pop[name].hi for name in ("cocontraction_stiffness", "cocontraction_damping")}
    subjects = _with(nominal_subjects("impaired", n=2), **lo, **hi, noise_coefficient=0.0,
                     aim_gain=1.0, aim_scatter=0.0, reaction_scatter=0.0, duration_scatter=0.0)
    J, K_c, B_c = lo["hand_inertia"], hi["cocontraction_stiffness"], hi["cocontraction_damping"]
    k_p = lo["grip_stiffness"] + lo["wrist_stiffness"]      # the passive hand [Nm/rad]
    b_p = lo["grip_damping"] + lo["wrist_damping"]           # [Nms/rad]
    b_grip_actuator = lo["grip_damping"] if form == "open" else 0.0   # explicit in Euler
    h, theta0, n_ticks = cfg.control.period, 0.1, 30
    assert K_c * h**2 / J == pytest.approx(1.0) and B_c * h / J == pytest.approx(0.75)

    scene = SceneBatch(cfg, "scene", 2, subjects)
    idx = scene.idx
    inertia = scene.batch.expand("body_inertia")
    inertia[:, idx.handler_body] = J_FIXED
    inertia[:, idx.forearm_body] = J_FIXED
    scene.batch.set_const()
    human = HumanModel(subjects, np.random.default_rng(0))
    o = human.options
    k0 = int(np.ceil((subjects.reaction_time[0] + o.min_duration) / h)) + 1   # plan at rest
    theta = np.empty((n_ticks + 1, 2))
    for k in range(k0 + n_ticks + 1):
        if k == k0:   # release the hand from theta0 at rest; handler and forearm at 0
            if not idx.open_chain:
                scene.qpos[:, idx.grip_qpos] = theta0
            scene.qpos[:, idx.wrist_qpos] = -theta0
        q_w, qd_w = idx.wrist_angle(scene.qpos), idx.wrist_velocity(scene.qvel)
        command = human(k * h, q_w, 0.0, True)
        if k >= k0:
            theta[k - k0] = q_w
            np.testing.assert_array_equal(command.activation, 1.0)
            np.testing.assert_array_equal(command.drive, 0.0)
        if k == k0 + n_ticks:
            break
        idx.set_muscle_command(scene.ctrl, command)                     # world 0: as simulated
        idx.set_muscle_torque(scene.ctrl[1], command.torque(q_w, qd_w)[1])  # world 1: held
        scene.hold([0, 1])
    assert not scene.warning_counts().any()

    t = np.arange(n_ticks + 1) * h
    s = (b_p + B_c) / (2 * J)
    w = np.sqrt((k_p + K_c) / J - s**2)
    continuous = theta0 * np.exp(-s * t) * (np.cos(w * t) + s / w * np.sin(w * t))
    n_sub = round(h / cfg.sim.timestep)
    euler = _euler_hand(J, k_p + K_c, b_p - b_grip_actuator, B_c + b_grip_actuator,
                        cfg.sim.timestep, n_ticks * n_sub, theta0)
    e_dt = np.abs(euler[::n_sub] - continuous).max()
    tolerance = e_dt + 1.0e-6
    held = _held_impedance_hand(J, k_p, b_p, K_c, B_c, h, n_ticks, theta0)
    e_hold = np.abs(held - continuous).max()
    # the integrator's error: first order in dt, a few % of theta0 per ms (measured 4.2 %)
    assert e_dt <= 0.05 * theta0 * cfg.sim.timestep / 1.0e-3
    # the hold departs by more than 8 tolerances in the welded scene (measured 8.5 at 1 ms) and
    # 7 in the open one (7.5: the grip's explicit damping adds 14 % to e_dt); the check below
    # needs 4
    assert e_hold > (8 if form == "welded" else 7) * tolerance

    np.testing.assert_allclose(theta[:, 0], continuous, rtol=0, atol=tolerance)
    assert np.abs(theta[:, 1] - continuous).max() > 4 * tolerance   # the hold is caught


# -- impedance adaptation (3b.) ------------------------------------------------------------

def _adapting(g_s=0.2, alarm=0.5, relax=0.4, v_corr=1e3):
    from dataclasses import replace

    s = sample_subjects(np.random.default_rng(0), 1, "healthy")
    one = np.ones(1)
    s = replace(s, settled_cocontraction=g_s * one, alarm_speed=alarm * one,
                relax_time=relax * one, correction_speed=v_corr * one,
                noise_coefficient=0.0 * one, aim_gain=one,
                aim_scatter=0.0 * one, reaction_scatter=0.0 * one, duration_scatter=0.0 * one)
    return HumanModel(s, np.random.default_rng(1))


def _reach_and_settle(h, dt=0.01, target=0.3, ticks=400):
    """Drive ``h`` to ``target`` with the wrist following its plan exactly; returns the
    final angle and each tick's co-contraction level."""
    q, levels = 0.0, []
    for k in range(ticks):
        cmd = h(k * dt, q, target, abs(q - target) < 0.01)
        q = float(h.plan(k * dt)[0][0])
        levels.append(float(cmd.activation[0]))
    return q, levels


def test_cocontraction_relaxes_once_settled_and_rises_when_the_handler_oscillates():
    """Eq. (H4): full during the movement; at g_s once the plan is over and the wrist still;
    back to full at the first tick the wrist moves faster than alarm_speed; then
    g_s + (1 - g_s) exp(-t / T_relax) exactly (tick period 10 ms)."""
    h, dt, target = _adapting(), 0.01, 0.3
    q, levels = _reach_and_settle(h, dt, target)
    onset, plan_end = h._t0[0], h._t0[0] + h._T[0]   # the primary (no correction was needed)
    assert h.corrections[0] == 0
    moving = [lv for k, lv in enumerate(levels) if onset + dt <= k * dt < plan_end - dt]
    assert moving and np.allclose(moving, 1.0)
    assert levels[-1] == pytest.approx(0.2)
    # an oscillation: 0.02 rad in one tick is 2 rad/s > 0.5 rad/s
    k0 = len(levels)
    cmd = h(k0 * dt, q + 0.02, target, True)
    assert cmd.activation[0] == pytest.approx(1.0)
    for j in range(1, 60):                    # still again: relaxes exponentially
        cmd = h((k0 + j) * dt, q + 0.02, target, True)
        expect = 0.2 + 0.8 * np.exp(-j * dt / 0.4)
        assert cmd.activation[0] == pytest.approx(expect, rel=1e-9)


def test_slow_drift_below_the_alarm_speed_does_not_stiffen():
    """A settled wrist creeping at 0.3 rad/s (below alarm_speed 0.5) stays at g_s."""
    h, dt, target = _adapting(), 0.01, 0.3
    q, levels = _reach_and_settle(h, dt, target)
    for j in range(50):
        cmd = h((len(levels) + j) * dt, q + 0.003 * j, target, True)
    assert cmd.activation[0] == pytest.approx(0.2)


def test_an_error_restiffens_a_relaxed_hand():
    """Eq. (H4)'s error alarm: the wrist still (no speed alarm) and the marker out of the band,
    creeping at 0.05 rad/s (faster than correction_speed: no correction), the settled hand
    stays at g_s for one visual delay, then holds full co-contraction while the marker stays
    out; back in the band it relaxes as g_s + (1 - g_s) exp(-t / T_relax) exactly."""
    h, dt, target = _adapting(v_corr=0.01), 0.01, 0.3
    q, levels = _reach_and_settle(h, dt, target)
    k0, delay = len(levels), float(h.subjects.visual_delay[0])
    assert levels[-1] == pytest.approx(0.2)
    out = []
    for j in range(40):
        cmd = h((k0 + j) * dt, q, target, False, marker=q + 0.02 + 0.0005 * j)
        out.append(float(cmd.activation[0]))
    late = [lv for j, lv in enumerate(out) if j * dt >= delay + 1e-9]
    early = [lv for j, lv in enumerate(out) if j * dt < delay - 1e-9]
    assert early and np.allclose(early, 0.2, rtol=1e-6)
    assert late and np.all(np.array(late) == 1.0)
    assert h.corrections[0] == 0
    for j in range(1, 60):
        cmd = h((k0 + 39 + j) * dt, q, target, True, marker=q)
        assert cmd.activation[0] == pytest.approx(0.2 + 0.8 * np.exp(-j * dt / 0.4), rel=1e-9)


def test_a_correction_waits_for_a_marker_at_rest_not_a_turning_point():
    """4.'s ``correction_speed`` (0.02 rad/s): a marker out of the band that moves at
    0.1 rad/s, stops for one tick (a bounce's turning point) and comes back gets no
    correction; held still, it gets one at the first tick it has been slower than
    correction_speed for a visual delay, moving the plan's endpoint by the error there."""
    h, dt, target = _adapting(v_corr=0.02), 0.01, 0.3
    q, levels = _reach_and_settle(h, dt, target)
    k0, delay = len(levels), float(h.subjects.visual_delay[0])
    path = ([0.02 + 0.001 * j for j in range(31)] + [0.05]
            + [0.05 - 0.001 * j for j in range(1, 21)])       # out, a still tick, back to 0.03
    still_from = len(path) - 1                             # the last moving tick
    path += [0.03] * 60
    xe = float(h._xe[0])
    for j, dm in enumerate(path):
        h((k0 + j) * dt, q, target, False, marker=q + dm)
        due = (j - still_from) * dt >= delay - 1e-9
        assert h.corrections[0] == int(due), (j, dm)
        if due:
            break
    assert due
    gain = float(h.subjects.correction_gain[0])
    assert float(h._xe[0]) == pytest.approx(xe + gain * (target - (q + 0.03)), abs=1e-12)


def test_a_lightly_damped_handler_costs_a_relaxed_hand_time():
    """3b. in MuJoCo on the game's task, K_y 0.5 Nm/rad: a hand that relaxes to 20 % once
    settled (alarm at 0.3 rad/s) overshoots on a lightly damped handler (B_y 0.05 Nms/rad),
    restiffens on the speed and on the error, and corrects: the same 100 subjects and seeds
    take longer than on a damped one (B_y 0.5), the paired mean difference of ``T_total``
    positive by more than three of its standard errors. A fully co-contracted hand is not
    slowed (the light handler only speeds it): the difference is negative. (Over 6 other
    seeds of subjects and movements the relaxed hand's lies 4.0-5.0 standard errors above 0;
    without the error alarm of eq. (H4) it was 1.6-2.0 standard errors in three draws.)"""
    from dataclasses import replace

    from wristsim.sim.movements import run_movements

    cfg = load_config(GAME_TASK)
    n = 100
    base, one = _game_subjects(n)
    relaxed = replace(base, settled_cocontraction=0.2 * one, alarm_speed=0.3 * one)
    both = base.take(np.r_[np.arange(n), np.arange(n)])
    both = replace(both, settled_cocontraction=np.r_[relaxed.settled_cocontraction, one],
                   alarm_speed=np.r_[relaxed.alarm_speed, base.alarm_speed])
    T = {}
    for B in (0.05, 0.5):
        r = run_movements(cfg, np.full(2 * n, B), np.full(2 * n, 0.5), both,
                          [(7, i % n) for i in range(2 * n)], record=False)
        assert np.all(r.metrics.completed)
        T[B] = r.metrics.T_total
    d = T[0.05] - T[0.5]
    d_relaxed, d_full = d[:n], d[n:]
    assert d_relaxed.mean() > 3 * d_relaxed.std(ddof=1) / np.sqrt(n), d_relaxed.mean()
    assert d_full.mean() < 0, d_full.mean()


def _far_exits(r, cfg, n: int) -> np.ndarray:
    """Per world of ``r`` (a run_movements result), the exits from the final band through its
    far edge (past it, seen from the side the hand came from) between the entry and the end."""
    counts = []
    for i in range(n):
        m = r.trace.movement(i)
        final = m["target"] == r.targets[i, 1]
        err = m["q"][final] - r.targets[i, 1]
        approach = np.sign(err[0])                       # the side the hand comes from
        inside = np.abs(err) <= cfg.task.tolerance
        after = np.flatnonzero(inside)[0]
        leave = np.flatnonzero(inside[after:-1] & ~inside[after + 1:]) + after + 1
        counts.append(int(np.sum(approach * err[leave] < 0)))
    return np.array(counts)


def _paired_far_exits(cfg, B: float, K: float, first, second, seed: int) -> np.ndarray:
    """Per world, the far-edge exits (:func:`_far_exits`) of subjects ``first`` less those of
    ``second``, the same worlds' seeds ``(seed, i)``, at gains ``B`` [Nms/rad], ``K``
    [Nm/rad]; every movement must complete."""
    from wristsim.sim.movements import run_movements

    counts = []
    for subjects in (first, second):
        n = len(subjects)
        r = run_movements(cfg, np.full(n, B), np.full(n, K), subjects,
                          [(seed, i) for i in range(n)])
        assert np.all(r.metrics.completed)
        counts.append(_far_exits(r, cfg, n))
    return counts[0] - counts[1]


def _game_subjects(n: int) -> tuple[Subjects, np.ndarray]:
    """``n`` subjects of the shipped population (seed 0) for the game's task, whose drawn
    targets carry the scatter (no aim scatter, aim gain 1), and a vector of ones."""
    from dataclasses import replace

    one = np.ones(n)
    base = sample_subjects(np.random.default_rng(0), n, "healthy")
    return replace(base, aim_gain=one, aim_scatter=0 * one), one


def test_a_relaxed_hand_overshoots_on_a_lightly_damped_handler():
    """3b. in MuJoCo, on the game's task (preset game-task: a band of +-0.0123 rad): with full
    co-contraction throughout, a lightly damped handler (B_y 0.05 Nms/rad, K_y 0.5 Nm/rad)
    stops at the flexion target (median overshoot under a tenth of the band); a hand that
    relaxes to 15 % once settled lets it overshoot by more than half the band (median over the
    same 20 subjects and seeds; the alarm at 0.3 rad/s restiffens it)."""
    from dataclasses import replace

    from wristsim.sim.movements import run_movements

    cfg = load_config(GAME_TASK)
    n = 20
    base, one = _game_subjects(n)
    over = {}
    for g in (1.0, 0.15):
        s = replace(base, settled_cocontraction=g * one, alarm_speed=0.3 * one,
                    relax_time=one)
        r = run_movements(cfg, np.full(n, 0.05), np.full(n, 0.5), s,
                          [(2, i) for i in range(n)])
        tr = r.trace
        first = tr.target == tr.target[:, :1]
        over[g] = np.median([max(0.0, (tr.q[i][first[i] & tr.active[i]] - tr.target[i, 0]).max())
                             for i in range(n)])
    band = cfg.task.tolerance
    assert over[1.0] < 0.1 * band
    assert over[0.15] > 0.5 * band


def test_a_correction_moves_by_its_gain_times_the_visual_error():
    """4.'s ``correction_gain`` ``c``, on the rigid plant with the exact internal model and no
    noise, three worlds of one batch (``c``, ``edge_aim`` ``e``) = (1, 0), (0.5, 0), (0.5, 0.5):
    a primary that falls short of the band (aim gain 0.7) is followed by corrections, each
    moving the plan's endpoint by exactly ``c (error - e w sign(error))`` for the visual error
    it saw (the marker is the hand here), planned to last eq. (H2)'s duration for ``c`` times
    the error. ``c`` = 1 needs one correction; ``c`` = 0.5 undershoots, needs more and still
    ends in the band."""
    c = np.array([1.0, 0.5, 0.5])
    e = np.array([0.0, 0.0, 0.5])
    one = _with(nominal_subjects(HEALTHY_FIRST_READING), noise_coefficient=0.0, aim_gain=0.7)
    values = {k: np.repeat(v, 3) for k, v in one.to_dict().items()}
    subjects = Subjects(**{**values, "correction_gain": c, "edge_aim": e})
    options = HumanOptions(load_inertia=CFG.rig.total_inertia, band=TOL)
    watch: list = []
    _, qs, _, human = _simulate(subjects, j_robot=CFG.rig.total_inertia, t_end=6.0,
                                options=options, watch=watch)
    steps = np.zeros(3, dtype=int)
    for (_, xe0, n0, _), (q1, xe1, n1, T1) in itertools.pairwise(watch):
        for w in np.flatnonzero(n1 > n0):
            error = TARGET - q1[w]
            move = c[w] * (error - e[w] * TOL * np.sign(error))
            assert xe1[w] - xe0[w] == pytest.approx(move, abs=1e-12), w
            duration = subjects.movement_duration[w] * (
                c[w] * abs(error) / REFERENCE_AMPLITUDE) ** options.duration_exponent
            assert T1[w] == pytest.approx(max(options.min_duration, duration), rel=1e-12)
            steps[w] += 1
    np.testing.assert_array_equal(steps, human.corrections)
    assert np.all(np.abs(qs[-1] - TARGET) < TOL)
    assert steps[0] == 1 and steps[1] > 1 and steps[2] > 1


def test_undershooting_corrections_leave_the_band_less_on_a_damped_handler():
    """4.'s ``correction_gain`` in MuJoCo on the game's task: on a damped handler (B_y 1.0
    Nms/rad, K_y 0.3 Nm/rad) the marker lags the plan, and a correction that moves by the whole
    error it saw carries it through the band's far edge. The same 40 subjects and seeds with
    corrections of 0.6 times the error leave the final band through its far edge less often:
    the paired mean difference of the exits between the entry and the end is positive by more
    than three of its standard errors (over 36 other seeds of subjects and movements it lies
    3.1 to 8.1 standard errors above 0)."""
    from dataclasses import replace

    cfg = load_config(GAME_TASK)
    n = 40
    base, one = _game_subjects(n)
    d = _paired_far_exits(cfg, 1.0, 0.3, replace(base, correction_gain=one),
                          replace(base, correction_gain=0.6 * one), seed=3)
    assert d.mean() > 3 * d.std(ddof=1) / np.sqrt(n), d


def test_a_relaxed_hand_holds_a_soft_damped_handler_when_corrections_wait_for_rest():
    """4.'s ``correction_speed`` with 3b. in MuJoCo on the game's task. On a soft, damped
    handler (B_y 0.6 Nms/rad, K_y 0.05 Nm/rad) a relaxed hand (g_s 0.3) lets the marker creep
    towards the plan slowly; a correction planned on the creeping marker adds the rest of the
    creep to the plan and carries the marker out through the band's far edge. The same 40
    subjects and seeds (corrections of 0.6 times the error) whose corrections wait for the
    marker to rest (slower than 0.02 rad/s for a visual delay) leave through the far edge less
    often: the paired mean difference is positive by more than three of its standard errors
    (0.55 against 0.03 exits per movement; over 6 other seeds of subjects and movements it
    lies 6.0-10.1 standard errors above 0; the unit tests above pin the waiting rule itself)."""
    from dataclasses import replace

    cfg = load_config(GAME_TASK)
    n = 40
    base, one = _game_subjects(n)
    base = replace(base, correction_gain=0.6 * one, settled_cocontraction=0.3 * one,
                   alarm_speed=0.3 * one, relax_time=one)
    d = _paired_far_exits(cfg, 0.6, 0.05, replace(base, correction_speed=1e3 * one),
                          replace(base, correction_speed=0.02 * one), seed=5)
    assert d.mean() > 3 * d.std(ddof=1) / np.sqrt(n), d


# -- the felt stiffness (3c.) ----------------------------------------------------------------

def _static_handler_angle(s, x, k_exp, k_robot, inner, friction):
    """The handler angle [rad] where hand, grip and robot are at rest, for a static friction
    torque ``friction`` [Nm] behind the sensor: (H3) at ``g = 1`` on the plan's endpoint ``x``,
    the passive wrist spring, the grip spring ``k_g (q_w - q_h)``, and the robot's static law
    ``q_h = tau_g / s + f / (k_r kp)`` (admittance ``tau_g / K_y`` plus the inner loop's error
    ``(tau_g + f) / (k_r kp)``, eq. (A2) of wristsim.sim.adaptation)."""
    K_c, k_w, k_g = s.cocontraction_stiffness[0], s.wrist_stiffness[0], s.grip_stiffness[0]
    # unknowns (q_w, q_h): hand (k_w + k_exp) x + K_c (x - q_w) - k_w q_w - k_g (q_w - q_h) = 0
    #                      handler k_g (q_w - q_h) (1/s) + friction / inner - q_h = 0
    a = np.array([[K_c + k_w + k_g, -k_g], [k_g / k_robot, -k_g / k_robot - 1.0]])
    b = np.array([(k_w + k_exp + K_c) * x, -friction / inner])
    return float(np.linalg.solve(a, b)[1])


def test_a_subject_who_feels_the_stiffness_holds_where_it_aims():
    """3c. in MuJoCo on the defaults' rig, a stiff handler (K_y 1.5 Nm/rad): the noise-free
    nominal subject at the end of the flexion hold. Naive (rho = 0), the robot's spring pulls
    the hand short of its plan; with rho = 1 the feedforward carries ``s(K_y)`` and the handler
    stays on the plan's endpoint. Each angle lies within the static equilibria that the rig's
    Coulomb friction allows (``+-rig.coulomb_friction`` in the static law), and the two sets
    are disjoint."""
    from dataclasses import replace

    from wristsim.sim.adaptation import rendered_stiffness
    from wristsim.sim.movements import run_movements

    cfg = load_config(overrides={"sensor.noise_std": 0.0})
    base = nominal_subjects("healthy", 1)
    one = np.ones(1)
    base = replace(base, noise_coefficient=0 * one, aim_gain=one, aim_scatter=0 * one,
                   reaction_scatter=0 * one, duration_scatter=0 * one)
    K = 1.5
    s_K = float(rendered_stiffness(cfg, K))
    inner = cfg.control.kp * cfg.rig.gear_ratio
    x, f = cfg.task.target_flexion, cfg.rig.coulomb_friction
    width, sag = {}, {}
    for rho in (0.0, 1.0):
        subject = replace(base, stiffness_compensation=rho * one)
        r = run_movements(cfg, 0.5, K, subject, [3])
        tr = r.trace
        last = int(np.flatnonzero(tr.target[0] == tr.target[0, 0])[-1])   # flexion's last tick
        q = tr.q[0, last]
        lo, hi = (_static_handler_angle(subject, x, rho * s_K, s_K, inner, sign * f)
                  for sign in (-1.0, 1.0))
        width[rho] = hi - lo
        assert lo - 1e-4 <= q <= hi + 1e-4, (rho, q, lo, hi)
        sag[rho] = x - _static_handler_angle(subject, x, rho * s_K, s_K, inner, 0.0)
    # felt: only the grip's compliance, which the feedforward does not know, is left; it is
    # at most the robot's torque at x through the grip spring
    assert 0 < sag[1.0] <= s_K * x / base.grip_stiffness[0]
    # the two sets of static equilibria are disjoint, the gap between them wider than either
    assert sag[0.0] - sag[1.0] > 2 * max(width.values())


def test_the_felt_damping_is_the_slow_limit_of_the_rendered_impedance():
    """Eq. (H6) against the slow limit derived by hand on the defaults' law (spring-damper, D
    on the measurement): with ``Z = J_h s + F(s) / s``, ``F = N (B s + K) / Delta``,
    ``N = J s^2 + beta s + k_r P``, ``Delta = B s + K + k_r P``, ``beta = b + k_r D``, the
    real part at ``s -> 0`` is
    ``F'(0) = (B P^2 k_r^2 + beta K^2 + beta K k_r P) / (K + k_r P)^2``."""
    from wristsim.sim.felt import felt_impedance

    cfg = load_config()
    r, c = cfg.rig, cfg.control
    assert (c.admittance_form, c.derivative_on) == ("spring_damper", "measurement")
    B, K = np.array([0.05, 0.5, 1.0]), np.array([1.6, 1.0, 0.01])
    rho_b = np.array([1.0, 0.5, 1.0])
    s = Subjects(**{**nominal_subjects("healthy", 3).to_dict(), "damping_compensation": rho_b})
    kr, P, D, b = r.gear_ratio, c.kp, c.kd, r.damping
    beta = b + kr * D
    closed = (B * P**2 * kr**2 + beta * K**2 + beta * K * kr * P) / (K + kr * P) ** 2
    np.testing.assert_allclose(felt_impedance(cfg, s, B, K)[1], rho_b * closed, rtol=1e-6)


def test_the_felt_stiffness_is_in_the_feedforward():
    """Eq. (H5): after :meth:`HumanModel.feel`, at rest on the plan's endpoint (no target, no
    noise), (H3) gives ``(k_w + (1 - rho) k_session + rho s(K_y)) x``."""
    from wristsim.sim.adaptation import rendered_stiffness

    cfg = load_config()
    base = nominal_subjects("healthy", 3)
    rho = np.array([0.0, 0.5, 1.0])
    k_session = np.array([0.2, 0.2, 0.2])
    s = Subjects(**{**base.to_dict(), "stiffness_compensation": rho,
                    "expected_stiffness": k_session, "noise_coefficient": np.zeros(3)})
    K = np.array([0.3, 1.0, 1.6])
    human = HumanModel(s, np.random.default_rng(0))
    human.feel(cfg, np.full(3, 0.5), K)
    human.reset(q0=0.3)
    q = np.full(3, 0.3)
    tau = human(0.0, q, np.nan, False).torque(q, np.zeros(3))
    k_exp = (1 - rho) * k_session + rho * rendered_stiffness(cfg, K)
    np.testing.assert_allclose(tau, (s.wrist_stiffness + k_exp) * 0.3, rtol=1e-12)


def test_corrections_close_the_markers_error_not_the_hands():
    """4. The screen shows the handler; the hand is ahead of it by the grip's deflection. On
    the game's band (+-0.0123 rad), a soft grip (10 Nm/rad, the populations' bound) holding
    the benchmark's spring at the flexion target leaves the handler ``s x / k_g`` ~ 0.02 rad
    behind a hand that sits on the target, more than the band: corrections on the hand's own
    error would never bring the marker in (the movement would time out). On the marker's
    error they do: every movement completes, and the flexion target was left with the marker
    inside the band."""
    from dataclasses import replace

    from wristsim.sim.adaptation import rendered_stiffness
    from wristsim.sim.movements import run_movements

    cfg = load_config(GAME_TASK, overrides={"sensor.noise_std": 0.0})
    n, K = 4, cfg.optim.fixed_K
    one = np.ones(n)
    s = replace(nominal_subjects("healthy", n), grip_stiffness=10.0 * one,
                stiffness_compensation=one, noise_coefficient=0 * one, aim_gain=one,
                aim_scatter=0 * one, reaction_scatter=0 * one, duration_scatter=0 * one)
    lag = float(rendered_stiffness(cfg, K)) * cfg.task.target_flexion / 10.0
    assert lag > cfg.task.tolerance          # the premise: the hand's error would not do
    r = run_movements(cfg, cfg.optim.fixed_B, K, s, list(range(n)))
    assert np.all(r.metrics.reason == "")
    assert np.all(r.metrics.T_total < 0.5 * cfg.task.timeout)
    tr = r.trace
    for i in range(n):
        last = int(np.flatnonzero(tr.target[i] == tr.target[i, 0])[-1])
        assert abs(tr.q[i, last] - tr.target[i, 0]) <= cfg.task.tolerance


def test_a_subject_who_aims_for_the_band_stops_short_of_its_centre():
    """1b.'s ``edge_aim`` ``e``: on the rigid plant with the exact internal model and no noise
    (at rest ``q = x``), a subject aiming at the target ends ``e`` half-widths short of it,
    inside the band with no correction; one whose primary falls short of the band (aim gain
    0.8) is brought by its correction to the same point, not to the centre. ``e`` = 0 ends on
    the target. The hand ends on its last plan's endpoint to within the band times the decay
    of its slowest mode (``J s^2 + (b_w + B_c) s + k_w + K_c``) from that plan's end; the
    endpoint is the short point exactly without a correction, and with one to within the lag
    the correction saw (at most the amplitude, decayed over the visual delay)."""
    j_robot = CFG.rig.total_inertia
    options = HumanOptions(load_inertia=j_robot, band=TOL)
    t_end = 4.0
    for e in (0.0, 0.5):
        for gain in (1.0, 0.8):
            subjects = _with(nominal_subjects(HEALTHY_FIRST_READING), noise_coefficient=0.0,
                             edge_aim=e, aim_gain=gain)
            _, qs, _, human = _simulate(subjects, j_robot=j_robot, options=options, t_end=t_end)
            s0 = subjects
            poles = np.roots([s0.hand_inertia[0] + j_robot,
                              s0.wrist_damping[0] + s0.cocontraction_damping[0],
                              s0.wrist_stiffness[0] + s0.cocontraction_stiffness[0]])
            sigma = np.min(-poles.real)
            settled = t_end - float(human._t0[0] + human._T[0])
            assert qs[-1, 0] == pytest.approx(human._xe[0], abs=TOL * np.exp(-sigma * settled))
            lag = 0.0 if gain == 1.0 else gain * TARGET * np.exp(-sigma * s0.visual_delay[0])
            assert human._xe[0] == pytest.approx(TARGET - e * TOL, abs=lag + 1e-12), (e, gain)
            assert human.corrections[0] == (0 if gain == 1.0 else 1), (e, gain)
            assert abs(qs[-1, 0] - TARGET) < TOL                   # inside the band
