"""Movement logs: one reader for the rig's CSV files and the project's own format, one writer.

A movement log is one CSV per movement. :func:`read_movement_log` reads every format below into
one :class:`MovementLog` in SI units; :func:`write_movement_log` writes the project's format.

Formats read
------------
``wristsim-movement-log 1`` (written by :func:`write_movement_log`, by the hardware-in-the-loop
loop and by the simulator's synthetic logs)
    Leading ``# key: value`` lines, the first ``# format: wristsim-movement-log 1``, with at
    least the keys of :data:`REQUIRED_KEYS` (unknown keys are kept); then the header
    ``q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms],t [s],i_cmd [mA],flags`` and one row per
    controller tick. ``i`` is the measured motor current, ``i_cmd`` the commanded one, ``flags``
    an integer bit set; ``dt`` and ``i_cmd`` may be empty or ``nan`` where unknown.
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

File names carry what the rig's logs do not: ``gNN_iNN_K<K>_B<B>.csv`` (generation, individual,
admittance gains in rig units), ``qd<angle>_K<K>_B<B>.csv`` (a step to ``qd`` rad). The folder
names say the subject and the mode: ``<name>-<dd>-<mmm>-<yyyy>/`` a fixed-gain session,
``.../<name>_const/`` and ``.../<name>_unconst/`` the constrained and unconstrained
optimization runs. Subjects are reported by neutral labels (:func:`subject_label`).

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

import hashlib
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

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
    "LogFormatError",
    "MovementInfo",
    "MovementLog",
    "describe_path",
    "file_digest",
    "find_logs",
    "read_movement_log",
    "read_movement_logs",
    "subject_label",
    "write_movement_log",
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
_SOURCES = ("rig", "emulated-rig", "sim")
#: Column names of the rig's logs -> (field, scale to SI).
_RIG_COLUMNS = {
    "q [rad]": ("q", 1.0), "q": ("q", 1.0),
    "qvel [rad/s]": ("qvel", 1.0), "qvel": ("qvel", 1.0),
    "tau [nm]": ("tau", 1.0), "tau": ("tau", 1.0),
    "i [ma]": ("current", 1.0e-3), "i": ("current", 1.0e-3),
    "dt [ms]": ("period", 1.0e-3), "dt": ("period", 1.0e-3),
}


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
    def T_total(self) -> float:
        """Duration of the movement [s]: last row's time minus the first's (the paper's
        ``T_total``: the file spans target onset to the end of the second hold)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def tau_rms(self) -> float:
        """RMS of the logged interaction torque over the rows [Nm] (the paper's ``tau_rms``)."""
        return float(np.sqrt(np.mean(self.tau**2))) if self.tau.size else math.nan


# --------------------------------------------------------------------------------------------
# path conventions
# --------------------------------------------------------------------------------------------

_GEN_RE = re.compile(r"g(\d+)_i(\d+)")
_K_RE = re.compile(r"K(-?\d+(?:\.\d+)?(?:e-?\d+)?)")
_B_RE = re.compile(r"B(-?\d+(?:\.\d+)?(?:e-?\d+)?)")
_QD_RE = re.compile(r"^qd(-?\d+(?:\.\d+)?)")
_SESSION_RE = re.compile(r"^(?P<name>[^-/]+)-(?P<day>\d{1,2})-(?P<month>[a-z]{3})-(?P<year>\d{4})$")
_RUN_RE = re.compile(r"^(?P<name>.+)_(?P<mode>const|unconst)$")
_MONTHS = {m: i + 1 for i, m in enumerate(
    ("jan", "fev", "mar", "abr", "mai", "jun", "jul", "ago", "set", "out", "nov", "dez"))}
_MONTHS.update({"feb": 2, "apr": 4, "may": 5, "aug": 8, "sep": 9, "oct": 10, "dec": 12})


def subject_label(name: str) -> str:
    """Neutral, stable label of a subject name: ``"S"`` + 4 hex digits of its SHA-256.

    The rig's folder names carry the authors' labels; outputs use these instead. The same
    name always gets the same label, whatever else is in the folder.
    """
    return "S" + hashlib.sha256(name.strip().lower().encode()).hexdigest()[:4]


@dataclass(frozen=True)
class MovementInfo:
    """What a log's path says about it (rig logs), or its metadata (project format).

    Attributes
    ----------
    subject : str
        Neutral subject label, ``""`` if the path names none (controller logs).
    mode : str
        ``"fixed"``, ``"constrained"`` or ``"unconstrained"``.
    session : str
        ``YYYY-MM-DD`` for a fixed-gain session, the run folder's label for an optimization.
    generation, individual : int or None
    K_rig, B_rig : float or None
        Gains in rig units from the file name.
    kind : str
        ``"movement"`` (the game's flexion/extension), ``"step"`` or ``"closed-loop"``
        (the controller's own logs).
    """

    subject: str
    mode: str
    session: str
    generation: int | None
    individual: int | None
    K_rig: float | None
    B_rig: float | None
    kind: str


def _float_or_none(m: re.Match | None) -> float | None:
    return float(m.group(1)) if m else None


def describe_path(path: str | Path) -> MovementInfo:
    """Subject, mode, session, generation, individual and rig gains from a rig log's path."""
    p = Path(path)
    stem = p.stem
    gm = _GEN_RE.search(stem)
    K = _float_or_none(_K_RE.search(stem))
    B = _float_or_none(_B_RE.search(stem))
    subject, mode, session, kind = "", "fixed", "", "movement" if gm else "closed-loop"
    if _QD_RE.match(stem):
        kind = "step" if float(_QD_RE.match(stem).group(1)) != 0.0 else "closed-loop"
    for part in reversed(p.parts[:-1]):
        s = _SESSION_RE.match(part.lower())
        r = _RUN_RE.match(part)
        if s and s["month"] in _MONTHS:
            subject = subject_label(s["name"])
            session = f"{int(s['year']):04d}-{_MONTHS[s['month']]:02d}-{int(s['day']):02d}"
            break
        if r:
            subject = subject_label(r["name"])
            mode = "constrained" if r["mode"] == "const" else "unconstrained"
            session = f"{subject}-{mode}"
            break
    return MovementInfo(subject=subject, mode=mode, session=session,
                        generation=int(gm[1]) if gm else None,
                        individual=int(gm[2]) if gm else None, K_rig=K, B_rig=B, kind=kind)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------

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
    if meta["source"] not in _SOURCES:
        raise _err(path, k + 1, f"source {meta['source']!r} is not one of {', '.join(_SOURCES)}")
    if k >= len(lines):
        raise _err(path, k + 1, "no header row")
    header = tuple(c.strip() for c in lines[k].split(","))
    if header != HEADER:
        raise _err(path, k + 1, f"header must be {','.join(HEADER)}")
    rows = lines[k + 1:]
    if not rows:
        raise _err(path, k + 2, "no data rows")
    a = _parse_rows(path, rows, k + 2, len(HEADER), empty_ok=frozenset({4, 6}))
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
    qd = _QD_RE.match(path.stem)
    if qd:
        meta["qd [rad]"] = qd.group(1)
    K, B = info.K_rig, info.B_rig
    return MovementLog(t=_time_from_period(period), q=col("q"), qvel=col("qvel"),
                       tau=col("tau"), current=col("current"), current_cmd=None,
                       period=period, flags=None, metadata=meta, K_rig=K, B_rig=B,
                       K_y=None if K is None else K * RIG_GAIN_PERIOD_S,
                       B_y=None if B is None else B * RIG_GAIN_PERIOD_S, path=str(path),
                       fmt=fmt, n_burst=_burst(period))


def read_movement_log(path: str | Path) -> MovementLog:
    """Read one movement log of any supported format (module docstring).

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
        format) lacks a required metadata key; the message starts with ``path:line:``.
    """
    path = Path(path)
    lines = _split_lines(path)
    if lines and lines[0].startswith("#"):
        if lines[0][1:].strip() != FORMAT_LINE:
            raise _err(path, 1, f"first comment line must be '# {FORMAT_LINE}'")
        return _read_wristsim(path, lines)
    return _read_rig(path, lines)


def find_logs(root: str | Path) -> list[Path]:
    """Every ``*.csv`` under ``root`` (recursively), sorted by relative path."""
    root = Path(root)
    if not root.is_dir():
        raise LogFormatError(f"{root}: not a folder")
    return sorted(root.rglob("*.csv"), key=lambda p: p.relative_to(root).as_posix())


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (the optimizer client re-saves a surviving individual's
    measurement under its new generation: identical bytes, one real movement)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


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


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return repr(float(x))


def write_movement_log(path: str | Path, log: MovementLog) -> None:
    """Write ``log`` in the project's format (module docstring), atomically.

    ``log.metadata`` must hold every key of :data:`REQUIRED_KEYS` (``format`` is written
    first by this function); other keys are written too. The file appears complete or not
    at all (written beside it, then renamed).

    Raises
    ------
    ValueError
        A required key is missing, a key or value contains a line break, the arrays differ
        in length, or ``log`` lacks the velocity or the measured current.
    """
    path = Path(path)
    meta = {k: v for k, v in log.metadata.items() if k != "format"}
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise ValueError("metadata lacks " + ", ".join(missing))
    if log.qvel is None or log.current is None:
        raise ValueError("the project's format needs qvel and the measured current")
    n = len(log.t)
    arrays = [log.q, log.qvel, log.tau, log.current, log.period]
    if log.current_cmd is not None:
        arrays.append(log.current_cmd)
    if log.flags is not None:
        arrays.append(log.flags)
    if any(len(a) != n for a in arrays):
        raise ValueError("every per-row array must have the length of t")
    lines = [f"# {FORMAT_LINE}"]
    for k, v in meta.items():
        text = f"{k}: {v}"
        if "\n" in text or "\r" in text or ":" in k:
            raise ValueError(f"metadata {k!r}: {v!r} must be one line, its key without ':'")
        lines.append(f"# {text}")
    lines.append(",".join(HEADER))
    cmd = log.current_cmd
    flags = log.flags if log.flags is not None else np.zeros(n, dtype=np.int64)
    for k in range(n):
        lines.append(",".join((
            _fmt(log.q[k]), _fmt(log.qvel[k]), _fmt(log.tau[k]), _fmt(log.current[k] * 1e3),
            _fmt(log.period[k] * 1e3), _fmt(log.t[k]),
            "" if cmd is None else _fmt(cmd[k] * 1e3), str(int(flags[k])))))
    text = "\n".join(lines) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

