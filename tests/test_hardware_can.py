"""The CAN stack on python-can's virtual bus against the emulated devices: CiA 301/402 on the
bus, the sensor protocol, the unit conversion, the bus budget."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from hardware.ati import AtiDriver
from hardware.busload import CYCLE_FRAMES, bus_load, cycle_bits, frame_bits, max_rate_hz
from hardware.cia402 import (
    CW_DISABLE_OPERATION,
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    STATES,
    STATUSWORD,
    statusword_state,
)
from hardware.emulator import EmulatedRig
from hardware.emulator.ati import COUNTS_PER_TORQUE, GAUGE_OFFSETS, emulated_matrix
from hardware.epos import EposUnits
from hardware.rig import FLAGS, CanRig, SimRig
from hardware.session import RigSession
from wristsim.config import load_config
from wristsim.sim.populations import sample_subjects
from wristsim.sim.sensor import SensorModel

HW = {"hardware.heartbeat_consumer_ms": 500}      # see tests/test_hardware_loop.py
NODE = 1


def _cfg(**extra):
    return load_config(overrides={**HW, "task.timeout": 0.3, **extra})


def _controlwords(frames, node=NODE):
    """Every controlword the master sent, in bus order: (tick, source, value)."""
    out = []
    for f in frames:
        if f.can_id == 0x600 + node and f.data[0] == 0x2B and f.data[1:3] == b"\x40\x60":
            out.append((f.tick, "sdo", struct.unpack_from("<H", f.data, 4)[0]))
        elif f.can_id == 0x200 + node:
            _, cw = struct.unpack("<hH", f.data)
            out.append((f.tick, "rpdo", cw))
    return out


def _movement(session, cfg, tmp_path, B=0.5, K=1.0, seed=(1, 1, 0)):
    subject = sample_subjects(np.random.default_rng(1), 1, "healthy")
    meta = {"mode": "trial", "generation": 0, "individual": 0, "subject": "s",
            "criterion": cfg.passivity.criterion}
    return session.movement(B, K, tmp_path / "m.csv", meta, subject=subject, rng=[seed])


def test_start_up_and_shutdown_follow_cia_402_on_the_bus(tmp_path):
    cfg = _cfg()
    with RigSession(cfg, realtime=False) as session:
        bench = session.bench
        run = _movement(session, cfg, tmp_path)
        frames = bench.recorder.snapshot()
        states = list(bench.epos.states)
    assert run.result.stopped_by == ""
    # CiA 301 start-up: NMT reset communication first, the mode (0x6060 = -3) and the
    # mapping over SDO while pre-operational, NMT start before any PDO
    assert (frames[0].can_id, frames[0].data) == (0x000, bytes([0x82, NODE]))
    i_start = next(i for i, f in enumerate(frames) if f.can_id == 0 and f.data[0] == 0x01)
    mode = [f for f in frames[:i_start] if f.can_id == 0x600 + NODE and f.data[1:3] ==
            b"\x60\x60"]
    assert mode and struct.unpack_from("<b", mode[0].data, 4)[0] == -3
    first_pdo = min(i for i, f in enumerate(frames) if f.can_id in (0x80, 0x200 + NODE))
    assert first_pdo > i_start
    # CiA 402: shutdown, switch on, enable operation before the first SYNC ...
    cws = _controlwords(frames)
    first_sync = next(f.tick for f in frames if f.can_id == 0x80)
    up = [cw for tick, src, cw in cws if src == "sdo"]
    assert up[-3:] == [CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION]
    assert [s for _, s in states[:3]] == ["READY TO SWITCH ON", "SWITCHED ON",
                                          "OPERATION ENABLED"]
    assert all(tick < first_sync for tick, _ in states[:3])
    # ... no current before OPERATION ENABLED (the only RPDO before it carries 0 mA) ...
    rpdos = [(f.tick, *struct.unpack("<hH", f.data)) for f in frames if f.can_id == 0x200 + NODE]
    before = [r for r in rpdos if r[0] < first_sync]
    assert all(ma == 0 for _, ma, _ in before)
    # ... and the orderly end: current 0 first, then disable operation, then shutdown
    assert [(ma, cw) for _, ma, cw in rpdos[-3:]] == [
        (0, CW_ENABLE_OPERATION), (0, CW_DISABLE_OPERATION), (0, CW_SHUTDOWN)]
    assert [s for _, s in states[-2:]] == ["SWITCHED ON", "READY TO SWITCH ON"]


def test_safe_stop_is_zero_current_then_quick_stop_then_disable(tmp_path):
    from hardware.emulator.faults import Fault

    cfg = _cfg()
    with RigSession(cfg, [Fault("absurd-torque", 0.1)], realtime=False) as session:
        run = _movement(session, cfg, tmp_path)
        cmds = session.bench.recorder.current_commands(NODE)
        states = list(session.bench.epos.states)
    assert run.result.stopped_by == "absurd-torque"
    assert [(ma, cw) for _, ma, cw in cmds[-3:]] == [
        (0, CW_ENABLE_OPERATION), (0, CW_QUICK_STOP), (0, CW_DISABLE_VOLTAGE)]
    assert [s for _, s in states[-2:]] == ["QUICK STOP ACTIVE", "SWITCH ON DISABLED"]


def test_a_drive_in_fault_is_reset_by_the_rising_edge_of_bit_7(tmp_path):
    cfg = _cfg()
    with RigSession(cfg, realtime=False) as session:
        session.bench.epos.fault()
        assert statusword_state(session.rig.epos.statusword()) == "FAULT"
        session.rig.enable()
        assert statusword_state(session.rig.epos.statusword()) == "OPERATION ENABLED"
        frames = session.bench.recorder.snapshot()
        session.rig.shut_down()
    cws = [cw for _, src, cw in _controlwords(frames) if src == "sdo"]
    i = cws.index(0x80)
    assert cws[i - 1] & 0x80 == 0                     # a rising edge, not a level
    assert cws[i + 1:i + 4] == [CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION]


def test_the_drive_faults_by_itself_when_the_controller_heartbeat_stops():
    cfg = load_config(overrides={"hardware.heartbeat_consumer_ms": 100})
    with EmulatedRig(cfg) as bench:
        rig = CanRig(cfg)
        rig.open()
        try:
            rig.enable()
            assert bench.epos.state == "OPERATION ENABLED"
            time.sleep(0.15)       # the drive watches from the first heartbeat it sees on
            assert bench.epos.master_heartbeat is not None
            rig.epos.stop_heartbeat()                # the controller "dies"
            time.sleep(0.25)
            r = rig.read(0, time.monotonic() + 0.5)   # the drive checks at the next SYNC
            assert statusword_state(r.statusword) == "FAULT"
            assert 0x8130 in rig.epos.emergencies     # CiA 301 heartbeat error
        finally:
            rig.close()


def test_sensor_calibration_bias_and_torque_through_the_protocol():
    """The driver's FT = M (sg - bias) / cpt recovers the emulated torque within the
    rounding bound 0.5 sum_j |M_5j| / cpt, and a driver that ignored the bias would not."""
    cfg = _cfg()
    with EmulatedRig(cfg) as bench:
        rig = CanRig(cfg)
        rig.open()
        try:
            cal = rig.calibration
            np.testing.assert_array_equal(cal.matrix, emulated_matrix())
            assert cal.counts_per_torque == COUNTS_PER_TORQUE
            assert (cal.force_unit, cal.torque_unit) == (2, 3)
            np.testing.assert_array_equal(rig.ati.bias, GAUGE_OFFSETS)
            bound = cal.tz_rounding_bound
            assert bound == pytest.approx(0.5 * np.abs(emulated_matrix()[5]).sum() / 8000)
            for tau in np.linspace(-1.5, 1.5, 31):
                sg, status = bench.ati.gauges(tau)
                assert status == 0
                assert abs(rig.ati.torque(sg) - tau) <= bound + 1e-12
                # the cycle's Tz is the calibration's wrench, Tz row (the torque sign aside)
                tz = cal.wrench(np.asarray(sg, float), rig.ati.bias)[5]
                assert rig.ati.torque(sg) == pytest.approx(cfg.hardware.torque_sign * tz,
                                                           rel=1e-12, abs=1e-15)
            sg, _ = bench.ati.gauges(0.0)
            raw = cal.wrench(np.asarray(sg, float), np.zeros(6))[5]
            assert abs(raw) > 100 * bound             # the offsets matter
        finally:
            rig.close()


def test_unit_conversion_at_the_edge():
    cfg = load_config()
    u = EposUnits.from_config(cfg)
    kr, cpr = cfg.rig.gear_ratio, cfg.rig.encoder_counts_per_rev
    assert u.angle(cpr) == pytest.approx(2 * np.pi / kr)             # one motor turn
    assert u.angle(1) == pytest.approx(0.8976e-3, rel=1e-3)          # 0.898 mrad per qc
    assert u.velocity(60) == pytest.approx(2 * np.pi / kr)           # 60 rpm = 1 rev/s
    assert u.counts(u.angle(12345)) == 12345
    assert u.rpm(u.velocity(-321)) == -321
    # one encoder step for the drive and the simulated encoder: the config's
    assert u.rad_per_qc == cfg.rig.encoder_step == SensorModel(cfg, None).angle_step
    assert load_config(overrides={"rig.encoder_counts_per_rev": 0}).rig.encoder_step == 0.0
    with pytest.raises(ValueError):
        EposUnits.from_config(load_config(overrides={"rig.encoder_counts_per_rev": 0}))
    # mA on the bus, A everywhere else; the set value saturates at int16
    assert u.amps(1234) == pytest.approx(1.234) and u.milliamps(-1.2344) == -1234
    assert u.milliamps(u.amps(-4321)) == -4321
    assert u.milliamps(40.0) == 32767 and u.milliamps(-40.0) == -32768


def test_the_drive_and_the_emulator_share_one_cia_402_table(tmp_path):
    """Every state the emulated drive takes is read back over SDO and TPDO 1 as itself."""
    assert [statusword_state(STATUSWORD[name]) for name, _, _ in STATES] == \
        [name for name, _, _ in STATES]
    cfg = _cfg()
    with RigSession(cfg, realtime=False) as session:
        rig, dev = session.rig, session.bench.epos
        seen = {}
        for cw in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION, CW_QUICK_STOP,
                   CW_DISABLE_VOLTAGE):
            rig.epos.node.sdo[0x6040].raw = cw
            seen[dev.state] = statusword_state(rig.epos.statusword())
        dev.fault()
        r = rig.read(0, time.monotonic() + 1.0)              # TPDO 1 of one SYNC cycle
        seen[dev.state] = statusword_state(r.statusword)
        assert r.flags & FLAGS["drive-fault"]
    assert seen == {name: name for name in ("READY TO SWITCH ON", "SWITCHED ON",
                                            "OPERATION ENABLED", "QUICK STOP ACTIVE",
                                            "SWITCH ON DISABLED", "FAULT")}


def test_a_cycle_reads_drive_units_and_reports_si(tmp_path):
    """The TPDOs carry qc, rpm and mA (:class:`hardware.epos.DriveSample`); the reading is
    in rad, rad/s and A, through :class:`EposUnits` only."""
    cfg = _cfg()
    with EmulatedRig(cfg) as bench:
        bench.attach(None)
        rig = CanRig(cfg)
        rig.open()
        try:
            u = rig.epos.units
            bench.epos.current_a = 1.2341                    # the current actual value
            bench.epos.position_offset_qc = 250              # the handler turned 250 qc
            r = rig.read(0, time.monotonic() + 1.0)           # one SYNC cycle
            d = rig.epos.sample()                             # that cycle's TPDOs, as sent
            assert (d.position_qc - rig.offset_qc, d.velocity_rpm, d.current_ma) == \
                (250, 0, 1234)
            assert r.q == u.angle(250) == pytest.approx(250 * cfg.rig.encoder_step)
            assert r.qvel == 0.0 and r.current == u.amps(1234) == pytest.approx(1.234)
            # the command: A out, mA on the bus, the A actually sent back
            assert rig.command_current(1, 0.98765) == u.amps(988)
            rig.angle_now()                                   # SDO round trip: seen
            assert bench.recorder.current_commands(NODE)[-1][1] == 988
        finally:
            rig.close()


def test_cycle_bus_budget():
    """Eq. (L1) against the frame layout: 44 + 8n bits, stuffing up to (33 + 8n)/4."""
    assert frame_bits(0, stuffed=False) == 44 and frame_bits(8, stuffed=False) == 108
    assert frame_bits(8) == 108 + (33 + 64) // 4 == 132
    assert cycle_bits(stuffed=False) == sum(44 + 8 * n for _, n in CYCLE_FRAMES)
    assert len(CYCLE_FRAMES) == 7
    # the rig's 250 kbit/s carries about 370 cycles per second, 1 Mbit/s about 1500
    assert 300 < max_rate_hz(250_000) < 400
    assert max_rate_hz(1_000_000) > 1000
    assert bus_load(100.0, 250_000) == pytest.approx(cycle_bits() * 100 / 250_000)


def test_simrig_refuses_ticks_out_of_order():
    cfg = load_config()
    sim = SimRig(cfg, sample_subjects(np.random.default_rng(1), 1, "healthy"), [(1,)])
    sim.sample(0)
    with pytest.raises(RuntimeError):
        sim.sample(2)


def test_ati_driver_flags_a_short_reply_as_corrupt():
    cfg = _cfg()
    with EmulatedRig(cfg) as bench:
        rig = CanRig(cfg)
        rig.open()
        try:
            ati: AtiDriver = rig.ati
            # a reply of the wrong length straight from the sensor's identifier, read by the
            # loop's own thread (no request: only the emulator's frame is on the bus)
            rig.cycle.own()
            ati.begin_cycle()
            bench.network.send_message(0x7F0, b"\x00\x01\x02")
            rig.cycle.receive(time.monotonic() + 0.5, sync=False)
            r = ati.reading()
            assert r is not None and r.corrupt
        finally:
            rig.close()


def test_hardware_config_is_validated():
    from wristsim.config import ConfigError

    for key, value in (("hardware.torque_sign", 0), ("hardware.bitrate", 5_000_000),
                       ("hardware.epos_node_id", 128), ("hardware.reply_deadline", 0.0),
                       ("hardware.interface", 3)):
        with pytest.raises(ConfigError, match=key.split(".")[1]):
            load_config(overrides={key: value})
