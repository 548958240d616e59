"""Sweep throughput, measured in one run: per core against bare ``Batch.step``, Dask scaling,
and the 0.5 ms against 1 ms time step.

Run: ``python scripts/bench_sweep.py [--subjects 4] [--generations 2] [--out /tmp/bench]``.

1. A sweep of ``--subjects`` healthy subjects (fixed benchmark, unconstrained and constrained
   NSGA-II, ``--generations`` x 5 movements) in this process (one core): movements per second
   of the whole sweep (optimizers, ledger, Parquet included) and its physics steps per second
   (every movement's ticks, from its duration, times the substeps per tick), against bare
   ``Batch.step`` of the same scene replaying the recorded commands of 64 closed-loop
   movements (``scripts/bench_sim.py``: the same physics, no controller, human or task): the
   ratio is the share of the bare physics rate the sweep achieves.
2. The same sweep on a Dask ``LocalCluster`` (127.0.0.1) of 1 and of 2 workers: movements per
   second and the scaling efficiency ``rate_2 / (2 rate_1)``.
3. ``sim.timestep`` 0.5 ms against 1 ms on the same subjects, gains and noise seeds: the
   change of ``tau_rms`` and ``T_total`` (mean and max over movements, %) and movements per
   second of each.

On a machine shared with other work every rate is a lower bound; the ratios are what to read.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import time
from pathlib import Path

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger
from optim.scale.spec import SweepSpec
from optim.scale.sweep import run_sweep
from wristsim.config import load_config
from wristsim.sim.engine import substeps_per_tick
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects


def _sweep(out: Path, spec: SweepSpec, **ex) -> tuple[float, int]:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    t0 = time.perf_counter()
    res = run_sweep(out, spec, load_config(), **ex)
    return res.movements / (time.perf_counter() - t0), res.movements


def _sweep_steps(out: Path, cfg) -> int:
    """Physics steps of every movement of a sweep: ticks until its end times substeps."""
    n_sub = substeps_per_tick(cfg)
    with Ledger(out / LEDGER_NAME) as ledger:
        durations = [e["T_total"] for e in ledger.evaluations()]
    # T_total is the movement's duration [s] unless penalized (then the timeout bounds it)
    ticks = [min(t, cfg.task.timeout) / cfg.control.period + 1 for t in durations]
    return int(sum(ticks) * n_sub)


def _bare_steps_per_second(cfg, n: int = 64) -> float:
    """Bare ``Batch.step`` replaying the commands of ``n`` closed-loop movements (the physics
    of real movements, none of the Python work): ``scripts/bench_sim.py``'s replay."""
    spec = importlib.util.spec_from_file_location("bench_sim",
                                                  Path(__file__).with_name("bench_sim.py"))
    bench_sim = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_sim)
    subjects = sample_subjects(np.random.default_rng(1), n, "healthy")
    _, _, result = bench_sim.closed_loop(cfg, subjects, 1, 0.05, 0.05)
    return bench_sim.replay_steps_per_second(cfg, subjects, result, 1)


def _timestep(cfg, n: int) -> None:
    subjects = sample_subjects(np.random.default_rng(3), n, "healthy")
    rng = np.random.default_rng(4)
    B = 10 ** rng.uniform(-2.5, 0.0, n)
    K = 10 ** rng.uniform(-2.0, 1.0, n)
    seeds = [(9, 1, i) for i in range(n)]
    out = {}
    for dt in (0.5e-3, 1.0e-3):
        c = cfg.with_overrides({"sim.timestep": dt})
        t0 = time.perf_counter()
        r = run_movements(c, B, K, subjects, seeds, record=False)
        out[dt] = (r.metrics, n / (time.perf_counter() - t0))
    (m05, r05), (m1, r1) = out[0.5e-3], out[1.0e-3]
    ok = m05.completed & m1.completed
    print(f"3. sim.timestep on {n} movements ({ok.sum()} completed at both):")
    for name in ("tau_rms", "T_total"):
        a, b = getattr(m05, name)[ok], getattr(m1, name)[ok]
        rel = 100 * np.abs(b / a - 1)
        print(f"   {name}: 1 ms vs 0.5 ms change mean {rel.mean():.2f} %, max {rel.max():.2f} %")
    print(f"   movements/s: 0.5 ms {r05:.2f}, 1 ms {r1:.2f} (x{r1 / r05:.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=4)
    ap.add_argument("--generations", type=int, default=2)
    ap.add_argument("--timestep-movements", type=int, default=32)
    ap.add_argument("--out", default="/tmp/bench_sweep")
    args = ap.parse_args()
    cfg = load_config()
    out = Path(args.out)
    spec = SweepSpec(subjects=args.subjects, generations=args.generations, traces="none")
    rate, n = _sweep(out / "inproc", spec, processes=0)
    steps = _sweep_steps(out / "inproc", cfg)
    wall = n / rate
    bare = _bare_steps_per_second(cfg)
    print(f"1. sweep in one process: {n} movements, {rate:.2f} movements/s per core, "
          f"{steps / wall:.4g} physics steps/s; bare Batch.step {bare:.4g} steps/s; "
          f"ratio {steps / wall / bare:.2f}")
    r1, _ = _sweep(out / "dask1", spec, workers=1)
    r2, _ = _sweep(out / "dask2", spec, workers=2)
    print(f"2. Dask LocalCluster: 1 worker {r1:.2f} movements/s, 2 workers {r2:.2f} "
          f"movements/s, scaling efficiency {r2 / (2 * r1):.2f}")
    _timestep(cfg, args.timestep_movements)


if __name__ == "__main__":
    main()
