"""How long does a clinic wait for the Bayesian optimizer's next suggestion?

Run: ``python scripts/bench_bo.py [--observations 50] [--seed 0]`` (needs the ``[bo]`` extra).
One ``bo`` run per batch size (5 = one of the paper's generations, and 1) on one simulated
subject of the default population, on the defaults (the identified rig, its boundary), real
MuJoCo movements through the runner; printed per suggestion: the observations it was made
from and its wall time (the GP fits and the acquisition over the feasible candidates), then
the load average and torch's thread count. The first suggestion of each run is the random
initial draw (no model); the first model-based one also pays for BoTorch's import.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from optim.bayes import make_bo
from optim.evaluator import SimEvaluator
from optim.ledger import Ledger
from optim.runner import Run, drive, subject_record
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--observations", type=int, default=50,
                    help="observations before the last suggestion timed")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    subject = subject_record(sample_subjects(np.random.default_rng(args.seed), 1, "healthy"),
                             "healthy", args.seed, 0)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for batch in (5, 1):
        generations = args.observations // batch + 1
        cfg = load_config(overrides={"optim.pop_size": batch,
                                     "optim.generations": generations})
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp, Ledger(Path(tmp) / "l.sqlite") as ledger:
            run = Run.create(ledger, cfg, "constrained", cfg.passivity.criterion, args.seed,
                             subject, factory=make_bo)
            drive([run], SimEvaluator(cfg, keep_traces=False))
            times = run.algorithm.suggest_seconds
        print(f"batch {batch}: {len(run.algorithm.candidates)} feasible candidates, "
              f"{generations} suggestions, {time.perf_counter() - t0:.1f} s in all")
        for g, t in enumerate(times):
            n = g * batch
            if g < 2 or n % 10 == 0 or g == len(times) - 1:
                print(f"   after {n:3d} observations: {t:.3f} s")
        model_based = times[2:]
        if model_based:
            print(f"   model-based suggestions after the first: median {np.median(model_based):.3f}"
                  f" s, max {max(model_based):.3f} s")
    import torch

    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; torch "
          f"{torch.__version__}, {torch.get_num_threads()} threads")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
