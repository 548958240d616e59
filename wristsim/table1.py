"""The paper's Table I, one definition: its stages, its rows, its tables and its intervals.

Every Table I of the project (from the rig's logs, from ``wristsim compare``, pooled over
``compare`` folders, and at scale over a sweep's subjects) is computed here from plain
movement records, never from a database: a record is a mapping or an object with the fields

``subject``
    the independent unit the record belongs to (a subject, or (seed, subject)); hashable;
``mode``
    ``fixed``, ``unconstrained``, ``constrained`` or ``penalty``;
``criterion``
    the passivity criterion the run was held to (only read by stages that name one);
``generation``
    the generation the movement belongs to (the caller's numbering: 0-based in the logs,
    1-based in the ledger);
``run_id``
    optional: the run the movement belongs to, for the ``"first"`` and ``"last"`` generation
    rules (without it: the fields that name a run of a sweep, ``population``, ``subject``,
    ``seed``, ``mode``, ``criterion``, ``optimizer``, those present);
``tau_rms`` [Nm], ``T_total`` [s]
    the movement's metrics;
``passive``, ``unstable``
    optional (default passive, stable): the criterion's verdict on the gains, and whether the
    movement went unstable.

Conventions
-----------
- A stage (:class:`Stage`) is a mode, optionally a criterion, and a generation rule:
  ``"first"`` or ``"last"`` (the first or last generation of each run), ``"all"``, or an
  index in the caller's numbering.
- Pooled rows (:func:`pooled_row`): mean and sample sd (``ddof = 1``) over all movements of
  all subjects of a stage (the paper: "all subjects were taken into account in the same mean
  and deviation"); ``None`` where undefined (no movement; one movement for the sd).
- Confidence intervals (:func:`bootstrap_mean_ci`): percentile bootstrap over the independent
  units, from one injected generator; :func:`pooled_ci_row` resamples units for the pooled
  mean, :func:`subject_ci_row` gives the mean over subjects of each subject's stage mean and
  its change against the subject's own benchmark.
- Tables (:func:`markdown_table`, :func:`text_table`, :func:`write_csv`): each caller names its
  columns (:class:`Column`), so each output keeps its own labels through one writer.

This module imports only numpy and the standard library (no MuJoCo, no optimizer).
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "LOG_LAST_GENERATION",
    "LOG_STAGES",
    "METRICS",
    "PAPER_STAGES",
    "PAPER_TABLE1",
    "Column",
    "Stage",
    "bootstrap_mean_ci",
    "field",
    "markdown_table",
    "mean_sd",
    "num",
    "paper_stages",
    "pooled_ci_row",
    "pooled_row",
    "subject_ci_row",
    "text_table",
    "unit_means",
    "write_csv",
]

#: The paper's Table I: stage -> (tau_rms mean, sd [Nm], T_total mean, sd [s]).
PAPER_TABLE1: dict[str, tuple[float, float, float, float]] = {
    "No optimization": (0.15, 0.02, 4.86, 0.57),
    "1st gen. unconstrained": (0.13, 0.04, 5.48, 0.91),
    "10th gen. unconstrained": (0.09, 0.04, 4.53, 0.53),
    "1st gen. constrained": (0.14, 0.02, 5.23, 0.73),
    "10th gen. constrained": (0.12, 0.02, 4.83, 0.66),
}

#: The two metrics of Table I: ``tau_rms`` [Nm] and ``T_total`` [s].
METRICS: tuple[str, str] = ("tau_rms", "T_total")


def field(record: Any, name: str, default: Any = None) -> Any:
    """A record's field: ``record[name]`` for a mapping, else ``getattr(record, name)``."""
    if isinstance(record, Mapping):
        return record.get(name, default)
    return getattr(record, name, default)


@dataclass(frozen=True)
class Stage:
    """One row of Table I: the movements of one mode (and criterion) at one generation rule.

    Attributes
    ----------
    label : str
        The row's name in tables and figure panels.
    mode : str
    generation : {"first", "last", "all"} or int
        ``"first"``/``"last"``: each run's first/last generation among the records;
        ``"all"``: every generation; an int: that generation (the records' numbering).
    criterion : str, optional
        Only records of runs held to this criterion (``None``: any).
    """

    label: str
    mode: str
    generation: str | int = "first"
    criterion: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.generation, int) and self.generation not in ("first", "last",
                                                                               "all"):
            raise ValueError(f"stage generation must be first, last, all or an index, "
                             f"got {self.generation!r}")

    def select(self, records: Sequence[Any]) -> list[int]:
        """Indices of the stage's records, in the records' order."""
        mine = [i for i, r in enumerate(records) if field(r, "mode") == self.mode
                and (self.criterion is None or field(r, "criterion") == self.criterion)]
        g = self.generation
        if g == "all":
            return mine
        if isinstance(g, int):
            return [i for i in mine if field(records[i], "generation") == g]
        ends: dict[Any, list[int]] = {}
        for i in mine:
            gen = field(records[i], "generation")
            if gen is not None:
                lo_hi = ends.setdefault(_run_key(records[i]), [gen, gen])
                lo_hi[0], lo_hi[1] = min(lo_hi[0], gen), max(lo_hi[1], gen)
        end = 0 if g == "first" else 1
        return [i for i in mine if field(records[i], "generation") is not None
                and field(records[i], "generation") == ends[_run_key(records[i])][end]]


def _run_key(record: Any) -> Any:
    run = field(record, "run_id")
    if run is not None:
        return run
    return tuple(field(record, k) for k in ("population", "subject", "seed", "mode",
                                            "criterion", "optimizer"))


def paper_stages(*, modes: Sequence[str] = ("fixed", "unconstrained", "constrained"),
                 criteria: Sequence[str | None] = (None,), first: str | int = "first",
                 last: str | int = "last", last_label: str = "last gen.",
                 benchmark: str | int = "first") -> tuple[Stage, ...]:
    """Table I's stages: the benchmark, then the first and last generation of each mode.

    ``modes`` in the order ``fixed``, ``unconstrained``, ``constrained``, ``penalty`` (others
    are left out); ``constrained`` and ``penalty`` get one pair of rows per criterion, tagged
    ``"mode (criterion)"`` when there are several criteria or for ``penalty``.
    """
    out: list[Stage] = []
    if "fixed" in modes:
        out.append(Stage("No optimization", "fixed", benchmark))
    if "unconstrained" in modes:
        out += [Stage("1st gen. unconstrained", "unconstrained", first),
                Stage(f"{last_label} unconstrained", "unconstrained", last)]
    for mode in ("constrained", "penalty"):
        if mode in modes:
            for crit in criteria:
                tag = (f"{mode} ({crit})" if crit is not None
                       and (len(criteria) > 1 or mode == "penalty") else mode)
                out += [Stage(f"1st gen. {tag}", mode, first, crit),
                        Stage(f"{last_label} {tag}", mode, last, crit)]
    return tuple(out)


#: The paper's rows for the simulator's ledgers (``compare``, ``table1-ci``): generations
#: numbered from 1, the last one each run's own.
PAPER_STAGES: tuple[Stage, ...] = paper_stages()
#: The generation of the logs' "10th gen." rows (0-based, as the rig's files number them).
LOG_LAST_GENERATION: int = 9
#: The paper's rows for the rig's logs: generations numbered from 0, "10th gen." is
#: :data:`LOG_LAST_GENERATION` also for runs that went on longer; the benchmark is every
#: fixed-gain movement given.
LOG_STAGES: tuple[Stage, ...] = paper_stages(first=0, last=LOG_LAST_GENERATION,
                                             last_label="10th gen.", benchmark="all")


# -- rows ------------------------------------------------------------------------------------

def mean_sd(values: ArrayLike) -> tuple[float | None, float | None]:
    """Mean and sample sd (``ddof = 1``) [unit of ``values``]; ``None`` where undefined."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return None, None
    return float(x.mean()), (float(x.std(ddof=1)) if x.size > 1 else None)


def pooled_row(stage: Stage, records: Sequence[Any]) -> dict[str, Any]:
    """One pooled Table I row of ``stage`` over ``records``.

    Returns
    -------
    dict
        ``stage``, ``movements``, ``subjects`` (distinct ``subject`` values),
        ``tau_rms_mean``, ``tau_rms_sd`` [Nm], ``T_total_mean``, ``T_total_sd`` [s],
        ``non_passive``, ``unstable`` (counts of movements).
    """
    sel = [records[i] for i in stage.select(records)]
    row: dict[str, Any] = {"stage": stage.label, "movements": len(sel),
                           "subjects": len({field(r, "subject") for r in sel})}
    for key in METRICS:
        row[f"{key}_mean"], row[f"{key}_sd"] = mean_sd([field(r, key) for r in sel])
    row["non_passive"] = sum(not field(r, "passive", True) for r in sel)
    row["unstable"] = sum(bool(field(r, "unstable", False)) for r in sel)
    return row


def unit_means(records: Sequence[Any], key: str, units: Sequence[Any]) -> np.ndarray:
    """Per unit (``subject``), the mean of ``key`` over its records; NaN for a unit without."""
    by: dict[Any, list[float]] = {}
    for r in records:
        by.setdefault(field(r, "subject"), []).append(float(field(r, key)))
    return np.array([np.mean(by[u]) if by.get(u) else np.nan for u in units])


def pooled_ci_row(stage: Stage, records: Sequence[Any], rng: np.random.Generator,
                  n_boot: int = 4000, level: float = 0.95) -> dict[str, Any]:
    """:func:`pooled_row` with a bootstrap CI of each pooled mean over the units.

    Each resample draws the stage's units (``subject`` values, sorted) with replacement and
    pools their movements (:func:`bootstrap_mean_ci` with the units' movement counts as
    weights), ``tau_rms`` first, then ``T_total``. Adds ``units`` and ``tau_rms_ci``,
    ``T_total_ci`` (``[lo, hi]``, ``None`` without movements).
    """
    row = pooled_row(stage, records)
    sel = [records[i] for i in stage.select(records)]
    units = sorted({field(r, "subject") for r in sel})
    row["units"] = len(units)
    counts = np.array([sum(1 for r in sel if field(r, "subject") == u) for u in units],
                      dtype=float)
    for key in METRICS:
        row[f"{key}_ci"] = None
        if units:
            _, lo, hi = bootstrap_mean_ci(unit_means(sel, key, units), rng, n_boot, level,
                                          weights=counts)
            row[f"{key}_ci"] = [float(lo), float(hi)]
    return row


def subject_ci_row(stage: Stage, records: Sequence[Any], units: Sequence[Any],
                   rng: np.random.Generator, n_boot: int = 2000,
                   benchmark: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
    """One Table I row over subjects: mean of the subjects' stage means with 95 % CIs.

    Parameters
    ----------
    stage : Stage
    records : sequence of records
    units : sequence
        The subjects (``subject`` values) that are resampled; one without records of the
        stage counts as missing (NaN), not as zero.
    rng : numpy.random.Generator
        Draws, in this order: ``tau_rms``, its change, ``T_total``, its change.
    n_boot : int
    benchmark : mapping, optional
        ``tau_rms`` and ``T_total`` -> each unit's benchmark mean (:func:`unit_means`); with it
        the row has the change against it [%].

    Returns
    -------
    dict
        ``stage``, ``subjects`` (with records), ``movements``, ``<key>_mean``, ``_lo``,
        ``_hi`` (``tau_rms`` [Nm], ``T_total`` [s]), ``<key>_change_pct``, ``_change_lo``,
        ``_change_hi`` [%] with a benchmark, ``non_passive``, ``unstable``.
    """
    sel = [records[i] for i in stage.select(records)]
    row: dict[str, Any] = {"stage": stage.label,
                           "subjects": len({field(r, "subject") for r in sel}),
                           "movements": len(sel)}
    for key in METRICS:
        per = unit_means(sel, key, units)
        m, lo, hi = bootstrap_mean_ci(per, rng, n_boot)
        row[f"{key}_mean"], row[f"{key}_lo"], row[f"{key}_hi"] = float(m), float(lo), float(hi)
        if benchmark is not None:
            m, lo, hi = bootstrap_mean_ci(100.0 * (per / benchmark[key] - 1.0), rng, n_boot)
            row[f"{key}_change_pct"], row[f"{key}_change_lo"], row[f"{key}_change_hi"] = (
                float(m), float(lo), float(hi))
    row["non_passive"] = sum(not field(r, "passive", True) for r in sel)
    row["unstable"] = sum(bool(field(r, "unstable", False)) for r in sel)
    return row


# -- the bootstrap ---------------------------------------------------------------------------

def bootstrap_mean_ci(values: ArrayLike, rng: np.random.Generator, n_boot: int = 2000,
                      level: float = 0.95, weights: ArrayLike | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 and its percentile-bootstrap confidence interval.

    The rows of ``values`` are the independent units (subjects): each resample draws ``n``
    rows with replacement (from ``rng``, the only randomness: one
    ``rng.integers(0, n, (n_boot, n))``) and takes their (weighted) mean, NaN entries ignored
    (e.g. movements already ended in a torque profile); the interval is the
    ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the ``n_boot`` resampled means
    (Efron & Tibshirani, *An Introduction to the Bootstrap*, 1993, eq. 13.5).

    Parameters
    ----------
    values : array_like, shape (n,) or (n, m)
        One row per unit (any physical unit; the result has the same).
    rng : numpy.random.Generator
    n_boot : int
    level : float
        Coverage of the interval, e.g. 0.95.
    weights : array_like, shape (n,), optional
        Per-unit weights [-]; with each unit's mean as ``values`` and its number of
        movements as weight, the resampled mean is the pooled mean of the drawn units'
        movements.

    Returns
    -------
    mean, lo, hi : ndarray, shape () or (m,)
    """
    v = np.asarray(values, dtype=float)
    if v.ndim not in (1, 2) or v.shape[0] < 1:
        raise ValueError(f"bootstrap_mean_ci needs (n,) or (n, m) values, got {v.shape}")
    if n_boot < 1:
        raise ValueError("n_boot must be >= 1")
    v2 = v.reshape(v.shape[0], -1)
    n = v2.shape[0]
    finite = np.isfinite(v2)
    v0 = np.where(finite, v2, 0.0)
    w = finite.astype(float)
    if weights is not None:
        wt = np.asarray(weights, dtype=float).reshape(n, 1)
        v0, w = v0 * wt, w * wt
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        mean = v0.sum(axis=0) / w.sum(axis=0)
        idx = rng.integers(0, n, size=(n_boot, n))
        # counts of each row per resample: the resampled mean is a weighted mean
        counts = np.zeros((n_boot, n))
        np.add.at(counts, (np.repeat(np.arange(n_boot), n), idx.ravel()), 1.0)
        boot = (counts @ v0) / (counts @ w)
        alpha = (1.0 - level) / 2.0
        warnings.simplefilter("ignore", RuntimeWarning)     # all-NaN columns stay NaN
        lo = np.nanquantile(boot, alpha, axis=0) if n > 1 else mean.copy()
        hi = np.nanquantile(boot, 1.0 - alpha, axis=0) if n > 1 else mean.copy()
    shape = v.shape[1:]
    return mean.reshape(shape), lo.reshape(shape), hi.reshape(shape)


# -- tables ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Column:
    """One column of a table: its header and how a row's cell is written.

    ``width`` and ``align`` (``<`` or ``>``) pad the cell in :func:`text_table`, where
    ``sep`` goes before it; Markdown ignores the three.
    """

    header: str
    cell: Callable[[Mapping[str, Any]], str]
    width: int = 0
    align: str = "<"
    sep: str = " "


def num(x: Any, spec: str) -> str:
    """``x`` formatted with ``spec``, ``-`` for ``None`` or a non-finite number."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column]) -> str:
    """A Markdown table: header, ``|---|`` rule and one line per row."""
    lines = ["| " + " | ".join(c.header for c in columns) + " |",
             "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(c.cell(r) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def text_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column]) -> str:
    """A fixed-width text table (each column padded to its ``width``, after its ``sep``)."""
    def line(cells: Sequence[str]) -> str:
        return "".join((c.sep if i else "") + format(text, f"{c.align}{c.width}")
                       for i, (c, text) in enumerate(zip(columns, cells, strict=True)))
    return "\n".join([line([c.header for c in columns]),
                      *(line([c.cell(r) for c in columns]) for r in rows)])


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Rows as CSV, the first row's keys as the header (``empty`` for no rows)."""
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["empty"])
        w.writeheader()
        w.writerows(rows)
