"""Sweep throughput, measured in one run: per core against bare ``Batch.step``, Dask scaling,
and the 150,000-movement study's projected time.

Run: ``python scripts/bench_sweep.py [--subjects 4] [--generations 2] [--out /tmp/bench]``.

1. A sweep of ``--subjects`` healthy subjects (fixed benchmark, unconstrained and constrained
   NSGA-II, ``--generations`` x 5 movements) in this process (one core): movements per second
   of the whole sweep (optimizers, ledger, Parquet included) and its physics steps per second
   (every movement's ticks, from its duration, times the substeps per tick), against bare
   ``Batch.step`` of the same scene replaying the recorded commands of 64 closed-loop
   movements (``scripts/bench_sim.py``: the same physics, no controller, human or task): the
   ratio is the share of the bare physics rate the sweep achieves.
2. The same sweep on a Dask ``LocalCluster`` (127.0.0.1) of 1 and of 2 workers, each cluster
   started before the sweep's clock (its start-up printed apart): movements per second, the
   speed-up ``rate_2 / rate_1`` and the scaling efficiency ``rate_2 / (2 rate_1)``.
3. The study the project exists for, 1,000 subjects x 3 modes x 50 movements = 150,000
   movements: its projected wall time at the 2-worker rate and at twice the one-process rate.

The load average is printed at the start and after each part: on a machine shared with other
work every rate is a lower bound, and the ratios are what to read. The time step is chosen by
``scripts/convergence_timestep.py``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import time
from pathlib import Path

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger
from optim.scale.executors import make_executor
from optim.scale.spec import SweepSpec
from optim.scale.sweep import run_sweep
from wristsim.config import load_config
from wristsim.sim.engine import substeps_per_tick
from wristsim.sim.populations import sample_subjects


def _sweep(out: Path, spec: SweepSpec, **ex) -> tuple[float, int]:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    t0 = time.perf_counter()
    res = run_sweep(out, spec, load_config(), **ex)
    return res.movements / (time.perf_counter() - t0), res.movements


def _dask_sweep(out: Path, spec: SweepSpec, workers: int) -> tuple[float, float]:
    """(movements/s of the sweep on a started cluster, the cluster's start [s])."""
    t0 = time.perf_counter()
    executor = make_executor(None, workers, None)
    start = time.perf_counter() - t0
    try:
        rate, _ = _sweep(out, spec, executor=executor)
    finally:
        executor.close()
    return rate, start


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
    _, _, result = bench_sim.closed_loop(cfg, subjects, 1, cfg.optim.fixed_B, cfg.optim.fixed_K)
    return bench_sim.replay_steps_per_second(cfg, subjects, result, 1)


STUDY_MOVEMENTS = 1000 * 3 * 50     # subjects x modes x movements per optimization


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=4)
    ap.add_argument("--generations", type=int, default=2)
    ap.add_argument("--out", default="/tmp/bench_sweep")
    args = ap.parse_args()
    cfg = load_config()
    out = Path(args.out)
    print(f"scene {cfg.sim.scene}, dt = {cfg.sim.timestep * 1e3:g} ms "
          f"({substeps_per_tick(cfg)} substeps/tick); {_load()}")
    spec = SweepSpec(subjects=args.subjects, generations=args.generations, traces="none")
    rate, n = _sweep(out / "inproc", spec, processes=0)
    steps = _sweep_steps(out / "inproc", cfg)
    wall = n / rate
    bare = _bare_steps_per_second(cfg)
    print(f"1. sweep in one process: {n} movements, {rate:.2f} movements/s per core, "
          f"{steps / wall:.4g} physics steps/s; bare Batch.step {bare:.4g} steps/s; "
          f"ratio {steps / wall / bare:.2f}; {_load()}")
    r1, s1 = _dask_sweep(out / "dask1", spec, 1)
    r2, s2 = _dask_sweep(out / "dask2", spec, 2)
    print(f"2. Dask LocalCluster (started beforehand: {s1:.1f} s for 1 worker, {s2:.1f} s for "
          f"2): 1 worker {r1:.2f} movements/s, 2 workers {r2:.2f} movements/s, speed-up "
          f"x{r2 / r1:.2f}, scaling efficiency {r2 / (2 * r1):.2f}; {_load()}")
    print(f"3. the study, {STUDY_MOVEMENTS:,} movements: "
          f"{(STUDY_MOVEMENTS / r2 + s2) / 60:.0f} min on the 2-worker cluster at "
          f"{r2:.1f} movements/s (start included), {STUDY_MOVEMENTS / (2 * rate) / 60:.0f} min "
          f"at twice the one-process rate ({2 * rate:.1f} movements/s); goal: 30 min, "
          f"{STUDY_MOVEMENTS / 1800 / 2:.0f} movements/s per core")


if __name__ == "__main__":
    main()
