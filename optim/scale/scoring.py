"""Scores of ``wristsim methods``: hypervolume fractions against a reference front, their
statistics over subjects, the paired tests, the table and the figure.

Every gain pair is scored by its estimate (:mod:`optim.scale.estimates`: the mean of fresh
repeats), the reference's and the methods' alike. A subject's reference front is the Pareto
set of the admissible estimates of the reference grid and the long run's picks; its
reference point is, per objective, the worst admissible grid estimate plus 5 % of the grid's
range; the reference hypervolume is the front's. A run's hypervolume fraction after ``k``
movements is the hypervolume of the admissible estimates at the passive gains among its
first ``k`` movements over the reference hypervolume: it exceeds 1 only where a method found
gains better than the reference's by more than the estimates' noise.

Statistics. Per method and number of movements ``k`` (:data:`MARKS`): each subject's fraction
is the mean over its runs (optimizer seeds), the median over subjects is reported with a 95 %
percentile-bootstrap CI over subjects; the share of runs reaching 90 % of the reference within
the budget, and the median number of movements they took (runs that never reach it count as
infinitely many). Paired comparisons (:data:`PAIRS`) use the per-subject means at the budget:
the Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, two-sided) and its effect size, the
matched-pairs rank-biserial correlation ``r = (W+ - W-) / (W+ + W-)`` (+1: the first method is
better on every subject), with the median paired difference.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from optim.pareto import hypervolume, hypervolume_curve
from optim.scale.estimates import Estimate, estimate_of

__all__ = ["MARKS", "PAIRS", "figure", "markdown", "paired_tests", "reference_front",
           "rescored_reference", "run_curve", "summarize"]

#: Movements at which the fractions are reported (those within the budget).
MARKS: tuple[int, ...] = (10, 20, 30, 50)
#: The paired comparisons over subjects (first against second), where both ran.
PAIRS: tuple[tuple[str, str], ...] = (("nsga2", "random"), ("nsga2", "bo"))


def reference_front(table: Mapping[tuple[int, int], Estimate],
                    grid: Sequence[tuple[float, float]],
                    long_picks: Sequence[tuple[float, float]]
                    ) -> tuple[np.ndarray, np.ndarray, float, int]:
    """``(front F, reference point, reference hypervolume, admissible grid points)`` of one
    subject (module docstring)."""
    def admissible(pairs):
        est = [estimate_of(table, B, K) for B, K in pairs]
        return np.array([[e[0], e[1]] for e in est if e is not None and e[2]]).reshape(-1, 2)

    G = admissible(grid)
    if not len(G):
        raise ValueError("no admissible reference grid point")
    point = G.max(axis=0) + 0.05 * (G.max(axis=0) - G.min(axis=0))
    F = np.vstack([G, admissible(long_picks)])
    return F, point, hypervolume(F, point), len(G)


def rescored_reference(fresh: Mapping[tuple[int, int], Estimate],
                       pairs: Sequence[tuple[float, float]], point: np.ndarray, hv_ref: float
                       ) -> float:
    """The reference scored again from independent repeats: the hypervolume of a second,
    independent estimate (``fresh``) of every reference pair, over the reference hypervolume.
    Its spread over subjects is the noise of a hypervolume fraction (a method that found the
    reference's gains would score that)."""
    F = [e[:2] for e in (estimate_of(fresh, B, K) for B, K in pairs) if e is not None and e[2]]
    return hypervolume(np.array(F).reshape(-1, 2), point) / hv_ref if hv_ref > 0 else 0.0


def run_curve(table: Mapping[tuple[int, int], Estimate], rows: Sequence[Mapping[str, Any]],
              point: np.ndarray, hv_ref: float) -> np.ndarray:
    """A run's hypervolume fraction after each of its movements (``rows``: the ledger's, in
    order), from the estimates at its passive gains."""
    F = np.full((len(rows), 2), np.nan)
    for i, r in enumerate(rows):
        e = estimate_of(table, r["B"], r["K"])
        if r["passive"] and e is not None and e[2]:
            F[i] = e[:2]
    return hypervolume_curve(F, point) / hv_ref if hv_ref > 0 else np.zeros(len(rows))


def _by_subject(curves: Mapping[int, list[np.ndarray]]) -> np.ndarray:
    """(subjects, movements): each subject's mean curve over its runs."""
    return np.array([np.mean(c, axis=0) for _, c in sorted(curves.items())])


def summarize(method: str, curves: Mapping[int, list[np.ndarray]], non_passive: int,
              refused: int, budget: int, rng: np.random.Generator, n_boot: int
              ) -> dict[str, Any]:
    """One method's summary (module docstring); ``curves`` maps a subject to its runs'."""
    runs = [c for cs in curves.values() for c in cs]
    out: dict[str, Any] = {"method": method, "subjects": len(curves), "runs": len(runs),
                           "non_passive_executed": int(non_passive),
                           "refused_before_simulation": int(refused)}
    if not runs:
        return {**out, "hv_fraction": {}, "reached_90pct_share": None,
                "movements_to_90pct_median": None, "hv_fraction_max": None}
    per_subject = _by_subject(curves)
    fractions = {}
    for k in (*[m for m in MARKS if m < budget], budget):
        v = per_subject[:, k - 1]
        boot = np.median(v[rng.integers(0, len(v), (n_boot, len(v)))], axis=1)
        fractions[str(k)] = {"median": float(np.median(v)),
                             "ci95": [float(np.percentile(boot, 2.5)),
                                      float(np.percentile(boot, 97.5))]}
    to90 = [float(np.flatnonzero(c >= 0.9)[0] + 1) if (c >= 0.9).any() else math.inf
            for c in runs]
    med = float(np.median(to90))
    return {**out, "hv_fraction": fractions,
            "reached_90pct_share": float(np.mean(np.isfinite(to90))),
            "movements_to_90pct_median": med if math.isfinite(med) else None,
            "hv_fraction_max": float(max(c[-1] for c in runs))}


def paired_tests(curves: Mapping[str, Mapping[int, list[np.ndarray]]]) -> list[dict[str, Any]]:
    """The Wilcoxon signed-rank tests of :data:`PAIRS` at the budget (module docstring)."""
    out = []
    for a, b in PAIRS:
        if a not in curves or b not in curves:
            continue
        common = sorted(set(curves[a]) & set(curves[b]))
        if len(common) < 2:
            continue
        x = np.array([np.mean([c[-1] for c in curves[a][s]]) for s in common])
        y = np.array([np.mean([c[-1] for c in curves[b][s]]) for s in common])
        d = x - y
        nz = d[d != 0]
        ranks = stats.rankdata(np.abs(nz))
        w_plus, w_minus = float(ranks[nz > 0].sum()), float(ranks[nz < 0].sum())
        r = (w_plus - w_minus) / (w_plus + w_minus) if nz.size else 0.0
        p = float(stats.wilcoxon(x, y).pvalue) if nz.size else 1.0
        out.append({"first": a, "second": b, "subjects": len(common),
                    "median_difference": float(np.median(d)), "rank_biserial": r,
                    "wilcoxon_p": p})
    return out


def markdown(summary: Sequence[Mapping[str, Any]], tests: Sequence[Mapping[str, Any]],
             header: str) -> str:
    """The Markdown report: one row per method, then the paired tests."""
    ks = list(summary[0]["hv_fraction"]) if summary and summary[0]["hv_fraction"] else []
    lines = [header, "", "| method | runs | " + " | ".join(f"hv fraction at {k}" for k in ks)
             + " | reached 90 % | movements to 90 % (median) | largest fraction | "
             "non-passive executed | refused |",
             "|---|---|" + "---|" * len(ks) + "---|---|---|---|---|"]
    for s in summary:
        cells = []
        for k in ks:
            f = s["hv_fraction"].get(k)
            cells.append("-" if f is None else
                         f"{f['median']:.3f} [{f['ci95'][0]:.3f}, {f['ci95'][1]:.3f}]")
        r90 = s["reached_90pct_share"]
        mv = s["movements_to_90pct_median"]
        mx = s["hv_fraction_max"]
        lines.append(f"| {s['method']} | {s['runs']} | " + " | ".join(cells) + " | "
                     + ("-" if r90 is None else f"{100 * r90:.0f} %") + " | "
                     + ("not reached" if mv is None else f"{mv:.0f}") + " | "
                     + ("-" if mx is None else f"{mx:.3f}") + " | "
                     + f"{s['non_passive_executed']} | {s['refused_before_simulation']} |")
    if tests:
        lines += ["", "| paired over subjects | subjects | median difference | rank-biserial r "
                  "| Wilcoxon p |", "|---|---|---|---|---|"]
        for t in tests:
            lines.append(f"| {t['first']} - {t['second']} | {t['subjects']} | "
                         f"{t['median_difference']:+.3f} | {t['rank_biserial']:+.2f} | "
                         f"{t['wilcoxon_p']:.3g} |")
    return "\n".join(lines)


def figure(curves: Mapping[str, Mapping[int, list[np.ndarray]]], path: Path,
           rng: np.random.Generator, n_boot: int, title: str) -> None:
    """Median over subjects of the hypervolume fraction against movements, with its 95 %
    bootstrap band (each subject the mean over its runs)."""
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.subplots()
    for i, (method, by) in enumerate(curves.items()):
        if not by:
            continue
        c = _by_subject(by)
        k = np.arange(1, c.shape[1] + 1)
        idx = rng.integers(0, len(c), (n_boot, len(c)))
        boot = np.median(c[idx], axis=1)
        ax.plot(k, np.median(c, axis=0), color=f"C{i}", label=method)
        ax.fill_between(k, np.percentile(boot, 2.5, axis=0), np.percentile(boot, 97.5, axis=0),
                        color=f"C{i}", alpha=0.2)
    ax.axhline(0.9, color="k", ls=":", lw=1, label="90 % of the reference")
    ax.set_xlabel("movements spent")
    ax.set_ylabel("hypervolume / reference hypervolume")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
