"""The ``wristsim`` commands as a user runs them: text, ``--json``, errors and output folders.

Each command goes through :func:`wristsim.cli.main.main` (argument parsing, config, printing: the
whole path of the console script), and the installed console script itself is run as a real
process from another folder. Outputs are checked against computations made here from the
library's physics functions (``margin``, ``sampled_impedance``, ``run_movements``) with the
same seeds, and against conditions derived by hand from the rendered impedance (docs/passivity.md:
spring-damper form, derivative on the measured angle: passive iff ``B >= J P k_r / beta``,
``beta = b + k_r D``).
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import FIRST_READING

from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.passivity import is_passive, margin
from wristsim.sampled import sampled_impedance
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import load_population, sample_subjects
from wristsim.sim.subjects import Subjects

CFG = load_config()
#: the soft rig the probe tests' pairs were chosen on (passive under `sampled` there)
CFG_FR = load_config(FIRST_READING)
EPS = float(np.finfo(float).eps)


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """``wristsim ARGV`` in this process: (exit status, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def files_under(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(path.rglob("*"))}


def exact_boundary_B(cfg) -> float:
    """Lowest passive B_y [Nms/rad] of the ``exact`` criterion, derived by hand.

    Spring-damper admittance, D on the measured angle (the default): ``Re Z(jw)`` has the
    numerator ``R(x) = b_1 x + c`` with ``b_1 = B (B beta - J P k_r)`` and ``c > 0`` for
    positive gains, so passivity is ``B >= J P k_r / beta`` whatever ``K``.
    """
    r, c = cfg.rig, cfg.control
    assert (c.admittance_form, c.derivative_on) == ("spring_damper", "measurement")
    J = r.gear_ratio**2 * r.rotor_inertia
    return J * c.kp * r.gear_ratio / (r.damping + r.gear_ratio * c.kd)


# -- subjects ------------------------------------------------------------------------------

def test_subjects_prints_the_seeded_draw(capsys):
    code, out, err = run(capsys, "subjects", "--n", "3", "--seed", "5",
                         "--population", "impaired")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].startswith("population 'impaired'") and "n = 3, seed = 5" in lines[0]
    heads, rows = lines[1].split(), [ln.split() for ln in lines[3:]]
    units = re.findall(r"\[[^\]]*\]", lines[2])
    assert len(rows) == 3 and heads[0] == "#"
    names = Subjects.field_names()
    assert len(heads) == len(units) + 1 == len(names) + 1
    assert units == [f"[{'g m^2' if n == 'hand_inertia' else Subjects.unit(n)}]" for n in names]
    want = sample_subjects(np.random.default_rng(5), 3, "impaired")
    pop = load_population("impaired")
    for i, row in enumerate(rows):
        assert row[0] == str(i)
        for name, text in zip(names, row[1:], strict=True):
            factor = 1e3 if name == "hand_inertia" else 1.0      # printed in g m^2
            value = float(text) / factor
            # printed with 4 significant digits: relative rounding <= 5e-4
            assert value == pytest.approx(getattr(want, name)[i], rel=5.0001e-4), name
            dist = pop.parameters[name]
            assert dist.lo * (1 - 5e-4) <= value <= dist.hi * (1 + 5e-4), name
    # another seed, another draw
    _, other, _ = run(capsys, "subjects", "--n", "3", "--seed", "6", "--population", "impaired")
    assert other.splitlines()[3:] != lines[3:]


# -- passivity -----------------------------------------------------------------------------

GAINS = [(0.5, 1.0), (1.0, 0.05), (0.001, 0.1), (0.0001, 0.001), (2e-3, 10.0)]


@pytest.mark.parametrize("criterion", ["paper", "exact", "sampled"])
def test_passivity_json_is_the_margin_of_each_pair(capsys, criterion):
    argv = ["passivity", "--criterion", criterion, "--json"]
    for b, k in GAINS:
        argv += ["--gains", repr(b), repr(k)]
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""
    rows = json.loads(out)
    B, K = np.array(GAINS).T
    m = margin(CFG, B, K, criterion)
    assert [(r["B"], r["K"]) for r in rows] == GAINS
    for r, mi in zip(rows, m, strict=True):
        assert r["criterion"] == criterion
        assert r["passive"] is bool(mi >= 0)
        assert r["margin"] == (float(mi) if math.isfinite(mi) else None)


def test_passivity_verdicts_against_hand_derived_conditions(capsys):
    """eq. 4 by hand, and the exact boundary ``B = J P k_r / beta`` crossed by 1 %."""
    r, c = CFG.rig, CFG.control
    J, kr, P, D = r.gear_ratio**2 * r.rotor_inertia, r.gear_ratio, c.kp, c.kd
    # eq. 4 (paper): B^2 D + K (J P - D^2 k_r) > 0; docs/passivity.md's example B = 1, K = 0.05
    eq4 = 1.0**2 * D + 0.05 * (J * P - D**2 * kr)
    _, out, _ = run(capsys, "passivity", "--criterion", "paper", "--json", "--gains", "1", "0.05")
    (row,) = json.loads(out)
    assert eq4 > 0 and row["passive"]
    # rounding of eq. 4's three products and two sums: a few EPS of its largest term
    terms = D + 0.05 * (J * P + D**2 * kr)
    assert row["margin"] == pytest.approx(eq4, rel=0, abs=8 * EPS * terms)
    # the exact criterion of the default rig: a boundary in B alone, crossed by 1 % each way
    B_star = exact_boundary_B(CFG)
    argv = ["passivity", "--criterion", "exact", "--json"]
    for K in (0.001, 1.0, 10.0):
        argv += ["--gains", repr(B_star * 1.01), repr(K), "--gains", repr(B_star * 0.99), repr(K)]
    _, out, _ = run(capsys, *argv)
    verdicts = [row["passive"] for row in json.loads(out)]
    assert verdicts == [True, False] * 3
    # the paper form with D on the error: R(0) = c = K (K beta - P^2 k_r^2) < 0 below
    # K = P^2 k_r^2 / beta, so Re Z(jw) < 0 at low frequency (eq. 4 misses it)
    paper_cfg = ["--set", "control.admittance_form=\"paper\"",
                 "--set", "control.derivative_on=\"error\""]
    K_low = 0.5 * P**2 * kr**2 / (r.damping + kr * D)
    _, out, _ = run(capsys, "passivity", "--criterion", "exact", "--json", *paper_cfg,
                    "--gains", "1", repr(K_low))
    (row,) = json.loads(out)
    assert row["passive"] is False and row["margin"] < 0


def test_passivity_text_table(capsys):
    code, out, err = run(capsys, "passivity", "--gains", "0.5", "1", "--gains", "0.001", "0.1",
                         "--gains", "0.0001", "0.001", "--set", "passivity.criterion=\"sampled\"")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].startswith("criterion: sampled") and "Nms/rad" in lines[0]
    assert lines[1].split() == ["B", "[Nms/rad]", "K", "[Nm/rad]", "passive", "margin"]
    m = margin(CFG, np.array([0.5, 0.001, 0.0001]), np.array([1.0, 0.1, 0.001]), "sampled")
    for line, mi in zip(lines[2:], m, strict=True):
        cells = line.split()
        assert cells[2] == ("yes" if mi >= 0 else "NO")
        if math.isfinite(mi):
            assert float(cells[3]) == pytest.approx(mi, rel=5.0001e-4)   # 4 significant digits
        else:
            assert cells[3] == "unstable"
    assert len(lines) == 5
    # the paper criterion names the unit of its margin (eq. 4's left side)
    _, out, _ = run(capsys, "passivity", "--criterion", "paper", "--gains", "0.5", "1")
    assert out.splitlines()[0] == "criterion: paper   margin unit: (eq. 4 left side)"


# -- zwidth --------------------------------------------------------------------------------

def test_zwidth_creates_parent_folders_and_writes_the_boundary(capsys, tmp_path):
    out = tmp_path / "a" / "b" / "c.png"
    code, text, err = run(capsys, "zwidth", "--criterion", "exact", "--out", str(out))
    assert code == 0 and err == ""
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    csv_path = out.with_suffix(".csv")
    assert f"wrote {out} and {csv_path}" in text
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    o = CFG.optim
    # zwidth's B grid: 400 log-spaced values over the box widened 10x each way; the first
    # passive grid value lies at most one grid ratio above the true boundary
    ratio = (o.B_max * 10 / (o.B_min / 10)) ** (1 / 399)
    B_star = exact_boundary_B(CFG)
    exact = [r for r in rows if r["panel"] == "2" and r["criterion"] == "exact"]
    assert len(exact) == 60
    for r in exact:
        b = float(r["B_min_Nms_per_rad"])            # written with 6 significant digits
        assert B_star * (1 - 5e-6) <= b <= B_star * ratio * (1 + 5e-6), (b, B_star)
    # panel 1 under the chosen criterion: four (P, D) sets, each its own boundary
    panel1 = [r for r in rows if r["panel"] == "1"]
    assert {r["criterion"] for r in panel1} == {"exact"}
    assert len({(r["kp_Nm_per_rad"], r["kd_Nms_per_rad"]) for r in panel1}) == 4
    for r in panel1:
        cfg = CFG.with_overrides({"control.kp": float(r["kp_Nm_per_rad"]),
                                  "control.kd": float(r["kd_Nms_per_rad"])})
        b = float(r["B_min_Nms_per_rad"])
        assert exact_boundary_B(cfg) * (1 - 1e-5) <= b <= exact_boundary_B(cfg) * ratio * (1 + 1e-5)
    # the summary line per criterion reads off the same CSV
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("exact:"))
    bs = [float(r["B_min_Nms_per_rad"]) for r in exact]
    assert f"B_min from {min(bs):.3g} to {max(bs):.3g} Nms/rad" in line


def test_zwidth_empirical_overlays_the_probe(capsys, tmp_path):
    """The probe's 7 x 4 grid made cheap: a box of well-damped gains (short transients) and
    one physics step per controller period (the probe's plumbing is under test here, its
    accuracy in tests/test_probe.py)."""
    out = tmp_path / "z" / "e.png"
    code, text, err = run(capsys, "zwidth", "--empirical", "--quiet", "--out", str(out),
                          "--config", str(FIRST_READING), "--set", "optim.B_min=0.2",
                          "--set", "optim.K_min=1",
                          "--set", "sim.timestep=0.01")
    assert code == 0 and err == ""               # --quiet: no progress lines
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.with_suffix(".csv").is_file()
    assert "sampled: B_min" in text


# -- probe ---------------------------------------------------------------------------------

def test_probe_json_against_the_sampled_prediction(capsys):
    """Noise-free probe of a passive and a non-passive pair (margin -0.021 Nms/rad)."""
    pairs = [(0.5, 1.0), (0.001, 0.1)]
    argv = ["probe", "--json", "--config", str(FIRST_READING), "--set", "sensor.noise_std=0",
            "--set",
            "rig.encoder_counts_per_rev=0"]
    for b, k in pairs:
        argv += ["--gains", repr(b), repr(k)]
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""                  # --json: no progress on stderr either
    rows = json.loads(out)
    cfg = CFG_FR.with_overrides({"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0})
    for r, (b, k) in zip(rows, pairs, strict=True):
        assert (r["B"], r["K"]) == (b, k)
        w = np.array(r["frequencies_rad_s"])
        # every probe period is a whole number (>= 3) of controller periods
        m = 2 * np.pi / (w * cfg.control.period)
        assert np.all(np.abs(m - np.round(m)) <= 1e-9 * m)
        assert np.all(np.round(m) >= 3)
        np.testing.assert_allclose(r["re_z_predicted"],
                                   sampled_impedance(cfg, b, k, w).real, rtol=1e-12, atol=0)
        # the verdict is the sign of the measured absorbed power (same sign as Re Z_sim)
        assert r["passive"] is bool(min(r["re_z_measured"]) >= 0)
        assert (r["min_mean_power"] >= 0) is r["passive"]
        assert r["saturated"] is False
    # physics: the simulated robot agrees with the sampled criterion on both pairs
    assert [r["passive"] for r in rows] == [bool(x) for x in is_passive(
        cfg, np.array(pairs)[:, 0], np.array(pairs)[:, 1], "sampled")] == [True, False]


def test_probe_text(capsys):
    code, out, err = run(capsys, "probe", "--gains", "0.5", "1", "--seed", "3", "--config",
                         str(FIRST_READING))
    assert code == 0 and "error" not in err          # stderr: the probe's progress
    lines = out.splitlines()
    assert lines[0].startswith("B = 0.5 Nms/rad, K = 1 Nm/rad: ")
    assert "absorbs energy at every probe frequency" in lines[0]
    assert lines[1].split() == ["w", "[rad/s]", "Re", "Z", "sim", "Re", "Z_T", "[Nms/rad]"]
    table = np.array([[float(x) for x in ln.split()] for ln in lines[2:]])
    # the default probe: 7 fixed periods of 3 ... 400 controller periods, then the pair's
    # own worst frequency
    assert table.shape == (8, 3)
    w = 2 * np.pi / (np.array([3, 4, 6, 10, 25, 100, 400]) * CFG.control.period)
    np.testing.assert_allclose(table[:7, 0], w, rtol=5.0001e-3)      # 3 significant digits
    # Re Z_T printed with 4 decimals: within 5e-5 Nms/rad of the prediction
    np.testing.assert_allclose(table[:7, 2], sampled_impedance(CFG_FR, 0.5, 1.0, w).real,
                               rtol=0, atol=5.0001e-5)
    assert np.all(table[:, 1] >= 0)


def test_probe_velocity_amplitude_json(capsys):
    """``--velocity-amplitude``: the time-domain verdict is :func:`velocity_passivity`'s with
    ideal sensors; the MuJoCo rows keep every motion within the stops and put the fast version,
    run with MuJoCo's friction law (eq. P3), nearer the probe than the sign law where the law's
    lead matters most (3 ticks per period: 63 degrees)."""
    from wristsim.friction_passivity import velocity_passivity

    code, out, err = run(capsys, "probe", "--json", "--gains", "0.5", "1", "--gains", "0.05",
                         "0.01", "--velocity-amplitude", "1")
    assert code == 0 and err == ""
    rows = json.loads(out)
    ideal = CFG.with_overrides({"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0})
    ref = velocity_passivity(ideal, [0.5, 0.05], [1.0, 0.01], 1.0)
    for r, passive, margin_nm in zip(rows, ref.passive, ref.margin_nm, strict=True):
        assert r["friction"] == "coulomb" and r["velocity_amplitude"] == 1.0
        assert r["passive"] is bool(passive) and r["margin"] == pytest.approx(margin_nm,
                                                                             rel=1e-12)
        assert r["worst"]["v"] <= 1.0 and r["n_sinusoids"] == ref.n_sinusoids
        w = np.array([p["w"] for p in r["probe"]])
        assert np.all(1.0 / w <= CFG.rig.range_of_motion)
        top = r["probe"][int(np.argmax(w))]
        assert abs(top["mean_power_mujoco"] - top["mean_power_fast_mujoco_law"]) < abs(
            top["mean_power_mujoco"] - top["mean_power_fast_coulomb"])
    # the benchmark passes at 1 rad/s; the box's lowest corner fails at small amplitude
    assert [r["passive"] for r in rows] == [True, False]


def test_probe_velocity_amplitude_text_and_modes(capsys):
    code, out, _ = run(capsys, "probe", "--gains", "0.5", "1", "--velocity-amplitude", "2",
                       "--friction", "equivalent")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("B = 0.5 Nms/rad, K = 1 Nm/rad; every sinusoid of velocity "
                               "amplitude <= 2 rad/s")
    assert "describing-function equivalent" in lines[0]
    assert "GENERATES energy" in lines[1]
    assert lines[3].split()[:2] == ["w", "[rad/s]"]


# -- trial ---------------------------------------------------------------------------------

def test_trial_json_is_run_movements_with_the_same_seeds(capsys):
    code, out, err = run(capsys, "trial", "--gains", "0.5", "1", "--n", "2",
                         "--subject-seed", "3", "--seed", "4", "--json")
    assert code == 0 and err == ""
    rows = json.loads(out)
    subjects = sample_subjects(np.random.default_rng(3), 2, "healthy")
    res = run_movements(CFG, 0.5, 1.0, subjects, np.random.default_rng(4), record=False)
    m = res.metrics
    assert [r["world"] for r in rows] == [0, 1]
    for i, r in enumerate(rows):
        # deterministic, seeded simulation: identical to the last bit
        assert r["tau_rms"] == float(m.tau_rms[i]) and r["T_total"] == float(m.T_total[i])
        assert r["unstable"] is bool(m.unstable[i]) and r["completed"] is bool(m.completed[i])
        assert r["reason"] == str(m.reason[i])
        assert (r["B"], r["K"]) == (0.5, 1.0)
        assert r["passive"] is bool(margin(CFG, 0.5, 1.0, CFG.passivity.criterion) >= 0)
        # a completed movement of this task takes whole controller periods
        k = r["T_total"] / CFG.control.period
        assert abs(k - round(k)) < 1e-9 * k
    assert rows[0]["tau_rms"] != rows[1]["tau_rms"]          # two subjects, two movements

    code, text, _ = run(capsys, "trial", "--gains", "0.5", "1", "--n", "2",
                        "--subject-seed", "3", "--seed", "4")
    lines = text.splitlines()
    # the benchmark is outside the default criterion (client): re-derived for the defaults
    assert lines[0].startswith("B = 0.5 Nms/rad, K = 1 Nm/rad: NOT passive under the 'client'")
    assert lines[1].split()[:3] == ["world", "tau_rms", "[Nm]"]
    for i, line in enumerate(lines[2:]):
        cells = line.split()
        assert int(cells[0]) == i
        assert float(cells[1]) == pytest.approx(m.tau_rms[i], abs=0.5e-4)   # 4 decimals
        assert float(cells[2]) == pytest.approx(m.T_total[i], abs=0.005)    # 2 decimals
        assert cells[3] == ("yes" if m.unstable[i] else "no")
    assert len(lines) == 4


# -- the error contract --------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["passivity", "--gains", "0", "1"], "must be finite and > 0"),
    (["passivity", "--gains", "x", "1"], "must be numbers"),
    (["passivity", "--gains", "nan", "1"], "must be finite and > 0"),
    (["passivity"], "give at least one --gains"),
    (["trial", "--gains", "0.5", "-1"], "must be finite and > 0"),
    (["probe", "--gains", "inf", "1"], "must be finite and > 0"),
    (["subjects", "--population", "martians"], "unknown population 'martians'"),
    (["trial", "--gains", "0.5", "1", "--population", "martians"], "unknown population"),
    (["subjects", "--population", "nope.toml"], "nope.toml does not exist"),
    (["subjects", "--population", "afile/p.toml"], "does not exist"),
    (["subjects", "--n", "0"], "--n must be >= 1"),
    (["passivity", "--gains", "0.5", "1", "--set", "rig.nonsense=1"], "rig.nonsense"),
    (["passivity", "--gains", "0.5", "1", "--set", "rig.damping=-1"], "rig.damping"),
    (["subjects", "--set", "nodot"], "expected KEY=VALUE"),
    (["trial", "--gains", "0.5", "1", "--set", "control.kp=\"fast\""], "control.kp"),
    (["zwidth", "--out", "z.jpg"], "expected a file ending in .png"),
    (["zwidth", "--out", "afile/z.png"], "exists and is not a folder"),
    (["zwidth", "--out", "afolder.png"], "is a folder"),
    (["optimize", "--out", "afile", "--generations", "1", "--pop", "2"],
     "exists and is not a folder"),
    (["compare", "--out", "afile", "--subjects", "1"], "exists and is not a folder"),
    (["compare", "--out", "afile/sub", "--subjects", "1"], "exists and is not a folder"),
    (["compare", "--out", "new", "--subjects", "0"], "--subjects must be >= 1"),
    (["optimize", "--out", "new", "--rrd", "r.txt"], "expected a file ending in .rrd"),
])
def test_bad_input_one_error_line_status_2_nothing_written(capsys, tmp_path, monkeypatch,
                                                           argv, message):
    monkeypatch.chdir(tmp_path)          # relative outputs (and defaults) would land here
    (tmp_path / "afile").write_text("keep me\n")
    (tmp_path / "afolder.png").mkdir()
    before = files_under(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert message in lines[0]
    assert files_under(tmp_path) == before


def test_optimize_out_creates_missing_parents(capsys, tmp_path):
    out = tmp_path / "x" / "y" / "z"
    code, text, err = run(capsys, "optimize", "--out", str(out), "--generations", "1",
                          "--pop", "2", "--seed", "3")
    assert code == 0, err
    for name in ("ledger.sqlite", "run1.rrd", "run1_fig6.png", "run1_fig5.png"):
        assert (out / name).stat().st_size > 0, name
    assert text.startswith("run 1 (constrained, criterion client, seed 3): 2 movements")


# -- the installed console script, run from another folder ---------------------------------

def _console_script() -> Path:
    script = Path(sys.executable).with_name("wristsim")
    assert script.is_file(), f"no wristsim console script next to {sys.executable}"
    return script


def test_installed_console_script_from_another_folder(tmp_path, capsys):
    """The ``wristsim`` script of the environment, run in an empty folder: same JSON as
    :func:`main` in this process, and the error contract on a real process's stderr."""
    script = _console_script()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([str(script), "passivity", "--gains", "0.5", "1", "--gains",
                           "0.001", "0.1", "--json"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    _, here, _ = run(capsys, "passivity", "--gains", "0.5", "1", "--gains", "0.001", "0.1",
                     "--json")
    assert json.loads(proc.stdout) == json.loads(here)
    bad = subprocess.run([str(script), "zwidth", "--out", "z.jpg"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300, env=env)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.count("\n") == 1 and bad.stderr.startswith("error: --out z.jpg")
    assert list(tmp_path.iterdir()) == []


def _subcommand_paths(parser, prefix=()):
    """Every command path of an argparse parser (``("logs", "summary")``, ...)."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name)
                yield from _subcommand_paths(sub, (*prefix, name))


def test_every_command_has_a_help_page(capsys):
    """``--help`` of the program and of every (sub)command prints and exits 0 (argparse
    formats help strings with %, so a stray % in any of them breaks the top-level help)."""
    from wristsim.cli.main import _parser

    parser, _ = _parser()
    paths = [(), *_subcommand_paths(parser)]
    assert ("rig", "trial") in paths and ("logs", "summary") in paths and ("compare",) in paths
    for path in paths:
        with pytest.raises(SystemExit) as info:
            main([*path, "--help"])
        assert info.value.code == 0, path
        assert "usage: wristsim" in capsys.readouterr().out, path


def test_a_population_file_is_as_good_as_its_name(capsys, tmp_path):
    """``--population FILE.toml`` (e.g. written by ``wristsim calibrate``) draws what the
    same file under its known name draws."""
    from wristsim.sim.populations import POPULATIONS_DIR

    copy = tmp_path / "mine.toml"
    copy.write_bytes((POPULATIONS_DIR / "impaired.toml").read_bytes())
    by_name = run(capsys, "subjects", "--n", "3", "--population", "impaired")
    by_file = run(capsys, "subjects", "--n", "3", "--population", str(copy))
    assert by_name[0] == by_file[0] == 0
    assert by_name[1] == by_file[1] != ""
