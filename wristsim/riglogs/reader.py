"""Reading movement logs: every format of :mod:`wristsim.riglogs.format` into a MovementLog.

:func:`read_movement_log` reads one file, :func:`read_movement_logs` every ``*.csv`` under a
folder. A malformed or truncated file raises :class:`~wristsim.riglogs.format.LogFormatError`
whose message starts with ``path:line:``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wristsim.riglogs.format import (
    BURST_FRACTION,
    CLOCK_STAMP_MS,
    FORMAT_LINE,
    HEADER,
    REQUIRED_KEYS,
    RIG_GAIN_PERIOD_S,
    SOURCES,
    FloatArray,
    LogFormatError,
    MovementLog,
)
from wristsim.riglogs.paths import describe_path, find_logs, step_target

__all__ = ["read_movement_log", "read_movement_logs"]

#: Column names of the rig's logs -> (field, scale to SI).
_RIG_COLUMNS = {
    "q [rad]": ("q", 1.0), "q": ("q", 1.0),
    "qvel [rad/s]": ("qvel", 1.0), "qvel": ("qvel", 1.0),
    "tau [nm]": ("tau", 1.0), "tau": ("tau", 1.0),
    "i [ma]": ("current", 1.0e-3), "i": ("current", 1.0e-3),
    "dt [ms]": ("period", 1.0e-3), "dt": ("period", 1.0e-3),
}


def _err(path: Path, line: int, msg: str) -> LogFormatError:
    return LogFormatError(f"{path}:{line}: {msg}")


def _parse_rows(path: Path, lines: list[str], first_line: int, ncol: int, *,
                empty_ok: frozenset[int] = frozenset()) -> NDArray[np.float64]:
    """Rows of ``ncol`` comma-separated numbers; in the columns ``empty_ok`` an empty field
    or ``nan`` (unknown) reads as ``NaN``, elsewhere every field must be a finite number."""
    if not empty_ok:
        try:  # fast path; on any complaint the row-by-row loop below finds the line
            out = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=float)
            if out.shape == (len(lines), ncol) and np.isfinite(out).all():
                return out
        except ValueError:
            pass
    out = np.empty((len(lines), ncol))
    for r, text in enumerate(lines):
        cells = text.split(",")
        lineno = first_line + r
        if len(cells) != ncol:
            what = "truncated row" if len(cells) < ncol else "too many fields"
            raise _err(path, lineno, f"{what}: {len(cells)} fields, expected {ncol}")
        for c, cell in enumerate(cells):
            cell = cell.strip()
            if not cell and c in empty_ok:
                out[r, c] = np.nan
                continue
            try:
                v = float(cell)
            except ValueError:
                raise _err(path, lineno, f"field {c + 1} is not a number: {cell!r}") from None
            if not math.isfinite(v) and not (math.isnan(v) and c in empty_ok):
                raise _err(path, lineno, f"field {c + 1} is not finite: {cell!r}")
            out[r, c] = v
    return out


def _split_lines(path: Path) -> list[str]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise LogFormatError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogFormatError(f"{path}: is a folder, not a log file") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise _err(path, line, "not UTF-8 text") from None
    # a file cut inside its last row is caught by the row's field count and number checks
    return text.splitlines()


def _burst(period: FloatArray) -> int:
    """Rows after the first that precede the first regular period (start-up burst)."""
    rest = period[1:]
    if rest.size == 0:
        return 0
    regular = np.flatnonzero(rest >= BURST_FRACTION * np.nanmedian(rest))
    return int(regular[0]) if regular.size else int(rest.size)


def _time_from_period(period: FloatArray) -> FloatArray:
    steps = np.where(np.isfinite(period), period, 0.0)
    steps[0] = 0.0
    return np.cumsum(steps)


def _read_wristsim(path: Path, lines: list[str]) -> MovementLog:
    meta: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        key, sep, value = lines[k][1:].strip().partition(":")
        if not sep:
            raise _err(path, k + 1, "metadata line must look like '# key: value'")
        meta[key.strip()] = value.strip()
        k += 1
    missing = [key for key in REQUIRED_KEYS if key not in meta]
    if missing:
        raise _err(path, k + 1, "metadata lacks " + ", ".join(missing))
    if meta["source"] not in SOURCES:
        raise _err(path, k + 1, f"source {meta['source']!r} is not one of {', '.join(SOURCES)}")
    if k >= len(lines):
        raise _err(path, k + 1, "no header row")
    header = tuple(c.strip() for c in lines[k].split(","))
    if header != HEADER:
        raise _err(path, k + 1, f"header must be {','.join(HEADER)}")
    rows = lines[k + 1:]
    if not rows:
        raise _err(path, k + 2, "no data rows")
    # dt and i_cmd may be unknown; in a stopped movement the measured values too (format)
    unknown = {4, 6} | ({0, 1, 2, 3} if meta["stopped_by"] else set())
    a = _parse_rows(path, rows, k + 2, len(HEADER), empty_ok=frozenset(unknown))
    if np.any(a[:, 7] != np.round(a[:, 7])):
        bad = int(np.flatnonzero(a[:, 7] != np.round(a[:, 7]))[0])
        raise _err(path, k + 2 + bad, "flags must be an integer")
    cmd = None if np.all(np.isnan(a[:, 6])) else a[:, 6] * 1e-3

    def num(key: str) -> float | None:
        try:
            return float(meta[key])
        except (KeyError, ValueError):
            return None

    period = a[:, 4] * 1e-3
    return MovementLog(t=a[:, 5].copy(), q=a[:, 0].copy(), qvel=a[:, 1].copy(),
                       tau=a[:, 2].copy(), current=a[:, 3] * 1e-3, current_cmd=cmd,
                       period=period, flags=a[:, 7].astype(np.int64), metadata=meta,
                       K_rig=num("K_rig"), B_rig=num("B_rig"), K_y=num("K_y [Nm/rad]"),
                       B_y=num("B_y [Nms/rad]"), path=str(path), fmt="wristsim",
                       n_burst=_burst(period))


def _read_rig(path: Path, lines: list[str]) -> MovementLog:
    if not lines:
        raise _err(path, 1, "empty file")
    names = [c.strip() for c in lines[0].split(",")]
    indexed = bool(names) and names[0] == ""
    cols: dict[str, tuple[int, float]] = {}
    for j, name in enumerate(names):
        if j == 0 and indexed:
            continue
        key = _RIG_COLUMNS.get(name.lower())
        if key is None:
            raise _err(path, 1, f"unknown column {name!r}; expected q [rad], qvel [rad/s], "
                       "tau [Nm], i [mA], dt [ms] (or q, tau, dt)")
        cols[key[0]] = (j, key[1])
    for need in ("q", "tau", "period"):
        if need not in cols:
            raise _err(path, 1, f"no {need if need != 'period' else 'dt'} column")
    rows = lines[1:]
    while rows and not rows[-1].strip():
        rows.pop()
    if not rows:
        raise _err(path, 2, "no data rows")
    a = _parse_rows(path, rows, 2, len(names))

    def col(name: str) -> FloatArray | None:
        if name not in cols:
            return None
        j, scale = cols[name]
        return a[:, j] * scale

    period = col("period")
    if period[0] * 1e3 > CLOCK_STAMP_MS:
        period[0] = np.nan
    bad = np.flatnonzero(np.isfinite(period[1:]) & (period[1:] < 0)) + 1
    if bad.size:
        raise _err(path, 2 + int(bad[0]), "negative dt")
    info = describe_path(path)
    fmt = "rig-step" if "qvel" not in cols else ("rig-indexed" if indexed else "rig")
    meta = {"subject": info.subject, "mode": info.mode, "session": info.session,
            "kind": info.kind, "source": "rig"}
    if info.generation is not None:
        meta.update(generation=str(info.generation), individual=str(info.individual))
    qd = step_target(path)
    if qd is not None:
        meta["qd [rad]"] = qd
    K, B = info.K_rig, info.B_rig
    return MovementLog(t=_time_from_period(period), q=col("q"), qvel=col("qvel"),
                       tau=col("tau"), current=col("current"), current_cmd=None,
                       period=period, flags=None, metadata=meta, K_rig=K, B_rig=B,
                       K_y=None if K is None else K * RIG_GAIN_PERIOD_S,
                       B_y=None if B is None else B * RIG_GAIN_PERIOD_S, path=str(path),
                       fmt=fmt, n_burst=_burst(period))


def read_movement_log(path: str | Path) -> MovementLog:
    """Read one movement log of any supported format (:mod:`wristsim.riglogs.format`).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    MovementLog

    Raises
    ------
    LogFormatError
        The file is missing, not UTF-8, has an unknown header or column, a row with a wrong
        number of fields (truncated), a field that is not a finite number, or (project
        format) lacks a required metadata key; the message starts with ``path:line:``. A
        stopped movement's ``nan`` where a value was not measured is read as ``NaN``
        (:mod:`wristsim.riglogs.format`).
    """
    path = Path(path)
    lines = _split_lines(path)
    if lines and lines[0].startswith("#"):
        if lines[0][1:].strip() != FORMAT_LINE:
            raise _err(path, 1, f"first comment line must be '# {FORMAT_LINE}'")
        return _read_wristsim(path, lines)
    return _read_rig(path, lines)


def read_movement_logs(root: str | Path, *, skip_bad: bool = False
                       ) -> tuple[list[MovementLog], list[tuple[str, str]]]:
    """Read every log under ``root``.

    Parameters
    ----------
    root : str or Path
    skip_bad : bool
        Read the rest when a file is malformed, and return it in the skipped list; without
        it the first bad file raises.

    Returns
    -------
    logs : list of MovementLog
        In :func:`find_logs` order.
    skipped : list of (relative path, error message)
    """
    logs, skipped = [], []
    root = Path(root)
    for p in find_logs(root):
        try:
            logs.append(read_movement_log(p))
        except LogFormatError as exc:
            if not skip_bad:
                raise
            skipped.append((p.relative_to(root).as_posix(), str(exc)))
    return logs, skipped
