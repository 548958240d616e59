"""The fixed-effects fit of movement time on the gains (:mod:`wristsim.riglogs.timefit`) and
``wristsim logs timefit``, on synthetic rows and synthetic rig folders with known slopes.

Tolerances come from the design, not from the results: an estimate must lie within 4 of the
standard errors the known noise SD and the design matrix give (``sigma sqrt(diag((X'X)^-1))``),
the residual SD within the chi-square distribution's 1e-4 and 1 - 1e-4 quantiles, and a 95 %
CI must cover the truth in a share of seeded replicates within 4 binomial standard deviations
of 0.95. The command line runs on folders in the rig's layout written by
:func:`wristsim.riglogs.synthetic.write_rig_log`, with copies and benchmark sessions that must
not enter; no real logs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2, spearmanr

from wristsim.cli.main import main
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, MovementLog
from wristsim.riglogs.synthetic import rig_file_name, write_rig_log
from wristsim.riglogs.timefit import (
    design,
    fit_by_subject,
    fit_rows,
    fit_time,
    gains_si,
    rank_agreement,
)

TRUE = {"K_y": 1.5, "B_y": 0.3, "generation": 0.04}
SIGMA = 0.7                                   # noise SD of T_total [s], about the logs'
GROUPS = [(s, m) for s in ("Sa", "Sb") for m in ("constrained", "unconstrained")]
OFFSET = {("Sa", "constrained"): 4.0, ("Sa", "unconstrained"): 4.4,
          ("Sb", "constrained"): 6.0, ("Sb", "unconstrained"): 5.5}


def _rows(rng: np.random.Generator, n_per_group: int = 38, slopes: dict | None = None,
          sigma: float = SIGMA, k_shift: dict | None = None) -> list[dict]:
    """Distinct optimization movements with T = offset + b . (K, B, g) + N(0, sigma^2).

    ``slopes`` maps a subject to its slopes (default :data:`TRUE` for both); ``k_shift`` adds
    a per-subject shift to that subject's K_y draws (gains correlated with the offsets).
    """
    out = []
    for subject, mode in GROUPS:
        b = (slopes or {}).get(subject, TRUE)
        K = rng.uniform(0.05, 1.5, n_per_group) + (k_shift or {}).get(subject, 0.0)
        B = rng.uniform(0.1, 0.8, n_per_group)
        g = rng.integers(0, 10, n_per_group)
        T = (OFFSET[subject, mode] + b["K_y"] * K + b["B_y"] * B + b["generation"] * g
             + sigma * rng.standard_normal(n_per_group))
        for i in range(n_per_group):
            out.append({"path": f"{subject}/{mode}/{i}.csv", "subject": subject, "mode": mode,
                        "generation": int(g[i]), "kind": "movement", "copy_of": None,
                        "stopped_by": None, "controller": "admittance", "K_y": float(K[i]),
                        "B_y": float(B[i]), "T_total": float(T[i])})
    return out


def _design_se(rows: list[dict], by=("subject", "mode"), sigma: float = SIGMA) -> np.ndarray:
    """The slopes' standard errors from the design and the known noise SD."""
    X, names, _ = design(fit_rows(rows), by)
    return sigma * np.sqrt(np.diag(np.linalg.inv(X.T @ X)))[:len(names)]


def _assert_slopes_near(fit, truth: dict, se: np.ndarray) -> None:
    for j, term in enumerate(("K_y", "B_y", "generation")):
        assert abs(fit.slopes[term].estimate - truth[term]) < 4.0 * se[j], term


# -- the fit ----------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimates_within_four_design_standard_errors(seed):
    rows = _rows(np.random.default_rng(seed))
    fit = fit_time(rows)
    se = _design_se(rows)
    _assert_slopes_near(fit, TRUE, se)
    assert fit.n == len(rows) and fit.dof == len(rows) - 3 - 4
    lo, hi = chi2.ppf([1e-4, 1 - 1e-4], fit.dof)
    assert lo <= fit.residual_sd**2 * fit.dof / SIGMA**2 <= hi
    # the classical SE is the design SE with the estimated residual SD in place of sigma
    np.testing.assert_allclose([fit.slopes[t].se for t in ("K_y", "B_y", "generation")],
                               se * fit.residual_sd / SIGMA, rtol=1e-9)
    for c in fit.slopes.values():
        assert c.t == pytest.approx(c.estimate / c.se)
        assert c.ci_low < c.estimate < c.ci_high


def _coverage(fits_of_seed, n_rep: int = 300) -> dict[str, float]:
    hits = {t: 0 for t in TRUE}
    for seed in range(n_rep):
        for fit, truth in fits_of_seed(seed):
            for t in TRUE:
                hits[t] += fit.slopes[t].covers(truth[t])
    per = n_rep * len(fits_of_seed(0))
    return {t: h / per for t, h in hits.items()}


def _assert_near_95(share: float, n: int) -> None:
    sd = math.sqrt(0.95 * 0.05 / n)
    assert abs(share - 0.95) < 4.0 * sd, share


def test_pooled_ci_covers_the_truth_in_95_percent_of_replicates():
    n_rep = 300
    cov = _coverage(lambda s: [(fit_time(_rows(np.random.default_rng(1000 + s), 12)), TRUE)],
                    n_rep)
    for share in cov.values():
        _assert_near_95(share, n_rep)


def test_per_subject_ci_covers_each_subjects_own_slopes():
    own = {"Sa": {"K_y": 2.0, "B_y": 0.6, "generation": 0.0},
           "Sb": {"K_y": 0.6, "B_y": -0.2, "generation": 0.05}}
    n_rep = 200

    def fits(seed):
        f = fit_by_subject(_rows(np.random.default_rng(5000 + seed), 12, slopes=own))
        return [(f[s], own[s]) for s in ("Sa", "Sb")]

    for share in _coverage(fits, n_rep).values():
        _assert_near_95(share, 2 * n_rep)
    rows = _rows(np.random.default_rng(9), 60, slopes=own)
    by = fit_by_subject(rows)
    assert sorted(by) == ["Sa", "Sb"]
    for s in ("Sa", "Sb"):
        mine = [r for r in rows if r["subject"] == s]
        _assert_slopes_near(by[s], own[s], _design_se(mine, by=("mode",)))
        assert set(by[s].intercepts) == {"constrained", "unconstrained"}


def test_intercepts_absorb_subject_offsets_correlated_with_the_gains():
    # subject Sb is slower by ~1.5 s and ran stiffer gains: one common intercept would credit
    # the offset to K_y; one intercept per (subject, mode) does not
    rows = _rows(np.random.default_rng(3), 40, k_shift={"Sb": 1.0})
    fit = fit_time(rows)
    _assert_slopes_near(fit, TRUE, _design_se(rows))
    naive = fit_time(rows, by=())
    naive_se = _design_se(rows, by=())[0]
    assert naive.slopes["K_y"].estimate - TRUE["K_y"] > 10 * naive_se
    # the intercepts, and a difference of two, within 4 of their design standard errors
    X, names, groups = design(fit_rows(rows), ("subject", "mode"))
    cov = SIGMA**2 * np.linalg.inv(X.T @ X)
    for j, g in enumerate(groups):
        k = len(names) + j
        assert abs(fit.intercepts[g] - OFFSET[tuple(g.split())]) < 4 * math.sqrt(cov[k, k]), g
    i, k = (len(names) + groups.index(g) for g in ("Sa constrained", "Sb constrained"))
    d_se = math.sqrt(cov[i, i] + cov[k, k] - 2 * cov[i, k])
    d_fit = fit.intercepts["Sb constrained"] - fit.intercepts["Sa constrained"]
    assert abs(d_fit - 2.0) < 4 * d_se
    assert fit.group_sizes == {f"{s} {m}": 40 for s, m in GROUPS}


def test_copies_benchmark_and_other_rows_do_not_enter():
    rows = _rows(np.random.default_rng(4), 20)
    clean = fit_time(rows)
    junk = [
        {**rows[0], "path": "copy.csv", "copy_of": rows[0]["path"], "generation": 9,
         "T_total": 40.0},                                     # a re-saved survivor
        {**rows[1], "path": "bench.csv", "mode": "fixed", "T_total": 50.0},
        {**rows[2], "path": "stop.csv", "stopped_by": "velocity", "T_total": 0.3},
        {**rows[3], "path": "step.csv", "kind": "step", "T_total": 30.0},
        {**rows[4], "path": "nosubj.csv", "subject": "", "T_total": 30.0},
        {**rows[5], "path": "nogen.csv", "generation": None, "T_total": 30.0},
        {**rows[6], "path": "nogain.csv", "K_y": None, "T_total": 30.0},
        {**rows[7], "path": "nan.csv", "K_y": math.nan, "T_total": 30.0},
        {**rows[8], "path": "noT.csv", "T_total": None},
        {**rows[9], "path": "other.csv", "controller": "pd-only", "T_total": 30.0},
    ]
    mixed = rows[:10] + junk + rows[10:]
    assert [r["path"] for r in fit_rows(mixed, controllers=("admittance",))] == \
        [r["path"] for r in rows]
    only = fit_time(mixed, controllers=("admittance",))
    assert only.n == clean.n
    for t in TRUE:
        assert only.slopes[t].estimate == pytest.approx(clean.slopes[t].estimate, abs=1e-12)
    # without the controller filter the pd-only movement enters, and only it
    assert fit_time(mixed).n == clean.n + 1


def test_gains_in_si_or_rig_units():
    assert gains_si({"B_y": 0.5, "K_y": 1.0, "B_rig": 1.0, "K_rig": 2.0}) == (0.5, 1.0)
    B, K = gains_si({"B_rig": 50.0, "K_rig": 100.0})
    assert (B, K) == pytest.approx((50 * RIG_GAIN_PERIOD_S, 100 * RIG_GAIN_PERIOD_S))
    assert gains_si({"B_y": None, "K_y": None, "B_rig": None, "K_rig": 3.0}) is None
    assert gains_si({"B_y": math.inf, "K_y": 1.0}) is None


def test_response_column_and_generation_term_are_chosen():
    rows = _rows(np.random.default_rng(6), 30)
    for r in rows:   # a "simulated" time that responds to B_y only
        r["T_total_sim"] = 5.0 + 2.0 * r["B_y"]
    sim = fit_time(rows, "T_total_sim")
    assert sim.response == "T_total_sim" and sim.residual_sd < 1e-9
    assert sim.slopes["B_y"].estimate == pytest.approx(2.0, abs=1e-9)
    assert sim.slopes["K_y"].estimate == pytest.approx(0.0, abs=1e-9)
    no_g = fit_time(rows, with_generation=False)
    assert set(no_g.slopes) == {"K_y", "B_y"} and no_g.dof == len(rows) - 2 - 4
    d = fit_time(rows, level=0.5).as_dict()
    c = d["slopes"]["K_y"]
    assert c["unit"] == "s per Nm/rad" and d["level"] == 0.5
    wide = fit_time(rows).slopes["K_y"]
    assert c["ci_high"] - c["ci_low"] < wide.ci_high - wide.ci_low


def test_fit_refuses_what_it_cannot_identify():
    rows = _rows(np.random.default_rng(7), 3)
    with pytest.raises(ValueError, match="degree of freedom"):
        fit_time(rows[:5])            # 5 movements, 5 coefficients (two groups)
    for r in rows:
        r["K_y"] = {"constrained": 0.3, "unconstrained": 0.9}[r["mode"]]
    with pytest.raises(ValueError, match="not identified"):
        fit_time(rows)
    with pytest.raises(ValueError, match="level"):
        fit_time(_rows(np.random.default_rng(7), 5), level=1.0)


def test_rank_agreement_per_group_and_overall():
    rows = _rows(np.random.default_rng(8), 10)
    for r in rows:
        r["tau_rms"], r["tau_rms_sim"] = 0.1 + 0.01 * r["B_y"], 0.1 + 0.001 * r["K_y"]
        r["T_total_sim"] = r["T_total"] ** 3 if r["subject"] == "Sa" else -r["T_total"]
    got = {(a["subject"], a["mode"]): a for a in rank_agreement(rows)}
    assert got["Sa", "constrained"]["spearman"] == pytest.approx(1.0)
    assert got["Sb", "unconstrained"]["spearman"] == pytest.approx(-1.0)
    overall = got["all", "optimization"]
    assert overall["n_movements"] == len(rows)
    want = spearmanr([r["T_total"] for r in rows], [r["T_total_sim"] for r in rows]).statistic
    assert overall["spearman"] == pytest.approx(want)


# -- the command line on synthetic rig folders -----------------------------------------------

PERIOD = RIG_GAIN_PERIOD_S        # the rig's 100 Hz rows


def _movement_log(T_total: float, phase: float) -> MovementLog:
    """A log whose rows span ``T_total`` [s] (rounded to the 10 ms rows): the rig's columns;
    ``phase`` [rad] makes distinct movements of the same duration differ in their bytes."""
    n = round(T_total / PERIOD) + 1
    t = np.arange(n) * PERIOD
    period = np.full(n, PERIOD)
    period[0] = np.nan                               # the rig's first-row clock stamp
    q = 0.3 * np.sin(t)
    return MovementLog(t=t, q=q, qvel=0.3 * np.cos(t), tau=0.1 * np.sin(2 * t + phase),
                       current=0.5 * q, current_cmd=None, period=period)


def _write_folder(root: Path, rng: np.random.Generator, n_per_group: int = 14) -> list[dict]:
    """Optimization runs ``optLog/<name>_const|_unconst/`` with re-saved copies, and a
    fixed-gain session ``<name>-08-set-2021/`` per subject; returns the distinct optimization
    movements as the fit should see them (SI gains from the file names, durations on the
    10 ms grid)."""
    truth = []
    for name in ("alice", "bob"):
        for mode, suffix in (("constrained", "const"), ("unconstrained", "unconst")):
            run = root / "optLog" / f"{name}_{suffix}"
            run.mkdir(parents=True)
            off = 4.0 + (1.0 if name == "bob" else 0.0) + (0.3 if suffix == "const" else 0.0)
            for i in range(n_per_group):
                K_rig, B_rig = round(rng.uniform(5, 150), 2), round(rng.uniform(10, 80), 2)
                g = i // 2
                K, B = K_rig * PERIOD, B_rig * PERIOD
                T = (off + TRUE["K_y"] * K + TRUE["B_y"] * B + TRUE["generation"] * g
                     + SIGMA * rng.standard_normal())
                path = run / rig_file_name(g, i % 2, K_rig, B_rig)
                write_rig_log(path, _movement_log(T, 0.01 * len(truth)))
                truth.append({"path": path.relative_to(root).as_posix(), "kind": "movement",
                              "subject": name, "mode": mode, "generation": g, "copy_of": None,
                              "K_y": K, "B_y": B, "T_total": round(T / PERIOD) * PERIOD})
                if i % 4 == 0:        # survives: saved again, byte-identical, 10 gens later
                    copy = run / rig_file_name(g + 10, 4, K_rig, B_rig)
                    copy.write_bytes(path.read_bytes())
        bench = root / f"{name}-08-set-2021"
        bench.mkdir()
        for i in range(4):            # the benchmark: slow, at a high K; must not enter
            write_rig_log(bench / rig_file_name(0, i, 100.0, 50.0), _movement_log(15.0 + i, 0.0))
    return truth


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> tuple[Path, list[dict]]:
    root = tmp_path_factory.mktemp("rig")
    return root, _write_folder(root, np.random.default_rng(11))


def test_cli_fits_the_distinct_optimization_movements(folder, capsys):
    root, truth = folder
    code, out, err = run(capsys, "logs", "timefit", str(root), "--json", "--controller", "all")
    assert code == 0, err
    d = json.loads(out)
    assert d["n_movements"] == len(truth) and d["generation"] is True
    # the same fit as on the rows written, with labels for subjects and no benchmark, no copy
    want = fit_time(truth)
    got = d["logged"]["pooled"]
    for t in TRUE:
        assert got["slopes"][t]["estimate"] == pytest.approx(want.slopes[t].estimate, abs=1e-6)
        assert got["slopes"][t]["se"] == pytest.approx(want.slopes[t].se, rel=1e-6)
    _assert_slopes_near(want, TRUE, _design_se(truth))
    assert sum(got["group_sizes"].values()) == len(truth) and len(got["group_sizes"]) == 4
    assert not any("alice" in k or "bob" in k for k in got["group_sizes"])   # neutral labels
    assert len(d["logged"]["by_subject"]) == 2 and "simulated" not in d
    code, text, _ = run(capsys, "logs", "timefit", str(root), "--controller", "all")
    assert code == 0 and "pooled" in text and f"{len(truth)} distinct" in text


def _predicted_file(root: Path, capsys, path: Path) -> list[dict]:
    """A file in the shape ``wristsim predict --json`` writes: summary rows plus ``_sim``
    columns, here a known function of the gains."""
    code, out, _ = run(capsys, "logs", "summary", str(root), "--json")
    assert code == 0
    rows = json.loads(out)
    for r in rows:
        K = r["K_rig"] * PERIOD
        r.update(T_total_sim=5.0 - 0.2 * K + 0.001 * r["T_total"], tau_rms_sim=0.1 + 0.01 * K,
                 unstable_share_sim=0.0)
    path.write_text(json.dumps(rows), encoding="utf-8")
    return rows


def test_cli_with_predicted_fits_the_simulated_time_at_the_same_movements(folder, capsys,
                                                                           tmp_path):
    root, truth = folder
    pred = _predicted_file(root, capsys, tmp_path / "pred.json")
    fig = tmp_path / "figs" / "timefit.png"
    code, out, err = run(capsys, "logs", "timefit", str(root), "--json", "--controller", "all",
                         "--predicted", str(tmp_path / "pred.json"), "--figure", str(fig))
    assert code == 0, err
    d = json.loads(out)
    by_path = {r["path"]: r for r in pred}
    sim_rows = [{**t, "T_total_sim": by_path[t["path"]]["T_total_sim"]} for t in truth]
    want = fit_time(sim_rows, "T_total_sim")
    got = d["simulated"]["pooled"]
    assert got["response"] == "T_total_sim" and got["n"] == len(truth)
    for t in TRUE:
        assert got["slopes"][t]["estimate"] == pytest.approx(want.slopes[t].estimate, abs=1e-6)
    assert set(d["simulated"]["by_subject"]) == set(d["logged"]["by_subject"])
    rho = {(r["subject"], r["mode"]): r for r in d["spearman"]}
    assert len(rho) == 5 and rho["all", "optimization"]["n_movements"] == len(truth)
    want_rho = spearmanr([t["T_total"] for t in sim_rows],
                         [t["T_total_sim"] for t in sim_rows]).statistic
    assert rho["all", "optimization"]["spearman"] == pytest.approx(want_rho)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, text, _ = run(capsys, "logs", "timefit", str(root), "--controller", "all",
                        "--predicted", str(tmp_path / "pred.json"))
    assert code == 0 and "T_total_sim" in text and "Spearman" in text


def _fails(capsys, *argv: str, what: str) -> None:
    code, out, err = run(capsys, "logs", "timefit", *argv)
    assert code == 2 and out == "" and err.strip().splitlines()[-1].startswith("error:"), err
    assert what in err, err


def test_cli_bad_input_exits_non_zero_and_writes_nothing(folder, capsys, tmp_path):
    root, _ = folder
    fig = tmp_path / "never" / "fig.png"
    base = (str(root), "--controller", "all", "--figure", str(fig))
    _fails(capsys, str(tmp_path / "nothing-here"), what="not a folder")
    _fails(capsys, *base[:3], "--figure", str(tmp_path / "fig.txt"), what="--figure")
    _fails(capsys, *base, "--predicted", str(tmp_path / "missing.json"), what="no such file")
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    _fails(capsys, *base, "--predicted", str(tmp_path / "bad.json"), what="not JSON")
    (tmp_path / "obj.json").write_text('{"scores": []}', encoding="utf-8")
    _fails(capsys, *base, "--predicted", str(tmp_path / "obj.json"), what="JSON array")
    rows = _predicted_file(root, capsys, tmp_path / "p.json")
    first = next(i for i, r in enumerate(rows) if r["mode"] == "constrained")
    short = rows[:first] + rows[first + 1:]
    (tmp_path / "short.json").write_text(json.dumps(short), encoding="utf-8")
    _fails(capsys, *base, "--predicted", str(tmp_path / "short.json"), what="not in it")
    rows[first]["T_total"] += 1.0
    (tmp_path / "other.json").write_text(json.dumps(rows), encoding="utf-8")
    _fails(capsys, *base, "--predicted", str(tmp_path / "other.json"),
           what="not written from this folder")
    del rows[first]["T_total_sim"]
    (tmp_path / "cols.json").write_text(json.dumps(rows), encoding="utf-8")
    _fails(capsys, *base, "--predicted", str(tmp_path / "cols.json"), what="lacks T_total_sim")
    # only benchmark sessions: nothing to fit
    _fails(capsys, str(root / "alice-08-set-2021"), "--figure", str(fig),
           what="no distinct optimization movement")
    assert not fig.parent.exists()
    with pytest.raises(SystemExit) as info:      # argparse's own usage error
        main(["logs", "timefit", str(root), "--controller", "none"])
    assert info.value.code == 2 and "--controller" in capsys.readouterr().err


def test_cli_default_controller_filter_reports_what_it_keeps(folder, capsys):
    # the audit finds the admittance term too small a share of these files' current to tell
    # the laws apart (``ambiguous``), which --controller admittance keeps, and says so
    root, truth = folder
    code, out, err = run(capsys, "logs", "timefit", str(root), "--json")
    assert code == 0, err
    assert f"all {len(truth)} distinct optimization movements kept" in err
    code, out_all, _ = run(capsys, "logs", "timefit", str(root), "--json", "--controller", "all")
    assert json.loads(out) == json.loads(out_all)


def test_cli_adaptation_profile_pooled_and_per_subject(folder, capsys, tmp_path):
    """``--profile-figure`` implies ``--adaptation-profile``: eq. (S1)'s profile pooled and per
    subject over the same distinct movements as the fit. At ``b`` = 0 (no session history
    needed) the mismatch is ``s(K_y)`` of eq. (A2) and the deviances are those of eq. (T1)
    refitted here on the written rows; a bad figure path writes nothing."""
    from wristsim.config import load_config
    from wristsim.sim.adaptation import rendered_stiffness

    root, truth = folder
    fig = tmp_path / "profile.png"
    code, out, err = run(capsys, "logs", "timefit", str(root), "--json", "--controller", "all",
                         "--profile-figure", str(fig))
    assert code == 0, err
    prof = json.loads(out)["adaptation_profile"]
    assert len(prof) == 3 and next(iter(prof)) == "pooled"    # then the two (neutral) labels

    def naive_and_linear(rows: list[dict]) -> tuple:
        s = rendered_stiffness(load_config(), [r["K_y"] for r in rows])
        return (fit_time([{**r, "K_y": float(x)} for r, x in zip(rows, s, strict=True)]),
                fit_time(rows))

    by_slope = {round(naive_and_linear(rs)[0].slopes["K_y"].estimate, 6): rs
                for rs in ([r for r in truth if r["subject"] == who] for who in ("alice", "bob"))}
    for name, p in prof.items():
        rows = truth if name == "pooled" else by_slope.pop(round(p["mismatch_slope"][0], 6))
        assert p["n"] == len(rows) and p["rates"][0] == 0.0 and min(p["deviance"]) == 0.0
        naive, linear = naive_and_linear(rows)
        rss_best = naive.residual_sd ** 2 * np.exp(-p["deviance"][0] / len(rows))
        assert p["linear_K_y_deviance"] == pytest.approx(
            len(rows) * np.log(linear.residual_sd ** 2 / rss_best), abs=1e-6)
        assert p["mismatch_slope"][0] == pytest.approx(naive.slopes["K_y"].estimate, rel=1e-6)
    assert not by_slope                                       # each subject's profile once
    assert fig.stat().st_size > 10_000
    _fails(capsys, str(root), "--profile-figure", str(tmp_path / "no" / "p.svg"),
           what="--profile-figure")
    assert not (tmp_path / "no").exists()
