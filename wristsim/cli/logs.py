"""``wristsim logs summary|table1``, ``sysid``, ``replay``, ``calibrate`` and ``predict``.

Registered by :func:`register` from :func:`wristsim.cli.main._parser`. The logs are read from the
folder or file given on the command line; nothing is copied from them. Each command checks its
options, reads its logs and only then creates its output folders: a bad input writes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys

from wristsim.cli.common import (
    UsageError,
    add_command,
    add_population_task_option,
    check_out_dir,
    check_out_file,
    check_population,
    config_from_args,
    finite_float,
    population_help,
    prepare_out_dir,
    prepare_out_file,
    seed_int,
)
from wristsim.cli.logs_common import (
    LOG_DIR_HELP,
    SKIP_BAD_HELP,
    benchmark_window,
    num,
    read_folder,
    to_stderr,
)
from wristsim.cli.logs_sysid import cmd_sysid

__all__ = ["register"]


def _register_analyses(logs_sub: argparse._SubParsersAction) -> None:
    """``logs audit``, ``logs boundary``, ``logs coupled``, ``logs timefit`` and ``logs
    targets``, each from its own module."""
    from wristsim.cli.logs_audit import register_logs_audit
    from wristsim.cli.logs_boundary import register_logs_boundary
    from wristsim.cli.logs_coupled import register_logs_coupled
    from wristsim.cli.logs_targets import register_logs_targets
    from wristsim.cli.logs_timefit import register_logs_timefit

    register_logs_audit(logs_sub, read_folder)
    register_logs_boundary(logs_sub)
    register_logs_coupled(logs_sub)
    register_logs_timefit(logs_sub)
    register_logs_targets(logs_sub)


def cmd_logs_summary(args: argparse.Namespace) -> int:
    """One row per movement log under DIR."""
    from wristsim.cli.logs_audit import audited_rows

    root, logs = read_folder(args.dir, args.skip_bad)
    rows = audited_rows(root, logs)[1]
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=1))
        return 0
    print(f"{'path':58} {'subject':7} {'mode':13} {'gen':>3} {'ind':>3} {'K_rig':>7} "
          f"{'B_rig':>7} {'tau_rms':>8} {'T_total':>7} {'n':>5} {'controller':10}  copy_of")
    for r in rows:
        print(f"{r.path:58} {r.subject or '-':7} {r.mode:13} {num(r.generation, 'd'):>3} "
              f"{num(r.individual, 'd'):>3} {num(r.K_rig, '.2f'):>7} {num(r.B_rig, '.2f'):>7} "
              f"{num(r.tau_rms, '.4f'):>8} {num(r.T_total, '.3f'):>7} {r.n_samples:>5} "
              f"{r.controller or '-':10}  {r.copy_of or ''}"
              f"{'  stopped by ' + r.stopped_by if r.stopped_by else ''}")
    return 0


def cmd_logs_table1(args: argparse.Namespace) -> int:
    """The paper's Table I (and with --out, Figs. 5 and 6) from the logs under DIR."""
    from wristsim.cli.logs_audit import audited_rows, keep_admittance
    from wristsim.riglogs.audit import KEPT
    from wristsim.riglogs.stats import eligible, plot_fig5, plot_fig6, table1, table1_text

    window = benchmark_window(args.benchmark_movements)
    out = check_out_dir(args.out) if args.out is not None else None
    root, logs = read_folder(args.dir, args.skip_bad)
    rows = audited_rows(root, logs)[1]
    keep_admittance([rows[i].controller for i in eligible(rows, window)], args.controller,
                    "movements eligible for Table I")
    only = None if args.controller == "all" else KEPT
    table = table1(rows, window, only)
    if out is not None:
        prepare_out_dir(out)
    if out is not None:
        plot_fig5(rows, logs, out / "fig5_torque_profiles.png", window, controllers=only)
        plot_fig6([r for r in rows if only is None or r.controller in only],
                  out / "fig6_generations.png")
        print(f"wrote {out / 'fig5_torque_profiles.png'} and {out / 'fig6_generations.png'}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(table, indent=1))
        return 0
    print(table1_text(table))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay one log on the rig model, re-initialized every window."""
    from wristsim.plots.replay import plot_replay
    from wristsim.riglogs.reader import read_movement_log
    from wristsim.riglogs.replay import replay

    cfg = config_from_args(args)
    out = check_out_file(args.out, (".png",))
    if args.window <= 0:
        raise UsageError("--window must be > 0 s")
    log = read_movement_log(args.log)
    if log.current is None:
        raise UsageError(f"{args.log}: has no measured current to replay")
    prepare_out_file(out, (".png",))
    result = replay(cfg, log, args.window, torque_bias=args.torque_bias)
    if out is not None:
        plot_replay(result, out, args.window)
    if args.json:
        print(json.dumps(result.as_dict(), indent=1))
        return 0
    d = result.as_dict()
    print(f"{args.log}: {d['n_windows']} windows of {args.window:g} s, velocity NRMSE "
          f"{d['velocity_nrmse']:.4f} (against the drive's velocity: "
          f"{num(d['velocity_nrmse_drive'], '.4f')}), position RMSE "
          f"{d['position_rmse'] * 1e3:.3f} mrad")
    return 0


def _benchmark(root, logs, window=None):
    """The benchmark movements (Table I's first row) and their subject labels."""
    from wristsim.riglogs.stats import stage_rows, summarize

    rows = summarize(logs, root)
    idx = stage_rows(rows, "No optimization", window)
    if len(idx) < 4 or len({rows[i].subject for i in idx}) < 2:
        raise UsageError("need fixed-gain benchmark movements of at least two subjects "
                         f"(found {len(idx)} movements)")
    return [logs[i] for i in idx], [rows[i].subject for i in idx]


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Calibrate a subject population on the benchmark sessions under DIR."""
    import numpy as np

    from wristsim.riglogs.benchmark_task import TASK_PHASES
    from wristsim.riglogs.calibrate import calibrate, write_population

    cfg = config_from_args(args)
    out = check_out_file(args.out, (".toml",))
    if args.subjects < 2 or (args.movements is not None and args.movements < 2):
        raise UsageError("--subjects and --movements must be >= 2")
    check_population(args.base)
    window = benchmark_window(args.benchmark_movements)
    root, logs = read_folder(args.dir, args.skip_bad)
    bench, who = _benchmark(root, logs, window)
    prepare_out_file(out, (".toml",))
    try:
        result = calibrate(cfg, bench, who, base=args.base, n_subjects=args.subjects,
                           n_movements=args.movements, seed=args.seed,
                           rng=np.random.default_rng(args.seed), progress=to_stderr)
    except ValueError as exc:   # too few benchmark movements per subject for a spread
        raise UsageError(str(exc)) from None
    write_population(out, result, name=out.stem,
                     provenance=f"calibrated on {len(bench)} benchmark movements of "
                                f"{len(set(who))} subjects")
    from wristsim.riglogs.benchmark_task import measure_task

    m = measure_task(bench, who)

    def stats(x):
        ok = x[np.isfinite(x)]   # a hold never settled is not measured
        return ({"median": float(np.median(ok)), "p10": float(np.percentile(ok, 10)),
                 "p90": float(np.percentile(ok, 90)), "n": int(ok.size)} if ok.size
                else {"median": None, "p10": None, "p90": None, "n": 0})

    task = {name: stats(getattr(m, name)) for name in TASK_PHASES}
    simulated = {name: stats(getattr(result.simulated, name)) for name in TASK_PHASES}
    report = {"population": str(out), "passed": result.passed, "iterations": result.iterations,
              "simulated_movements_per_subject": result.movements_per_subject,
              "task_measured": task, "task_simulated": simulated,
              "scales": result.scales, "task_calibrated": result.task,
              "within_subject": result.within.__dict__,
              **result.compare}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for name in ("tau_rms", "T_total"):
            c = result.compare[name]
            print(f"{name}: simulated mean {c['sim_mean']:.4f} vs logged {c['logged_mean']:.4f} "
                  f"(95 % CI {c['logged_ci'][0]:.4f}..{c['logged_ci'][1]:.4f}: "
                  f"{'inside' if c['mean_in_ci'] else 'OUTSIDE'}); sd over movements "
                  f"{c['sim_sd_movements']:.4f} vs {c['logged_sd_movements']:.4f}, over subjects "
                  f"{c['sim_sd_subjects']:.4f} vs {c['logged_sd_subjects']:.4f} (the logged at "
                  f"the {100 * c['logged_sd_subjects_percentile']:.0f}th percentile of the "
                  f"simulated sds of {len(set(who))} subject means)")
        print("the task measured alike, simulated vs logged median [rad, s]: " + ", ".join(
            f"{name} {num(simulated[name]['median'], '.3f')} vs "
            f"{num(task[name]['median'], '.3f')}" for name in TASK_PHASES))
        print("task targets calibrated with: " + ", ".join(
            f"task.{k} = {v:.4f} rad" for k, v in result.task.items()))
        print(f"wrote {out} ({'calibrated' if result.passed else 'NOT within the CIs'})")
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    """Simulated metrics at every logged movement's gains, with scores and a scatter figure."""
    import numpy as np

    from wristsim.cli.logs_audit import audited_rows, keep_admittance
    from wristsim.plots.predict import plot_prediction
    from wristsim.riglogs.predict import predict_gains, prediction_subjects, score
    from wristsim.riglogs.sessions import logged_expected_stiffness, movements_before

    cfg = config_from_args(args)
    fig = check_out_file(args.out, (".png",))
    if args.subjects < 10:
        raise UsageError("--subjects must be >= 10")
    check_population(args.population)
    root, logs = read_folder(args.dir, args.skip_bad)
    rows = [r for r, lg in zip(audited_rows(root, logs)[1], logs, strict=True)
            if r.kind == "movement" and lg.B_y is not None and lg.K_y is not None]
    if not rows:
        raise UsageError(f"{args.dir}: no movement log with logged gains (B_y, K_y) to predict")
    keep = keep_admittance([r.controller for r in rows], args.controller)
    if not any(keep):
        raise UsageError(f"{args.dir}: no movement left to predict (--controller "
                         f"{args.controller})")
    prepare_out_file(fig, (".png",))
    gains = {lg.path: (lg.B_y, lg.K_y) for lg in logs if lg.B_y is not None}
    made = [{**r.as_dict(), "B_y": gains[str(root / r.path)][0],
             "K_y": gains[str(root / r.path)][1]} for r in rows]
    # with adaptation, each movement's expectation from its own session (0 without); with
    # waning attention, the reaction time its session's earlier movements added (0 without);
    # both over every movement made, also those the controller filter leaves out
    slowing = cfg.human.slowing_per_movement
    factors = (prediction_subjects(args.population, args.subjects, args.seed
                                   ).adaptation_rate_factor
               if cfg.human.adaptation_rate > 0 else np.ones(1))
    try:
        if np.any(factors != 1.0):   # each at its own rate
            own = {f: logged_expected_stiffness(cfg, made, rate_factor=f) for f in set(factors)}
            k_exp = [tuple(own[f][i] for f in factors) for i in range(len(made))]
        else:
            k_exp = logged_expected_stiffness(cfg, made)
        delay = ([slowing * m for m in movements_before(made)] if slowing > 0
                 else [0.0] * len(made))
    except ValueError as e:
        raise UsageError(f"{args.dir}: {e}") from None
    rows, rows_si, k_exp, delay = ([x for x, k in zip(seq, keep, strict=True) if k]
                                   for seq in (rows, made, k_exp, delay))
    keys = [(r["B_y"], r["K_y"], k, d) for r, k, d in zip(rows_si, k_exp, delay, strict=True)]
    units = sorted(set(keys))
    pred = predict_gains(cfg, [u[0] for u in units], [u[1] for u in units], args.population,
                         n_subjects=args.subjects, seed=args.seed, progress=to_stderr,
                         expected_stiffness=([u[2] for u in units]
                                             if cfg.human.adaptation_rate > 0 else None),
                         reaction_delay=[u[3] for u in units] if slowing > 0 else None)
    at = {u: i for i, u in enumerate(units)}
    out = []
    for r, key in zip(rows, keys, strict=True):
        i = at[key]
        out.append({**r.as_dict(), "tau_rms_sim": float(pred.tau_rms[i]),
                    "T_total_sim": float(pred.T_total[i]),
                    "unstable_share_sim": float(pred.unstable_share[i])})
    scored = score([r for r in out if r["copy_of"] is None])
    if fig is not None:
        plot_prediction([r for r in out if r["copy_of"] is None], fig)
    if args.json:
        print(json.dumps(out, indent=1))
        print(json.dumps({"scores": scored}), file=sys.stderr)
        return 0
    for s in scored:
        print(f"{s['subject']} {s['mode']:13} n={s['n_movements']:3}: tau_rms rho "
              f"{num(s['tau_rms_spearman'], '.2f')}, median rel. error "
              f"{s['tau_rms_median_rel_error']:.0%}; T_total rho "
              f"{num(s['T_total_spearman'], '.2f')}, median rel. error "
              f"{s['T_total_median_rel_error']:.0%}")
    return 0


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``logs``, ``sysid``, ``replay``, ``calibrate`` and ``predict`` to the CLI."""
    from wristsim.cli.logs_audit import add_controller_option

    p = sub.add_parser("logs", help="read rig / hardware-in-the-loop movement logs")
    logs_sub = p.add_subparsers(dest="logs_command", required=True, metavar="SUBCOMMAND",
                                help="summary or table1; wristsim logs SUBCOMMAND --help "
                                     "shows its options")
    q = logs_sub.add_parser("summary", help="one row per movement log under DIR")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    q.add_argument("--json", action="store_true", help="print a JSON array")
    q.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    q.set_defaults(logs_handler=cmd_logs_summary)
    q = logs_sub.add_parser("table1", help="the paper's Table I (and Figs. 5, 6) from the logs")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    q.add_argument("--json", action="store_true", help="print a JSON array")
    q.add_argument("--out", metavar="DIR2", help="also write Fig. 5 and Fig. 6 (PNG) there")
    q.add_argument("--benchmark-movements", metavar="FIRST:LAST",
                   help="only these movement numbers of the benchmark sessions (e.g. 3:7)")
    q.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    add_controller_option(q)
    q.set_defaults(logs_handler=cmd_logs_table1)
    _register_analyses(logs_sub)
    handlers["logs"] = lambda args: args.logs_handler(args)

    p = add_command(sub, handlers, "sysid", cmd_sysid,
                    help="identify the controller and the plant from movement logs")
    p.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    p.add_argument("--boundary-figure", metavar="FILE.png",
                   help="the sampled passivity boundary of the identified rig within the "
                        "evidence's uncertainty (box from --config)")
    add_controller_option(p)

    p = add_command(sub, handlers, "replay", cmd_replay,
                    help="replay a log on the rig model (logged current and torque)")
    p.add_argument("log", metavar="LOG", help="one movement log (CSV) with a current column")
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--out", metavar="FILE.png", help="figure of logged vs replayed motion")
    p.add_argument("--window", type=finite_float, default=1.0,
                   help="re-initialization window [s], > 0")
    p.add_argument("--torque-bias", type=finite_float, default=0.0,
                   help="sensor bias [Nm] to remove from the logged torque (sysid's torque_bias)")

    p = add_command(sub, handlers, "calibrate", cmd_calibrate,
                    help="calibrate a subject population on benchmark logs")
    p.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP + " with the benchmark sessions")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="population file to write")
    p.add_argument("--base", default="healthy",
                   help=population_help("population whose body parameters are kept "
                                        "(default healthy)"))
    p.add_argument("--subjects", type=int, default=50, help="simulated subjects (>= 2)")
    p.add_argument("--movements", type=int, default=None,
                   help="simulated movements per subject (>= 2; default: as many as a logged "
                        "subject made, the median)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of subjects and noise (integer >= 0)")
    p.add_argument("--benchmark-movements", metavar="FIRST:LAST",
                   help="only these movement numbers of the benchmark sessions")
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)

    p = add_command(sub, handlers, "predict", cmd_predict,
                    help="simulated metrics at each logged movement's gains")
    p.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    p.add_argument("--population", default="paper-2021",
                   help=population_help("population of the simulated subjects "
                                        "(default paper-2021)"))
    add_population_task_option(p)
    p.add_argument("--subjects", type=int, default=10,
                   help="simulated subjects per gain pair (>= 10)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the simulated subjects and their noise (integer >= 0)")
    p.add_argument("--out", metavar="FILE.png", help="scatter figure of predicted vs logged")
    p.add_argument("--json", action="store_true",
                   help="print a JSON array (the per-subject scores go to stderr)")
    add_controller_option(p)
    p.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
