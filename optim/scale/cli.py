"""``wristsim sweep``, ``wristsim report`` and ``wristsim methods`` (added by optim.cli.register).

Bad input is refused (``error: ...``, exit status 2) before any folder or file is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from optim.ledger import LEDGER_NAME
from wristsim.cli.common import (
    UsageError,
    add_command,
    config_from_args,
    prepare_out_dir,
)

__all__ = ["register"]

_SPEC_FLAGS = ("subjects", "population", "subject_seed", "seeds", "modes", "criteria",
               "optimizers", "generations", "pop", "group_runs", "traces")


def _csv(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    if not items:
        raise UsageError(f"empty list {text!r}")
    return items


def _spec_from_args(args: argparse.Namespace):
    from optim.scale.spec import SweepSpec

    given = {
        "subjects": args.subjects, "populations": _csv(args.population),
        "subject_seed": args.subject_seed, "seeds": args.seeds, "modes": _csv(args.modes),
        "criteria": _csv(args.criteria), "optimizers": _csv(args.optimizers),
        "generations": args.generations, "pop": args.pop, "group_runs": args.group_runs,
        "traces": args.traces}
    if args.spec:
        return SweepSpec.from_toml(args.spec, **given)
    return SweepSpec(**{k: v for k, v in given.items() if v is not None})


def _executor_args(args: argparse.Namespace) -> dict:
    chosen = [f for f, v in (("--processes", args.processes), ("--workers", args.workers),
                             ("--scheduler", args.scheduler)) if v is not None]
    if len(chosen) > 1:
        raise UsageError(f"choose one of {', '.join(chosen)}")
    if args.processes is not None and args.processes < 0:
        raise UsageError("--processes must be >= 0 (0: in this process)")
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers must be >= 1")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise UsageError(f"--scheduler {args.scheduler}: expected tcp://HOST:PORT")
    return {"processes": args.processes, "workers": args.workers, "scheduler": args.scheduler}


def cmd_sweep(args: argparse.Namespace) -> int:
    from optim.scale.sweep import run_sweep

    ex = _executor_args(args)
    if args.resume:
        given = [f"--{f.replace('_', '-')}" for f in _SPEC_FLAGS
                 if getattr(args, f) is not None]
        if given or args.spec or args.config or args.set:
            raise UsageError("--resume continues the sweep stored in --out; drop "
                             + ", ".join(given + (["--spec"] if args.spec else [])
                                         + (["--config/--set"] if args.config or args.set
                                            else [])))
        if not (Path(args.out) / LEDGER_NAME).is_file():
            raise UsageError(f"--out {args.out}: no {LEDGER_NAME} to resume from")
        out = Path(args.out)
        res = run_sweep(out, resume=True, progress=sys.stderr, **ex)
    else:
        spec = _spec_from_args(args)
        cfg = spec.config(config_from_args(args))
        spec.check(cfg)
        if (Path(args.out) / LEDGER_NAME).exists():
            raise UsageError(f"--out {args.out}: already holds a ledger (use --resume)")
        out = prepare_out_dir(args.out)
        res = run_sweep(out, spec, cfg, progress=sys.stderr, **ex)
    print(res.summary())
    if args.report:
        _report(out, out, args.bootstrap)
    return 0


def _report(src: Path, out: Path, n_boot: int) -> None:
    from optim.scale.report import write_report

    files = write_report(src, out, n_boot=n_boot)
    print((out / "table1_ci.md").read_text())
    print("wrote " + ", ".join(str(p) for p in files.values()))


def cmd_report(args: argparse.Namespace) -> int:

    src = Path(args.dir)
    if not (src / LEDGER_NAME).is_file():
        raise UsageError(f"{args.dir}: no {LEDGER_NAME} (run wristsim sweep --out DIR)")
    out = prepare_out_dir(args.out) if args.out else src
    _report(src, out, args.bootstrap)
    return 0


def cmd_methods(args: argparse.Namespace) -> int:
    from optim.scale.methods import METHODS, check_methods, methods_comparison

    ex = _executor_args(args)
    methods = check_methods(_csv(args.methods) or tuple(METHODS))
    if args.subjects < 1:
        raise UsageError("--subjects must be >= 1")
    if args.budget < 1:
        raise UsageError("--budget must be >= 1 movements")
    if args.grid < 2:
        raise UsageError("--grid must be >= 2 points per axis")
    cfg = config_from_args(args)
    out = prepare_out_dir(args.out)
    res = methods_comparison(cfg, out, methods, n_subjects=args.subjects,
                             budget=args.budget, population=args.population,
                             subject_seed=args.subject_seed, grid=args.grid,
                             criterion=args.criterion, progress=sys.stderr, **ex)
    if args.json:
        print(json.dumps(res.summary, indent=2))
    else:
        print(res.markdown)
        print("\nwrote " + ", ".join(str(p) for p in res.files.values()))
    return 0


def _executor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--processes", type=int, metavar="N",
                   help="local process pool size (default: the machine's cores; 0: in-process)")
    p.add_argument("--workers", type=int, metavar="W",
                   help="start a Dask LocalCluster of W workers on 127.0.0.1")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on an existing Dask cluster")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``sweep``, ``report`` and ``methods`` to the ``wristsim`` command line."""
    from wristsim.config import CRITERIA

    p = add_command(sub, handlers, "sweep", cmd_sweep,
                     help="many subjects x seeds x modes x criteria x optimizers, "
                         "batched on a process pool or Dask")
    p.add_argument("--spec", metavar="FILE", help="TOML file with the sweep's keys (a [sweep] "
                   "table or top-level keys); options given here override it")
    p.add_argument("--subjects", type=int, help="subjects per population (default 4)")
    p.add_argument("--population", help="population(s), comma-separated (default healthy)")
    p.add_argument("--subject-seed", type=int, help="seed of the subject draw (default 1)")
    p.add_argument("--seeds", type=int, help="optimizer seeds per subject (default 1)")
    p.add_argument("--modes", help="comma-separated (default fixed,unconstrained,constrained)")
    p.add_argument("--criteria", help=f"comma-separated of {', '.join(CRITERIA)} "
                   "(default sampled)")
    p.add_argument("--optimizers", help="comma-separated: nsga2, random, optuna-nsga2, "
                   "optuna-tpe, optuna (= both) (default nsga2)")
    p.add_argument("--generations", type=int, help="default 10")
    p.add_argument("--pop", type=int, help="individuals per generation (default 5)")
    p.add_argument("--group-runs", type=int, help="runs per MuJoCo batch (default 16)")
    p.add_argument("--traces", choices=("stages", "all", "none"),
                   help="time series kept in the ledger (default stages: first and last "
                   "generation)")
    p.add_argument("--out", default="out/sweep", metavar="DIR", help="output folder")
    p.add_argument("--resume", action="store_true", help="finish the sweep stored in --out")
    p.add_argument("--report", action="store_true", help="write the report when done")
    p.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples")
    _executor_options(p)

    p = add_command(sub, handlers, "report", cmd_report,
                     help="Table I with 95 %% bootstrap CIs, rates, Figs. 5 and 6 "
                         "of a sweep", common=False)
    p.add_argument("dir", metavar="DIR", help="the sweep's folder")
    p.add_argument("--out", metavar="DIR", help="where to write (default: DIR)")
    p.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples")

    p = add_command(sub, handlers, "methods", cmd_methods,
                     help="NSGA-II, random search and Optuna side by side, "
                         "hypervolume against a dense passive grid")
    p.add_argument("--subjects", type=int, default=4)
    p.add_argument("--budget", type=int, default=50, help="movements per method and subject")
    p.add_argument("--methods", help="comma-separated of nsga2, nsga2-penalty, "
                   "nsga2-unconstrained, random, optuna-nsga2, optuna-tpe, optuna (= both) "
                   "(default: all)")
    p.add_argument("--population", default="healthy")
    p.add_argument("--subject-seed", type=int, default=1)
    p.add_argument("--criterion", choices=CRITERIA, help="the boundary (default "
                   "passivity.criterion)")
    p.add_argument("--grid", type=int, default=16, help="reference grid points per axis")
    p.add_argument("--out", default="out/methods", metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    _executor_options(p)
