"""Subject populations: :class:`~wristsim.sim.subjects.Subjects` drawn from documented
distributions.

A population is a TOML file ``models/populations/<name>.toml`` (provenance of every range in
``models/README.md``). Each parameter has one distribution truncated to documented bounds, or a
constant; the four within-subject parameters (``aim_gain`` and the ``*_scatter``) may be left
out, and then take their no-scatter defaults. :func:`sample_subjects` draws
:class:`~wristsim.sim.subjects.Subjects`, a struct of arrays with one entry per world, using only
the :class:`numpy.random.Generator` it is given.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wristsim.config import MODELS_DIR
from wristsim.schema import read_toml
from wristsim.sim.subjects import PopulationError, Subjects

__all__ = [
    "DISTRIBUTIONS",
    "POPULATIONS_DIR",
    "Distribution",
    "Population",
    "known_populations",
    "load_population",
    "nominal_subjects",
    "population_path",
    "sample_subjects",
]

POPULATIONS_DIR = MODELS_DIR / "populations"
DISTRIBUTIONS = ("lognormal", "normal", "uniform", "constant")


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
        from scipy import special  # here: the command line lists the populations without it

        p_lo, p_hi = special.ndtr(self._standardize(np.array([self.lo, self.hi])))
        u = rng.uniform(p_lo, p_hi, size=n)
        return np.clip(self._unstandardize(special.ndtri(u)), self.lo, self.hi)

    def nominal(self) -> float:
        """A representative value: the median of the truncated distribution."""
        if self.kind == "constant":
            return self.loc
        if self.kind == "uniform":
            return 0.5 * (self.lo + self.hi)
        from scipy import special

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
    if kind != "uniform":
        for key in ("median", "gsd") if kind == "lognormal" else ("mean", "sd"):
            v = table[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise PopulationError(f"{where}: {key} = {v!r} must be a finite number")
    if kind == "lognormal":
        loc, scale = float(table["median"]), float(table["gsd"])
        if not (lo > 0.0 and loc > 0.0 and scale > 1.0):
            raise PopulationError(f"{where}: a lognormal needs median > 0, gsd > 1, lo > 0")
    elif kind == "normal":
        loc, scale = float(table["mean"]), float(table["sd"])
        if not scale > 0.0:
            raise PopulationError(f"{where}: a normal needs sd > 0")
    return Distribution(kind=kind, loc=loc, scale=scale, lo=lo, hi=hi)


def population_path(name: str | Path) -> Path:
    """The file of population ``name``: a path as given (a name ending in ``.toml`` or holding
    a ``/``), else ``models/populations/<name>.toml``.

    Raises
    ------
    PopulationError
        A name that is neither a path nor a known population (the message lists the known
        ones).
    """
    text = str(name)
    if text.endswith(".toml") or "/" in text:
        return Path(text)
    path = POPULATIONS_DIR / f"{text}.toml"
    if not path.is_file():
        raise PopulationError(f"unknown population {text!r}; known populations: "
                              + ", ".join(known_populations()))
    return path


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
        Unknown name (the message lists the known ones), a file that is missing, a folder,
        unreadable, not UTF-8 text or invalid TOML, a missing or unknown parameter, a bad
        distribution or bounds outside the admissible range.
    """
    path = population_path(name)
    if not path.exists():
        raise PopulationError(f"population file {path} does not exist; known populations: "
                              + ", ".join(known_populations()))
    # a folder, an unreadable, binary or UTF-16 file, invalid TOML: one PopulationError each
    raw = read_toml(path, "population file", PopulationError)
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
