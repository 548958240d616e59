"""Closed-loop simulator throughput, open-chain against welded scene, beside bare stepping.

Run: ``python scripts/bench_sim.py [--n 64 256] [--nthread 1 2] [--repeat 2]``. On the
defaults (the task as configured, the benchmark gains ``optim.fixed_B``, ``fixed_K``), for each
scene (``sim.scene`` = ``welded``, the old one, and ``open``, the default, both at the default
step; and ``welded@1ms``, the former defaults), batch size N and MuJoCo thread count it times

(a) :func:`wristsim.sim.movements.run_movements` on N default-population subjects: the whole
    closed loop (controller, sensor model, human model, task, every tick; wall time including
    the model's build), in physics steps per second and movements per second per core (the
    rate divided by the threads: a thread is a core here);
(b) bare ``Batch.step`` of the same scene, ``T / sim.timestep`` substeps per call, replaying
    the motor and muscle torques (a) recorded at the ticks as held open-loop commands, so
    that only the closed loop's Python work is missing (the replayed motion is close to the
    closed loop's, not identical: the muscles' impedance, which acts between the ticks in (a),
    is not in the replay).

It prints the load average before and after, the movement's mean length, (a) against (b), and
the open scene's rates over the welded one's. Each figure is the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wristsim.config import load_config
from wristsim.sim.engine import SceneBatch, substeps_per_tick
from wristsim.sim.movements import TrialResult, run_movements
from wristsim.sim.populations import sample_subjects

#: The time step of the former defaults [s] (welded scene, 1 ms), kept as a reference row.
FORMER_TIMESTEP = 1.0e-3


def replay_steps_per_second(cfg, subjects, result: TrialResult, nthread: int) -> float:
    """Bare stepping of the same movements: the recorded torques written, nothing computed.

    The motion (the friction's solver iterations depend on it) is close to the closed
    loop's; the only Python work per tick is one ``ctrl`` write and the ``step`` call.
    """
    scene = SceneBatch(cfg, "scene", len(subjects), subjects, nthread)
    idx, tr = scene.idx, result.trace
    commands = np.zeros((tr.t.size, scene.n, scene.model.nu))
    idx.set_motor_torque(commands, (tr.tau_motor / cfg.rig.gear_ratio).T)
    idx.set_muscle_torque(commands, tr.tau_human.T)
    active_ids = [np.flatnonzero(a) for a in tr.active.T]
    t0 = time.perf_counter()
    for k, ids in enumerate(active_ids):
        if ids.size == 0:
            break
        scene.ctrl[:] = commands[k]
        scene.hold(ids)
    wall = time.perf_counter() - t0
    return int(tr.active.sum()) * scene.n_sub / wall


def closed_loop(cfg, subjects, nthread: int, B: float, K: float
                ) -> tuple[float, float, TrialResult]:
    """(physics steps per second, movements per second, result) of the full closed loop."""
    n_sub = substeps_per_tick(cfg)
    t0 = time.perf_counter()
    result = run_movements(cfg, B, K, subjects, np.random.default_rng(0), record=True,
                           nthread=nthread)
    wall = time.perf_counter() - t0
    steps = int(result.trace.active.sum()) * n_sub
    return steps / wall, len(subjects) / wall, result


def measure(cfg, n: int, nthread: int, gains: tuple[float, float], repeat: int
            ) -> dict[str, float]:
    """Best-of-``repeat`` closed-loop and bare rates of one scene, N and thread count."""
    subjects = sample_subjects(np.random.default_rng(1), n, "healthy")
    best = {"loop": 0.0, "mps": 0.0, "bare": 0.0}
    for _ in range(repeat):
        loop, mps, result = closed_loop(cfg, subjects, nthread, *gains)
        bare = replay_steps_per_second(cfg, subjects, result, nthread)
        best = {"loop": max(best["loop"], loop), "mps": max(best["mps"], mps),
                "bare": max(best["bare"], bare)}
    best["length"] = float(np.mean(result.metrics.t_end))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--nthread", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--gains", type=float, nargs=2, default=None, metavar=("B", "K"),
                    help="default: the benchmark, optim.fixed_B and fixed_K")
    args = ap.parse_args()
    base = load_config()
    gains = tuple(args.gains) if args.gains else (base.optim.fixed_B, base.optim.fixed_K)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} (1, 5, 15 min) on "
          f"{os.cpu_count()} cores; dt = {base.sim.timestep * 1e3:g} ms, controller "
          f"{base.control.rate_hz:g} Hz ({substeps_per_tick(base)} substeps/tick), gains "
          f"B = {gains[0]:g} Nms/rad, K = {gains[1]:g} Nm/rad")
    print(f"{'scene':>10} {'N':>5} {'nthread':>7} {'bare steps/s':>13} {'loop steps/s':>13} "
          f"{'loop/bare':>9} {'movements/s':>12} {'per core':>9} {'length s':>9}")
    rates: dict[tuple[str, int, int], dict[str, float]] = {}
    dt = base.sim.timestep
    variants = {"welded": {"sim.scene": "welded"}, "open": {"sim.scene": "open"}}
    if dt != FORMER_TIMESTEP:
        variants["welded@1ms"] = {"sim.scene": "welded", "sim.timestep": FORMER_TIMESTEP}
    for nthread in args.nthread:
        for n in args.n:
            for name, overrides in variants.items():
                cfg = base.with_overrides(overrides)
                r = rates[name, n, nthread] = measure(cfg, n, nthread, gains, args.repeat)
                print(f"{name:>10} {n:>5} {nthread:>7} {r['bare']:>13.3g} {r['loop']:>13.3g} "
                      f"{r['loop'] / r['bare']:>9.2f} {r['mps']:>12.1f} "
                      f"{r['mps'] / nthread:>9.1f} {r['length']:>9.2f}")
    print("open over welded, same step (and over welded@1ms, the former defaults):")
    for (name, n, nthread), r in rates.items():
        if name == "open":
            w = rates["welded", n, nthread]
            line = (f"  N = {n}, nthread {nthread}: bare x{r['bare'] / w['bare']:.2f}, "
                    f"closed loop x{r['mps'] / w['mps']:.2f}")
            if ("welded@1ms", n, nthread) in rates:
                line += f" (movements/s x{r['mps'] / rates['welded@1ms', n, nthread]['mps']:.2f})"
            print(line)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} (1, 5, 15 min)")


if __name__ == "__main__":
    main()
