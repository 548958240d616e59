"""The empirical Z-width: energy absorbed by the simulated robot under imposed port motion.

The ``probe`` scene (:mod:`wristsim.sim.mjcf`) welds the handler to a mocap body that turns as
``q_ref(t) = Q sin(w t)``: a very stiff, passive environment, the harshest one for the
controller. The controller runs exactly as in the simulator (same class, same sensor
sampling, zero-order hold); after the transient, the work the flange torque does on the
robot is summed over whole periods, eq. (P1),

    P = (1 / (M P_w)) sum_n tau_n (v_n + v_{n+1}) / 2 dt,

(``tau_n`` the flange torque during physics step ``n``, ``v_n`` and ``v_{n+1}`` the handler
velocity before and after it: the midpoint velocity, because with ``v_{n+1}`` alone the
inertia behind the sensor adds ``J w^2 dt / 2`` of spurious damping), and divided by the
power a unit damper would absorb at the same velocity amplitude, eq. (P2),

    Re Z_sim(w) = P / (|V|^2 / 2),   V = (2 / (M P_w)) sum_n v_n e^{-j w t_n} dt,

so that it compares directly with the ``sampled`` criterion's ``Re Z_T(w)``
(:func:`wristsim.sampled.sampled_impedance`). The handler inertia in front of the sensor
stores and returns energy within each period and adds nothing to ``P``.

Each probe period is a whole number of controller periods, so the sampled loop's steady state
is exactly periodic and the window holds whole periods of both the motion and the sampling.

Coulomb friction in the loop. The friction ``rig.coulomb_friction`` is the motor joint's
``frictionloss``, behind the sensor: the sensor measures it, the admittance responds to it. With
``velocity_amplitude`` the probe imposes ``q = (V / w) sin(w t + phi)`` at every frequency
(a given velocity amplitude ``V``, as :mod:`wristsim.friction` does), the world starting on the
motion (angle, velocity and controller at ``t = 0``). MuJoCo's ``frictionloss`` is a soft
constraint, not a sign law: its force is ``-(a - a_ref) / R`` clipped at ``F_c``, with the
reference acceleration ``a_ref = -b_ref v``, ``b_ref = 2 / (d_max t_c)`` (``solreffriction``
time constant ``t_c``, ``solimp`` ``d_max``) and ``R = (1 - d_0) / d_0`` times the dof's inverse
inertia. Under imposed motion that is, eq. (P3),

    f = F_c sat((v + a / b_ref) / v_s),   v_s = F_c R / b_ref,

a saturated viscous law leading the velocity by ``1 / b_ref``: :func:`mujoco_friction_law`
reads both from the compiled model (9.5 ms and 0.0232 rad/s on the defaults), so that the
fast sampled-loop version (:func:`wristsim.friction.sinusoid_power`) can run the same law.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config
from wristsim.control import AdmittanceController
from wristsim.friction import FrictionLaw
from wristsim.noise import world_streams
from wristsim.passivity import gain_grid
from wristsim.sampled import imposed_motion_poles, sampled_frequencies, sampled_impedance
from wristsim.sim.engine import SceneBatch, closed_loop, substeps_per_tick
from wristsim.sim.mjcf import build_model
from wristsim.sim.model import WristModel
from wristsim.sim.sensor import SensorModel

__all__ = ["DEFAULT_TICKS_PER_PERIOD", "ProbeResult", "Progress", "mujoco_friction_law", "probe",
           "probe_grid"]

#: A progress callback, ``progress(tick, n_ticks)``, called every ``n_ticks // 20`` ticks.
Progress = Callable[[int, int], None]

#: Probe periods in controller periods: from near Nyquist (3 ticks) to slow movements.
DEFAULT_TICKS_PER_PERIOD: tuple[int, ...] = (3, 4, 6, 10, 25, 100, 400)


@dataclass(frozen=True)
class ProbeResult:
    """Energy probe of N gain pairs at F frequencies.

    Attributes
    ----------
    B, K : ndarray (N,)
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    w : ndarray (N, F)
        Probe frequencies [rad/s] (with ``targeted``, the last column is each pair's own).
    re_z : ndarray (N, F)
        Measured ``Re Z_sim(w)`` [Nms/rad], eq. (P2): mean absorbed power per unit damper.
    mean_power : ndarray (N, F)
        Mean power absorbed by the robot [W], eq. (P1); negative = the robot generates energy.
    re_z_predicted : ndarray (N, F)
        ``Re Z_T(w)`` of the ``sampled`` criterion [Nms/rad] for the same configuration.
    saturated : ndarray of bool (N, F)
        The drive's current limit was reached (the linear prediction no longer applies).
    velocity : ndarray of complex (N, F)
        The handler velocity's phasor ``V`` of eq. (P2) [rad/s]: for ``qd = v cos(w t + phi)``
        it is ``v e^{j phi}`` (the motion the handler made, a little behind the probe's).
    """

    B: NDArray[np.float64]
    K: NDArray[np.float64]
    w: NDArray[np.float64]
    re_z: NDArray[np.float64]
    mean_power: NDArray[np.float64]
    re_z_predicted: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    velocity: NDArray[np.complex128] | None = None

    @property
    def min_mean_power(self) -> NDArray[np.float64]:
        """Smallest mean absorbed power over the probe frequencies [W], per gain pair."""
        return self.mean_power.min(axis=1)

    @property
    def passive(self) -> NDArray[np.bool_]:
        """The robot absorbed energy at every probe frequency."""
        return self.min_mean_power >= 0.0


def _settle_time(cfg: Config, B: np.ndarray, K: np.ndarray, cap_s: float) -> np.ndarray:
    """Eight time constants of the slowest imposed-motion pole [s], capped."""
    rho = np.abs(imposed_motion_poles(cfg, B, K)).max(axis=-1)
    with np.errstate(divide="ignore"):
        tau = np.where(rho < 1.0, -cfg.control.period / np.log(np.clip(rho, 1e-300, 1.0)),
                       np.inf)
    return np.clip(8.0 * tau, 0.5, cap_s)


class _ProbePlant:
    """The probe scene as a plant of :func:`~wristsim.sim.engine.closed_loop`: imposed motion
    ``Q sin(w t)`` per world, work (P1) and velocity phasor (P2) summed over the window."""

    def __init__(self, cfg: Config, w: np.ndarray, amplitude: np.ndarray, phase: np.ndarray,
                 settle_ticks: np.ndarray, end_ticks: np.ndarray, rng: np.random.Generator | None,
                 nthread: int, progress: Progress | None,
                 friction_timeconst_s: float | None = None) -> None:
        n = w.size
        self.scene = sc = SceneBatch(cfg, "probe", n, nthread=nthread)
        if friction_timeconst_s is not None:        # the motor joint's solreffriction, (P3)
            sc.batch.expand("dof_solref")[:, sc.idx.motor_dof, 0] = friction_timeconst_s
        self.w, self.amplitude, self.T, self.dt = w, amplitude, cfg.control.period, cfg.sim.timestep
        self.phase = phase
        self.settle_ticks, self.end_ticks = settle_ticks, end_ticks
        self.mocap = sc.bind("mocap_quat")
        (noise,) = world_streams(rng, n, 1) if rng is not None else (None,)
        self.sensors = SensorModel(cfg, noise)
        self.spec = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        self.motor_col = sc.idx.motor_control_column(self.spec)
        self.quat_cols = sc.idx.probe_quat_columns(self.spec)
        self.control = np.zeros((n, sc.n_sub, mujoco.mj_stateSize(sc.model, self.spec)))
        self.sub_t = np.arange(1, sc.n_sub + 1) * self.dt  # substep start times in a tick, + dt
        self.work = np.zeros(n)
        self.v_prev = np.zeros(n)                            # handler velocity at a step's start
        self.fourier = np.zeros(n, dtype=complex)
        self.saturated = np.zeros(n, dtype=bool)
        self.u_max = cfg.rig.max_motor_torque * (1.0 - 1e-9)
        self.n_ticks = int(end_ticks.max())
        self.progress = progress
        # start on the motion: angle and velocity at t = 0 (the probe weld then has no jump)
        sc.qpos[:, sc.idx.motor_qpos] = amplitude * np.sin(phase)
        sc.qvel[:, sc.idx.motor_dof] = amplitude * w * np.cos(phase)
        self.v_prev[:] = sc.qvel[:, sc.idx.motor_dof]

    def angle(self, t: np.ndarray, ids: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The imposed angle ``Q sin(w t + phi)`` [rad] of worlds ``ids`` at times ``t``."""
        if np.ndim(t) == 2:
            return self.amplitude[ids, None] * np.sin(self.w[ids, None] * t
                                                      + self.phase[ids, None])
        return self.amplitude[ids] * np.sin(self.w[ids] * t + self.phase[ids])

    def sense(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        sc = self.scene
        self._ids = np.flatnonzero(k < self.end_ticks)
        sc.idx.set_probe_angle(self.mocap, self.angle(k * self.T))
        sc.batch.forward(ids=self._ids)
        return self.sensors.measure(sc.idx.handler_angle(sc.qpos),
                                    sc.idx.interaction_torque(sc.sensordata))

    def actuate(self, k: int, u: np.ndarray) -> bool:
        sc, ids, dt = self.scene, self._ids, self.dt
        running = (k < self.end_ticks) & (k >= self.settle_ticks)
        self.saturated |= running & (np.abs(u) >= self.u_max)
        # per substep: motor command held, probe angle at the substep's start
        t_sub = k * self.T + self.sub_t - dt
        half = 0.5 * self.angle(np.broadcast_to(t_sub, (ids.size, t_sub.size)), ids)
        qw, qz = self.quat_cols
        self.control[ids, :, self.motor_col] = u[ids, None]
        self.control[ids, :, qw] = np.cos(half)
        self.control[ids, :, qz] = np.sin(half)
        rec = sc.rollout(ids, self.control[ids], self.spec, ("sensordata", "qvel"))
        tau_sub = -rec["sensordata"][:, :, sc.idx.flange_adr]      # interaction torque
        v_new = rec["qvel"][:, :, sc.idx.motor_dof]
        v_mid = 0.5 * (np.concatenate([self.v_prev[ids, None], v_new[:, :-1]], axis=1) + v_new)
        self.v_prev[ids] = v_new[:, -1]
        window = k >= self.settle_ticks[ids]
        sel = ids[window]
        self.work[sel] += (tau_sub[window] * v_mid[window]).sum(axis=1) * dt            # (P1)
        phase = np.exp(-1j * self.w[sel, None] * (t_sub[None, :] + 0.5 * dt))
        self.fourier[sel] += (v_mid[window] * phase).sum(axis=1) * dt                   # (P2)
        if self.progress is not None and k % max(1, self.n_ticks // 20) == 0:
            self.progress(k, self.n_ticks)
        return True


def _probe_periods(cfg: Config, B: np.ndarray, K: np.ndarray, ticks_per_period: tuple[int, ...],
                   targeted: bool) -> np.ndarray:
    """Probe periods in ticks per pair, (N, F): the fixed ones, and with ``targeted`` the
    period nearest the ``sampled`` criterion's worst frequency."""
    m_per = np.tile(np.asarray(ticks_per_period, dtype=int), (B.size, 1))
    if targeted:
        grid = sampled_frequencies(cfg)
        w_star = grid[np.argmin(sampled_impedance(cfg, B, K, grid).real, axis=-1)]
        # no slower than the slowest fixed probe: a worst frequency near w -> 0 would
        # otherwise ask for hours of simulated time
        m_star = np.clip(np.round(2.0 * np.pi / (w_star * cfg.control.period)), 3,
                         max(ticks_per_period)).astype(int)
        m_per = np.concatenate([m_per, m_star[:, None]], axis=1)
    return m_per


def _probe_motion(cfg: Config, w: np.ndarray, amplitude: float,
                  velocity_amplitude: float | None, phase: ArrayLike
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per world (flattened (N, F)), the amplitude ``Q`` [rad] and phase [rad] of the motion."""
    Q = np.full(w.shape, float(amplitude)) if velocity_amplitude is None else \
        float(velocity_amplitude) / w
    if np.any(Q > cfg.rig.range_of_motion):
        raise ValueError(f"a probe amplitude of {Q.max():.3g} rad is beyond the range of motion "
                         f"+-{cfg.rig.range_of_motion:g} rad")
    return Q.ravel(), np.broadcast_to(np.asarray(phase, dtype=float), w.shape).ravel().copy()


def probe(cfg: Config, B: ArrayLike, K: ArrayLike,
          ticks_per_period: tuple[int, ...] = DEFAULT_TICKS_PER_PERIOD,
          amplitude: float = 0.05, periods: int = 2, settle_cap_s: float = 20.0,
          targeted: bool = True, rng: np.random.Generator | None = None, nthread: int = 1,
          progress: Progress | None = None, velocity_amplitude: float | None = None,
          phase: ArrayLike = 0.0, friction_timeconst_s: float | None = None) -> ProbeResult:
    """Measure the absorbed power of gain pairs ``(B[i], K[i])`` under imposed motion.

    Parameters
    ----------
    cfg : Config
        Sensor noise and encoder quantization are as configured (set
        ``sensor.noise_std = 0`` and ``rig.encoder_counts_per_rev = 0`` to compare with the
        linear prediction).
    B, K : array_like (N,)
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    ticks_per_period : tuple of int
        Probe periods in controller periods (each >= 3, below Nyquist).
    amplitude : float
        ``Q`` [rad] (ignored with ``velocity_amplitude``).
    periods : int
        Whole periods ``M`` in the measurement window.
    targeted : bool
        Add, per pair, the probe period (whole ticks) nearest the frequency where the
        ``sampled`` criterion's ``Re Z_T`` is lowest: the probe then looks where the
        prediction says energy is generated, instead of hoping a fixed grid hits it.
    settle_cap_s : float
        Longest transient allowed before the window [s].
    rng : numpy.random.Generator, optional
        Source of the sensor noise, split into per-world streams; required when
        ``sensor.noise_std > 0``.
    nthread : int
        Threads of the MuJoCo batch.
    progress : callable, optional
        Called as ``progress(tick, n_ticks)`` every ``n_ticks // 20`` controller ticks (the
        library prints nothing; the ``probe`` command passes one that writes to stderr).
    velocity_amplitude : float, optional
        ``V`` [rad/s]: impose ``Q = V / w`` instead of ``amplitude`` (within the stops).
    phase : array_like
        ``phi`` [rad] of ``q = Q sin(w t + phi)``, broadcast to (N, F).
    friction_timeconst_s : float, optional
        Time constant [s] of the friction constraint (default the model's, 0.02 s); eq. (P3)'s
        lead and band scale with it (:func:`mujoco_friction_law`).
    """
    B = np.atleast_1d(np.asarray(B, dtype=float))
    K = np.atleast_1d(np.asarray(K, dtype=float))
    B, K = np.broadcast_arrays(B, K)
    if cfg.sensor.noise_std > 0 and rng is None:
        raise ValueError("probe with sensor noise needs an injected rng")
    if any(m < 3 for m in ticks_per_period):
        raise ValueError("each probe period must be >= 3 controller periods (below Nyquist)")
    T = cfg.control.period
    substeps_per_tick(cfg)              # fail early on a period that is no whole step count
    m_per = _probe_periods(cfg, B, K, ticks_per_period, targeted)
    w = 2.0 * np.pi / (m_per * T)
    n_pair, n_f = w.shape
    # world (i, f) = pair i at frequency f
    Bw, Kw = np.repeat(B, n_f), np.repeat(K, n_f)
    ww, mw = w.ravel(), m_per.ravel()
    Qw, phw = _probe_motion(cfg, w, amplitude, velocity_amplitude, phase)
    settle = _settle_time(cfg, Bw, Kw, settle_cap_s)
    settle_ticks = np.ceil(settle / (mw * T)).astype(int) * mw     # whole periods
    end_ticks = settle_ticks + periods * mw

    plant = _ProbePlant(cfg, ww, Qw, phw, settle_ticks, end_ticks, rng, nthread, progress,
                        friction_timeconst_s)
    controller = AdmittanceController(cfg, Bw, Kw)
    controller.reset(Qw * np.sin(phw))
    closed_loop(plant, controller, int(end_ticks.max()))
    work, fourier, saturated = plant.work, plant.fourier, plant.saturated
    span = periods * mw * T
    mean_power = work / span
    V = 2.0 * fourier / span
    re_z = mean_power / (0.5 * np.abs(V) ** 2)
    pred = np.stack([sampled_impedance(cfg, B[i], K[i], w[i]).real for i in range(n_pair)])
    shape = (n_pair, n_f)
    return ProbeResult(B=B.copy(), K=K.copy(), w=w, re_z=re_z.reshape(shape),
                       mean_power=mean_power.reshape(shape), re_z_predicted=pred,
                       saturated=saturated.reshape(shape), velocity=V.reshape(shape))


def mujoco_friction_law(cfg: Config, friction_timeconst_s: float | None = None) -> FrictionLaw:
    """The friction law MuJoCo's ``frictionloss`` on the motor joint amounts to under imposed
    motion, eq. (P3): ``F_c = rig.coulomb_friction``, lead ``1 / b_ref`` [s] and band
    ``v_s = F_c R / b_ref`` [rad/s], read from the compiled probe model (``dof_solref``,
    ``dof_solimp``, ``dof_invweight0``), or with the time constant ``friction_timeconst_s``
    [s] as :func:`probe` takes it."""
    model = build_model(cfg, "probe")
    dof = WristModel(model).motor_dof
    t_c = model.dof_solref[dof][0] if friction_timeconst_s is None else friction_timeconst_s
    d_0, d_max = model.dof_solimp[dof][:2]
    b_ref = 2.0 / (d_max * t_c)
    R = (1.0 - d_0) / d_0 * model.dof_invweight0[dof]
    F_c = cfg.rig.coulomb_friction
    return FrictionLaw(F_c, band_rad_s=F_c * R / b_ref, lead_s=1.0 / b_ref)


def probe_grid(cfg: Config, rng: np.random.Generator | None = None, n_B: int = 7,
               n_K: int = 4, progress: Progress | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probe a log grid over the optimizer's box (:func:`wristsim.passivity.gain_grid`, ``n_B``
    by ``n_K``); ``(K, B, passive)`` for the Z-width overlay; ``progress`` as for :func:`probe`."""
    Bg, Kg = np.meshgrid(*gain_grid(cfg, n_B, n_K))
    res = probe(cfg, Bg.ravel(), Kg.ravel(), rng=rng, progress=progress)
    return Kg.ravel(), Bg.ravel(), res.passive
