"""``wristsim optimize`` and ``wristsim compare``, registered through an entry point.

``wristsim`` does not import ``optim`` (imports point one way); ``optim`` adds its commands
through the ``wristsim.commands`` entry-point group (see ``pyproject.toml``).

Every argument is checked before any work and before anything is written (bad input: one
``error:`` line, exit status 2): counts within their limits (:mod:`optim.limits`), seeds
``>= 0``, the ``--connect`` URL's form, the ledger a ``--resume`` reads (a file that is not
a wristsim ledger is refused untouched). One run at a time writes a folder
(:class:`optim.lock.FolderLock`). ``optimize --serve`` keeps its viewer serving after the run
until Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from optim.ledger import LEDGER_NAME, Ledger
from optim.limits import COMPARE_MAX_SUBJECTS
from wristsim.cli.common import (
    UsageError,
    add_command,
    add_subject_options,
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

__all__ = ["RANGES", "check_ranges", "register"]


def check_ranges(args: argparse.Namespace,
                 ranges: Mapping[str, tuple[int, int | None]]) -> None:
    """Refuse an integer option outside its range ``(lo, hi)`` (``hi`` None: no upper
    limit; an option not given passes), before any work.

    Raises
    ------
    UsageError
        ``--OPTION must be >= lo`` or ``--OPTION must be <= hi (...)``.
    """
    for dest, (lo, hi) in ranges.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        flag = "--" + dest.replace("_", "-")
        if value < lo:
            raise UsageError(f"{flag} must be >= {lo}, got {value}")
        if hi is not None and value > hi:
            raise UsageError(f"{flag} must be <= {hi}, got {value} (the command's limit, "
                             "stated in its --help)")


#: The integer options' ranges, per command (checked by :func:`check_ranges`).
RANGES: dict[str, dict[str, tuple[int, int | None]]] = {
    "optimize": {"resume": (1, None)},
    "compare": {"subjects": (1, COMPARE_MAX_SUBJECTS)},
}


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


def _check_connect(args: argparse.Namespace) -> None:
    from wristsim.viz.server import check_grpc_url

    if args.connect is not None:
        try:
            check_grpc_url(args.connect)
        except ValueError as exc:
            raise UsageError(f"--connect {exc}") from None


def _print_optimize(res: OptimizeResult) -> None:
    from optim.paper.session import pareto_table

    print(f"run {res.run_id} ({res.mode}, criterion {res.criterion}, seed {res.seed}): "
          f"{len(res.rows)} movements in {res.files['ledger']}")
    print(pareto_table(res.rows))
    print(f"wrote {res.files['fig6']}, {res.files['fig5']}, {res.files['rrd']}", flush=True)


def _keep_serving(res: OptimizeResult) -> None:
    """``--serve``: the viewer keeps showing the run until Ctrl-C (or until it exits)."""
    viewer = res.viewer
    if viewer is None:
        return
    print(f"the run is done; the Rerun web viewer keeps serving it at {viewer.url} until you "
          "press Ctrl-C", file=sys.stderr, flush=True)
    try:
        code = viewer.wait()
        print(f"the Rerun web viewer stopped by itself (exit status {code})", file=sys.stderr)
    except KeyboardInterrupt:
        print("the Rerun web viewer stopped (Ctrl-C)", file=sys.stderr)
    finally:
        viewer.stop()


def _resume_config(args: argparse.Namespace, out: Path) -> Config | None:
    """The run's own snapshot with what this command line changes on top (None: none)."""
    from optim.runner import resume_config

    if getattr(args, "population_task", False):
        raise UsageError("--population-task does not apply to --resume: the run keeps the "
                         "task of its snapshot (--set task.KEY=VALUE changes it)")
    changes = {k: v for k, v in _overrides(args).items() if k != "optim.generations"}
    changes.update(parse_set_options(args.set))
    if not (args.config or changes):
        return None
    with Ledger(out / LEDGER_NAME, create=False) as ledger:
        snapshot = ledger.run(args.resume)["config"]
    return resume_config(snapshot, args.config, changes)


def cmd_optimize(args: argparse.Namespace) -> int:
    from optim.paper.session import optimize
    from optim.runner import check_start

    check_ranges(args, RANGES["optimize"])
    _check_connect(args)
    if args.resume is not None:
        out = _ledger_dir(args.out)
        rrd = _rrd(args)
        res = optimize(out, resume=args.resume, cfg=_resume_config(args, out),
                       generations=args.generations, force=args.force, rrd=rrd,
                       serve=args.serve, connect=args.connect, progress=sys.stderr)
    else:
        cfg = _config(args)
        population = check_population(args.population)
        check_start(cfg, cfg.optim.mode, cfg.passivity.criterion)  # before anything is written
        rrd = _rrd(args)
        out = prepare_out_dir(args.out)
        res = optimize(out, cfg=cfg, population=population, subject_seed=args.subject_seed,
                       rrd=rrd, serve=args.serve, connect=args.connect, progress=sys.stderr)
    try:
        _print_optimize(res)
    finally:
        _keep_serving(res)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from optim.paper.compare import compare
    from optim.runner import check_start

    check_ranges(args, RANGES["compare"])
    cfg = _config(args)
    population = check_population(args.population)
    check_start(cfg, "constrained", cfg.passivity.criterion)     # before anything is written
    rrd = _rrd(args)
    out = prepare_out_dir(args.out)
    res = compare(cfg, out, n_subjects=args.subjects, population=population,
                  subject_seed=args.subject_seed, rrd=rrd, progress=sys.stderr)
    print(res.markdown)
    print("\nwrote " + ", ".join(str(p) for p in res.files.values()))
    return 0


def _viz_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rrd", metavar="PATH",
                   help="Rerun recording (default: DIR/run<ID>.rrd, ID the run's id)")
    p.add_argument("--serve", action="store_true",
                   help="serve gRPC and the Rerun web viewer on 127.0.0.1 (URL printed); it "
                   "keeps serving after the run until Ctrl-C")
    p.add_argument("--connect", metavar="URL", help="also stream to a running Rerun viewer, "
                   "e.g. rerun+http://127.0.0.1:9876/proxy")


def cmd_table1_ci(args: argparse.Namespace) -> int:
    """Table I pooled over several ``compare`` output folders, with 95 % CIs."""
    import json

    from optim.paper.pooled import pooled_markdown, pooled_table1

    for d in args.dirs:
        if not (Path(d) / LEDGER_NAME).is_file():
            raise UsageError(f"{d}: no {LEDGER_NAME} (a wristsim compare output folder)")
        Ledger(Path(d) / LEDGER_NAME, create=False).close()   # refuses a foreign database
    rows = pooled_table1(args.dirs)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(pooled_markdown(rows))
    return 0


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``optimize`` and ``compare`` to the ``wristsim`` command line."""
    p = add_command(sub, handlers, "optimize", cmd_optimize,
                    help="NSGA-II over Z = [B_y, K_y] for one simulated subject")
    p.add_argument("--mode", choices=MODES, help="default: optim.mode (constrained)")
    p.add_argument("--criterion", choices=CRITERIA, help="default: passivity.criterion")
    p.add_argument("--repair", choices=REPAIRS, help="default: optim.repair")
    add_subject_options(p)
    p.add_argument("--generations", type=int, help="default: optim.generations (10); with "
                   "--resume: raise the run's generation count")
    p.add_argument("--pop", type=int, help="individuals per generation (optim.pop_size, 5)")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out)")
    p.add_argument("--resume", type=int, metavar="RUN_ID",
                   help="continue run RUN_ID of DIR's ledger")
    p.add_argument("--force", action="store_true",
                   help="resume although the config differs from the run's snapshot")
    _viz_options(p)

    p = add_command(sub, handlers, "compare", cmd_compare,
                    help="the paper's protocol and Table I per simulated subject")
    p.add_argument("--subjects", type=int, default=3,
                   help=f"number of subjects, 1 to {COMPARE_MAX_SUBJECTS} (default 3)")
    add_subject_options(p)
    p.add_argument("--criterion", choices=CRITERIA, help="boundary of the constrained runs")
    p.add_argument("--generations", type=int, help="default: optim.generations (10)")
    p.add_argument("--pop", type=int, help="individuals per generation (optim.pop_size, 5)")
    p.add_argument("--out", default="out/compare", metavar="DIR",
                   help="output folder (default: out/compare)")
    p.add_argument("--rrd", metavar="PATH", help="Rerun recording (default: DIR/recording.rrd)")

    p = add_command(sub, handlers, "table1-ci", cmd_table1_ci,
                    help="Table I pooled over compare folders (seeds), 95 %% CIs", common=False)
    p.add_argument("dirs", nargs="+", metavar="DIR", help="wristsim compare output folders")
    p.add_argument("--json", action="store_true", help="print a JSON array")

