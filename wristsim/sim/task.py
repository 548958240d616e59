"""The paper's movement task and its two metrics, with instability detection.

One movement (one evaluation of one individual, paper Sec. IV-A): the flexion target
appears at ``t = 0``; the subject moves the handler into the band ``|q - target| <=
task.tolerance`` and holds it there ``task.hold_time`` (the target is reached at the first
tick at least ``hold_time`` after the first tick seen inside; leaving the band resets it);
then the extension target appears, and the same again. With ``task.hold_rule = "gauge"`` the
hold is the game's (the paper's slider game, see models/README.md): a gauge that fills by one
tick per tick inside the band and drains by one per tick outside (never below empty), the
target complete when it has filled for ``hold_time``. With ``task.target_spread > 0`` each
movement's two targets are drawn uniformly within ``+-target_spread`` of
``target_flexion``/``target_extension`` (:func:`draw_targets`), as the game drew them.
Metrics:

- ``tau_rms`` [Nm]: RMS of the measured interaction (flange) torque over the movement,
  each sample held for its period, eq. (T1): ``sqrt(sum_{k < k_end} tau_k^2 T / t_end)``
  (the sample at the end tick starts a period after the movement);
- ``T_total`` [s]: time at which the second hold completes.

A movement also ends, flagged with its ``reason``, when (checked every tick, first wins):

- ``"range_of_motion"``: ``|q|`` within ``task.rom_margin`` of the mechanical stops;
- ``"velocity"``: ``|qvel| > task.velocity_limit``;
- ``"oscillation"``: ``task.oscillation_reversals`` velocity reversals, each after a peak
  speed above ``task.oscillation_velocity``, within ``task.oscillation_window``;
- ``"energy"``: the Hannaford-Ryu passivity observer, eq. (T2),
  ``E_k = E_{k-1} + T tau_k qvel_k`` (energy that entered the robot through the flange,
  J), falls below ``-task.energy_bound``: the robot returned more energy than it received;
- ``"timeout"``: ``task.timeout`` reached (not unstable, but penalized).

Penalty: a movement ended by any of these gets ``T_total = task.timeout`` and
``tau_rms = max(measured, k_r k_t I_max)`` (the largest torque the robot can apply at the
handler), so that the optimizer ranks it behind every completed movement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

from wristsim.config import Config
from wristsim.noise import WorldNoise

__all__ = ["REASONS", "MovementMetrics", "Task", "draw_targets", "energy_bound_exceeded",
           "movement_ticks"]

REASONS = ("", "range_of_motion", "velocity", "oscillation", "energy", "timeout")
_UNSTABLE = np.array([False, True, True, True, True, False])


def draw_targets(cfg: Config, noise: WorldNoise) -> NDArray[np.float64]:
    """Each world's flexion and extension target [rad], shape ``(N, 2)``: the configured ones,
    each moved by a uniform draw within ``+-task.target_spread`` (none when it is 0).

    ``noise`` is the worlds' target stream (one standard normal per target, mapped to a
    uniform through the normal CDF), so a world's targets do not depend on the batch.
    """
    t = cfg.task
    centre = np.tile([t.target_flexion, t.target_extension], (noise.n, 1))
    if t.target_spread == 0:
        return centre
    u = ndtr(np.stack([noise.standard_normal(noise.n) for _ in range(2)], axis=1))
    return centre + t.target_spread * (2.0 * u - 1.0)


def movement_ticks(cfg: Config) -> int:
    """Control ticks a movement may take, its end tick included.

    Parameters
    ----------
    cfg : Config
        ``task.timeout`` [s] and ``control.period`` [s].

    Returns
    -------
    int
        ``ceil(task.timeout / T) + 1``: ticks ``0 .. ceil(timeout / T)``, the last one the tick
        at which a movement still running times out. The simulator's plants and the rig loop
        size their per-tick records with it.
    """
    return int(np.ceil(cfg.task.timeout / cfg.control.period)) + 1


def energy_bound_exceeded(cfg: Config, energy: ArrayLike) -> NDArray[np.bool_] | bool:
    """Whether the passivity observer's energy is below ``-task.energy_bound``, eq. (T2).

    The one test of the bound: the task's ``"energy"`` stop and the rig supervisor's
    ``energy-bound`` stop both call it.

    Parameters
    ----------
    cfg : Config
        ``task.energy_bound`` [J].
    energy : array_like
        Observer energy ``E_k`` [J] (energy that entered the robot through the flange), one
        value per world.

    Returns
    -------
    ndarray of bool or bool
        True where the robot returned more than ``task.energy_bound`` of energy (a bool for
        a scalar ``energy``).
    """
    exceeded = np.asarray(energy, dtype=float) < -cfg.task.energy_bound
    return bool(exceeded) if exceeded.ndim == 0 else exceeded


@dataclass(frozen=True)
class MovementMetrics:
    """Per-world results of one movement (arrays of shape (N,)).

    Attributes
    ----------
    tau_rms : RMS measured interaction torque [Nm] (penalized if not completed).
    T_total : movement time [s] (``task.timeout`` if not completed).
    completed : both holds completed before any stop condition.
    unstable : ended by an instability condition.
    reason : ``""`` if completed, else one of :data:`REASONS`.
    t_end : time the movement ended [s] (unpenalized).
    tau_rms_measured : the RMS torque before any penalty [Nm].
    """

    tau_rms: NDArray[np.float64]
    T_total: NDArray[np.float64]
    completed: NDArray[np.bool_]
    unstable: NDArray[np.bool_]
    reason: NDArray[np.str_]
    t_end: NDArray[np.float64]
    tau_rms_measured: NDArray[np.float64]

    def as_records(self) -> list[dict]:
        """One JSON-ready dict per world."""
        return [{"tau_rms": float(a), "T_total": float(b), "unstable": bool(c),
                 "reason": str(d), "completed": bool(e)}
                for a, b, c, d, e in zip(self.tau_rms, self.T_total, self.unstable,
                                         self.reason, self.completed, strict=True)]


class Task:
    """Vectorized state machine of the flexion/extension movement over N worlds.

    Parameters
    ----------
    cfg : Config
    n : int
        Number of worlds.
    targets : array_like, shape (N, 2), optional
        Flexion and extension target angles per world [rad]; default
        ``(task.target_flexion, task.target_extension)``.
    """

    def __init__(self, cfg: Config, n: int, targets: ArrayLike | None = None) -> None:
        t = cfg.task
        self.cfg = cfg
        self.n = n
        self.T = cfg.control.period
        if targets is None:
            targets = np.tile([t.target_flexion, t.target_extension], (n, 1))
        self.targets = np.broadcast_to(np.asarray(targets, dtype=float), (n, 2)).copy()
        self._rom_limit = lim = cfg.rig.range_of_motion - t.rom_margin
        if np.any(np.abs(self.targets) + t.tolerance >= lim):
            raise ValueError(f"targets +- tolerance must lie inside +-{lim:.3g} rad "
                             "(range of motion less the instability margin)")
        self.phase = np.zeros(n, dtype=np.int64)        # 0: flexion, 1: extension, 2: done
        self.dwell_ticks = np.zeros(n, dtype=np.int64)    # ticks inside the band so far
        self.hold_ticks = round(t.hold_time / self.T)
        self._gauge = t.hold_rule == "gauge"
        self._in_band = np.zeros(n, dtype=bool)
        self.active = np.ones(n, dtype=bool)
        self.reason_code = np.zeros(n, dtype=np.int64)
        self.t_end = np.full(n, np.nan)
        self.sum_tau2 = np.zeros(n)
        self.n_samples = np.zeros(n, dtype=np.int64)     # torque samples summed so far
        self.energy = np.zeros(n)
        self.prev_sign = np.zeros(n)
        self.peak_speed = np.zeros(n)
        self._reversals = np.full((n, t.oscillation_reversals), -np.inf)
        self._rev_head = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)

    @property
    def target(self) -> NDArray[np.float64]:
        """Current target angle per world [rad] (the last one once done)."""
        return self.targets[self._rows, np.minimum(self.phase, 1)]

    @property
    def in_band(self) -> NDArray[np.bool_]:
        """Whether the marker is inside the current target band (set by :meth:`update`)."""
        return self._in_band

    @property
    def done(self) -> NDArray[np.bool_]:
        return ~self.active

    def update(self, t: float, q: ArrayLike, qvel: ArrayLike, tau: ArrayLike) -> None:
        """Advance one controller tick at time ``t`` [s].

        Parameters
        ----------
        q, qvel : handler angle [rad] and velocity [rad/s].
        tau : measured flange torque [Nm].
        """
        c = self.cfg.task
        q, qvel, tau = (np.asarray(a, dtype=float) for a in (q, qvel, tau))
        act = self.active
        self.energy += np.where(act, self.T * tau * qvel, 0.0)                    # (T2)
        self._in_band = np.abs(q - self.target) <= c.tolerance
        # outside the band the continuous hold starts again, the game's gauge drains
        outside = 0 if not self._gauge else np.maximum(self.dwell_ticks - 1, 0)
        self.dwell_ticks = np.where(self._in_band & act, self.dwell_ticks + 1, outside)
        # the band was first seen (dwell_ticks - 1) periods ago: held long enough?
        reached = act & (self.dwell_ticks - 1 >= self.hold_ticks)
        self.phase = np.where(reached, self.phase + 1, self.phase)
        self.dwell_ticks = np.where(reached, 0, self.dwell_ticks)
        finished = reached & (self.phase >= 2)

        # oscillation: ring buffer of the last R reversal times per world
        sign = np.sign(qvel)
        self.peak_speed = np.maximum(self.peak_speed, np.abs(qvel))
        rev = act & (sign != 0) & (self.prev_sign != 0) & (sign != self.prev_sign) \
            & (self.peak_speed > c.oscillation_velocity)
        idx = np.nonzero(rev)[0]
        self._reversals[idx, self._rev_head[idx]] = t
        self._rev_head[idx] = (self._rev_head[idx] + 1) % self._reversals.shape[1]
        self.peak_speed = np.where(sign != self.prev_sign, 0.0, self.peak_speed)
        self.prev_sign = np.where(sign != 0, sign, self.prev_sign)
        oscillating = (t - self._reversals.min(axis=1)) <= c.oscillation_window

        # the stop conditions in REASONS' order, the first listed wins: written last
        code = np.zeros(self.n, dtype=np.int64)
        if t >= c.timeout - 0.5 * self.T:
            code[:] = 5
        for number, cond in ((4, energy_bound_exceeded(self.cfg, self.energy)),
                             (3, oscillating), (2, np.abs(qvel) > c.velocity_limit),
                             (1, np.abs(q) >= self._rom_limit)):
            code[cond] = number
        stop = act & ~finished & (code > 0)
        self.reason_code = np.where(stop, code, self.reason_code)
        ended = finished | stop
        # sample k stands for [kT, (k+1)T): it belongs to the movement unless it ended now
        go_on = act & ~ended
        self.sum_tau2 += np.where(go_on, tau * tau * self.T, 0.0)                 # (T1)
        self.n_samples += go_on
        self.t_end = np.where(ended, t, self.t_end)
        self.active = act & ~ended

    def metrics(self) -> MovementMetrics:
        """Metrics of every world; worlds still active count as timed out now."""
        t_end = np.where(np.isnan(self.t_end), self.cfg.task.timeout, self.t_end)
        code = np.where(self.active, REASONS.index("timeout"), self.reason_code)
        completed = code == 0
        rms = np.sqrt(self.sum_tau2 / (np.maximum(self.n_samples, 1) * self.T))
        rig = self.cfg.rig
        cap = rig.gear_ratio * rig.max_motor_torque
        return MovementMetrics(
            tau_rms=np.where(completed, rms, np.maximum(rms, cap)),
            T_total=np.where(completed, t_end, self.cfg.task.timeout),
            completed=completed,
            unstable=_UNSTABLE[code],
            reason=np.array(REASONS, dtype=object)[code].astype(str),
            t_end=t_end,
            tau_rms_measured=rms,
        )
