"""``wristsim rig trial|optimize|check``, registered through the ``wristsim.commands`` entry
point (``wristsim`` never imports ``hardware``).

``--interface socketcan --channel can0`` talks to the rig; ``--interface virtual`` runs the
same CAN stack against the emulated rig (an EPOS and an ATI Net CAN emulator backed by the
simulator) on python-can's virtual bus in this process, ``--interface unix`` in a child
process (:mod:`hardware.emulator.process`); there ``--fault KIND[@SECONDS]`` injects faults and
the loop is free-running by default (each tick as soon as all of its replies are in: the
emulated physics cannot promise a real-time answer); ``--realtime`` paces it.

Refused as bad input before the bus opens: a ``--log`` that cannot be written (a folder, a
path under a file, a folder not writable), a ``--fault`` whose onset lies beyond the
session's last possible tick (:func:`hardware.emulator.faults.check_reachable`), a control
rate whose cycle needs more than the bus (:func:`hardware.busload.overload`; ``rig check``
only warns, with a ``warning:`` line), a negative seed. Without ``--log``, ``rig trial``
never overwrites a log: it writes ``rig-trial.csv``, or ``rig-trial-N.csv`` with the first
free ``N``, and prints the name.

Exit status: 0 done; 1 the rig did not answer, the operator cancelled, a session stopped
before its run finished, or (``rig check``) a test cycle was incomplete; 2 bad input (one
``error:`` line, nothing run or written); 3 (:data:`EXIT_STOPPED`, ``rig trial``) the
supervisor stopped the movement: its log and metrics are still written, and the metrics'
``tau_rms`` and ``T_total`` are the optimizer's penalty values (``"penalized": true``), the
measured ones are ``tau_rms_measured`` and ``T_total_measured``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hardware.interfaces import is_emulated
from hardware.realtime import parse_priority
from wristsim.cli.common import (
    UsageError,
    add_common_options,
    add_subject_options,
    check_population,
    config_from_args,
)
from wristsim.config import CRITERIA, MODES, Config, ConfigError

__all__ = ["EXIT_STOPPED", "register"]

#: exit status of ``rig trial`` when the supervisor stopped the movement
EXIT_STOPPED = 3
#: the log ``rig trial`` writes without ``--log`` (never overwritten: a free number is added)
DEFAULT_TRIAL_LOG = "rig-trial.csv"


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
    if faults and not is_emulated(cfg):
        raise UsageError("--fault is injected by the emulated rig: use --interface virtual or unix")
    return faults


def _trial_log(text: str | None) -> Path:
    """The trial's log, checked writable before the movement (nothing is left behind).

    Without ``--log``: :data:`DEFAULT_TRIAL_LOG`, or ``rig-trial-N.csv`` with the first free
    ``N`` (never overwritten).
    """
    import tempfile

    from wristsim.cli.common import prepare_out_file

    if text is None:
        log, n = Path(DEFAULT_TRIAL_LOG), 1
        while log.exists() or log.is_symlink():
            n += 1
            log = Path(f"{Path(DEFAULT_TRIAL_LOG).stem}-{n}.csv")
        return log
    if Path(text).is_dir():
        raise UsageError(f"--log {text}: is a folder, expected a file (FILE.csv)")
    log = prepare_out_file(text, (".csv",), "--log")
    try:                             # what the writer does: a new file beside it, renamed
        with tempfile.NamedTemporaryFile(dir=log.parent, prefix=f".{log.name}.",
                                         suffix=".tmp"):
            pass
    except OSError as exc:
        raise UsageError(f"--log {text}: cannot create a file in the folder {log.parent} "
                         f"({exc.strerror})") from None
    return log


def _realtime(args: argparse.Namespace, cfg: Config) -> bool:
    """A real rig always runs in real time; the emulated rig only with ``--realtime``."""
    return not is_emulated(cfg) or args.realtime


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
    from hardware.loop import gate
    from hardware.preflight import check_session
    from hardware.session import RigSession
    from wristsim.cli.common import gain_pairs
    from wristsim.sim.populations import sample_subjects

    cfg = _config(args)
    ((B, K),) = gain_pairs([args.gains])
    faults = _faults(args, cfg)
    check_session(cfg, faults, 1)
    verdict = gate(cfg, B, K, None, args.allow_non_passive)       # before the bus opens
    subject = sample_subjects(np.random.default_rng(args.subject_seed), 1,
                              check_population(args.population))
    log = _trial_log(args.log)
    prompt = _prompt(args)
    try:
        with RigSession(cfg, faults, realtime=_realtime(args, cfg),
                        rt_priority=args.rt_priority) as session:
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
                                   verdict=verdict)
    except _rig_errors() as exc:
        return _fail(str(exc))
    return _report_trial(args, cfg, run, B, K, verdict.margin)


def _report_trial(args: argparse.Namespace, cfg: Config, run, B: float, K: float,
                  m: float) -> int:
    """Print a trial's metrics (``--json``: one object); its exit status."""
    res = run.result
    row = {**res.outcome_fields(), **res.measured_fields(),
           "stopped_by": res.stopped_by or None,
           "stop_latency_periods": run.stop_latency_periods, "log": str(run.log),
           "B": B, "K": K, "passive": bool(m >= 0), "margin": m,
           "ticks": res.n_ticks,
           "jitter_ms": {"p50": 1e3 * res.timing.jitter_p50, "p99": 1e3 * res.timing.jitter_p99,
                         "max": 1e3 * res.timing.jitter_max},
           "overruns": res.timing.overruns}
    status = EXIT_STOPPED if res.stopped_by else 0
    if args.json:
        print(json.dumps(row, indent=2))
        return status
    penalty = (f" (penalties; measured: tau_rms = {row['tau_rms_measured']:.4f} Nm over "
               f"{row['T_total_measured']:.2f} s)" if row["penalized"] else "")
    print(f"B = {B:g} Nms/rad, K = {K:g} Nm/rad ({'passive' if m >= 0 else 'NOT passive'} "
          f"under '{cfg.passivity.criterion}'): tau_rms = {row['tau_rms']:.4f} Nm, T_total = "
          f"{row['T_total']:.2f} s{penalty}, {row['reason'] or 'completed'}")
    if res.stopped_by:
        print(f"stopped by {res.stopped_by}: current set value 0 within "
              f"{run.stop_latency_periods} period(s)")
    print(f"log: {run.log}")
    return status


def cmd_optimize(args: argparse.Namespace) -> int:
    """NSGA-II on the rig: one movement per individual, resumable across sessions."""
    from hardware.evaluator import MovementAborted, SessionStopped
    from hardware.loop import NonPassiveRefused
    from hardware.optimize import rig_optimize
    from hardware.preflight import check_session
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
            check_session(session_cfg, faults, _movements_left(out, args.resume))
        else:
            cfg = _config(args, extra)
            hardware = None
            faults = _faults(args, cfg)
            session_cfg = cfg
            o = cfg.optim
            check_session(cfg, faults, o.fixed_movements if o.mode == "fixed"
                           else o.generations * o.pop_size)
            check_population(args.population)
        run_id = rig_optimize(out, cfg, resume=args.resume, hardware=hardware,
                              population=args.population, subject_seed=args.subject_seed,
                              patient=args.patient or "", faults=faults,
                              allow_non_passive=args.allow_non_passive,
                              realtime=_realtime(args, session_cfg), prompt=_prompt(args),
                              progress=sys.stderr, rt_priority=args.rt_priority)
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


def _movements_left(out: Path, run_id: int) -> int:
    """The most movements a resumed session of run ``run_id`` can take."""
    from optim.ledger import LEDGER_NAME, Ledger

    with Ledger(out / LEDGER_NAME) as ledger:
        row = ledger.run(run_id)
        done = len(ledger.evaluations(run_id))
    return max(int(row["generations"]) * int(row["pop_size"]) - done, 0)


def _last_run(out: Path) -> int:
    """The id of the newest run in the ledger of ``out`` (the one a stopped session made)."""
    from optim.ledger import LEDGER_NAME, Ledger

    with Ledger(out / LEDGER_NAME) as ledger:
        return int(ledger.runs()[-1]["id"])


def cmd_check(args: argparse.Namespace) -> int:
    """First power-up check: talk to both devices, print what they report; no motion."""
    import time

    from hardware.busload import bus_load, cycle_bits, max_rate_hz, overload
    from hardware.realtime import probe
    from hardware.session import RigSession

    cfg = _config(args)
    hw = cfg.hardware
    problem = overload(cfg.control.rate_hz, hw.bitrate)
    if problem is not None:            # the check still talks to the devices
        print(f"warning: {problem}; rig trial and rig optimize refuse this", file=sys.stderr)
    try:
        with RigSession(cfg, (), realtime=True) as session:
            rig = session.rig
            status = rig.status()
            # a few SYNC cycles with the drive disabled: do the PDOs and replies come back?
            # (the emulated devices are not held to the real-time deadline: see the notes)
            wait = hw.reply_deadline * cfg.control.period if not is_emulated(cfg) else 1.0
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
                     "overloaded": problem is not None,
                     "max_rate_hz": max_rate_hz(hw.bitrate),
                     "cycles_tried": 20, "cycles_incomplete": missing,
                     "reply_ms_p50": 1e3 * float(np.median(t_reply)),
                     "reply_ms_max": 1e3 * float(np.max(t_reply))}
    status["realtime"] = (rt := probe()).as_dict()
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
    print(f"real-time scheduling this process may use (--rt-priority): {rt.describe(True)}")
    return 0 if missing == 0 else 1


def _bus_options(p: argparse.ArgumentParser) -> None:
    add_common_options(p)
    p.add_argument("--interface", help="python-can interface (socketcan on the rig; virtual: "
                   "the emulated rig in this process; unix: the emulated rig in a child "
                   "process, over a local socket); default hardware.interface")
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
    p.add_argument("--rt-priority", type=parse_priority, metavar="N",
                   help="each movement's loop under SCHED_FIFO at priority N (1-99), memory "
                   "locked, if the process may (rig check says; the log says what it got)")
    p.add_argument("--allow-non-passive", action="store_true",
                   help="let controllers the criterion calls non-passive move the rig")
    p.add_argument("--criterion", choices=CRITERIA,
                   help="passivity criterion; default passivity.criterion")


_SUBJECT_NOTE = ("--population and --subject-seed choose the emulated rig's simulated subject "
                 "(a real rig has its person)")
_RUN_SUBJECT_NOTE = ("--population and --subject-seed choose the emulated rig's simulated "
                     "subject and are the run's subject record in the ledger (on a real rig "
                     "--patient names the person)")

_TRIAL_EXIT = ("exit status: 0 the movement ran to its end; 1 the rig did not answer or the "
               "operator cancelled; 2 bad input (one error: line, nothing run or written); "
               f"{EXIT_STOPPED} the supervisor stopped the movement (log and metrics written; "
               "tau_rms and T_total are then the optimizer's penalties, \"penalized\": true, "
               "the measured values tau_rms_measured and T_total_measured)")
_RUN_EXIT = ("exit status: 0 the run finished; 1 the rig did not answer, or the session "
             "stopped before the run finished (a rig fault, the operator; the error line says "
             "how to continue with --resume); 2 bad input (one error: line, nothing run)")
_CHECK_EXIT = ("exit status: 0 both devices answered every test cycle; 1 the rig did not "
               "answer, or a test cycle was incomplete; 2 bad input. A control cycle that "
               "needs more than the bus is a warning: line here (rig trial and rig optimize "
               "refuse it)")


def register(sub: argparse._SubParsersAction, handlers: dict) -> None:
    """Add ``rig trial``, ``rig optimize`` and ``rig check`` to the command line."""
    rig = sub.add_parser("rig", help="the real rig over CAN (or the emulated rig)")
    rsub = rig.add_subparsers(dest="rig_command", required=True, metavar="RIG_COMMAND")

    p = rsub.add_parser("trial", help="one movement on the rig with fixed gains",
                        description=_SUBJECT_NOTE, epilog=_TRIAL_EXIT)
    _bus_options(p)
    _movement_options(p)
    p.add_argument("--gains", nargs=2, required=True, metavar=("B", "K"),
                   help="B_y [Nms/rad] and K_y [Nm/rad]")
    add_subject_options(p, seed_default=0,
                        seed_help="emulated rig: seed of the sensor and motor noise")
    p.add_argument("--log", metavar="FILE.csv",
                   help=f"the movement's CSV, replaced if it exists (default "
                   f"{DEFAULT_TRIAL_LOG} in the current folder, or rig-trial-N.csv with the "
                   "first free N: never overwritten)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(rig_handler=cmd_trial)

    p = rsub.add_parser("optimize", help="NSGA-II on the rig, one movement per individual",
                        description=_RUN_SUBJECT_NOTE, epilog=_RUN_EXIT)
    _bus_options(p)
    _movement_options(p)
    p.add_argument("--mode", choices=MODES,
                   help="default optim.mode (constrained)")
    p.add_argument("--generations", type=int, help="generations; default optim.generations")
    p.add_argument("--pop", type=int, help="population size; default optim.pop_size")
    add_subject_options(p, seed_help="optimizer seed; default optim.seed")
    p.add_argument("--patient", help="label of the person on the rig (stored in the ledger)")
    p.add_argument("--out", default="rig-run", help="output folder (ledger, logs/)")
    p.add_argument("--resume", type=int, metavar="RUN_ID", help="continue a run")
    p.set_defaults(rig_handler=cmd_optimize)

    p = rsub.add_parser("check", help="first power-up check of both devices (no motion)",
                        epilog=_CHECK_EXIT)
    _bus_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(rig_handler=cmd_check)

    handlers["rig"] = lambda args: args.rig_handler(args)
