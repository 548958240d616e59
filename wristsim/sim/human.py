"""The human motor model: a subject's wrist muscle command, vectorized over N worlds.

Pure numpy, independent of MuJoCo: state in (time, wrist angle, current target, whether the
marker is in the target band), the motor command out (:class:`MuscleCommand`), evaluated once
per controller tick and held until the next. Positive torque flexes the hand (+q).

What runs at the tick, and what is continuous
---------------------------------------------
The command holds the plan: the active (feedforward) torque, the planned equilibrium ``x``, its
velocity ``xd`` and the co-contraction level ``a`` (noise included), sampled at the tick and held
(zero-order hold; the plan moves on by about ``xd h`` within a tick, 0.03 rad at 3 rad/s and
100 Hz). The muscles' impedance about it, ``a [K_c (x - q) + B_c (xd - qd)]``, is mechanics and
acts on the current state: MuJoCo evaluates it every physics step (the ``cocontraction``
actuator, :meth:`wristsim.sim.model.WristModel.set_muscle_command`), a numpy plant calls
:meth:`MuscleCommand.torque` every integration step. Grip and passive wrist are MuJoCo joint
springs and dampers, so all of the hand's impedance is continuous, and so is the saturation
(6.); only the plan (1.-3.), the visual corrections (4.) and the noise (5.) run at the tick.

Model
-----
1. **Reaction.** When a world's target changes, a primary movement starts ``reaction_time``
   later (exactly; the onset is not rounded to the tick).
1b. **Movement-to-movement scatter.** A subject does not repeat itself: the ``m``-th primary
   movement of a world aims at ``aim_gain target + aim_scatter z_1``, starts after
   ``max(RT_min, reaction_time + reaction_scatter z_2)`` and lasts ``exp(duration_scatter z_3)``
   times eq. (H2)'s duration, with ``z`` standard normal draws made for the world at
   :meth:`HumanModel.reset` (from the scatter stream, so the motor noise does not change and a
   world's draws do not depend on the others). The aim may lie anywhere in the band, or
   outside it (then the visual corrections of 4. bring the marker in). A subject with an
   ``edge_aim`` ``e`` aims ``e`` band half-widths short of it, towards the band's near edge
   (the task asks for the band, not its centre), its corrections too.
2. **Planning.** A movement is a minimum-jerk trajectory [1]_ of the *virtual trajectory*
   ``x(t)`` from its current position, velocity and acceleration to an endpoint, eq. (H1) below,
   lasting ``T(A) = max(T_min, T_move (A / A_ref)^p)`` for amplitude ``A`` (eq. (H2); ``T_move`` is
   the subject's ``movement_duration`` for ``A_ref`` = :data:`REFERENCE_AMPLITUDE`). With
   ``HumanOptions.vigor`` a primary movement's duration is instead the one that weighs time
   against the effort expected through the felt impedance (:mod:`wristsim.sim.vigor`).
3. **Tracking.** The muscle torque is feedforward through the subject's internal model of its
   own hand and passive wrist plus the muscles' impedance about the plan (eq. (H3)) [2]_, the
   plan's terms taken at the tick, ``q`` and ``qd`` the current ones:

   ``tau = (J_hand + J_load) xdd + (k_w + k_exp) x + (b_w + b_exp) xd``
   ``+ g(t) [K_c (x - q) + B_c (xd - qd)]``

   with ``K_c, B_c`` the co-contraction stiffness and damping, at full strength (``g = 1``)
   from the onset of the first movement while a target is shown (movements, corrections and
   holds alike: a stiffness that dropped after each movement would shift the equilibrium and
   throw the marker out of the band), at ``rest_cocontraction`` before it and while no target
   is shown. ``J_load`` is the load inertia the subject expects from the robot (0 = naive),
   ``k_exp``, ``b_exp`` the robot stiffness and damping it expects (3c.; without them the
   subject's ``expected_stiffness``, learned by :mod:`wristsim.sim.adaptation`, and 0).
3b. **Impedance adaptation** (Burdet et al. 2001; Franklin et al. 2008: co-contraction is
   raised where the task is unstable and relaxed where it is not). ``g = 1`` while a movement
   or a correction runs; once settled, ``g = g_s + (1 - g_s) h`` (eq. (H4)) with the subject's
   ``settled_cocontraction`` ``g_s``: ``h`` jumps to 1 when the wrist moves faster than
   ``alarm_speed`` (the handler oscillates) or the marker has been out of the band for a
   ``visual_delay`` (an error: co-activation rises with the error, Franklin et al. 2008), and
   relaxes as ``exp(-t / relax_time)``. The defaults (``g_s = 1``) keep full co-contraction
   throughout.
3c. **The felt handler** (:mod:`wristsim.sim.felt`): having held the handler before it moves,
   the subject's feedforward expects a share of its spring and slow damping, ``k_exp`` and
   ``b_exp`` of eqs. (H5)-(H6), set by :meth:`HumanModel.feel` (none by default).
4. **Visual corrections.** When the marker has been outside the target band for
   ``visual_delay`` and the last movement ended at least ``visual_delay`` ago, a corrective
   submovement is planned from the current virtual state; its endpoint moves by the visual
   error ``target - q_m``, ``q_m`` the marker's angle (the handler's, which the screen shows;
   the hand differs from it by the grip's deflection, 0.015 rad at 0.17 Nm through a soft
   grip, more than the game's band), so repeated corrections integrate the visual error: this
   is how the subject overcomes a resisting robot. A subject with a ``correction_speed``
   waits until the marker has moved slower than it for a ``visual_delay`` (at rest, not at
   the turning point of a bounce): the correction is planned on the error where the marker
   has come to rest (Meyer et al. 1988), not on one a lagging handler is still closing. A
   subject's ``correction_gain`` ``c_corr`` (default 1) scales the move, and the amplitude
   its duration is planned on (H2), to ``c_corr`` times the error: below 1 it undershoots,
   as primary submovements do to avoid the costlier reversal of an overshoot (Elliott et al.
   2010, 2017; Roberts 2020; for corrections it is this model's assumption).
5. **Noise.** Signal-dependent [3]_: ``tau <- tau (1 + c n)``, ``n`` a unit-variance AR(1)
   process with correlation time ``noise_time_constant``, from the injected generator, drawn at
   the tick and held over it. It scales the whole torque, the co-contraction's impedance with
   it (the activation is noisy, and so is the stiffness it makes).
6. **Saturation** at ``+-max_torque``, of the continuous torque (in MuJoCo the ``wrist`` joint's
   ``actuatorfrcrange``).

Equations
---------
(H1) With ``s = (t - t0)/T`` in [0, 1], ``D = x_e - x_0``, ``V = v_0 T``, ``A = a_0 T^2``:
``x = x_0 + V s + A/2 s^2 + (10 D - 6 V - 3/2 A) s^3 + (-15 D + 8 V + 3/2 A) s^4
+ (6 D - 3 V - 1/2 A) s^5``; it meets ``x_0, v_0, a_0`` at ``s = 0`` and ``x_e, 0, 0`` at
``s = 1``; rest to rest it is Flash & Hogan's ``10 s^3 - 15 s^4 + 6 s^5`` [1]_.

(H2) ``T(A) = max(T_min, T_move (|A| / A_ref)^p)``, ``A`` the planned amplitude (for a correction,
``c_corr`` times the visual error).

(H3) For ``t`` in ``[t_k, t_k + h)``, subscript ``k`` = sampled at tick ``k``:
``tau(t) = sat(tau_max, tau_ff,k + a_k [K_c (x_k - q(t)) + B_c (xd_k - qd(t))])`` with the
feedforward ``tau_ff,k = (1 + c n_k) [(J_hand + J_load) xdd_k + (k_w + k_exp) x_k``
``+ (b_w + b_exp) xd_k]``
and the co-contraction level ``a_k = g_k (1 + c n_k)`` (:class:`MuscleCommand`).

References
----------
.. [1] Flash, T., Hogan, N. (1985). The coordination of arm movements: an experimentally
   confirmed mathematical model. J. Neurosci. 5(7), 1688-1703.
.. [2] Hogan, N. (1984). Adaptive control of mechanical impedance by coactivation of
   antagonist muscles. IEEE Trans. Autom. Control 29(8), 681-690.
.. [3] Harris, C. M., Wolpert, D. M. (1998). Signal-dependent noise determines motor planning.
   Nature 394, 780-784.
"""

from __future__ import annotations

import numpy as np

from wristsim.config import Config
from wristsim.noise import WorldNoise
from wristsim.sim.felt import felt_impedance
from wristsim.sim.human_options import DURATION_EXPONENT, HumanOptions
from wristsim.sim.muscle import MuscleCommand
from wristsim.sim.subjects import Subjects
from wristsim.sim.trajectory import minimum_jerk
from wristsim.sim.vigor import VigorPlanner

__all__ = ["DURATION_EXPONENT", "MIN_REACTION_TIME", "REFERENCE_AMPLITUDE", "SCATTER_DRAWS",
           "HumanModel", "HumanOptions", "MuscleCommand", "minimum_jerk"]

#: Amplitude whose planned duration is the subject's ``movement_duration`` [rad] (the paper's
#: 0.8 rad flexion target reached from the neutral position).
REFERENCE_AMPLITUDE: float = 0.8
#: Shortest reaction time a scattered draw may give [s] (a visual reaction faster than this
#: is an anticipation, not a reaction).
MIN_REACTION_TIME: float = 0.05
#: Primary movements per world whose scatter is drawn at reset; the draws repeat after that
#: (a movement of the task makes two).
SCATTER_DRAWS: int = 16


class HumanModel:
    """Muscle torque of N subjects, one per world; see the module docstring for the model.

    Parameters
    ----------
    subjects : Subjects
        One entry per world.
    rng : numpy.random.Generator or wristsim.noise.WorldNoise
        The source of the motor noise; a :class:`~wristsim.noise.WorldNoise` gives each world
        its own stream.
    options : HumanOptions, optional
    scatter_rng : numpy.random.Generator or wristsim.noise.WorldNoise, optional
        The source of the movement-to-movement scatter (1b.), drawn only if the subjects have
        any; default ``rng``.

    Notes
    -----
    Only the plan is sampled (module docstring), so the tick period ``h`` limits no impedance;
    held over the tick, it was a sampled loop needing ``K_c h^2 / J_hand`` below about 1, which
    the populations' bounds reach at 100 Hz. MuJoCo's Euler step treats ``B_c`` explicitly:
    ``B_c dt / J_hand <= 0.075`` at the bounds and 1 ms (``tests/test_human.py`` checks the
    hand's free response against the continuous one).
    """

    def __init__(self, subjects: Subjects, rng: np.random.Generator | WorldNoise,
                 options: HumanOptions | None = None,
                 scatter_rng: np.random.Generator | WorldNoise | None = None) -> None:
        scatter_rng = rng if scatter_rng is None else scatter_rng
        for name, g in (("rng", rng), ("scatter_rng", scatter_rng)):
            if not isinstance(g, np.random.Generator | WorldNoise):
                raise TypeError(f"{name} must be a numpy.random.Generator or a WorldNoise, got "
                                f"{type(g).__name__}")
        self.subjects = subjects
        self.rng = rng
        self.scatter_rng = scatter_rng
        self._scatter = subjects.has_scatter()
        self.options = options or HumanOptions()
        self.n = len(subjects)
        self.vigor: VigorPlanner | None = None
        #: The stiffness [Nm/rad] and damping [Nms/rad] the feedforward expects, eqs. (H5)-(H6)
        #: (``expected_stiffness`` and 0 until :meth:`feel` has felt the robot).
        self.expected_stiffness = np.asarray(subjects.expected_stiffness, dtype=float)
        self.expected_damping = np.zeros(self.n)
        self.reset()

    def feel(self, cfg: Config, B: np.ndarray, K: np.ndarray) -> None:
        """The subjects feel the robot at gains ``B`` [Nms/rad], ``K`` [Nm/rad] (one per world)
        before they move: their feedforward expects the handler of eqs. (H5)-(H6) (3c.), and with
        ``options.vigor`` their primary durations follow eq. (V1) of :mod:`wristsim.sim.vigor`
        through ``cfg``'s rig at these gains."""
        s = self.subjects
        self.expected_stiffness, self.expected_damping = felt_impedance(cfg, s, B, K)
        if not self.options.vigor:
            return
        self.vigor = VigorPlanner(cfg, B, K, s.hand_inertia, s.wrist_damping, s.wrist_stiffness,
                                  s.movement_duration, REFERENCE_AMPLITUDE,
                                  self.options.time_cost_exponent)

    # -- state ---------------------------------------------------------------------------
    def reset(self, q0: np.ndarray | float | None = None, t0: float = 0.0) -> None:
        """Forget all targets and plans; hold at ``q0`` [rad] (default: the first ``q`` seen)."""
        n = self.n
        self._t0 = np.full(n, float(t0))                # plan start [s]
        self._T = np.full(n, self.options.min_duration)  # plan duration [s]
        self._x0 = np.full(n, np.nan)                    # plan start state
        self._v0 = np.zeros(n)
        self._a0 = np.zeros(n)
        self._xe = np.full(n, np.nan)                    # plan endpoint [rad]
        if q0 is not None:
            self._x0[:] = q0
            self._xe[:] = q0
        self._target = np.full(n, np.nan)                # last target seen [rad]
        self._onset = np.full(n, np.inf)                 # pending primary onset [s]
        self._moved = np.zeros(n, dtype=bool)            # a primary has started
        self._out_since = np.full(n, np.nan)             # marker left the band at [s]
        self._erring = np.zeros(n, dtype=bool)           # 4., 3b.: out for a visual delay
        self._noise = np.zeros(n)
        self._t_last = np.full(n, np.nan)
        self._t_level = np.full(n, np.nan)               # 3b.: last tick's time and angle
        self._q_level = np.zeros(n)
        self._m_level = np.zeros(n)                      # 4.: last tick's marker angle
        self._m_moving = np.full(n, -np.inf)             # 4.: marker last faster than v_corr
        self._alarm = np.zeros(n)                        # 3b.: h of eq. (H4)
        #: Corrective submovements made so far, per world.
        self.corrections = np.zeros(n, dtype=int)
        #: Primary movements started so far, per world.
        self.primaries = np.zeros(n, dtype=int)
        self._z = np.zeros((3, SCATTER_DRAWS, n))        # aim, reaction, duration draws
        if self._scatter:
            for k in range(SCATTER_DRAWS):
                for j in range(3):
                    self._z[j, k] = self.scatter_rng.standard_normal(n)

    def plan(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The virtual trajectory ``x, xd, xdd`` at time ``t`` [rad, rad/s, rad/s^2]."""
        return minimum_jerk(t, self._t0, self._T, self._x0, self._v0, self._a0, self._xe)

    def _duration(self, amplitude: np.ndarray, sel: np.ndarray,
                  primary: bool = False) -> np.ndarray:
        o = self.options
        if primary and o.vigor:
            if self.vigor is None:
                raise RuntimeError("HumanOptions.vigor needs HumanModel.feel(cfg, B, K) first")
            return np.maximum(o.min_duration, self.vigor.duration(amplitude, sel))
        scaled = self.subjects.movement_duration[sel] * (
            np.abs(amplitude) / REFERENCE_AMPLITUDE) ** o.duration_exponent
        return np.maximum(o.min_duration, scaled)

    def _replan(self, sel: np.ndarray, t_start: np.ndarray, x_end: np.ndarray,
                amplitude: np.ndarray, duration_factor: np.ndarray | float = 1.0,
                primary: bool = False) -> None:
        x, xd, xdd = minimum_jerk(t_start, self._t0[sel], self._T[sel], self._x0[sel],
                                  self._v0[sel], self._a0[sel], self._xe[sel])
        self._t0[sel] = t_start
        self._x0[sel], self._v0[sel], self._a0[sel] = x, xd, xdd
        self._xe[sel] = x_end
        self._T[sel] = np.maximum(self.options.min_duration,
                                  self._duration(amplitude, sel, primary) * duration_factor)

    def _draws(self, sel: np.ndarray) -> np.ndarray:
        """The scatter draws ``(3, len(sel))`` of each selected world's next primary."""
        return self._z[:, self.primaries[sel] % SCATTER_DRAWS, sel]

    # -- evaluation ----------------------------------------------------------------------
    def __call__(self, t: np.ndarray | float, q: np.ndarray, target: np.ndarray | float,
                 in_band: np.ndarray | bool, marker: np.ndarray | None = None
                 ) -> MuscleCommand:
        """The motor command for this tick, held until the next.

        Parameters
        ----------
        t : float or ndarray
            Time [s], non-decreasing from call to call.
        q : ndarray
            Wrist angle [rad], hand relative to forearm, + = flexion: where the first call
            holds, and the speed of 3b.; the impedance acts on the state through
            :meth:`MuscleCommand.torque` (or MuJoCo's actuators).
        target : float or ndarray
            Current target angle [rad]; NaN = no target shown. A change starts a movement.
        in_band : bool or ndarray
            Whether the marker is inside the target band.
        marker : ndarray, optional
            The marker's angle on the screen [rad] (the handler's): the visual error and
            speed of the corrections (4.). Default ``q`` (no handler between hand and screen).

        Returns
        -------
        MuscleCommand
            Its :meth:`~MuscleCommand.torque` is the net muscle torque on the hand [Nm],
            positive = flexion, ``|tau| <= max_torque``, at any state until the next tick.
        """
        n = self.n
        t = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        q = np.broadcast_to(np.asarray(q, dtype=float), (n,))
        target = np.broadcast_to(np.asarray(target, dtype=float), (n,))
        in_band = np.broadcast_to(np.asarray(in_band, dtype=bool), (n,))

        first = np.isnan(self._x0)
        if first.any():  # hold wherever the hand is on the first call
            self._x0[first] = q[first]
            self._xe[first] = q[first]
            self._t0[first] = t[first]
        # the wrist's speed over the last tick [rad/s] (0 at the first), for 3b. and 4.
        dt = t - self._t_level
        ok = np.isfinite(dt) & (dt > 0)
        self._dt = np.where(ok, dt, 0.0)
        self._speed = np.where(ok, np.abs(q - self._q_level) / np.where(ok, dt, 1.0), 0.0)
        marker = q if marker is None else np.broadcast_to(np.asarray(marker, dtype=float), (n,))
        self._marker_speed = np.where(ok, np.abs(marker - self._m_level)
                                      / np.where(ok, dt, 1.0), 0.0)
        self._t_level, self._q_level, self._m_level = t.copy(), q.copy(), marker.copy()
        self._m_moving = np.where(self._marker_speed > self.subjects.correction_speed, t,
                                  self._m_moving)
        shown = self._react(t, target)                              # 1.
        self._start_primaries(t)                                    # 2.
        self._correct(t, marker, shown, in_band)                    # 4.
        return self._command(t, q, shown)                           # 3., 3b., 5.; 6. torque()

    def _react(self, t: np.ndarray, target: np.ndarray) -> np.ndarray:
        """1. A new target: the primary movement starts one reaction time later (1b. with the
        movement's scattered reaction). Returns where a target is shown."""
        s = self.subjects
        shown = ~np.isnan(target)
        changed = shown & ~(target == self._target)
        self._target = np.where(shown, target, np.nan)
        reaction = s.reaction_time[changed]
        if self._scatter and changed.any():   # only scattered reactions are clamped
            rs = s.reaction_scatter[changed]
            scattered = reaction + rs * self._draws(np.flatnonzero(changed))[1]
            reaction = np.where(rs > 0, np.maximum(MIN_REACTION_TIME, scattered), reaction)
        self._onset[changed] = t[changed] + reaction
        self._onset[~shown] = np.inf
        return shown

    def _start_primaries(self, t: np.ndarray) -> None:
        """2. Start the primary movements whose onset has come, from the plan's state at the
        onset (eq. (H1)), towards the (1b. scattered) aim."""
        s = self.subjects
        start = np.flatnonzero(t >= self._onset)
        if not start.size:
            return
        onset = self._onset[start]
        x_on = minimum_jerk(onset, self._t0[start], self._T[start], self._x0[start],
                            self._v0[start], self._a0[start], self._xe[start])[0]
        aim, factor = self._target[start], 1.0
        if self._scatter:
            z = self._draws(start)
            aim = s.aim_gain[start] * aim + s.aim_scatter[start] * z[0]
            factor = np.exp(s.duration_scatter[start] * z[2])
        aim = aim - s.edge_aim[start] * self.options.band * np.sign(aim - x_on)   # 1b.
        self._replan(start, onset, aim, aim - x_on, factor, primary=True)
        self._onset[start] = np.inf
        self._moved[start] = True
        self.primaries[start] += 1

    def _correct(self, t: np.ndarray, marker: np.ndarray, shown: np.ndarray,
                 in_band: np.ndarray) -> None:
        """4. Visual corrections: a submovement by the visual error ``target - marker`` once
        the marker has been out of the band, the last movement over, and the marker slower
        than ``correction_speed``, each for ``visual_delay``."""
        s, o = self.subjects, self.options
        out = shown & ~in_band
        self._out_since = np.where(out, np.where(np.isnan(self._out_since), t,
                                                 self._out_since), np.nan)
        # the error seen: out for a visual delay (NaN, in the band, compares False); 3b. too
        self._erring = self._moved & (t - self._out_since >= s.visual_delay)
        plan_end = self._t0 + self._T
        correct = np.flatnonzero(self._erring & np.isinf(self._onset)
                                 & (t >= plan_end + s.visual_delay)
                                 & (t - self._m_moving >= s.visual_delay)
                                 & (self._marker_speed <= s.correction_speed))  # delay 0
        if correct.size:
            error = self._target[correct] - marker[correct]
            short = s.edge_aim[correct] * o.band * np.sign(error)          # 1b.
            gain = s.correction_gain[correct]
            self._replan(correct, t[correct], self._xe[correct] + gain * (error - short),
                         gain * error)
            self.corrections[correct] += 1

    def _adapted_level(self, t: np.ndarray, q: np.ndarray) -> np.ndarray:
        """3b. The co-contraction level while a target is shown: full during a movement or a
        correction; once settled, ``g_s`` (``settled_cocontraction``) raised to full whenever
        the wrist moves faster than ``alarm_speed`` (the handler oscillates: the tick's
        finite difference of ``q``) or the marker has been out of the band for
        ``visual_delay`` (once a first movement has started; for a later target counted from
        its change, so during its reaction too), and relaxing back with time constant
        ``relax_time``, eq. (H4): ``g = g_s + (1 - g_s) h``, ``h = 1`` on an alarm, else
        ``h <- h exp(-dt / T_relax)``."""
        s = self.subjects
        speed, dt = self._speed, self._dt
        settled = t >= self._t0 + self._T            # no movement or correction under way
        decay = np.exp(-dt / s.relax_time)
        self._alarm = np.where(settled & ((speed > s.alarm_speed) | self._erring), 1.0,
                               self._alarm * decay)
        g_s = s.settled_cocontraction
        return np.where(settled, g_s + (1.0 - g_s) * self._alarm, 1.0)

    def _command(self, t: np.ndarray, q: np.ndarray, shown: np.ndarray) -> MuscleCommand:
        """3. The plan's feedforward and the co-contraction level, eq. (H3), with the noise
        factor of 5. (the saturation applies to the torque, :meth:`MuscleCommand.torque`)."""
        s, o = self.subjects, self.options
        x, xd, xdd = self.plan(t)
        g = np.where(self._moved & shown, self._adapted_level(t, q), o.rest_cocontraction)
        noise = self._noise_factor(t)
        feedforward = ((s.hand_inertia + o.load_inertia) * xdd
                       + (s.wrist_stiffness + self.expected_stiffness) * x
                       + (s.wrist_damping + self.expected_damping) * xd)
        return MuscleCommand(feedforward=noise * feedforward, activation=noise * g,
                             equilibrium=x, equilibrium_velocity=xd,
                             stiffness=s.cocontraction_stiffness,
                             damping=s.cocontraction_damping, max_torque=s.max_torque)

    def _noise_factor(self, t: np.ndarray) -> np.ndarray:
        """5. The signal-dependent noise's factor ``1 + c n`` [-], ``n`` a unit-variance AR(1)
        process in time: ``n_k = a n_{k-1} + sqrt(1 - a^2) w_k``, ``a = exp(-dt / tau_n)``."""
        dt = t - self._t_last
        a = np.where(np.isfinite(dt),
                     np.exp(-np.maximum(dt, 0.0) / self.options.noise_time_constant), 0.0)
        self._noise = a * self._noise + np.sqrt(1.0 - a * a) * self.rng.standard_normal(self.n)
        self._t_last = t.copy()
        return 1.0 + self.subjects.noise_coefficient * self._noise
