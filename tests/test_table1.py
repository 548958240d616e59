"""Table I's one definition (``wristsim.table1``): stages, rows, intervals and writers.

The records are plain dicts written here, so every expected value is computed by hand or by
the straightforward formula the module replaced (the pooled bootstrap concatenated the drawn
units' movements; reimplemented below and compared draw for draw).
"""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

from wristsim.table1 import (
    LOG_STAGES,
    PAPER_STAGES,
    PAPER_TABLE1,
    Column,
    Stage,
    bootstrap_mean_ci,
    markdown_table,
    num,
    paper_stages,
    pooled_ci_row,
    pooled_row,
    subject_ci_row,
    text_table,
    unit_means,
    write_csv,
)


def _movements() -> list[dict]:
    """Two subjects; a benchmark run each; unconstrained runs of 3 and 2 generations."""
    rng = np.random.default_rng(3)
    out = []
    runs = [(1, "S0", "fixed", 1, 4), (2, "S0", "unconstrained", 3, 3),
            (3, "S1", "fixed", 1, 4), (4, "S1", "unconstrained", 2, 3)]
    for run_id, subject, mode, gens, pop in runs:
        for g in range(1, gens + 1):
            for i in range(pop):
                out.append({"run_id": run_id, "subject": subject, "mode": mode,
                            "criterion": "sampled", "generation": g, "individual": i,
                            "tau_rms": float(rng.uniform(0.05, 0.15)),
                            "T_total": float(rng.uniform(4.0, 6.0)),
                            "passive": bool(i != 1), "unstable": bool(i == 2 and g == gens)})
    return out


def test_stage_rules_select_each_runs_own_first_and_last_generation():
    m = _movements()
    last = Stage("last", "unconstrained", "last").select(m)
    assert {(m[i]["run_id"], m[i]["generation"]) for i in last} == {(2, 3), (4, 2)}
    assert last == sorted(last)                                  # the records' order
    first = Stage("first", "unconstrained", "first").select(m)
    assert {m[i]["generation"] for i in first} == {1} and len(first) == 6
    assert len(Stage("g2", "unconstrained", 2).select(m)) == 6
    assert len(Stage("all", "fixed", "all").select(m)) == 8
    assert Stage("other criterion", "unconstrained", "all", "paper").select(m) == []
    # without run ids, a run is the sweep's key (here: subject, mode, criterion)
    anonymous = [{k: v for k, v in r.items() if k != "run_id"} for r in m]
    assert Stage("last", "unconstrained", "last").select(anonymous) == last
    with pytest.raises(ValueError, match="first, last, all or an index"):
        Stage("x", "fixed", "middle")


def test_the_paper_stages_of_each_table():
    assert [s.label for s in PAPER_STAGES] == [
        "No optimization", "1st gen. unconstrained", "last gen. unconstrained",
        "1st gen. constrained", "last gen. constrained"]
    assert [(s.mode, s.generation) for s in PAPER_STAGES] == [
        ("fixed", "first"), ("unconstrained", "first"), ("unconstrained", "last"),
        ("constrained", "first"), ("constrained", "last")]
    # the logs: 0-based generations, the tenth is index 9, the paper's values per row
    assert [(s.generation) for s in LOG_STAGES] == ["all", 0, 9, 0, 9]
    assert [s.label for s in LOG_STAGES] == list(PAPER_TABLE1)
    # at scale: a pair of rows per criterion, penalty always tagged
    labels = [s.label for s in paper_stages(
        modes=("fixed", "unconstrained", "constrained", "penalty"), criteria=("sampled",))]
    assert labels[3:] == ["1st gen. constrained", "last gen. constrained",
                          "1st gen. penalty (sampled)", "last gen. penalty (sampled)"]
    two = paper_stages(modes=("constrained",), criteria=("sampled", "paper"))
    assert [(s.label, s.criterion) for s in two] == [
        ("1st gen. constrained (sampled)", "sampled"), ("last gen. constrained (sampled)",
                                                        "sampled"),
        ("1st gen. constrained (paper)", "paper"), ("last gen. constrained (paper)", "paper")]


def test_pooled_row_is_numpy_mean_and_sample_sd_with_counts():
    m = _movements()
    stage = Stage("last", "unconstrained", "last")
    sel = [m[i] for i in stage.select(m)]
    row = pooled_row(stage, m)
    tau = np.array([r["tau_rms"] for r in sel])
    assert row["tau_rms_mean"] == tau.mean() and row["tau_rms_sd"] == tau.std(ddof=1)
    assert (row["movements"], row["subjects"]) == (6, 2)
    assert row["non_passive"] == 2 and row["unstable"] == 2
    # undefined statistics are None, not 0 or NaN
    one = pooled_row(Stage("one", "fixed", "first"), m[:1])
    assert one["tau_rms_mean"] == m[0]["tau_rms"] and one["tau_rms_sd"] is None
    none = pooled_row(Stage("none", "penalty"), m)
    assert (none["movements"], none["tau_rms_mean"], none["T_total_sd"]) == (0, None, None)


def _old_pooled_ci(sel: list[dict], key: str, rng: np.random.Generator, n_boot: int):
    """The pooled bootstrap before the one definition: concatenate the drawn units."""
    units = sorted({r["subject"] for r in sel})
    by_unit = [np.array([r[key] for r in sel if r["subject"] == u]) for u in units]
    draws = rng.integers(0, len(units), size=(n_boot, len(units)))
    boot = np.array([np.concatenate([by_unit[i] for i in d]).mean() for d in draws])
    return np.percentile(boot, [2.5, 97.5])


def test_pooled_ci_row_resamples_units_like_the_concatenation_it_replaced():
    m = _movements()
    m = [{**r, "subject": f"{r['subject']}:{r['generation'] % 2}"} for r in m]   # 4 units
    m += [{**m[0], "subject": "lonely", "tau_rms": 0.3}]          # a unit of one movement
    stage = Stage("bench", "fixed", "first")
    row = pooled_ci_row(stage, m, np.random.default_rng(7), n_boot=300)
    sel = [m[i] for i in stage.select(m)]
    old = np.random.default_rng(7)
    for key in ("tau_rms", "T_total"):          # the same draws, in the same order
        np.testing.assert_allclose(row[f"{key}_ci"], _old_pooled_ci(sel, key, old, 300),
                                   rtol=1e-12)
    assert row["units"] == 3
    # a stage without movements has no interval and draws nothing
    rng = np.random.default_rng(1)
    empty = pooled_ci_row(Stage("none", "penalty"), m, rng, n_boot=300)
    assert empty["tau_rms_ci"] is None and empty["units"] == 0
    assert rng.random() == np.random.default_rng(1).random()


def test_subject_ci_row_is_the_mean_of_subject_means_and_its_change():
    m = _movements()
    units = ["S0", "S1", "S2"]                          # S2 has no movements: missing
    bench = [r for r in m if r["mode"] == "fixed"]
    base = {k: unit_means(bench, k, units) for k in ("tau_rms", "T_total")}
    assert np.isnan(base["tau_rms"][2])
    stage = Stage("last", "unconstrained", "last")
    row = subject_ci_row(stage, m, units, np.random.default_rng(2), 200, base)
    sel = [m[i] for i in stage.select(m)]
    per = unit_means(sel, "tau_rms", units)
    assert row["tau_rms_mean"] == pytest.approx(np.nanmean(per), rel=1e-15)
    assert row["tau_rms_lo"] <= row["tau_rms_mean"] <= row["tau_rms_hi"]
    change = 100 * (per / base["tau_rms"] - 1)
    assert row["tau_rms_change_pct"] == pytest.approx(np.nanmean(change), rel=1e-12)
    # draws: tau_rms, its change, T_total, its change
    rng = np.random.default_rng(2)
    want = [bootstrap_mean_ci(v, rng, 200) for v in
            (per, change, unit_means(sel, "T_total", units),
             100 * (unit_means(sel, "T_total", units) / base["T_total"] - 1))]
    assert (row["tau_rms_lo"], row["T_total_change_hi"]) == (want[0][1], want[3][2])
    zero = subject_ci_row(Stage("b", "fixed"), m, units, np.random.default_rng(0), 50, base)
    assert zero["tau_rms_change_pct"] == 0.0 and zero["subjects"] == 2


def test_bootstrap_weights():
    x = np.array([1.0, 2.0, 4.0])
    w = np.array([1.0, 3.0, 1.0])
    m, lo, hi = bootstrap_mean_ci(x, np.random.default_rng(0), 500, weights=w)
    assert m == pytest.approx((1 + 6 + 4) / 5, rel=1e-15) and lo < m < hi
    plain = bootstrap_mean_ci(x, np.random.default_rng(0), 500)
    assert bootstrap_mean_ci(x, np.random.default_rng(0), 500, weights=np.ones(3)) == plain
    with pytest.raises(ValueError, match="needs"):
        bootstrap_mean_ci(np.zeros(0), np.random.default_rng(0))


def test_the_writers(tmp_path):
    rows = [{"stage": "No optimization", "n": 3, "x": 0.12345}, {"stage": "b", "n": 10,
                                                                   "x": None}]
    cols = [Column("stage", lambda r: r["stage"], 16), Column("n", lambda r: str(r["n"]), 3,
                                                                ">"),
            Column("x [Nm]", lambda r: num(r["x"], ".3f"), 7, ">", "  ")]
    assert markdown_table(rows, cols).splitlines() == [
        "| stage | n | x [Nm] |", "|---|---|---|", "| No optimization | 3 | 0.123 |",
        "| b | 10 | - |"]
    assert text_table(rows, cols).splitlines() == [
        "stage              n   x [Nm]", "No optimization    3    0.123",
        "b                 10        -"]
    assert num(float("nan"), ".2f") == "-" and num(3, "d") == "3"
    write_csv(tmp_path / "t.csv", rows)
    with (tmp_path / "t.csv").open() as fh:
        back = list(csv.DictReader(fh))
    assert list(back[0]) == ["stage", "n", "x"] and back[1]["x"] == ""
    write_csv(tmp_path / "e.csv", [])
    assert (tmp_path / "e.csv").read_text().strip() == "empty"


def test_table1_needs_neither_mujoco_nor_matplotlib():
    code = ("import sys, wristsim.table1; "
            "print(sorted(m for m in ('mujoco', 'matplotlib', 'optim', 'scipy') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
