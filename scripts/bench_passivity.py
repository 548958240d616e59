"""Throughput of the passivity criteria: gain pairs per second on a 10^5-pair grid.

Run: ``python scripts/bench_passivity.py [--pairs N] [--repeat R]``. Prints the best of R
timings per criterion, measured in this run (targets: exact >= 1e6/s, sampled >= 1e4/s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wristsim.config import load_config
from wristsim.passivity import CRITERIA, gain_grid, margin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config()
    side = int(np.sqrt(args.pairs))
    B, K = gain_grid(cfg, side)
    B, K = B[None, :], K[:, None]
    n = side * side
    print(f"{n} gain pairs, best of {args.repeat}; sampled criterion on "
          f"{cfg.passivity.n_frequencies} frequencies")
    for crit in CRITERIA:
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            m = margin(cfg, B, K, crit)
            best = min(best, time.perf_counter() - t0)
        print(f"  {crit:>8}: {n / best:12.4g} pairs/s   ({best * 1e3:8.1f} ms; "
              f"{100 * np.mean(m >= 0):5.1f} % passive)")


if __name__ == "__main__":
    main()
