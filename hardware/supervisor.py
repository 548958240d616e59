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

The reasons come in named groups: :data:`FLAG_REASONS` (the CAN layer's cycle flags, from
``rx-exception`` to ``sensor-error``), :data:`READING_FAULTS` (``non-finite``,
``absurd-torque``, ``encoder-jump``: the reading itself is wrong), :data:`LIMIT_REASONS`
(``range-limit`` to ``energy-bound``) and :data:`OPERATOR_ABORT`. The first two and the
operator's abort are faults of the rig, not of the controller (:data:`RIG_FAULTS`): an
optimization does not score the individual on them and runs it again when the run is
resumed. The limits and the task's ``unstable:<reason>`` are the controller's doing
(:data:`CONTROLLER_STOPS`) and are scored as unstable movements.
"""

from __future__ import annotations

import math

from hardware.rig import FLAGS, RigReading
from wristsim.config import Config
from wristsim.sim.task import REASONS, Task, energy_bound_exceeded

__all__ = ["CONTROLLER_STOPS", "FLAG_REASONS", "LIMIT_REASONS", "OPERATOR_ABORT",
           "READING_FAULTS", "RIG_FAULTS", "STOP_REASONS", "Supervisor"]

#: rig faults the CAN layer reports as cycle flags (:data:`hardware.rig.FLAGS`), in order
FLAG_REASONS = ("rx-exception", "heartbeat-timeout", "drive-timeout", "drive-fault",
                "sensor-timeout", "sensor-corrupt", "sensor-error")
#: rig faults the supervisor finds in the reading itself, in order
READING_FAULTS = ("non-finite", "absurd-torque", "encoder-jump")
#: the controller's doing: the rig's limits and the passivity observer, in order
LIMIT_REASONS = ("range-limit", "velocity-limit", "current-limit", "energy-bound")
#: Ctrl-C during a movement (raised in the loop, :mod:`hardware.loop`)
OPERATOR_ABORT = "operator-abort"
#: every stop reason except ``unstable:<reason>``, the first listed wins
STOP_REASONS = (*FLAG_REASONS, *READING_FAULTS, *LIMIT_REASONS, OPERATOR_ABORT)
#: stops that say nothing about the controller: not scored, run again on resume
RIG_FAULTS = frozenset((*FLAG_REASONS, *READING_FAULTS, OPERATOR_ABORT))
#: stops the controller caused, scored as unstable (and every ``unstable:<reason>``)
CONTROLLER_STOPS = frozenset(LIMIT_REASONS)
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
        self.cfg, self.hw = cfg, cfg.hardware
        self._q_prev: float | None = None

    def check(self, r: RigReading, task: Task | None = None) -> str:
        """The first stop reason this reading (and the task's state after it) calls for."""
        hw = self.hw
        for name in FLAG_REASONS:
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
            if energy_bound_exceeded(self.cfg, task.energy[0]):
                return "energy-bound"
            code = int(task.reason_code[0])
            if not task.active[0] and code in _UNSTABLE_CODES:
                return f"unstable:{_UNSTABLE_CODES[code]}"
        return ""
