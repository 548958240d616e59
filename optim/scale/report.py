"""The paper at scale: Table I over every subject of a sweep, with 95 % bootstrap CIs.

The unit of replication is the subject: for each stage (the paper's Table I rows, per
population and, for the constrained and penalty modes, per criterion) a subject contributes
the mean ``tau_rms`` [Nm] and ``T_total`` [s] of its stage movements (pooled over its seeds),
and the relative change of that mean against its own fixed benchmark [%]. The table gives the
mean over subjects and its 95 % percentile-bootstrap interval (subjects resampled with
replacement, :func:`optim.paper.report.bootstrap_mean_ci`, from one seeded generator).

Rates: for every population, mode and run criterion, the share of all movements whose gains
each criterion (``paper``, ``exact``, ``sampled``) calls non-passive, and of those that went
unstable, with the same subject bootstrap. Only the paper's NSGA-II runs enter Table I and
the rates (the other optimizers are compared by :mod:`optim.scale.methods`).

Figures: Fig. 5 (mean measured torque profile per stage over subjects, CI band) and Fig. 6
(gains and metrics per generation over subjects, CI bands), one pair per population.
"""

from __future__ import annotations

import csv
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger
from optim.paper.report import bootstrap_mean_ci, ci_generation_figure, ci_torque_figure
from optim.scale.sweep import SweepError, SweepSpec, sweep_runs
from wristsim.config import CRITERIA, Config
from wristsim.passivity import margin

__all__ = ["rates_rows", "sweep_stages", "table_rows", "write_report"]


def _load(ledger: Ledger) -> tuple[SweepSpec, Config, dict[int, dict], list[dict]]:
    meta = {k: v for k, v in ledger.db.execute("SELECT key, value FROM sweep_meta")}
    import json

    spec = SweepSpec(**json.loads(meta["spec"]))
    cfg = Config.from_dict(json.loads(meta["config"]))
    runs = sweep_runs(ledger)
    # only subjects whose every run finished (a sweep stopped early reports whole subjects)
    status = dict(ledger.db.execute("SELECT id, status FROM runs").fetchall())
    incomplete = {(k["population"], k["subject"]) for rid, k in runs.items()
                  if status.get(rid) != "finished"}
    rows = [e for e in ledger.evaluations() if e["run_id"] in runs
            and (runs[e["run_id"]]["population"], runs[e["run_id"]]["subject"]) not in incomplete]
    for e in rows:
        e.update({k: runs[e["run_id"]][k] for k in ("population", "subject", "seed", "mode",
                                                     "criterion", "optimizer")})
    return spec, cfg, runs, rows


def sweep_stages(spec: SweepSpec) -> list[tuple[str, str, str | None, bool]]:
    """``(label, mode, criterion or None, last generation?)`` of the at-scale Table I rows."""
    out: list[tuple[str, str, str | None, bool]] = []
    if "fixed" in spec.modes:
        out.append(("No optimization", "fixed", None, False))
    if "unconstrained" in spec.modes and "nsga2" in spec.optimizers:
        out += [("1st gen. unconstrained", "unconstrained", None, False),
                ("last gen. unconstrained", "unconstrained", None, True)]
    for mode in ("constrained", "penalty"):
        if mode in spec.modes and "nsga2" in spec.optimizers:
            for crit in spec.criteria:
                tag = f"{mode} ({crit})" if len(spec.criteria) > 1 or mode == "penalty" \
                    else mode
                out += [(f"1st gen. {tag}", mode, crit, False),
                        (f"last gen. {tag}", mode, crit, True)]
    return out


def _stage_rows(rows: list[dict], spec: SweepSpec, population: str, mode: str,
                crit: str | None, last: bool) -> list[dict]:
    gen = 1 if mode == "fixed" or not last else spec.generations
    return [e for e in rows if e["population"] == population and e["mode"] == mode
            and e["optimizer"] in ("fixed", "nsga2") and e["generation"] == gen
            and (crit is None or e["criterion"] == crit)]


def _subjects(rows: list[dict], population: str) -> list[int]:
    return sorted({e["subject"] for e in rows if e["population"] == population})


def _per_subject(rows: list[dict], key: str, subjects: list[int]) -> np.ndarray:
    by: dict[int, list[float]] = defaultdict(list)
    for e in rows:
        by[e["subject"]].append(float(e[key]))
    return np.array([np.mean(by[s]) if by[s] else np.nan for s in subjects])


def table_rows(spec: SweepSpec, rows: list[dict], rng: np.random.Generator,
               n_boot: int = 2000) -> list[dict[str, Any]]:
    """Table I at scale: per population and stage, mean over subjects with 95 % CIs."""
    out = []
    for pop in spec.populations:
        subjects = _subjects(rows, pop)
        fixed = _stage_rows(rows, spec, pop, "fixed", None, False)
        base = {k: _per_subject(fixed, k, subjects) for k in ("tau_rms", "T_total")}
        for label, mode, crit, last in sweep_stages(spec):
            sel = _stage_rows(rows, spec, pop, mode, crit, last)
            r: dict[str, Any] = {"population": pop, "stage": label, "subjects":
                                 len({e["subject"] for e in sel}), "movements": len(sel)}
            for key in ("tau_rms", "T_total"):
                per = _per_subject(sel, key, subjects)
                m, lo, hi = bootstrap_mean_ci(per, rng, n_boot)
                r[f"{key}_mean"], r[f"{key}_lo"], r[f"{key}_hi"] = float(m), float(lo), float(hi)
                if fixed:
                    m, lo, hi = bootstrap_mean_ci(100.0 * (per / base[key] - 1.0), rng, n_boot)
                    r[f"{key}_change_pct"], r[f"{key}_change_lo"], r[f"{key}_change_hi"] = (
                        float(m), float(lo), float(hi))
            r["non_passive"] = sum(not e["passive"] for e in sel)
            r["unstable"] = sum(e["unstable"] for e in sel)
            out.append(r)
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
                once = e["mode"] in ("fixed", "unconstrained")
                groups[(e["mode"], "-" if once else e["criterion"])].append(e)
        for (mode, crit) in sorted(groups, key=lambda k: (spec.modes.index(k[0]), k[1])):
            sel = groups[(mode, crit)]
            r: dict[str, Any] = {"population": pop, "mode": mode, "run_criterion": crit,
                                 "movements": len(sel)}
            for c in CRITERIA:
                for e in sel:
                    e["_v"] = 100.0 * e["_np"][c]
                m, lo, hi = bootstrap_mean_ci(_per_subject(sel, "_v", subjects), rng, n_boot)
                r[f"non_passive_{c}_pct"], r[f"non_passive_{c}_lo"], r[f"non_passive_{c}_hi"] \
                    = float(m), float(lo), float(hi)
            for e in sel:
                e["_v"] = 100.0 * e["unstable"]
            m, lo, hi = bootstrap_mean_ci(_per_subject(sel, "_v", subjects), rng, n_boot)
            r["unstable_pct"], r["unstable_lo"], r["unstable_hi"] = float(m), float(lo), float(hi)
            out.append(r)
    return out


def _ci(m: float, lo: float, hi: float, fmt: str) -> str:
    return f"{m:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _table_md(rows: list[dict], spec: SweepSpec) -> str:
    n = ", ".join(f"{p}: {max((r['subjects'] for r in rows if r['population'] == p), default=0)}"
                  for p in spec.populations)
    lines = [f"Table I at scale: simulated subjects with every run finished ({n}; the sweep "
             f"specifies {spec.subjects} per population), "
             f"{spec.seeds} seed(s) each, {spec.generations} generations x {spec.pop} "
             "individuals; mean over subjects of each subject's stage mean, [95 % bootstrap "
             "CI]; change against the subject's own fixed benchmark.", "",
             "| population | stage | subjects | tau_rms [Nm] | change | T_total [s] | change | "
             "non-passive | unstable |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ch = [(_ci(r[f"{k}_change_pct"], r[f"{k}_change_lo"], r[f"{k}_change_hi"], "+.1f")
               + " %") if f"{k}_change_pct" in r else "-" for k in ("tau_rms", "T_total")]
        lines.append(f"| {r['population']} | {r['stage']} | {r['subjects']} | "
                     f"{_ci(r['tau_rms_mean'], r['tau_rms_lo'], r['tau_rms_hi'], '.4f')} | "
                     f"{ch[0]} | {_ci(r['T_total_mean'], r['T_total_lo'], r['T_total_hi'], '.2f')}"
                     f" | {ch[1]} | {r['non_passive']} of {r['movements']} | "
                     f"{r['unstable']} of {r['movements']} |")
    return "\n".join(lines)


def _rates_md(rows: list[dict]) -> str:
    lines = ["Movements whose gains each criterion calls non-passive, and unstable movements, "
             "per mode and run criterion (the boundary the constrained run was held to), "
             "[95 % bootstrap CI over subjects], in % of all the mode's movements.", "",
             "| population | mode | run criterion | movements | non-passive (paper) | "
             "non-passive (exact) | non-passive (sampled) | unstable |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [_ci(r[f"non_passive_{c}_pct"], r[f"non_passive_{c}_lo"],
                     r[f"non_passive_{c}_hi"], ".1f") for c in CRITERIA]
        lines.append(f"| {r['population']} | {r['mode']} | {r['run_criterion']} | "
                     f"{r['movements']} | " + " | ".join(cells) + " | "
                     + _ci(r["unstable_pct"], r["unstable_lo"], r["unstable_hi"], ".1f") + " |")
    return "\n".join(lines)


def _write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["empty"])
        w.writeheader()
        w.writerows(rows)


def _fig6_curves(spec: SweepSpec, rows: list[dict], pop: str, rng: np.random.Generator,
                 n_boot: int) -> dict[str, dict[str, tuple]]:
    curves: dict[str, dict[str, tuple]] = {}
    subjects = _subjects(rows, pop)
    gens = np.arange(1, spec.generations + 1)
    for mode, crit in [("unconstrained", None), *[("constrained", c) for c in spec.criteria],
                       *[("penalty", c) for c in spec.criteria]]:
        if mode not in spec.modes or "nsga2" not in spec.optimizers:
            continue
        sel = [e for e in rows if e["population"] == pop and e["mode"] == mode
               and e["optimizer"] == "nsga2" and (crit is None or e["criterion"] == crit)]
        if not sel:
            continue
        label = mode if crit is None else f"{mode} ({crit})"
        curves[label] = {}
        for metric in ("B", "K", "tau_rms", "T_total"):
            per = np.array([_per_subject([e for e in sel if e["generation"] == g], metric,
                                         subjects) for g in gens]).T
            m, lo, hi = bootstrap_mean_ci(per, rng, n_boot)
            curves[label][metric] = (gens, m, lo, hi)
    return curves


def _fig5_panels(ledger: Ledger, spec: SweepSpec, rows: list[dict], pop: str,
                 rng: np.random.Generator, n_boot: int, horizon_s: float = 8.0
                 ) -> dict[str, tuple]:
    panels = {}
    for label, mode, crit, last in sweep_stages(spec):
        sel = _stage_rows(rows, spec, pop, mode, crit, last)
        by: dict[int, list[np.ndarray]] = defaultdict(list)
        t_grid = None
        for e in sel:
            try:
                tr = ledger.trace(e["run_id"], e["generation"], e["individual"])
            except Exception:
                continue
            if t_grid is None:
                T = float(tr["t"][1] - tr["t"][0]) if tr["t"].size > 1 else 0.01
                t_grid = np.arange(0.0, horizon_s, T)
            by[e["subject"]].append(np.interp(t_grid, tr["t"], tr["tau_meas"], right=np.nan))
        if not by:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # ticks after every movement
            per = np.array([np.nanmean(np.array(v), axis=0) for v in by.values()])
        m, lo, hi = bootstrap_mean_ci(per, rng, min(n_boot, 500))
        panels[label] = (t_grid, m, lo, hi, per.shape[0])
    return panels


def write_report(src: Path, out: Path, n_boot: int = 2000, seed: int = 0) -> dict[str, Path]:
    """Table I with CIs, the rates table, Figs. 5 and 6 with CI bands, from a sweep's ledger.

    ``seed`` seeds the one generator every bootstrap resample is drawn from. Writes
    ``table1_ci.md``/``.csv``, ``rates.md``/``.csv``, ``fig5_ci_<population>.png`` and
    ``fig6_ci_<population>.png`` to ``out``.
    """
    rng = np.random.default_rng(seed)
    with Ledger(src / LEDGER_NAME) as ledger:
        spec, cfg, _, rows = _load(ledger)
        if not rows:
            raise SweepError(f"{src}: no subject has finished all its runs yet")
        table = table_rows(spec, rows, rng, n_boot)
        rates = rates_rows(spec, cfg, rows, rng, n_boot)
        files = {"table1_ci.md": out / "table1_ci.md", "table1_ci.csv": out / "table1_ci.csv",
                 "rates.md": out / "rates.md", "rates.csv": out / "rates.csv"}
        files["table1_ci.md"].write_text(_table_md(table, spec) + "\n")
        _write_csv(files["table1_ci.csv"], table)
        files["rates.md"].write_text(_rates_md(rates) + "\n")
        _write_csv(files["rates.csv"], rates)
        for pop in spec.populations:
            curves = _fig6_curves(spec, rows, pop, rng, n_boot)
            if curves:
                p = files[f"fig6_{pop}"] = out / f"fig6_ci_{pop}.png"
                n = len(_subjects(rows, pop))
                ci_generation_figure(cfg, curves, p, f"{pop}: {n} subjects, mean over "
                                     "subjects per generation, 95 % bootstrap CI")
            panels = _fig5_panels(ledger, spec, rows, pop, rng, n_boot)
            if panels:
                p = files[f"fig5_{pop}"] = out / f"fig5_ci_{pop}.png"
                ci_torque_figure(panels, p, f"{pop}: measured torque per stage")
    return files
