"""The paper at scale: Table I over every subject of a sweep, with 95 % bootstrap CIs.

The unit of replication is the subject: for each stage (the paper's Table I rows, per
population and, for the constrained and penalty modes, per criterion) a subject contributes
the mean ``tau_rms`` [Nm] and ``T_total`` [s] of its stage movements (pooled over its seeds),
and the relative change of that mean against its own fixed benchmark [%]. The table gives the
mean over subjects and its 95 % percentile-bootstrap interval (subjects resampled with
replacement, :func:`wristsim.table1.subject_ci_row`, from one seeded generator).

Rates: for every population, mode and run criterion, the share of all movements whose gains
each criterion (``paper``, ``exact``, ``sampled``) calls non-passive, and of those that went
unstable, with the same subject bootstrap. Only the paper's NSGA-II runs enter Table I and
the rates (the other optimizers are compared by :mod:`optim.scale.methods`).

Figures: Fig. 5 (mean measured torque profile per stage over subjects, CI band) and Fig. 6
(gains and metrics per generation over subjects, CI bands), one pair per population
(:mod:`wristsim.plots.fig5`, :mod:`wristsim.plots.fig6`). Stage movements whose trace the
sweep should have kept but the ledger lacks are counted and named in the figure's panels and
under the table.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger, LedgerError
from optim.scale.spec import SweepError, SweepSpec
from wristsim.config import CRITERIA, Config, criterion_matters
from wristsim.passivity import margin
from wristsim.plots.fig5 import Profiles, fig5, resample
from wristsim.plots.fig6 import Group, Panel, ci_curves, fig6
from wristsim.table1 import (
    METRICS,
    Column,
    Stage,
    bootstrap_mean_ci,
    markdown_table,
    paper_stages,
    subject_ci_row,
    unit_means,
    write_csv,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["TABLE_COLUMNS", "fig5_panels", "fig6_panels", "rates_rows", "sweep_stages",
           "table_rows", "write_report"]


def _load(ledger: Ledger) -> tuple[SweepSpec, Config, dict[int, dict], list[dict]]:
    meta = ledger.sweep_meta()
    if "spec" not in meta:
        raise SweepError(f"{ledger.path.parent} is not a sweep folder: its ledger holds no "
                         "sweep")
    spec = SweepSpec(**meta["spec"])
    cfg = Config.from_dict(meta["config"])
    runs = ledger.sweep_runs()
    # only subjects whose every run finished (a sweep stopped early reports whole subjects)
    status = {r["id"]: r["status"] for r in ledger.runs()}
    incomplete = {(k["population"], k["subject"]) for rid, k in runs.items()
                  if status.get(rid) != "finished"}
    rows = [e for e in ledger.evaluations() if e["run_id"] in runs
            and (runs[e["run_id"]]["population"], runs[e["run_id"]]["subject"]) not in incomplete]
    for e in rows:
        e.update({k: runs[e["run_id"]][k] for k in ("population", "subject", "seed", "mode",
                                                     "criterion", "optimizer")})
    return spec, cfg, runs, rows


def sweep_stages(spec: SweepSpec) -> tuple[Stage, ...]:
    """The at-scale Table I rows (:func:`wristsim.table1.paper_stages`): the benchmark, and
    the first and last generation of NSGA-II per mode and, where it matters, criterion."""
    modes = [m for m in spec.modes if m == "fixed" or "nsga2" in spec.optimizers]
    return paper_stages(modes=modes, criteria=spec.criteria)


def _paper_runs(rows: list[dict], population: str) -> list[dict]:
    """The population's movements of the benchmark and the paper's NSGA-II runs."""
    return [e for e in rows if e["population"] == population
            and e["optimizer"] in ("fixed", "nsga2")]


def _subjects(rows: list[dict], population: str) -> list[int]:
    return sorted({e["subject"] for e in rows if e["population"] == population})


def table_rows(spec: SweepSpec, rows: list[dict], rng: np.random.Generator,
               n_boot: int = 2000) -> list[dict[str, Any]]:
    """Table I at scale: per population and stage, mean over subjects with 95 % CIs
    (:func:`wristsim.table1.subject_ci_row`; change against each subject's benchmark)."""
    out = []
    benchmark = Stage("No optimization", "fixed", "first")
    for pop in spec.populations:
        subjects = _subjects(rows, pop)
        recs = _paper_runs(rows, pop)
        fixed = [recs[i] for i in benchmark.select(recs)]
        base = {k: unit_means(fixed, k, subjects) for k in METRICS} if fixed else None
        for stage in sweep_stages(spec):
            out.append({"population": pop,
                        **subject_ci_row(stage, recs, subjects, rng, n_boot, base)})
    return out


def _margins(cfg: Config, rows: list[dict]) -> dict[str, np.ndarray]:
    """Every movement's margin under every criterion (computed once per distinct gain pair)."""
    BK = np.array([[e["B"], e["K"]] for e in rows]).reshape(-1, 2)
    uniq, inv = np.unique(BK, axis=0, return_inverse=True)
    return {c: margin(cfg, uniq[:, 0], uniq[:, 1], c)[inv.ravel()] if len(uniq) else
            np.zeros(0) for c in CRITERIA}


def rates_rows(spec: SweepSpec, cfg: Config, rows: list[dict], rng: np.random.Generator,
               n_boot: int = 2000) -> list[dict[str, Any]]:
    """Per population, mode and run criterion: non-passive rates under each criterion and the
    unstable rate over all movements [%], mean over subjects with 95 % CIs."""
    nsga = [e for e in rows if e["optimizer"] in ("fixed", "nsga2")]
    margins = _margins(cfg, nsga)
    for i, e in enumerate(nsga):
        e["_np"] = {c: bool(margins[c][i] < 0) for c in CRITERIA}
    out = []
    for pop in spec.populations:
        subjects = _subjects(rows, pop)
        groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
        for e in nsga:
            if e["population"] == pop:
                crit = e["criterion"] if criterion_matters(e["mode"]) else "-"
                groups[(e["mode"], crit)].append(e)
        for (mode, crit) in sorted(groups, key=lambda k: (spec.modes.index(k[0]), k[1])):
            sel = groups[(mode, crit)]
            r: dict[str, Any] = {"population": pop, "mode": mode, "run_criterion": crit,
                                 "movements": len(sel)}
            for c in CRITERIA:
                pct = [{"subject": e["subject"], "v": 100.0 * e["_np"][c]} for e in sel]
                m, lo, hi = bootstrap_mean_ci(unit_means(pct, "v", subjects), rng, n_boot)
                r[f"non_passive_{c}_pct"], r[f"non_passive_{c}_lo"], r[f"non_passive_{c}_hi"] \
                    = float(m), float(lo), float(hi)
            pct = [{"subject": e["subject"], "v": 100.0 * e["unstable"]} for e in sel]
            m, lo, hi = bootstrap_mean_ci(unit_means(pct, "v", subjects), rng, n_boot)
            r["unstable_pct"], r["unstable_lo"], r["unstable_hi"] = float(m), float(lo), float(hi)
            out.append(r)
    return out


def _ci(m: float, lo: float, hi: float, fmt: str) -> str:
    return f"{m:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _change(r: dict[str, Any], key: str) -> str:
    if f"{key}_change_pct" not in r:
        return "-"
    return _ci(r[f"{key}_change_pct"], r[f"{key}_change_lo"], r[f"{key}_change_hi"],
               "+.1f") + " %"


#: The columns of ``table1_ci.md``.
TABLE_COLUMNS: tuple[Column, ...] = (
    Column("population", lambda r: r["population"]),
    Column("stage", lambda r: r["stage"]),
    Column("subjects", lambda r: str(r["subjects"])),
    Column("tau_rms [Nm]", lambda r: _ci(r["tau_rms_mean"], r["tau_rms_lo"], r["tau_rms_hi"],
                                         ".4f")),
    Column("change", lambda r: _change(r, "tau_rms")),
    Column("T_total [s]", lambda r: _ci(r["T_total_mean"], r["T_total_lo"], r["T_total_hi"],
                                        ".2f")),
    Column("change", lambda r: _change(r, "T_total")),
    Column("non-passive", lambda r: f"{r['non_passive']} of {r['movements']}"),
    Column("unstable", lambda r: f"{r['unstable']} of {r['movements']}"),
)


def _table_md(rows: list[dict], spec: SweepSpec, notes: Sequence[str] = ()) -> str:
    n = ", ".join(f"{p}: {max((r['subjects'] for r in rows if r['population'] == p), default=0)}"
                  for p in spec.populations)
    head = (f"Table I at scale: simulated subjects with every run finished ({n}; the sweep "
            f"specifies {spec.subjects} per population), "
            f"{spec.seeds} seed(s) each, {spec.generations} generations x {spec.pop} "
            "individuals; mean over subjects of each subject's stage mean, [95 % bootstrap "
            "CI]; change against the subject's own fixed benchmark.")
    return "\n".join([head, "", markdown_table(rows, TABLE_COLUMNS),
                      *(["", *notes] if notes else [])])


def _rates_md(rows: list[dict]) -> str:
    columns = [Column("population", lambda r: r["population"]),
               Column("mode", lambda r: r["mode"]),
               Column("run criterion", lambda r: r["run_criterion"]),
               Column("movements", lambda r: str(r["movements"]))]
    columns += [Column(f"non-passive ({c})",
                       lambda r, c=c: _ci(r[f"non_passive_{c}_pct"], r[f"non_passive_{c}_lo"],
                                          r[f"non_passive_{c}_hi"], ".1f")) for c in CRITERIA]
    columns.append(Column("unstable", lambda r: _ci(r["unstable_pct"], r["unstable_lo"],
                                                    r["unstable_hi"], ".1f")))
    return ("Movements whose gains each criterion calls non-passive, and unstable movements, "
            "per mode and run criterion (the boundary the constrained run was held to), "
            "[95 % bootstrap CI over subjects], in % of all the mode's movements.\n\n"
            + markdown_table(rows, columns))


def fig6_panels(log: bool) -> tuple[Panel, ...]:
    """Fig. 6 at scale: one panel per metric, CI bands over subjects; the gains on log axes
    when the search is (``optim.log_scale``)."""
    return (
        Panel(("B",), "$B_y$ [Nms/rad]", log=log, legend=True),
        Panel(("K",), "$K_y$ [Nm/rad]", log=log),
        Panel(("tau_rms",), r"$\tau_{rms}$ [Nm]"),
        Panel(("T_total",), "$T_{total}$ [s]"),
    )


def _fig6_groups(spec: SweepSpec, rows: list[dict], pop: str, rng: np.random.Generator,
                 n_boot: int) -> list[Group]:
    """One group per NSGA-II mode and criterion: per generation, the mean over subjects with
    its CI (:func:`wristsim.plots.fig6.ci_curves`)."""
    groups = []
    subjects = _subjects(rows, pop)
    gens = np.arange(1, spec.generations + 1)
    for mode, crit in [("unconstrained", None), *[("constrained", c) for c in spec.criteria],
                       *[("penalty", c) for c in spec.criteria]]:
        if mode not in spec.modes or "nsga2" not in spec.optimizers:
            continue
        sel = [e for e in rows if e["population"] == pop and e["mode"] == mode
               and e["optimizer"] == "nsga2" and (crit is None or e["criterion"] == crit)]
        if sel:
            groups.append(Group(mode if crit is None else f"{mode} ({crit})",
                                ci_curves(sel, ("B", "K", "tau_rms", "T_total"), subjects,
                                          gens, rng, n_boot)))
    return groups


def fig5_panels(ledger: Ledger, spec: SweepSpec, rows: list[dict], pop: str,
                horizon_s: float = 8.0) -> dict[str, Profiles]:
    """Per stage with movements, the stored torque traces of its movements on the grid of
    the first one's period up to ``horizon_s`` [s]; :attr:`Profiles.missing` counts the
    movements whose trace the ledger lacks (``{}`` if the sweep kept no traces)."""
    if spec.traces == "none":
        return {}
    recs = _paper_runs(rows, pop)
    panels = {}
    for stage in sweep_stages(spec):
        sel = [recs[i] for i in stage.select(recs)]
        if not sel:
            continue
        series, who, missing, t_grid = [], [], 0, np.zeros(0)
        for e in sel:
            try:
                tr = ledger.trace(e["run_id"], e["generation"], e["individual"])
            except LedgerError:         # not stored: counted, and said where it shows
                missing += 1
                continue
            if not series:
                T = float(tr["t"][1] - tr["t"][0]) if tr["t"].size > 1 else 0.01
                t_grid = np.arange(0.0, horizon_s, T)
            series.append(resample(tr["t"], tr["tau_meas"], t_grid))
            who.append(e["subject"])
        panels[stage.label] = Profiles(t_grid, np.array(series).reshape(len(series),
                                                                        t_grid.size),
                                       tuple(who), missing)
    return panels


def write_report(src: Path, out: Path, n_boot: int = 2000, seed: int = 0,
                 figures: dict[str, Figure] | None = None) -> dict[str, Path]:
    """Table I with CIs, the rates table, Figs. 5 and 6 with CI bands, from a sweep's ledger.

    ``seed`` seeds the one generator every bootstrap resample is drawn from (in this order:
    Table I, the rates, then per population Fig. 6 and Fig. 5). Writes
    ``table1_ci.md``/``.csv``, ``rates.md``/``.csv``, ``fig5_ci_<population>.png`` and
    ``fig6_ci_<population>.png`` to ``out``; missing traces are noted under the table. A
    ``figures`` dict given receives the figures drawn (keys ``fig6_<population>``,
    ``fig5_<population>``, as in the returned files).
    """
    figures = {} if figures is None else figures
    rng = np.random.default_rng(seed)
    with Ledger(src / LEDGER_NAME, create=False) as ledger:
        spec, cfg, _, rows = _load(ledger)
        if not rows:
            raise SweepError(f"{src}: no subject has finished all its runs yet")
        table = table_rows(spec, rows, rng, n_boot)
        rates = rates_rows(spec, cfg, rows, rng, n_boot)
        files = {"table1_ci.md": out / "table1_ci.md", "table1_ci.csv": out / "table1_ci.csv",
                 "rates.md": out / "rates.md", "rates.csv": out / "rates.csv"}
        notes = []
        for pop in spec.populations:
            groups = _fig6_groups(spec, rows, pop, rng, n_boot)
            if groups:
                p = files[f"fig6_{pop}"] = out / f"fig6_ci_{pop}.png"
                n = len(_subjects(rows, pop))
                figures[f"fig6_{pop}"] = fig6(
                    {"": groups}, fig6_panels(cfg.optim.log_scale), p, band=True,
                    title=f"{pop}: {n} subjects, mean over subjects per generation, 95 % "
                          "bootstrap CI")
            panels = fig5_panels(ledger, spec, rows, pop)
            if panels:
                p = files[f"fig5_{pop}"] = out / f"fig5_ci_{pop}.png"
                figures[f"fig5_{pop}"] = fig5(panels, p, spread="ci", rng=rng,
                                              n_boot=min(n_boot, 500),
                                              title=f"{pop}: measured torque per stage")
                missing = sum(q.missing for q in panels.values())
                if missing:
                    total = missing + sum(q.n for q in panels.values())
                    notes.append(f"Fig. 5 ({pop}): {missing} of {total} stage movements have "
                                 "no stored trace; the torque profiles leave them out.")
    files["table1_ci.md"].write_text(_table_md(table, spec, notes) + "\n")
    write_csv(files["table1_ci.csv"], table)
    files["rates.md"].write_text(_rates_md(rates) + "\n")
    write_csv(files["rates.csv"], rates)
    return files
