"""Where in a logged movement does its time depend on the gains? One run prints the fixed-effects
slopes (eq. (T1) of :mod:`wristsim.riglogs.timefit`, without the generation term) of each
phase's duration and of the plateau angles on ``K_y`` and ``B_y``.

Run: ``python scripts/logged_phases.py LOGDIR [--setting LABEL [--subjects 20]] [--by-range]``.
Per distinct optimization movement (the rows ``wristsim logs timefit`` fits): the flexion peak
(the largest angle); the extension plateau's arrival (the first moment after the peak, below
-0.05 rad, from which the angle stays within 0.01 rad for 0.2 s) and its angle (median over
those 0.2 s); the final angle (median over the last 1 s, the hold that completed the target, so
within the game's band of it); ``arrival_short`` = arrival - final angle (> 0: the hand stopped
short of where it ended on the extension side), ``arrival_miss`` its magnitude. Phases:
``t_arrival`` (file start to the arrival, s), ``t_after`` (arrival to the file's end, s;
``T_total`` is their sum) and ``t_last_hold`` (from the last entry into +-0.0123 rad of the
final angle, the game's band about its best estimate, to the file's end: the game's 1.25 s
gauge plus whatever interrupted it); after the arrival, ``exits_after`` (exits from that band,
count) and ``outside_after`` (time outside it, s); ``hold_sd``, the angle's sd over the last 1
s [rad]. The game's own band is about the target, which the logs do not hold: an exit from it
that stays inside the band about the final angle is not seen. Movements without such an arrival
are left out (and counted).

With ``--setting LABEL`` (a label of ``scripts/time_mechanisms.py``'s settings or grid) the
same decomposition runs on simulated movements instead: ``--subjects`` simulated subjects at
every logged gain pair under that setting (recorded traces, the same seeds as
``time_mechanisms``), each phase averaged over the subjects of a pair, then the same fit: the
check of where a mechanism spends its time, beside where the logged subjects spent theirs.

With ``--by-range`` the run ends with the phases' means per subject and mode below and above
the stiffness range both modes cover (``K_y`` up to the constrained movements' largest,
:func:`wristsim.riglogs.timefit_robust.default_split`): the pooled slopes are made by the
unconstrained movements above it, and this says in which phase and for which subject.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from time_mechanisms import BY_LABEL, population_with

from wristsim.cli.logs_common import read_folder
from wristsim.cli.logs_timefit import logged_rows
from wristsim.config import load_config
from wristsim.riglogs.timefit import fit_rows, fit_time, gains_si
from wristsim.riglogs.timefit_robust import default_split
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects

SETTLE_RAD, SETTLE_S = 0.01, 0.2
BAND_RAD = 0.0123          # the game's band at a 1920-pixel window (models/README.md)


def phases(t: np.ndarray, q: np.ndarray) -> dict[str, float] | None:
    """The phase durations [s] and plateau angles [rad] of one movement (module notes)."""
    peak = int(np.argmax(q))
    dt = float(np.median(np.diff(t)))
    n = max(2, round(SETTLE_S / dt))
    for i in range(peak, len(q) - n):
        if q[i] < -0.05 and np.all(np.abs(q[i:i + n] - q[i]) < SETTLE_RAD):
            arrival, final = float(np.median(q[i:i + n])), float(np.median(q[t > t[-1] - 1.0]))
            inside = np.abs(q - final) <= BAND_RAD
            k = len(q) - 1
            while k > 0 and inside[k - 1]:
                k -= 1
            after = inside[i:]
            return {"t_last_hold": float(t[-1] - t[k]), "t_arrival": float(t[i] - t[0]),
                    "t_after": float(t[-1] - t[i]),
                    "exits_after": float(np.sum(after[:-1] & ~after[1:])),
                    "outside_after": float(np.sum(~after) * dt),
                    "hold_sd": float(np.std(q[t > t[-1] - 1.0])),
                    "arrival_angle": arrival, "final_angle": final,
                    "arrival_short": arrival - final, "arrival_miss": abs(arrival - final)}
    return None


def simulated_phases(rows: list[dict], setting: tuple, n_subjects: int
                     ) -> dict[tuple[float, float], dict[str, float] | None]:
    """Per logged gain pair, the phases of :func:`phases` averaged over ``n_subjects``
    simulated movements under one ``time_mechanisms`` setting (None: no movement had an
    extension plateau); ``T_total`` is the simulated one."""
    label, preset, human, constants = setting
    pairs = sorted({gains_si(r) for r in rows})
    cfg = load_config(preset, overrides=human)
    with tempfile.TemporaryDirectory() as tmp:
        pop = population_with(constants, Path(tmp)) if constants else "healthy"
        subjects = sample_subjects(np.random.default_rng(0), n_subjects, pop)
    gi = np.repeat(np.arange(len(pairs)), n_subjects)
    si = np.tile(np.arange(n_subjects), len(pairs))
    B, K = (np.array([p[j] for p in pairs]) for j in (0, 1))
    found: list[list[dict]] = [[] for _ in pairs]
    for start in range(0, gi.size, 300):
        sl = slice(start, min(start + 300, gi.size))
        res = run_movements(cfg, B[gi[sl]], K[gi[sl]], subjects.take(si[sl]),
                            [1 + int(i) for i in si[sl]])   # predict_gains' seeds
        for w, g in enumerate(gi[sl]):
            m = res.trace.movement(w)
            ph = phases(m["t"], m["q"])
            if ph is not None:
                found[g].append({**ph, "T_total": float(res.metrics.T_total[w])})
        print(f"{label}: {sl.stop}/{gi.size} simulated movements", file=sys.stderr, flush=True)
    return {p: ({k: float(np.mean([f[k] for f in fs])) for k in fs[0]} if fs else None)
            for p, fs in zip(pairs, found, strict=True)}


def by_range(out: list[dict], split: float) -> None:
    """Per (subject, mode), the mean phases at ``K_y`` <= ``split`` and above it."""
    keys = ("T_total", "t_arrival", "t_after", "t_last_hold", "exits_after", "outside_after")
    print(f"means per subject and mode, K_y <= {split:.3f} Nm/rad | above")
    for group in sorted({(o["subject"], o["mode"]) for o in out}):
        parts = []
        for above in (False, True):
            sel = [o for o in out if (o["subject"], o["mode"]) == group
                   and (gains_si(o)[1] > split) == above]
            parts.append(f"n {len(sel):2}" + "".join(
                f" {k} {np.mean([o[k] for o in sel]):.2f}" for k in keys) if sel else "n  0")
        print(f"{group[0]} {group[1]:13} " + " | ".join(parts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="folder of movement logs (the rig's optimization runs)")
    ap.add_argument("--setting", metavar="LABEL",
                    help="simulate this setting of scripts/time_mechanisms.py at the logged gains")
    ap.add_argument("--subjects", type=int, default=20, help="simulated subjects per gain pair")
    ap.add_argument("--by-range", action="store_true",
                    help="the phases' means per subject and mode below and above the "
                         "constrained movements' largest K_y")
    args = ap.parse_args(argv)
    root, logs = read_folder(args.dir, True)
    every = logged_rows(root, logs)
    by_path = {r["path"]: lg for r, lg in zip(every, logs, strict=True)}
    rows = fit_rows(every)
    if args.setting is not None:
        known = BY_LABEL
        if args.setting not in known:
            print(f"--setting {args.setting!r}: not a setting of scripts/time_mechanisms.py "
                  f"({'; '.join(known)})", file=sys.stderr)
            return 2
        simulated = simulated_phases(rows, known[args.setting], args.subjects)
    out, missing = [], 0
    for r in rows:
        if args.setting is None:
            lg = by_path[r["path"]]
            ph = phases(np.asarray(lg.t), np.asarray(lg.q))
        else:
            ph = simulated[gains_si(r)]
        if ph is None:
            missing += 1
            continue
        out.append({**r, **ph})
    if not out:
        print(f"{args.dir}: no optimization movement with an extension plateau", file=sys.stderr)
        return 2
    print(f"{len(out)} movements ({missing} without an extension plateau left out); slopes "
          "per Nm/rad of K_y and per Nms/rad of B_y, estimate +- SE")
    for key, unit in (("T_total", "s"), ("t_arrival", "s"), ("t_after", "s"),
                      ("t_last_hold", "s"), ("exits_after", "-"), ("outside_after", "s"),
                      ("hold_sd", "rad"),
                      ("arrival_angle", "rad"), ("final_angle", "rad"),
                      ("arrival_short", "rad"), ("arrival_miss", "rad")):
        f = fit_time(out, key, with_generation=False)
        k, b = f.slopes["K_y"], f.slopes["B_y"]
        mean = np.mean([o[key] for o in out])
        print(f"{key:14} mean {mean:+.3f} {unit:3}  K_y {k.estimate:+.3f} +- {k.se:.3f}  "
              f"B_y {b.estimate:+.3f} +- {b.se:.3f}")
    if args.by_range:
        by_range(out, default_split(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
