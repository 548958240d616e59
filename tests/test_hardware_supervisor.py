"""The supervisor's conditions one by one, and Ctrl-C during a movement on the emulated rig."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest
from conftest import FIRST_READING

from hardware.cia402 import OPERATION_ENABLED, STATUSWORD
from hardware.optimize import rig_optimize
from hardware.rig import FLAGS, RigReading
from hardware.session import RigSession
from hardware.supervisor import (
    CONTROLLER_STOPS,
    FLAG_REASONS,
    LIMIT_REASONS,
    OPERATOR_ABORT,
    READING_FAULTS,
    RIG_FAULTS,
    STOP_REASONS,
    Supervisor,
)
from optim.ledger import Ledger
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects
from wristsim.sim.task import REASONS, Task

HW = {"hardware.heartbeat_consumer_ms": 500}      # see tests/test_hardware_loop.py
OK = RigReading(q=0.1, qvel=0.5, tau=0.05, current=0.5,
                statusword=STATUSWORD[OPERATION_ENABLED], flags=0)


def _reading(**kw) -> RigReading:
    return RigReading(**{**OK.__dict__, **kw})


def test_each_condition_stops_and_the_first_listed_wins():
    cfg = load_config(FIRST_READING)
    hw = cfg.hardware
    assert Supervisor(cfg).check(OK) == ""
    cases = {
        "rx-exception": _reading(flags=FLAGS["rx-exception"] | FLAGS["sensor-timeout"]),
        "heartbeat-timeout": _reading(flags=FLAGS["heartbeat-timeout"]),
        "drive-timeout": _reading(flags=FLAGS["drive-timeout"], q=float("nan")),
        "drive-fault": _reading(flags=FLAGS["drive-fault"]),
        "sensor-timeout": _reading(flags=FLAGS["sensor-timeout"], tau=float("nan")),
        "sensor-corrupt": _reading(flags=FLAGS["sensor-corrupt"]),
        "sensor-error": _reading(flags=FLAGS["sensor-error"]),
        "non-finite": _reading(qvel=float("inf")),
        "absurd-torque": _reading(tau=1.01 * hw.torque_limit),
        "range-limit": _reading(q=1.01 * hw.range_limit),
        "velocity-limit": _reading(qvel=-1.01 * hw.velocity_limit),
        "current-limit": _reading(current=1.01 * hw.current_limit),
    }
    for reason, r in cases.items():
        assert Supervisor(cfg).check(r) == reason, reason
        assert reason in STOP_REASONS
    # just inside every limit: no stop
    inside = _reading(tau=0.99 * hw.torque_limit, q=0.99 * hw.range_limit,
                      qvel=0.99 * hw.velocity_limit, current=0.99 * hw.current_limit)
    assert Supervisor(cfg).check(inside) == ""
    # an encoder jump needs the previous tick's angle
    s = Supervisor(cfg)
    assert s.check(_reading(q=0.0)) == ""
    assert s.check(_reading(q=1.01 * hw.encoder_jump)) == "encoder-jump"
    s = Supervisor(cfg)
    assert s.check(_reading(q=0.0)) == ""
    assert s.check(_reading(q=0.99 * hw.encoder_jump)) == ""


def test_stop_reasons_come_in_named_groups():
    # the groups partition the reasons, in the supervisor's order (first listed wins)
    assert STOP_REASONS == (*FLAG_REASONS, *READING_FAULTS, *LIMIT_REASONS, OPERATOR_ABORT)
    assert len(set(STOP_REASONS)) == len(STOP_REASONS)
    # every cycle flag but the loop's own (late, stop) is a flag reason
    assert set(FLAG_REASONS) == set(FLAGS) - {"late", "stop"}
    # faults of the rig: not scored; the controller's stops: scored as unstable
    assert RIG_FAULTS == {"rx-exception", "heartbeat-timeout", "drive-timeout", "drive-fault",
                          "sensor-timeout", "sensor-corrupt", "sensor-error", "non-finite",
                          "absurd-torque", "encoder-jump", "operator-abort"}
    assert CONTROLLER_STOPS == {"range-limit", "velocity-limit", "current-limit",
                                "energy-bound"}
    assert RIG_FAULTS | CONTROLLER_STOPS == set(STOP_REASONS)
    assert not RIG_FAULTS & CONTROLLER_STOPS


def test_passivity_observer_bound_and_task_instability_stop_the_motor():
    cfg = load_config(FIRST_READING)
    task = Task(cfg, 1)
    T = cfg.control.period
    # energy leaves the robot: tau qdot < 0, until E < -task.energy_bound (eq. T2)
    s = Supervisor(cfg)
    k = 0
    while True:
        task.update(k * T, np.array([0.0]), np.array([1.0]), np.array([-0.5]))
        reason = s.check(_reading(q=0.0, qvel=1.0, tau=-0.5), task)
        if reason:
            break
        k += 1
    assert reason == "energy-bound"
    assert task.energy[0] < -cfg.task.energy_bound <= task.energy[0] + 0.5 * T * 1.0 + 1e-12
    # one bound for both: the task ended the movement on "energy" at the same tick
    assert REASONS[task.reason_code[0]] == "energy" and task.t_end[0] == k * T
    assert "energy-bound" not in RIG_FAULTS and "operator-abort" in RIG_FAULTS


def test_ctrl_c_stops_the_motor_at_once(tmp_path):
    cfg = load_config(FIRST_READING, overrides={**HW, "task.timeout": 20.0})
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    with RigSession(cfg, realtime=False) as session:
        bench, stop_waiting = session.bench, threading.Event()

        def press_ctrl_c() -> None:          # once the movement is 20 ticks in
            while not stop_waiting.is_set():
                if bench.sim is not None and bench.movement_tick >= 20:
                    os.kill(os.getpid(), signal.SIGINT)
                    return
                stop_waiting.wait(0.002)

        thread = threading.Thread(target=press_ctrl_c)
        thread.start()
        try:
            run = session.movement(0.5, 1.0, tmp_path / "m.csv", meta, subject=subject,
                                   rng=[(1,)])
        finally:
            stop_waiting.set()
            thread.join()
        cmds = session.bench.recorder.current_commands(cfg.hardware.epos_node_id)
    res = run.result
    assert res.stopped_by == "operator-abort"
    # the interrupt lands in the tick the loop was in: the stop frames go out in that tick
    assert [(ma, cw) for _, ma, cw in cmds[-3:]] == [(0, 0x0F), (0, 0x02), (0, 0x00)]
    assert cmds[-3][0] == res.stop_tick >= 20
    assert run.stop_latency_periods == 1
    assert "# stopped_by: operator-abort" in (tmp_path / "m.csv").read_text()


@pytest.mark.parametrize("allow", [True])
def test_unconstrained_search_on_the_rig_is_recorded_in_the_ledger(tmp_path, allow):
    cfg = load_config(
        FIRST_READING, overrides={**HW, "task.timeout": 0.2, "optim.mode": "unconstrained",
                                 "optim.pop_size": 2, "optim.generations": 1})
    rig_optimize(tmp_path, cfg, allow_non_passive=allow, realtime=False)
    with Ledger(tmp_path / "ledger.sqlite") as ledger:
        assert any(e.startswith("rig: --allow-non-passive") for e in ledger.events(1))
        assert len(ledger.evaluations(1)) == 2
