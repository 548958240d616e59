"""What the log commands share: reading a folder of logs, the benchmark window option, number
formatting, progress to stderr, and their help texts."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from wristsim.cli.common import UsageError

__all__ = ["LOG_DIR_HELP", "SKIP_BAD_HELP", "benchmark_window", "num", "read_folder",
           "to_stderr"]

LOG_DIR_HELP = "folder of movement logs (*.csv, read recursively)"
SKIP_BAD_HELP = "skip malformed files, list them on stderr"


def read_folder(path: str, skip_bad: bool) -> tuple[Path, list]:
    """The readable movement logs under ``path`` (``--skip-bad``: malformed files listed on
    stderr and skipped) and the folder itself."""
    from wristsim.riglogs.format import LogFormatError
    from wristsim.riglogs.reader import read_movement_logs

    root = Path(path)
    if not root.is_dir():
        raise UsageError(f"{path}: not a folder")
    try:
        logs, skipped = read_movement_logs(root, skip_bad=skip_bad)
    except LogFormatError as exc:
        raise UsageError(f"{exc} (use --skip-bad to read the rest)") from None
    for rel, msg in skipped:
        print(f"skipped {rel}: {msg}", file=sys.stderr)
    if not logs:
        raise UsageError(f"{path}: no readable *.csv logs")
    return root, logs


def benchmark_window(text: str | None) -> tuple[int, int] | None:
    """``--benchmark-movements FIRST:LAST`` as a pair of movement numbers (None: all)."""
    if text is None:
        return None
    lo, sep, hi = text.partition(":")
    try:
        window = (int(lo), int(hi))
    except ValueError:
        raise UsageError(f"--benchmark-movements {text}: expected FIRST:LAST, e.g. 3:7") from None
    if not sep or window[0] > window[1] or window[0] < 0:
        raise UsageError(f"--benchmark-movements {text}: expected FIRST:LAST with FIRST <= LAST")
    return window


def to_stderr(line: str) -> None:
    """A library's progress line, printed to stderr."""
    print(line, file=sys.stderr)


def num(x: object, fmt: str) -> str:
    """``x`` formatted, ``-`` where it is missing or not finite."""
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)
