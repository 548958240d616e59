"""Writing movement logs in the project's format, ``wristsim-movement-log 1``, atomically.

The format is :mod:`wristsim.riglogs.format`'s; every number is written as ``repr(float)``
(round-trips exactly). A log gets the mode every other output of the project gets: ``0666``
less the umask (``0644`` under the usual ``022``), as :func:`open` makes files; the temporary
file it is written to before the rename is made with that mode (not ``tempfile``'s ``0600``).
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import numpy as np

from wristsim.riglogs.format import FORMAT_LINE, HEADER, REQUIRED_KEYS, MovementLog

__all__ = ["write_movement_log"]


def _fmt(x: float) -> str:
    return repr(float(x))


def _new_file_beside(path: Path) -> tuple[int, Path]:
    """A new, empty temporary file beside ``path`` (mode ``0666`` less the umask), open.

    Returns
    -------
    fd : int
        Its descriptor, open for writing.
    tmp : Path
    """
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path}")


def write_movement_log(path: str | Path, log: MovementLog) -> None:
    """Write ``log`` in the project's format (:mod:`wristsim.riglogs.format`), atomically.

    ``log.metadata`` must hold every key of :data:`~wristsim.riglogs.format.REQUIRED_KEYS`
    (``format`` is written first by this function); other keys are written too. The file
    appears complete or not at all (written beside it, then renamed), with mode ``0666`` less
    the umask.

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
    fd, tmp = _new_file_beside(path)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
