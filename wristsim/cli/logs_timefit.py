"""``wristsim logs timefit DIR``: the fixed-effects fit of movement time on the gains.

Registered under ``logs`` by :func:`wristsim.cli.logs.register`; the fit, eq. (T1), and the
rows that enter it are :mod:`wristsim.riglogs.timefit`'s. With ``--predicted FILE`` (written by
``wristsim predict DIR --json > FILE`` on the same folder) the same fit runs on the simulated
``T_total_sim`` of the same movements, matched by path, beside the logged one, with the
rank correlations of ``T_total``. With ``--robustness``, how firm each fit's slopes are
(:mod:`wristsim.riglogs.timefit_robust`: the movements that carry them, eq. (T2)'s jackknife
SEs, the fit without the most influential movements, the fit on the stiffness range both modes
cover), and with ``--influence-figure`` its picture. The logs are read from the folder given
on the command line; nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from wristsim.cli.common import UsageError, check_out_file, finite_float, prepare_out_file
from wristsim.cli.logs_common import LOG_DIR_HELP, SKIP_BAD_HELP, num, read_folder

if TYPE_CHECKING:
    from wristsim.riglogs.format import MovementLog

__all__ = ["cmd_logs_timefit", "read_predicted", "register_logs_timefit"]

#: Largest difference [s] between a predicted row's ``T_total`` and the logged one of the same
#: path: above it the file was not written from this folder.
_SAME_T_TOL = 1e-6


def read_predicted(path: str) -> dict[str, dict]:
    """The rows of a ``wristsim predict --json`` file, by their ``path``.

    Raises
    ------
    UsageError
        Not a readable JSON file, not a list of objects, or a row without ``path``,
        ``T_total``, ``T_total_sim`` or ``tau_rms_sim``.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"--predicted {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--predicted {path}: cannot read it ({exc})") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"--predicted {path}: not JSON ({exc}); write it with `wristsim "
                         "predict DIR --json > FILE`") from None
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise UsageError(f"--predicted {path}: expected the JSON array of `wristsim predict "
                         "--json`")
    need = ("path", "T_total", "T_total_sim", "tau_rms_sim")
    for i, r in enumerate(data):
        missing = [k for k in need if k not in r]
        if missing:
            raise UsageError(f"--predicted {path}: row {i} lacks {', '.join(missing)} (not "
                             "`wristsim predict --json` output)")
    return {str(r["path"]): r for r in data}


def _with_predicted(rows: list[dict], predicted: dict[str, dict], path: str) -> list[dict]:
    """The fitted rows with the simulated columns of the same movements (matched by path)."""
    missing = [r["path"] for r in rows if r["path"] not in predicted]
    if missing:
        raise UsageError(f"--predicted {path}: {len(missing)} of the {len(rows)} movements "
                         f"fitted are not in it (e.g. {missing[0]}); run `wristsim predict` "
                         "on the same folder, with the same --controller")
    out = []
    for r in rows:
        p = predicted[r["path"]]
        if not isinstance(p["T_total"], (int, float)) or \
                abs(p["T_total"] - r["T_total"]) > _SAME_T_TOL:
            raise UsageError(f"--predicted {path}: {r['path']} has T_total {p['T_total']} "
                             f"there and {r['T_total']:.6g} s in the logs: not written from "
                             "this folder")
        sim = p["T_total_sim"]
        if not isinstance(sim, (int, float)) or not math.isfinite(sim):
            raise UsageError(f"--predicted {path}: {r['path']} has no finite T_total_sim")
        out.append({**r, "T_total_sim": float(sim), "tau_rms_sim": p["tau_rms_sim"]})
    return out


def _fits(rows: list[dict], response: str, with_generation: bool) -> dict:
    """Pooled and per-subject fits of ``response``, as dicts (errors as UsageError)."""
    from wristsim.riglogs.timefit import fit_by_subject, fit_time

    try:
        pooled = fit_time(rows, response, with_generation=with_generation)
        by_subject = fit_by_subject(rows, response, with_generation=with_generation)
    except ValueError as exc:
        raise UsageError(f"cannot fit {response}: {exc}") from None
    return {"pooled": pooled.as_dict(), "by_subject": {s: f.as_dict()
                                                       for s, f in by_subject.items()}}


#: Movements dropped at most by ``--robustness`` (the k of ``without_most_influential``).
_K_DROP = 5


def _robustness(rows: list[dict], response: str, with_generation: bool,
                split_K: float | None) -> dict:
    """``--robustness`` for one response (errors as UsageError)."""
    from wristsim.riglogs.timefit import gains_si
    from wristsim.riglogs.timefit_robust import (
        default_split,
        leave_one_out,
        split_fit,
        without_most_influential,
    )

    try:
        loo = leave_one_out(rows, response, with_generation=with_generation)
    except ValueError as exc:
        raise UsageError(f"--robustness: cannot refit {response} without one movement: "
                         f"{exc}") from None
    dropped = {t: without_most_influential(rows, t, _K_DROP, response,
                                           with_generation=with_generation, loo=loo)
               for t in ("K_y", "B_y")}
    threshold = split_K if split_K is not None else default_split(rows, response)
    try:
        split = (split_fit(rows, threshold, "K_y", response, with_generation=with_generation)
                 if threshold is not None else None)
    except ValueError as exc:
        flag = f"--split-K {split_K:g}" if split_K is not None else "--robustness"
        raise UsageError(f"{flag}: cannot fit {response} over K_y <= {threshold:g} Nm/rad: "
                         f"{exc}") from None

    def movement(r: dict, d: float) -> dict:
        B, K = gains_si(r)
        return {"path": r["path"], "subject": r["subject"], "mode": r["mode"],
                "generation": r["generation"], "K_y": K, "B_y": B, response: r[response],
                "influence": d}

    return {"response": response, "jackknife_se": loo.jackknife_se,
            "most_influential": {t: [movement(r, d) for r, d in loo.largest(t)]
                                 for t in ("K_y", "B_y")},
            "without_most_influential": {
                t: [{"k": k, **{key: f.slopes[t].__dict__[key]
                                for key in ("estimate", "ci_low", "ci_high")}}
                    for k, f in fits] for t, fits in dropped.items()},
            "split": None if split is None else {
                "term": "K_y", "threshold": threshold, "n_above": split[1],
                "default": split_K is None, "fit": split[0].as_dict()}}


def _print_robustness(rob: dict, classical: dict) -> None:
    resp = rob["response"]
    print(f"\n{resp}: how firm the pooled slopes are (eq. T2)")
    for t, se in rob["jackknife_se"].items():
        print(f"  {t:11} classical SE {classical[t]['se']:.4f}, jackknife SE {se:.4f} "
              f"{classical[t]['unit']}")
    for t, rows in rob["without_most_influential"].items():
        print(f"  {t} slope without the k movements that pull it furthest from 0: " + "; ".join(
            f"k={r['k']} {r['estimate']:+.2f} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]"
            for r in rows))
    for t, ms in rob["most_influential"].items():
        print(f"  largest influences on the {t} slope (slope less the slope without it):")
        for m in ms:
            print(f"    {m['influence']:+.3f}  {m['subject']} {m['mode']:13} "
                  f"gen {m['generation']:2} K_y {m['K_y']:.3f} B_y {m['B_y']:.3f} "
                  f"{resp} {m[resp]:.2f} s  {Path(m['path']).name}")
    sp = rob["split"]
    if sp is not None:
        f = sp["fit"]
        where = " (the constrained movements' largest)" if sp["default"] else ""
        print(f"  over K_y <= {sp['threshold']:.3f} Nm/rad{where}: {f['n']} movements, "
              f"{sp['n_above']} above left out: " + ", ".join(
                  f"{t} {c['estimate']:+.2f} [{c['ci_low']:+.2f}, {c['ci_high']:+.2f}]"
                  for t, c in f["slopes"].items()))
    b_K = classical["K_y"]["estimate"]
    for b in rob.get("benchmark", []):
        gains = "; ".join(f"B_y {g[0]:g} K_y {g[1]:g}" for g in b["benchmark_gains"])
        k_below = b["below_K_y_mean"]
        cost = None if k_below is None else b_K * (b["benchmark_K_y_mean"] - k_below)
        print(f"  {b['subject']}'s own benchmark ({gains}) against its optimization movements: "
              + ", ".join(f"{lab} {num(b[k]['mean'], '.2f')} ± {num(b[k]['se'], '.2f')} s "
                          f"(n {b[k]['n']})"
                          for k, lab in (("benchmark", "benchmark"),
                                         ("below", f"K_y <= {b['threshold']:.3f}"),
                                         ("above", "above")))
              + f"; Mann-Whitney p, benchmark vs K_y <= {b['threshold']:.3f}: "
              f"{num(b['mann_whitney_p_benchmark_vs_below'], '.2g')}; a cost of the pooled "
              f"{b_K:+.2f} s per Nm/rad would make the benchmark {num(cost, '+.2f')} s slower "
              f"than those (mean K_y {num(k_below, '.3f')})")


def _slope_text(c: dict | None) -> str:
    if c is None:
        return ""
    return (f"{c['estimate']:+8.4f} {c['se']:6.4f} {num(c['t'], '6.2f'):>6} "
            f"[{c['ci_low']:+.4f}, {c['ci_high']:+.4f}]")


def _print_text(report: dict) -> None:
    sources = [s for s in ("logged", "simulated") if s in report]
    print(f"T_total ~ b_K K_y + b_B B_y{' + b_g generation' if report['generation'] else ''}"
          f" + intercept per (subject, mode), OLS: {report['n_movements']} distinct "
          "optimization movements (benchmark sessions and re-saved copies left out)")
    head = f"{'fit':8} {'n':>4} {'term':11}"
    for s in sources:
        col = f"{s} {report[s]['pooled']['response']}: estimate, SE, t, 95 % CI"
        head += f" | {col:<45}"
    print(head)
    fits = report["logged"]
    for name in ["pooled", *fits["by_subject"]]:
        pick = {s: (report[s]["pooled"] if name == "pooled" else report[s]["by_subject"][name])
                for s in sources}
        for term, c in pick["logged"]["slopes"].items():
            line = f"{name:8} {pick['logged']['n']:>4} {term:11}"
            for s in sources:
                line += f" | {_slope_text(pick[s]['slopes'].get(term)):<45}"
            print(line + f"  {c['unit']}")
        print((f"{name:8} {'':>4} {'resid. sd':11}" + "".join(
            f" | {pick[s]['residual_sd']:8.3f} s (dof {pick[s]['dof']})".ljust(48)
            for s in sources)).rstrip())
    if "simulated" in report:
        print("T_total_sim is predict's mean over its simulated subjects at each gain pair: "
              "compare its estimates with the logged CIs, not its SEs")
    for r in report.get("spearman", []):
        print(f"T_total Spearman rho, logged vs simulated: {r['subject']} {r['mode']:13} "
              f"n={r['n_movements']:3}: {num(r['spearman'], '.2f')}")


def logged_rows(root: Path, logs: Sequence[MovementLog]) -> list[dict]:
    """Every log's audited summary row with its SI gains ``B_y`` [Nms/rad], ``K_y`` [Nm/rad]:
    what :func:`wristsim.riglogs.timefit.fit_rows` selects from (the scripts' too)."""
    from wristsim.cli.logs_audit import audited_rows

    return [{**r.as_dict(), "B_y": lg.B_y, "K_y": lg.K_y}
            for r, lg in zip(audited_rows(root, logs)[1], logs, strict=True)]


def _profiles(rows: list[dict], everything: list[dict], with_generation: bool
              ) -> dict[str, dict]:
    """Eq. (S1)'s profile pooled and per subject (on the defaults' inner loop, eq. (A2)), the
    sessions made of every logged movement with known gains (``everything``), also those the
    fit leaves out."""
    from wristsim.config import load_config
    from wristsim.riglogs.sessions import adaptation_profile, movements_made

    cfg = load_config()
    history = movements_made(everything)
    subjects = sorted({r["subject"] for r in rows})
    return {"pooled": adaptation_profile(cfg, rows, history=history,
                                         with_generation=with_generation),
            **{s: adaptation_profile(cfg, [r for r in rows if r["subject"] == s],
                                     history=history, with_generation=with_generation)
               for s in subjects}}


def _print_profile(name: str, p: dict) -> None:
    """The profile of eq. (S1) (:func:`wristsim.riglogs.sessions.adaptation_profile`)."""
    i = p["rates"].index(p["best_rate"])
    lo, hi = p["interval_95"]
    print(f"adaptation (eq. S1, retention 1), {name}: the logged T_total follows |s(K_y) - "
          f"k_exp(b)| best at b = {p['best_rate']:.2f} (95 % profile interval {lo:.2f}-{hi:.2f}"
          f"{', and rates outside it' if p['disjoint'] else ''}), "
          f"{p['mismatch_slope'][i]:+.2f} ± {p['mismatch_se'][i]:.2f} s per Nm/rad of mismatch;"
          f" profile deviance of a naive subject (b = 0) {p['deviance'][0]:.1f} (3.84: the 95 % "
          f"threshold); eq. (T1), K_y linear, one parameter fewer: deviance "
          f"{p['linear_K_y_deviance']:+.1f}, AIC(T1) - AIC(S1) {p['linear_K_y_deviance'] - 2:+.1f}")


def cmd_logs_timefit(args: argparse.Namespace) -> int:
    """Eq. (T1) on the logged ``T_total``, and with ``--predicted`` on ``T_total_sim``."""
    from wristsim.cli.logs_audit import keep_admittance
    from wristsim.riglogs.audit import KEPT
    from wristsim.riglogs.timefit import fit_rows, rank_agreement

    figure = check_out_file(args.figure, (".png",), "--figure")
    influence_figure = check_out_file(args.influence_figure, (".png",), "--influence-figure")
    profile_figure = check_out_file(args.profile_figure, (".png",), "--profile-figure")
    if args.split_K is not None and args.split_K <= 0:
        raise UsageError(f"--split-K {args.split_K}: must be a positive number of Nm/rad")
    predicted = read_predicted(args.predicted) if args.predicted is not None else None
    root, logs = read_folder(args.dir, args.skip_bad)
    everything = logged_rows(root, logs)
    candidates = fit_rows(everything)
    if not candidates:
        raise UsageError(f"{args.dir}: no distinct optimization movement with known gains "
                         "(modes constrained, unconstrained)")
    keep_admittance([r["controller"] for r in candidates], args.controller,
                    "distinct optimization movements")
    rows = fit_rows(candidates, controllers=None if args.controller == "all" else KEPT)
    with_gen = not args.no_generation
    report: dict = {"n_movements": len(rows), "generation": with_gen,
                    "logged": _fits(rows, "T_total", with_gen)}
    if predicted is not None:
        rows = _with_predicted(rows, predicted, args.predicted)
        report["simulated"] = _fits(rows, "T_total_sim", with_gen)
        report["spearman"] = rank_agreement(rows, "T_total")
    if args.robustness or args.split_K is not None or influence_figure is not None:
        report["robustness"] = {s: _robustness(rows, resp, with_gen, args.split_K)
                                for s, resp in (("logged", "T_total"),
                                                ("simulated", "T_total_sim"))
                                if s in report}
        logged_rob = report["robustness"]["logged"]
        if logged_rob["split"] is not None:     # the benchmark under the same controllers
            from wristsim.riglogs.timefit_robust import benchmark_contrast

            kept = [r for r in everything
                    if args.controller == "all" or r.get("controller") in KEPT]
            logged_rob["benchmark"] = benchmark_contrast(kept, logged_rob["split"]["threshold"])
    if args.adaptation_profile or profile_figure is not None:
        report["adaptation_profile"] = _profiles(rows, everything, with_gen)
        if profile_figure is not None:
            from wristsim.plots.timefit import plot_adaptation_profile

            prepare_out_file(profile_figure, (".png",), "--profile-figure")
            plot_adaptation_profile(report["adaptation_profile"], profile_figure)
    if influence_figure is not None:
        from wristsim.plots.timefit import plot_influence
        from wristsim.riglogs.timefit_robust import partial_residuals

        K, residual = partial_residuals(rows, "K_y", with_generation=with_gen)
        prepare_out_file(influence_figure, (".png",), "--influence-figure")
        plot_influence(K, residual, [(r["subject"], r["mode"]) for r in fit_rows(rows)],
                       report["logged"]["pooled"], report["robustness"]["logged"],
                       influence_figure)
    if figure is not None:
        from wristsim.plots.timefit import plot_slopes

        prepare_out_file(figure, (".png",), "--figure")
        plot_slopes({s: {"pooled": report[s]["pooled"], **report[s]["by_subject"]}
                     for s in ("logged", "simulated") if s in report}, figure)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        _print_text(report)
        for src, rob in report.get("robustness", {}).items():
            _print_robustness(rob, report[src]["pooled"]["slopes"])
        for name, prof in report.get("adaptation_profile", {}).items():
            _print_profile(name, prof)
    for f in (figure, influence_figure, profile_figure):
        if f is not None:
            print(f"wrote {f}", file=sys.stderr)
    return 0


def register_logs_timefit(logs_sub: argparse._SubParsersAction) -> None:
    """Add ``logs timefit DIR [--json] [--figure FILE.png] [--predicted FILE] ...``."""
    from wristsim.cli.logs_audit import add_controller_option

    q = logs_sub.add_parser("timefit", help="fixed-effects fit of T_total on the gains over "
                            "the optimization movements (and on predict's T_total_sim)")
    q.add_argument("dir", metavar="DIR", help=LOG_DIR_HELP)
    q.add_argument("--json", action="store_true", help="print a JSON object")
    q.add_argument("--figure", metavar="FILE.png",
                   help="the slopes with their 95 %% CIs, logged beside simulated")
    q.add_argument("--predicted", metavar="PREDICT.json",
                   help="`wristsim predict DIR --json` output of the same folder: also fit "
                        "T_total_sim at the same movements")
    q.add_argument("--robustness", action="store_true",
                   help="how firm the pooled slopes are: the movements that carry them, "
                        "jackknife SEs, the fit without the most influential movements and "
                        "on the stiffness range both modes cover")
    q.add_argument("--split-K", type=finite_float, metavar="NM_PER_RAD",
                   help="fit over K_y at most this [Nm/rad] (implies --robustness; default: "
                        "the constrained movements' largest K_y)")
    q.add_argument("--influence-figure", metavar="FILE.png",
                   help="the logged time against K_y with the other terms removed, and the "
                        "K_y slope without the most influential movements (implies "
                        "--robustness)")
    q.add_argument("--adaptation-profile", action="store_true",
                   help="also the profile over the learning rate b of a subject who pays for "
                        "the mismatch between the handler's stiffness and the one its session "
                        "taught (eq. (A1); wristsim.riglogs.sessions), the handler's static "
                        "stiffness that of the defaults' inner loop (eq. (A2))")
    q.add_argument("--profile-figure", metavar="FILE.png",
                   help="write the adaptation profile's deviance curves (implies "
                        "--adaptation-profile)")
    q.add_argument("--no-generation", action="store_true",
                   help="leave the generation term out of the fit")
    q.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    add_controller_option(q)
    q.set_defaults(logs_handler=cmd_logs_timefit)
