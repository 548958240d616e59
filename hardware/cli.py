"""``wristsim rig trial|optimize|check``, registered through the ``wristsim.commands`` entry
point (``wristsim`` never imports ``hardware``).

``--interface socketcan --channel can0`` talks to the rig; ``--interface virtual`` runs the
same CAN stack against the emulated rig (an EPOS and an ATI Net CAN emulator backed by the
simulator) on python-can's virtual bus, where ``--fault KIND[@SECONDS]`` injects faults.
On the virtual bus the loop is free-running by default (each tick as soon as all of its
replies are in: the emulated devices share this process, and their physics cannot promise an
answer within a real-time deadline); ``--realtime`` paces it. Bad input: one ``error:``
line, exit status 2, nothing written. A rig that does not answer,
or a session stopped before its run finished: an ``error:`` line and exit status 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from wristsim.cli.common import (
    UsageError,
    add_common_options,
    add_subject_options,
    check_population,
    config_from_args,
)
from wristsim.config import CRITERIA, MODES, Config, ConfigError

__all__ = ["register"]


def _config(args: argparse.Namespace, extra: dict | None = None) -> Config:
    cfg = config_from_args(args)
    changes = dict(extra or {})
    for flag in ("interface", "channel", "bitrate"):
        v = getattr(args, flag, None)
        if v is not None:
            changes[f"hardware.{flag}"] = v
    if getattr(args, "criterion", None):
        changes["passivity.criterion"] = args.criterion
    return cfg.with_overrides(changes) if changes else cfg


def _faults(args: argparse.Namespace, cfg: Config) -> list:
    from hardware.emulator.faults import parse_fault

    try:
        faults = [parse_fault(text) for text in args.fault or []]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if faults and cfg.hardware.interface != "virtual":
        raise UsageError("--fault is injected by the emulated rig: use --interface virtual")
    return faults


def _realtime(args: argparse.Namespace, cfg: Config) -> bool:
    """A real rig always runs in real time; the emulated rig only with ``--realtime``."""
    return cfg.hardware.interface != "virtual" or args.realtime


def _prompt(args: argparse.Namespace):
    if args.auto:
        return None

    def ask(text: str) -> str:
        print(text, end="", file=sys.stderr, flush=True)
        line = sys.stdin.readline()
        return line if line else "q"          # end of input ends the session
    return ask


def _rig_errors():
    import can

    from hardware.ati import SensorError
    from hardware.epos import DriveError
    from hardware.loop import StartRefused

    return (DriveError, SensorError, StartRefused, OSError, can.CanError)


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 1


def cmd_trial(args: argparse.Namespace) -> int:
    """One movement on the rig with fixed gains; print its metrics (``--json``)."""
    from hardware.loop import check_gains
    from hardware.session import RigSession
    from wristsim.cli.common import gain_pairs
    from wristsim.sim.populations import sample_subjects

    cfg = _config(args)
    ((B, K),) = gain_pairs([args.gains])
    faults = _faults(args, cfg)
    log = Path(args.log)
    if not log.parent.exists():
        raise UsageError(f"--log {args.log}: folder {log.parent} does not exist")
    m = check_gains(cfg, B, K, None, args.allow_non_passive)       # before the bus opens
    subject = sample_subjects(np.random.default_rng(args.subject_seed), 1,
                              check_population(args.population))
    prompt = _prompt(args)
    try:
        with RigSession(cfg, faults, realtime=_realtime(args, cfg)) as session:
            if prompt is not None and prompt("Handler at neutral? Enter starts the movement, "
                                             "q cancels: ").strip().lower().startswith("q"):
                return _fail("cancelled by the operator before the movement")
            run = session.movement(B, K, log, {"mode": "trial", "generation": "",
                                               "individual": "",
                                               "subject": f"{args.population}#"
                                                          f"{args.subject_seed}",
                                               "criterion": cfg.passivity.criterion,
                                               "seed": args.seed},
                                   subject=subject, rng=np.random.default_rng(args.seed),
                                   allow_non_passive=args.allow_non_passive,
                                   passivity_margin=m)
    except _rig_errors() as exc:
        return _fail(str(exc))
    res = run.result
    row = {**res.outcome_fields(), "stopped_by": res.stopped_by or None,
           "stop_latency_periods": run.stop_latency_periods, "log": str(run.log),
           "B": B, "K": K, "passive": bool(m >= 0), "margin": m,
           "ticks": res.n_ticks,
           "jitter_ms": {"p50": 1e3 * res.timing.jitter_p50, "p99": 1e3 * res.timing.jitter_p99,
                         "max": 1e3 * res.timing.jitter_max},
           "overruns": res.timing.overruns}
    if args.json:
        print(json.dumps(row, indent=2))
        return 0
    print(f"B = {B:g} Nms/rad, K = {K:g} Nm/rad ({'passive' if m >= 0 else 'NOT passive'} "
          f"under '{cfg.passivity.criterion}'): tau_rms = {row['tau_rms']:.4f} Nm, T_total = "
          f"{row['T_total']:.2f} s, {row['reason'] or 'completed'}")
    if res.stopped_by:
        print(f"stopped by {res.stopped_by}: current set value 0 within "
              f"{run.stop_latency_periods} period(s)")
    print(f"log: {run.log}")
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    """NSGA-II on the rig: one movement per individual, resumable across sessions."""
    from hardware.evaluator import MovementAborted, SessionStopped
    from hardware.loop import NonPassiveRefused
    from hardware.optimize import rig_optimize
    from optim.ledger import LEDGER_NAME, LedgerError
    from optim.repair import NoPassivePoint
    from optim.runner import ConfigMismatch, ResumeError, UnsafeController

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a folder")
    if not out.exists() and not out.parent.exists():
        raise UsageError(f"--out {args.out}: parent folder {out.parent} does not exist")
    extra = {}
    for flag, key in (("generations", "optim.generations"), ("pop", "optim.pop_size"),
                      ("seed", "optim.seed"), ("mode", "optim.mode")):
        if getattr(args, flag) is not None:
            extra[key] = getattr(args, flag)
    try:
        if args.resume is not None:
            if not (out / LEDGER_NAME).exists():
                raise UsageError(f"--out {args.out}: no {LEDGER_NAME} to resume from")
            if extra or args.set or args.config or args.criterion:
                raise UsageError("--resume continues the run with its own config; only "
                                 "--interface, --channel, --auto, --fault may change")
            cfg = None
            hardware = {k: getattr(args, k) for k in ("interface", "channel")
                        if getattr(args, k) is not None}
            base = _resumed_config(out, args)
            session_cfg = base.with_overrides(
                {"hardware.interface": hardware.get("interface", base.hardware.interface)})
            faults = _faults(args, session_cfg)
        else:
            cfg = _config(args, extra)
            hardware = None
            faults = _faults(args, cfg)
            session_cfg = cfg
            check_population(args.population)
        run_id = rig_optimize(out, cfg, resume=args.resume, hardware=hardware,
                              population=args.population, subject_seed=args.subject_seed,
                              patient=args.patient or "", faults=faults,
                              allow_non_passive=args.allow_non_passive,
                              realtime=_realtime(args, session_cfg), prompt=_prompt(args),
                              progress=sys.stderr)
    except (NonPassiveRefused, NoPassivePoint, ConfigMismatch, ResumeError, LedgerError,
            ConfigError) as exc:
        raise UsageError(str(exc)) from None
    except (MovementAborted, SessionStopped, UnsafeController) as exc:
        run = args.resume if args.resume is not None else _last_run(out)
        return _fail(f"{exc}. Continue with: wristsim rig optimize --out {out} --resume {run}")
    except _rig_errors() as exc:
        return _fail(str(exc))
    from optim.ledger import Ledger

    with Ledger(out / LEDGER_NAME) as ledger:
        rows = ledger.evaluations(run_id)
    print(f"run {run_id}: {len(rows)} movements in {out / LEDGER_NAME}, logs in {out / 'logs'}")
    return 0


def _resumed_config(out: Path, args: argparse.Namespace) -> Config:
    from optim.ledger import LEDGER_NAME, Ledger

    with Ledger(out / LEDGER_NAME) as ledger:
        return Config.from_dict(ledger.run(args.resume)["config"])


def _last_run(out: Path) -> int:
    """The id of the newest run in the ledger of ``out`` (the one a stopped session made)."""
    from optim.ledger import LEDGER_NAME, Ledger

    with Ledger(out / LEDGER_NAME) as ledger:
        return int(ledger.runs()[-1]["id"])


def cmd_check(args: argparse.Namespace) -> int:
    """First power-up check: talk to both devices, print what they report; no motion."""
    import time

    from hardware.busload import bus_load, cycle_bits, max_rate_hz
    from hardware.session import RigSession

    cfg = _config(args)
    hw = cfg.hardware
    try:
        with RigSession(cfg, (), realtime=True) as session:
            rig = session.rig
            status = rig.status()
            # a few SYNC cycles with the drive disabled: do the PDOs and replies come back?
            # (the emulated devices are not held to the real-time deadline: see the notes)
            wait = (hw.reply_deadline * cfg.control.period if hw.interface != "virtual"
                    else 1.0)
            t_reply = []
            missing = 0
            for k in range(20):
                t0 = time.monotonic()
                r = rig.read(k, t0 + wait)
                if r.flags:
                    missing += 1
                t_reply.append(time.monotonic() - t0)
                time.sleep(cfg.control.period)
            status["angle_rad"] = rig.angle_now()
    except _rig_errors() as exc:
        return _fail(str(exc))
    status["bus"] = {"interface": hw.interface, "channel": hw.channel, "bitrate": hw.bitrate,
                     "rate_hz": cfg.control.rate_hz, "bits_per_cycle": cycle_bits(),
                     "load": bus_load(cfg.control.rate_hz, hw.bitrate),
                     "max_rate_hz": max_rate_hz(hw.bitrate),
                     "cycles_tried": 20, "cycles_incomplete": missing,
                     "reply_ms_p50": 1e3 * float(np.median(t_reply)),
                     "reply_ms_max": 1e3 * float(np.max(t_reply))}
    if args.json:
        print(json.dumps(status, indent=2))
        return 0 if missing == 0 else 1
    e, s, b = status["epos"], status["sensor"], status["bus"]
    print(f"EPOS node {e['node_id']}: NMT {e['nmt_state']}, CiA 402 {e['cia402_state']}, "
          f"vendor 0x{e['vendor_id']:X}, product 0x{e['product_code']:08X}, software "
          f"0x{e['software_version']:04X}, hardware 0x{e['hardware_version']:04X}, current "
          f"limits {e['continuous_current_ma']} / {e['output_current_ma']} mA, heartbeat "
          f"{e['heartbeat_ms']} ms")
    print(f"ATI Net CAN base 0x{s['base_id']:X}: serial {s['serial']}, firmware "
          f"{s['firmware']}, {s['counts_per_force']} counts/N, {s['counts_per_torque']} "
          f"counts/Nm, Tz rounding <= {s['tz_rounding_bound_nm']:.2e} Nm")
    print("  calibration matrix:")
    for row in s["calibration_matrix"]:
        print("   " + " ".join(f"{v:+.5f}" for v in row))
    print("  bias [counts]: " + " ".join(f"{v:.1f}" for v in s["bias_counts"]))
    print(f"handler angle {status['angle_rad']:+.4f} rad (zeroed at start-up)")
    print(f"bus {b['interface']}:{b['channel']} at {b['bitrate']} bit/s: {b['bits_per_cycle']} "
          f"bits per cycle (worst-case stuffing) = {100 * b['load']:.1f} % load at "
          f"{b['rate_hz']:g} Hz (full at {b['max_rate_hz']:.0f} Hz); {20 - missing}/20 test "
          f"cycles complete, replies in {b['reply_ms_p50']:.2f} ms (max "
          f"{b['reply_ms_max']:.2f} ms)")
    return 0 if missing == 0 else 1


def _bus_options(p: argparse.ArgumentParser) -> None:
    add_common_options(p)
    p.add_argument("--interface", help="python-can interface (socketcan on the rig; virtual: "
                   "the emulated rig); default hardware.interface")
    p.add_argument("--channel", help="CAN channel, e.g. can0; default hardware.channel")
    p.add_argument("--bitrate", type=int, help="bit/s; default hardware.bitrate")


def _movement_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--auto", action="store_true", help="no operator prompt (emulated rig)")
    p.add_argument("--fault", action="append", metavar="KIND[@SECONDS]",
                   help="inject a fault on the emulated rig: sensor-silence, heartbeat-loss, "
                   "drive-fault, corrupt-frame, absurd-torque, encoder-jump, rx-exception "
                   "(SECONDS of movement time in the session, default 0.5; repeatable)")
    p.add_argument("--realtime", action="store_true",
                   help="emulated rig: hold the ticks to real time (default there: free-running, "
                   "each tick as soon as its replies are in; a real rig always runs in real "
                   "time)")
    p.add_argument("--allow-non-passive", action="store_true",
                   help="let controllers the criterion calls non-passive move the rig")
    p.add_argument("--criterion", choices=CRITERIA,
                   help="passivity criterion; default passivity.criterion")


_SUBJECT_NOTE = ("--population and --subject-seed choose the emulated rig's simulated subject "
                 "(a real rig has its person)")
_RUN_SUBJECT_NOTE = ("--population and --subject-seed choose the emulated rig's simulated "
                     "subject and are the run's subject record in the ledger (on a real rig "
                     "--patient names the person)")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``rig trial``, ``rig optimize`` and ``rig check`` to the command line."""
    rig = sub.add_parser("rig", help="the real rig over CAN (or the emulated rig)")
    rsub = rig.add_subparsers(dest="rig_command", required=True, metavar="RIG_COMMAND")

    p = rsub.add_parser("trial", help="one movement on the rig with fixed gains",
                        description=_SUBJECT_NOTE)
    _bus_options(p)
    _movement_options(p)
    p.add_argument("--gains", nargs=2, required=True, metavar=("B", "K"),
                   help="B_y [Nms/rad] and K_y [Nm/rad]")
    add_subject_options(p, seed_default=0,
                        seed_help="emulated rig: seed of the sensor and motor noise")
    p.add_argument("--log", default="rig-trial.csv", help="the movement's CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(rig_handler=cmd_trial)

    p = rsub.add_parser("optimize", help="NSGA-II on the rig, one movement per individual",
                        description=_RUN_SUBJECT_NOTE)
    _bus_options(p)
    _movement_options(p)
    p.add_argument("--mode", choices=MODES,
                   help="default optim.mode (constrained)")
    p.add_argument("--generations", type=int)
    p.add_argument("--pop", type=int)
    add_subject_options(p, seed_help="optimizer seed; default optim.seed")
    p.add_argument("--patient", help="label of the person on the rig (stored in the ledger)")
    p.add_argument("--out", default="rig-run", help="output folder (ledger, logs/)")
    p.add_argument("--resume", type=int, metavar="RUN_ID", help="continue a run")
    p.set_defaults(rig_handler=cmd_optimize)

    p = rsub.add_parser("check", help="first power-up check of both devices (no motion)")
    _bus_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(rig_handler=cmd_check)

    handlers["rig"] = lambda args: args.rig_handler(args)
