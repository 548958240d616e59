"""``wristsim logs summary|table1``, ``sysid``, ``replay``, ``calibrate`` and ``predict``.

Registered by :func:`register` from :func:`wristsim.cli._parser`. The logs are read from the
folder or file given on the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from wristsim.cli import UsageError

__all__ = ["register"]


def _read_folder(path: str, skip_bad: bool):
    from wristsim.logs import LogFormatError, read_movement_logs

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


def _benchmark_window(text: str | None) -> tuple[int, int] | None:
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


def _num(x, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def cmd_logs_summary(args: argparse.Namespace) -> int:
    """One row per movement log under DIR."""
    from wristsim.logstats import summarize

    root, logs = _read_folder(args.dir, args.skip_bad)
    rows = summarize(logs, root)
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=1))
        return 0
    print(f"{'path':58} {'subject':7} {'mode':13} {'gen':>3} {'ind':>3} {'K_rig':>7} "
          f"{'B_rig':>7} {'tau_rms':>8} {'T_total':>7} {'n':>5}  copy_of")
    for r in rows:
        print(f"{r.path:58} {r.subject or '-':7} {r.mode:13} {_num(r.generation, 'd'):>3} "
              f"{_num(r.individual, 'd'):>3} {_num(r.K_rig, '.2f'):>7} {_num(r.B_rig, '.2f'):>7} "
              f"{_num(r.tau_rms, '.4f'):>8} {_num(r.T_total, '.3f'):>7} {r.n_samples:>5}  "
              f"{r.copy_of or ''}")
    return 0


def cmd_logs_table1(args: argparse.Namespace) -> int:
    """The paper's Table I (and with --out, Figs. 5 and 6) from the logs under DIR."""
    from wristsim.logstats import PAPER_TABLE1, plot_fig5, plot_fig6, summarize, table1

    window = _benchmark_window(args.benchmark_movements)
    out = None
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {args.out}: exists and is not a folder")
        if not out.parent.exists():
            raise UsageError(f"--out {args.out}: parent folder {out.parent} does not exist")
    root, logs = _read_folder(args.dir, args.skip_bad)
    rows = summarize(logs, root)
    table = table1(rows, window)
    if out is not None:
        out.mkdir(exist_ok=True)
        plot_fig5(rows, logs, out / "fig5_torque_profiles.png", window)
        plot_fig6(rows, out / "fig6_generations.png")
        print(f"wrote {out / 'fig5_torque_profiles.png'} and {out / 'fig6_generations.png'}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(table, indent=1))
        return 0
    print(f"{'stage':24} {'n':>3} {'subj':>4}  {'tau_rms [Nm]':>15}  {'T_total [s]':>13}   "
          f"paper: tau_rms, T_total")
    for r in table:
        p = PAPER_TABLE1[r["stage"]]
        print(f"{r['stage']:24} {r['n_movements']:>3} {r['n_subjects']:>4}  "
              f"{_num(r['tau_rms_mean'], '.3f'):>7} ± {_num(r['tau_rms_sd'], '.3f'):<5}  "
              f"{_num(r['T_total_mean'], '.2f'):>5} ± {_num(r['T_total_sd'], '.2f'):<5}   "
              f"{p[0]:.2f} ± {p[1]:.2f}, {p[2]:.2f} ± {p[3]:.2f}")
    return 0


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``logs``, ``sysid``, ``replay``, ``calibrate`` and ``predict`` to the CLI."""
    p = sub.add_parser("logs", help="read rig / hardware-in-the-loop movement logs")
    logs_sub = p.add_subparsers(dest="logs_command", required=True, metavar="SUBCOMMAND")
    q = logs_sub.add_parser("summary", help="one row per movement log under DIR")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--json", action="store_true", help="print a JSON array")
    q.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
    q.set_defaults(logs_handler=cmd_logs_summary)
    q = logs_sub.add_parser("table1", help="the paper's Table I (and Figs. 5, 6) from the logs")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--json", action="store_true", help="print a JSON array")
    q.add_argument("--out", metavar="DIR2", help="also write Fig. 5 and Fig. 6 (PNG) there")
    q.add_argument("--benchmark-movements", metavar="FIRST:LAST",
                   help="only these movement numbers of the benchmark sessions (e.g. 3:7)")
    q.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
    q.set_defaults(logs_handler=cmd_logs_table1)
    handlers["logs"] = lambda args: args.logs_handler(args)
