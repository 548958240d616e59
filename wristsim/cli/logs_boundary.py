"""``wristsim logs boundary DIR``: the rig optimizer's boundary ``K_y <= c B_y^2``.

Registered under ``logs`` by :func:`wristsim.cli.logs.register`; the identification is
:mod:`wristsim.riglogs.boundary`'s (eqs. (C1)-(C2)). The logs are read from the folder given
on the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from wristsim.cli.common import UsageError, finite_float
from wristsim.cli.logs_common import LOG_DIR_HELP

__all__ = ["cmd_logs_boundary", "register_logs_boundary"]


def _num(x: float, fmt: str) -> str:
    return "-" if not math.isfinite(x) else format(x, fmt)


def cmd_logs_boundary(args: argparse.Namespace) -> int:
    """``c`` [rad/(Nm s^2)] of ``K_y <= c B_y^2`` from the constrained runs under DIR."""
    from wristsim.riglogs.boundary import identify_client_boundary, read_summary_rows
    from wristsim.riglogs.format import LogFormatError

    if not 0.0 < args.edge_tolerance < 1.0:
        raise UsageError(f"--edge-tolerance {args.edge_tolerance:g}: must be in (0, 1)")
    try:
        rows, skipped = read_summary_rows(args.dir, skip_bad=args.skip_bad)
    except LogFormatError as exc:
        raise UsageError(f"{exc} (use --skip-bad to read the rest)") from None
    for rel, msg in skipped:
        print(f"skipped {rel}: {msg}", file=sys.stderr)
    b = identify_client_boundary(rows, args.edge_tolerance)
    if args.json:
        print(json.dumps(b.as_dict(), indent=1))
        return 0
    print(f"client boundary K_y <= c B_y^2 from {b.n_pairs} distinct constrained gain pairs "
          f"({b.n_movements} movements, copies left out):")
    print(f"  c = {b.c:.5g} rad/(Nm s^2) (largest K_y/B_y^2; rig units {b.c_rig:.5g}), at "
          f"B_y = {b.B_at_c:.4g} Nms/rad, K_y = {b.K_at_c:.4g} Nm/rad")
    print(f"  edge (within {b.edge_tolerance:.0%} of c): {b.n_edge} pairs, median ratio "
          f"{b.edge_median:.5g}, smallest {b.edge_min:.5g}; median over all pairs "
          f"{b.median_ratio:.5g}")
    print(f"  log-log slope of K_y on B_y (OLS): edge {_num(b.edge_slope, '.3f')} +- "
          f"{_num(b.edge_slope_se, '.3f')}, all pairs {_num(b.all_slope, '.3f')} +- "
          f"{_num(b.all_slope_se, '.3f')} (eq. 4's shape: 2)")
    return 0


def register_logs_boundary(logs_sub: argparse._SubParsersAction) -> None:
    """Add ``logs boundary DIR [--json] [--edge-tolerance F] [--skip-bad]``."""
    q = logs_sub.add_parser("boundary", help="the rig optimizer's boundary K <= c B^2, "
                            "identified from the constrained runs' gains")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    q.add_argument("--json", action="store_true", help="print a JSON object")
    q.add_argument("--edge-tolerance", type=finite_float, default=0.05, metavar="F",
                   help="pairs within this fraction of the largest ratio are on the edge")
    q.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
    q.set_defaults(logs_handler=cmd_logs_boundary)
