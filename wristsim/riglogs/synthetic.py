"""Synthetic movement logs: the simulator writes what the rig would log, with known parameters.

The tests of the log reader, the identification, the controller audit and the calibration use
these instead of the rig's own logs (which the project does not ship). One log per simulated
world, in the fields of :class:`wristsim.riglogs.format.MovementLog`:

- ``q``: the encoder angle the controller saw (the true angle quantized by
  :class:`wristsim.sim.sensor.SensorModel`, as the rig logs its encoder);
- ``qvel``: its backward difference over the period, the velocity the controller's D term
  used (``control.derivative_on = "measurement"``);
- ``tau``: the torque sample the controller saw (with the sensor model's noise);
- ``current``: the motor current that acted during the period (the command ``d`` periods old,
  with ``d = control.delay_samples``, clipped by the drive; the simulated drive is ideal, so
  measured = commanded);
- ``period``: the controller period; ``t``: tick times from 0.

The log ends at the tick where the movement ended.

Controller kinds (``controller``), what the log's current comes from
---------------------------------------------------------------------
``"admittance"``
    The project's controller at the log's gains (``cfg.control``): eqs. (C1)-(C4) of
    :mod:`wristsim.control`.
``"pd-only"``
    The admittance switched off: the PD holds the handler at zero, ``i = -P q - D qvel``.
    Simulated with the admittance stiffness :data:`PD_ONLY_STIFFNESS` (its reference shift
    ``y ~ tau / K`` is below 1e-6 rad for the movements' torques), while the log carries the
    gains the optimizer asked for, as the rig's files did.
``"soft"``
    The admittance with the inner P scaled by ``soft_factor`` (default
    :data:`SOFT_P_FACTOR`, the ratio of the two experiment days' identified P).

The rig's quirks (``quirks``, :class:`RigQuirks`)
-------------------------------------------------
Without them the log is the simulator's own record. With them it carries what the rig's
logs carry besides: the drive's velocity object, quantized to steps of
:data:`DRIVE_VELOCITY_STEP` (about 0.8976 rad/s at the handler), in place of ``qvel``; a
logged period with jitter (the control itself ran at the fixed SYNC period, only the
logged ``dt`` jitters); a first row with a wall-clock stamp instead of a period (``NaN`` in
:attr:`~wristsim.riglogs.format.MovementLog.period`); the first rows' burst, well under a
millisecond apart. The rig's D term acts on that velocity; the simulated controller's on the
backward difference, so the logged current is the simulated one plus ``D (v - v_q)`` of ``d``
periods before (clipped by the drive): the current had the D term seen the drive's velocity.
The physics ran with the simulated current, which differs by at most ``D s / 2`` (30 mA at the
identified D = 65 mA/(rad/s)). The lag of the current behind its inputs is
``control.delay_samples`` (the rig's 3 periods: set it in ``cfg``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, MovementLog
from wristsim.sim.sensor import SensorModel
from wristsim.sim.subjects import Subjects

__all__ = ["CONTROLLER_KINDS", "DRIVE_VELOCITY_STEP", "PD_ONLY_STIFFNESS", "SOFT_P_FACTOR",
           "RigQuirks", "add_rig_quirks", "rig_file_name", "simulate_logs", "write_rig_log"]

#: What can produce a synthetic log's current (module docstring).
CONTROLLER_KINDS = ("admittance", "pd-only", "soft")
#: Step of the drive's velocity object at the handler [rad/s] (the rig's logged ``qvel``).
DRIVE_VELOCITY_STEP: float = 2.0 * math.pi / 7.0
#: Admittance stiffness [Nm/rad] that stands for "admittance off" in the simulation.
PD_ONLY_STIFFNESS: float = 1.0e6
#: Inner-P factor of the ``"soft"`` controller: 2594 / 10337 mA/rad, the rig's 31 Aug and
#: 8 Sep 2021 medians (``wristsim sysid``, by session).
SOFT_P_FACTOR: float = 0.25


@dataclass(frozen=True)
class RigQuirks:
    """What the rig's logs carry besides the signals (module docstring).

    Attributes
    ----------
    velocity_step : float
        Quantization step of the logged velocity [rad/s]; 0 keeps the backward difference.
    jitter_sd : float
        Standard deviation of the logged period's jitter [s] (clipped at 4 sd).
    n_burst : int
        Rows after the first logged ``burst_period`` [s] apart.
    clock_stamp : bool
        The first row's ``dt`` is a wall-clock stamp (period ``NaN``).
    seed : int
        Seed of the jitter (world ``w`` draws from ``default_rng([seed, w])``).
    """

    velocity_step: float = DRIVE_VELOCITY_STEP
    jitter_sd: float = 0.5e-3
    n_burst: int = 3
    burst_period: float = 5.0e-5
    clock_stamp: bool = True
    seed: int = 0


def add_rig_quirks(log: MovementLog, quirks: RigQuirks, cfg: Config, world: int = 0
                   ) -> MovementLog:
    """The log with the rig's quirks: quantized velocity, jittered period, stamp and burst.

    ``v_q = s round(v / s)`` with ``s = quirks.velocity_step`` replaces ``qvel = v``, and the
    current becomes ``clip(i_k + D (v_{k-d} - v_q,{k-d}), -I_max, I_max)`` (``D = kd / k_t``
    [A/(rad/s)], ``d = control.delay_samples``, ``I_max = rig.current_limit``; rows the
    simulated drive clamped stay at the clamp: the module docstring);
    ``period_k = T + e_k``, ``e_k ~ N(0, jitter_sd^2)`` clipped at 4 sd; ``t`` is the
    cumulative sum of the periods (from 0, the stamp counting as 0).
    """
    n = len(log)
    qvel, current = log.qvel, log.current
    if quirks.velocity_step > 0 and qvel is not None:
        qvel = quirks.velocity_step * np.round(qvel / quirks.velocity_step)
        d, lim = cfg.control.delay_samples, cfg.rig.current_limit
        fix = np.zeros(n)
        fix[d:] = cfg.control.kd / cfg.rig.torque_constant * (log.qvel - qvel)[:n - d]
        clipped = np.abs(current) >= lim * (1.0 - 1e-12)     # the drive's clamp stays
        current = np.where(clipped, current, np.clip(current + fix, -lim, lim))
    rng = np.random.default_rng([quirks.seed, world])
    sd = quirks.jitter_sd
    period = log.period + np.clip(sd * rng.standard_normal(n), -4 * sd, 4 * sd)
    n_burst = max(0, min(quirks.n_burst, n - 1))
    period[1:1 + n_burst] = quirks.burst_period
    if quirks.clock_stamp:
        period[0] = np.nan
    t = np.cumsum(np.where(np.isfinite(period), period, 0.0))
    t -= t[0]
    return replace(log, qvel=qvel, current=current, current_cmd=current.copy(), period=period,
                   t=t, n_burst=n_burst)


def _controller_config(cfg: Config, controller: str, soft_factor: float) -> Config:
    if controller not in CONTROLLER_KINDS:
        raise ValueError(f"unknown controller kind {controller!r}; one of "
                         + ", ".join(CONTROLLER_KINDS))
    if controller == "soft":
        return cfg.with_overrides({"control.kp": cfg.control.kp * soft_factor})
    return cfg


def simulate_logs(cfg: Config, B: ArrayLike, K: ArrayLike, subjects: Subjects,
                  rng: np.random.Generator | Sequence[SeedLike],
                  metadata: Mapping[str, str] | None = None, *,
                  controller: str = "admittance", quirks: RigQuirks | None = None,
                  soft_factor: float = SOFT_P_FACTOR) -> list[MovementLog]:
    """Simulate one movement per world and return what the rig would have logged.

    Parameters
    ----------
    cfg : Config
    B, K : array_like
        Admittance damping [Nms/rad] and stiffness [Nm/rad] per world (SI): the gains the
        logs carry.
    subjects : Subjects
    rng : Generator or sequence of seeds
        As for :func:`wristsim.sim.movements.run_movements`.
    metadata : mapping, optional
        Extra metadata for every log (e.g. ``subject``, ``mode``); the project format's
        required keys get defaults (``source = "sim"``).
    controller : {"admittance", "pd-only", "soft"}
        What produces the current (module docstring).
    quirks : RigQuirks, optional
        Add the rig's quirks (module docstring).
    soft_factor : float
        Inner-P factor of ``"soft"``.

    Returns
    -------
    list of MovementLog
        ``K_rig``/``B_rig`` are the SI gains over :data:`wristsim.riglogs.format.RIG_GAIN_PERIOD_S`.
    """
    from wristsim.sim.movements import run_movements

    run_cfg = _controller_config(cfg, controller, soft_factor)
    B = np.atleast_1d(np.asarray(B, dtype=float))
    K = np.atleast_1d(np.asarray(K, dtype=float))
    K_run = np.full_like(K, PD_ONLY_STIFFNESS) if controller == "pd-only" else K
    result = run_movements(run_cfg, B, K_run, subjects, rng, record=True)
    B, K = np.broadcast_to(B, result.B.shape), np.broadcast_to(K, result.K.shape)
    tr = result.trace
    quantize = SensorModel(cfg.with_overrides({"sensor.noise_std": 0.0,
                                               "sensor.resolution": 0.0}), None)
    T = cfg.control.period
    scale = cfg.rig.gear_ratio * cfg.rig.torque_constant
    out = []
    for w in range(result.B.size):
        n = int(tr.active[w].sum())
        n = max(n, 2)
        theta = quantize.measure(tr.q[w, :n], np.zeros(n))[0]
        qvel = np.diff(theta, prepend=theta[0]) / T
        current = tr.tau_motor[w, :n] / scale
        meta = {"B_y [Nms/rad]": repr(float(B[w])),
                "K_y [Nm/rad]": repr(float(K[w])), "rate_hz": repr(cfg.control.rate_hz),
                "mode": "fixed", "generation": "0", "individual": str(w), "subject": "sim",
                "criterion": cfg.passivity.criterion, "passive": "true", "stopped_by": "",
                "source": "sim", "reason": str(result.metrics.reason[w])}
        meta.update(metadata or {})
        log = MovementLog(
            t=tr.t[:n].copy(), q=theta, qvel=qvel, tau=tr.tau_meas[w, :n].copy(),
            current=current, current_cmd=current.copy(), period=np.full(n, T),
            flags=np.zeros(n, dtype=np.int64), metadata=meta,
            K_rig=float(K[w]) / RIG_GAIN_PERIOD_S, B_rig=float(B[w]) / RIG_GAIN_PERIOD_S,
            K_y=float(K[w]), B_y=float(B[w]), path="", fmt="wristsim", n_burst=0)
        out.append(log if quirks is None else add_rig_quirks(log, quirks, cfg, w))
    return out


def rig_file_name(generation: int, individual: int, K_rig: float, B_rig: float) -> str:
    """The rig's file name of a movement, ``gNN_iNN_K<K>_B<B>.csv`` (gains in rig units)."""
    return f"g{generation:02d}_i{individual:02d}_K{K_rig:.2f}_B{B_rig:.2f}.csv"


#: A wall-clock stamp [ms] written in place of the first row's period when it is ``NaN``.
_STAMP_MS = 1.6e12


def write_rig_log(path: str | Path, log: MovementLog, *, indexed: bool = True) -> None:
    """Write a log in the rig's game dialect: ``q [rad], qvel [rad/s], tau [Nm], i [mA],
    dt [ms]`` (with ``indexed``, the optimization runs' unnamed leading index column), numbers
    to 6 significant digits and the current in whole mA, as the rig's logger prints them; a
    ``NaN`` period becomes a wall-clock stamp. The gains go into the file name
    (:func:`rig_file_name`), not the file."""
    dt = np.where(np.isfinite(log.period), log.period * 1e3, _STAMP_MS)
    cols = [log.q, log.qvel, log.tau, np.round(log.current * 1e3), dt]
    head = "q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]"
    lines = [("," if indexed else "") + head]
    for k in range(len(log)):
        cells = ",".join(f"{c[k]:.6g}" for c in cols)
        lines.append(f"{k},{cells}" if indexed else cells)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
