"""Throughput of the passivity criteria: gain pairs per second on a 10^5-pair grid.

Run: ``python scripts/bench_passivity.py [--pairs N] [--repeat R]``. Prints the best of R
timings per criterion, measured in this run (targets: exact >= 1e6/s, sampled >= 1e4/s,
coupled >= 1e3/s with the default human set; coupled on a grid of at most ``--coupled-pairs``,
each pair costing one eigenvalue problem per human of the set).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wristsim.config import load_config
from wristsim.coupled import human_set
from wristsim.passivity import CRITERIA, gain_grid, margin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--coupled-pairs", type=int, default=4096)
    args = ap.parse_args()
    cfg = load_config()
    side = int(np.sqrt(args.pairs))
    B, K = gain_grid(cfg, side)
    B, K = B[None, :], K[:, None]
    n = side * side
    print(f"{n} gain pairs, best of {args.repeat}; sampled criterion on "
          f"{cfg.passivity.n_frequencies} frequencies; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} (no MuJoCo here: no bare step rate)")
    for crit in CRITERIA:
        b, k, nc = B, K, n
        if crit == "coupled" and n > args.coupled_pairs:
            s = int(np.sqrt(args.coupled_pairs))
            b, k = gain_grid(cfg, s)
            b, k, nc = b[None, :], k[:, None], s * s
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            m = margin(cfg, b, k, crit)
            best = min(best, time.perf_counter() - t0)
        extra = (f"; {len(human_set(cfg))} humans, {nc} pairs" if crit == "coupled" else "")
        print(f"  {crit:>8}: {nc / best:12.4g} pairs/s   ({best * 1e3:8.1f} ms; "
              f"{100 * np.mean(m >= 0):5.1f} % passive{extra})")


if __name__ == "__main__":
    main()
