"""The movement-log reader and writer, ``logs summary`` and ``logs table1``, on synthetic logs.

The logs are simulated (``wristsim.riglogs.synthetic``) and written into ``tmp_path`` in each of the
formats the reader accepts: the project's format, and the rig's dialects (five columns, with a
leading index column, padded with spaces, the three-column step logs), with the rig's quirks (a
first-row clock stamp, a start-up burst). Rig dialects print numbers the way the rig's logger
does (6 significant digits, currents in whole mA), so their round trip is checked to that
precision; the project's format prints ``repr`` floats and must round-trip exactly (currents
and periods up to the rounding of the mA and ms unit conversion).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import stat

import numpy as np
import pytest

from wristsim.cli.main import main
from wristsim.config import load_config
from wristsim.plots.zwidth import B_LABEL, K_LABEL
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S, LogFormatError, MovementLog
from wristsim.riglogs.paths import describe_path, subject_label
from wristsim.riglogs.reader import read_movement_log, read_movement_logs
from wristsim.riglogs.synthetic import simulate_logs
from wristsim.riglogs.writer import write_movement_log
from wristsim.sim.populations import sample_subjects

B_SI, K_SI = 0.5, 1.0          # the paper's benchmark, 50 and 100 rig units x 0.01 s


@pytest.fixture(scope="module")
def sim_logs() -> list[MovementLog]:
    cfg = load_config()
    subjects = sample_subjects(np.random.default_rng(7), 4, "healthy")
    return simulate_logs(cfg, [B_SI, 0.3, 0.2, 0.7], [K_SI, 0.5, 0.2, 0.3], subjects,
                         [11, 12, 13, 14])


def _rig_text(log: MovementLog, *, indexed: bool = False, padded: bool = False,
              step: bool = False, first_dt_ms: float | None = None, burst: int = 0) -> str:
    """The log as the rig's controller would print it (%g numbers, whole mA)."""
    dt_ms = log.period * 1e3
    if first_dt_ms is not None:
        dt_ms = dt_ms.copy()
        dt_ms[0] = first_dt_ms
    dt_ms = dt_ms.copy()
    dt_ms[1:1 + burst] = 0.05
    names = ["q", "tau", "dt"] if step else ["q [rad]", "qvel [rad/s]", "tau [Nm]", "i [mA]",
                                              "dt [ms]"]
    if indexed:
        names = ["", *names]
    cols = [log.q, log.tau, dt_ms] if step else [log.q, log.qvel, log.tau,
                                                 np.round(log.current * 1e3), dt_ms]
    width = 20 if padded else 0
    lines = [",".join(n.rjust(width) for n in names)]
    for k in range(len(log)):
        cells = [f"{c[k]:.6g}" for c in cols]
        if indexed:
            cells = [str(k), *cells]
        lines.append(",".join(c.rjust(width) for c in cells))
    return "\n".join(lines) + "\n"


def _rel_close(a, b, digits=6):
    # %g with 6 significant digits: relative error <= 5e-6, plus an absolute floor for zeros
    np.testing.assert_allclose(a, b, rtol=5 * 10.0**-digits, atol=1e-12)


def test_project_format_round_trips_exactly(sim_logs, tmp_path):
    log = sim_logs[0]
    meta = {**log.metadata, "operator note": "unknown keys are kept"}
    src = MovementLog(**{**log.__dict__, "metadata": meta})
    path = tmp_path / "m.csv"
    write_movement_log(path, src)
    back = read_movement_log(path)
    for name in ("t", "q", "qvel", "tau", "flags"):
        np.testing.assert_array_equal(getattr(back, name), getattr(src, name), err_msg=name)
    # the file holds mA and ms: one rounding each way of the unit conversion (<= 1 ulp each)
    for name in ("current", "current_cmd", "period"):
        np.testing.assert_allclose(getattr(back, name), getattr(src, name), rtol=2.5e-16,
                                   atol=0, err_msg=name)
    assert back.metadata["operator note"] == "unknown keys are kept"
    assert back.metadata["format"] == "wristsim-movement-log 1"
    assert (back.B_y, back.K_y) == (B_SI, K_SI)
    assert back.fmt == "wristsim"
    assert back.T_total == pytest.approx(log.T_total, abs=0)
    assert back.tau_rms == pytest.approx(float(np.sqrt(np.mean(log.tau**2))), rel=1e-15)


def test_project_format_without_commanded_current(sim_logs, tmp_path):
    src = MovementLog(**{**sim_logs[1].__dict__, "current_cmd": None})
    write_movement_log(tmp_path / "m.csv", src)
    assert read_movement_log(tmp_path / "m.csv").current_cmd is None


@pytest.mark.parametrize("dialect", ["plain", "indexed", "padded", "step"])
def test_rig_dialects_round_trip(sim_logs, tmp_path, dialect):
    log = sim_logs[2]
    folder = tmp_path / "alice-08-set-2021"
    folder.mkdir()
    path = folder / "g00_i03_K20.00_B30.00.csv"
    path.write_text(_rig_text(log, indexed=dialect == "indexed", padded=dialect == "padded",
                              step=dialect == "step", first_dt_ms=1.6078e12, burst=3))
    back = read_movement_log(path)
    assert back.fmt == {"plain": "rig", "indexed": "rig-indexed", "padded": "rig",
                        "step": "rig-step"}[dialect]
    _rel_close(back.q, log.q)
    _rel_close(back.tau, log.tau)
    if dialect == "step":
        assert back.qvel is None and back.current is None
    else:
        _rel_close(back.qvel, log.qvel)
        # whole mA: at most 0.5 mA off
        np.testing.assert_allclose(back.current, log.current, rtol=0, atol=0.5e-3 + 1e-12)
    # the clock stamp is not a period; the burst rows are counted and kept
    assert math.isnan(back.period[0])
    assert back.n_burst == 3
    assert back.t[0] == 0.0
    _rel_close(back.t[4:] - back.t[3], log.t[4:] - log.t[3])
    assert (back.K_rig, back.B_rig) == (20.0, 30.0)
    assert (back.K_y, back.B_y) == pytest.approx((20.0 * RIG_GAIN_PERIOD_S,
                                                  30.0 * RIG_GAIN_PERIOD_S), rel=1e-12)
    assert back.metadata["subject"] == subject_label("alice")
    assert back.metadata["session"] == "2021-09-08"


def test_describe_path_knows_the_rig_layout():
    info = describe_path("x/optLog/bob_unconst/g09_i04_K110.31_B9.09.csv")
    assert (info.mode, info.generation, info.individual) == ("unconstrained", 9, 4)
    assert (info.K_rig, info.B_rig) == (110.31, 9.09)
    assert info.subject == subject_label("bob") != subject_label("alice")
    assert describe_path("x/bob_const/g00_i00_K1_B2.csv").mode == "constrained"
    assert describe_path("ctl/qd-1.047199_K20.000000_B8.000000.csv").kind == "step"
    fixed = describe_path("bob-31-ago-2021/g00_i01_K100.00_B50.00.csv")
    assert (fixed.mode, fixed.session, fixed.kind) == ("fixed", "2021-08-31", "movement")


def _truncate(text: str) -> str:
    lines = text.splitlines()
    return "\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2]


@pytest.mark.parametrize("damage, line, needle", [
    ("truncate", -1, "truncated row"),
    ("letter", 5, "not a number"),
    ("column", 1, "unknown column"),
    ("empty", 2, "no data rows"),
])
def test_malformed_rig_files_name_file_and_line(sim_logs, tmp_path, damage, line, needle):
    text = _rig_text(sim_logs[0])
    lines = text.splitlines()
    if damage == "truncate":
        text = _truncate(text)
        line = len(lines)
    elif damage == "letter":
        lines[line - 1] = lines[line - 1].replace(",", ",x", 1)
        text = "\n".join(lines) + "\n"
    elif damage == "column":
        text = text.replace("qvel [rad/s]", "speed", 1)
    else:
        text = lines[0] + "\n"
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogFormatError, match=rf"bad\.csv:{line}: .*{needle}"):
        read_movement_log(path)


def test_malformed_project_files_name_file_and_line(sim_logs, tmp_path):
    path = tmp_path / "m.csv"
    write_movement_log(path, sim_logs[0])
    text = path.read_text()
    n_meta = sum(1 for ln in text.splitlines() if ln.startswith("#"))
    path.write_text(text.replace("# source: sim\n", ""))
    with pytest.raises(LogFormatError, match=rf"m\.csv:{n_meta}: metadata lacks source"):
        read_movement_log(path)
    path.write_text(_truncate(text))
    with pytest.raises(LogFormatError, match=rf"m\.csv:{len(text.splitlines())}: truncated"):
        read_movement_log(path)


def test_writer_refuses_missing_metadata_and_leaves_nothing(sim_logs, tmp_path):
    meta = dict(sim_logs[0].metadata)
    del meta["criterion"]
    with pytest.raises(ValueError, match="criterion"):
        write_movement_log(tmp_path / "m.csv", MovementLog(**{**sim_logs[0].__dict__,
                                                              "metadata": meta}))
    assert list(tmp_path.iterdir()) == []


def _variant(log: MovementLog, factor: float) -> MovementLog:
    """The movement with its torque scaled: a distinct file per movement."""
    return MovementLog(**{**log.__dict__, "tau": log.tau * factor})


def _rig_folder(root, sim_logs):
    """Three subjects' benchmark days, and one subject's two optimization runs."""
    made = {}
    n = 0
    for name, day in (("alice", "31-ago-2021"), ("alice", "08-set-2021"),
                      ("bob", "08-set-2021")):
        d = root / f"{name}-{day}"
        d.mkdir()
        for i, log in enumerate(sim_logs[:3]):
            n += 1
            log = _variant(log, 1.0 + 0.01 * n)
            p = d / f"g00_i{i + 1:02d}_K100.00_B50.00.csv"
            p.write_text(_rig_text(log))
            made[p.relative_to(root).as_posix()] = log
    for mode in ("const", "unconst"):
        d = root / "optLog" / f"carol_{mode}"
        d.mkdir(parents=True)
        for g in range(10):
            for i in range(5):
                n += 1
                log = _variant(sim_logs[(g + i) % 4], 1.0 + 0.01 * n)
                p = d / f"g{g:02d}_i{i:02d}_K{10 + i}.00_B{20 + g}.00.csv"
                text = _rig_text(log, indexed=True)
                if g == 9 and i == 4:
                    text = (d / "g08_i04_K14.00_B28.00.csv").read_text()  # a survivor's copy
                p.write_text(text)
                made[p.relative_to(root).as_posix()] = log
    return made


def test_logs_summary_and_table1(sim_logs, tmp_path, capsys):
    root = tmp_path / "logs"
    root.mkdir()
    made = _rig_folder(root, sim_logs)
    assert main(["logs", "summary", str(root), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == len(made)
    by_path = {r["path"]: r for r in rows}
    assert set(by_path) == set(made)
    r = by_path["optLog/carol_unconst/g03_i02_K12.00_B23.00.csv"]
    assert (r["subject"], r["mode"], r["generation"], r["individual"]) == (
        subject_label("carol"), "unconstrained", 3, 2)
    assert (r["K_rig"], r["B_rig"]) == (12.0, 23.0)
    log = made[r["path"]]
    # rig files print 6 significant digits: tau_rms to that precision, T_total likewise
    assert r["tau_rms"] == pytest.approx(log.tau_rms, rel=1e-5)
    assert r["T_total"] == pytest.approx(log.T_total, rel=1e-5)
    assert r["n_samples"] == len(log)
    # the project's first defaults (P = 500 mA/rad) make these gains stiff against the inner
    # loop: the laws are indistinguishable, and `--controller admittance` keeps them
    assert {x["controller"] for x in rows} == {"ambiguous"}
    copy = by_path["optLog/carol_const/g09_i04_K14.00_B29.00.csv"]
    assert copy["copy_of"] == "optLog/carol_const/g08_i04_K14.00_B28.00.csv"
    assert {x["subject"] for x in rows} == {subject_label(n) for n in ("alice", "bob", "carol")}

    assert main(["logs", "table1", str(root), "--json", "--out", str(tmp_path / "figs")]) == 0
    table = {t["stage"]: t for t in json.loads(capsys.readouterr().out)}
    # benchmark: each subject's latest day only (alice's 31-ago session is left out)
    bench = [made[p] for p in made if "08-set" in p]
    t = table["No optimization"]
    assert (t["n_movements"], t["n_subjects"]) == (6, 2)
    taus = np.array([by_path[p]["tau_rms"] for p in made if "08-set" in p])
    assert len(bench) == taus.size
    assert t["tau_rms_mean"] == pytest.approx(taus.mean(), rel=1e-12)
    assert t["tau_rms_sd"] == pytest.approx(taus.std(ddof=1), rel=1e-12)
    tenth = [by_path[p] for p in made if "carol_const/g09" in p]
    t = table["10th gen. constrained"]
    assert t["n_movements"] == 5                      # the survivor's copy counts
    assert t["T_total_mean"] == pytest.approx(np.mean([x["T_total"] for x in tenth]), rel=1e-12)
    assert (tmp_path / "figs" / "fig5_torque_profiles.png").stat().st_size > 10_000
    assert (tmp_path / "figs" / "fig6_generations.png").stat().st_size > 10_000


def test_logs_figures_and_text_table(sim_logs, tmp_path, capsys):
    """Figs. 5 and 6 of the logs as drawn (labels, titles, one line per subject and stage)
    and the fixed-width text of ``logs table1``."""
    from matplotlib.container import ErrorbarContainer

    from wristsim.riglogs.stats import plot_fig5, plot_fig6, summarize
    from wristsim.table1 import LOG_STAGES, PAPER_TABLE1

    root = tmp_path / "logs"
    root.mkdir()
    _rig_folder(root, sim_logs)
    logs, _ = read_movement_logs(root)
    rows = summarize(logs, root)
    alice, bob, carol = (subject_label(n) for n in ("alice", "bob", "carol"))
    fig = plot_fig5(rows, logs)
    assert [ax.get_title() for ax in fig.axes] == [st.label for st in LOG_STAGES]
    assert fig.axes[0].get_ylabel() == "interaction torque [Nm]"
    assert all(ax.get_xlabel() == "time [s]" for ax in fig.axes)
    # the benchmark: each subject's latest day (alice's 31 Aug left out), 3 movements each
    assert [ln.get_label() for ln in fig.axes[0].lines] == sorted([f"{alice} (n=3)",
                                                                   f"{bob} (n=3)"])
    assert all([ln.get_label() for ln in ax.lines] == [f"{carol} (n=5)"] for ax in fig.axes[1:])
    fig = plot_fig6(rows)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [f"{m}: {w}" for m in ("unconstrained", "constrained") for w in (
        "K (solid), B (dashed)", "metrics per generation", "10th generation gains")]
    for ax in fig.axes:
        if ax.get_ylabel() == "gain [rig units]":
            bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
            assert len(bars) == 2 and len(bars[0].lines[0].get_xdata()) == 10   # K, B
        elif ax.get_ylabel() in ("tau_rms [Nm] (solid)", "T_total [s] (dashed)"):
            assert len(ax.containers) == 1
        else:
            assert (ax.get_xlabel(), ax.get_ylabel()) == (K_LABEL, B_LABEL)   # one plane
            assert sum(len(c.get_offsets()) for c in ax.collections) == 5     # 10th gen.
    assert sum(ax.get_ylabel() == "gain [rig units]" for ax in fig.axes) == 2
    assert main(["logs", "table1", str(root)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("stage                      n subj     tau_rms [Nm]    T_total [s]   "
                        "paper: tau_rms, T_total")
    assert [ln[:24].rstrip() for ln in lines[1:]] == list(PAPER_TABLE1)
    assert lines[1].endswith("   0.15 ± 0.02, 4.86 ± 0.57") and lines[1][25:28] == "  6"


def test_bad_file_stops_the_command_unless_skip_bad(sim_logs, tmp_path, capsys):
    root = tmp_path / "logs"
    (root / "alice-08-set-2021").mkdir(parents=True)
    good = root / "alice-08-set-2021" / "g00_i01_K100.00_B50.00.csv"
    good.write_text(_rig_text(sim_logs[0]))
    bad = root / "alice-08-set-2021" / "g00_i02_K100.00_B50.00.csv"
    bad.write_text(_truncate(_rig_text(sim_logs[1])))
    assert main(["logs", "summary", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "g00_i02_K100.00_B50.00.csv:" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["logs", "summary", str(root), "--json", "--skip-bad"]) == 0
    out, err = capsys.readouterr()
    assert [r["path"] for r in json.loads(out)] == ["alice-08-set-2021/g00_i01_K100.00_B50.00.csv"]
    assert "skipped alice-08-set-2021/g00_i02_K100.00_B50.00.csv" in err
    logs, skipped = read_movement_logs(root, skip_bad=True)
    assert len(logs) == 1 and skipped[0][0].endswith("g00_i02_K100.00_B50.00.csv")


def test_round_trips_what_the_rig_loop_emits(sim_logs, tmp_path):
    """The rig loop writes through this writer: no period before the first tick and no
    command after the last one (NaN), true/false metadata, its own source."""
    log = sim_logs[3]
    dt = log.period.copy()
    dt[0] = np.nan                               # no period before the first tick
    cmd = log.current_cmd.copy()
    cmd[-1] = np.nan                             # the last tick's command never went out
    meta = {**log.metadata, "source": "emulated-rig", "passive": "true", "stopped_by": ""}
    path = tmp_path / "hw.csv"
    write_movement_log(path, dataclasses.replace(log, period=dt, current_cmd=cmd,
                                                 metadata=meta))
    back = read_movement_log(path)
    np.testing.assert_array_equal(back.q, log.q)
    np.testing.assert_array_equal(back.tau, log.tau)
    np.testing.assert_allclose(back.current, log.current, rtol=2.5e-16, atol=0)
    assert math.isnan(back.period[0]) and math.isnan(back.current_cmd[-1])
    assert back.metadata["source"] == "emulated-rig"
    assert (back.B_y, back.K_y) == (log.B_y, log.K_y)


def test_logs_follow_the_umask_like_every_other_output(sim_logs, tmp_path):
    """A log gets 0666 less the umask (0644 under 022), as open() makes files, not
    tempfile's 0600; replacing a log gives it the same mode."""
    path = tmp_path / "mode.csv"
    old = os.umask(0o022)
    try:
        write_movement_log(path, sim_logs[0])
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
        assert stat.S_IMODE(plain.stat().st_mode) == stat.S_IMODE(path.stat().st_mode)
        os.umask(0o027)
        write_movement_log(path, sim_logs[0])                    # replaced
        assert stat.S_IMODE(path.stat().st_mode) == 0o640
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mode.csv", "plain.txt"]


def _stopped_log(log: MovementLog, stopped_by: str) -> MovementLog:
    """``log`` as the rig loop writes a stopped movement: its last reading not measured."""
    tau, q = log.tau.copy(), log.q.copy()
    tau[-1] = q[-1] = np.nan
    meta = {**log.metadata, "source": "emulated-rig", "passive": "true",
            "stopped_by": stopped_by}
    return dataclasses.replace(log, tau=tau, q=q, metadata=meta)


def test_a_stopped_movement_reads_with_nan_where_it_was_not_measured(sim_logs, tmp_path):
    path = tmp_path / "stopped.csv"
    write_movement_log(path, _stopped_log(sim_logs[1], "sensor-timeout"))
    back = read_movement_log(path)
    assert back.stopped_by == "sensor-timeout"
    assert math.isnan(back.tau[-1]) and math.isnan(back.q[-1])
    np.testing.assert_array_equal(back.tau[:-1], sim_logs[1].tau[:-1])
    assert back.tau_rms == pytest.approx(float(np.sqrt(np.mean(sim_logs[1].tau[:-1] ** 2))))
    assert read_movement_log(tmp_path / "stopped.csv").T_total == sim_logs[1].T_total


def test_a_log_that_was_not_stopped_must_have_its_measurements(sim_logs, tmp_path):
    """NaN is 'not measured' only where the supervisor stopped the movement; inf never."""
    path = tmp_path / "bad.csv"
    write_movement_log(path, _stopped_log(sim_logs[1], ""))
    with pytest.raises(LogFormatError, match="field 1 is not finite"):
        read_movement_log(path)
    stopped = _stopped_log(sim_logs[1], "sensor-timeout")
    tau = stopped.tau.copy()
    tau[-1] = np.inf
    write_movement_log(path, dataclasses.replace(stopped, tau=tau))
    with pytest.raises(LogFormatError, match="field 3 is not finite"):
        read_movement_log(path)
