"""``wristsim sweep``, ``wristsim report`` and ``wristsim methods`` (added by optim.cli.register).

Bad input is refused (``error: ...``, exit status 2) before any work and before any folder or
file is written: every count within its limit (:mod:`optim.limits`, stated in the help),
seeds ``>= 0``, ``--scheduler``'s form and that a scheduler answers there
(:func:`optim.scale.executors.check_scheduler`), ``report``'s folder a sweep's.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from optim.cli import check_ranges
from optim.ledger import LEDGER_NAME, Ledger
from optim.limits import (
    MAX_BOOTSTRAP,
    METHODS_MAX_BUDGET,
    METHODS_MAX_GRID,
    SWEEP_MAX_SUBJECTS,
)
from wristsim.cli.common import (
    UsageError,
    add_command,
    check_population,
    config_from_args,
    prepare_out_dir,
    seed_int,
)

if TYPE_CHECKING:
    from optim.scale.executors import Executor

__all__ = ["METHOD_NAMES", "RANGES", "register"]

#: ``wristsim methods``' method names, in order (:data:`optim.scale.methods.METHODS`, which
#: a test holds equal to this; not imported here: registering the command stays cheap).
METHOD_NAMES = ("nsga2", "nsga2-penalty", "nsga2-unconstrained", "random", "optuna-nsga2",
                "optuna-tpe", "bo")

#: The integer options' ranges, per command (:func:`optim.cli.check_ranges`).
RANGES: dict[str, dict[str, tuple[int, int | None]]] = {
    "sweep": {"subjects": (1, SWEEP_MAX_SUBJECTS), "seeds": (1, None),
              "generations": (1, None), "pop": (1, None), "group_runs": (1, None),
              "bootstrap": (1, MAX_BOOTSTRAP), "processes": (0, None), "workers": (1, None)},
    "report": {"bootstrap": (1, MAX_BOOTSTRAP)},
    "methods": {"subjects": (1, SWEEP_MAX_SUBJECTS), "budget": (1, METHODS_MAX_BUDGET),
                "grid": (2, METHODS_MAX_GRID), "seeds": (1, None), "repeats": (1, None),
                "long": (0, METHODS_MAX_BUDGET), "processes": (0, None),
                "workers": (1, None)},
}

_SPEC_FLAGS = ("subjects", "population", "subject_seed", "seeds", "modes", "criteria",
               "optimizers", "generations", "pop", "group_runs", "traces")


def _csv(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    if not items:
        raise UsageError(f"empty list {text!r}")
    return items


def _spec_from_args(args: argparse.Namespace, criterion: str):
    """The sweep's spec: the flags over ``--spec`` over the defaults, whose criteria are the
    config's ``passivity.criterion``."""
    from optim.scale.spec import SweepSpec

    given = {
        "subjects": args.subjects, "populations": _csv(args.population),
        "subject_seed": args.subject_seed, "seeds": args.seeds, "modes": _csv(args.modes),
        "criteria": _csv(args.criteria), "optimizers": _csv(args.optimizers),
        "generations": args.generations, "pop": args.pop, "group_runs": args.group_runs,
        "traces": args.traces}
    defaults = {"criteria": (criterion,)}
    if args.spec:
        return SweepSpec.from_toml(args.spec, defaults, **given)
    return SweepSpec(**{**defaults, **{k: v for k, v in given.items() if v is not None}})


def _executor_args(args: argparse.Namespace) -> dict:
    """The executor options, checked (``--scheduler``: its form; whether a scheduler answers
    is :func:`_check_scheduler`'s, once every other argument is checked)."""
    from optim.scale.executors import parse_scheduler

    chosen = [f for f, v in (("--processes", args.processes), ("--workers", args.workers),
                             ("--scheduler", args.scheduler)) if v is not None]
    if len(chosen) > 1:
        raise UsageError(f"choose one of {', '.join(chosen)}")
    if args.scheduler is not None:
        parse_scheduler(args.scheduler)
    return {"processes": args.processes, "workers": args.workers, "scheduler": args.scheduler}


@contextmanager
def _executor(ex: dict) -> Iterator[Executor]:
    """The executor of ``ex``, made once every other argument is checked and before anything
    is written (a scheduler that does not answer within
    :data:`optim.scale.executors.CONNECT_TIMEOUT_S`: one error line, no folder); closed at
    the end, at once (its workers stopped) on an error or Ctrl-C."""
    from optim.scale.executors import make_executor

    executor = make_executor(**ex)
    try:
        yield executor
    except BaseException:
        executor.close(abort=True)
        raise
    executor.close()


def cmd_sweep(args: argparse.Namespace) -> int:
    from optim.scale.sweep import run_sweep

    check_ranges(args, RANGES["sweep"])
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
        _sweep_ledger(out)
        with _executor(ex) as executor:
            res = run_sweep(out, resume=True, executor=executor, progress=sys.stderr)
    else:
        base = config_from_args(args)
        spec = _spec_from_args(args, base.passivity.criterion)
        cfg = spec.config(base)
        spec.check(cfg)
        if (Path(args.out) / LEDGER_NAME).exists():
            raise UsageError(f"--out {args.out}: already holds a ledger (use --resume)")
        with _executor(ex) as executor:
            out = prepare_out_dir(args.out)
            res = run_sweep(out, spec, cfg, executor=executor, progress=sys.stderr)
    print(res.summary())
    if args.report:
        _report(out, out, args.bootstrap)
    return 0


def _report(src: Path, out: Path, n_boot: int) -> None:
    from optim.scale.report import write_report

    files = write_report(src, out, n_boot=n_boot)
    print((out / "table1_ci.md").read_text())
    print("wrote " + ", ".join(str(p) for p in files.values()))


def _sweep_ledger(src: Path) -> None:
    """Refuse a folder whose ledger holds no sweep (``optimize``'s, ``compare``'s), or whose
    ``ledger.sqlite`` is not a wristsim ledger; reads only."""
    if not (src / LEDGER_NAME).is_file():
        raise UsageError(f"{src}: no {LEDGER_NAME} (run wristsim sweep --out DIR)")
    with Ledger(src / LEDGER_NAME, create=False) as ledger:
        if "spec" not in ledger.sweep_meta():
            raise UsageError(f"{src} is not a sweep folder: its ledger holds no sweep (runs "
                             "of wristsim optimize or compare?); wristsim report reads a "
                             "folder written by wristsim sweep (compare folders: wristsim "
                             "table1-ci)")


def cmd_report(args: argparse.Namespace) -> int:
    check_ranges(args, RANGES["report"])
    src = Path(args.dir)
    _sweep_ledger(src)
    out = prepare_out_dir(args.out) if args.out else src
    _report(src, out, args.bootstrap)
    return 0


def cmd_methods(args: argparse.Namespace) -> int:
    from optim.scale.methods import METHODS, check_methods, methods_comparison
    from optim.scale.spec import SweepSpec

    check_ranges(args, RANGES["methods"])
    ex = _executor_args(args)
    methods = check_methods(_csv(args.methods) or tuple(METHODS))
    population = check_population(args.population)
    cfg = config_from_args(args)
    if (Path(args.out) / LEDGER_NAME).exists():
        raise UsageError(f"--out {args.out}: already holds a ledger (choose another --out)")
    # the sweep behind the comparison: its subjects, population and generation count
    SweepSpec(subjects=args.subjects, populations=(population,),
              subject_seed=args.subject_seed)
    cfg.with_overrides({"optim.generations": -(-args.budget // cfg.optim.pop_size)})
    with _executor(ex) as executor:
        out = prepare_out_dir(args.out)
        res = methods_comparison(cfg, out, methods, n_subjects=args.subjects,
                                 budget=args.budget, population=population,
                                 subject_seed=args.subject_seed, grid=args.grid,
                                 criterion=args.criterion, seeds=args.seeds,
                                 repeats=args.repeats, long=args.long, executor=executor,
                                 progress=sys.stderr)
    if args.json:
        print(json.dumps({"summary": res.summary, "paired_tests": res.paired_tests,
                          "reference": res.reference}, indent=2))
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
                   help="run on an existing Dask cluster (it must answer within 5 s)")


def _bootstrap_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bootstrap", type=int, default=2000,
                   help=f"bootstrap resamples, 1 to {MAX_BOOTSTRAP} (default 2000)")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``sweep``, ``report`` and ``methods`` to the ``wristsim`` command line."""
    from wristsim.config import CRITERIA

    p = add_command(sub, handlers, "sweep", cmd_sweep,
                     help="many subjects x seeds x modes x criteria x optimizers, "
                         "batched on a process pool or Dask")
    p.add_argument("--spec", metavar="FILE", help="TOML file with the sweep's keys (a [sweep] "
                   "table or top-level keys); options given here override it")
    p.add_argument("--subjects", type=int,
                   help=f"subjects per population, 1 to {SWEEP_MAX_SUBJECTS} (default 4)")
    p.add_argument("--population", help="population(s), comma-separated (default healthy)")
    p.add_argument("--subject-seed", type=seed_int,
                   help="seed of the subject draw, >= 0 (default 1)")
    p.add_argument("--seeds", type=int, help="optimizer seeds per subject (default 1)")
    p.add_argument("--modes", help="comma-separated (default fixed,unconstrained,constrained)")
    p.add_argument("--criteria", help=f"comma-separated of {', '.join(CRITERIA)} "
                   "(default passivity.criterion, shipped: client)")
    p.add_argument("--optimizers", help="comma-separated: nsga2, random, optuna-nsga2, "
                   "optuna-tpe, optuna (= both) (default nsga2)")
    p.add_argument("--generations", type=int, help="generations per run (default 10)")
    p.add_argument("--pop", type=int, help="individuals per generation (default 5)")
    p.add_argument("--group-runs", type=int, help="runs per MuJoCo batch (default 16)")
    p.add_argument("--traces", choices=("stages", "all", "none"),
                   help="time series kept in the ledger (default stages: first and last "
                   "generation)")
    p.add_argument("--out", default="out/sweep", metavar="DIR",
                   help="output folder (default: out/sweep)")
    p.add_argument("--resume", action="store_true", help="finish the sweep stored in --out")
    p.add_argument("--report", action="store_true", help="write the report when done")
    _bootstrap_option(p)
    _executor_options(p)

    p = add_command(sub, handlers, "report", cmd_report,
                     help="Table I with 95 %% bootstrap CIs, rates, Figs. 5 and 6 "
                         "of a sweep", common=False)
    p.add_argument("dir", metavar="DIR", help="the sweep's folder")
    p.add_argument("--out", metavar="DIR", help="where to write (default: DIR)")
    _bootstrap_option(p)

    p = add_command(sub, handlers, "methods", cmd_methods,
                     help="NSGA-II, random search, Optuna and Bayesian optimization side "
                         "by side, hypervolume against a reference of repeated movements")
    p.add_argument("--subjects", type=int, default=4,
                   help=f"simulated subjects, 1 to {SWEEP_MAX_SUBJECTS} (default 4)")
    p.add_argument("--budget", type=int, default=50,
                   help=f"movements per method and subject, 1 to {METHODS_MAX_BUDGET} "
                   "(default 50)")
    p.add_argument("--methods", help="comma-separated method names: " + ", ".join(
                   METHOD_NAMES) + ", optuna (= optuna-nsga2,optuna-tpe) (default: all)")
    p.add_argument("--population", default="healthy",
                   help="population name (models/populations) (default healthy)")
    p.add_argument("--subject-seed", type=seed_int, default=1,
                   help="seed of the subject draw, >= 0 (default 1)")
    p.add_argument("--criterion", choices=CRITERIA, help="the boundary (default "
                   "passivity.criterion)")
    p.add_argument("--grid", type=int, default=24,
                   help=f"reference grid points per axis, 2 to {METHODS_MAX_GRID} (default 24)")
    p.add_argument("--seeds", type=int, default=1,
                   help="optimizer seeds per subject and method, >= 1 (default 1)")
    p.add_argument("--repeats", type=int, default=5,
                   help="fresh movements per estimate of a gain pair, >= 1 (default 5)")
    p.add_argument("--long", type=int, default=500, metavar="N",
                   help="movements of the long reference run per subject, 0 = none "
                   "(default 500)")
    p.add_argument("--out", default="out/methods", metavar="DIR",
                   help="output folder (default: out/methods)")
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    _executor_options(p)
