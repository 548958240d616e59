"""``wristsim logs timefit DIR``: the fixed-effects fit of movement time on the gains.

Registered under ``logs`` by :func:`wristsim.cli.logs.register`; the fit, eq. (T1), and the
rows that enter it are :mod:`wristsim.riglogs.timefit`'s. With ``--predicted FILE`` (written by
``wristsim predict DIR --json > FILE`` on the same folder) the same fit runs on the simulated
``T_total_sim`` of the same movements, matched by path, beside the logged one, with the
rank correlations of ``T_total``. The logs are read from the folder given on the command line;
nothing is copied from them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from wristsim.cli.common import UsageError, check_out_file, prepare_out_file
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


def cmd_logs_timefit(args: argparse.Namespace) -> int:
    """Eq. (T1) on the logged ``T_total``, and with ``--predicted`` on ``T_total_sim``."""
    from wristsim.cli.logs_audit import keep_admittance
    from wristsim.riglogs.audit import KEPT
    from wristsim.riglogs.timefit import fit_rows, rank_agreement

    figure = check_out_file(args.figure, (".png",), "--figure")
    predicted = read_predicted(args.predicted) if args.predicted is not None else None
    root, logs = read_folder(args.dir, args.skip_bad)
    candidates = fit_rows(logged_rows(root, logs))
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
    if figure is not None:
        from wristsim.plots.timefit import plot_slopes

        prepare_out_file(figure, (".png",), "--figure")
        plot_slopes({s: {"pooled": report[s]["pooled"], **report[s]["by_subject"]}
                     for s in ("logged", "simulated") if s in report}, figure)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        _print_text(report)
    if figure is not None:
        print(f"wrote {figure}", file=sys.stderr)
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
    q.add_argument("--no-generation", action="store_true",
                   help="leave the generation term out of the fit")
    q.add_argument("--skip-bad", action="store_true", help=SKIP_BAD_HELP)
    add_controller_option(q)
    q.set_defaults(logs_handler=cmd_logs_timefit)
