"""Movement logs: the formats, and the one record every format is read into.

A movement log is one CSV per movement.
:func:`wristsim.riglogs.reader.read_movement_log` reads every format below into one
:class:`MovementLog` in SI units; :func:`wristsim.riglogs.writer.write_movement_log` writes the
project's format.

Formats read
------------
``wristsim-movement-log 1`` (written by :func:`~wristsim.riglogs.writer.write_movement_log`,
by the hardware-in-the-loop loop and by the simulator's synthetic logs)
    Leading ``# key: value`` lines, the first ``# format: wristsim-movement-log 1``, with at
    least the keys of :data:`REQUIRED_KEYS` (unknown keys are kept); then the header
    ``q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms],t [s],i_cmd [mA],flags`` and one row per
    controller tick. ``i`` is the measured motor current, ``i_cmd`` the commanded one, ``flags``
    an integer bit set; ``dt`` and ``i_cmd`` may be empty or ``nan`` where unknown. A movement
    the rig's supervisor stopped (``stopped_by`` not empty: the stop reason, e.g.
    ``sensor-timeout``) may have ``nan`` in ``q``, ``qvel``, ``tau`` and ``i`` too: not
    measured (the reading that made the stop, e.g. a sensor that did not answer); a log that
    was not stopped must have them finite. :attr:`MovementLog.stopped_by` is the reason.
The rig's game logs (one file per movement, sent back by the controller)
    Header ``q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]``, optionally with an unnamed
    leading index column (the optimization runs' files). ``qvel`` is the drive's velocity
    object converted to the handler (steps of about 0.8976 rad/s), ``i`` the drive's measured
    current, ``dt`` the time since the previous row.
The rig's controller logs
    The same five columns padded with spaces, or only ``q, tau, dt`` (the step logs).

Quirks handled: a first-row ``dt`` above :data:`CLOCK_STAMP_MS` is a wall-clock stamp (ms since
the epoch), not a period, and becomes ``NaN`` in :attr:`MovementLog.period`; the first rows may
arrive in a burst well under a millisecond apart (:attr:`MovementLog.n_burst` counts them;
they stay in the record). A malformed or truncated file raises :class:`LogFormatError` naming
the file and the line.

What a rig log's path says (generation, individual, gains, subject, mode) is
:mod:`wristsim.riglogs.paths`'s.

Rig units of the admittance gains
---------------------------------
The rig's admittance recursion (its controller's public code, Feb 2021, the one the paper's
experiment ran) is ``y_k (2B + K dt) = 2 (tau_ref - tau_k) + y_{k-1} (2B - K dt)``: the torque
term carries no ``dt``, so the gains in the file names act as ``B T`` [Nms/rad] and ``K T``
[Nm/rad] in SI with ``T`` = :data:`RIG_GAIN_PERIOD_S`, the SYNC period of the rig's CANopen
master (10000 us). :mod:`wristsim.riglogs.sysid` confirms this mapping on the logs themselves (the
mapping with the best fit of the logged current).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wristsim.errors import InputError

__all__ = [
    "BURST_FRACTION",
    "CLOCK_STAMP_MS",
    "FORMAT_LINE",
    "HEADER",
    "REQUIRED_KEYS",
    "RIG_GAIN_PERIOD_S",
    "SOURCES",
    "LogFormatError",
    "MovementLog",
]

FloatArray = NDArray[np.float64]

#: SYNC period of the rig's CANopen master (its dcfgen input: 10000 us); the rig's admittance
#: gains act as gain x this period in SI (module docstring).
RIG_GAIN_PERIOD_S: float = 0.01
#: A first-row ``dt`` [ms] above this (about 11.6 days) is a wall-clock stamp, not a period.
CLOCK_STAMP_MS: float = 1.0e9
#: Leading rows closer than this fraction of the median period to their predecessor are the
#: start-up burst.
BURST_FRACTION: float = 0.25
FORMAT_LINE = "format: wristsim-movement-log 1"
HEADER = ("q [rad]", "qvel [rad/s]", "tau [Nm]", "i [mA]", "dt [ms]", "t [s]", "i_cmd [mA]",
          "flags")
#: Metadata keys the project's format must carry (after ``format``).
REQUIRED_KEYS = ("B_y [Nms/rad]", "K_y [Nm/rad]", "rate_hz", "mode", "generation",
                 "individual", "subject", "criterion", "passive", "stopped_by", "source")
#: Values of the project's format's ``source`` key.
SOURCES = ("rig", "emulated-rig", "sim")


class LogFormatError(InputError):
    """A log file is malformed or truncated; the message names the file and the line."""


@dataclass(frozen=True, eq=False)
class MovementLog:
    """One movement in SI units, whatever format it was read from.

    Attributes
    ----------
    t : ndarray
        Time of each row from the first [s] (``t[0] = 0`` for the rig's logs).
    q : ndarray
        Handler angle [rad] (the rig: motor encoder, 2000 counts per motor turn, / 3.5).
    qvel : ndarray or None
        Handler velocity [rad/s] as the controller logged it (the rig: the drive's quantized
        velocity; the step logs have none).
    tau : ndarray
        Interaction torque from the flange sensor [Nm], positive when the human pushes the
        handler towards +q.
    current : ndarray or None
        Measured motor current [A] (none in the step logs).
    current_cmd : ndarray or None
        Commanded motor current [A], if logged.
    period : ndarray
        Time since the previous row [s]; ``NaN`` where the log had a clock stamp instead.
    flags : ndarray of int or None
        Per-row bit set of the project's format.
    metadata : dict
        ``key -> value`` strings (the project's ``# key: value`` lines; for the rig's logs what
        the file name says).
    K_rig, B_rig : float or None
        Admittance gains in rig units, where known (file names).
    K_y, B_y : float or None
        Admittance stiffness [Nm/rad] and damping [Nms/rad] in SI, where known.
    path : str
    fmt : str
        ``"wristsim"``, ``"rig"`` (five columns), ``"rig-indexed"`` (leading index) or
        ``"rig-step"`` (``q, tau, dt``).
    n_burst : int
        Leading rows of the start-up burst (period below a quarter of the median).
    """

    t: FloatArray
    q: FloatArray
    qvel: FloatArray | None
    tau: FloatArray
    current: FloatArray | None
    current_cmd: FloatArray | None
    period: FloatArray
    flags: NDArray[np.int64] | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    K_rig: float | None = None
    B_rig: float | None = None
    K_y: float | None = None
    B_y: float | None = None
    path: str = ""
    fmt: str = "wristsim"
    n_burst: int = 0

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def stopped_by(self) -> str:
        """Why the rig's supervisor stopped the movement (``stopped_by`` of the project's
        format), or ``""``: not stopped, or a format that does not say."""
        return self.metadata.get("stopped_by", "") if self.fmt == "wristsim" else ""

    @property
    def T_total(self) -> float:
        """Duration of the movement [s]: last row's time minus the first's (the paper's
        ``T_total``: the file spans target onset to the end of the second hold)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def tau_rms(self) -> float:
        """RMS of the logged interaction torque over the rows [Nm] (the paper's ``tau_rms``);
        a stopped movement's rows without a measured torque (``NaN``) are left out."""
        tau = self.tau[np.isfinite(self.tau)]
        return float(np.sqrt(np.mean(tau**2))) if tau.size else math.nan
