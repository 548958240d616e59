"""The safety supervisor: every tick's reading checked before the command goes out.

Any one of these stops the motor (:meth:`hardware.rig.Rig.safe_stop`: current set value 0
at once, then quick stop and disable voltage) within the tick it is seen, and becomes the
movement's ``stopped_by``; the first listed wins:

==================== ==========================================================================
reason               condition
==================== ==========================================================================
rx-exception         an exception in the CAN receive path
heartbeat-timeout    no drive heartbeat for ``hardware.heartbeat_consumer_ms``
drive-timeout        the cycle's TPDOs not in by ``hardware.reply_deadline`` periods after SYNC
drive-fault          the statusword reports FAULT (or the drive left OPERATION ENABLED)
sensor-timeout       the strain-gauge replies not in by the deadline (missing or late)
sensor-corrupt       a sensor reply of the wrong length
sensor-error         the sensor's status bit 15 (any error)
non-finite           a non-finite angle, velocity, torque or current
absurd-torque        ``|tau| > hardware.torque_limit``
encoder-jump         the angle moved more than ``hardware.encoder_jump`` in one period
range-limit          ``|q| > hardware.range_limit``
velocity-limit       ``|qvel| > hardware.velocity_limit``
current-limit        measured ``|i| > hardware.current_limit``
energy-bound         the passivity observer (:class:`wristsim.sim.task.Task`) below
                     ``-task.energy_bound``
unstable:<reason>    the task ended the movement as unstable (e.g. ``unstable:oscillation``)
operator-abort       Ctrl-C (raised in the loop, see :mod:`hardware.loop`)
==================== ==========================================================================

Reasons from ``rx-exception`` to ``encoder-jump`` and ``operator-abort`` are faults of the
rig, not of the controller (:data:`RIG_FAULTS`): an optimization does not score the
individual on them and runs it again when the run is resumed. The others are the
controller's doing and are scored as unstable movements.
"""

from __future__ import annotations

import math

from hardware.rig import FLAGS, RigReading
from wristsim.config import Config
from wristsim.sim.task import REASONS, Task

__all__ = ["RIG_FAULTS", "STOP_REASONS", "Supervisor"]

STOP_REASONS = ("rx-exception", "heartbeat-timeout", "drive-timeout", "drive-fault",
                "sensor-timeout", "sensor-corrupt", "sensor-error", "non-finite",
                "absurd-torque", "encoder-jump", "range-limit", "velocity-limit",
                "current-limit", "energy-bound", "operator-abort")
RIG_FAULTS = frozenset(STOP_REASONS[:10]) | {"operator-abort"}
_FLAG_REASONS = ("rx-exception", "heartbeat-timeout", "drive-timeout", "drive-fault",
                 "sensor-timeout", "sensor-corrupt", "sensor-error")
_UNSTABLE_CODES = {REASONS.index(r): r for r in ("range_of_motion", "velocity", "oscillation",
                                                  "energy")}


class Supervisor:
    """Checks each tick's reading; :meth:`check` returns the stop reason or ``""``.

    Parameters
    ----------
    cfg : Config
        ``hardware`` limits and ``task.energy_bound``.
    """

    def __init__(self, cfg: Config) -> None:
        self.hw, self.energy_bound = cfg.hardware, cfg.task.energy_bound
        self._q_prev: float | None = None

    def check(self, r: RigReading, task: Task | None = None) -> str:
        """The first stop reason this reading (and the task's state after it) calls for."""
        hw = self.hw
        for name in _FLAG_REASONS:
            if r.flags & FLAGS[name]:
                return name
        if not all(math.isfinite(v) for v in (r.q, r.qvel, r.tau, r.current)):
            return "non-finite"
        if abs(r.tau) > hw.torque_limit:
            return "absurd-torque"
        q_prev, self._q_prev = self._q_prev, r.q
        if q_prev is not None and abs(r.q - q_prev) > hw.encoder_jump:
            return "encoder-jump"
        if abs(r.q) > hw.range_limit:
            return "range-limit"
        if abs(r.qvel) > hw.velocity_limit:
            return "velocity-limit"
        if abs(r.current) > hw.current_limit:
            return "current-limit"
        if task is not None:
            if task.energy[0] < -self.energy_bound:
                return "energy-bound"
            code = int(task.reason_code[0])
            if not task.active[0] and code in _UNSTABLE_CODES:
                return f"unstable:{_UNSTABLE_CODES[code]}"
        return ""
