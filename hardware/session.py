"""A session on the rig: the bus opened once, then one movement after another.

:class:`RigSession` opens the CAN rig (and, on an emulated interface, the emulated rig that
answers it: ``virtual``, in this process on python-can's virtual bus; ``unix``, in a child
process on a bus between the two, :mod:`hardware.emulator.process`), runs movements
(:func:`hardware.loop.run_movement`), writes each one's CSV
(:func:`wristsim.riglogs.writer.write_movement_log`: the format the project's log reader
reads) and measures how many periods a stop took on the bus. The rig evaluator
(:mod:`hardware.evaluator`) and ``wristsim rig optimize`` (:mod:`hardware.optimize`) run
their movements through it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hardware.emulator.faults import Fault
from hardware.interfaces import UNIX, is_emulated
from hardware.loop import GateVerdict, MovementResult, gate, run_movement
from hardware.rig import FLAGS, CanRig
from wristsim.config import Config
from wristsim.noise import SeedLike
from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.writer import write_movement_log
from wristsim.sim.subjects import Subjects

__all__ = ["MovementRun", "RigSession", "stop_latency_periods"]


def _meta_text(v: object) -> str:
    """A metadata value as the log's ``# key: value`` text (true/false, empty for None)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return "" if v is None else str(v)


def stop_latency_periods(commands: Sequence[tuple[int, int, int]], onset_tick: int
                         ) -> int | None:
    """Periods from a fault's onset tick to a zero current set value on the bus.

    ``commands`` are the ``(tick, mA, controlword)`` RPDO 1 frames in bus order. The stop is
    the first zero-current frame after which no non-zero current follows; sent during tick
    ``z``, it is on the bus before the SYNC of tick ``z + 1``: ``z - onset + 1`` periods.
    None if no such frame.
    """
    z = None
    for tick, ma, _ in commands:
        if ma != 0:
            z = None
        elif z is None and tick >= onset_tick:
            z = tick
    return None if z is None else z - onset_tick + 1


@dataclass
class MovementRun:
    """A movement's result with what the session adds: its log and the stop latency."""

    result: MovementResult
    log: Path
    stop_latency_periods: int | None
    verdict: GateVerdict

    @property
    def margin(self) -> float:
        """The gains' passivity margin under the run's criterion."""
        return self.verdict.margin


class RigSession:
    """The rig opened once for several movements (see the module notes).

    Parameters
    ----------
    cfg : Config
    faults : sequence of Fault
        Injected by the emulated rig (:data:`hardware.interfaces.EMULATED_INTERFACES`).
    realtime : bool
        Pace the loop to ``control.rate_hz`` (always on a real rig); False lets the emulated
        rig run as fast as it can (every tick still waits for all of its replies).
    rt_priority : int, optional
        Run each movement's loop under ``SCHED_FIFO`` at this priority, memory locked, when
        the process may (:class:`hardware.realtime.RealtimeScheduling`; what it got goes into
        the log's ``scheduling``); on ``unix`` the emulated rig's process too. None: normal
        scheduling.
    """

    def __init__(self, cfg: Config, faults: Sequence[Fault] = (), realtime: bool = True, *,
                 rt_priority: int | None = None) -> None:
        self.cfg, self.realtime, self.rt_priority = cfg, realtime, rt_priority
        self.emulated = is_emulated(cfg)
        if faults and not self.emulated:
            raise ValueError("--fault is injected by the emulated rig: use --interface virtual "
                             f"or {UNIX}")
        if not self.emulated and not realtime:
            raise ValueError("a real rig always runs paced to real time")
        self.bench = None
        bus = None
        if cfg.hardware.interface == UNIX:
            from hardware.emulator.process import EmulatorProcess

            self.bench = EmulatorProcess(cfg, list(faults), rt_priority=rt_priority)
            bus = self.bench.bus
        elif self.emulated:
            from hardware.emulator import EmulatedRig

            self.bench = EmulatedRig(cfg, list(faults))
        self.rig = CanRig(cfg, bus=bus)
        try:
            self.rig.open()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self.rig.close()
        if self.bench is not None:
            self.bench.close()
            self.bench = None

    def __enter__(self) -> RigSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def movement(self, B: float, K: float, log: Path, meta: dict[str, Any], *,
                 subject: Subjects | None = None,
                 rng: np.random.Generator | Sequence[SeedLike] | None = None,
                 criterion: str | None = None, allow_non_passive: bool = False,
                 verdict: GateVerdict | None = None) -> MovementRun:
        """Run one movement and write its CSV to ``log``.

        On the emulated rig ``subject`` and ``rng`` make the simulated movement; on the real
        rig they are ignored. The targets are the game's (``task.target_flexion`` and
        ``task.target_extension``), the same for every subject. The gains pass the gate
        (:func:`hardware.loop.gate`) once, before anything moves; a caller that has its
        verdict already passes it.
        """
        cfg = self.cfg
        if verdict is None:
            verdict = gate(cfg, B, K, criterion, allow_non_passive)
        m = verdict.margin
        marked = {"gate": verdict.note} if verdict.let_through else {}
        start_tick = 0
        if self.bench is not None:
            if subject is None or rng is None:
                raise ValueError("the emulated rig needs the simulated subject and its seed")
            start_tick = self.bench.start_movement(subject, rng, gains=(B, K))
        res = run_movement(cfg, self.rig, B, K, theta0=self.rig.angle_now(),
                           realtime=self.realtime, criterion=criterion,
                           allow_non_passive=allow_non_passive, verdict=verdict,
                           rt_priority=self.rt_priority)
        latency = None
        if self.bench is not None:
            self.rig.angle_now()     # an SDO round trip: the emulator has seen every frame
        if res.stopped_by:
            if self.bench is not None:
                onset = start_tick + (res.stop_tick or 0)
                for kind, tick in self.bench.fault_onsets().items():
                    if kind != "heartbeat-loss" and tick >= start_tick:
                        onset = min(onset, tick)
                cmds = self.bench.recorder.current_commands(cfg.hardware.epos_node_id)
                latency = stop_latency_periods(cmds, onset)
            else:
                # the loop sends the zero current in the tick that saw the fault
                latency = 1
        rows = res.rows
        meta = {"B_y [Nms/rad]": float(B), "K_y [Nm/rad]": float(K),
                "rate_hz": cfg.control.rate_hz, **meta,
                "passive": verdict.passive, **marked, "stopped_by": res.stopped_by,
                "source": "emulated-rig" if self.emulated else "rig",
                "paced": "realtime" if self.realtime else "free-running",
                "margin": m, "stop_latency_periods": latency,
                "jitter_p99 [ms]": 1000.0 * res.timing.jitter_p99,
                "scheduling": res.scheduling.describe(),
                "overruns": res.timing.overruns,
                "flag bits": " ".join(f"{name}={bit}" for name, bit in FLAGS.items())}
        write_movement_log(log, MovementLog(
            t=rows["t"], q=rows["q"], qvel=rows["qvel"], tau=rows["tau"],
            current=rows["current"], current_cmd=rows["current_cmd"], period=rows["dt"],
            flags=np.asarray(rows["flags"], dtype=np.int64),
            metadata={k: _meta_text(v) for k, v in meta.items()}))
        return MovementRun(res, log, latency, verdict)
