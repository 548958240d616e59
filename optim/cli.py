"""``wristsim optimize`` and ``wristsim compare``, registered through an entry point.

``wristsim`` does not import ``optim`` (imports point one way); ``optim`` adds its commands
through the ``wristsim.commands`` entry-point group (see ``pyproject.toml``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from optim.algorithm import MODES
from optim.ledger import LEDGER_NAME, Ledger, LedgerError
from optim.repair import NoPassivePoint
from optim.runner import ConfigMismatch, ResumeError
from wristsim.cli import UsageError, add_common_options, check_population, config_from_args
from wristsim.config import Config, ConfigError, parse_set_options
from wristsim.passivity import CRITERIA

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


def _out_dir(path: str, must_exist: bool = False) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {path}: exists and is not a folder")
    if must_exist and not (out / LEDGER_NAME).exists():
        raise UsageError(f"--out {path}: no {LEDGER_NAME} to resume from")
    if not out.exists() and not out.parent.exists():
        raise UsageError(f"--out {path}: parent folder {out.parent} does not exist")
    return out


def cmd_optimize(args: argparse.Namespace) -> int:
    from optim.session import optimize

    try:
        if args.resume is not None:
            out = _out_dir(args.out, must_exist=True)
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
            optimize(out, resume=args.resume, cfg=cfg, generations=args.generations,
                     force=args.force, rrd=args.rrd, serve=args.serve, connect=args.connect,
                     progress=sys.stderr)
            return 0
        cfg = _config(args)
        population = check_population(args.population)
        out = _out_dir(args.out)
        optimize(out, cfg=cfg, population=population, subject_seed=args.subject_seed,
                 rrd=args.rrd, serve=args.serve, connect=args.connect, progress=sys.stderr)
    except (NoPassivePoint, ConfigMismatch, ResumeError, LedgerError, ConfigError) as exc:
        raise UsageError(str(exc)) from None
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from optim.compare import compare

    try:
        cfg = _config(args)
        if args.subjects < 1:
            raise UsageError("--subjects must be >= 1")
        population = check_population(args.population)
        out = _out_dir(args.out)
        compare(cfg, out, n_subjects=args.subjects, population=population,
                subject_seed=args.subject_seed, rrd=args.rrd, progress=sys.stderr)
    except (NoPassivePoint, ConfigMismatch, LedgerError, ConfigError) as exc:
        raise UsageError(str(exc)) from None
    return 0


def _viz_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="PATH", help="Rerun recording (default: DIR/recording.rrd)")
    p.add_argument("--serve", action="store_true",
                   help="serve gRPC and the Rerun web viewer on 127.0.0.1 (URL printed)")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``optimize`` and ``compare`` to the ``wristsim`` command line."""
    p = sub.add_parser("optimize", help="NSGA-II over Z = [B_y, K_y] for one simulated subject")
    add_common_options(p)
    p.add_argument("--mode", choices=MODES, help="default: optim.mode (constrained)")
    p.add_argument("--criterion", choices=CRITERIA, help="default: passivity.criterion")
    p.add_argument("--repair", choices=("resample", "project"), help="default: optim.repair")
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
