"""Where damping costs a simulated subject time: mean ``T_total`` [s] and ``tau_rms`` [Nm] over
``B_y`` at a few ``K_y``, for a population (e.g. one ``wristsim calibrate`` wrote under the
game's task).

Run: ``python scripts/damping_curve.py POPULATION.toml [--config PRESET.toml]
[--adaptation-rate B] [--stiffness 0.1 0.26 0.6] [--damping 0.05 0.1 ... 1.0] [--subjects 50]
[--seed 0]``. The task targets a calibration was made with are read from the population file's
``# task.KEY = VALUE`` comments (where it has them) and applied over the config. Every subject
is naive (no session history; with ``--adaptation-rate`` its expectation starts at 0 all the
same). ``--subjects`` subjects per gain pair, the same subjects at every pair
(:func:`wristsim.riglogs.predict.predict_gains`, seed ``--seed``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from wristsim.config import load_config
from wristsim.riglogs.calibrate import calibrated_task
from wristsim.riglogs.predict import predict_gains

DAMPING = (0.05, 0.1, 0.2, 0.3, 0.43, 0.6, 0.8, 1.0)   # Nms/rad
STIFFNESS = (0.1, 0.26, 0.6)                           # Nm/rad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("population", help="population file (.toml)")
    ap.add_argument("--config", help="config or preset (e.g. models/params/presets/game-task.toml)")
    ap.add_argument("--adaptation-rate", type=float, default=0.0,
                    help="human.adaptation_rate b of eq. (A1) (default 0)")
    ap.add_argument("--stiffness", type=float, nargs="+", default=list(STIFFNESS),
                    help="K_y values [Nm/rad]")
    ap.add_argument("--damping", type=float, nargs="+", default=list(DAMPING),
                    help="B_y values [Nms/rad]")
    ap.add_argument("--subjects", type=int, default=50, help="simulated subjects per gain pair")
    ap.add_argument("--seed", type=int, default=0, help="seed of the subjects and their noise")
    args = ap.parse_args(argv)
    pop = Path(args.population)
    if not pop.is_file() or pop.suffix != ".toml":
        ap.error(f"{pop}: not a population file (.toml)")
    if args.subjects < 1 or args.seed < 0 or min(args.damping + args.stiffness) < 0:
        ap.error("--subjects must be >= 1, --seed and the gains >= 0")
    cfg = load_config(args.config, overrides={"human.adaptation_rate": args.adaptation_rate,
                                              **calibrated_task(pop)})
    B = np.array(args.damping, dtype=float)
    print(f"{pop.name}, {args.subjects} subjects per gain pair: mean T_total [s] / tau_rms [Nm]")
    print("K_y \\ B_y " + "".join(f"{b:>14.2f}" for b in B))
    for K in args.stiffness:
        p = predict_gains(cfg, B, np.full(B.size, K), pop, n_subjects=args.subjects,
                          seed=args.seed)
        print(f"{K:>9.2f} " + "".join(f"{t:>7.2f} /{q:.3f}" for t, q in
                                      zip(p.T_total, p.tau_rms, strict=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
