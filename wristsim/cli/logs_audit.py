"""``wristsim logs audit DIR``: which controller produced each movement's logged current.

Also the ``--controller admittance|all`` filter of ``logs table1``, ``sysid`` and ``predict``
and the ``controller`` column of ``logs summary``. Registered under ``logs`` by
:func:`wristsim.cli.logs.register`; the classification is :mod:`wristsim.riglogs.audit`'s.
The logs are read from the folder given on the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from wristsim.cli.logs_common import LOG_DIR_HELP

__all__ = ["add_controller_option", "admittance_only", "audited_rows", "cmd_logs_audit",
           "keep_admittance", "register_logs_audit"]

#: ``--controller`` choices: the identified admittance only (default), or every movement.
CONTROLLER_CHOICES = ("admittance", "all")


def add_controller_option(p: argparse.ArgumentParser) -> None:
    """The ``--controller admittance|all`` option of a command that uses the movements."""
    p.add_argument("--controller", choices=CONTROLLER_CHOICES, default="admittance",
                   help="only the movements of the identified admittance (default: `logs "
                        "audit`'s admittance and ambiguous; it lists the others), or all")


def audited_rows(root: Path, logs: list) -> tuple[object, list]:
    """The audit of ``logs`` and their summary rows with the ``controller`` column."""
    from wristsim.riglogs.audit import audit_logs
    from wristsim.riglogs.stats import summarize

    audit = audit_logs(logs)
    return audit, summarize(logs, root, audit.controllers)


def keep_admittance(controllers: list, choice: str, what: str = "movements") -> list[bool]:
    """Which movements ``--controller choice`` keeps; prints the left-out line to stderr."""
    from wristsim.riglogs.audit import KEPT, left_out

    if choice == "all":
        return [True] * len(controllers)
    print(left_out(controllers, what), file=sys.stderr)
    return [c in KEPT for c in controllers]


def admittance_only(logs: list, choice: str) -> list:
    """The logs ``--controller choice`` keeps (audited among themselves)."""
    if choice == "all":
        return list(logs)
    from wristsim.riglogs.audit import audit_logs

    keep = keep_admittance(audit_logs(logs).controllers, choice)
    return [lg for lg, k in zip(logs, keep, strict=True) if k]


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def _finite(x):
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _record(row, m) -> dict:
    f = m.fit
    rec = {"path": row.path, "subject": row.subject, "mode": row.mode,
            "generation": row.generation, "individual": row.individual,
            "copy_of": row.copy_of, "controller": m.controller,
            "P_mA_per_rad": m.P_mA_per_rad, "D_mA_per_rad_s": m.D_mA_per_rad_s, "r2": m.r2,
            "r2_admittance": f and f.r2_admittance, "r2_pd": f and f.r2_pd,
            "P_pd_mA_per_rad": f and f.P_pd, "admittance_weight": f and f.weight,
            "admittance_share": f and f.share, "n_rows": f and f.n_rows, "reason": m.reason}
    return {k: _finite(v) for k, v in rec.items()}


def _print_text(audit, recs: list[dict]) -> None:
    ref = audit.reference
    if ref is not None:
        print(f"identified: law {ref.law}, gains {ref.gain_map}, lag {ref.delay_samples} rows, "
              f"P {ref.P_mA:.0f} ± {ref.P_mA_sd:.0f} mA/rad (median ± 1.4826 MAD over "
              f"{ref.n_files} files; admittance within ± {ref.P_tol_mA:.0f})")
    print(f"{'path':58} {'controller':10} {'P':>7} {'r2':>7} {'r2_adm':>7} {'r2_pd':>7} "
          f"{'w':>5} {'share':>6}")
    for r in recs:
        print(f"{r['path']:58} {r['controller'] or '-':10} {_num(r['P_mA_per_rad'], '.0f'):>7} "
              f"{_num(r['r2'], '.4f'):>7} {_num(r['r2_admittance'], '.4f'):>7} "
              f"{_num(r['r2_pd'], '.4f'):>7} {_num(r['admittance_weight'], '.2f'):>5} "
              f"{_num(r['admittance_share'], '.3f'):>6}")


def _class_line(recs: list[dict]) -> str:
    from statistics import median

    counts = Counter(r["controller"] for r in recs)
    parts = []
    for cls, n in counts.most_common():
        r2 = [r["r2"] for r in recs if r["controller"] == cls and r["r2"] is not None]
        parts.append(f"{cls or 'not audited'} {n}"
                     + (f" (median r2 {median(r2):.4f})" if r2 else ""))
    return f"{len(recs)} movements: " + ", ".join(parts)


def cmd_logs_audit(args: argparse.Namespace, read_folder: Callable) -> int:
    """Classify every movement under DIR by the controller that produced its current;
    ``read_folder(dir, skip_bad)`` returns the folder and its logs."""
    from wristsim.riglogs.audit import run_warnings

    root, logs = read_folder(args.dir, args.skip_bad)
    audit, rows = audited_rows(root, logs)
    recs = [_record(r, m) for r, m in zip(rows, audit.movements, strict=True)]
    if args.json:
        print(json.dumps(recs, indent=1))
    else:
        _print_text(audit, recs)
        print(_class_line(recs))
    for line in run_warnings(rows):
        print(line, file=sys.stderr if args.json else sys.stdout)
    return 0


def register_logs_audit(logs_sub: argparse._SubParsersAction, read_folder: Callable) -> None:
    """Add ``logs audit`` under ``logs``; it reads the folder with ``read_folder``."""
    q = logs_sub.add_parser("audit", help="which controller produced each movement's current")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    q.add_argument("--json", action="store_true",
                   help="print a JSON array (warnings go to stderr)")
    q.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
    q.set_defaults(logs_handler=lambda args: cmd_logs_audit(args, read_folder))
