"""What a rig log's path says: subject, mode, session, generation, individual and gains.

File names carry what the rig's logs do not: ``gNN_iNN_K<K>_B<B>.csv`` (generation, individual,
admittance gains in rig units), ``qd<angle>_K<K>_B<B>.csv`` (a step to ``qd`` rad). The folder
names say the subject and the mode: ``<name>-<dd>-<mmm>-<yyyy>/`` a fixed-gain session,
``.../<name>_const/`` and ``.../<name>_unconst/`` the constrained and unconstrained
optimization runs. Subjects are reported by neutral labels (:func:`subject_label`).
:func:`find_logs` lists the logs under a folder and :func:`file_digest` identifies a file by
its bytes.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from wristsim.riglogs.format import LogFormatError

__all__ = ["MovementInfo", "describe_path", "file_digest", "find_logs", "step_target",
           "subject_label"]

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


def step_target(path: str | Path) -> str | None:
    """The target angle [rad] of a step log's file name ``qd<angle>_...``, as written; else
    None."""
    m = _QD_RE.match(Path(path).stem)
    return m.group(1) if m else None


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
