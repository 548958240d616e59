"""The fixed-rate loop: a rig as a plant of the project's one per-tick loop.

:class:`RigPlant` adapts a :class:`hardware.rig.Rig` to :class:`wristsim.tick.Plant`, so
that :func:`wristsim.tick.closed_loop` runs the rig with the same
:class:`wristsim.control.AdmittanceController` the simulator runs. At tick ``k``:

1. ``sense(k)``: wait for the tick's slot ``t0 + k T`` (:class:`Pacer`; free-running: no
   wait), read the rig (on CAN: SYNC and strain-gauge request out, the two TPDOs and two
   sensor replies in by ``hardware.reply_deadline`` periods), update the task
   (:class:`wristsim.sim.task.Task`, the game's targets ``task.target_flexion/extension``) and
   run the supervisor (:class:`hardware.supervisor.Supervisor`);
2. the controller's step (in ``closed_loop``);
3. ``actuate(k, torque)``: if the supervisor called a stop, the motor is stopped at once
   (current set value 0, quick stop, disable) and the loop ends; if the task is over, an
   orderly shut-down; else the motor current ``torque / k_t`` goes out.

Every tick is recorded (time, angle, velocity, torque, measured and commanded current,
measured period, flags) for the movement's CSV. Ctrl-C stops the motor the same way
(``operator-abort``); any other exception too, and is raised again.

Timing: the slot of tick ``k`` is fixed (no drift); ``jitter`` is the measured period less
``T``; a cycle ``overruns`` when its work (slot wait excluded) takes longer than ``T``. On a
CAN rig the cycle's frames are sent and read in the loop's own thread
(:class:`hardware.cycle.CycleBus`); the garbage collector is paused while the ticks run, and
``rt_priority`` puts the loop's thread under ``SCHED_FIFO`` with the memory locked
(:mod:`hardware.realtime`).
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hardware.realtime import RealtimeScheduling, RealtimeStatus
from hardware.rig import FLAGS, Rig
from hardware.supervisor import OPERATOR_ABORT, Supervisor
from wristsim.config import Config
from wristsim.control import AdmittanceController
from wristsim.errors import InputError
from wristsim.passivity import margin
from wristsim.sim.task import MovementMetrics, Task, movement_ticks
from wristsim.tick import closed_loop

__all__ = ["GateVerdict", "MovementResult", "NonPassiveRefused", "Pacer", "RigPlant",
           "StartRefused", "TimingStats", "benchmark_note", "gate", "is_benchmark",
           "run_movement"]


class NonPassiveRefused(InputError):
    """The gains are not passive under the configured criterion: nothing was sent."""


class StartRefused(RuntimeError):
    """The handler is not at neutral (``hardware.start_tolerance``): nothing was sent."""


@dataclass(frozen=True)
class TimingStats:
    """Measured loop timing [s]: period jitter percentiles and the overrun count."""

    jitter_p50: float
    jitter_p99: float
    jitter_max: float
    overruns: int
    busy_p99: float           #: 99th percentile of the work per cycle [s]
    n: int

    @classmethod
    def from_starts(cls, starts: NDArray[np.float64], busy: NDArray[np.float64],
                    period: float) -> TimingStats:
        if len(starts) < 2:
            return cls(0.0, 0.0, 0.0, int(np.sum(busy > period)), 0.0, len(starts))
        jitter = np.abs(np.diff(starts) - period)
        return cls(float(np.percentile(jitter, 50)), float(np.percentile(jitter, 99)),
                   float(jitter.max()), int(np.sum(busy > period)),
                   float(np.percentile(busy, 99)), len(starts))


class Pacer:
    """Holds each tick to its slot ``t0 + k T`` (sleep, then spin the last 0.5 ms)."""

    SPIN_S = 5e-4

    def __init__(self, period: float, realtime: bool) -> None:
        self.period, self.realtime = period, realtime
        self.t0: float | None = None

    def wait(self, k: int) -> float:
        """Block until tick ``k``'s slot (realtime) and return the cycle's start time."""
        now = time.perf_counter()
        if self.t0 is None:
            self.t0 = now
            return now
        if not self.realtime:
            return now
        slot = self.t0 + k * self.period
        if slot - now > self.SPIN_S:
            time.sleep(slot - now - self.SPIN_S)
        while (now := time.perf_counter()) < slot:
            pass
        return now


@dataclass
class MovementResult:
    """One movement on the rig: the task's metrics, why it stopped, every tick."""

    B: float
    K: float
    metrics: MovementMetrics
    stopped_by: str
    stop_tick: int | None
    rows: dict[str, NDArray]
    timing: TimingStats
    period: float
    #: what the loop's thread ran under (:class:`hardware.realtime.RealtimeScheduling`)
    scheduling: RealtimeStatus

    @property
    def n_ticks(self) -> int:
        return len(self.rows["t"])

    def outcome_fields(self) -> dict:
        """``tau_rms``, ``T_total``, ``unstable``, ``reason``, ``completed`` of the movement.

        A supervisor stop keeps the task's timeout penalty (the task was still running) and
        counts as unstable with the stop reason.
        """
        m = self.metrics
        out = {"tau_rms": float(m.tau_rms[0]), "T_total": float(m.T_total[0]),
               "unstable": bool(m.unstable[0]), "reason": str(m.reason[0]),
               "completed": bool(m.completed[0])}
        if self.stopped_by and not self.stopped_by.startswith("unstable:"):
            out.update(unstable=True, reason=self.stopped_by, completed=False)
        return out

    def measured_fields(self) -> dict:
        """What the movement measured, unpenalized, beside :meth:`outcome_fields`.

        ``penalized``: :meth:`outcome_fields`' ``tau_rms`` and ``T_total`` are the optimizer's
        penalty values (the movement did not complete: at least the motor's torque cap, and
        ``task.timeout``), not measurements; ``tau_rms_measured`` [Nm] is the RMS of the
        measured torque over the movement's ticks, ``T_total_measured`` [s] its duration to
        its end or stop.
        """
        m = self.metrics
        stopped = bool(self.stopped_by) and not self.stopped_by.startswith("unstable:")
        t_end = float(self.rows["t"][-1]) if stopped and self.n_ticks else float(m.t_end[0])
        return {"penalized": not self.outcome_fields()["completed"],
                "tau_rms_measured": float(m.tau_rms_measured[0]), "T_total_measured": t_end}


class RigPlant:
    """A rig as a :class:`wristsim.tick.Plant` (see the module notes)."""

    def __init__(self, cfg: Config, rig: Rig, task: Task, supervisor: Supervisor,
                 pacer: Pacer, n_ticks: int) -> None:
        self.cfg, self.rig, self.task, self.supervisor, self.pacer = (cfg, rig, task,
                                                                      supervisor, pacer)
        self.period, self.k_t = cfg.control.period, cfg.rig.torque_constant
        self.deadline = cfg.hardware.reply_deadline * self.period
        if not pacer.realtime:
            # free-running (the emulator only): ticks are not wall time, so a reply is late
            # only when it does not come at all
            self.deadline = max(self.deadline, 1.0)
        self.rows = {k: np.full(n_ticks, np.nan) for k in
                     ("t", "q", "qvel", "tau", "current", "current_cmd", "dt", "busy")}
        self.rows["flags"] = np.zeros(n_ticks, dtype=np.int64)
        self.stopped_by, self.stop_tick = "", None
        self._start = self._prev_start = 0.0
        self._theta = self._tau = 0.0
        self._n = 0
        self._k = 0                         # the tick in progress

    def sense(self, k: int) -> tuple[NDArray, NDArray]:
        self._k = k
        start = self.pacer.wait(k)
        r = self.rig.read(k, time.monotonic() + self.deadline)
        t = k * self.period
        finite = all(math.isfinite(v) for v in (r.q, r.qvel, r.tau))
        if finite:
            self.task.update(t, np.array([r.q]), np.array([r.qvel]), np.array([r.tau]))
            self._theta, self._tau = r.q, r.tau
        reason = self.supervisor.check(r, self.task)
        if reason and not self.stopped_by:
            self.stopped_by, self.stop_tick = reason, k
        rw = self.rows
        flags = r.flags
        if self.pacer.realtime and k > 0 and start - self.pacer.t0 - k * self.period \
                >= self.period:
            flags |= FLAGS["late"]                      # a whole slot late
        for key, v in (("t", t), ("q", r.q), ("qvel", r.qvel), ("tau", r.tau),
                       ("current", r.current), ("dt", start - self._start if k else 0.0)):
            rw[key][k] = v
        rw["flags"][k] = flags
        self._start = start
        self._n = k + 1
        return np.array([self._theta]), np.array([self._tau])

    def actuate(self, k: int, torque: NDArray) -> bool:
        rw = self.rows
        if self.stopped_by:
            self.rig.safe_stop()
            rw["current_cmd"][k] = 0.0
            rw["flags"][k] |= FLAGS["stop"]
            rw["busy"][k] = time.perf_counter() - self._start
            return False
        if not self.task.active[0]:
            self.rig.shut_down()
            rw["current_cmd"][k] = 0.0
            rw["busy"][k] = time.perf_counter() - self._start
            return False
        rw["current_cmd"][k] = self.rig.command_current(k, float(torque[0]) / self.k_t)
        rw["busy"][k] = time.perf_counter() - self._start
        return True

    def abort(self, reason: str) -> None:
        """Stop the motor now (Ctrl-C, an exception) and record why."""
        self.rig.safe_stop()
        if not self.stopped_by:
            self.stopped_by, self.stop_tick = reason, self._k
        if self._n:
            self.rows["current_cmd"][self._n - 1] = 0.0
            self.rows["flags"][self._n - 1] |= FLAGS["stop"]

    def trimmed(self) -> dict[str, NDArray]:
        return {k: v[:self._n] for k, v in self.rows.items()}


@dataclass(frozen=True)
class GateVerdict:
    """What the gate decided of a gain pair, once, before anything moves (:func:`gate`).

    Attributes
    ----------
    B, K : float
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    criterion : str
        The passivity criterion it was judged by.
    margin : float
        Its margin under ``criterion`` (>= 0: passive).
    benchmark : bool
        It is the configured benchmark (:func:`is_benchmark`).
    allowed : bool
        The operator allowed non-passive gains (``--allow-non-passive``).
    """

    B: float
    K: float
    criterion: str
    margin: float
    benchmark: bool
    allowed: bool

    @property
    def passive(self) -> bool:
        return bool(self.margin >= 0)

    @property
    def let_through(self) -> bool:
        """Rejected by the criterion but run as the paper's reference (to be marked)."""
        return not self.passive and not self.allowed and self.benchmark

    @property
    def admitted(self) -> bool:
        """May reach the rig: passive, the benchmark, or allowed by the operator."""
        return self.passive or self.allowed or self.benchmark

    @property
    def note(self) -> str | None:
        """The ledger event and log line of a benchmark let through (None otherwise)."""
        return benchmark_note(self.B, self.K, self.criterion, self.margin) \
            if self.let_through else None

    def admit(self) -> GateVerdict:
        """Itself if admitted; else :class:`NonPassiveRefused` (nothing has moved)."""
        if not self.admitted:
            raise NonPassiveRefused(
                f"B = {self.B:g} Nms/rad, K = {self.K:g} Nm/rad is not passive under the "
                f"'{self.criterion}' criterion (margin {self.margin:.3g}): refused before any "
                "motion (--allow-non-passive overrides)")
        return self


def gate(cfg: Config, B: float, K: float, criterion: str | None = None,
         allow_non_passive: bool = False) -> GateVerdict:
    """The gate before every rig movement: the verdict on ``(B, K)``, refused unless admitted.

    A pair the criterion rejects is refused, except the configured benchmark (the paper's
    reference, let through and marked: :attr:`GateVerdict.note`) and with
    ``allow_non_passive``.

    Parameters
    ----------
    cfg : Config
    B, K : float
        Admittance damping [Nms/rad] and stiffness [Nm/rad].
    criterion : str, optional
        Passivity criterion; default ``passivity.criterion``.
    allow_non_passive : bool
        Admit a negative margin (the operator's override).

    Raises
    ------
    NonPassiveRefused
        The verdict is not :attr:`~GateVerdict.admitted`.
    """
    crit = criterion or cfg.passivity.criterion
    m = float(np.asarray(margin(cfg, B, K, crit)).reshape(-1)[0])
    return GateVerdict(float(B), float(K), crit, m, is_benchmark(cfg, B, K),
                       bool(allow_non_passive)).admit()


def is_benchmark(cfg: Config, B: float, K: float) -> bool:
    """Whether ``(B, K)`` is the configured benchmark ``(optim.fixed_B, optim.fixed_K)``: the
    paper's reference controller, which runs as configured whatever the criterion says of it
    (it is marked non-passive in the ledger and the movement log when the criterion rejects
    it)."""
    return bool(np.isclose(B, cfg.optim.fixed_B, rtol=1e-12, atol=0.0)
                and np.isclose(K, cfg.optim.fixed_K, rtol=1e-12, atol=0.0))


def benchmark_note(B: float, K: float, crit: str, m: float) -> str:
    """The ledger event and log line of a non-passive benchmark let through the gate."""
    return (f"the configured benchmark B = {B:g} Nms/rad, K = {K:g} Nm/rad is not passive "
            f"under the '{crit}' criterion (margin {m:.3g}): let through the gate as the "
            "paper's reference")


def run_movement(cfg: Config, rig: Rig, B: float, K: float, *, theta0: float,
                 realtime: bool, criterion: str | None = None,
                 allow_non_passive: bool = False,
                 supervisor: Supervisor | None = None,
                 verdict: GateVerdict | None = None,
                 rt_priority: int | None = None) -> MovementResult:
    """One movement on an open rig with admittance gains ``B`` [Nms/rad], ``K`` [Nm/rad].

    The gains pass the gate (:func:`gate`) and the
    handler's angle ``theta0`` [rad] against ``hardware.start_tolerance`` before the drive
    is enabled; then :func:`wristsim.tick.closed_loop` runs the rig for at most
    ``task.timeout`` (:func:`wristsim.sim.task.movement_ticks` ticks). The task's targets are
    the game's, ``task.target_flexion/target_extension``.

    Parameters
    ----------
    supervisor : Supervisor, optional
        Default :class:`hardware.supervisor.Supervisor` (the loop benchmark passes one that
        only counts).
    verdict : GateVerdict, optional
        The gate's verdict on these gains if the caller has it already (:func:`gate`; it is
        not computed again, and one not admitted is still refused).
    rt_priority : int, optional
        Run the ticks under ``SCHED_FIFO`` at this priority with the memory locked, when the
        process may (:class:`hardware.realtime.RealtimeScheduling`); the result's
        ``scheduling`` says what it got. None: normal scheduling.

    Raises
    ------
    NonPassiveRefused, StartRefused
        Before any frame goes out.
    """
    if verdict is None:
        gate(cfg, B, K, criterion, allow_non_passive)
    elif (verdict.B, verdict.K) != (float(B), float(K)):
        raise ValueError(f"the verdict is on B = {verdict.B:g}, K = {verdict.K:g}, not on "
                         f"B = {B:g}, K = {K:g}")
    else:
        verdict.admit()
    if abs(theta0) > cfg.hardware.start_tolerance:
        raise StartRefused(f"the handler is at {theta0:.3f} rad: bring it within "
                           f"{cfg.hardware.start_tolerance:g} rad of neutral to start")
    period = cfg.control.period
    n_ticks = movement_ticks(cfg)
    # the loop's total lag is control.delay_samples: the rig's own share is not added again
    controller = AdmittanceController(
        cfg, B, K, delay_samples=max(0, cfg.control.delay_samples - rig.own_delay_samples))
    controller.reset(theta0)
    task = Task(cfg, 1)
    plant = RigPlant(cfg, rig, task, supervisor or Supervisor(cfg), Pacer(period, realtime),
                     n_ticks)
    rig.enable()
    rt = RealtimeScheduling(rt_priority)
    collecting = gc.isenabled()
    try:
        with rt:
            gc.disable()           # no collector pause in a cycle; the ticks' objects are
            try:               # freed by reference counting
                closed_loop(plant, controller, n_ticks)
            finally:
                if collecting:
                    gc.enable()
    except KeyboardInterrupt:
        plant.abort(OPERATOR_ABORT)
    except BaseException:
        plant.abort("exception")
        raise
    rows = plant.trimmed()
    starts = np.cumsum(rows["dt"])
    timing = TimingStats.from_starts(starts, rows["busy"], period)
    return MovementResult(float(B), float(K), task.metrics(), plant.stopped_by,
                          plant.stop_tick, rows, timing, period, rt.status)
