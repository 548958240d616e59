"""A subject population that moves like the logged subjects at the fixed-gain benchmark.

The task quantities are measured by :mod:`wristsim.riglogs.benchmark_task`.

Calibration (:func:`calibrate`)
-------------------------------
Only the fixed-gain benchmark movements are used; nothing of the optimization logs. The
population starts from a base population (``healthy``) for the body (hand, wrist, grip,
co-contraction, torque, noise) and sets, from those measurements:

- the task's targets (the game shows everyone the same; ``task.target_flexion``,
  ``task.target_extension``): ``s_a`` x the mean plateaus;
- the timing: reaction time normal (mean ``s_t`` x the mean reaction), movement duration
  lognormal (median ``s_t`` x the duration whose minimum-jerk 10-90 % rise time, 0.507 of the
  duration for the mean plateau's amplitude, matches the logged rise), each with the
  between-subject sd times ``s_h``;
- where each subject stops: ``aim_gain`` lognormal with median 1 and the between-subject sd
  of the log hold amplitude (flexion minus extension plateau) times ``s_g``, where the band
  lets the plateaus show the aim (:func:`band_holds_the_aims`); in a narrower band, such as
  the game's, ``aim_gain`` is 1 and ``s_g`` stays 1 (a wider aim there would be corrected
  into the band and spread the times instead);
- a between-subject sd is eq. (V1)'s (:mod:`wristsim.riglogs.spread`): the sd of the subject
  means less the share their own movements' scatter gives them (the simulated subjects'
  movements scatter again, so the means' sd would count it twice);
- the movement-to-movement scatter, the same for every subject (pooled within-subject sds of
  the logs): ``aim_scatter`` = ``s_v s_a`` x the plateaus' sd (the logged subjects hold
  anywhere in a wide band, and ``tau_rms`` follows the flexion plateau: r = 0.87 on the
  benchmark), ``reaction_scatter`` and ``duration_scatter`` = ``s_w`` x the reaction's and
  the log duration's sds.

The six scales (:data:`SCALES`, all 1 at the start) are found by a multiplicative fixed-point
iteration on simulated benchmark sessions (``n_subjects`` x ``n_movements`` worlds, one batch
per iteration, the same random numbers in every iteration): ``s_a`` and ``s_t`` until the
simulated means of ``tau_rms`` and ``T_total`` fall in the middle half of the logged 95 % CIs
(percentile bootstrap over the benchmark movements from a seeded generator,
:func:`logged_cis`; the check is that they are inside; the middle half makes the result
independent of the path the iteration took), the four spread scales until the simulated
sds over movements and of the subject means lie within a factor of 1.5 of the logged ones
(each moves by the ratio of logged to simulated sd while it is outside). Each simulated
subject makes as many movements as a logged one, so both sds of the means carry the same
share of the movements' scatter. The result reports all of them, and where in the sampling
distribution of the simulated sd of as many subject means as were logged the logged one lies
(with three subjects that sd falls between 0.16 and 1.92 times the true one in 95 % of draws,
a chi-square with 2 degrees of freedom; the 1.5 is the
check, the percentile says how surprising a miss is). A scale far from 1 marks a part of the
model the logs do not support as measured.

With ``human.adaptation_rate > 0`` each simulated subject's movements are one session: the
``m``-th expects the stiffness :func:`wristsim.sim.adaptation.expected_stiffness` gives after ``m``
movements at the benchmark gains (the logged benchmark movements open their sessions). This is
for sensitivity: compare the scales with and without it.

The simulated movement starts at the neutral angle (the ``home`` keyframe), the logged one at
the previous movement's extension plateau: the first reach is shorter in the simulation and the
torque at its start is zero. ``s_a`` and ``s_t`` absorb that difference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wristsim.config import Config
from wristsim.riglogs.benchmark_task import (
    TaskMeasurement,
    WithinSubject,
    logged_movements_per_subject,
    measure_simulated,
    measure_task,
    planned_durations,
    within_subject,
)
from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.spread import variance_components
from wristsim.sim.adaptation import expected_stiffness
from wristsim.sim.populations import load_population, sample_subjects
from wristsim.sim.subjects import Subjects
from wristsim.table1 import bootstrap_mean_ci

__all__ = ["SCALES", "CalibrationResult", "band_holds_the_aims", "calibrate", "calibrated_task",
           "logged_cis", "write_population"]

FloatArray = NDArray[np.float64]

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
    movements_per_subject: int = 0      # of the simulated benchmark
    #: The last iteration's simulated benchmark, measured as the logs are (the task's phases
    #: like for like: where the simulated time goes against the logged).
    simulated: TaskMeasurement | None = None


def _spreads(x: FloatArray, who: NDArray) -> tuple[float, float, float]:
    """sd over movements, sd of the subject means and eq. (V1)'s between-subject sd."""
    v = variance_components(x, who)
    return float(x.std(ddof=1)), v.sd_of_means, v.between


def _task_targets(cfg: Config, m: TaskMeasurement, s_a: float) -> dict[str, float]:
    """The task's targets [rad] at amplitude scale ``s_a``: the mean plateaus, or where the
    game draws them (``task.target_spread``) its geometry, scaled like the plateaus would be."""
    t = cfg.task
    if t.target_spread > 0:
        return {"target_flexion": s_a * t.target_flexion,
                "target_extension": s_a * t.target_extension,
                "target_spread": s_a * t.target_spread}
    return {"target_flexion": s_a * float(m.flexion.mean()),
            "target_extension": s_a * float(m.extension.mean())}


def logged_cis(m: TaskMeasurement, rng: np.random.Generator, n_boot: int = 4000
               ) -> dict[str, list[float]]:
    """95 % percentile-bootstrap CIs of the logged mean ``tau_rms`` [Nm] and ``T_total`` [s]
    over the benchmark movements (:func:`wristsim.table1.bootstrap_mean_ci`; ``tau_rms``
    drawn first)."""
    out = {}
    for name in ("tau_rms", "T_total"):
        _, lo, hi = bootstrap_mean_ci(getattr(m, name), rng, n_boot)
        out[name] = [float(lo), float(hi)]
    return out


def _percentile_of_logged(sim: FloatArray, who: NDArray, logged_sd: float, n_logged: int,
                          rng: np.random.Generator, n_draws: int = 2000) -> float:
    """Share of the simulated sds of ``n_logged`` subject means (subjects drawn without
    replacement) at or below the logged one."""
    subs = sorted(set(who.tolist()))
    means = np.array([sim[who == s].mean() for s in subs])
    pick = rng.random((n_draws, len(means))).argsort(axis=1)[:, :n_logged]
    return float(np.mean(means[pick].std(axis=1, ddof=1) <= logged_sd))


def _compare(logged: TaskMeasurement, tau: FloatArray, T: FloatArray, who: NDArray,
             cis: dict[str, list[float]], rng: np.random.Generator) -> dict:
    out = {}
    n_logged = len(set(logged.subject.tolist()))
    for name, sim in (("tau_rms", tau), ("T_total", T)):
        x = getattr(logged, name)
        lo, hi = cis[name]
        mv_log, sb_log, vb_log = _spreads(x, logged.subject)
        mv_sim, sb_sim, vb_sim = _spreads(sim, who)
        out[name] = {"logged_mean": float(x.mean()),
                     "logged_ci": [lo, hi],
                     "sim_mean": float(sim.mean()),
                     "mean_in_ci": bool(lo <= sim.mean() <= hi),
                     "logged_sd_movements": mv_log, "sim_sd_movements": mv_sim,
                     "logged_sd_subjects": sb_log, "sim_sd_subjects": sb_sim,
                     "logged_sd_subjects_percentile": _percentile_of_logged(
                         sim, who, sb_log, n_logged, rng),
                     "logged_sd_between": vb_log, "sim_sd_between": vb_sim,
                     "sd_movements_within_1.5x": bool(1 / 1.5 <= mv_sim / mv_log <= 1.5),
                     "sd_subjects_within_1.5x": bool(sb_log > 0 and 1 / 1.5 <= sb_sim / sb_log
                                                     <= 1.5)}
    return out


#: The calibration's scales, all 1 at the start: ``s_a`` targets (tau_rms mean), ``s_t``
#: timing (T_total mean), ``s_v`` within-subject aim scatter (tau_rms sd over movements),
#: ``s_w`` within-subject timing scatter (T_total sd over movements), ``s_g`` between-subject
#: aim spread (tau_rms sd of subject means), ``s_h`` between-subject timing spread (T_total sd
#: of subject means).
SCALES = ("s_a", "s_t", "s_v", "s_w", "s_g", "s_h")


#: The population fields calibrate sets from the logs; every other one comes from the base
#: (the body, and the human model's optional mechanisms such as the impedance adaptation).
#: (``reaction_time`` and ``movement_duration`` are overwritten in place: the file's order of
#: parameters, which the subjects' draws follow, stays the base's.)
FROM_THE_LOGS = frozenset({"aim_gain", "aim_scatter", "reaction_scatter", "duration_scatter",
                           "expected_stiffness"})


def band_holds_the_aims(tolerance: float, m: TaskMeasurement) -> bool:
    """Whether the logged subjects' hold plateaus can show where they aim: whether the target
    band's half-width ``tolerance`` [rad] holds two between-subject sds (eq. (V1)) of the hold
    amplitude. In a narrower band a subject who aims off the target is brought into the band by
    its corrections (and pays in time), so the plateaus show the band, not the aim. The
    amplitude spans both plateaus and so deviates more than either (by the ratio of the
    amplitude to the flexion target, about 1.5 on the benchmark): the rule is conservative."""
    return tolerance >= 2.0 * m.by_subject("amplitude").between


def _population_tables(base: str, m: TaskMeasurement, within: WithinSubject,
                       sc: dict[str, float], drawn_targets: bool = False,
                       aims_held: bool = True) -> dict:
    pop = load_population(base)
    tables: dict[str, dict] = {}
    for name, dist in pop.parameters.items():
        if name in FROM_THE_LOGS:     # set below from the logs
            continue
        if dist.kind == "constant":
            tables[name] = {"distribution": "constant", "value": dist.loc}
            continue
        t = {"distribution": dist.kind}
        if dist.kind == "lognormal":
            t.update(median=dist.loc, gsd=dist.scale)
        elif dist.kind == "normal":
            t.update(mean=dist.loc, sd=dist.scale)
        t["bounds"] = [dist.lo, dist.hi]
        tables[name] = t
    r_between = m.by_subject("reaction").between
    r_mean = sc["s_t"] * float(m.reaction.mean())
    r_sd = max(sc["s_h"] * r_between, 0.005)
    tables["reaction_time"] = {"distribution": "normal", "mean": r_mean, "sd": r_sd,
                               "bounds": [max(0.0, r_mean - 4 * r_sd), min(2.0, r_mean + 4 * r_sd)]}
    duration = planned_durations(m)
    d_med = sc["s_t"] * float(np.exp(np.mean(np.log(duration))))
    d_between = variance_components(np.log(duration), m.subject).between
    gsd = max(float(np.exp(sc["s_h"] * d_between)), 1.02)
    tables["movement_duration"] = {"distribution": "lognormal", "median": d_med, "gsd": gsd,
                                   "bounds": [max(0.05, d_med / gsd**4), min(5.0, d_med * gsd**4)]}
    # between subjects: where each one habitually stops, from its mean hold amplitude, where
    # the band lets the plateaus show it (band_holds_the_aims)
    amp_between = variance_components(np.log(m.amplitude), m.subject).between
    g_gsd = max(float(np.exp(sc["s_g"] * amp_between)), 1.01)
    tables["aim_gain"] = ({"distribution": "lognormal", "median": 1.0, "gsd": g_gsd,
                           "bounds": [max(0.2, g_gsd**-3), min(3.0, g_gsd**3)]} if aims_held
                          else {"distribution": "constant", "value": 1.0})
    # within subjects, per movement: the same for every subject (pooled over the logged ones);
    # where the game's targets are drawn (task.target_spread), they carry the plateaus' scatter
    aim_sd = 0.0 if drawn_targets else min(0.5, sc["s_v"] * sc["s_a"] * within.aim_sd)
    tables["aim_scatter"] = {"distribution": "constant", "value": aim_sd}
    tables["reaction_scatter"] = {"distribution": "constant",
                                  "value": min(0.5, sc["s_w"] * within.reaction_sd)}
    tables["duration_scatter"] = {"distribution": "constant",
                                  "value": min(1.5, sc["s_w"] * within.duration_log_sd)}
    return tables


def write_population(path: str | Path, result: CalibrationResult, *, name: str,
                     provenance: str) -> None:
    """Write the calibrated population as a population TOML."""
    sc = result.scales
    lines = [f"# {provenance}",
             "# Written by `wristsim calibrate`; provenance in models/README.md.",
             "", f'name = "{name}"',
             'description = "calibrated on fixed-gain benchmark movements (scales '
             + ", ".join(f"{k} = {sc[k]:.4f}" for k in SCALES) + ')"', ""]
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
    lines += ["# measured within-subject sds (before the scales): "
              f"plateau {w.aim_sd:.4f} rad, reaction {w.reaction_sd:.4f} s, "
              f"log duration {w.duration_log_sd:.4f}",
              "# the task targets this population was calibrated with (config keys: "
              "--population-task sets them; the population loader does not read them):"]
    lines += [f"{TASK_COMMENT}{k} = {v!r}" for k, v in result.task.items()]
    Path(path).write_text("\n".join(lines) + "\n")


#: How :func:`write_population` records the task targets a population was calibrated with.
TASK_COMMENT = "# task."


def calibrated_task(path: str | Path) -> dict[str, float]:
    """The ``task.*`` config keys [rad] :func:`write_population` recorded in ``path`` (none for
    a population calibrate did not write)."""
    out = {}
    for line in Path(path).read_text().splitlines():
        if line.startswith(TASK_COMMENT) and " = " in line:
            key, value = line[2:].split(" = ", 1)
            out[key] = float(value)
    return out


def _benchmark_expectations(cfg: Config, subjects: Subjects, n_movements: int) -> FloatArray:
    """The stiffness [Nm/rad] each subject expects in each of its ``n_movements`` benchmark
    movements (eq. (A1) at the benchmark's gains, each subject at its own rate), subject after
    subject."""
    K = np.full(n_movements, cfg.optim.fixed_K)
    return np.concatenate([expected_stiffness(cfg, K, rate_factor=f)
                           for f in subjects.adaptation_rate_factor])


def _simulate(cfg: Config, path: Path, task: dict[str, float], n_subjects: int,
              n_movements: int, seed: int) -> TaskMeasurement:
    """The simulated benchmark session, measured as the logs are (``tau_rms`` [Nm],
    ``T_total`` [s] and the task's phases): the population at ``path``, each subject repeated
    for its movements (the scatter is drawn per world; ``subject`` the subject's index), the
    same random numbers for every population."""
    from wristsim.sim.movements import run_movements

    base_subjects = sample_subjects(np.random.default_rng(seed), n_subjects, path)
    index = np.repeat(np.arange(n_subjects), n_movements)
    who = index.astype(str)
    worlds = base_subjects.take(index)
    if cfg.human.adaptation_rate > 0.0:   # each subject's session, movement by movement
        worlds = Subjects(**{**worlds.to_dict(), "expected_stiffness":
                             _benchmark_expectations(cfg, base_subjects, n_movements)})
    cfg_it = cfg.with_overrides({f"task.{k}": v for k, v in task.items()})
    # in batches, so that the traces measured (every series of every tick) stay a few tens of
    # MB at any size; a world's movement does not depend on its batch (one seed per world)
    parts = []
    for start in range(0, len(worlds), SIMULATE_CHUNK):
        idx = np.arange(start, min(start + SIMULATE_CHUNK, len(worlds)))
        res = run_movements(cfg_it, cfg.optim.fixed_B, cfg.optim.fixed_K, worlds.take(idx),
                            [seed + int(i) for i in idx], record=True)
        parts.append(measure_simulated(res, who[idx]))
    return TaskMeasurement(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                              for f in dataclasses.fields(TaskMeasurement)})


#: Simulated benchmark movements per batch of :func:`_simulate` (each keeps its trace until it
#: is measured: about 0.1 MB per movement at a 20 s timeout).
SIMULATE_CHUNK: int = 500


def _rescale(sc: dict[str, float], c: dict, centred: dict[str, bool], m: TaskMeasurement,
             tau: FloatArray, T: FloatArray, holds: float, aims_held: bool = True) -> None:
    """One step of the fixed-point iteration (module docstring), in place."""
    if not centred["tau_rms"]:
        sc["s_a"] *= float(np.clip(m.tau_rms.mean() / tau.mean(), 0.7, 1.4))
    if not centred["T_total"]:
        sc["s_t"] *= float(np.clip((m.T_total.mean() - holds) / max(T.mean() - holds, 0.1),
                                   0.5, 2.0))
    # spreads: move each scale by the ratio of logged to simulated sd (a spread grows about
    # linearly with the scatter that causes it)
    for key, cc, sd in (("s_v", c["tau_rms"], "sd_movements"),
                        ("s_w", c["T_total"], "sd_movements"),
                        ("s_g", c["tau_rms"], "sd_subjects"),
                        ("s_h", c["T_total"], "sd_subjects")):
        if key == "s_g" and not aims_held:    # no aim spread to scale
            continue
        if not cc[f"{sd}_within_1.5x"]:
            ratio = cc[f"logged_{sd}"] / max(cc[f"sim_{sd}"], 1e-9)
            sc[key] *= float(np.clip(ratio, 0.5, 2.0))


def calibrate(cfg: Config, logs: Sequence[MovementLog], subjects: Sequence[str], *,
              base: str = "healthy", n_subjects: int = 50, n_movements: int | None = None,
              max_iterations: int = 8, seed: int = 0, tmp_dir: str | Path | None = None,
              rng: np.random.Generator | None = None, n_boot: int = 4000,
              progress: Callable[[str], None] | None = None) -> CalibrationResult:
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
    n_subjects : int
        Simulated subjects (at least as many as were logged).
    n_movements : int or None
        Simulated movements per subject (default: the logged
        subjects' median count, so that the subject means scatter by the within-subject sd
        over the same ``sqrt(n)`` as the logged ones: the spread check is like for like).
    max_iterations : int
    seed : int
        Seed of the subject draws and the simulation noise (the same in every iteration).
    tmp_dir : path, optional
        Where the intermediate population files go (default: a temporary folder).
    rng : numpy.random.Generator, optional
        Draws the bootstrap of the logged means' 95 % CIs (:func:`logged_cis`, once), then the
        simulated subjects whose sds of means the logged ones are placed among (each
        iteration; default ``numpy.random.default_rng(seed)``).
    n_boot : int
        Bootstrap resamples of those CIs.
    progress : callable, optional
        Called with one line per iteration (default: silent).
    """
    import tempfile

    m = measure_task(logs, subjects)
    within = within_subject(m)
    if n_movements is None:
        n_movements = logged_movements_per_subject(m)
    n_logged = len(set(m.subject.tolist()))
    if n_subjects < n_logged:
        raise ValueError(f"{n_subjects} simulated subjects: need at least as many as the "
                         f"{n_logged} logged ones to place their spread")
    rng = rng if rng is not None else np.random.default_rng(seed)
    cis = logged_cis(m, rng, n_boot)
    sc = dict.fromkeys(SCALES, 1.0)
    drawn = cfg.task.target_spread > 0
    aims_held = band_holds_the_aims(cfg.task.tolerance, m)
    result = None
    with tempfile.TemporaryDirectory(dir=tmp_dir) as tmp:
        for it in range(1, max_iterations + 1):
            task = _task_targets(cfg, m, sc["s_a"])
            tables = _population_tables(base, m, within, sc, drawn, aims_held)
            result = CalibrationResult(parameters=tables,
                                       task=task, within=within, scales=dict(sc),
                                       iterations=it, base=base,
                                       movements_per_subject=n_movements)
            path = Path(tmp) / f"calibrating-{it}.toml"
            write_population(path, result, name="calibrating", provenance="intermediate")
            result.simulated = sim = _simulate(cfg, path, task, n_subjects, n_movements, seed)
            tau, T = sim.tau_rms, sim.T_total
            result.compare = c = _compare(m, tau, T, sim.subject, cis, rng)
            if progress is not None:
                progress(f"calibrate {it}: " + ", ".join(f"{k} {sc[k]:.3f}" for k in SCALES)
                         + f": tau_rms {tau.mean():.4f} (logged {m.tau_rms.mean():.4f}), "
                         f"T_total {T.mean():.3f} s (logged {m.T_total.mean():.3f})")
            result.passed = all(c[k]["mean_in_ci"] and c[k]["sd_movements_within_1.5x"]
                                and c[k]["sd_subjects_within_1.5x"] for k in c)
            # iterate until the means sit in the middle half of the CIs, not just inside
            centred = {k: abs(c[k]["sim_mean"] - c[k]["logged_mean"])
                       <= 0.25 * (c[k]["logged_ci"][1] - c[k]["logged_ci"][0]) for k in c}
            if result.passed and all(centred.values()):
                break
            _rescale(sc, c, centred, m, tau, T, 2.0 * cfg.task.hold_time, aims_held)
    return result
