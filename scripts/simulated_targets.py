"""The final target's hold, simulated beside logged: ``wristsim logs targets``' quantities on
simulated movements at the logged gains, and the inference's error against the drawn targets.

Run: ``python scripts/simulated_targets.py LOGDIR [--setting LABEL] [--correction-gain G]
[--subjects 4] [--seed S] [--by-range]`` (LOGDIR: the rig's movement logs, the paper's slider-
game folder). Per distinct optimization movement (the rows ``logs timefit`` fits),
``--subjects`` simulated subjects at its gains under the game's task (the setting of
``scripts/time_mechanisms.py`` named by ``--setting``, default ``game task``; its settings or
its ``--grid``'s), with the population field ``correction_gain`` set to ``--correction-gain``
for every subject (the share of the visual error a correction moves by; the setting's own, or
1, by default). Each simulated movement's final target is inferred from its end exactly as a
log's (:func:`wristsim.riglogs.gauge.infer_final_target`, eq. (G2), the movement's ``T_total``
as its end), the quantities of ``wristsim logs targets`` are averaged over the subjects of a
gain pair, and eq. (T1) without the generation term is fitted to them, beside the same fit on
the logs over the same movements (those whose logged end the gauge explains). A second method
for the inference: the inferred centres against the drawn targets. The same seeds as
``time_mechanisms`` (subjects from seed 0, movement ``i`` of a pair seed ``1 + i``; ``--seed
S`` draws the subjects from ``S`` and adds ``1000 S`` to the movement seeds): a run repeats
exactly. The CIs of the simulated slopes treat the gain pairs' means as independent, but every
pair has the same subjects: they are too narrow, and a second draw (``--seed``) is the better
measure of how firm a simulated slope is. With ``--by-range`` the fits over ``K_y`` up to the
constrained movements' largest (:func:`wristsim.riglogs.timefit_robust.default_split`) follow.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from time_mechanisms import BY_LABEL, SETTINGS, population_with

from wristsim.cli.logs_common import read_folder
from wristsim.cli.logs_targets import RESPONSES, fit_summary, infer_rows
from wristsim.cli.logs_timefit import logged_rows
from wristsim.config import load_config
from wristsim.riglogs.gauge import infer_final_target
from wristsim.riglogs.timefit import fit_rows, gains_si
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects

BATCH = 304          # worlds per run_movements call
KEYS = ("T_total", *RESPONSES)


def simulate(rows: list[dict], label: str, n_subjects: int, correction_gain: float | None,
             seed: int = 0) -> tuple[list[dict], np.ndarray]:
    """The rows with the simulated quantities (means over a pair's subjects), and every
    simulated movement's inferred centre less its drawn target [rad]."""
    _, preset, human, constants = BY_LABEL[label]
    cfg = load_config(preset, overrides=human)
    if correction_gain is not None:
        constants = {**constants, "correction_gain": correction_gain}
    if cfg.task.hold_rule != "gauge":
        raise SystemExit(f"--setting {label!r}: not under the game's task")
    with tempfile.TemporaryDirectory() as tmp:
        pop = population_with(constants, Path(tmp)) if constants else "healthy"
        subjects = sample_subjects(np.random.default_rng(seed), n_subjects, pop)
    pairs = [gains_si(r) for r in rows]
    gi = np.repeat(np.arange(len(pairs)), n_subjects)
    si = np.tile(np.arange(n_subjects), len(pairs))
    B, K = (np.array([p[j] for p in pairs]) for j in (0, 1))
    found: list[list[dict]] = [[] for _ in pairs]
    errors = []
    for start in range(0, gi.size, BATCH):
        sl = slice(start, min(start + BATCH, gi.size))
        res = run_movements(cfg, B[gi[sl]], K[gi[sl]], subjects.take(si[sl]),
                            [1 + int(i) + 1000 * seed for i in si[sl]])
        for w, g in enumerate(gi[sl]):
            if not res.metrics.completed[w]:
                continue
            m = res.trace.movement(w)
            inf = infer_final_target(m["t"], m["q"], cfg.task, t_end=float(res.metrics.T_total[w]))
            if inf is not None:
                found[g].append({"T_total": float(res.metrics.T_total[w]),
                                 **{k: getattr(inf, k) for k in RESPONSES}})
                errors.append(inf.centre - res.targets[w, 1])
        print(f"{label}: {sl.stop}/{gi.size} simulated movements", file=sys.stderr, flush=True)
    sim = [{**r, **{k: float(np.mean([f[k] for f in fs])) for k in KEYS}}
           for r, fs in zip(rows, found, strict=True) if fs]
    return sim, np.abs(np.array(errors))


def _slope(fit: dict, term: str, part: str = "pooled") -> str:
    c = fit[part][term]
    return f"{c['estimate']:+.2f} [{c['ci_low']:+.2f}, {c['ci_high']:+.2f}]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="folder of movement logs (the rig's optimization runs)")
    ap.add_argument("--setting", default="game task", metavar="LABEL",
                    help="a setting of scripts/time_mechanisms.py (or of one of its grids)")
    ap.add_argument("--correction-gain", type=float, metavar="G",
                    help="share of the visual error a correction closes [-]")
    ap.add_argument("--subjects", type=int, default=4, help="simulated subjects per gain pair")
    ap.add_argument("--by-range", action="store_true",
                    help="also the fits over K_y up to the constrained movements' largest")
    ap.add_argument("--seed", type=int, default=0,
                    help="another draw: subjects from this seed, movement seeds offset by 1000x")
    args = ap.parse_args(argv)
    labels = list(BY_LABEL)
    if args.setting not in labels:
        ap.error(f"--setting {args.setting!r}: one of {', '.join(map(repr, labels))}")
    if args.correction_gain is not None and not 0.1 <= args.correction_gain <= 1.5:
        ap.error("--correction-gain must be in [0.1, 1.5] (the population field's range)")
    if args.subjects < 1:
        ap.error("--subjects must be >= 1")
    root, logs = read_folder(args.dir, False)
    all_rows = logged_rows(root, logs)
    rows = fit_rows(all_rows)
    task = load_config(next(s[1] for s in SETTINGS if s[0] == "game task")).task
    logged = infer_rows(rows, {r["path"]: lg for r, lg in zip(all_rows, logs, strict=True)},
                        task)
    sim, err = simulate(rows, args.setting, args.subjects, args.correction_gain, args.seed)
    inferred = {r["path"] for r in logged}
    sim = [r for r in sim if r["path"] in inferred]      # like for like: the same movements
    gain = "its own" if args.correction_gain is None else f"{args.correction_gain:g}"
    print(f"{args.setting}, correction gain {gain}, seed {args.seed}, {args.subjects} subjects "
          f"per gain pair: {len(sim)} pairs; inferred less drawn target over {err.size} "
          f"movements: median |.| {np.median(err):.4f} rad, p90 {np.percentile(err, 90):.4f}")
    print(f"{'quantity':13} {'logged mean':>11} {'sim. mean':>9}   K_y slope logged | simulated"
          "   B_y slope logged | simulated (pooled, 95 % CIs)")
    fits = {key: (fit_summary(logged, key), fit_summary(sim, key)) for key in KEYS}
    for key, (fl, fs) in fits.items():
        print(f"{key:13} {np.mean([r[key] for r in logged]):11.3f} "
              f"{np.mean([r[key] for r in sim]):9.3f}   {_slope(fl, 'K_y')} | "
              f"{_slope(fs, 'K_y')}   {_slope(fl, 'B_y')} | {_slope(fs, 'B_y')}")
    if args.by_range:
        fl, fs = fits["T_total"]
        print(f"over K_y <= {fl['split']['threshold']:.3f} Nm/rad ({fl['split']['n']} movements):")
        for key, (fl, fs) in fits.items():
            print(f"{key:13} {'':21}   {_slope(fl, 'K_y', 'split')} | "
                  f"{_slope(fs, 'K_y', 'split')}   {_slope(fl, 'B_y', 'split')} | "
                  f"{_slope(fs, 'B_y', 'split')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
