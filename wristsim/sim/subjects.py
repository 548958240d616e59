"""Subject populations: per-world human parameters, sampled from documented distributions.

A population is a TOML file ``models/populations/<name>.toml`` (provenance of every range in
``models/README.md``). Each parameter has one distribution truncated to documented bounds, or a
constant; the four within-subject parameters (``aim_gain`` and the ``*_scatter``) may be left
out, and then take their no-scatter defaults. :func:`sample_subjects` draws :class:`Subjects`,
a struct of arrays with one entry per world, using only the :class:`numpy.random.Generator`
it is given.

The MuJoCo side of a subject (hand inertia, grip and wrist impedance) is written into a model or
a batch by :func:`wristsim.sim.model.set_subject_parameters`; the rest drives the human motor model
(:mod:`wristsim.sim.human`).

References
----------
.. [1] Flash, T., Hogan, N. (1985). The coordination of arm movements: an experimentally
   confirmed mathematical model. J. Neurosci. 5(7), 1688-1703.
.. [2] Harris, C. M., Wolpert, D. M. (1998). Signal-dependent noise determines motor planning.
   Nature 394, 780-784.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import special

from wristsim.config import MODELS_DIR
from wristsim.errors import InputError

__all__ = [
    "POPULATIONS_DIR",
    "Distribution",
    "Population",
    "PopulationError",
    "Subjects",
    "known_populations",
    "load_population",
    "nominal_subjects",
    "sample_subjects",
    "subjects_table",
]

POPULATIONS_DIR = MODELS_DIR / "populations"
DISTRIBUTIONS = ("lognormal", "normal", "uniform", "constant")


class PopulationError(InputError):
    """A population name, file, distribution or parameter is not allowed."""


def _m(unit: str, lo: float, hi: float, default: float | None = None) -> dict[str, Any]:
    """Metadata of a Subjects field: unit, physically admissible range [lo, hi] and, for an
    optional field, the value it takes when left out."""
    return {"unit": unit, "lo": lo, "hi": hi, "default": default}


@dataclass(frozen=True, eq=False)
class Subjects:
    """Per-world subject parameters, struct of arrays; every field has shape ``(n,)``.

    Angles are at the wrist's flexion/extension axis, positive = flexion (+q).

    Attributes
    ----------
    hand_inertia : ndarray
        Hand inertia about the wrist axis, fingers around the handle [kg m^2].
    wrist_stiffness : ndarray
        Passive (relaxed) wrist stiffness [Nm/rad]; the MuJoCo ``wrist`` joint spring.
    wrist_damping : ndarray
        Passive (relaxed) wrist damping [Nms/rad]; the MuJoCo ``wrist`` joint damper.
    grip_stiffness : ndarray
        Handle-to-hand coupling stiffness (grip, palm soft tissue) [Nm/rad]; ``grip`` joint.
    grip_damping : ndarray
        Handle-to-hand coupling damping [Nms/rad]; ``grip`` joint.
    cocontraction_stiffness : ndarray
        Extra wrist stiffness from co-contraction while moving [Nm/rad]; realized by the
        human model's impedance feedback (:mod:`wristsim.sim.human`), not by the MuJoCo joint.
    cocontraction_damping : ndarray
        Extra wrist damping from co-contraction while moving [Nms/rad]; likewise.
    reaction_time : ndarray
        Target onset to movement onset [s].
    movement_duration : ndarray
        Planned duration of a minimum-jerk movement of the reference amplitude
        (:data:`wristsim.sim.human.REFERENCE_AMPLITUDE`, 0.8 rad) [s].
    visual_delay : ndarray
        Visuomotor latency before a corrective submovement [s].
    max_torque : ndarray
        Maximum voluntary wrist torque, both directions [Nm].
    noise_coefficient : ndarray
        Signal-dependent motor noise: std of the muscle torque noise divided by the
        magnitude of the commanded torque [-] ([2]_).
    aim_gain : ndarray
        The subject's habitual endpoint as a multiple of the shown target angle [-] (1 = the
        target's centre; a subject who stops early inside the band has < 1).
    aim_scatter : ndarray
        Standard deviation of the endpoint about ``aim_gain * target``, drawn per movement
        [rad] (where inside the band this movement stops).
    reaction_scatter : ndarray
        Standard deviation of the reaction time about ``reaction_time``, drawn per movement
        [s].
    duration_scatter : ndarray
        Standard deviation of the log of the planned duration about ``movement_duration``'s,
        drawn per movement [-] (``exp(duration_scatter)`` is the geometric sd).

    expected_stiffness : ndarray
        Stiffness of the robot the subject's internal model expects, compensated by
        feedforward [Nm/rad] (0 = naive). Not a trait: a session's adaptation
        (:mod:`wristsim.sim.adaptation`) sets it per movement; populations leave it out.

    ``aim_gain`` and the three scatters are the within-subject, movement-to-movement
    variability (:mod:`wristsim.sim.human` draws them at each target); they default to 1, 0, 0, 0
    (no scatter), which is what a population file that does not name them gets.

    The movement's targets are not a subject's: the rig's game shows the same targets to
    everyone (``task.target_flexion``, ``task.target_extension``).
    """

    hand_inertia: np.ndarray = field(metadata=_m("kg m^2", 1e-4, 0.1))
    wrist_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 0.0, 100.0))
    wrist_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    grip_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 1e-3, 1e4))
    grip_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    cocontraction_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 0.0, 100.0))
    cocontraction_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    reaction_time: np.ndarray = field(metadata=_m("s", 0.0, 2.0))
    movement_duration: np.ndarray = field(metadata=_m("s", 0.05, 5.0))
    visual_delay: np.ndarray = field(metadata=_m("s", 0.0, 1.0))
    max_torque: np.ndarray = field(metadata=_m("Nm", 1e-3, 100.0))
    noise_coefficient: np.ndarray = field(metadata=_m("-", 0.0, 1.0))
    aim_gain: np.ndarray | None = field(default=None, metadata=_m("-", 0.2, 3.0, 1.0))
    aim_scatter: np.ndarray | None = field(default=None, metadata=_m("rad", 0.0, 0.5, 0.0))
    reaction_scatter: np.ndarray | None = field(default=None, metadata=_m("s", 0.0, 0.5, 0.0))
    duration_scatter: np.ndarray | None = field(default=None, metadata=_m("-", 0.0, 1.5, 0.0))
    expected_stiffness: np.ndarray | None = field(default=None,
                                                  metadata=_m("Nm/rad", 0.0, 100.0, 0.0))

    def __post_init__(self) -> None:
        n = None
        for f in dataclasses.fields(self):
            raw = getattr(self, f.name)
            if raw is None:  # an optional field left out: its default for every world
                raw = np.full(n, f.metadata["default"])
            value = np.array(raw, dtype=float, ndmin=1)
            if value.ndim != 1:
                raise PopulationError(f"Subjects.{f.name} must be one-dimensional, "
                                      f"got shape {value.shape}")
            if n is None:
                n = value.shape[0]
            elif value.shape[0] != n:
                raise PopulationError(f"Subjects.{f.name} has {value.shape[0]} entries, "
                                      f"expected {n}")
            lo, hi = f.metadata["lo"], f.metadata["hi"]
            bad = ~np.isfinite(value) | (value < lo) | (value > hi)
            if bad.any():
                raise PopulationError(
                    f"Subjects.{f.name} = {value[bad][0]!r}: allowed range is "
                    f"[{lo:g}, {hi:g}] {f.metadata['unit']}")
            value.flags.writeable = False
            object.__setattr__(self, f.name, value)

    def __len__(self) -> int:
        return int(self.hand_inertia.shape[0])

    def take(self, index: int | Sequence[int] | np.ndarray) -> Subjects:
        """The subjects at ``index`` (an int keeps a length-1 :class:`Subjects`)."""
        idx = np.atleast_1d(np.asarray(index))
        return Subjects(**{name: values[idx] for name, values in self.to_dict().items()})

    def reachable_angle(self) -> np.ndarray:
        """Largest angle the subject can hold against its own passive wrist [rad].

        ``max_torque / wrist_stiffness``, with a transparent robot. Parameters are sampled
        independently, so a weak, stiff subject may not reach the task's targets (it then
        cannot finish the task, as some patients cannot).
        """
        with np.errstate(divide="ignore"):
            return self.max_torque / self.wrist_stiffness

    def to_dict(self) -> dict[str, np.ndarray]:
        """Field name to array (read-only views)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @staticmethod
    def field_names() -> tuple[str, ...]:
        """The parameter names, in sampling order."""
        return tuple(f.name for f in dataclasses.fields(Subjects))

    @staticmethod
    def optional_fields() -> dict[str, float]:
        """The fields that may be left out, with the value they then take."""
        return {f.name: f.metadata["default"] for f in dataclasses.fields(Subjects)
                if f.metadata["default"] is not None}

    def has_scatter(self) -> bool:
        """Whether any world has movement-to-movement variability (aim, reaction, duration)."""
        return bool(np.any(self.aim_gain != 1.0) or np.any(self.aim_scatter > 0)
                    or np.any(self.reaction_scatter > 0) or np.any(self.duration_scatter > 0))

    @staticmethod
    def unit(name: str) -> str:
        """The unit of field ``name``."""
        return {f.name: f.metadata["unit"] for f in dataclasses.fields(Subjects)}[name]


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution, truncated to ``[lo, hi]``.

    Attributes
    ----------
    kind : str
        ``"lognormal"`` (``loc`` = median, ``scale`` = geometric standard deviation > 1),
        ``"normal"`` (``loc`` = mean, ``scale`` = standard deviation > 0), ``"uniform"``
        (``loc``, ``scale`` unused) or ``"constant"`` (``loc`` for every subject; no draw).
    loc, scale : float
        As above, in the parameter's unit (``scale`` of a lognormal is dimensionless).
    lo, hi : float
        Truncation bounds, ``lo <= hi``.
    """

    kind: str
    loc: float
    scale: float
    lo: float
    hi: float

    def _standardize(self, x: np.ndarray | float) -> np.ndarray:
        if self.kind == "lognormal":
            return (np.log(x) - math.log(self.loc)) / math.log(self.scale)
        return (np.asarray(x, dtype=float) - self.loc) / self.scale

    def _unstandardize(self, z: np.ndarray) -> np.ndarray:
        if self.kind == "lognormal":
            return np.exp(math.log(self.loc) + math.log(self.scale) * z)
        return self.loc + self.scale * z

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws by inverse CDF of the truncated distribution (one uniform each; a
        constant takes none)."""
        if self.kind == "constant":
            return np.full(n, self.loc)
        if self.kind == "uniform":
            return rng.uniform(self.lo, self.hi, size=n)
        p_lo, p_hi = special.ndtr(self._standardize(np.array([self.lo, self.hi])))
        u = rng.uniform(p_lo, p_hi, size=n)
        return np.clip(self._unstandardize(special.ndtri(u)), self.lo, self.hi)

    def nominal(self) -> float:
        """A representative value: the median of the truncated distribution."""
        if self.kind == "constant":
            return self.loc
        if self.kind == "uniform":
            return 0.5 * (self.lo + self.hi)
        p_lo, p_hi = special.ndtr(self._standardize(np.array([self.lo, self.hi])))
        value = float(self._unstandardize(special.ndtri(0.5 * (p_lo + p_hi))))
        return min(max(value, self.lo), self.hi)


@dataclass(frozen=True)
class Population:
    """A named population: one :class:`Distribution` per :class:`Subjects` field."""

    name: str
    description: str
    parameters: Mapping[str, Distribution]
    path: Path | None = None


def known_populations() -> list[str]:
    """Names of the population files under ``models/populations``."""
    return sorted(p.stem for p in POPULATIONS_DIR.glob("*.toml"))


def _parse_distribution(name: str, table: Any, source: str) -> Distribution:
    where = f"parameters.{name} ({source})"
    if not isinstance(table, Mapping):
        raise PopulationError(f"{where} must be a table")
    kind = table.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise PopulationError(f"{where}: distribution = {kind!r}; allowed: "
                              + ", ".join(DISTRIBUTIONS))
    allowed = {"lognormal": {"median", "gsd", "bounds"}, "normal": {"mean", "sd", "bounds"},
               "uniform": {"bounds"}, "constant": {"value"}}[kind] | {"distribution"}
    extra = set(table) - allowed
    missing = allowed - set(table)
    if extra or missing:
        raise PopulationError(f"{where}: a {kind} needs exactly the keys "
                              + ", ".join(sorted(allowed))
                              + (f"; unknown: {', '.join(sorted(extra))}" if extra else "")
                              + (f"; missing: {', '.join(sorted(missing))}" if missing else ""))
    meta = {f.name: f.metadata for f in dataclasses.fields(Subjects)}[name]
    if kind == "constant":
        value = table["value"]
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not meta["lo"] <= value <= meta["hi"]):
            raise PopulationError(f"{where}: value {value!r} must be a number in the admissible "
                                  f"range [{meta['lo']:g}, {meta['hi']:g}] {meta['unit']}")
        return Distribution(kind=kind, loc=float(value), scale=0.0, lo=float(value),
                            hi=float(value))
    bounds = table["bounds"]
    if (not isinstance(bounds, list) or len(bounds) != 2
            or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)):
        raise PopulationError(f"{where}: bounds must be [lo, hi] numbers")
    lo, hi = float(bounds[0]), float(bounds[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise PopulationError(f"{where}: bounds [{lo:g}, {hi:g}] must be finite with lo <= hi")
    if lo < meta["lo"] or hi > meta["hi"]:
        raise PopulationError(f"{where}: bounds [{lo:g}, {hi:g}] leave the admissible range "
                              f"[{meta['lo']:g}, {meta['hi']:g}] {meta['unit']}")
    loc, scale = 0.0, 1.0
    if kind == "lognormal":
        loc, scale = float(table["median"]), float(table["gsd"])
        if not (lo > 0.0 and loc > 0.0 and scale > 1.0):
            raise PopulationError(f"{where}: a lognormal needs median > 0, gsd > 1, lo > 0")
    elif kind == "normal":
        loc, scale = float(table["mean"]), float(table["sd"])
        if not scale > 0.0:
            raise PopulationError(f"{where}: a normal needs sd > 0")
    return Distribution(kind=kind, loc=loc, scale=scale, lo=lo, hi=hi)


def load_population(name: str | Path) -> Population:
    """Load and validate a population.

    Parameters
    ----------
    name : str or Path
        A known population (``"healthy"``, ``"impaired"``, any ``models/populations/*.toml``)
        or the path of a TOML file in that format.

    Returns
    -------
    Population

    Raises
    ------
    PopulationError
        Unknown name (the message lists the known ones), invalid TOML, a missing or unknown
        parameter, a bad distribution or bounds outside the admissible range.
    """
    text = str(name)
    if text.endswith(".toml") or "/" in text:
        path = Path(text)
    else:
        path = POPULATIONS_DIR / f"{text}.toml"
        if not path.is_file():
            raise PopulationError(f"unknown population {text!r}; known populations: "
                                  + ", ".join(known_populations()))
    try:
        with path.open("rb") as fh:
            raw = tomllib.load(fh)
    except (FileNotFoundError, NotADirectoryError):
        raise PopulationError(f"population file {path} does not exist; known populations: "
                              + ", ".join(known_populations())) from None
    except OSError as exc:
        raise PopulationError(f"population file {path} cannot be read: "
                              f"{exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PopulationError(f"population file {path} is not valid TOML: {exc}") from None
    params = raw.get("parameters")
    if not isinstance(params, Mapping):
        raise PopulationError(f"{path}: missing [parameters.<name>] tables")
    names = Subjects.field_names()
    optional = Subjects.optional_fields()
    if "expected_stiffness" in params:
        raise PopulationError(f"{path}: expected_stiffness is not a trait of a population; a "
                              "session's adaptation sets it (config [human])")
    unknown = sorted(set(params) - set(names))
    missing = [n for n in names if n not in params and n not in optional]
    if unknown or missing:
        raise PopulationError(f"{path}: "
                              + (f"unknown parameters {', '.join(unknown)}; " if unknown else "")
                              + (f"missing parameters {', '.join(missing)}; " if missing else "")
                              + "expected " + ", ".join(names))
    dists = {n: _parse_distribution(n, params[n], str(path)) if n in params
             else Distribution(kind="constant", loc=optional[n], scale=0.0, lo=optional[n],
                               hi=optional[n])
             for n in names}
    return Population(name=str(raw.get("name", path.stem)),
                      description=str(raw.get("description", "")), parameters=dists, path=path)


def _population(population: str | Path | Population) -> Population:
    return population if isinstance(population, Population) else load_population(population)


def sample_subjects(rng: np.random.Generator, n: int,
                    population: str | Path | Population = "healthy") -> Subjects:
    """Draw ``n`` independent subjects.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness; the parameters are drawn field by field in the order of
        :meth:`Subjects.field_names`, ``n`` values each, so the same generator state gives the
        same subjects.
    n : int
        Number of subjects (worlds), >= 1.
    population : str, Path or Population
        Population name, file or object (default ``"healthy"``).

    Returns
    -------
    Subjects
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    pop = _population(population)
    return Subjects(**{name: pop.parameters[name].sample(rng, int(n))
                       for name in Subjects.field_names()})


def nominal_subjects(population: str | Path | Population = "healthy", n: int = 1) -> Subjects:
    """``n`` copies of the population's representative subject (each parameter's median)."""
    pop = _population(population)
    return Subjects(**{name: np.full(n, pop.parameters[name].nominal())
                       for name in Subjects.field_names()})


_SHORT = {
    "hand_inertia": ("J_hand", 1e3, "g m^2"),
    "wrist_stiffness": ("k_wrist", 1.0, None),
    "wrist_damping": ("b_wrist", 1.0, None),
    "grip_stiffness": ("k_grip", 1.0, None),
    "grip_damping": ("b_grip", 1.0, None),
    "cocontraction_stiffness": ("k_cc", 1.0, None),
    "cocontraction_damping": ("b_cc", 1.0, None),
    "reaction_time": ("RT", 1.0, None),
    "movement_duration": ("T_move", 1.0, None),
    "visual_delay": ("T_vis", 1.0, None),
    "max_torque": ("tau_max", 1.0, None),
    "noise_coefficient": ("c_noise", 1.0, None),
    "aim_gain": ("aim", 1.0, None),
    "aim_scatter": ("sd_aim", 1.0, None),
    "reaction_scatter": ("sd_RT", 1.0, None),
    "duration_scatter": ("sd_lnT", 1.0, None),
    "expected_stiffness": ("k_exp", 1.0, None),
}


def subjects_table(subjects: Subjects) -> str:
    """A fixed-width text table, one row per subject, units in the header."""
    names = Subjects.field_names()
    heads, units, cols = ["#"], [""], [[str(i) for i in range(len(subjects))]]
    for name in names:
        short, factor, unit = _SHORT[name]
        heads.append(short)
        units.append(f"[{unit or Subjects.unit(name)}]")
        cols.append([f"{v * factor:.4g}" for v in getattr(subjects, name)])
    widths = [max(len(h), len(u), *(len(c) for c in col))
              for h, u, col in zip(heads, units, cols, strict=True)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(heads, widths, strict=True)),
             "  ".join(u.rjust(w) for u, w in zip(units, widths, strict=True))]
    for row in zip(*cols, strict=True):
        lines.append("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
    return "\n".join(lines)
