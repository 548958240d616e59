"""A rig optimization's folder with stopped movements reads and summarizes.

Real emulated ``rig optimize`` runs (CANopen over python-can's virtual bus against the
emulated EPOS and ATI sensor): a fault stops the session's second movement, whose log the
rig loop writes with ``nan`` where the stop's reading was not measured (the sensor that did
not answer, the frame that could not be decoded); the resumed session finishes the run. The
log reader reads the stopped log (NaN there, the stop reason from its header), and
``wristsim logs summary`` of the folder lists it with its stop reason.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from wristsim.cli.main import main
from wristsim.riglogs.reader import read_movement_log, read_movement_logs
from wristsim.riglogs.stats import summarize, table1

FAST = ["--set", "task.timeout=0.4", "--set", "hardware.heartbeat_consumer_ms=500"]
#: fault -> the supervisor's stop reason
STOPS = {"sensor-silence": "sensor-timeout", "corrupt-frame": "sensor-corrupt",
         "rx-exception": "rx-exception"}
#: the second movement of the session (41 ticks each at 0.4 s and 100 Hz), 0.1 s in
SECOND = 0.41 + 0.1


@pytest.fixture(scope="module", params=sorted(STOPS))
def stopped_run(request, tmp_path_factory):
    kind = request.param
    out = tmp_path_factory.mktemp(kind) / "run"
    args = ["rig", "optimize", "--interface", "virtual", "--auto", "--out", str(out)]
    assert main([*args, "--generations", "1", "--pop", "2", *FAST,
                 "--fault", f"{kind}@{SECOND}"]) == 1                      # stopped
    assert main([*args, "--resume", "1"]) == 0                             # finished
    return kind, out


def test_the_stopped_log_reads_with_nan_and_its_stop_reason(stopped_run):
    kind, out = stopped_run
    logs = sorted(p.name for p in (out / "logs").glob("*.csv"))
    assert logs == ["run1_g01_i00.csv", "run1_g01_i01.csv", "run1_g01_i01_stopped1.csv"]
    log = read_movement_log(out / "logs" / "run1_g01_i01_stopped1.csv")
    assert log.stopped_by == STOPS[kind]
    last = np.array([log.q[-1], log.qvel[-1], log.tau[-1], log.current[-1]])
    assert np.isnan(last).any()                          # the stop's reading, not measured
    rest = np.concatenate([log.q[:-1], log.qvel[:-1], log.tau[:-1], log.current[:-1]])
    assert np.isfinite(rest).all()                       # every reading before it measured
    assert log.T_total == pytest.approx(0.1) and math.isfinite(log.tau_rms)
    for name in ("run1_g01_i00.csv", "run1_g01_i01.csv"):
        done = read_movement_log(out / "logs" / name)
        assert done.stopped_by == "" and np.isfinite(done.tau).all()


def test_logs_summary_lists_the_stopped_movement_with_its_reason(stopped_run, capsys):
    kind, out = stopped_run
    assert main(["logs", "summary", str(out), "--json"]) == 0
    rows = {r["path"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == {"logs/run1_g01_i00.csv", "logs/run1_g01_i01.csv",
                         "logs/run1_g01_i01_stopped1.csv"}
    stopped = rows["logs/run1_g01_i01_stopped1.csv"]
    assert stopped["stopped_by"] == STOPS[kind]
    assert stopped["tau_rms"] is not None and stopped["T_total"] == pytest.approx(0.1)
    assert rows["logs/run1_g01_i00.csv"]["stopped_by"] is None
    assert main(["logs", "summary", str(out)]) == 0
    text = capsys.readouterr().out
    line = next(x for x in text.splitlines() if "_stopped1.csv" in x)
    assert line.endswith(f"stopped by {STOPS[kind]}")


def test_table1_counts_the_measured_movements_not_the_stopped_one(stopped_run):
    """Table I's first generation is the logs' generation 0 (the paper's numbering), the
    ledger's first is 1: renumbered here, the two measured movements count, the stopped
    one (a part of a movement, run again on resume) does not."""
    _, out = stopped_run
    logs, skipped = read_movement_logs(out)
    assert skipped == []
    rows = [dataclasses.replace(r, generation=0) for r in summarize(logs, out)]
    first = {r["stage"]: r for r in table1(rows)}["1st gen. constrained"]
    assert first["n_movements"] == 2
    measured = [r for r in logs if not r.stopped_by]
    assert first["tau_rms_mean"] == pytest.approx(np.mean([r.tau_rms for r in measured]))
