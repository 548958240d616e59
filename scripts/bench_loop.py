"""The rig loop's timing against the emulated rig, in this process and in another one.

Run: ``python scripts/bench_loop.py [--seconds 2] [--rates 100 500 1000] [--rt-priority N]``.

For each rate, the fixed-rate loop (:func:`hardware.loop.run_movement`, paced to real time)
runs one movement of ``--seconds`` (``task.timeout``; the default subject's movement is longer,
so every run times out) on:

- ``pacing``: a rig that answers at once (no bus): what the sleep and spin of
  :class:`hardware.loop.Pacer` reach on this machine at this load;
- ``in-process``: the CAN stack (:class:`hardware.rig.CanRig`) against the emulated EPOS and
  Net CAN on python-can's virtual bus in this process, with the simulated movement behind
  them (MuJoCo, the human model): the emulators' Python and physics share the loop's
  interpreter and GIL;
- ``out-of-process``: the same emulated rig in a child process on a CAN bus over a
  Unix-domain socket (``--interface unix``, :mod:`hardware.emulator.process`), as the devices
  are on the rig's wire;
- ``out-of-process, at rest``: the same child with no movement behind the devices (they
  answer from rest): the loop, the bus and the devices' protocol without the emulator's
  physics;
- the last two again with the loop's thread and the emulators' process under ``SCHED_FIFO``
  at ``--rt-priority`` and their memory locked (only with ``--rt-priority``, and only when
  the processes may; :mod:`hardware.realtime`).

First, the floor any bus between two processes of this host has: the round trip of one
16-byte datagram over a Unix-domain socket to an echoing child process (p50 / p99 [us]).

Printed per run: period jitter ``|period - T|`` p50 / p99 / max [ms], cycles whose work took
longer than T (overruns), the 99th percentile of the work per cycle [ms] (slot wait excluded),
incomplete cycles (a reply missed ``hardware.reply_deadline``), cycles. The supervisor only
counts what would stop the motor (so that a late reply is measured, not the end of the run).
Then, per loop on the bus, where the cycle's work goes (p50 / p99 [ms]): the bus exchange
(SYNC and request out, the four replies in: the devices' answer time is in it), the
controller, task and supervisor (the rest of ``sense`` and the controller's step), and the
command (RPDO 1 out). Then the emulated drive's physics per period (the simulated movement's
``apply`` and ``sample``, timed in this process): the emulator must finish it between a
period's command and the next SYNC. Last, the CAN bus budget of one cycle (worst-case bit
stuffing) at the rig's 250 kbit/s and at 1 Mbit/s (1 kHz needs 1 Mbit/s: 66 % of it), and the
load average before and after (``os.getloadavg``).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time

import numpy as np

from hardware.busload import CYCLE_FRAMES, bus_load, cycle_bits, frame_bits, max_rate_hz
from hardware.cia402 import OPERATION_ENABLED, STATUSWORD
from hardware.loop import run_movement
from hardware.realtime import RealtimeScheduling, probe
from hardware.rig import FLAGS, RigReading, SimRig
from hardware.session import RigSession
from hardware.supervisor import FLAG_REASONS, Supervisor
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects
from wristsim.sim.task import movement_ticks


class CountingSupervisor(Supervisor):
    """Measurement only: counts what would stop the motor, stops nothing."""

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.counts: dict[str, int] = {}

    def check(self, r, task=None) -> str:
        reason = super().check(r, task)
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


class TimedRig:
    """Measurement only: a rig whose ``read`` and ``command_current`` are timed."""

    def __init__(self, rig, n: int) -> None:
        self.rig = rig
        self.period, self.own_delay_samples = rig.period, rig.own_delay_samples
        self.t_read = np.full(n, np.nan)
        self.t_command = np.full(n, np.nan)

    def __getattr__(self, name: str):
        return getattr(self.rig, name)

    def read(self, k: int, deadline: float) -> RigReading:
        t0 = time.perf_counter()
        r = self.rig.read(k, deadline)
        if k < len(self.t_read):
            self.t_read[k] = time.perf_counter() - t0
        return r

    def command_current(self, k: int, current_a: float) -> float:
        t0 = time.perf_counter()
        out = self.rig.command_current(k, current_a)
        if k < len(self.t_command):
            self.t_command[k] = time.perf_counter() - t0
        return out


#: the flag bits of a cycle the CAN layer did not complete (each would stop a real movement)
_INCOMPLETE = sum(FLAGS[name] for name in FLAG_REASONS)
HEADER = (f"{'loop':<34} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'overruns':>9} "
          f"{'work99 ms':>9} {'incomp':>6} {'cycles':>7}")


def _row(label: str, res) -> str:
    t = res.timing
    incomplete = int(np.count_nonzero(res.rows["flags"] & _INCOMPLETE))
    return (f"{label:<34} {1e3 * t.jitter_p50:7.3f} {1e3 * t.jitter_p99:7.3f} "
            f"{1e3 * t.jitter_max:7.3f} {t.overruns:9d} {1e3 * t.busy_p99:9.3f} "
            f"{incomplete:6d} {t.n:7d}")


def _ms(x: np.ndarray) -> str:
    x = x[np.isfinite(x)]
    return f"{1e3 * np.percentile(x, 50):.3f} / {1e3 * np.percentile(x, 99):.3f}"


def _on_bus(cfg, interface: str, rt_priority: int | None, subject):
    """One movement on the emulated rig over ``interface`` (``subject`` None: the devices at
    rest); the result, the timed rig and what the supervisor would have stopped on."""
    cfg = cfg.with_overrides({"hardware.interface": interface})
    with RigSession(cfg, realtime=True, rt_priority=rt_priority) as session:
        if subject is None:
            session.bench.attach(None)
        else:
            session.bench.start_movement(subject, [(1, 1, 0)])
        n = movement_ticks(cfg) + 1
        timed = TimedRig(session.rig, n)
        sup = CountingSupervisor(cfg)
        res = run_movement(cfg, timed, cfg.optim.fixed_B, cfg.optim.fixed_K,
                           theta0=session.rig.angle_now(), realtime=True,
                           allow_non_passive=True, supervisor=sup, rt_priority=rt_priority)
    return res, timed, sup.counts


_ECHO = ("import os, socket, sys\n"
         "s = socket.socket(fileno=int(sys.argv[1]))\n"
         "while (d := s.recv(16)):\n"
         "    s.send(d)\n")


def _round_trip_us(n: int = 2000, rt_priority: int | None = None) -> np.ndarray:
    """Round trips [us] of a 16-byte datagram to an echoing child over a Unix socket pair."""
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    cmd = [sys.executable, "-c", _ECHO, str(b.fileno())]
    if rt_priority is not None:
        cmd = ["chrt", "-f", str(rt_priority), *cmd]
    child = subprocess.Popen(cmd, pass_fds=(b.fileno(),))
    b.close()
    out = np.empty(n)
    with RealtimeScheduling(rt_priority):
        for i in range(n):
            t0 = time.perf_counter()
            a.send(b"x" * 16)
            a.recv(16)
            out[i] = time.perf_counter() - t0
            time.sleep(0.0005)
    a.close()
    child.wait(10)
    return 1e6 * out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="movement at each rate [s]")
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0, 1000.0])
    ap.add_argument("--rt-priority", type=int, default=None,
                    help="also run out of process under SCHED_FIFO at this priority")
    args = ap.parse_args()
    load0 = os.getloadavg()
    print(f"load average at start: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} "
          f"({os.cpu_count()} CPUs)")
    rt = probe()
    print(f"real-time scheduling this process may use: {rt.describe(possible=True)}")
    for prio in (None, args.rt_priority) if args.rt_priority is not None else (None,):
        rtt = _round_trip_us(rt_priority=prio if rt.sched_fifo else None)
        print(f"Unix-socket round trip to another process{'' if prio is None else ', FIFO'}: "
              f"p50 {np.percentile(rtt, 50):.0f} us, p99 {np.percentile(rtt, 99):.0f} us")
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    profiles = []
    for rate in args.rates:
        cfg = load_config(overrides={"control.rate_hz": rate, "task.timeout": args.seconds,
                                     "hardware.heartbeat_consumer_ms": 500,
                                     "hardware.bitrate": 1_000_000})
        print(f"\n{rate:g} Hz (T = {1e3 * cfg.control.period:g} ms), one movement of "
              f"{args.seconds:g} s each")
        print(HEADER)
        res = run_movement(cfg, StillRig(cfg.control.period), cfg.optim.fixed_B,
                           cfg.optim.fixed_K, theta0=0.0, realtime=True,
                           allow_non_passive=True, supervisor=CountingSupervisor(cfg))
        print(_row("pacing alone (no bus)", res), flush=True)
        runs = [("in-process emulators", "virtual", None, subject),
                ("out-of-process emulators", "unix", None, subject),
                ("out-of-process, at rest", "unix", None, None)]
        if args.rt_priority is not None:
            p = args.rt_priority
            runs += [(f"out-of-process, SCHED_FIFO {p}", "unix", p, subject),
                     (f"out-of-process, at rest, FIFO {p}", "unix", p, None)]
        for label, interface, prio, who in runs:
            res, timed, counts = _on_bus(cfg, interface, prio, who)
            extra = f"  would stop: {counts}" if counts else ""
            if prio is not None:
                extra += f"  [{res.scheduling.describe()}]"
            print(_row(label, res) + extra, flush=True)
            n = res.n_ticks
            busy = res.rows["busy"][:n]
            rest = busy - timed.t_read[:n] - timed.t_command[:n]
            profiles.append((f"{rate:g} Hz, {label}", timed.t_read[:n], rest,
                             timed.t_command[:n]))
    print("\nWhere the cycle's work goes, p50 / p99 [ms]: bus exchange (SYNC out .. four "
          "replies in) | controller, task, supervisor | command (RPDO 1 out)")
    for label, t_read, rest, t_cmd in profiles:
        print(f"   {label:<44} {_ms(t_read):>15} | {_ms(rest):>15} | {_ms(t_cmd):>15}")

    print("\nThe emulated drive's physics per period (SimRig.apply + sample), p50 / p99 [ms]")
    for rate in args.rates:
        cfg = load_config(overrides={"control.rate_hz": rate, "task.timeout": args.seconds})
        sim = SimRig(cfg, subject, [(1, 1, 0)])
        sim.sample(0)
        t = []
        for k in range(sim.n_ticks - 1):
            t0 = time.perf_counter()
            if not sim.apply(k, 0.0):
                break
            sim.sample(k + 1)
            t.append(time.perf_counter() - t0)
        print(f"   {rate:g} Hz: {_ms(np.array(t))}")

    print("\nCAN bus budget of one cycle (worst-case bit stuffing; bits without stuffing)")
    for name, nbytes in CYCLE_FRAMES:
        print(f"   {name:<12} {nbytes} bytes  {frame_bits(nbytes):4d} bits "
              f"({frame_bits(nbytes, False)})")
    print(f"   cycle: {cycle_bits()} bits ({cycle_bits(False)} without stuffing)")
    for bitrate in (250_000, 1_000_000):
        loads = "  ".join(f"{r:g} Hz: {100 * bus_load(r, bitrate):5.1f} %" for r in args.rates)
        print(f"   {bitrate / 1e3:6.0f} kbit/s: {1e6 * cycle_bits() / bitrate:6.1f} us per "
              f"cycle; {loads}; full at {max_rate_hz(bitrate):.0f} Hz")
    load1 = os.getloadavg()
    print(f"\nload average at end: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
