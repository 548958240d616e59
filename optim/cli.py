"""``wristsim optimize`` and ``wristsim compare``, registered through an entry point.

``wristsim`` does not import ``optim`` (imports point one way); ``optim`` adds its commands
through the ``wristsim.commands`` entry-point group (see ``pyproject.toml``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from optim.ledger import LEDGER_NAME, Ledger
from wristsim.cli.common import (
    UsageError,
    add_common_options,
    check_population,
    config_from_args,
    prepare_out_dir,
    prepare_out_file,
)
from wristsim.config import CRITERIA, MODES, REPAIRS, Config, parse_set_options

# The optimizer's modules (pymoo, python-control, MuJoCo, Rerun) are imported inside the
# commands: registering them must not slow down every other command's start.
if TYPE_CHECKING:
    from optim.paper.session import OptimizeResult

__all__ = ["register"]


def _overrides(args: argparse.Namespace) -> dict:
    out = {}
    for flag, key in (("generations", "optim.generations"), ("pop", "optim.pop_size"),
                      ("seed", "optim.seed"), ("mode", "optim.mode"),
                      ("criterion", "passivity.criterion"), ("repair", "optim.repair")):
        v = getattr(args, flag, None)
        if v is not None:
            out[key] = v
    return out


def _config(args: argparse.Namespace) -> Config:
    cfg = config_from_args(args)
    changes = _overrides(args)
    return cfg.with_overrides(changes) if changes else cfg


def _ledger_dir(path: str) -> Path:
    """The folder of an existing ledger (for ``--resume``)."""
    out = Path(path)
    if not (out / LEDGER_NAME).is_file():
        raise UsageError(f"--out {path}: no {LEDGER_NAME} to resume from")
    return out


def _rrd(args: argparse.Namespace) -> Path | None:
    return prepare_out_file(args.rrd, (".rrd",), "--rrd")


def _print_optimize(res: OptimizeResult) -> None:
    from optim.paper.session import pareto_table

    print(f"run {res.run_id} ({res.mode}, criterion {res.criterion}, seed {res.seed}): "
          f"{len(res.rows)} movements in {res.files['ledger']}")
    print(pareto_table(res.rows))
    print(f"wrote {res.files['fig6']}, {res.files['fig5']}, {res.files['rrd']}")


def cmd_optimize(args: argparse.Namespace) -> int:
    from optim.paper.session import optimize
    from optim.repair import check_box_has_passive

    if args.resume is not None:
        out = _ledger_dir(args.out)
        cfg = None
        changes = {k: v for k, v in _overrides(args).items() if k != "optim.generations"}
        changes.update(parse_set_options(args.set))
        if args.config or changes:
            # the run's own snapshot, with what this command line changes on top
            with Ledger(out / LEDGER_NAME) as ledger:
                cfg = Config.from_dict(ledger.run(args.resume)["config"])
            if args.config:
                cfg = cfg.with_file(args.config)
            if changes:
                cfg = cfg.with_overrides(changes)
        res = optimize(out, resume=args.resume, cfg=cfg, generations=args.generations,
                       force=args.force, rrd=_rrd(args), serve=args.serve,
                       connect=args.connect, progress=sys.stderr)
        _print_optimize(res)
        return 0
    cfg = _config(args)
    population = check_population(args.population)
    if cfg.optim.mode == "constrained":
        check_box_has_passive(cfg, cfg.passivity.criterion)
    rrd = _rrd(args)
    out = prepare_out_dir(args.out)
    res = optimize(out, cfg=cfg, population=population, subject_seed=args.subject_seed,
                   rrd=rrd, serve=args.serve, connect=args.connect, progress=sys.stderr)
    _print_optimize(res)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from optim.paper.compare import compare
    from optim.repair import check_box_has_passive

    cfg = _config(args)
    if args.subjects < 1:
        raise UsageError("--subjects must be >= 1")
    population = check_population(args.population)
    check_box_has_passive(cfg, cfg.passivity.criterion)
    rrd = _rrd(args)
    out = prepare_out_dir(args.out)
    res = compare(cfg, out, n_subjects=args.subjects, population=population,
                  subject_seed=args.subject_seed, rrd=rrd, progress=sys.stderr)
    print(res.markdown)
    print("\nwrote " + ", ".join(str(p) for p in res.files.values()))
    return 0


def _viz_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="PATH", help="Rerun recording (default: DIR/recording.rrd)")
    p.add_argument("--serve", action="store_true",
                   help="serve gRPC and the Rerun web viewer on 127.0.0.1 (URL printed)")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer")


def cmd_table1_ci(args: argparse.Namespace) -> int:
    """Table I pooled over several ``compare`` output folders, with 95 % CIs."""
    import json

    from optim.paper.pooled import pooled_table1

    for d in args.dirs:
        if not (Path(d) / LEDGER_NAME).is_file():
            raise UsageError(f"{d}: no {LEDGER_NAME} (a wristsim compare output folder)")
    rows = pooled_table1(args.dirs)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print("| stage | movements | subjects x seeds | tau_rms [Nm] (95 % CI) | T_total [s] (95 % CI) "
          "| non-passive | unstable |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['stage']} | {r['movements']} | {r['units']} | {r['tau_rms_mean']:.3f} +- "
              f"{r['tau_rms_sd']:.3f} ({r['tau_rms_ci'][0]:.3f}-{r['tau_rms_ci'][1]:.3f}) | "
              f"{r['T_total_mean']:.2f} +- {r['T_total_sd']:.2f} ({r['T_total_ci'][0]:.2f}-"
              f"{r['T_total_ci'][1]:.2f}) | {r['non_passive']} | {r['unstable']} |")
    return 0


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``optimize`` and ``compare`` to the ``wristsim`` command line."""
    p = sub.add_parser("optimize", help="NSGA-II over Z = [B_y, K_y] for one simulated subject")
    add_common_options(p)
    p.add_argument("--mode", choices=MODES, help="default: optim.mode (constrained)")
    p.add_argument("--criterion", choices=CRITERIA, help="default: passivity.criterion")
    p.add_argument("--repair", choices=REPAIRS, help="default: optim.repair")
    p.add_argument("--subject-seed", type=int, default=1, help="seed of the subject draw")
    p.add_argument("--population", default="healthy")
    p.add_argument("--generations", type=int, help="default: optim.generations (10)")
    p.add_argument("--pop", type=int, help="individuals per generation (optim.pop_size, 5)")
    p.add_argument("--seed", type=int, help="optimizer and noise seed (optim.seed)")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder")
    p.add_argument("--resume", type=int, metavar="RUN_ID", help="continue a run of DIR")
    p.add_argument("--force", action="store_true",
                   help="resume although the config differs from the run's snapshot")
    _viz_options(p)
    handlers["optimize"] = cmd_optimize

    p = sub.add_parser("compare", help="the paper's protocol and Table I per simulated subject")
    add_common_options(p)
    p.add_argument("--subjects", type=int, default=3, help="number of subjects")
    p.add_argument("--population", default="healthy")
    p.add_argument("--subject-seed", type=int, default=1, help="seed of the subject draw")
    p.add_argument("--seed", type=int, help="optimizer and noise seed (optim.seed)")
    p.add_argument("--criterion", choices=CRITERIA, help="boundary of the constrained runs")
    p.add_argument("--generations", type=int, help="default: optim.generations (10)")
    p.add_argument("--pop", type=int, help="individuals per generation (optim.pop_size, 5)")
    p.add_argument("--out", default="out/compare", metavar="DIR", help="output folder")
    p.add_argument("--rrd", metavar="PATH", help="Rerun recording (default: DIR/recording.rrd)")
    handlers["compare"] = cmd_compare

    p = sub.add_parser("table1-ci", help="Table I pooled over compare folders (seeds), 95 %% CIs")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="wristsim compare output folders")
    p.add_argument("--json", action="store_true", help="print a JSON array")
    handlers["table1-ci"] = cmd_table1_ci

