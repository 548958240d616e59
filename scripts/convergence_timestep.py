"""The time step and the substeps per controller tick, from a measured convergence study.

Run: ``python scripts/convergence_timestep.py [--n 128] [--steps 0.25 0.5 1 2 2.5 5]``.

The same ``--n`` movements of the default population at gains across the optimizer's box
(:func:`wristsim.sim.paired.box_movements`, seed ``--seed``), and the benchmark gains, on the
defaults' scene at each ``sim.timestep`` of ``--steps`` [ms] (each a whole fraction of the
10 ms controller period: ``T / dt`` substeps per tick), against the finest: per movement the
change of ``tau_rms`` (relative) and of ``T_total`` [s], the unstable verdicts, the MuJoCo
warnings, and the movements per second of each step (one process, nthread 1).

A step is admissible when (a) against the finest, every movement stays within the
scene-equivalence bounds (1 % in ``tau_rms``, 0.02 s in ``T_total``, the same verdicts, no
warning), and (b) the grip, the stiffest element, integrated with its damping explicit (an
actuator's, in the open scene), keeps ``b_g dt / J_g <= 1`` at the populations' bounds
(largest ``b_g``, lightest hand; ``J_g`` the reduced inertia of hand and handler side,
``J_hand J_h' / (J_hand + J_h')``, ``J_h'`` the handler plus the reflected rotor): one
semi-implicit Euler step multiplies the grip's relative velocity by ``1 - b_g dt / J_g``
(eq. S1), which must not reverse it (a damper that overshoots makes the grip ring at the
step's rate). The step map is stable while ``(w_g dt)^2 + 2 b_g dt / J_g < 4`` (S2,
``w_g^2 = k_g / J_g``), printed beside it. The script prints which condition decides
(the first one the next coarser step breaks) and the load average.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from wristsim.config import load_config
from wristsim.sim.engine import substeps_per_tick
from wristsim.sim.movements import run_movements
from wristsim.sim.paired import BoxMovements, box_movements, compare_metrics
from wristsim.sim.populations import load_population

TAU_BOUND, T_BOUND = 0.01, 0.02     # the scene equivalence's bounds: relative, s
POPULATIONS = ("healthy", "impaired")


def grip_numbers(cfg, dt: float) -> tuple[float, float]:
    """The largest ``b_g dt / J_g`` (S1) and ``(w_g dt)^2 + 2 b_g dt / J_g`` (S2) over the
    populations' bounds at time step ``dt`` [s] (module docstring)."""
    j_side = cfg.rig.handler_inertia + cfg.rig.reflected_rotor_inertia
    s1 = s2 = 0.0
    for name in POPULATIONS:
        p = load_population(name).parameters
        j_hand, k_g, b_g = (p["hand_inertia"].lo, p["grip_stiffness"].hi,
                            p["grip_damping"].hi)
        j_g = j_hand * j_side / (j_hand + j_side)
        s1 = max(s1, b_g * dt / j_g)
        s2 = max(s2, k_g / j_g * dt**2 + 2 * b_g * dt / j_g)
    return s1, s2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--steps", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0, 2.5, 5.0])
    args = ap.parse_args()
    cfg = load_config()
    mv = box_movements(cfg, args.n, np.random.default_rng(args.seed))
    bench = BoxMovements(mv.subjects, np.full(args.n, cfg.optim.fixed_B),
                         np.full(args.n, cfg.optim.fixed_K), mv.seeds)
    both = BoxMovements(mv.subjects.take(np.tile(np.arange(args.n), 2)),
                        np.concatenate([mv.B, bench.B]), np.concatenate([mv.K, bench.K]),
                        [(*s, g) for g in range(2) for s in mv.seeds])
    steps = sorted(args.steps)
    print(f"scene {cfg.sim.scene}, controller {cfg.control.rate_hz:g} Hz; {2 * args.n} "
          f"movements: {args.n} across the box, {args.n} at the benchmark; "
          f"load average {os.getloadavg()[0]:.2f}")
    runs = {}
    for dt_ms in steps:
        c = cfg.with_overrides({"sim.timestep": dt_ms * 1e-3})
        t0 = time.perf_counter()
        r = run_movements(c, both.B, both.K, both.subjects, both.seeds, record=False)
        runs[dt_ms] = (r, len(both.B) / (time.perf_counter() - t0), substeps_per_tick(c))
    ref = runs[steps[0]][0].metrics
    print(f"{'dt [ms]':>8} {'substeps':>8} {'movements/s':>12}  against {steps[0]:g} ms")
    admissible, decided = steps[0], ""
    for dt_ms in steps:
        r, rate, n_sub = runs[dt_ms]
        d = compare_metrics(r.metrics, ref)
        warn = int(r.mujoco_warnings.sum())
        s1, s2 = grip_numbers(cfg, dt_ms * 1e-3)
        print(f"{dt_ms:>8g} {n_sub:>8d} {rate:>12.1f}  {d.line()}; MuJoCo warnings {warn}; "
              f"grip b dt/J {s1:.2f} (S1 <= 1), (w dt)^2 + 2 b dt/J {s2:.2f} (S2 < 4)")
        if dt_ms == steps[0] or decided:
            continue
        broken = [name for name, bad in (
            ("tau_rms 1 %", d.d_tau.max(initial=0.0) > TAU_BOUND),
            ("T_total 0.02 s", d.d_T.max(initial=0.0) > T_BOUND + 1e-9),
            ("unstable verdicts", d.verdict_mismatch > 0 or d.completed_mismatch > 0),
            ("MuJoCo warnings", warn > 0),
            ("the grip's explicit damping (S1)", s1 > 1.0)) if bad]
        if broken:
            decided = ", ".join(broken)
        else:
            admissible = dt_ms
    print(f"coarsest admissible step: {admissible:g} ms "
          f"({round(cfg.control.period / (admissible * 1e-3))} substeps per tick); "
          f"the next coarser breaks: {decided or 'none (the coarsest tried passes)'}; "
          f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
