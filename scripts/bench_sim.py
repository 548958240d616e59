"""Closed-loop simulator throughput against bare ``mujoco.batch`` stepping, in one run.

Run: ``python scripts/bench_sim.py [--n 1 5 64 256] [--nthread 1]``. For each batch size N
it times (a) :func:`wristsim.sim.movements.run_movements` (controller, sensor model, human model,
task, every tick) on N default-population subjects with passive gains, and (b) bare
``Batch.step`` of the same scene, ``T / sim.timestep`` substeps per call, replaying the
torques (a) recorded at the ticks as held open-loop commands, so that only the closed loop's
Python work is missing (the replayed motion is close to the closed loop's, not identical: the
muscles' impedance, which acts between the ticks in (a), is not in the replay); it prints
physics steps per second of both, their ratio, and movements per second of the closed loop
(wall time including model building).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wristsim.config import load_config
from wristsim.sim.engine import SceneBatch, substeps_per_tick
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects


def replay_steps_per_second(cfg, subjects, result, nthread: int) -> float:
    """Bare stepping of the same movements: the recorded torques written, nothing computed.

    The motion (solver iterations depend on it) is close to the closed loop's; the only
    Python work per tick is one ``ctrl`` write and the ``step`` call.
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


def closed_loop(cfg, subjects, nthread: int, B: float, K: float):
    """(physics steps per second, movements per second, result) of the full closed loop."""
    n_sub = substeps_per_tick(cfg)
    t0 = time.perf_counter()
    result = run_movements(cfg, B, K, subjects, np.random.default_rng(0), record=True,
                           nthread=nthread)
    wall = time.perf_counter() - t0
    steps = int(result.trace.active.sum()) * n_sub
    return steps / wall, len(subjects) / wall, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1, 5, 64, 256])
    ap.add_argument("--nthread", type=int, default=1)
    ap.add_argument("--gains", type=float, nargs=2, default=[0.05, 0.05], metavar=("B", "K"))
    args = ap.parse_args()
    cfg = load_config()
    print(f"scene model, dt = {cfg.sim.timestep * 1e3:g} ms, controller {cfg.control.rate_hz:g} "
          f"Hz ({substeps_per_tick(cfg)} substeps/tick), nthread = {args.nthread}, "
          f"gains B = {args.gains[0]:g} Nms/rad, K = {args.gains[1]:g} Nm/rad")
    print(f"{'N':>5} {'bare steps/s':>14} {'closed-loop steps/s':>20} {'ratio':>7} "
          f"{'movements/s':>12}")
    for n in args.n:
        subjects = sample_subjects(np.random.default_rng(1), n, "healthy")
        loop, mps, result = closed_loop(cfg, subjects, args.nthread, *args.gains)
        bare = replay_steps_per_second(cfg, subjects, result, args.nthread)
        print(f"{n:>5} {bare:>14.4g} {loop:>20.4g} {loop / bare:>7.2f} {mps:>12.3g}")


if __name__ == "__main__":
    main()
