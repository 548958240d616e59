r"""What ran on the rig, identified from movement logs: the controller law and the plant.

Controller (eq. (I1)): which admittance recursion, gain mapping, P, D and lag
------------------------------------------------------------------------------
For a candidate admittance law and gain mapping the logged torque gives the reference shift
``y_k`` through the law's recursion (coefficients ``b0, b1, a0, a1`` as in
:func:`wristsim.control.admittance_coefficients`):

- ``"rig-2021"``: the rig's recursion, ``y_k (2B + K T) = 2 T tau_k + y_{k-1} (2B - K T)``
  in SI (``b0 = T, b1 = 0``; the torque term is the current sample only);
- ``"spring_damper"``: the project's Tustin update of ``B dy/dt + K y = tau``
  (``b0 = b1 = T/2``);
- ``"paper"``: ``Y = s/(B s + K)`` (``b0 = 1, b1 = -1``).

Gain mappings: ``"xT"`` (SI = rig units x
:data:`wristsim.riglogs.format.RIG_GAIN_PERIOD_S`), ``"SI"``
(rig units read as SI), or the SI gains of the project's own logs. Then, per file, the
measured current is regressed on the PD law of the rig's code, lagged by ``d`` rows,

.. math::

    i_k = \alpha\,(y_{k-d} - q_{k-d}) - \beta\,\dot q_{k-d} + c + e\,\rho^{k}
    \qquad (I1)

(``qvel`` the logged velocity, ``c`` a constant that absorbs a torque bias the logged torque
does not show, ``e rho^k`` the decay of the admittance's unknown initial state, ``rho`` its
pole). The candidate (law, mapping, ``d``) with the largest median ``r2`` over the files wins;
``P = alpha`` [A/rad] and ``D = beta`` [A/(rad/s)] are reported in rig units (mA) and in the
project's motor-side convention ``control.kp = k_t P`` [Nm/rad], ``control.kd = k_t D``
[Nms/rad] (:mod:`wristsim.control`, eq. (C3): the motor torque per handler radian, the
handler seeing ``k_r`` times it). The spread is over files (median and the sd of the per-file
values; the 95 % CI of the median by bootstrap over files).

Plant behind the sensor (eq. (I2)): inertia, viscous damping, Coulomb friction
-------------------------------------------------------------------------------
The torque balance of everything behind the flange sensor (config module docstring),

.. math::

    k_r k_t\, i + \tau = J \ddot q + b \dot q + F_c\, \mathrm{sign}(\dot q) + c
    \qquad (I2)

is fitted per file by least squares on the rows where the handler moves
(``|qvel| > MOVING_SPEED``, where Coulomb friction has a known sign). ``qvel`` and ``qacc``
come from the logged angle by a Savitzky-Golay filter (cubic, :data:`SG_WINDOW` rows) on the
nominal period; the logged velocity is too coarse (0.9 rad/s steps). ``J`` is the inertia
behind the sensor (the config's ``rig.gear_ratio**2 * rig.rotor_inertia``; the handler in
front of the sensor, ``rig.handler_inertia``, does not enter (I2)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter, savgol_filter

from wristsim.control import admittance_coefficients
from wristsim.errors import InputError
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, MovementLog

__all__ = [
    "CLAMP_EXCESS",
    "GAIN_MAPS",
    "LAWS",
    "MOVING_SPEED",
    "SG_WINDOW",
    "ControllerFit",
    "PlantFit",
    "SysidError",
    "identify_controller",
    "identify_plant",
    "log_gains",
    "smooth_derivatives",
]

FloatArray = NDArray[np.float64]

LAWS = ("rig-2021", "spring_damper", "paper")
GAIN_MAPS = ("xT", "SI")
#: |qvel| [rad/s] above which a row enters the plant fit (Coulomb friction's sign is known).
MOVING_SPEED = 0.1
#: Savitzky-Golay window [rows] of the angle derivatives (cubic): 9 rows = 90 ms on the rig,
#: flat to ~3 Hz, above the movements' bandwidth.
SG_WINDOW = 9
#: Rows skipped at the start of each file (start-up burst and the controller's start).
SKIP_ROWS = 10


class SysidError(InputError):
    """The logs do not allow the identification (too few usable files or rows)."""


def log_gains(log: MovementLog, gain_map: str) -> tuple[float, float] | None:
    """``(B_y, K_y)`` in SI of a log under a gain mapping, or None if the log has none."""
    if log.fmt == "wristsim":
        return (log.B_y, log.K_y) if log.B_y is not None and log.K_y is not None else None
    if log.B_rig is None or log.K_rig is None:
        return None
    scale = RIG_GAIN_PERIOD_S if gain_map == "xT" else 1.0
    return log.B_rig * scale, log.K_rig * scale


def _law(law: str, B: float, K: float, T: float) -> tuple[list[float], list[float]]:
    """``(b, a)`` of a candidate admittance law, normalized to ``a[0] = 1``.

    The project's two forms come from the controller's own coefficients
    (:func:`wristsim.control.admittance_coefficients`); ``rig-2021`` is the rig's Feb 2021
    recursion, the same denominator with the torque term ``T tau_k`` of the current sample.
    """
    if law == "rig-2021":
        b0, b1, a0, a1 = admittance_coefficients("spring_damper", B, K, T)
        b0, b1 = 2.0 * b0, 0.0 * b1                  # T tau_k instead of T/2 (tau_k + tau_{k-1})
    elif law in ("spring_damper", "paper"):
        b0, b1, a0, a1 = admittance_coefficients(law, B, K, T)
    else:
        raise ValueError(f"unknown admittance law {law!r}")
    return [float(b0 / a0), float(b1 / a0)], [1.0, float(a1 / a0)]


def _nominal_period(log: MovementLog) -> float:
    return float(np.nanmedian(log.period[1:]))


def _usable(log: MovementLog) -> bool:
    return (log.current is not None and log.qvel is not None
            and len(log) > SKIP_ROWS + SG_WINDOW + 10)


def _r2(y: FloatArray, fit: FloatArray) -> float:
    ss = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - fit) ** 2)) / ss if ss > 0 else float("nan")


#: Rows at the largest |current| whose PD law asks for at least this much more [-] show the
#: drive clamping.
CLAMP_EXCESS = 0.02


def _clamped(target: FloatArray, predicted: FloatArray, min_rows: int = 3) -> float | None:
    """The |current| [A] the drive clamped at: at least ``min_rows`` rows sit at the largest
    |current| while eq. (I1) asks for more than ``1 + CLAMP_EXCESS`` times it; else None."""
    peak = float(np.max(np.abs(target)))
    at_peak = np.abs(target) >= peak * (1.0 - 1e-9)
    asks_more = np.abs(predicted) > peak * (1.0 + CLAMP_EXCESS)
    return peak if peak > 0 and int(np.sum(at_peak & asks_more)) >= min_rows else None


def _fit_file(log: MovementLog, law: str, B: float, K: float, d: int,
              current_limit: float | None = None) -> tuple[float, FloatArray, float | None]:
    T = _nominal_period(log)
    b, a = _law(law, B, K, T)
    y = lfilter(b, a, log.tau)
    n = len(log)
    k = np.arange(n, dtype=float)
    X = np.column_stack([y - log.q, -log.qvel, np.ones(n), (-a[1]) ** k])
    rows = slice(SKIP_ROWS, n - d)
    Xs, target = X[rows], log.current[SKIP_ROWS + d:]
    if current_limit is not None:              # the drive's known clamp
        keep = np.abs(target) < current_limit * (1.0 - 1e-9)
        Xs, target = Xs[keep], target[keep]
    coef, *_ = np.linalg.lstsq(Xs, target, rcond=None)
    level = _clamped(target, Xs @ coef)
    if level is not None:                      # the drive clamped these rows: not the PD law
        keep = np.abs(target) < level * (1.0 - 1e-9)
        Xs, target = Xs[keep], target[keep]
        coef, *_ = np.linalg.lstsq(Xs, target, rcond=None)
    return _r2(target, Xs @ coef), coef, level


@dataclass(frozen=True)
class ControllerFit:
    """Result of :func:`identify_controller` (eq. (I1)).

    Attributes
    ----------
    law, gain_map : str
        Winning admittance recursion and gain mapping.
    delay_samples : int
        Rows between the inputs and the measured current they produce.
    P_mA, P_mA_sd, D_mA, D_mA_sd : float
        Median over files and per-file sd, mA/rad and mA/(rad/s).
    P_mA_ci, D_mA_ci : (float, float)
        95 % bootstrap CI of the medians.
    kp, kp_sd, kd, kd_sd : float
        The same in the project's motor-side convention [Nm/rad], [Nms/rad].
    r2 : float
        Median per-file r2 of the winning candidate; ``r2_candidates`` maps
        ``"law/map/d"`` to each candidate's median r2.
    P_mA_spread, D_mA_spread : (float, float)
        10th and 90th percentiles of the per-file values (the spread beside the median).
    current_max_abs : float
        Largest logged |current| [A] (compare with the drive clamp).
    current_limit : float or None
        The configured clamp [A] the fit was given.
    n_files_at_limit : int
        Files whose largest |current| reaches ``current_limit`` (0 without one).
    clamp_current : float or None
        The plateau |current| [A] where some file shows the drive clamping (those rows are
        left out of the fit), None if no file reaches a plateau.
    n_files : int
    per_file_P_mA, per_file_D_mA, per_file_r2 : ndarray
    per_file_log : list of MovementLog
        The logs the fit used, in the order of the per-file arrays.
    """

    law: str
    gain_map: str
    delay_samples: int
    P_mA: float
    P_mA_sd: float
    P_mA_ci: tuple[float, float]
    D_mA: float
    D_mA_sd: float
    D_mA_ci: tuple[float, float]
    kp: float
    kp_sd: float
    kd: float
    kd_sd: float
    r2: float
    r2_candidates: dict[str, float]
    current_max_abs: float
    clamp_current: float | None
    n_files: int
    per_file_P_mA: FloatArray
    per_file_D_mA: FloatArray
    per_file_r2: FloatArray
    per_file_log: list
    P_mA_spread: tuple[float, float] = (float("nan"), float("nan"))
    D_mA_spread: tuple[float, float] = (float("nan"), float("nan"))
    current_limit: float | None = None
    n_files_at_limit: int = 0


def _sd(x: FloatArray) -> float:
    return float(np.std(x, ddof=1)) if x.size > 1 else 0.0


def _p10_p90(x: FloatArray) -> tuple[float, float]:
    lo, hi = np.percentile(x, [10, 90])
    return float(lo), float(hi)


def _bootstrap_median_ci(x: FloatArray, rng: np.random.Generator, n: int = 2000
                         ) -> tuple[float, float]:
    idx = rng.integers(0, x.size, size=(n, x.size))
    med = np.median(x[idx], axis=1)
    lo, hi = np.percentile(med, [2.5, 97.5])
    return float(lo), float(hi)


def identify_controller(logs: Sequence[MovementLog], torque_constant: float, *,
                        delays: Sequence[int] = range(0, 7), laws: Sequence[str] = LAWS,
                        gain_maps: Sequence[str] = GAIN_MAPS,
                        current_limit: float | None = None,
                        rng: np.random.Generator | None = None) -> ControllerFit:
    """Identify the admittance law, gain mapping, P, D and lag, eq. (I1).

    Parameters
    ----------
    logs : sequence of MovementLog
        Logs with current, velocity and gains; others are ignored.
    torque_constant : float
        Motor torque constant k_t [Nm/A], for ``kp``/``kd`` in the motor-side convention.
    delays : sequence of int
        Candidate lags [rows].
    laws, gain_maps : sequence of str
        Candidates (module docstring); the project's own logs carry SI gains and use one map.
    current_limit : float, optional
        The drive's clamp [A], if known: rows at it are left out. Unknown clamps are found as
        plateaus where the law asks for more (:data:`CLAMP_EXCESS`).
    rng : numpy.random.Generator, optional
        For the bootstrap CI (default: seeded 0, so the report is reproducible).

    Raises
    ------
    SysidError
        No usable log.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    usable = [lg for lg in logs if _usable(lg) and log_gains(lg, "xT") is not None]
    if not usable:
        raise SysidError("no log with current, velocity and admittance gains to identify from")
    maps = ["SI"] if all(lg.fmt == "wristsim" for lg in usable) else list(gain_maps)
    scores: dict[str, float] = {}
    best = None
    for law in laws:
        for gmap in maps:
            for d in delays:
                r2 = np.array([_fit_file(lg, law, *log_gains(lg, gmap), d, current_limit)[0]
                               for lg in usable])
                score = float(np.nanmedian(r2))
                scores[f"{law}/{gmap}/{d}"] = score
                if best is None or score > best[0]:
                    best = (score, law, gmap, d)
    _, law, gmap, d = best
    fits = [_fit_file(lg, law, *log_gains(lg, gmap), d, current_limit) for lg in usable]
    r2 = np.array([f[0] for f in fits])
    P = np.array([f[1][0] for f in fits]) * 1e3
    D = np.array([f[1][1] for f in fits]) * 1e3
    sd = _sd
    peaks = np.array([np.max(np.abs(lg.current)) for lg in usable])
    at_limit = (0 if current_limit is None
                else int(np.sum(peaks >= current_limit * (1.0 - 1e-9))))
    return ControllerFit(
        law=law, gain_map=gmap, delay_samples=int(d),
        P_mA=float(np.median(P)), P_mA_sd=sd(P), P_mA_ci=_bootstrap_median_ci(P, rng),
        D_mA=float(np.median(D)), D_mA_sd=sd(D), D_mA_ci=_bootstrap_median_ci(D, rng),
        kp=float(np.median(P)) * 1e-3 * torque_constant, kp_sd=sd(P) * 1e-3 * torque_constant,
        kd=float(np.median(D)) * 1e-3 * torque_constant, kd_sd=sd(D) * 1e-3 * torque_constant,
        r2=float(np.median(r2)), r2_candidates=scores,
        current_max_abs=float(np.max(peaks)),
        clamp_current=max((f[2] for f in fits if f[2] is not None), default=None),
        n_files=len(usable), per_file_P_mA=P, per_file_D_mA=D, per_file_r2=r2,
        per_file_log=list(usable), P_mA_spread=_p10_p90(P), D_mA_spread=_p10_p90(D),
        current_limit=current_limit, n_files_at_limit=at_limit)


def smooth_derivatives(log: MovementLog, window: int = SG_WINDOW
                       ) -> tuple[FloatArray, FloatArray, float]:
    """Angle velocity [rad/s] and acceleration [rad/s^2] by a cubic Savitzky-Golay filter.

    The rows are taken as uniformly spaced at the nominal (median) period ``T`` [s], which is
    also returned; the rig's jitter of a few ms averages out over the window.
    """
    T = _nominal_period(log)
    v = savgol_filter(log.q, window, 3, deriv=1, delta=T)
    a = savgol_filter(log.q, window, 3, deriv=2, delta=T)
    return v, a, T


@dataclass(frozen=True)
class PlantFit:
    """Result of :func:`identify_plant` (eq. (I2)); medians over files, sd over files, CIs
    of the medians by bootstrap, and the median per-file ``r2``.

    Attributes
    ----------
    inertia : float
        Inertia behind the sensor [kg m^2].
    damping : float
        Viscous damping behind the sensor [Nms/rad].
    coulomb_friction : float
        Coulomb friction behind the sensor [Nm].
    bias : float
        Constant torque [Nm] (sensor bias the logs keep, gravity on an unbalanced handler).
    """

    inertia: float
    inertia_sd: float
    inertia_ci: tuple[float, float]
    damping: float
    damping_sd: float
    damping_ci: tuple[float, float]
    coulomb_friction: float
    coulomb_friction_sd: float
    coulomb_friction_ci: tuple[float, float]
    bias: float
    r2: float
    n_files: int
    n_rows: int
    per_file: FloatArray


def identify_plant(logs: Sequence[MovementLog], gear_ratio: float, torque_constant: float, *,
                   rng: np.random.Generator | None = None) -> PlantFit:
    """Fit eq. (I2) per file; report medians, spreads and bootstrap CIs.

    Parameters
    ----------
    logs : sequence of MovementLog
        Logs with the measured current; others are ignored.
    gear_ratio, torque_constant : float
        ``k_r`` [-] and ``k_t`` [Nm/A].
    rng : numpy.random.Generator, optional
        For the bootstrap (default seeded 0).

    Raises
    ------
    SysidError
        No file with enough moving rows.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    rows, total = [], 0
    for log in logs:
        if log.current is None or len(log) <= SKIP_ROWS + SG_WINDOW + 10:
            continue
        v, a, _ = smooth_derivatives(log)
        y = gear_ratio * torque_constant * log.current + log.tau
        sel = np.zeros(len(log), dtype=bool)
        sel[SKIP_ROWS:len(log) - SG_WINDOW] = True
        sel &= np.abs(v) > MOVING_SPEED
        if sel.sum() < 20:
            continue
        X = np.column_stack([a, v, np.sign(v), np.ones(len(log))])[sel]
        coef, *_ = np.linalg.lstsq(X, y[sel], rcond=None)
        rows.append([*coef, _r2(y[sel], X @ coef)])
        total += int(sel.sum())
    if not rows:
        raise SysidError("no log with enough moving rows (|qvel| > "
                         f"{MOVING_SPEED} rad/s) and the measured current")
    per = np.array(rows)
    sd = _sd
    med = np.median(per, axis=0)
    return PlantFit(
        inertia=float(med[0]), inertia_sd=sd(per[:, 0]),
        inertia_ci=_bootstrap_median_ci(per[:, 0], rng),
        damping=float(med[1]), damping_sd=sd(per[:, 1]),
        damping_ci=_bootstrap_median_ci(per[:, 1], rng),
        coulomb_friction=float(med[2]), coulomb_friction_sd=sd(per[:, 2]),
        coulomb_friction_ci=_bootstrap_median_ci(per[:, 2], rng),
        bias=float(med[3]), r2=float(med[4]), n_files=len(rows), n_rows=total, per_file=per)
