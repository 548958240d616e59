"""The task quantities of fixed-gain benchmark movements, measured on their logs.

Task measured from the logs (:func:`measure_task`, per benchmark movement)
-----------------------------------------------------------------------
- flexion plateau: median angle within 0.05 rad of the movement's largest angle;
- extension plateau: median angle over the last 0.5 s (the file ends in the extension hold);
- reaction: time from the file's start (target onset) to 10 % of the flexion rise;
- rise time: 10 % to 90 % of the flexion rise;
- extension hold: the file's end minus the arrival at the extension plateau (the first angle
  within :data:`SETTLE` of it after the flexion plateau is left, i.e. the first angle 0.02 rad
  below the peak after it). If the marker enters the band as the hand arrives, this is the
  game's hold by the log's own clock;
- flexion dwell: the time from the arrival at the flexion plateau (within :data:`SETTLE`) until
  it is left: the hold plus the reaction to the extension target, so ``dwell - hold`` checks the
  hold against the measured reaction.

On the paper's benchmark the extension hold is 1.345 s (median, p10-p90 1.25-1.77 s) and the
flexion dwell 1.54 s, 0.19 s longer (the hand starts to leave before the 0.02 rad mark is
passed, so the difference is less than the 0.32 s reaction). The paper says the target moves
after 2 s; by the log's clock the hold is about 1.35 s, and a 2 s hold is contradicted by the
files themselves: in 11 of the 30 benchmark movements the file ends less than 2 s after the
hand has left the flexion plateau, and it can hardly have entered the extension band before.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from wristsim.riglogs.spread import Spread, variance_components
from wristsim.sim.human import DURATION_EXPONENT, REFERENCE_AMPLITUDE

if TYPE_CHECKING:
    from wristsim.sim.movements import TrialResult

__all__ = ["MIN_JERK_RISE_FRACTION", "SETTLE", "TASK_PHASES", "Movement", "TaskMeasurement",
           "WithinSubject",
           "logged_movements_per_subject", "measure_simulated", "measure_task",
           "planned_durations", "within_subject"]

FloatArray = NDArray[np.float64]


def _min_jerk_crossing(share: float) -> float:
    """The normalized time ``s`` in (0, 1) at which a rest-to-rest minimum-jerk movement,
    ``10 s^3 - 15 s^4 + 6 s^5`` (eq. (H1) of :mod:`wristsim.sim.human`), has covered ``share``
    of its amplitude (the polynomial rises monotonically, so the root is unique)."""
    roots = np.roots([6.0, -15.0, 10.0, 0.0, 0.0, -share])
    real = roots[np.abs(roots.imag) < 1e-9].real
    return float(real[(real > 0.0) & (real < 1.0)][0])


#: 10-90 % rise time of a rest-to-rest minimum-jerk movement, as a fraction of its duration
#: (0.5067: from s = 0.2466 to 0.7534).
MIN_JERK_RISE_FRACTION: float = _min_jerk_crossing(0.9) - _min_jerk_crossing(0.1)
#: Distance from a plateau at which the hand counts as arrived [rad] (twice the plateau's
#: tremor, about 0.01 rad peak to peak in the logs).
SETTLE: float = 0.02


@dataclass(frozen=True)
class TaskMeasurement:
    """Per-movement task quantities of benchmark logs (arrays aligned with ``subject``)."""

    subject: NDArray[np.str_]
    flexion: FloatArray
    extension: FloatArray
    reaction: FloatArray
    rise: FloatArray
    hold_extension: FloatArray
    dwell_flexion: FloatArray
    tau_rms: FloatArray
    T_total: FloatArray

    def by_subject(self, name: str) -> Spread:
        """Between- and within-subject sds of ``name``, eq. (V1) of
        :mod:`wristsim.riglogs.spread`."""
        return variance_components(getattr(self, name), self.subject)

    @property
    def amplitude(self) -> FloatArray:
        """The hold amplitude, flexion minus extension plateau [rad]."""
        return self.flexion - self.extension


#: The task's phases :func:`measure_task` measures (fields of :class:`TaskMeasurement`): the
#: plateaus [rad], then times [s].
TASK_PHASES: tuple[str, ...] = ("flexion", "extension", "reaction", "rise", "hold_extension",
                                "dwell_flexion")


class Movement(Protocol):
    """What :func:`measure_task` reads of a movement: a
    :class:`wristsim.riglogs.format.MovementLog`, or a simulated one (:func:`measure_simulated`)."""

    @property
    def t(self) -> FloatArray: ...           # time from the target's onset [s]
    @property
    def q(self) -> FloatArray: ...           # handler angle [rad]
    @property
    def tau_rms(self) -> float: ...         # [Nm]
    @property
    def T_total(self) -> float: ...         # [s]


def measure_task(logs: Sequence[Movement], subjects: Sequence[str]) -> TaskMeasurement:
    """Measure the task quantities of each movement (module docstring), in rad and s; a
    flexion dwell whose plateau no sample lies within :data:`SETTLE` of (a plateau of two
    samples far apart, on a short peak) is NaN, as is an extension hold never settled."""
    out = {k: [] for k in (*TASK_PHASES, "tau_rms", "T_total")}
    for log in logs:
        t, q = log.t, log.q
        peak = q.max()
        out["flexion"].append(float(np.median(q[q > peak - 0.05])))
        out["extension"].append(float(np.median(q[t >= t[-1] - 0.5])))
        q0 = q[0]
        amp = peak - q0
        t10 = t[np.argmax(q > q0 + 0.1 * amp)]
        t90 = t[np.argmax(q > q0 + 0.9 * amp)]
        out["reaction"].append(float(t10 - t[0]))
        out["rise"].append(float(t90 - t10))
        i_peak = int(np.argmax(q))
        left = np.flatnonzero((t > t[i_peak]) & (q < peak - 0.02))
        t_left = t[left[0]] if left.size else t[-1]
        at_ext = np.flatnonzero((t > t_left) & (np.abs(q - out["extension"][-1]) <= SETTLE))
        out["hold_extension"].append(float(t[-1] - t[at_ext[0]]) if at_ext.size else math.nan)
        at_flex = np.flatnonzero(np.abs(q - out["flexion"][-1]) <= SETTLE)
        out["dwell_flexion"].append(float(t_left - t[at_flex[0]]) if at_flex.size else math.nan)
        out["tau_rms"].append(log.tau_rms)
        out["T_total"].append(log.T_total)
    return TaskMeasurement(subject=np.array(subjects), **{k: np.array(v) for k, v in out.items()})


@dataclass(frozen=True)
class _Recorded:
    """A simulated movement as :func:`measure_task` reads a log: the handler's angle [rad]
    over time [s] from the target's onset, and the movement's metrics."""

    t: FloatArray
    q: FloatArray
    tau_rms: float
    T_total: float


def measure_simulated(trial: TrialResult, subjects: Sequence[str]) -> TaskMeasurement:
    """:func:`measure_task` on simulated movements (``trial`` recorded with its trace): the
    simulated handler measured exactly as a logged one, one movement per world."""
    if trial.trace is None:
        raise ValueError("the simulated movements were run without their trace (record=False)")
    recorded = []
    for i in range(len(trial.metrics.T_total)):
        mv = trial.trace.movement(i)
        recorded.append(_Recorded(mv["t"], mv["q"], float(trial.metrics.tau_rms[i]),
                                  float(trial.metrics.T_total[i])))
    return measure_task(recorded, subjects)


@dataclass(frozen=True)
class WithinSubject:
    """Movement-to-movement scatter about a subject's own values, measured on the logs
    (pooled within-subject sds)."""

    aim_sd: float              # rad, of the hold plateaus (flexion and extension pooled)
    reaction_sd: float         # s
    duration_log_sd: float     # -, of log(movement duration)


def planned_durations(m: TaskMeasurement) -> FloatArray:
    """Each movement's planned duration for the reference amplitude [s]: the minimum-jerk
    duration whose 10-90 % rise is the logged one, scaled by eq. (H2) of wristsim.sim.human."""
    amp = float(m.flexion.mean() - m.extension.mean())
    return m.rise / MIN_JERK_RISE_FRACTION / (amp / REFERENCE_AMPLITUDE) ** DURATION_EXPONENT


def within_subject(m: TaskMeasurement) -> WithinSubject:
    """The pooled within-subject sds (eq. (V1)'s MSW, each subject weighted by its degrees of
    freedom) of the plateaus (flexion and extension pooled) [rad], the reaction [s] and the
    log planned duration."""
    w_f, w_e = m.by_subject("flexion").within, m.by_subject("extension").within
    w_d = variance_components(np.log(planned_durations(m)), m.subject).within
    return WithinSubject(aim_sd=float(math.sqrt(0.5 * (w_f**2 + w_e**2))),
                         reaction_sd=m.by_subject("reaction").within, duration_log_sd=w_d)


def logged_movements_per_subject(m: TaskMeasurement) -> int:
    """The median number of benchmark movements of a logged subject, rounded up, at least 2
    (a within-subject spread needs two)."""
    _, counts = np.unique(m.subject, return_counts=True)
    return max(2, math.ceil(float(np.median(counts))))
