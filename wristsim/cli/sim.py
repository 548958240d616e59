"""The simulator's commands: ``passivity``, ``zwidth``, ``subjects``, ``trial`` and ``probe``."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from wristsim.cli.common import (
    GAIN_RANGE,
    UsageError,
    add_command,
    add_subject_options,
    check_population,
    config_from_args,
    finite_float,
    gain_pairs,
    json_number,
    population_help,
    prepare_out_file,
    seed_int,
)
from wristsim.config import CRITERIA

__all__ = ["register"]


def _probe_progress(tick: int, n_ticks: int) -> None:
    """The energy probe's progress on stderr, ``probe:  12.3 % of N ticks``."""
    print(f"probe: {100 * tick / n_ticks:5.1f} % of {n_ticks} ticks", file=sys.stderr)


def cmd_passivity(args: argparse.Namespace) -> int:
    """Verdict and margin for each ``--gains B K`` pair."""
    from wristsim.passivity import MARGIN_UNITS, margin

    cfg = config_from_args(args)
    pairs = gain_pairs(args.gains)
    crit = args.criterion or cfg.passivity.criterion
    B, K = (np.array(v) for v in zip(*pairs, strict=True))
    worst = None
    if crit == "coupled":          # "passive" here is coupled-stable; which human is worst
        from wristsim.coupled import HUMAN_KEYS, coupled_verdict

        verdict = coupled_verdict(cfg, B, K)      # one search gives margin and worst human
        m, worst = verdict.margin, verdict.worst_human
    else:
        m = margin(cfg, B, K, crit)
    rows = [{"B": float(b), "K": float(k), "criterion": crit, "passive": bool(mi >= 0),
             "margin": json_number(mi)} for b, k, mi in zip(B, K, m, strict=True)]
    if worst is not None:
        for r, h in zip(rows, worst, strict=True):
            r["worst_human"] = {name: float(v) for (name, _, _), v in
                                zip(HUMAN_KEYS, h, strict=True)}
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    unit = MARGIN_UNITS[crit]
    print(f"criterion: {crit}   margin unit: {unit}")
    print(f"{'B [Nms/rad]':>12} {'K [Nm/rad]':>12} {'passive':>8} {'margin':>12}"
          + ("  worst human (J_hand, K_grip, B_grip, K_wrist, B_wrist; SI)"
             if crit == "coupled" else ""))
    for r in rows:
        mtxt = "unstable" if r["margin"] is None else f"{r['margin']:.4g}"
        human = ("  " + ", ".join(f"{v:.4g}" for v in r["worst_human"].values())
                 if "worst_human" in r else "")
        print(f"{r['B']:>12.4g} {r['K']:>12.4g} {'yes' if r['passive'] else 'NO':>8} "
              f"{mtxt:>12}{human}")
    return 0


def cmd_zwidth(args: argparse.Namespace) -> int:
    """The Z-width figure (paper's Fig. 3 plus criteria comparison) and its CSV."""
    from wristsim.plots.zwidth import write_curves_csv, zwidth_figure

    cfg = config_from_args(args)
    crit = args.criterion or "paper"
    out = prepare_out_file(args.out, (".png",))
    overlay = None
    if args.empirical:
        from wristsim.sim.probe import probe_grid  # the simulator's energy probe

        overlay = probe_grid(cfg, np.random.default_rng(args.seed),
                             progress=None if args.quiet else _probe_progress)
    panels = zwidth_figure(cfg, out, crit, overlay=overlay)
    csv_path = out.with_suffix(".csv")
    write_curves_csv(csv_path, panels)
    print(f"wrote {out} and {csv_path}")
    for curve in panels[1]:
        z = curve.region
        finite = z.B_min[np.isfinite(z.B_min)]
        span = (f"B_min from {finite.min():.3g} to {finite.max():.3g} Nms/rad"
                if finite.size else "no passive gains on the grid")
        print(f"  {z.criterion:>8}: {span} over K in [{z.K[0]:.3g}, {z.K[-1]:.3g}] Nm/rad")
    return 0


def cmd_subjects(args: argparse.Namespace) -> int:
    """Print N sampled subjects of a population as a table."""
    from wristsim.sim.populations import load_population, sample_subjects
    from wristsim.sim.subjects import subjects_table

    config_from_args(args)
    if args.n < 1:
        raise UsageError("--n must be >= 1")
    pop = load_population(check_population(args.population))
    subjects = sample_subjects(np.random.default_rng(args.seed), args.n, pop)
    print(f"population {pop.name!r} ({pop.description}); n = {args.n}, seed = {args.seed}")
    print(subjects_table(subjects))
    return 0


def cmd_trial(args: argparse.Namespace) -> int:
    """Simulate one movement per world with the given gains and print its metrics."""
    from wristsim.passivity import is_passive
    from wristsim.sim.movements import run_movements
    from wristsim.sim.populations import sample_subjects

    cfg = config_from_args(args)
    ((B, K),) = gain_pairs([args.gains])
    if args.n < 1:
        raise UsageError("--n must be >= 1")
    subjects = sample_subjects(np.random.default_rng(args.subject_seed), args.n,
                               check_population(args.population))
    result = run_movements(cfg, B, K, subjects, np.random.default_rng(args.seed),
                           record=False)
    passive = bool(is_passive(cfg, B, K))
    rows = result.metrics.as_records()
    for i, r in enumerate(rows):
        r.update({"world": i, "B": B, "K": K, "passive": passive})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"B = {B:g} Nms/rad, K = {K:g} Nm/rad: {'passive' if passive else 'NOT passive'} "
          f"under the '{cfg.passivity.criterion}' criterion; population {args.population}")
    print(f"{'world':>5} {'tau_rms [Nm]':>13} {'T_total [s]':>12} {'unstable':>9}  reason")
    for r in rows:
        print(f"{r['world']:>5} {r['tau_rms']:>13.4f} {r['T_total']:>12.2f} "
              f"{'yes' if r['unstable'] else 'no':>9}  {r['reason'] or '-'}")
    return 0


def cmd_probe(args: argparse.Namespace) -> int:
    """Energy absorbed by the simulated robot under imposed sinusoidal port motion."""
    from wristsim.sim.probe import probe

    cfg = config_from_args(args)
    pairs = gain_pairs(args.gains)
    if args.velocity_amplitude is not None:
        return _probe_velocity(args, cfg, pairs)
    if args.friction is not None:
        raise UsageError("--friction needs --velocity-amplitude V (rad/s)")
    B, K = (np.array(v) for v in zip(*pairs, strict=True))
    res = probe(cfg, B, K, rng=np.random.default_rng(args.seed),
                progress=None if args.json else _probe_progress)
    rows = []
    for i in range(B.size):
        rows.append({"B": float(B[i]), "K": float(K[i]),
                     "min_mean_power": float(res.min_mean_power[i]),
                     "passive": bool(res.passive[i]),
                     "frequencies_rad_s": [float(x) for x in res.w[i]],
                     "re_z_measured": [float(x) for x in res.re_z[i]],
                     "re_z_predicted": [float(x) for x in res.re_z_predicted[i]],
                     "saturated": bool(res.saturated[i].any())})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        print(f"B = {r['B']:g} Nms/rad, K = {r['K']:g} Nm/rad: "
              f"{'absorbs energy at every probe frequency' if r['passive'] else 'GENERATES energy'}"
              f" (min mean power {r['min_mean_power']:.3g} W"
              f"{', drive saturated' if r['saturated'] else ''})")
        print(f"  {'w [rad/s]':>10} {'Re Z sim':>10} {'Re Z_T':>10}   [Nms/rad]")
        for w, zs, zp in zip(r["frequencies_rad_s"], r["re_z_measured"], r["re_z_predicted"],
                             strict=True):
            print(f"  {w:>10.3g} {zs:>10.4f} {zp:>10.4f}")
    return 0


def _probe_velocity(args: argparse.Namespace, cfg, pairs) -> int:
    """``probe --velocity-amplitude V``: the time-domain check with friction in the loop
    (:mod:`wristsim.friction_passivity`), and the MuJoCo probe at ``V`` beside the fast
    version on the same motion (:mod:`wristsim.friction`)."""
    from wristsim.cli.probe_velocity import velocity_rows, write_velocity_rows

    V = args.velocity_amplitude
    v_top = np.pi * cfg.control.rate_hz * cfg.rig.range_of_motion
    if not 0 < V <= v_top:
        raise UsageError(f"--velocity-amplitude {V:g}: must be > 0 and at most {v_top:.4g} rad/s "
                         "(the fastest sinusoid below the controller's Nyquist frequency "
                         f"within the stops, +-{cfg.rig.range_of_motion:g} rad)")
    rows = velocity_rows(cfg, pairs, V, args.friction or "coulomb",
                         progress=None if args.json else _probe_progress)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        write_velocity_rows(rows, cfg)
    return 0


#: The help line of ``--gains B K``.
GAINS_HELP = (f"B_y [Nms/rad] and K_y [Nm/rad], each in [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]"
              " (a wider range is refused, not computed)")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add the simulator's commands to the ``wristsim`` command line."""
    p = add_command(sub, handlers, "passivity", cmd_passivity,
                    help="passivity verdict and margin of admittance gains")
    p.add_argument("--gains", nargs=2, action="append", metavar=("B", "K"),
                   help=GAINS_HELP + " (repeatable)")
    p.add_argument("--criterion", choices=CRITERIA,
                   help="default: passivity.criterion of the config")
    p.add_argument("--json", action="store_true", help="print a JSON list")

    p = add_command(sub, handlers, "zwidth", cmd_zwidth,
                    help="Z-width figure (PNG) and curves (CSV)")
    p.add_argument("--criterion", choices=CRITERIA,
                   help="criterion of the first panel (default: paper, eq. 4)")
    p.add_argument("--out", default="zwidth.png", help="PNG path; the CSV goes beside it")
    p.add_argument("--empirical", action="store_true",
                   help="overlay the simulator's energy probe on a gain grid")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the probe's sensor noise (integer >= 0)")

    p = add_command(sub, handlers, "subjects", cmd_subjects,
                    help="sample subjects of a population and print them")
    p.add_argument("--n", type=int, default=10, help="number of subjects")
    p.add_argument("--seed", type=seed_int, default=1,
                   help="seed of the subject generator (integer >= 0)")
    p.add_argument("--population", default="healthy",
                   help=population_help("population to sample (default healthy)"))

    p = add_command(sub, handlers, "trial", cmd_trial,
                    help="simulate movements with fixed admittance gains")
    p.add_argument("--gains", nargs=2, required=True, metavar=("B", "K"), help=GAINS_HELP)
    add_subject_options(p, seed_default=0, seed_help="seed of sensor and motor noise")
    p.add_argument("--n", type=int, default=1, help="worlds (subjects), run as one batch")
    p.add_argument("--json", action="store_true", help="print a JSON list, one object per world")

    p = add_command(sub, handlers, "probe", cmd_probe,
                    help="empirical passivity: energy under imposed port motion")
    p.add_argument("--gains", nargs=2, action="append", metavar=("B", "K"),
                   help=GAINS_HELP + " (repeatable)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list with keys B, K, min_mean_power, passive, ...")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="seed of the sensor noise (integer >= 0)")
    p.add_argument("--velocity-amplitude", type=finite_float, metavar="V",
                   help="rad/s: passive for every sinusoid of velocity amplitude <= V within "
                        "the stops, with the Coulomb friction in the loop (time-domain check, "
                        "ideal sensors), and the MuJoCo probe at V beside it")
    p.add_argument("--friction", choices=("coulomb", "equivalent", "off"),
                   help="with --velocity-amplitude: the friction in the loop (default), its "
                        "describing-function equivalent b + 4 F_c/(pi v), or none")
