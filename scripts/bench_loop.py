"""The rig loop's timing on python-can's virtual bus, and the CAN bus budget of one cycle.

Run: ``python scripts/bench_loop.py [--seconds 2] [--rates 100 500 1000]``.

0. The pacing alone: the same loop on a rig that answers at once (no bus): what the sleep and
   spin of :class:`hardware.loop.Pacer` reach with this interpreter and machine load.
1. The CAN stack alone: the fixed-rate loop (:func:`hardware.loop.run_movement`, paced to
   real time) against the emulated drive and sensor with no physics behind them (they answer
   from fixed values), for ``--seconds`` at each rate. Printed: period jitter ``|period - T|``
   p50 / p99 / max [ms] and as a fraction of T, cycles that overran (work longer than T),
   the 99th percentile of the work per cycle, incomplete cycles (a reply missed the
   ``hardware.reply_deadline``). The supervisor only counts here (nothing moves), so that a
   late reply is measured instead of ending the run.
2. The whole emulated rig at 100 Hz: the same, with the simulated movement (MuJoCo, human
   model, task) stepped by the emulated drive in the same process (supervisor counting).
3. The bus load of one cycle (7 frames, worst-case bit stuffing) at 250 kbit/s (the rig's
   drive configuration) and 1 Mbit/s, and the rate at which the bus is full.

On the virtual bus every frame is a hand-over between Python threads (master, its receive
thread, the emulator's receive thread), so the numbers measure Python scheduling and the
GIL, not a CAN controller; on the rig the emulator's share goes away and the bus adds the
frame times of part 3.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hardware.busload import CYCLE_FRAMES, bus_load, cycle_bits, frame_bits, max_rate_hz
from hardware.cia402 import OPERATION_ENABLED, STATUSWORD
from hardware.emulator import EmulatedRig
from hardware.loop import run_movement
from hardware.rig import FLAGS, CanRig, RigReading, SimRig
from hardware.supervisor import FLAG_REASONS, Supervisor
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects


class CountingSupervisor(Supervisor):
    """Measurement only (no physics behind the devices): counts what would stop the motor."""

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.counts: dict[str, int] = {}

    def check(self, r, task=None) -> str:
        reason = super().check(r, None)
        if reason:
            self.counts[reason] = self.counts.get(reason, 0) + 1
        return ""


class StillRig:
    """Measurement only: a rig that answers at once with the handler at rest (no bus)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.own_delay_samples = 0

    def open(self) -> None: ...
    def close(self) -> None: ...
    def enable(self) -> None: ...
    def safe_stop(self) -> None: ...
    def shut_down(self) -> None: ...

    def angle_now(self) -> float:
        return 0.0

    def read(self, k: int, deadline: float) -> RigReading:
        return RigReading(0.0, 0.0, 0.0, 0.0, STATUSWORD[OPERATION_ENABLED], 0)

    def command_current(self, k: int, current_a: float) -> float:
        return current_a

    def status(self) -> dict:
        return {}


#: the flag bits of a cycle the CAN layer did not complete (each would stop a real movement)
_INCOMPLETE = sum(FLAGS[name] for name in FLAG_REASONS)


def _row(label: str, res, period: float) -> str:
    t = res.timing
    incomplete = int(np.count_nonzero(res.rows["flags"] & _INCOMPLETE))
    return (f"{label:<28} {1e3 * t.jitter_p50:8.3f} {1e3 * t.jitter_p99:8.3f} "
            f"{1e3 * t.jitter_max:8.3f} {t.jitter_p99 / period:8.3f} {t.overruns:9d} "
            f"{1e3 * t.busy_p99:9.3f} {incomplete:6d} {t.n:7d}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="duration at each rate [s]")
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0, 1000.0])
    args = ap.parse_args()
    header = (f"{'loop':<28} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'p99/T':>8} "
              f"{'overruns':>9} {'busy99 ms':>9} {'incomp':>6} {'cycles':>7}")
    print("0. The pacing alone (a rig that answers at once, no bus), paced to real time")
    print(header)
    for rate in args.rates:
        cfg = load_config(overrides={"control.rate_hz": rate, "task.timeout": args.seconds})
        res = run_movement(cfg, StillRig(cfg.control.period), cfg.optim.fixed_B,
                           cfg.optim.fixed_K, theta0=0.0, realtime=True,
                           allow_non_passive=True, supervisor=CountingSupervisor(cfg))
        print(_row(f"{rate:g} Hz", res, cfg.control.period), flush=True)

    print("\n1. CAN stack alone (emulated devices, no physics), paced to real time")
    print(header)
    for rate in args.rates:
        cfg = load_config(overrides={"control.rate_hz": rate, "task.timeout": args.seconds,
                                     "hardware.heartbeat_consumer_ms": 500})
        with EmulatedRig(cfg) as bench:
            bench.attach(None)
            rig = CanRig(cfg)
            rig.open()
            sup = CountingSupervisor(cfg)
            try:
                res = run_movement(cfg, rig, cfg.optim.fixed_B, cfg.optim.fixed_K,
                                   theta0=0.0, realtime=True, allow_non_passive=True,
                                   supervisor=sup)
            finally:
                rig.close()
        print(_row(f"{rate:g} Hz", res, cfg.control.period)
              + (f"  would stop: {sup.counts}" if sup.counts else ""), flush=True)

    print("\n2. The whole emulated rig (simulated movement behind the devices), 100 Hz")
    print(header)
    cfg = load_config(overrides={"task.timeout": max(args.seconds, 3.0),
                                 "hardware.heartbeat_consumer_ms": 500})
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    with EmulatedRig(cfg) as bench:
        rig = CanRig(cfg)
        rig.open()
        sup = CountingSupervisor(cfg)
        try:
            bench.attach(SimRig(cfg, subject, [(1,)]))
            t0 = time.perf_counter()
            res = run_movement(cfg, rig, cfg.optim.fixed_B, cfg.optim.fixed_K,
                               theta0=rig.angle_now(), realtime=True, supervisor=sup)
            wall = time.perf_counter() - t0
        finally:
            rig.close()
    print(_row("100 Hz, emulated rig", res, cfg.control.period)
          + (f"  would stop: {sup.counts}" if sup.counts else ""))
    print(f"   {res.n_ticks} ticks in {wall:.2f} s wall "
          f"({res.n_ticks * cfg.control.period / wall:.2f} x real time)")

    print("\n3. CAN bus budget of one cycle (worst-case bit stuffing; bits without stuffing)")
    for name, n in CYCLE_FRAMES:
        print(f"   {name:<12} {n} bytes  {frame_bits(n):4d} bits ({frame_bits(n, False)})")
    print(f"   cycle: {cycle_bits()} bits ({cycle_bits(False)} without stuffing)")
    for bitrate in (250_000, 1_000_000):
        loads = "  ".join(f"{r:g} Hz: {100 * bus_load(r, bitrate):5.1f} %" for r in args.rates)
        print(f"   {bitrate / 1e3:6.0f} kbit/s: {1e6 * cycle_bits() / bitrate:6.1f} us per "
              f"cycle; {loads}; full at {max_rate_hz(bitrate):.0f} Hz")


if __name__ == "__main__":
    main()
