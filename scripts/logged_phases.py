"""Where in a logged movement does its time depend on the gains? One run prints the
fixed-effects slopes (eq. (T1) of :mod:`wristsim.riglogs.timefit`, without the generation
term) of each phase's duration and of the plateau angles on ``K_y`` and ``B_y``.

Run: ``python scripts/logged_phases.py LOGDIR``. Per distinct optimization movement (the rows
``wristsim logs timefit`` fits): the flexion peak (the largest angle); the extension plateau's
arrival (the first moment after the peak, below -0.05 rad, from which the angle stays within
0.01 rad for 0.2 s) and its angle (median over those 0.2 s); the final angle (median over the
last 1 s, the hold that completed the target, so within the game's band of it);
``arrival_short`` = arrival - final angle (> 0: the hand stopped short of where it ended on
the extension side), ``arrival_miss`` its magnitude. Phases: ``t_arrival`` (file start to the
arrival, s), ``t_after`` (arrival to the file's end, s; ``T_total`` is their sum) and
``t_last_hold`` (from the last entry into +-0.0123 rad of the final angle, the game's band
about its best estimate, to the file's end: the game's 1.25 s gauge plus whatever interrupted
it). Movements without such an arrival are left out
(and counted).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from wristsim.cli.logs_common import read_folder
from wristsim.cli.logs_timefit import logged_rows
from wristsim.riglogs.timefit import fit_rows, fit_time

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
            return {"t_last_hold": float(t[-1] - t[k]), "t_arrival": float(t[i] - t[0]),
                    "t_after": float(t[-1] - t[i]),
                    "arrival_angle": arrival, "final_angle": final,
                    "arrival_short": arrival - final, "arrival_miss": abs(arrival - final)}
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="folder of movement logs (the rig's optimization runs)")
    args = ap.parse_args(argv)
    root, logs = read_folder(args.dir, True)
    every = logged_rows(root, logs)
    by_path = {r["path"]: lg for r, lg in zip(every, logs, strict=True)}
    rows = fit_rows(every)
    out, missing = [], 0
    for r in rows:
        lg = by_path[r["path"]]
        ph = phases(np.asarray(lg.t), np.asarray(lg.q))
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
                      ("t_last_hold", "s"),
                      ("arrival_angle", "rad"), ("final_angle", "rad"),
                      ("arrival_short", "rad"), ("arrival_miss", "rad")):
        f = fit_time(out, key, with_generation=False)
        k, b = f.slopes["K_y"], f.slopes["B_y"]
        mean = np.mean([o[key] for o in out])
        print(f"{key:14} mean {mean:+.3f} {unit:3}  K_y {k.estimate:+.3f} +- {k.se:.3f}  "
              f"B_y {b.estimate:+.3f} +- {b.se:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
