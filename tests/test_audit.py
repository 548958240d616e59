"""The per-movement controller audit (``wristsim.riglogs.audit``, ``wristsim logs audit``) and
the ``--controller`` filter of ``logs table1``, ``sysid`` and ``predict``, on synthetic logs.

The simulator writes the logs (``wristsim.riglogs.synthetic``) with the rig's identified
controller (P = 0.4 / 0.0385 = 10390 mA/rad, D = 65 mA/(rad/s), a lag of 3 periods) and the
rig's quirks (velocity quantized to 0.8976 rad/s steps, logged period jitter, a clock stamp
and a start-up burst), in the rig's dialect and folder layout (gains in the file names), for
each controller kind: the admittance, the admittance switched off (``pd-only``), a softer
inner P (a quarter), and a stiff admittance (``K_y = 50`` Nm/rad) where the laws cannot be
told apart. One optimization run mixes three kinds.

Tolerances: the fitted P is the simulated one up to the quantized velocity's error in the D
term (at most D x 0.45 rad/s = 30 mA) and the rig dialect's whole-mA currents: 3 %.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.riglogs.audit import audit_logs, run_warnings
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S
from wristsim.riglogs.reader import read_movement_logs
from wristsim.riglogs.stats import summarize
from wristsim.riglogs.synthetic import (
    DRIVE_VELOCITY_STEP,
    SOFT_P_FACTOR,
    RigQuirks,
    rig_file_name,
    simulate_logs,
    write_rig_log,
)
from wristsim.sim.populations import sample_subjects

TRUTH = {"control.kp": 0.4, "control.kd": 0.0025, "control.delay_samples": 3,
         "rig.current_limit": 5.0}
#: the paper's game as calibrated on the rig's benchmark (smaller targets than the defaults:
#: the currents stay mostly below the clamp, as in the rig's logs)
TASK = {"task.target_flexion": 0.3491, "task.target_extension": -0.1776, "task.hold_time": 1.35}
P_TRUE = 0.4 / 0.0385 * 1e3              # mA/rad
#: gains of the five individuals of a generation, rig units (K, B)
GAINS = [(10.0, 30.0), (25.0, 45.0), (40.0, 60.0), (60.0, 75.0), (90.0, 20.0)]


def _write(folder, logs, generation, individuals, gains):
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for log, ind, (K, B) in zip(logs, individuals, gains, strict=True):
        name = rig_file_name(generation, ind, K, B)
        write_rig_log(folder / name, log)
        out[f"{folder.name}/{name}"] = log
    return out


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A rig folder: a benchmark day (admittance), a constrained run mixing admittance,
    pd-only (generation 0, individuals 3-4) and the softer P (generation 2), an
    unconstrained run (admittance) and a stiff-admittance run (ambiguous).

    Returns the root and ``{relative path: expected class}``.
    """
    root = tmp_path_factory.mktemp("rig")
    cfg = load_config(overrides={**TRUTH, **TASK})
    subjects = sample_subjects(np.random.default_rng(5), 5, "healthy")
    quirks = RigQuirks(seed=1)
    seeds = iter(range(100, 10_000, 10))

    def sim(kind, gains, n=5):
        K = np.array([g[0] for g in gains]) * RIG_GAIN_PERIOD_S
        B = np.array([g[1] for g in gains]) * RIG_GAIN_PERIOD_S
        s = next(seeds)
        return simulate_logs(cfg, B, K, subjects.take(np.arange(n)), list(range(s, s + n)),
                             controller=kind, quirks=quirks)

    expect = {}
    bench = [(100.0, 50.0)] * 5
    for p in _write(root / "alice-08-set-2021", sim("admittance", bench), 0, range(1, 6), bench):
        expect[p] = "admittance"
    run = root / "optLog" / "carol_const"
    mixed = sim("admittance", GAINS[:3], 3) + sim("pd-only", GAINS[3:], 2)
    kinds = ["admittance"] * 3 + ["pd-only"] * 2
    for (p, _), k in zip(_write(run, mixed, 0, range(5), GAINS).items(), kinds, strict=True):
        expect[f"optLog/{p}"] = k
    for g, kind, cls in ((1, "admittance", "admittance"), (2, "soft", "other")):
        for p in _write(run, sim(kind, GAINS), g, range(5), GAINS):
            expect[f"optLog/{p}"] = cls
    for g in (0, 1):
        for p in _write(root / "optLog" / "carol_unconst", sim("admittance", GAINS), g,
                        range(5), GAINS):
            expect[f"optLog/{p}"] = "admittance"
    stiff = [(5000.0, 50.0)] * 3
    for p in _write(root / "optLog" / "dave_const", sim("admittance", stiff, 3), 0, range(3),
                    stiff):
        expect[f"optLog/{p}"] = "ambiguous"
    return root, expect


def test_synthetic_logs_carry_the_rigs_quirks(folder):
    root, _ = folder
    logs, _ = read_movement_logs(root)
    for log in logs:
        steps = log.qvel / DRIVE_VELOCITY_STEP
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-4)   # 6 digits printed
        assert np.isnan(log.period[0]) and log.n_burst == 3             # clock stamp, burst
        assert np.all(log.period[1:4] < 1e-3)
        regular = log.period[4:]
        assert np.median(regular) == pytest.approx(0.01, abs=2e-4)
        assert 2e-4 < np.std(regular) < 1e-3                            # jitter, ~0.5 ms
    from wristsim.riglogs.sysid import identify_controller

    fit = identify_controller(logs, 0.0385)
    assert fit.delay_samples == 3


def test_every_kind_is_classified(folder, capsys):
    root, expect = folder
    assert main(["logs", "audit", str(root), "--json"]) == 0
    out, err = capsys.readouterr()
    recs = {r["path"]: r for r in json.loads(out)}
    assert set(recs) == set(expect)
    assert {p: r["controller"] for p, r in recs.items()} == expect
    for r in recs.values():
        assert {"path", "controller", "P_mA_per_rad", "r2"} <= set(r)
        if r["controller"] in ("admittance", "pd-only", "ambiguous"):
            assert r["P_mA_per_rad"] == pytest.approx(P_TRUE, rel=0.03)
            assert r["r2"] > 0.99
        else:                                   # the softer P
            assert r["P_mA_per_rad"] == pytest.approx(SOFT_P_FACTOR * P_TRUE, rel=0.03)
            assert "P" in r["reason"] and r["r2"] > 0.99
    for r in recs.values():
        if r["controller"] == "ambiguous":
            assert r["admittance_share"] < 0.05 and "variance" in r["reason"]
    # one warning, for the mixed run only, naming the generations of each other class
    warnings = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert warnings == ["warning: optLog/carol_const mixes controllers: admittance 8, "
                        "pd-only 2 (generation 0), other 5 (generation 2)"]


def test_text_report_and_summary_column(folder, capsys):
    root, expect = folder
    assert main(["logs", "audit", str(root)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("identified: law ")
    assert "warning: optLog/carol_const mixes controllers" in out
    counts = {c: list(expect.values()).count(c) for c in set(expect.values())}
    line = [ln for ln in out.splitlines() if ln.startswith(f"{len(expect)} movements: ")]
    assert len(line) == 1 and all(f"{c} {n} (median r2" in line[0] for c, n in counts.items())
    assert main(["logs", "summary", str(root), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["path"]: r["controller"] for r in rows} == expect
    assert main(["logs", "summary", str(root)]) == 0
    assert capsys.readouterr().out.splitlines()[0].split()[-2:] == ["controller", "copy_of"]


def test_run_warnings_of_an_uniform_folder_are_empty(folder):
    root, _ = folder
    logs, _ = read_movement_logs(root / "optLog" / "carol_unconst")
    audit = audit_logs(logs)
    assert set(audit.controllers) == {"admittance"}
    assert run_warnings(summarize(logs, root, audit.controllers)) == []


def test_table1_leaves_out_the_other_controllers(folder, capsys):
    root, _ = folder
    assert main(["logs", "table1", str(root), "--json"]) == 0
    out, err = capsys.readouterr()
    kept = {t["stage"]: t["n_movements"] for t in json.loads(out)}
    # pd-only 2, other 5 left out of the eligible movements (the ambiguous stiff run kept)
    assert "left out 7 of " in err and "2 pd-only, 5 other" in err and "3 ambiguous" in err
    assert main(["logs", "table1", str(root), "--json", "--controller", "all"]) == 0
    every = {t["stage"]: t["n_movements"] for t in json.loads(capsys.readouterr().out)}
    assert every["1st gen. constrained"] == 5 + 3          # carol's and dave's generation 0
    assert kept["1st gen. constrained"] == 3 + 3           # carol's pd-only pair left out
    assert kept["No optimization"] == every["No optimization"] == 5
    assert kept["1st gen. unconstrained"] == every["1st gen. unconstrained"] == 5


def test_sysid_filters_and_reports_spread_and_clamp(folder, capsys):
    root, expect = folder
    assert main(["sysid", str(root), "--json"] + [f"--set={k}={v}" for k, v in TRUTH.items()]
                ) == 0
    out, err = capsys.readouterr()
    r = json.loads(out)
    assert "--controller admittance: left out" in err
    assert r["controller_n_files"] == sum(c in ("admittance", "ambiguous")
                                          for c in expect.values())
    assert r["P_mA_per_rad"] == pytest.approx(P_TRUE, rel=0.03)
    lo, hi = r["P_mA_per_rad_p10_p90"]
    assert lo <= r["P_mA_per_rad"] <= hi and hi - lo < 0.05 * P_TRUE
    assert len(r["D_mA_per_rad_s_p10_p90"]) == 2
    assert r["current_limit"] == 5.0
    assert (r["n_files_at_current_limit"] > 0) == (r["current_max_abs"] >= 5.0 - 1e-9)
    assert main(["sysid", str(root), "--json", "--controller", "all"]) == 0
    every = json.loads(capsys.readouterr().out)
    assert every["controller_n_files"] == len(expect)
    lo_all, _ = every["P_mA_per_rad_p10_p90"]
    assert lo_all < 0.5 * P_TRUE                          # the softer P is in the spread
    assert main(["sysid", str(root)]) == 0
    text = capsys.readouterr().out
    assert "files 10..90 %" in text and "rig.current_limit" in text


def test_sysid_says_when_the_current_reaches_the_configured_clamp(folder, capsys):
    root, _ = folder
    assert main(["sysid", str(root), "--json", "--set=rig.current_limit=0.2"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["current_max_abs"] >= 0.2 and r["n_files_at_current_limit"] > 0
    assert main(["sysid", str(root), "--set=rig.current_limit=0.2"]) == 0
    assert "REACHES rig.current_limit = 0.2 A" in capsys.readouterr().out
