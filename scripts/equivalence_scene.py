"""The open-chain scene against the welded one: the same movements, their metrics compared.

Run: ``python scripts/equivalence_scene.py [--n 400] [--seed 19]``.

1. ``--n`` movements of the default population at gains across the optimizer's box
   (:func:`wristsim.sim.paired.box_movements`) on the defaults, once with ``sim.scene =
   "open"`` (the default: the forearm a fixed body, the grip an actuator on a tendon) and once
   with ``"welded"`` (the forearm welded to the world), the same subjects, gains and noise
   seeds: per movement the relative change of ``tau_rms`` and the change of ``T_total`` [s]
   (median, 95th percentile, max), and the unstable verdicts. The issue's bounds: 1 %, 0.02 s,
   the same verdicts.
2. The verdicts where movements do go unstable: the first-reading preset (no friction, the
   soft inner loop) at its non-passive gains of ``tests/test_sim.py`` (``B`` 1e-4..1e-3,
   ``K`` 1e-3..0.3) and the benchmark, 16 subjects each.

Prints the load average and the wall time of each scene.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wristsim.config import MODELS_DIR, load_config
from wristsim.sim.paired import BoxMovements, box_movements, compare_metrics, paired_metrics
from wristsim.sim.populations import sample_subjects

#: (B [Nms/rad], K [Nm/rad]) on the first-reading preset: its non-passive pairs and the benchmark
FIRST_READING_PAIRS = [(1e-4, 1e-3), (3e-4, 3e-2), (1e-3, 1e-3), (1e-3, 0.1), (1e-4, 0.3),
                       (0.5, 1.0)]


def _run(label: str, cfg, movements: BoxMovements) -> None:
    t0 = time.perf_counter()
    a, = paired_metrics([cfg], movements)
    t1 = time.perf_counter()
    b, = paired_metrics([cfg.with_overrides({"sim.scene": "welded"})], movements)
    t2 = time.perf_counter()
    d = compare_metrics(a, b)
    print(f"{label}: {d.n} movements; open {t1 - t0:.1f} s, welded {t2 - t1:.1f} s")
    print(f"   {d.line()}")
    reasons = {r: int(np.sum(b.reason == r)) for r in np.unique(b.reason)}
    print(f"   welded end reasons {reasons}; open and welded reasons equal in "
          f"{int(np.sum(a.reason == b.reason))} of {d.n}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--seed", type=int, default=19)
    args = ap.parse_args()
    cfg = load_config()
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; dt = "
          f"{cfg.sim.timestep * 1e3:g} ms; box B {cfg.optim.B_min:g}..{cfg.optim.B_max:g} "
          f"Nms/rad, K {cfg.optim.K_min:g}..{cfg.optim.K_max:g} Nm/rad")
    _run("1. defaults, gains across the box", cfg,
         box_movements(cfg, args.n, np.random.default_rng(args.seed)))
    first = load_config(MODELS_DIR / "params" / "presets" / "first-reading.toml")
    m = 16
    subjects = sample_subjects(np.random.default_rng(args.seed), m, "healthy")
    B = np.repeat([p[0] for p in FIRST_READING_PAIRS], m)
    K = np.repeat([p[1] for p in FIRST_READING_PAIRS], m)
    _run("2. first-reading preset, non-passive pairs and the benchmark", first,
         BoxMovements(subjects.take(np.tile(np.arange(m), len(FIRST_READING_PAIRS))), B, K,
                      [(args.seed, i) for i in range(B.size)]))
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
