"""A subject population that moves like the logged subjects at the fixed-gain benchmark.

Task measured from the logs (:func:`measure_task`, per benchmark movement)
-----------------------------------------------------------------------
- flexion plateau: median angle within 0.05 rad of the movement's largest angle;
- extension plateau: median angle over the last 0.5 s (the file ends in the extension hold);
- reaction: time from the file's start (target onset) to 10 % of the flexion rise;
- rise time: 10 % to 90 % of the flexion rise;
- band half-width: the hold ends 2 s (``task.hold_time``) after the marker entered the band, so
  the angle 2 s before the file's end is at the extension band's edge (band = that angle
  minus the extension plateau), and the angle 2 s before the flexion plateau is left (the
  first angle 0.02 rad below the peak after it) is at the flexion band's edge.

Calibration (:func:`calibrate`)
-------------------------------
Only the fixed-gain benchmark movements are used; nothing of the optimization logs. The
population starts from a base population (``healthy``) for the body (hand, wrist, grip,
co-contraction, torque, noise) and sets, from the measurements above:

- the task's targets (the game shows everyone the same; ``task.target_flexion``,
  ``task.target_extension``): ``s_a`` x the mean plateaus;
- the timing: reaction time normal (mean ``s_t`` x the mean reaction), movement duration
  lognormal (median ``s_t`` x the duration whose minimum-jerk 10-90 % rise time, 0.6 of the
  duration for the mean plateau's amplitude, matches the logged rise), both with the
  between-subject spreads; within-subject scatter drawn per movement.

The logged subjects held anywhere inside a wide band; the simulated ones converge on the
target, so the between-movement spread of ``tau_rms`` that the plateau scatter causes is not
reproduced (reported, not tuned).

The two scales ``s_a`` (amplitude; drives ``tau_rms`` through the robot's stiffness) and ``s_t``
(timing; drives ``T_total`` beyond the two holds) are found by a multiplicative fixed-point
iteration on simulated benchmark sessions (``n_subjects`` x ``n_movements`` worlds, one batch
per iteration) until the simulated means fall inside the logged 95 % CIs of the means. The
result reports the simulated and logged means, CIs, between-movement and between-subject sds,
and whether each spread is within a factor of 1.5 of the logged one.

The simulated movement starts at the neutral angle (the ``home`` keyframe), the logged one at
the previous movement's extension plateau: the first reach is shorter in the simulation and the
torque at its start is zero. ``s_a`` and ``s_t`` absorb that difference.
"""

from __future__ import annotations

import math
import sys
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config
from wristsim.logs import MovementLog
from wristsim.subjects import Subjects, load_population, sample_subjects

__all__ = [
    "MIN_JERK_RISE_FRACTION",
    "CalibrationResult",
    "TaskMeasurement",
    "calibrate",
    "load_within_subject",
    "measure_task",
    "session_subjects",
    "write_population",
]

FloatArray = NDArray[np.float64]

#: 10-90 % rise time of a rest-to-rest minimum-jerk movement, as a fraction of its duration.
MIN_JERK_RISE_FRACTION: float = 0.6
#: The human model's reference amplitude and duration exponent (wristsim.human defaults).
_A_REF, _P = 0.8, 0.5


@dataclass(frozen=True)
class TaskMeasurement:
    """Per-movement task quantities of benchmark logs (arrays aligned with ``subject``)."""

    subject: NDArray[np.str_]
    flexion: FloatArray
    extension: FloatArray
    reaction: FloatArray
    rise: FloatArray
    band_flexion: FloatArray
    band_extension: FloatArray
    tau_rms: FloatArray
    T_total: FloatArray

    def by_subject(self, name: str) -> tuple[FloatArray, FloatArray]:
        """Between-subject sd of the subject means and pooled within-subject sd of ``name``."""
        x = getattr(self, name)
        subs = sorted(set(self.subject))
        means = np.array([x[self.subject == s].mean() for s in subs])
        within = np.sqrt(np.mean([x[self.subject == s].var(ddof=1) for s in subs
                                  if np.sum(self.subject == s) > 1]))
        between = means.std(ddof=1) if len(subs) > 1 else 0.0
        return float(between), float(within)


def measure_task(logs: Sequence[MovementLog], subjects: Sequence[str],
                 hold_time: float = 2.0) -> TaskMeasurement:
    """Measure the task quantities of each movement (module docstring); ``hold_time`` [s]."""
    out = {k: [] for k in ("flexion", "extension", "reaction", "rise", "band_flexion",
                           "band_extension", "tau_rms", "T_total")}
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
        out["band_flexion"].append(float(out["flexion"][-1]
                                         - np.interp(t_left - hold_time, t, q)))
        out["band_extension"].append(float(np.interp(t[-1] - hold_time, t, q)
                                           - out["extension"][-1]))
        out["tau_rms"].append(log.tau_rms)
        out["T_total"].append(log.T_total)
    return TaskMeasurement(subject=np.array(subjects), **{k: np.array(v) for k, v in out.items()})


@dataclass(frozen=True)
class WithinSubject:
    """Per-movement scatter about a subject's own values."""

    target_sd: float           # rad, of the hold plateaus (reported; the game's targets are fixed)
    reaction_sd: float         # s
    duration_gsd: float        # -, geometric sd of the movement duration


def load_within_subject(path: str | Path) -> WithinSubject | None:
    """The ``[within_subject]`` table of a population file, if it has one."""
    p = Path(path)
    if not p.is_file():
        from wristsim.subjects import POPULATIONS_DIR

        p = POPULATIONS_DIR / f"{path}.toml"
    if not p.is_file():
        return None
    with p.open("rb") as fh:
        table = tomllib.load(fh).get("within_subject")
    if not table:
        return None
    return WithinSubject(target_sd=float(table["target_sd"]),
                         reaction_sd=float(table["reaction_sd"]),
                         duration_gsd=float(table["duration_gsd"]))


def session_subjects(population: str | Path, n_subjects: int, n_movements: int,
                     rng: np.random.Generator) -> tuple[Subjects, NDArray[np.int64]]:
    """``n_subjects`` subjects, each repeated for ``n_movements`` movements with the
    population's within-subject scatter (``[within_subject]``, if any) drawn per movement.

    Returns the ``n_subjects * n_movements`` worlds' subjects and each world's subject index.
    """
    base = sample_subjects(rng, n_subjects, population)
    idx = np.repeat(np.arange(n_subjects), n_movements)
    worlds = base.take(idx)
    within = load_within_subject(population)
    if within is None:
        return worlds, idx
    d = worlds.to_dict()
    n = idx.size
    d["reaction_time"] = np.clip(d["reaction_time"] + within.reaction_sd
                                 * rng.standard_normal(n), 0.02, 1.9)
    d["movement_duration"] = np.clip(d["movement_duration"] * within.duration_gsd
                                     ** rng.standard_normal(n), 0.06, 4.9)
    return Subjects(**d), idx


@dataclass
class CalibrationResult:
    """The calibrated population (as TOML tables), the calibrated task targets [rad] (the
    game shows every subject the same targets: they belong to the config's ``[task]``), and
    how the simulated benchmark compares with the logs."""

    parameters: dict[str, dict]
    task: dict[str, float]
    within: WithinSubject
    scales: dict[str, float]
    compare: dict[str, dict] = field(default_factory=dict)
    passed: bool = False
    iterations: int = 0
    base: str = "healthy"


def _spreads(x: FloatArray, who: NDArray) -> tuple[float, float]:
    subs = sorted(set(who.tolist()))
    means = np.array([x[who == s].mean() for s in subs])
    return float(x.std(ddof=1)), float(means.std(ddof=1)) if len(subs) > 1 else 0.0


def _compare(logged: TaskMeasurement, tau: FloatArray, T: FloatArray, who: NDArray) -> dict:
    out = {}
    for name, sim in (("tau_rms", tau), ("T_total", T)):
        x = getattr(logged, name)
        n = x.size
        half = 1.959963984540054 * x.std(ddof=1) / math.sqrt(n)
        mv_log, sb_log = _spreads(x, logged.subject)
        mv_sim, sb_sim = _spreads(sim, who)
        out[name] = {"logged_mean": float(x.mean()),
                     "logged_ci": [x.mean() - half, x.mean() + half],
                     "sim_mean": float(sim.mean()),
                     "mean_in_ci": bool(abs(sim.mean() - x.mean()) <= half),
                     "logged_sd_movements": mv_log, "sim_sd_movements": mv_sim,
                     "logged_sd_subjects": sb_log, "sim_sd_subjects": sb_sim,
                     "sd_movements_within_1.5x": bool(1 / 1.5 <= mv_sim / mv_log <= 1.5),
                     "sd_subjects_within_1.5x": bool(sb_log > 0 and 1 / 1.5 <= sb_sim / sb_log
                                                     <= 1.5)}
    return out


def _population_tables(base: str, m: TaskMeasurement, s_a: float, s_t: float) -> dict:
    pop = load_population(base)
    tables: dict[str, dict] = {}
    for name, dist in pop.parameters.items():
        t = {"distribution": dist.kind}
        if dist.kind == "lognormal":
            t.update(median=dist.loc, gsd=dist.scale)
        elif dist.kind == "normal":
            t.update(mean=dist.loc, sd=dist.scale)
        t["bounds"] = [dist.lo, dist.hi]
        tables[name] = t
    r_between, _ = m.by_subject("reaction")
    r_mean = s_t * float(m.reaction.mean())
    r_sd = max(r_between, 0.005)
    tables["reaction_time"] = {"distribution": "normal", "mean": r_mean, "sd": r_sd,
                               "bounds": [max(0.0, r_mean - 4 * r_sd), min(2.0, r_mean + 4 * r_sd)]}
    amp = float(m.flexion.mean() - m.extension.mean())
    duration = m.rise / MIN_JERK_RISE_FRACTION / (amp / _A_REF) ** _P
    d_med = s_t * float(np.exp(np.mean(np.log(duration))))
    subs = sorted(set(m.subject))
    logs_by = [np.log(duration[m.subject == s]).mean() for s in subs]
    gsd = float(np.exp(np.std(logs_by, ddof=1))) if len(subs) > 1 else 1.05
    gsd = max(gsd, 1.02)
    tables["movement_duration"] = {"distribution": "lognormal", "median": d_med, "gsd": gsd,
                                   "bounds": [max(0.05, d_med / gsd**4), min(5.0, d_med * gsd**4)]}
    return tables


def _within(m: TaskMeasurement) -> WithinSubject:
    _, w_f = m.by_subject("flexion")
    _, w_e = m.by_subject("extension")
    _, w_r = m.by_subject("reaction")
    subs = sorted(set(m.subject))
    amp = float(m.flexion.mean() - m.extension.mean())
    logd = np.log(m.rise / MIN_JERK_RISE_FRACTION / (amp / _A_REF) ** _P)
    w_d = np.sqrt(np.mean([logd[m.subject == s].var(ddof=1) for s in subs]))
    return WithinSubject(target_sd=float(0.5 * (w_f + w_e)), reaction_sd=float(w_r),
                         duration_gsd=float(np.exp(w_d)))


def write_population(path: str | Path, result: CalibrationResult, *, name: str,
                     provenance: str) -> None:
    """Write the calibrated population as a population TOML (plus ``[within_subject]``)."""
    lines = [f"# {provenance}",
             "# Written by `wristsim calibrate`; provenance in models/README.md.",
             "", f'name = "{name}"',
             f'description = "calibrated on fixed-gain benchmark movements (scales s_a = '
             f'{result.scales["s_a"]:.4f}, s_t = {result.scales["s_t"]:.4f})"', ""]
    for key, t in result.parameters.items():
        lines.append(f"[parameters.{key}]")
        for k, v in t.items():
            if isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            elif isinstance(v, list):
                lines.append(f"{k} = [{v[0]!r}, {v[1]!r}]")
            else:
                lines.append(f"{k} = {float(v)!r}")
        lines.append("")
    w = result.within
    lines += ["# the task targets this population was calibrated with (config keys, not read "
              "here):"]
    lines += [f"# task.{k} = {v!r}" for k, v in result.task.items()]
    lines += ["","[within_subject]            # per-movement scatter about a subject's own values",
              f"target_sd = {w.target_sd!r}          # rad",
              f"reaction_sd = {w.reaction_sd!r}        # s",
              f"duration_gsd = {w.duration_gsd!r}       # geometric sd of the duration", ""]
    Path(path).write_text("\n".join(lines))


def calibrate(cfg: Config, logs: Sequence[MovementLog], subjects: Sequence[str], *,
              base: str = "healthy", n_subjects: int = 10, n_movements: int = 5,
              max_iterations: int = 6, seed: int = 0, tmp_dir: str | Path | None = None,
              progress: TextIO | None = sys.stderr) -> CalibrationResult:
    """Calibrate a population on benchmark movements (module docstring).

    Parameters
    ----------
    cfg : Config
        The rig and controller (e.g. the ``paper-2021`` preset); ``optim.fixed_B``,
        ``optim.fixed_K`` are the benchmark gains.
    logs, subjects : sequences
        The benchmark movements and their subject labels.
    base : str
        Population whose body parameters are kept.
    n_subjects, n_movements : int
        Simulated benchmark: subjects x movements each.
    max_iterations : int
    seed : int
        Seed of the subject draws and the simulation noise (the same in every iteration).
    tmp_dir : path, optional
        Where the intermediate population files go (default: a temporary folder).
    """
    import tempfile

    from wristsim.sim import run_movements

    m = measure_task(logs, subjects, cfg.task.hold_time)
    within = _within(m)
    s_a, s_t = 1.0, 1.0
    holds = 2.0 * cfg.task.hold_time
    result = None
    with tempfile.TemporaryDirectory(dir=tmp_dir) as tmp:
        for it in range(1, max_iterations + 1):
            tables = _population_tables(base, m, s_a, s_t)
            task = {"target_flexion": s_a * float(m.flexion.mean()),
                    "target_extension": s_a * float(m.extension.mean())}
            result = CalibrationResult(parameters=tables, task=task, within=within,
                                       scales={"s_a": s_a, "s_t": s_t}, iterations=it, base=base)
            path = Path(tmp) / f"calibrating-{it}.toml"
            write_population(path, result, name="calibrating", provenance="intermediate")
            rng = np.random.default_rng(seed)
            worlds, who = session_subjects(path, n_subjects, n_movements, rng)
            n = len(worlds)
            cfg_it = cfg.with_overrides({f"task.{k}": v for k, v in task.items()})
            res = run_movements(cfg_it, cfg.optim.fixed_B, cfg.optim.fixed_K, worlds,
                                list(range(seed, seed + n)), record=False)
            tau, T = res.metrics.tau_rms, res.metrics.T_total
            result.compare = _compare(m, tau, T, who.astype(str))
            ok_tau = result.compare["tau_rms"]["mean_in_ci"]
            ok_T = result.compare["T_total"]["mean_in_ci"]
            if progress is not None:
                print(f"calibrate {it}: s_a {s_a:.3f}, s_t {s_t:.3f}: tau_rms {tau.mean():.4f} "
                      f"(logged {m.tau_rms.mean():.4f}), T_total {T.mean():.3f} s (logged "
                      f"{m.T_total.mean():.3f})", file=progress)
            if ok_tau and ok_T:
                result.passed = True
                break
            if not ok_tau:
                s_a *= float(np.clip(m.tau_rms.mean() / tau.mean(), 0.7, 1.4))
            if not ok_T:
                s_t *= float(np.clip((m.T_total.mean() - holds) / max(T.mean() - holds, 0.1),
                                     0.5, 2.0))
    return result
