"""The shipped defaults are the rig that ran: the identified rig, controller, task
and search box, the calibrated population, the ``client`` criterion; the first-reading soft
rig as the preset ``first-reading``; a criterion that rejects the whole box refused with one
error line; the paper's benchmark (which ``client`` rejects) run as configured and marked."""

from __future__ import annotations

import math
import sqlite3
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hardware.optimize import BENCHMARK_EVENT
from optim.ledger import LEDGER_NAME, Ledger
from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.passivity import is_passive
from wristsim.sim.populations import load_population

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "models" / "params" / "presets"
FIRST_READING = PRESETS / "first-reading.toml"
POPULATIONS = ROOT / "models" / "populations"


def _flat(path: Path) -> dict[str, object]:
    raw = tomllib.loads(path.read_text())
    return {f"{s}.{k}": v for s, table in raw.items() for k, v in table.items()}


def test_defaults_are_the_identified_rig_with_the_client_criterion():
    cfg = load_config().to_dict()
    preset = _flat(PRESETS / "paper-2021.toml")
    for key, value in preset.items():
        section, name = key.split(".")
        if key == "passivity.criterion":
            continue                    # the default criterion is client
        assert cfg[section][name] == value, key
    assert cfg["passivity"]["criterion"] == "client"


def test_first_reading_preset_holds_the_old_values_that_changed():
    cfg = load_config(FIRST_READING)
    assert (cfg.rig.damping, cfg.rig.coulomb_friction, cfg.rig.rotor_inertia) == (0.02, 0.0,
                                                                                  5.42e-5)
    assert (cfg.control.kp, cfg.control.kd, cfg.control.delay_samples) == (0.01925, 0.00385, 1)
    assert (cfg.task.target_flexion, cfg.task.tolerance, cfg.task.hold_time) == (0.8, 0.08, 2.0)
    assert cfg.passivity.criterion == "sampled" and cfg.sim.timestep == 5e-4
    assert (cfg.optim.B_min, cfg.optim.K_max, cfg.optim.log_scale) == (1e-4, 10.0, True)
    default = load_config()
    for key in _flat(FIRST_READING):        # only values that differ from the defaults
        section, name = key.split(".")
        assert getattr(getattr(cfg, section), name) != getattr(getattr(default, section),
                                                               name), key


def test_default_population_is_the_calibrated_one_and_paper_2021_its_alias():
    healthy, alias = load_population("healthy"), load_population("paper-2021")
    assert healthy.name == "healthy" and alias.name == "paper-2021"
    assert healthy.parameters == alias.parameters
    assert "aim_scatter" in healthy.parameters


def test_impaired_keeps_its_ratios_to_healthy():
    """The first-reading impaired/healthy ratios (models/README.md's table) on the timing."""
    h, i = load_population("healthy").parameters, load_population("impaired").parameters
    rt_h, rt_i = h["reaction_time"], i["reaction_time"]
    assert rt_i.loc / rt_h.loc == pytest.approx(0.32 / 0.22, rel=1e-5)
    assert rt_i.scale / rt_h.scale == pytest.approx(0.05 / 0.035, rel=1e-5)
    assert (rt_i.lo / rt_h.lo, rt_i.hi / rt_h.hi) == pytest.approx((0.20 / 0.15, 0.50 / 0.30),
                                                                   rel=1e-5)
    md_h, md_i = h["movement_duration"], i["movement_duration"]
    assert md_i.loc / md_h.loc == pytest.approx(0.9 / 0.5, rel=1e-5)
    assert math.log(md_i.scale) / math.log(md_h.scale) == pytest.approx(
        math.log(1.3) / math.log(1.25), rel=1e-5)
    assert (md_i.lo / md_h.lo, md_i.hi / md_h.hi) == pytest.approx((0.5 / 0.3, 1.5 / 0.8),
                                                                   rel=1e-5)
    for name in ("aim_gain", "aim_scatter", "reaction_scatter", "duration_scatter"):
        assert i[name] == h[name], name


@pytest.mark.parametrize("args", [
    ["compare", "--criterion", "sampled"],
    ["optimize", "--criterion", "sampled"],
    ["sweep", "--subjects", "2", "--criteria", "sampled"],
    ["rig", "optimize", "--interface", "virtual", "--auto", "--criterion", "sampled"],
])
def test_a_criterion_that_rejects_the_whole_box_is_refused(tmp_path, capsys, args):
    cfg = load_config()
    B, K = np.meshgrid(np.linspace(cfg.optim.B_min, cfg.optim.B_max, 9),
                       np.linspace(cfg.optim.K_min, cfg.optim.K_max, 9))
    assert not np.any(is_passive(cfg, B.ravel(), K.ravel(), "sampled"))
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:"), err
    assert "no gains in the box" in err[0] and "'sampled'" in err[0]
    assert not out.exists()


def test_the_benchmark_fails_client_and_runs_marked_in_the_ledger(tmp_path, capsys):
    cfg = load_config()
    assert not is_passive(cfg, cfg.optim.fixed_B, cfg.optim.fixed_K, "client")
    out = tmp_path / "o"
    assert main(["optimize", "--mode", "fixed", "--out", str(out)]) == 0
    capsys.readouterr()
    with sqlite3.connect(out / LEDGER_NAME) as db:
        rows = db.execute("SELECT B, K, passive, margin, completed FROM evaluations").fetchall()
    assert len(rows) == cfg.optim.fixed_movements
    for B, K, passive, m, _ in rows:
        assert (B, K) == (cfg.optim.fixed_B, cfg.optim.fixed_K)
        assert passive == 0 and m < 0


def test_rig_gate_lets_the_configured_benchmark_through_marked(tmp_path, capsys):
    out = tmp_path / "rig"
    code = main(["rig", "optimize", "--interface", "virtual", "--auto", "--mode", "fixed",
                 "--out", str(out), "--set", "optim.fixed_movements=2", "--set",
                 "task.timeout=0.4", "--set", "hardware.heartbeat_consumer_ms=500"])
    _, err = capsys.readouterr()                  # the progress lines go to stderr
    assert code == 0, err
    assert "let through the gate as the paper's reference" in err
    assert "(benchmark, not passive under 'client': let through)" in err
    ledger = Ledger(out / LEDGER_NAME)
    try:
        assert any(e.startswith(BENCHMARK_EVENT) and "not passive under the 'client'" in e
                   for e in ledger.events(1))
        rows = ledger.evaluations(1)
    finally:
        ledger.close()
    assert len(rows) == 2 and not any(r["passive"] for r in rows)
    for log in sorted((out / "logs").glob("*.csv")):
        text = log.read_text()
        assert "# passive: false" in text and "# gate: the configured benchmark" in text


def test_rig_gate_still_refuses_other_non_passive_gains(tmp_path, capsys):
    code = main(["rig", "trial", "--gains", "0.5", "1.1", "--interface", "virtual", "--auto",
                 "--log", str(tmp_path / "t.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not passive under the 'client'" in err[0]
    assert not (tmp_path / "t.csv").exists()


def test_compare_records_the_benchmark_as_non_passive_in_table1():
    """The golden compare run (tests/test_golden.py, on the defaults): its fixed stage is the
    benchmark, every movement of it counted non-passive under client; the constrained stages
    none."""
    import csv

    with open(ROOT / "tests" / "golden" / "table1_small.csv", newline="") as fh:
        rows = {r["stage"]: r for r in csv.DictReader(fh)}
    bench = rows["No optimization"]
    assert int(bench["non_passive"]) == int(bench["movements"]) > 0
    for stage in ("1st gen. constrained", "last gen. constrained"):
        assert int(rows[stage]["non_passive"]) == 0, stage
