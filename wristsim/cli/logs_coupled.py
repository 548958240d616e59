"""``wristsim logs coupled DIR``: the ``coupled`` criterion on every logged gain pair.

Registered under ``logs`` by :func:`wristsim.cli.logs.register`; the verdict is
:mod:`wristsim.coupled`'s (eqs. (K1)-(K4)) for the config's human set, the blow-up rule
:mod:`wristsim.riglogs.coupled_logs`' (eq. (L1)). The logs are read from the folder given on
the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import sys

from wristsim.cli.common import check_out_file, config_from_args, prepare_out_file
from wristsim.cli.logs_common import LOG_DIR_HELP, SKIP_BAD_HELP, read_folder

__all__ = ["cmd_logs_coupled", "register_logs_coupled"]


def cmd_logs_coupled(args: argparse.Namespace) -> int:
    """Verdict, worst human and blow-up per distinct logged movement; false alarms counted."""
    from wristsim.cli.logs_audit import audited_rows, keep_admittance
    from wristsim.riglogs.coupled_logs import GROWTH_RATIO, coupled_on_logs

    cfg = config_from_args(args)
    figure = check_out_file(args.figure, (".png",), "--figure")
    root, logs = read_folder(args.dir, args.skip_bad)
    rows = audited_rows(root, logs)[1]
    keep = keep_admittance([r.controller for r in rows], args.controller)
    pairs = coupled_on_logs(cfg, logs, rows, keep)
    if figure is not None and pairs:
        from wristsim.plots.logged_gains import logged_gains_figure

        prepare_out_file(figure, (".png",), "--figure")
        logged_gains_figure(cfg, [p.B_y for p in pairs], [p.K_y for p in pairs],
                            [p.mode for p in pairs], [p.margin < 0 for p in pairs],
                            [p.blew_up for p in pairs], figure,
                            title=f"{len(pairs)} distinct logged movements; coupled: the "
                                  "sampled loop stable with every human of the set")
    if args.json:
        print(json.dumps([p.as_dict() for p in pairs], indent=1))
        return 0
    by_mode: dict[str, list] = {}
    for p in pairs:
        by_mode.setdefault(p.mode, []).append(p)
    print(f"coupled criterion on {len(pairs)} distinct logged movements (blown up: |qvel| > "
          f"{cfg.task.velocity_limit:g} rad/s or the last 1 s of high-frequency torque "
          f"> {GROWTH_RATIO:g} x the second before)")
    print(f"{'mode':14} {'movements':>9} {'rejected':>8} {'blew up':>7} {'false alarms':>12}")
    for mode, ps in sorted(by_mode.items()):
        print(f"{mode:14} {len(ps):>9} {sum(p.margin < 0 for p in ps):>8} "
              f"{sum(p.blew_up for p in ps):>7} {sum(p.false_alarm for p in ps):>12}")
    for p in pairs:
        if p.margin < 0 or p.blew_up:
            print(f"  {p.path}: B_y {p.B_y:.4g} Nms/rad, K_y {p.K_y:.4g} Nm/rad, margin "
                  f"{p.margin:.4g}{', blew up' if p.blew_up else ''}")
    if figure is not None:
        print(f"wrote {figure}", file=sys.stderr)
    return 0


def register_logs_coupled(logs_sub: argparse._SubParsersAction) -> None:
    """Add ``logs coupled DIR [--json] [--figure FILE.png] [--controller] [--skip-bad]``."""
    from wristsim.cli.common import add_common_options
    from wristsim.cli.logs_audit import add_controller_option

    q = logs_sub.add_parser("coupled", help="the coupled criterion on every logged gain "
                            "pair, with the logs' blow-ups and its false alarms")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    add_common_options(q)
    q.add_argument("--json", action="store_true", help="print a JSON array")
    q.add_argument("--figure", metavar="FILE.png",
                   help="the logged gains on the Z-width plane with the boundaries")
    q.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    add_controller_option(q)
    q.set_defaults(logs_handler=cmd_logs_coupled)
