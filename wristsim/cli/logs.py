"""``wristsim logs summary|table1``, ``sysid``, ``replay``, ``calibrate`` and ``predict``.

Registered by :func:`register` from :func:`wristsim.cli.main._parser`. The logs are read from the
folder or file given on the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from wristsim.cli.common import (
    UsageError,
    add_command,
    check_population,
    config_from_args,
    prepare_out_dir,
    prepare_out_file,
)

__all__ = ["register"]


def _read_folder(path: str, skip_bad: bool):
    from wristsim.riglogs.format import LogFormatError
    from wristsim.riglogs.reader import read_movement_logs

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


def _to_stderr(line: str) -> None:
    """A library's progress line, printed to stderr."""
    print(line, file=sys.stderr)


def _num(x, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def cmd_logs_summary(args: argparse.Namespace) -> int:
    """One row per movement log under DIR."""
    from wristsim.cli.logs_audit import audited_rows

    root, logs = _read_folder(args.dir, args.skip_bad)
    rows = audited_rows(root, logs)[1]
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=1))
        return 0
    print(f"{'path':58} {'subject':7} {'mode':13} {'gen':>3} {'ind':>3} {'K_rig':>7} "
          f"{'B_rig':>7} {'tau_rms':>8} {'T_total':>7} {'n':>5} {'controller':10}  copy_of")
    for r in rows:
        print(f"{r.path:58} {r.subject or '-':7} {r.mode:13} {_num(r.generation, 'd'):>3} "
              f"{_num(r.individual, 'd'):>3} {_num(r.K_rig, '.2f'):>7} {_num(r.B_rig, '.2f'):>7} "
              f"{_num(r.tau_rms, '.4f'):>8} {_num(r.T_total, '.3f'):>7} {r.n_samples:>5} "
              f"{r.controller or '-':10}  {r.copy_of or ''}")
    return 0


def cmd_logs_table1(args: argparse.Namespace) -> int:
    """The paper's Table I (and with --out, Figs. 5 and 6) from the logs under DIR."""
    from wristsim.cli.logs_audit import audited_rows, keep_admittance
    from wristsim.riglogs.audit import KEPT
    from wristsim.riglogs.stats import eligible, plot_fig5, plot_fig6, table1, table1_text

    window = _benchmark_window(args.benchmark_movements)
    out = prepare_out_dir(args.out) if args.out is not None else None
    root, logs = _read_folder(args.dir, args.skip_bad)
    rows = audited_rows(root, logs)[1]
    keep_admittance([rows[i].controller for i in eligible(rows, window)], args.controller,
                    "movements eligible for Table I")
    only = None if args.controller == "all" else KEPT
    table = table1(rows, window, only)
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


def _unique_movements(logs):
    """Drop byte-identical copies (a surviving individual's re-saved file) and non-movements."""
    from wristsim.riglogs.paths import file_digest

    seen, out = set(), []
    for log in logs:
        digest = file_digest(log.path)
        if digest in seen or log.metadata.get("kind", "movement") != "movement":
            continue
        seen.add(digest)
        out.append(log)
    return out


def _ci(pair) -> list[float]:
    return [float(pair[0]), float(pair[1])]


def sysid_report(cfg, logs) -> dict:
    """The ``sysid`` JSON object of a list of (unique) movement logs."""
    from wristsim.riglogs.sysid import identify_controller, identify_plant

    kt, kr = cfg.rig.torque_constant, cfg.rig.gear_ratio
    c = identify_controller(logs, kt, current_limit=cfg.rig.current_limit)
    p = identify_plant(logs, kr, kt)
    import numpy as np

    by_session: dict[str, dict] = {}
    sessions = np.array([lg.metadata.get("session", "") for lg in c.per_file_log])
    for name in sorted(set(sessions.tolist())):
        sel = sessions == name
        by_session[name or "-"] = {
            "n_files": int(sel.sum()), "P_mA": float(np.median(c.per_file_P_mA[sel])),
            "D_mA": float(np.median(c.per_file_D_mA[sel])),
            "r2": float(np.median(c.per_file_r2[sel]))}
    return {
        "inertia_behind_sensor": p.inertia, "inertia_behind_sensor_sd": p.inertia_sd,
        "inertia_behind_sensor_ci": _ci(p.inertia_ci),
        "inertia_behind_sensor_meaning": "inertia behind the flange sensor [kg m^2] (rotor, "
                                         "gearbox, shaft: rig.gear_ratio**2 * "
                                         "rig.rotor_inertia); the handler in front of the "
                                         "sensor does not enter the fit",
        "damping": p.damping, "damping_sd": p.damping_sd, "damping_ci": _ci(p.damping_ci),
        "coulomb_friction": p.coulomb_friction, "coulomb_friction_sd": p.coulomb_friction_sd,
        "coulomb_friction_ci": _ci(p.coulomb_friction_ci), "torque_bias": p.bias,
        "plant_r2": p.r2, "plant_n_files": p.n_files, "plant_n_rows": p.n_rows,
        "kp": c.kp, "kp_sd": c.kp_sd, "kp_ci": [c.P_mA_ci[0] * 1e-3 * kt, c.P_mA_ci[1] * 1e-3 * kt],
        "kd": c.kd, "kd_sd": c.kd_sd, "kd_ci": [c.D_mA_ci[0] * 1e-3 * kt, c.D_mA_ci[1] * 1e-3 * kt],
        "P_mA_per_rad": c.P_mA, "P_mA_per_rad_sd": c.P_mA_sd,
        "D_mA_per_rad_s": c.D_mA, "D_mA_per_rad_s_sd": c.D_mA_sd,
        "P_mA_per_rad_p10_p90": list(c.P_mA_spread), "D_mA_per_rad_s_p10_p90": list(c.D_mA_spread),
        "current_limit": c.current_limit, "n_files_at_current_limit": c.n_files_at_limit,
        "delay_samples": c.delay_samples, "admittance_law": c.law, "gain_map": c.gain_map,
        "controller_r2": c.r2, "controller_n_files": c.n_files,
        "r2_candidates": c.r2_candidates, "current_max_abs": c.current_max_abs,
        "clamp_current": c.clamp_current, "by_session": by_session,
    }


def cmd_sysid(args: argparse.Namespace) -> int:
    """Identify the controller and the plant from the movement logs under DIR."""
    cfg = config_from_args(args)
    fig = prepare_out_file(args.boundary_figure, (".png",), "--boundary-figure")
    _, logs = _read_folder(args.dir, args.skip_bad)
    unique = _unique_movements(logs)
    from wristsim.cli.logs_audit import admittance_only

    unique = admittance_only(unique, args.controller)
    report = sysid_report(cfg, unique)
    if fig is not None:
        import numpy as np

        from wristsim.plots.boundary import plot_boundary_uncertainty

        ident = cfg.with_overrides({
            "rig.rotor_inertia": report["inertia_behind_sensor"] / cfg.rig.gear_ratio**2,
            "rig.damping": max(report["damping"], 0.0),
            "rig.coulomb_friction": max(report["coulomb_friction"], 0.0),
            "control.kp": report["kp"], "control.kd": max(report["kd"], 0.0),
            "control.delay_samples": report["delay_samples"]})
        pts = {}
        for mode in ("constrained", "unconstrained"):
            g = [(lg.B_y, lg.K_y) for lg in unique if lg.metadata.get("mode") == mode
                 and lg.B_y is not None]
            if g:
                pts[f"{mode} (logged)"] = np.array(g)
        print(f"computing the boundary figure {fig} ...", file=sys.stderr)
        report["passive_share"] = plot_boundary_uncertainty(
            ident, fig, damping_ci=tuple(report["damping_ci"]),
            coulomb_friction=max(report["coulomb_friction"], 0.0), points=pts)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    r = report
    print(f"controller ({r['controller_n_files']} files): admittance law {r['admittance_law']}, "
          f"gains {r['gain_map']}, lag {r['delay_samples']} rows, median r2 "
          f"{r['controller_r2']:.4f}")
    P10, P90 = r["P_mA_per_rad_p10_p90"]
    D10, D90 = r["D_mA_per_rad_s_p10_p90"]
    print(f"  P = {r['P_mA_per_rad']:.0f} ± {r['P_mA_per_rad_sd']:.0f} mA/rad (median ± per-file "
          f"sd; files 10..90 % {P10:.0f}..{P90:.0f}) -> control.kp = {r['kp']:.4g} Nm/rad "
          f"(motor side; CI of the median {r['kp_ci'][0]:.4g}..{r['kp_ci'][1]:.4g})")
    print(f"  D = {r['D_mA_per_rad_s']:.1f} ± {r['D_mA_per_rad_s_sd']:.1f} mA/(rad/s) (files "
          f"10..90 % {D10:.1f}..{D90:.1f}) -> control.kd = {r['kd']:.3g} Nms/rad (CI "
          f"{r['kd_ci'][0]:.3g}..{r['kd_ci'][1]:.3g})")
    clamp = "none reached" if r["clamp_current"] is None else f"{r['clamp_current']:.3f} A"
    n_lim, lim = r["n_files_at_current_limit"], r["current_limit"]
    reach = (f"REACHES rig.current_limit = {lim:g} A in {n_lim} files (rows at it left out)"
             if n_lim else f"below rig.current_limit = {lim:g} A")
    print(f"  largest |current| {r['current_max_abs']:.3f} A, {reach}; plateau found: {clamp}")
    print(f"plant behind the sensor ({r['plant_n_files']} files, {r['plant_n_rows']} moving "
          f"rows, median r2 {r['plant_r2']:.3f}):")
    for key, unit in (("inertia_behind_sensor", "kg m^2"), ("damping", "Nms/rad"),
                      ("coulomb_friction", "Nm")):
        print(f"  {key} = {r[key]:.4g} ± {r[key + '_sd']:.2g} {unit} (CI of the median "
              f"{r[key + '_ci'][0]:.4g}..{r[key + '_ci'][1]:.4g})")
    print(f"  torque bias {r['torque_bias']:.4f} Nm")
    for label, share in r.get("passive_share", {}).items():
        print(f"  sampled boundary, {label}: passive share of the box {share:.0%}")
    if len(r["by_session"]) > 1:
        print("by session: " + "; ".join(f"{k}: P {v['P_mA']:.0f} mA/rad, r2 {v['r2']:.3f}"
                                         for k, v in r["by_session"].items()))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Replay one log on the rig model, re-initialized every window."""
    from wristsim.plots.replay import plot_replay
    from wristsim.riglogs.reader import read_movement_log
    from wristsim.riglogs.replay import replay

    cfg = config_from_args(args)
    out = prepare_out_file(args.out, (".png",))
    if args.window <= 0:
        raise UsageError("--window must be > 0 s")
    log = read_movement_log(args.log)
    if log.current is None:
        raise UsageError(f"{args.log}: has no measured current to replay")
    result = replay(cfg, log, args.window, torque_bias=args.torque_bias)
    if out is not None:
        plot_replay(result, out, args.window)
    if args.json:
        print(json.dumps(result.as_dict(), indent=1))
        return 0
    d = result.as_dict()
    print(f"{args.log}: {d['n_windows']} windows of {args.window:g} s, velocity NRMSE "
          f"{d['velocity_nrmse']:.4f} (against the drive's velocity: "
          f"{_num(d['velocity_nrmse_drive'], '.4f')}), position RMSE "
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

    from wristsim.riglogs.calibrate import calibrate, write_population

    cfg = config_from_args(args)
    out = prepare_out_file(args.out, (".toml",))
    if args.subjects < 2 or args.movements < 2:
        raise UsageError("--subjects and --movements must be >= 2")
    root, logs = _read_folder(args.dir, args.skip_bad)
    bench, who = _benchmark(root, logs, _benchmark_window(args.benchmark_movements))
    try:
        result = calibrate(cfg, bench, who, base=args.base, n_subjects=args.subjects,
                           n_movements=args.movements, seed=args.seed,
                           rng=np.random.default_rng(args.seed), progress=_to_stderr)
    except ValueError as exc:   # too few benchmark movements per subject for a spread
        raise UsageError(str(exc)) from None
    write_population(out, result, name=out.stem,
                     provenance=f"calibrated on {len(bench)} benchmark movements of "
                                f"{len(set(who))} subjects")
    from wristsim.riglogs.calibrate import measure_task

    m = measure_task(bench, who)

    def stats(x):
        ok = x[np.isfinite(x)]   # a hold never settled is not measured
        return ({"median": float(np.median(ok)), "p10": float(np.percentile(ok, 10)),
                 "p90": float(np.percentile(ok, 90)), "n": int(ok.size)} if ok.size
                else {"median": None, "p10": None, "p90": None, "n": 0})

    task = {name: stats(getattr(m, name))
            for name in ("flexion", "extension", "reaction", "rise", "hold_extension",
                         "dwell_flexion")}
    report = {"population": str(out), "passed": result.passed, "iterations": result.iterations,
              "task_measured": task,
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
                  f"{c['sim_sd_subjects']:.4f} vs {c['logged_sd_subjects']:.4f}")
        print("task targets calibrated with: " + ", ".join(
            f"task.{k} = {v:.4f} rad" for k, v in result.task.items()))
        print(f"wrote {out} ({'calibrated' if result.passed else 'NOT within the CIs'})")
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    """Simulated metrics at every logged movement's gains, with scores and a scatter figure."""
    from wristsim.cli.logs_audit import audited_rows, keep_admittance
    from wristsim.plots.predict import plot_prediction
    from wristsim.riglogs.predict import predict_gains, score

    cfg = config_from_args(args)
    fig = prepare_out_file(args.out, (".png",))
    if args.subjects < 10:
        raise UsageError("--subjects must be >= 10")
    check_population(args.population)
    root, logs = _read_folder(args.dir, args.skip_bad)
    rows = [r for r, lg in zip(audited_rows(root, logs)[1], logs, strict=True)
            if r.kind == "movement" and lg.B_y is not None and lg.K_y is not None]
    keep = keep_admittance([r.controller for r in rows], args.controller)
    rows = [r for r, k in zip(rows, keep, strict=True) if k]
    gains = {lg.path: (lg.B_y, lg.K_y) for lg in logs if lg.B_y is not None}
    pairs = sorted({gains[str(root / r.path)] for r in rows})
    pred = predict_gains(cfg, [p[0] for p in pairs], [p[1] for p in pairs], args.population,
                         n_subjects=args.subjects, seed=args.seed, progress=_to_stderr)
    at = {p: i for i, p in enumerate(pairs)}
    out = []
    for r in rows:
        i = at[gains[str(root / r.path)]]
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
              f"{_num(s['tau_rms_spearman'], '.2f')}, median rel. error "
              f"{s['tau_rms_median_rel_error']:.0%}; T_total rho "
              f"{_num(s['T_total_spearman'], '.2f')}, median rel. error "
              f"{s['T_total_median_rel_error']:.0%}")
    return 0


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``logs``, ``sysid``, ``replay``, ``calibrate`` and ``predict`` to the CLI."""
    from wristsim.cli.logs_audit import add_controller_option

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
    add_controller_option(q)
    q.set_defaults(logs_handler=cmd_logs_table1)
    from wristsim.cli.logs_audit import register_logs_audit  # logs audit
    register_logs_audit(logs_sub, _read_folder)
    from wristsim.cli.logs_boundary import register_logs_boundary  # logs boundary
    register_logs_boundary(logs_sub)
    handlers["logs"] = lambda args: args.logs_handler(args)

    p = add_command(sub, handlers, "sysid", cmd_sysid,
                     help="identify the controller and the plant from movement logs")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
    p.add_argument("--boundary-figure", metavar="FILE.png",
                   help="the sampled passivity boundary of the identified rig within the "
                        "evidence's uncertainty (box from --config)")
    add_controller_option(p)

    p = add_command(sub, handlers, "replay", cmd_replay,
                     help="replay a log on the rig model (logged current and torque)")
    p.add_argument("log", metavar="LOG")
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--out", metavar="FILE.png", help="figure of logged vs replayed motion")
    p.add_argument("--window", type=float, default=1.0, help="re-initialization window [s]")
    p.add_argument("--torque-bias", type=float, default=0.0,
                   help="sensor bias [Nm] to remove from the logged torque (sysid's torque_bias)")

    p = add_command(sub, handlers, "calibrate", cmd_calibrate,
                     help="calibrate a subject population on benchmark logs")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="population file to write")
    p.add_argument("--base", default="healthy", help="population whose body parameters are kept")
    p.add_argument("--subjects", type=int, default=50, help="simulated subjects")
    p.add_argument("--movements", type=int, default=5, help="simulated movements per subject")
    p.add_argument("--seed", type=int, default=0, help="seed of subjects and noise")
    p.add_argument("--benchmark-movements", metavar="FIRST:LAST",
                   help="only these movement numbers of the benchmark sessions")
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")

    p = add_command(sub, handlers, "predict", cmd_predict,
                     help="simulated metrics at each logged movement's gains")
    p.add_argument("dir", metavar="DIR")
    p.add_argument("--population", default="paper-2021", help="population name or FILE.toml")
    p.add_argument("--subjects", type=int, default=10, help="simulated subjects per gain pair")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="FILE.png", help="scatter figure of predicted vs logged")
    p.add_argument("--json", action="store_true",
                   help="print a JSON array (the per-subject scores go to stderr)")
    add_controller_option(p)
    p.add_argument("--skip-bad", action="store_true", help="skip malformed files, list them")
