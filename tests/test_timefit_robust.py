"""How firm the movement-time fit's slopes are (:mod:`wristsim.riglogs.timefit_robust`) and
``wristsim logs timefit --robustness``, on synthetic rows with known truth.

References: the leave-one-out change of an OLS coefficient has the closed form
``b - b_(i) = (X'X)^-1 x_i e_i / (1 - h_i)`` (``e_i`` the residual, ``h_i`` the leverage), so the
influences and eq. (T2)'s jackknife SE are checked against it to rounding; the partial
residuals' own least-squares slope is the fitted slope exactly (the residuals are orthogonal
to every column of the design, the group intercepts span the constant). Planted effects are
found within 4 of the standard errors the known noise SD and the design give.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_timefit import OFFSET, TRUE, _design_se, _rows, _write_folder, run

from wristsim.riglogs.timefit import design, fit_rows, fit_time
from wristsim.riglogs.timefit_robust import (
    benchmark_contrast,
    default_split,
    leave_one_out,
    partial_residuals,
    split_fit,
    without_most_influential,
)


def _closed_form_influence(rows: list[dict]) -> np.ndarray:
    X, names, _ = design(fit_rows(rows), ("subject", "mode"))
    y = np.array([r["T_total"] for r in fit_rows(rows)])
    inv = np.linalg.inv(X.T @ X)
    e = y - X @ (inv @ X.T @ y)
    h = np.einsum("ij,jk,ik->i", X, inv, X)
    return ((inv @ X.T) * (e / (1.0 - h))).T[:, :len(names)]


def test_influence_and_jackknife_se_match_the_closed_form():
    rows = _rows(np.random.default_rng(3), n_per_group=20)
    loo = leave_one_out(rows)
    d = _closed_form_influence(rows)
    for j, term in enumerate(("K_y", "B_y", "generation")):
        np.testing.assert_allclose(loo.influence[term], d[:, j], rtol=1e-8, atol=1e-12)
        n = len(rows)
        b_i = -d[:, j]                            # b_(i) - b
        want = np.sqrt((n - 1) / n * np.sum((b_i - b_i.mean()) ** 2))
        assert loo.jackknife_se[term] == pytest.approx(want, rel=1e-8)


def _planted(seed: int) -> tuple[list[dict], int]:
    """No K_y effect, except one movement at the largest K_y that took 30 s longer (far beyond
    the logs' longest, so that the one movement's pull on the slope, about 6 design SEs here,
    is unmistakable whatever the seed's noise)."""
    rows = _rows(np.random.default_rng(seed), slopes={s: {**TRUE, "K_y": 0.0}
                                                     for s in ("Sa", "Sb")})
    i = int(np.argmax([r["K_y"] for r in rows]))
    rows[i] = {**rows[i], "T_total": rows[i]["T_total"] + 30.0}
    return rows, i


@pytest.mark.parametrize("seed", [0, 1])
def test_a_planted_long_movement_is_found_and_dropping_it_recovers_the_truth(seed):
    rows, planted = _planted(seed)
    se = _design_se(rows)[0]
    full = fit_time(rows)
    assert full.slopes["K_y"].estimate > 4.0 * se            # the one movement raises it
    loo = leave_one_out(rows)
    top, d = loo.largest("K_y", 1)[0]
    assert top["path"] == rows[planted]["path"] and d > 0
    # its jackknife SE shows what the classical one hides
    assert loo.jackknife_se["K_y"] > full.slopes["K_y"].se
    fits = dict(without_most_influential(rows, "K_y", 3, loo=loo))
    assert sorted(fits) == [0, 1, 2, 3] and fits[0].n == len(rows) and fits[3].n == len(rows) - 3
    assert abs(fits[1].slopes["K_y"].estimate) < 4.0 * se
    assert fits[1].slopes["K_y"].estimate < full.slopes["K_y"].estimate


def test_a_negative_slope_drops_the_movements_that_lower_it():
    rows, planted = _planted(4)
    rows = [{**r, "T_total": -r["T_total"]} for r in rows]     # the mirror image
    # and one movement pulling the other way, less than the planted one but more than noise
    second = int(np.argsort([r["K_y"] for r in rows])[-2])
    rows[second] = {**rows[second], "T_total": rows[second]["T_total"] + 15.0}
    full = fit_time(rows)
    assert full.slopes["K_y"].estimate < 0
    fits = dict(without_most_influential(rows, "K_y", 2))
    assert fits[1].slopes["K_y"].estimate > full.slopes["K_y"].estimate   # towards 0
    # the second drop is again one that lowers it, not the one that raises it most
    assert fits[2].slopes["K_y"].estimate > fits[1].slopes["K_y"].estimate
    top, d = leave_one_out(rows).largest("K_y", 1)[0]
    assert top["path"] == rows[planted]["path"] and d < 0


def test_without_most_influential_stops_where_the_slopes_are_no_longer_identified():
    rows = _rows(np.random.default_rng(9), n_per_group=3)   # 12 movements, 7 coefficients
    fits = without_most_influential(rows, "K_y", 8)
    assert [k for k, _ in fits] == list(range(len(fits))) and 1 <= len(fits) <= 6
    assert fits[-1][1].dof >= 1


def test_split_fit_recovers_the_slope_below_a_step_and_counts_the_rest():
    rng = np.random.default_rng(5)
    rows = _rows(rng)
    for i, r in enumerate(rows):                 # a step of +3 s above K_y 1.0, one mode only
        if r["K_y"] > 1.0 and r["mode"] == "unconstrained":
            rows[i] = {**r, "T_total": r["T_total"] + 3.0}
    below = [r for r in rows if r["K_y"] <= 1.0]
    fit, n_above = split_fit(rows, 1.0)
    assert n_above == len(rows) - len(below) and fit.n == len(below)
    se = _design_se(below)
    for j, term in enumerate(("K_y", "B_y", "generation")):
        assert abs(fit.slopes[term].estimate - TRUE[term]) < 4.0 * se[j], term
    # the step biases the pooled fit above the truth
    assert fit_time(rows).slopes["K_y"].estimate - TRUE["K_y"] > 4.0 * _design_se(rows)[0]
    # the split point: the constrained movements' largest K_y, here below the others'
    capped = [{**r, "K_y": 0.4 * r["K_y"]} if r["mode"] == "constrained" else r for r in rows]
    constrained_K = [r["K_y"] for r in capped if r["mode"] == "constrained"]
    assert default_split(capped) == max(constrained_K) < max(r["K_y"] for r in capped)
    # a movement at the threshold is inside it
    at = sorted(r["K_y"] for r in rows)[100]
    assert split_fit(rows, at)[0].n == 101
    with pytest.raises(ValueError, match="K_y or B_y"):
        split_fit(rows, 1.0, term="generation")
    with pytest.raises(ValueError):
        split_fit(rows, 0.01)                    # too few movements below it


def test_partial_residuals_have_the_fitted_slope():
    rows = _rows(np.random.default_rng(7))
    fit = fit_time(rows)
    for term in ("K_y", "B_y"):
        x, r = partial_residuals(rows, term)
        slope = np.polyfit(x, r, 1)[0]
        assert slope == pytest.approx(fit.slopes[term].estimate, rel=1e-9)
    # with no noise, every other term removed leaves the term's own line
    exact = _rows(np.random.default_rng(7), sigma=0.0)
    x, r = partial_residuals(exact, "K_y")
    np.testing.assert_allclose(r, TRUE["K_y"] * x, atol=1e-9)


def _with_benchmark(rows: list[dict], rng: np.random.Generator, cost: float) -> list[dict]:
    """``rows`` and 25 benchmark movements of subject Sa at (B_y 0.5, K_y 1.0): its
    constrained offset, ``cost`` s per Nm/rad of K_y, noise of SD 0.2 s."""
    T = (OFFSET["Sa", "constrained"] + cost * 1.0 + 0.2 * rng.standard_normal(25))
    return rows + [{"path": f"Sa/fixed/{i}.csv", "subject": "Sa", "mode": "fixed",
                    "generation": 0, "kind": "movement", "copy_of": None, "stopped_by": None,
                    "controller": "admittance", "K_y": 1.0, "B_y": 0.5, "T_total": float(t)}
                   for i, t in enumerate(T)]


def test_benchmark_contrast_against_the_subjects_own_movements():
    """The means, SEs and counts of the benchmark and the optimization movements below and
    above the threshold by hand; Sb, with no benchmark, is left out. With a planted cost of
    6 s per Nm/rad (the benchmark's K_y 1.0 is 30 noise SDs beyond the movements below 0.3)
    the two samples do not overlap, so U = n1 n2 and the rank test's p is the two-sided normal
    tail at z = (n1 n2 / 2 - 1/2) / sqrt(n1 n2 (n1 + n2 + 1) / 12) (no ties; continuity
    corrected, scipy's asymptotic method for these sample sizes)."""
    from scipy.stats import norm

    rng = np.random.default_rng(5)
    rows = _with_benchmark(_rows(rng, slopes={s: {**TRUE, "K_y": 0.0} for s in ("Sa", "Sb")},
                                 sigma=0.2), rng, cost=6.0)
    (b,) = benchmark_contrast(rows, 0.3)
    bench = np.array([r["T_total"] for r in rows if r["mode"] == "fixed"])
    opt = [r for r in fit_rows(rows) if r["subject"] == "Sa"]
    below = np.array([r["T_total"] for r in opt if r["K_y"] <= 0.3])
    above = np.array([r["T_total"] for r in opt if r["K_y"] > 0.3])
    assert b["subject"] == "Sa" and b["benchmark_gains"] == [[0.5, 1.0]]
    for key, x in (("benchmark", bench), ("below", below), ("above", above)):
        assert b[key]["n"] == x.size > 1
        assert b[key]["mean"] == pytest.approx(x.mean(), rel=1e-12)
        assert b[key]["se"] == pytest.approx(x.std(ddof=1) / np.sqrt(x.size), rel=1e-12)
    assert b["below_K_y_mean"] == pytest.approx(np.mean([r["K_y"] for r in opt
                                                         if r["K_y"] <= 0.3]))
    assert b["benchmark_K_y_mean"] == 1.0
    (none_below,) = benchmark_contrast(rows, 0.01)            # no movement that soft
    assert none_below["below"] == {"n": 0, "mean": None, "se": None}
    assert none_below["mann_whitney_p_benchmark_vs_below"] is None
    assert bench.min() > below.max()
    p = b["mann_whitney_p_benchmark_vs_below"]
    n1, n2 = bench.size, below.size
    z = (n1 * n2 / 2 - 0.5) / np.sqrt(n1 * n2 * (n1 + n2 + 1) / 12)
    assert p == pytest.approx(2 * norm.sf(z), rel=1e-9) and p < 1e-4


def test_cli_robustness_reports_figure_and_bad_input(tmp_path, capsys):
    root = tmp_path / "rig"
    truth = _write_folder(root, np.random.default_rng(11))
    fig = tmp_path / "figs" / "influence.png"
    code, out, err = run(capsys, "logs", "timefit", str(root), "--json", "--controller", "all",
                         "--influence-figure", str(fig))
    assert code == 0, err
    rob = json.loads(out)["robustness"]["logged"]
    loo = leave_one_out(truth)
    for term in ("K_y", "B_y", "generation"):
        assert rob["jackknife_se"][term] == pytest.approx(loo.jackknife_se[term], rel=1e-6)
    assert [r["k"] for r in rob["without_most_influential"]["K_y"]] == list(range(6))
    top = rob["most_influential"]["K_y"][0]
    assert top["subject"] not in ("alice", "bob")                # neutral labels
    sp = rob["split"]
    assert sp["default"] and sp["threshold"] == pytest.approx(default_split(truth))
    assert sp["n_above"] + sp["fit"]["n"] == len(truth)
    # the benchmark sessions: 15-18 s each; the second subject's are byte-identical copies
    (bench,) = rob["benchmark"]
    assert bench["benchmark"]["n"] == 4 and bench["subject"] not in ("alice", "bob")
    assert bench["benchmark"]["mean"] == pytest.approx(16.5, abs=0.02)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, text, _ = run(capsys, "logs", "timefit", str(root), "--controller", "all",
                        "--split-K", "1.2")                    # implies --robustness
    assert code == 0 and "jackknife SE" in text and "K_y <= 1.200" in text
    assert "own benchmark (B_y 0.5 K_y 1) against its optimization movements" in text
    assert "alice" not in text and "bob" not in text          # file names, not folders
    for bad, what in ((["--split-K", "-1"], "--split-K"),
                      (["--split-K", "0.02"], "--split-K 0.02: cannot fit"),
                      (["--influence-figure", str(tmp_path / "f.txt")], "--influence-figure")):
        code, out, err = run(capsys, "logs", "timefit", str(root), "--controller", "all",
                             "--robustness", "--figure", str(tmp_path / "never" / "f.png"), *bad)
        assert code == 2 and out == "" and what in err, err
    assert not (tmp_path / "never").exists()
