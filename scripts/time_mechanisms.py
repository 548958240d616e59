"""Which human-model mechanism makes the simulated movement time respond to the gains as the
logged subjects' did? One run prints, per mechanism setting, the fixed-effects slopes of
``T_total`` on ``K_y`` and ``B_y`` (:mod:`wristsim.riglogs.timefit`, eq. (T1)) simulated at the
logged optimization movements' gains, pooled and per subject, beside the logged ones.

Run: ``python scripts/time_mechanisms.py LOGDIR [--subjects 5] [--grid [NAME]] [--only TEXT]
[--by-range] [--pairs N] [--adaptation-rate [SUBJECT=]B] [--figure F.png] [--json]
[--write-base FILE.toml]``
(LOGDIR: the rig's movement logs, e.g. the paper's slider-game folder).
A cheap evaluation: ``--subjects`` simulated subjects per gain pair (confirm a choice with a
full ``wristsim predict``); ``--only`` runs the setting whose label is the text, if one is,
else those whose label contains it. The settings are explicit below; the game's task is the
preset ``models/params/presets/game-task.toml``; under it the populations' aim scatter is set
to 0 (the game's targets carry the scatter). With ``--grid`` the settings are instead a grid
under the game's task, and the run ends with a cross-validation by subject: the grid point
closest to one subject's logged slopes (chi-square in the logged standard errors), scored on
the other's. ``--grid adaptation`` (the default) is the impedance adaptation's
(``settled_cocontraction`` x ``relax_time``, alarm at 0.3 rad/s); ``--grid corrections`` the
corrections' (``correction_gain`` x ``settled_cocontraction`` x ``correction_speed``, relax
1 s, alarm at 0.3 rad/s).
With ``--by-range`` each setting also gets the fit over the stiffness range both modes cover
(``K_y`` up to the constrained movements' largest,
:func:`wristsim.riglogs.timefit_robust.split_fit`), logged and simulated: the pooled slopes
alone are made by the unconstrained movements above it. With ``--pairs N`` each setting also
gets the slopes of its single simulated subjects and of N random pairs of them, one at each
logged subject's gains (:func:`subject_spread`): the logged pooled slope is a two-subject
statistic, and its CI counts only the movements' noise, not which two subjects ran.
With ``--adaptation-rate B`` every setting's subjects adapt to the robot's stiffness across a
session (eq. (A1) of :mod:`wristsim.sim.adaptation`, retention 1), each logged movement
simulated with the expectation its own session's earlier movements give (each optimization
run a session, starting naive); ``--adaptation-rate SUBJECT=B`` sets one logged subject's
(e.g. the rate its own times give, ``wristsim logs timefit --adaptation-profile``).
With ``--figure`` (and ``--by-range``) a figure of every setting's slopes on the logged CIs.
With ``--write-base FILE.toml`` (and ``--only`` naming one setting) the setting's population
is written for ``wristsim calibrate --base FILE.toml`` under the game's task.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wristsim.cli.logs_common import read_folder
from wristsim.cli.logs_timefit import logged_rows
from wristsim.config import MODELS_DIR, load_config
from wristsim.riglogs.predict import predict_gains
from wristsim.riglogs.sessions import logged_expected_stiffness, movements_made
from wristsim.riglogs.timefit import fit_by_subject, fit_rows, fit_time, gains_si
from wristsim.riglogs.timefit_robust import default_split, split_fit

GAME = MODELS_DIR / "params" / "presets" / "game-task.toml"
#: (label, task preset or None, human.* overrides, population parameters set to constants)
SETTINGS: list[tuple[str, Path | None, dict, dict]] = [
    ("defaults", None, {}, {}),
    ("vigor (nu = 3)", None, {"human.vigor": True}, {}),
    ("game task", GAME, {}, {"aim_gain": 1.0, "aim_scatter": 0.0}),
    ("game task, vigor", GAME, {"human.vigor": True}, {"aim_gain": 1.0, "aim_scatter": 0.0}),
    ("game task, settled co-contraction 0.3", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "settled_cocontraction": 0.3, "alarm_speed": 0.3}),
    ("game task, settled co-contraction 0.15", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "settled_cocontraction": 0.15, "alarm_speed": 0.3}),
    ("game task, felt stiffness", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "stiffness_compensation": 1.0}),
    ("game task, felt stiffness, g_s 0.2", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "stiffness_compensation": 1.0,
      "settled_cocontraction": 0.2, "alarm_speed": 0.3}),
    ("game task, half the felt stiffness, g_s 0.2", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "stiffness_compensation": 0.5,
      "settled_cocontraction": 0.2, "alarm_speed": 0.3}),
    ("game task, felt stiffness and damping", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "stiffness_compensation": 1.0,
      "damping_compensation": 1.0}),
    *[(f"game task, edge aim {e:g}, felt stiffness {rho:g}", GAME, {},
       {"aim_gain": 1.0, "aim_scatter": 0.0, "edge_aim": e, "stiffness_compensation": rho})
      for e in (0.5, 0.8) for rho in (1.0, 0.7)],
    ("game task, edge aim 0.8, felt stiffness 1, g_s 0.3", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "edge_aim": 0.8, "stiffness_compensation": 1.0,
      "settled_cocontraction": 0.3, "alarm_speed": 0.3}),
    *[(f"game task, corrections {c:g}", GAME, {},
       {"aim_gain": 1.0, "aim_scatter": 0.0, "correction_gain": c}) for c in (0.6, 0.4)],
    ("game task, corrections 0.6, g_s 0.3, relax 1 s", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "correction_gain": 0.6,
      "settled_cocontraction": 0.3, "alarm_speed": 0.3, "relax_time": 1.0}),
    ("game task, corrections 0.6 on a still marker", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "correction_gain": 0.6, "correction_speed": 0.02}),
    ("game task, corrections 0.6 on a still marker, g_s 0.3, relax 1 s", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "correction_gain": 0.6, "correction_speed": 0.02,
      "settled_cocontraction": 0.3, "alarm_speed": 0.3, "relax_time": 1.0}),
]


#: The adaptation's grid (``--grid``): settled co-contraction [-] x relax time [s].
GRID = [(f"g_s {g:g}, relax {r:g} s", GAME, {},
         {"aim_gain": 1.0, "aim_scatter": 0.0, "settled_cocontraction": g, "alarm_speed": 0.3,
          "relax_time": r})
        for g in (0.1, 0.15, 0.2, 0.25, 0.3) for r in (0.5, 1.0, 2.0)]
#: The corrections' grid (``--grid corrections``): correction gain [-] x settled
#: co-contraction [-] x the marker speed a correction waits for [rad/s].
CORRECTIONS_GRID = [
    (f"c {c:g}, g_s {g:g}, v_corr {v:g} rad/s", GAME, {},
     {"aim_gain": 1.0, "aim_scatter": 0.0, "correction_gain": c, "settled_cocontraction": g,
      "correction_speed": v, "alarm_speed": 0.3, "relax_time": 1.0})
    for c in (0.6, 0.8, 1.0) for g in (0.2, 0.3, 0.5, 1.0) for v in (0.02, 0.05)]
GRIDS = {"adaptation": GRID, "corrections": CORRECTIONS_GRID}
#: Every setting by its label (the other scripts' ``--setting``).
BY_LABEL = {st[0]: st for st in (*SETTINGS, *GRID, *CORRECTIONS_GRID)}


def population_with(constants: dict, folder: Path) -> Path:
    """The default population file with some parameters replaced by constants."""
    text = (MODELS_DIR / "populations" / "healthy.toml").read_text()
    keep, skip = [], False
    for line in text.splitlines():
        if line.startswith("[parameters."):
            skip = line[len("[parameters."):-1] in constants
        if not skip:
            keep.append(line)
    keep += [f'[parameters.{k}]\ndistribution = "constant"\nvalue = {v!r}\n'
             for k, v in constants.items()]
    path = folder / f"population-{abs(hash(tuple(sorted(constants.items()))))}.toml"
    path.write_text("\n".join(keep) + "\n")
    return path


def write_base(setting: tuple, path: Path) -> int:
    """Write ``setting``'s population (:func:`population_with`) to ``path``."""
    with tempfile.TemporaryDirectory() as tmp:
        text = population_with(setting[3], Path(tmp)).read_text()
    path.write_text(f"# {setting[0]}: written by scripts/time_mechanisms.py --write-base\n"
                    + text)
    print(f"wrote {path} ({setting[0]})")
    return 0


def slopes(fit) -> dict[str, float]:
    return {k: fit.slopes[k].estimate for k in ("K_y", "B_y")}


def slopes_ci(fit) -> dict[str, list[float]]:
    """``term -> [estimate, CI low, CI high]`` for K_y and B_y."""
    return {k: [fit.slopes[k].estimate, fit.slopes[k].ci_low, fit.slopes[k].ci_high]
            for k in ("K_y", "B_y")}


def _range_text(s: dict[str, list[float]]) -> str:
    return ", ".join(f"{k} {v[0]:+.2f} [{v[1]:+.2f}, {v[2]:+.2f}]" for k, v in s.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", help="folder of movement logs (the rig's optimization runs)")
    ap.add_argument("--subjects", type=int, default=5, help="simulated subjects per gain pair")
    ap.add_argument("--grid", nargs="?", const="adaptation", choices=sorted(GRIDS),
                    help="a grid (default adaptation) and the cross-validation by subject")
    ap.add_argument("--only", metavar="TEXT", help="only the settings whose label contains TEXT")
    ap.add_argument("--by-range", action="store_true",
                    help="also fit over K_y up to the constrained movements' largest")
    ap.add_argument("--json", action="store_true", help="print JSON lines")
    ap.add_argument("--pairs", type=int, default=0, metavar="N",
                    help="also each simulated subject's own slopes, and the pooled slopes of N "
                         "random pairs of simulated subjects, one at each logged subject's gains")
    ap.add_argument("--adaptation-rate", action="append", default=[], metavar="[SUBJECT=]B",
                    help="motor adaptation's learning rate b of eq. (A1) for every setting "
                         "(retention 1): each logged movement is simulated with the stiffness "
                         "its session's earlier movements taught (default 0: naive); "
                         "SUBJECT=B (repeatable) for one logged subject's movements")
    ap.add_argument("--figure", metavar="FILE.png",
                    help="with --by-range: each setting's slopes against the logged CIs, pooled "
                         "and over the range both modes cover")
    ap.add_argument("--write-base", metavar="FILE.toml",
                    help="write the one setting --only names as a base population for "
                         "`wristsim calibrate --base` (the shipped population with the "
                         "setting's constants), and stop")
    args = ap.parse_args(argv)
    if args.figure is not None and (not args.by_range or not args.figure.endswith(".png")):
        ap.error("--figure needs --by-range and a .png file")
    rates = parse_rates(ap, args.adaptation_rate)
    if args.pairs < 0 or (args.pairs and args.subjects < 2):
        ap.error("--pairs must be >= 0, and needs --subjects >= 2")
    settings = [st for st in (GRIDS[args.grid] if args.grid else SETTINGS)
                if args.only is None or args.only in st[0]]
    exact = [st for st in settings if st[0] == args.only]
    settings = exact or settings
    if not settings:
        print(f"--only {args.only!r}: no setting's label contains it", file=sys.stderr)
        return 2
    if args.write_base is not None:
        if len(settings) != 1 or not args.write_base.endswith(".toml"):
            ap.error("--write-base needs a .toml file and --only naming one setting")
        return write_base(settings[0], Path(args.write_base))
    root, logs = read_folder(args.dir, True)
    everything = logged_rows(root, logs)
    rows = fit_rows(everything)
    history = movements_made(everything)      # the sessions, also what the fit leaves out
    if not rows:
        print(f"{args.dir}: no distinct optimization movement with known gains", file=sys.stderr)
        return 2
    pairs = sorted({gains_si(r) for r in rows})
    unknown = set(rates) - {None} - {r["subject"] for r in rows}
    if unknown:
        print(f"--adaptation-rate: no logged subject {sorted(unknown)[0]!r}", file=sys.stderr)
        return 2
    logged = fit_time(rows)
    logged_by = fit_by_subject(rows)
    ci = {k: (c.ci_low, c.ci_high) for k, c in logged.slopes.items()}
    print(f"{len(rows)} movements, {len(pairs)} gain pairs; logged pooled K_y "
          f"{logged.slopes['K_y'].estimate:+.2f} [{ci['K_y'][0]:+.2f}, {ci['K_y'][1]:+.2f}], "
          f"B_y {logged.slopes['B_y'].estimate:+.2f} [{ci['B_y'][0]:+.2f}, {ci['B_y'][1]:+.2f}]"
          " s per Nm/rad, Nms/rad; by subject "
          + ", ".join(f"{s} {slopes(f)['K_y']:+.2f}/{slopes(f)['B_y']:+.2f}"
                      for s, f in logged_by.items()), file=sys.stderr)
    split = default_split(rows) if args.by_range else None
    if split is not None:
        below, n_above = split_fit(rows, split)
        print(f"logged over K_y <= {split:.3f} Nm/rad ({below.n} movements, {n_above} above): "
              + _range_text(slopes_ci(below)), file=sys.stderr)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, preset, human, constants in settings:
            t0 = time.perf_counter()
            cfg = load_config(preset, overrides=human)
            pop = population_with(constants, Path(tmp)) if constants else "healthy"
            at, units = simulation_units(cfg, rows, rates, history)
            pred = predict_gains(cfg, [u[0] for u in units], [u[1] for u in units], pop,
                                 n_subjects=args.subjects, seed=0,
                                 expected_stiffness=[u[2] for u in units] if rates else None)
            sim = [{**r, "T_total_sim": float(pred.T_total[i])} for r, i in zip(rows, at,
                                                                             strict=True)]
            pooled = slopes(fit_time(sim, "T_total_sim"))
            by = {s: slopes(f) for s, f in fit_by_subject(sim, "T_total_sim").items()}
            out = {"setting": label, "T_total_mean_s": float(np.mean(pred.T_total)),
                   "tau_rms_mean_Nm": float(np.mean(pred.tau_rms)),
                   "unstable_share": float(np.mean(pred.unstable_share)),
                   "pooled": pooled, "by_subject": by,
                   "pooled_inside_logged_ci": {k: bool(ci[k][0] <= v <= ci[k][1])
                                               for k, v in pooled.items()},
                   "seconds": round(time.perf_counter() - t0, 1)}
            if split is not None:
                out["below_split"] = {"K_y_max": split,
                                      "slopes": slopes_ci(split_fit(sim, split, "K_y",
                                                                    "T_total_sim")[0])}
            if args.pairs:
                out["subject_spread"] = subject_spread(pred, rows, at, ci, args.pairs)
            if rates:
                out["adaptation_rate"] = {str(k or "all"): v for k, v in rates.items()}
            results.append(out)
            if args.json:
                print(json.dumps(out), flush=True)
            else:
                print(f"{label:40} T {out['T_total_mean_s']:.2f} s, "
                      f"tau {out['tau_rms_mean_Nm']:.3f}"
                      f" Nm: K_y {pooled['K_y']:+.2f} B_y {pooled['B_y']:+.2f}; by subject "
                      + ", ".join(f"{s} {v['K_y']:+.2f}/{v['B_y']:+.2f}" for s, v in by.items())
                      + f" ({out['seconds']:.0f} s)", flush=True)
                if split is not None:
                    print(f"{'':40}   over K_y <= {split:.3f}: "
                          + _range_text(out["below_split"]["slopes"]), flush=True)
                if args.pairs:
                    print(_spread_text(out["subject_spread"]), flush=True)
    if args.grid:
        cross_validate(results, logged_by)
    if args.figure is not None and split is not None:
        plot_slopes_against_logs(results, slopes_ci(logged), slopes_ci(below), split,
                                 args.figure, {k: slopes_ci(f) for k, f in logged_by.items()})
        print(f"wrote {args.figure}", file=sys.stderr)
    return 0


def plot_slopes_against_logs(results: list[dict], pooled: dict, below: dict, split: float,
                             path: str, by_subject: dict[str, dict]) -> None:
    """Each setting's (K_y, B_y) slopes [s per Nm/rad, s per Nms/rad] as a point, pooled and
    over K_y <= ``split``, on the logged slopes' 95 % CI boxes (``term -> [estimate, low,
    high]``); red in both panels, numbered and listed beside the right one, the settings whose
    pooled slopes are inside the logged pooled CIs. A third panel: each setting's ``K_y``
    slope at the first logged subject's movements against at the second's, on the two
    subjects' own logged CIs (``by_subject``: subject -> the same form)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=(17.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 3)
    panels = ((axes[0], pooled, lambda o: (o["pooled"]["K_y"], o["pooled"]["B_y"]),
               "pooled (all movements)"),
              (axes[1], below, lambda o: (o["below_split"]["slopes"]["K_y"][0],
                                          o["below_split"]["slopes"]["B_y"][0]),
               f"over K_y <= {split:.3f} Nm/rad"))
    (k, k_lo, k_hi), (b, b_lo, b_hi) = pooled["K_y"], pooled["B_y"]
    fits = [o for o in results
            if k_lo <= o["pooled"]["K_y"] <= k_hi and b_lo <= o["pooled"]["B_y"] <= b_hi]
    for ax, logged, xy, title in panels:
        (k, k_lo, k_hi), (b, b_lo, b_hi) = logged["K_y"], logged["B_y"]
        ax.add_patch(Rectangle((k_lo, b_lo), k_hi - k_lo, b_hi - b_lo, color="0.85",
                               label="logged 95 % CI"))
        ax.plot([k], [b], "k*", ms=12, label="logged")
        for o in results:
            x, y = xy(o)
            fitted = o in fits
            ax.plot([x], [y], "o", color="C3" if fitted else "C0", ms=5)
            if fitted:
                ax.annotate(str(fits.index(o) + 1), (x, y), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.axhline(0, color="0.6", lw=0.5)
        ax.axvline(0, color="0.6", lw=0.5)
        ax.set(title=title, xlabel="T_total per Nm/rad of K_y [s]",
               ylabel="T_total per Nms/rad of B_y [s]")
    if len(by_subject) < 2:                  # one logged subject: no panel by subject
        axes[2].set_axis_off()
    else:
        _subject_panel(axes[2], results, fits, by_subject)
    axes[0].legend(loc="upper right", fontsize=7)
    if fits:
        axes[2].text(1.02, 1.0, "\n".join(f"{i + 1}: {o['setting']}"
                                           for i, o in enumerate(fits)),
                     transform=axes[2].transAxes, fontsize=7, va="top")
    fig.suptitle("Simulated slopes at the logged gains (red, numbered: pooled slopes inside "
                 "the logged pooled CIs)")
    fig.savefig(path, dpi=110)


def _subject_panel(ax, results: list[dict], fits: list[dict], by_subject: dict) -> None:
    """Each setting's ``K_y`` slope at the first logged subject's movements against at the
    second's, on the two subjects' logged CIs."""
    from matplotlib.patches import Rectangle

    (sx, lx), (sy, ly) = sorted(by_subject.items())[:2]
    ax.add_patch(Rectangle((lx["K_y"][1], ly["K_y"][1]), lx["K_y"][2] - lx["K_y"][1],
                           ly["K_y"][2] - ly["K_y"][1], color="0.85", label="logged 95 % CIs"))
    ax.plot([lx["K_y"][0]], [ly["K_y"][0]], "k*", ms=12, label="logged")
    lim = [min(0.0, *(o["by_subject"][s]["K_y"] for o in results for s in (sx, sy))) - 0.2,
           max(lx["K_y"][2], ly["K_y"][2],
               *(o["by_subject"][s]["K_y"] for o in results for s in (sx, sy))) + 0.2]
    ax.plot(lim, lim, color="0.6", lw=0.5, label="the same slope")
    for o in results:
        ax.plot([o["by_subject"][sx]["K_y"]], [o["by_subject"][sy]["K_y"]], "o",
                color="C3" if o in fits else "C0", ms=5)
    ax.set(title="K_y slope by subject", xlabel=f"at {sx}'s movements [s per Nm/rad]",
           ylabel=f"at {sy}'s movements [s per Nm/rad]")
    ax.legend(loc="upper left", fontsize=7)


def parse_rates(ap: argparse.ArgumentParser, values: list[str]) -> dict[str | None, float]:
    """``--adaptation-rate`` values (``B`` or ``SUBJECT=B``) as ``subject (None: every
    subject) -> b``; a usage error for a rate outside [0, 1] or not a number."""
    rates: dict[str | None, float] = {}
    for v in values:
        who, _, b = v.rpartition("=")
        try:
            rate = float(b)
        except ValueError:
            ap.error(f"--adaptation-rate {v}: not [SUBJECT=]B")
        if not 0.0 <= rate <= 1.0:
            ap.error(f"--adaptation-rate {v}: b must be within [0, 1]")
        rates[who or None] = rate
    return rates


def simulation_units(cfg, rows: list[dict], rates: dict[str | None, float],
                     history: list[dict]) -> tuple[list[int], list[tuple]]:
    """What is simulated for the logged ``rows``: the distinct ``(B_y, K_y, k_exp)``
    (``k_exp`` each movement's expected stiffness from its own session, eq. (A1),
    :func:`wristsim.riglogs.sessions.logged_expected_stiffness` over ``history``, every
    movement made, at its subject's rate in ``rates`` or the rate for all (key None); 0
    without one, so then the distinct gain pairs), and each row's index among them."""
    by_path: dict[str, float] = {}
    for subject in {r["subject"] for r in history}:
        rate = rates.get(subject, rates.get(None, 0.0))
        made = [r for r in history if r["subject"] == subject]
        cfg_s = cfg.with_overrides({"human.adaptation_rate": rate,
                                    "human.adaptation_retention": 1.0})
        by_path.update(zip((str(r["path"]) for r in made),
                           logged_expected_stiffness(cfg_s, made), strict=True))
    keys = [(*gains_si(r), by_path[str(r["path"])]) for r in rows]
    units = sorted(set(keys))
    index = {u: i for i, u in enumerate(units)}
    return [index[key] for key in keys], units


def subject_spread(pred, rows: list[dict], at: list[int], ci: dict, n_pairs: int) -> dict:
    """How much single simulated subjects differ: eq. (T1) on each simulated subject's own
    ``T_total`` at all the logged movements (``at``: each row's index in ``pred``): its
    ``K_y``, ``B_y`` slopes (median, quartiles, range); and on ``n_pairs`` random pairs of
    distinct simulated subjects, the first at the first logged subject's movements and the
    second at the other's (a two-subject pooled slope, as the logged one is: its median,
    central 95 % and the share of pairs with both slopes inside the logged CIs ``ci``). Pairs
    from ``numpy.random.default_rng(1)``."""
    T = pred.T_total_by_subject
    n = T.shape[1]

    def fit(columns: dict) -> dict[str, float]:
        sim = [{**r, "T_total_sim": float(T[i, columns[r["subject"]]])}
               for r, i in zip(rows, at, strict=True)]
        return slopes(fit_time(sim, "T_total_sim"))

    subjects = sorted({r["subject"] for r in rows})
    single = [fit(dict.fromkeys(subjects, j)) for j in range(n)]
    rng = np.random.default_rng(1)
    two = [fit(dict(zip(subjects, rng.choice(n, len(subjects), replace=False), strict=True)))
           for _ in range(n_pairs)]

    def summary(values: list[dict], term: str) -> dict[str, float]:
        x = np.array([v[term] for v in values])
        return {"median": float(np.median(x)), "q25": float(np.percentile(x, 25)),
                "q75": float(np.percentile(x, 75)), "p2.5": float(np.percentile(x, 2.5)),
                "p97.5": float(np.percentile(x, 97.5)), "min": float(x.min()),
                "max": float(x.max())}

    inside = np.mean([all(ci[k][0] <= v[k] <= ci[k][1] for k in ("K_y", "B_y")) for v in two])
    return {"n_subjects": n, "single": {t: summary(single, t) for t in ("K_y", "B_y")},
            "n_pairs": n_pairs, "pairs": {t: summary(two, t) for t in ("K_y", "B_y")},
            "pairs_inside_logged_ci": float(inside)}


def _spread_text(sp: dict) -> str:
    s, p = sp["single"], sp["pairs"]
    return (f"{'':40}   single subjects ({sp['n_subjects']}): K_y median {s['K_y']['median']:+.2f}"
            f", quartiles {s['K_y']['q25']:+.2f}..{s['K_y']['q75']:+.2f}, range "
            f"{s['K_y']['min']:+.2f}..{s['K_y']['max']:+.2f}; B_y median {s['B_y']['median']:+.2f}"
            f", quartiles {s['B_y']['q25']:+.2f}..{s['B_y']['q75']:+.2f}\n"
            f"{'':40}   {sp['n_pairs']} pairs: K_y {p['K_y']['median']:+.2f} "
            f"[{p['K_y']['p2.5']:+.2f}, {p['K_y']['p97.5']:+.2f}], B_y {p['B_y']['median']:+.2f} "
            f"[{p['B_y']['p2.5']:+.2f}, {p['B_y']['p97.5']:+.2f}] (median [central 95 %]); both "
            f"inside the logged CIs in {100 * sp['pairs_inside_logged_ci']:.0f} %")


def cross_validate(results: list[dict], logged_by: dict) -> None:
    """Fit on one subject (the setting nearest its logged slopes, chi-square in the logged
    SEs), predict the other: print both ways."""
    def chi2(out: dict, subject: str) -> float:
        f = logged_by[subject]
        return sum(((out["by_subject"][subject][k] - f.slopes[k].estimate) / f.slopes[k].se)
                   ** 2 for k in ("K_y", "B_y"))
    subjects = sorted(logged_by)
    for fit in subjects:
        for held in (s for s in subjects if s != fit):
            best = min(results, key=lambda o: chi2(o, fit))
            sim, lg = best["by_subject"][held], slopes(logged_by[held])
            print(f"fitted on {fit}: {best['setting']} (chi2 {chi2(best, fit):.2f}); "
                  f"{held} simulated K_y {sim['K_y']:+.2f} B_y {sim['B_y']:+.2f}, logged "
                  f"{lg['K_y']:+.2f} {lg['B_y']:+.2f} (chi2 {chi2(best, held):.1f})")


if __name__ == "__main__":
    raise SystemExit(main())
