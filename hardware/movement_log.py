"""The per-movement CSV of the rig loop (format ``wristsim-movement-log 1``).

Leading ``# key: value`` lines (first ``# format: wristsim-movement-log 1``), then a header
and one row per control tick. The first five columns are the rig's own
(``q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]``: angle, velocity, interaction torque,
measured current, time since the previous row), then ``t [s],i_cmd [mA],flags`` (tick
time, commanded current, :data:`hardware.rig.FLAGS` bits).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["COLUMNS", "FORMAT", "write_movement_log"]

FORMAT = "wristsim-movement-log 1"
COLUMNS = ("q [rad]", "qvel [rad/s]", "tau [Nm]", "i [mA]", "dt [ms]", "t [s]", "i_cmd [mA]",
           "flags")


def _text(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v).replace("\n", " ")


def write_movement_log(path: str | Path, *, t: ArrayLike, q: ArrayLike, qvel: ArrayLike,
                       tau: ArrayLike, current: ArrayLike, current_cmd: ArrayLike,
                       dt: ArrayLike, flags: ArrayLike, meta: Mapping[str, object]) -> Path:
    """Write one movement: SI arrays (t [s], q [rad], qvel [rad/s], tau [Nm], current and
    current_cmd [A], dt [s]), integer flags and the metadata (keys in the order given after
    ``format``; must hold ``B_y [Nms/rad]``, ``K_y [Nm/rad]``, ``rate_hz``, ``mode``,
    ``generation``, ``individual``, ``subject``, ``criterion``, ``passive``, ``stopped_by``,
    ``source``). Written to a temporary file and renamed: never half-written."""
    required = ("B_y [Nms/rad]", "K_y [Nm/rad]", "rate_hz", "mode", "generation", "individual",
                "subject", "criterion", "passive", "stopped_by", "source")
    missing = [k for k in required if k not in meta]
    if missing:
        raise ValueError(f"movement log metadata lacks {missing}")
    cols = [np.asarray(a, dtype=float) for a in (q, qvel, tau)]
    cols += [1000.0 * np.asarray(current, dtype=float), 1000.0 * np.asarray(dt, dtype=float),
             np.asarray(t, dtype=float), 1000.0 * np.asarray(current_cmd, dtype=float)]
    flags = np.asarray(flags, dtype=np.int64)
    n = len(flags)
    if any(len(c) != n for c in cols):
        raise ValueError("movement log columns differ in length")
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with tmp.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"# format: {FORMAT}\n")
        for key, value in meta.items():
            fh.write(f"# {key}: {_text(value)}\n")
        fh.write(",".join(COLUMNS) + "\n")
        for i in range(n):
            fh.write(",".join("nan" if not math.isfinite(c[i]) else repr(float(c[i]))
                              for c in cols) + f",{int(flags[i])}\n")
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
    return path
