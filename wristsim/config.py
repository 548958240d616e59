"""Validated configuration: TOML parameter files under ``models/`` plus overrides.

Every quantity is SI at the handler axis unless its description says "motor side".
The default values live in ``models/params/*.toml`` (their provenance in
``models/README.md``); this module holds only the schema: type, unit, allowed range (the
fields and their checks are :mod:`wristsim.schema`'s).

Where the torque sensor sits
----------------------------
The torque sensor is at the motor flange, between the handler and the gearbox output.
``rig.handler_inertia`` is in front of it (between the human and the sensor; the sensor
does not see it). Everything behind it is on the motor side: the reflected rotor
inertia ``rig.gear_ratio**2 * rig.rotor_inertia``, the physical damping ``rig.damping``
and the Coulomb friction ``rig.coulomb_friction``. The sensor reads the torque the handler
transmits to the motor. With ``rig.handler_inertia = 0`` all inertia is behind the sensor,
as in the paper's eq. 2. The analytic model (:mod:`wristsim.passivity`) and the MJCF model
(``models/wrist_rig``) follow this layout.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from wristsim.schema import (
    ConfigError,
    apply_overrides,
    check_value,
    merge_sections,
    parse_set_options,
    read_toml,
)
from wristsim.schema import param as _p  # the field declarations below

__all__ = [
    "CRITERIA",
    "MODELS_DIR",
    "MODES",
    "REPAIRS",
    "Config",
    "ConfigError",
    "ControlConfig",
    "HardwareConfig",
    "OptimConfig",
    "PassivityConfig",
    "RigConfig",
    "SensorConfig",
    "SimConfig",
    "TaskConfig",
    "criterion_matters",
    "load_config",
    "parse_set_options",
]

#: The model data (``models/`` of the repository, installed as the package ``wristsim.models``).
MODELS_DIR = Path(str(resources.files("wristsim.models")))
#: One parameter file per config section, ``models/params/<section>.toml``.
DEFAULT_FILES = tuple(f"params/{section}.toml" for section in
                      ("rig", "control", "sensor", "passivity", "task", "sim", "optim",
                       "hardware", "human"))

#: Sections added after snapshots were first stored, and what a snapshot that predates one
#: gets: its shipped defaults (models/params/<section>.toml), which must reproduce the
#: behaviour before the section existed (``[hardware]`` does not act on a simulation;
#: ``[human]`` ships with adaptation off). Any other missing section or key is an error.
ADDED_SECTIONS: tuple[str, ...] = ("hardware", "human")
#: Keys added to an existing section after snapshots were first stored: ``(section, key)``,
#: filled with the shipped default, which must not change what the snapshot did (``client_c``
#: acts only under ``client``, ``human_*`` only under ``coupled``, the game's rules and vigor
#: default to the old behaviour), or ``(section, key, value)`` with what it ran (the scene).
ADDED_KEYS: tuple[tuple[Any, ...], ...] = (
    ("passivity", "client_c"), ("task", "hold_rule"), ("task", "target_spread"),
    ("human", "vigor"), ("human", "time_cost_exponent"), ("human", "slowing_per_movement"),
    ("sim", "scene", "welded"),
    *(("passivity", k) for k in ("human_hand_inertia", "human_grip_stiffness",
                                 "human_grip_damping", "human_wrist_stiffness",
                                 "human_wrist_damping", "human_levels")),
)


#: Passivity criteria (:mod:`wristsim.passivity`): eq. 4, the exact continuous condition,
#: the sampled-data one, the boundary the rig's own optimizer client applied
#: (``K_y <= c B_y^2``, ``c`` = ``passivity.client_c``), and coupled stability with every
#: human of a bounded set (:mod:`wristsim.coupled`).
CRITERIA: tuple[str, ...] = ("paper", "exact", "sampled", "client", "coupled")
#: Optimizer modes (:mod:`optim.algorithm`).
MODES: tuple[str, ...] = ("fixed", "unconstrained", "constrained", "penalty")


def criterion_matters(mode: str) -> bool:
    """Whether a run of ``mode`` (one of :data:`MODES`) depends on its passivity criterion:
    not ``fixed`` (constant gains) nor ``unconstrained`` (no boundary), so one such run
    stands for every criterion; ``constrained`` and ``penalty`` do."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")
    return mode not in ("fixed", "unconstrained")


#: Repair strategies of the paper's Algorithm 1 (:mod:`optim.repair`).
REPAIRS: tuple[str, ...] = ("resample", "project")


@dataclass(frozen=True)
class RigConfig:
    """The robot: handler, gearbox, motor, drive and encoder."""

    gear_ratio: float = _p("-", 1.0, 1000.0, doc="k_r, handler turns per motor turn inverse")
    rotor_inertia: float = _p("kg m^2", 0.0, 1.0, doc="rotor inertia, motor side")
    handler_inertia: float = _p("kg m^2", 0.0, 1.0, doc="handler inertia, in front of the sensor")
    damping: float = _p("Nms/rad", 0.0, 10.0, doc="viscous damping behind the sensor")
    coulomb_friction: float = _p("Nm", 0.0, 5.0, doc="Coulomb friction behind the sensor")
    torque_constant: float = _p("Nm/A", 0.0, 10.0, doc="motor torque constant k_t",
                                lo_open=True)
    current_limit: float = _p("A", 0.0, 100.0, doc="drive current clamp", lo_open=True)
    encoder_counts_per_rev: int = _p("counts/rev", 0, 10**9,
                                     doc="quadrature counts per motor revolution, 0 = ideal")
    range_of_motion: float = _p("rad", 0.1, 3.14, doc="mechanical stops at +-range_of_motion")

    @property
    def reflected_rotor_inertia(self) -> float:
        """Rotor inertia seen at the handler, k_r^2 J_rotor [kg m^2] (behind the sensor)."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def total_inertia(self) -> float:
        """Handler plus reflected rotor inertia [kg m^2]. Public: the load inertia a subject
        adapted to the robot expects (``HumanOptions.load_inertia``, :mod:`wristsim.sim.human`)."""
        return self.handler_inertia + self.reflected_rotor_inertia

    @property
    def encoder_step(self) -> float:
        """Handler angle of one encoder count, ``2 pi / (cpr k_r)`` [rad] (0: ideal encoder);
        the simulated encoder's and the drive unit conversion's (``hardware.epos``) step."""
        cpr = self.encoder_counts_per_rev
        return 2.0 * math.pi / (cpr * self.gear_ratio) if cpr else 0.0

    @property
    def max_motor_torque(self) -> float:
        """Largest motor-side torque the drive delivers, k_t I_max [Nm]."""
        return self.torque_constant * self.current_limit


@dataclass(frozen=True)
class ControlConfig:
    """The discrete-time admittance and PD position loop."""

    kp: float = _p("Nm/rad", 0.0, 100.0, doc="P of C(s) = (D s + P) k_r, motor side",
                   lo_open=True)
    kd: float = _p("Nms/rad", 0.0, 10.0, doc="D of C(s) = (D s + P) k_r, motor side")
    rate_hz: float = _p("Hz", 1.0, 1.0e5, doc="controller rate 1/T")
    delay_samples: int = _p("samples", 0, 20, doc="computation delay in controller periods")
    admittance_form: str = _p("-", doc="q_Y = tau/(B s + K) or the paper's s/(B s + K)",
                              choices=("spring_damper", "paper"))
    derivative_on: str = _p("-", doc="D acts on the error e_q or on the measured angle only",
                            choices=("error", "measurement"))

    @property
    def period(self) -> float:
        """Controller period T [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class SensorConfig:
    """The flange torque sensor as the controller sees it."""

    cutoff_hz: float = _p("Hz", 0.0, 1.0e5, doc="first-order low-pass cutoff, 0 = none")
    noise_std: float = _p("Nm", 0.0, 10.0, doc="white noise std on each sample")
    resolution: float = _p("Nm", 0.0, 10.0, doc="quantization step, 0 = none")


@dataclass(frozen=True)
class PassivityConfig:
    """Which passivity boundary the optimizer and the CLI use by default."""

    criterion: str = _p("-", doc="passivity criterion", choices=CRITERIA)
    n_frequencies: int = _p("-", 16, 100000, doc="frequency grid size of the sampled criterion")
    client_c: float = _p("rad/(Nm s^2)", 0.0, 1.0e6, doc="c of the client criterion "
                         "K_y <= c B_y^2, fixed in SI (identified from the rig's logs)",
                         lo_open=True)
    human_hand_inertia: tuple[float, float] = _p(
        "kg m^2", 1e-6, 1.0, doc="[min, max] hand inertia of the coupled criterion's humans")
    human_grip_stiffness: tuple[float, float] = _p(
        "Nm/rad", 1e-3, 1e5, doc="[min, max] grip stiffness of the coupled criterion's humans")
    human_grip_damping: tuple[float, float] = _p(
        "Nms/rad", 0.0, 1e3, doc="[min, max] grip damping of the coupled criterion's humans")
    human_wrist_stiffness: tuple[float, float] = _p(
        "Nm/rad", 0.0, 1e4, doc="[min, max] wrist stiffness with co-contraction of the coupled "
        "criterion's humans")
    human_wrist_damping: tuple[float, float] = _p(
        "Nms/rad", 0.0, 1e3, doc="[min, max] wrist damping with co-contraction of the coupled "
        "criterion's humans")
    human_levels: int = _p("-", 2, 16, doc="values per interval of the coupled criterion's "
                           "human grid (2: the corners)")


HOLD_RULES = ("continuous", "gauge")  #: how a target is completed (wristsim.sim.task)


@dataclass(frozen=True)
class TaskConfig:
    """The flexion/extension movement of the paper's protocol."""

    target_flexion: float = _p("rad", 0.0, 3.0, doc="flexion target angle", lo_open=True)
    target_extension: float = _p("rad", -3.0, 0.0, doc="extension target angle")
    tolerance: float = _p("rad", 0.0, 1.0, doc="half-width of the target band", lo_open=True)
    hold_time: float = _p("s", 0.0, 60.0, doc="dwell in the band to complete a target")
    hold_rule: str = _p("-", doc="'continuous' (an exit resets the hold) or 'gauge' (the "
                        "game's: an exit drains it)", choices=HOLD_RULES)
    target_spread: float = _p("rad", 0.0, 1.0, doc="half-width of each target's uniform draw "
                              "(0: fixed targets)")
    timeout: float = _p("s", 0.0, 600.0, doc="longest movement before it is ended",
                        lo_open=True)
    velocity_limit: float = _p("rad/s", 0.0, 1000.0, doc="|qvel| above this is unstable",
                               lo_open=True)
    rom_margin: float = _p("rad", 0.0, 1.0, doc="unstable within this of the stops")
    energy_bound: float = _p("J", 0.0, 100.0, doc="passivity observer: energy the robot may "
                             "return beyond what it absorbed", lo_open=True)
    oscillation_velocity: float = _p("rad/s", 0.0, 1000.0, doc="a velocity reversal counts "
                                     "for oscillation if |qvel| peaked above this",
                                     lo_open=True)
    oscillation_reversals: int = _p("-", 2, 1000, doc="reversals within the window that "
                                    "make a sustained oscillation")
    oscillation_window: float = _p("s", 0.0, 60.0, doc="window of the oscillation count",
                                   lo_open=True)


@dataclass(frozen=True)
class SimConfig:
    """Physics integration."""

    timestep: float = _p("s", 1.0e-6, 0.01, doc="MuJoCo time step")
    scene: str = _p("-", doc="forearm fixed (open chains) or welded", choices=("open", "welded"))


@dataclass(frozen=True)
class OptimConfig:
    """NSGA-II over Z = [B_y, K_y]."""

    pop_size: int = _p("-", 1, 10000, doc="individuals per generation")
    generations: int = _p("-", 1, 100000, doc="generations")
    mode: str = _p("-", doc="optimizer mode",
                   choices=MODES)
    repair: str = _p("-", doc="Algorithm 1 repair strategy", choices=REPAIRS)
    B_min: float = _p("Nms/rad", 0.0, 1.0e6, doc="lower bound of B_y", lo_open=True)
    B_max: float = _p("Nms/rad", 0.0, 1.0e6, doc="upper bound of B_y", lo_open=True)
    K_min: float = _p("Nm/rad", 0.0, 1.0e6, doc="lower bound of K_y", lo_open=True)
    K_max: float = _p("Nm/rad", 0.0, 1.0e6, doc="upper bound of K_y", lo_open=True)
    log_scale: bool = _p("-", doc="search log10 of the gains")
    fixed_B: float = _p("Nms/rad", 0.0, 1.0e6, doc="benchmark B_y", lo_open=True)
    fixed_K: float = _p("Nm/rad", 0.0, 1.0e6, doc="benchmark K_y", lo_open=True)
    fixed_movements: int = _p("-", 1, 10000, doc="movements of the fixed benchmark")
    seed: int = _p("-", 0, 2**32 - 1, doc="optimizer seed")


@dataclass(frozen=True)
class HardwareConfig:
    """The real rig's CAN bus, its two devices and the safety supervisor's limits.

    The SYNC period is the controller period (``control.rate_hz``): the loop produces one
    SYNC per tick, so it has no key of its own here.
    """

    interface: str = _p("-", doc="python-can interface: socketcan on the rig, virtual here")
    channel: str = _p("-", doc="python-can channel, e.g. can0")
    bitrate: int = _p("bit/s", 10_000, 1_000_000, doc="CAN bit rate")
    epos_node_id: int = _p("-", 1, 127, doc="CANopen node id of the EPOS drive")
    sensor_base_id: int = _p("-", 0, 0x7F, doc="ATI Net CAN base id: frames (base << 4) | op")
    master_node_id: int = _p("-", 1, 127, doc="node id of this controller (its heartbeat)")
    heartbeat_producer_ms: int = _p("ms", 1, 65535, doc="heartbeat period of the drive "
                                    "(its 0x1017) and of this controller")
    heartbeat_consumer_ms: int = _p("ms", 1, 65535, doc="no heartbeat for this long: the "
                                    "drive is lost (here), this controller is lost (the "
                                    "drive's 0x1016)")
    reply_deadline: float = _p("periods", 0.05, 1.0, doc="time after SYNC by which every reply "
                               "of the cycle must be in", lo_open=True)
    start_tolerance: float = _p("rad", 0.0, 1.0, doc="a movement starts only with the handler "
                                "this close to neutral", lo_open=True)
    range_limit: float = _p("rad", 0.0, 3.14, doc="supervisor: |q| above this stops the motor",
                            lo_open=True)
    velocity_limit: float = _p("rad/s", 0.0, 1000.0, doc="supervisor: |qvel| above this stops "
                               "the motor", lo_open=True)
    current_limit: float = _p("A", 0.0, 100.0, doc="supervisor: |measured current| above "
                              "this stops the motor", lo_open=True)
    torque_limit: float = _p("Nm", 0.0, 1000.0, doc="supervisor: |torque| above this is "
                             "absurd (sensor or wiring fault)", lo_open=True)
    encoder_jump: float = _p("rad", 0.0, 10.0, doc="supervisor: an angle step larger than "
                             "this in one period is an encoder fault", lo_open=True)
    torque_sign: int = _p("-", -1, 1, doc="sign of the sensor's Tz in the handler's "
                          "convention (+1 or -1)")
    drive_lag: float = _p("s", 0.0, 1.0, doc="emulated drive: time constant of the current "
                          "loop, 0 = none")


@dataclass(frozen=True)
class HumanConfig:
    """The simulated subjects across a session: motor adaptation (:mod:`wristsim.sim.adaptation`,
    eq. (A1), ``b = 0``: none), vigor, and waning attention (``optim.runner``)."""

    adaptation_rate: float = _p("-", 0.0, 1.0, doc="trial-by-trial learning rate b of the "
                                "robot's stiffness, 0 = no adaptation")
    adaptation_retention: float = _p("-", 0.0, 1.0, doc="trial-by-trial retention a of the "
                                     "learned stiffness")
    vigor: bool = _p("-", doc="durations from wristsim.sim.vigor's eq. (V1), else eq. (H2)")
    time_cost_exponent: float = _p("-", 0.1, 20.0, doc="nu of eq. (V1) of wristsim.sim.vigor")
    slowing_per_movement: float = _p("s", 0.0, 0.1, doc="reaction time added per movement "
                                     "already made in the session, 0 = none")


_SECTIONS: dict[str, type] = {
    "rig": RigConfig,
    "control": ControlConfig,
    "sensor": SensorConfig,
    "passivity": PassivityConfig,
    "task": TaskConfig,
    "sim": SimConfig,
    "optim": OptimConfig,
    "hardware": HardwareConfig,
    "human": HumanConfig,
}


@dataclass(frozen=True)
class Config:
    """The whole validated configuration; build it with :func:`load_config`."""

    rig: RigConfig
    control: ControlConfig
    sensor: SensorConfig
    passivity: PassivityConfig
    task: TaskConfig
    sim: SimConfig
    optim: OptimConfig
    hardware: HardwareConfig
    human: HumanConfig

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict, the form a snapshot stores (intervals as ``[min, max]`` lists,
        as TOML and JSON write them)."""
        return {name: {k: list(v) if isinstance(v, tuple) else v
                       for k, v in dataclasses.asdict(getattr(self, name)).items()}
                for name in _SECTIONS}

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict` (identifies a config)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()

    def with_overrides(self, overrides: Mapping[str, Any]) -> Config:
        """A new validated config with dotted-key overrides applied."""
        raw = self.to_dict()
        apply_overrides(raw, overrides, _SECTIONS)
        return _build(raw, source="overrides")

    def with_file(self, path: str | Path) -> Config:
        """A new validated config with the keys of a TOML file applied on top of this one."""
        raw = self.to_dict()
        merge_sections(raw, read_toml(Path(path)), str(path), _SECTIONS)
        return _build(raw, source=str(path))

    @classmethod
    def from_dict(cls, raw: Mapping[str, Mapping[str, Any]]) -> Config:
        """Validate a nested dict of every section and key (e.g. a stored snapshot).

        A snapshot stored before a section of :data:`ADDED_SECTIONS` (or a key of
        :data:`ADDED_KEYS`) existed gets that section's (key's) shipped defaults; every other
        section and key must be present.
        """
        missing = [name for name in ADDED_SECTIONS if name not in raw]
        keys = [e for e in ADDED_KEYS if e[0] in raw and e[1] not in raw[e[0]]]
        if missing or keys:
            shipped: dict[str, dict[str, Any]] = {}
            for name in {*missing, *(e[0] for e in keys)}:
                rel = f"params/{name}.toml"
                merge_sections(shipped, read_toml(MODELS_DIR / rel), rel, _SECTIONS)
            raw = {**raw, **{name: shipped[name] for name in missing}}
            for s, k, *ran in keys:
                raw[s] = {**raw[s], k: ran[0] if ran else shipped[s][k]}
        return _build(raw, source="snapshot")


def _build(raw: Mapping[str, Mapping[str, Any]], source: str) -> Config:
    sections = {}
    for name, cls in _SECTIONS.items():
        values = dict(raw.get(name, {}))
        fields = {f.name: f for f in dataclasses.fields(cls)}
        kwargs = {}
        for fname, f in fields.items():
            if fname not in values:
                raise ConfigError(f"{name}.{fname} is missing ({source})")
            kwargs[fname] = check_value(name, f, values[fname], source)
        sections[name] = cls(**kwargs)
    cfg = Config(**sections)
    o = cfg.optim
    h = cfg.human
    if h.adaptation_rate > h.adaptation_retention:
        # (A1) is k' = (a - b) k + b s: a < b overshoots to negative expectations
        raise ConfigError(f"human.adaptation_rate = {h.adaptation_rate:g} ({source}): must not "
                          f"exceed human.adaptation_retention = {h.adaptation_retention:g}")
    if cfg.hardware.torque_sign not in (-1, 1):
        raise ConfigError(f"hardware.torque_sign = {cfg.hardware.torque_sign} ({source}): "
                          "must be +1 or -1")
    if o.B_min >= o.B_max or o.K_min >= o.K_max:
        raise ConfigError(f"optim box is empty: B in [{o.B_min:g}, {o.B_max:g}] Nms/rad, "
                          f"K in [{o.K_min:g}, {o.K_max:g}] Nm/rad ({source})")
    return cfg


def load_config(path: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> Config:
    """Load the defaults, then a user TOML file, then dotted-key overrides; validate all.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file with any subset of the sections ``[rig]``, ``[control]``, ``[sensor]``,
        ``[passivity]``, ``[task]``, ``[sim]``, ``[optim]``, ``[hardware]``, ``[human]``.
    overrides : mapping, optional
        Dotted keys, e.g. ``{"control.kp": 0.02}``; applied last.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        Unknown section or key, wrong type, non-finite or out-of-range value; the message
        names the key, the value and the allowed range.
    """
    raw: dict[str, dict[str, Any]] = {}
    for rel in DEFAULT_FILES:
        merge_sections(raw, read_toml(MODELS_DIR / rel), rel, _SECTIONS)
    source = "defaults"
    if path is not None:
        merge_sections(raw, read_toml(Path(path)), str(path), _SECTIONS)
        source = str(path)
    if overrides:
        apply_overrides(raw, overrides, _SECTIONS)
        source = "overrides"
    return _build(raw, source=source)
