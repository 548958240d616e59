"""The ``coupled`` criterion against MuJoCo: the numbers of docs/passivity.md's section on it.

Run: ``python scripts/validate_coupled.py [--pairs 20] [--subjects 60] [--seed 1]``
(about 2 min on two cores). For the identified rig with its Coulomb friction and without it:

1. accepted gains (margin >= ``--accept``, drawn uniformly over the box) with subjects drawn
   inside the set (:func:`wristsim.sim.coupled_check.subjects_in_set`): unstable movements;
2. rejected gains (margin < ``-band``) with the criterion's worst human
   (:func:`wristsim.sim.coupled_check.worst_subjects`): the share that ends unstable;
3. a subject outside the set (the wrist at the population's lowest damping and highest
   stiffness, at rest co-contraction) at accepted gains: the share that ends unstable.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import Counter

import numpy as np

from wristsim.config import load_config
from wristsim.coupled import coupled_verdict
from wristsim.sim.coupled_check import check_gains, subjects_in_set, worst_subjects


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--subjects", type=int, default=60)
    ap.add_argument("--accept", type=float, default=0.001)
    ap.add_argument("--band", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    for friction in (None, 0.0):
        over = {} if friction is None else {"rig.coulomb_friction": friction}
        cfg = load_config(overrides=over)
        rng = np.random.default_rng(args.seed)
        o = cfg.optim
        B = rng.uniform(o.B_min, o.B_max, 4000)
        K = rng.uniform(o.K_min, o.K_max, 4000)
        m = coupled_verdict(cfg, B, K).margin
        good = np.flatnonzero(m >= args.accept)[:args.pairs]
        bad = np.flatnonzero(m < -args.band)[:args.pairs]
        label = f"Coulomb friction {cfg.rig.coulomb_friction:g} Nm"
        print(f"{label}: box stable share {np.mean(m >= 0):.3f} (4000 gain pairs), margins "
              f"{m.min():.4f}..{m.max():.4f}")
        t0 = time.perf_counter()
        Bs, Ks = np.repeat(B[good], args.subjects), np.repeat(K[good], args.subjects)
        r = check_gains(cfg, Bs, Ks, subjects_in_set(cfg, rng, Bs.size), list(range(Bs.size)))
        print(f"  1. {len(good)} accepted pairs (margin {m[good].min():.4f}..{m[good].max():.4f})"
              f" x {args.subjects} subjects inside the set: {int(r.unstable.sum())} of "
              f"{Bs.size} unstable {dict(Counter(r.reason[r.unstable]))}")
        w = worst_subjects(cfg, B[bad], K[bad], rng)
        r2 = check_gains(cfg, B[bad], K[bad], w, list(range(len(bad))))
        print(f"  2. {len(bad)} rejected pairs (margin {m[bad].min():.4f}..{m[bad].max():.4f}) "
              f"with their worst human: {r2.unstable_share:.0%} unstable "
              f"{dict(Counter(r2.reason[r2.unstable]))}")
        out = subjects_in_set(cfg, rng, len(good))
        out = dataclasses.replace(out, wrist_damping=np.full(len(good), 0.01),
                                  cocontraction_damping=np.full(len(good), 0.005),
                                  wrist_stiffness=np.full(len(good), 3.0),
                                  cocontraction_stiffness=np.full(len(good), 10.0))
        r3 = check_gains(cfg, B[good], K[good], out, list(range(len(good))))
        print(f"  3. a subject outside the set (wrist 13 Nm/rad, 0.015 Nms/rad) at the "
              f"accepted pairs: {r3.unstable_share:.0%} unstable "
              f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
