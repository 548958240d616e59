"""Table I predicted by simulation, with 95 % CIs, pooled over ``compare`` runs (seeds).

Each ``wristsim compare`` output folder holds one ledger with, per simulated subject, a fixed
benchmark, an unconstrained and a constrained run. :func:`pooled_table1` reads several of them
(one per optimizer seed), takes the movements of each stage (:data:`optim.paper.compare.STAGES`:
the benchmark, the first and last generation of each mode) and reports, per stage, the pooled
mean and sd over movements and a 95 % CI of the mean by bootstrap over (seed, subject) units
(movements of one subject in one run are not independent):
:func:`wristsim.table1.pooled_ci_row`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger
from optim.paper.compare import STAGES
from wristsim.table1 import Column, markdown_table, num, pooled_ci_row

__all__ = ["pooled_markdown", "pooled_records", "pooled_table1"]

#: The rows' keys, in order (the ``--json`` output).
_KEYS = ("stage", "movements", "units", "non_passive", "unstable", "tau_rms_mean",
         "tau_rms_sd", "tau_rms_ci", "T_total_mean", "T_total_sd", "T_total_ci")


def pooled_records(folders: Sequence[str | Path]) -> list[dict[str, Any]]:
    """Every movement of the folders' ledgers as a Table I record whose ``subject`` is its
    (folder, run seed, subject) unit."""
    out = []
    for folder in folders:
        with Ledger(Path(folder) / LEDGER_NAME, create=False) as ledger:
            for e in ledger.table1_records():
                unit = f"{folder}:{e['run_seed']}:{sorted(e['subject_info'].items())}"
                # run ids repeat across folders: a run is (folder, id)
                out.append({**e, "subject": unit, "run_id": (str(folder), e["run_id"])})
    return out


def pooled_table1(folders: Sequence[str | Path], *, n_boot: int = 4000,
                  rng: np.random.Generator | None = None) -> list[dict]:
    """Per stage: ``movements``, ``units``, ``tau_rms_mean/sd/ci``, ``T_total_mean/sd/ci``,
    ``non_passive``, ``unstable`` over every ledger of ``folders``.

    ``rng`` (default ``numpy.random.default_rng(0)``) draws the stages' resamples in order.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    movements = pooled_records(folders)
    return [{k: r[k] for k in _KEYS} for r in (pooled_ci_row(st, movements, rng, n_boot)
                                               for st in STAGES)]


def _mean_sd_ci(r: dict[str, Any], key: str, spec: str) -> str:
    lo, hi = r[f"{key}_ci"] or (None, None)
    return (f"{num(r[f'{key}_mean'], spec)} +- {num(r[f'{key}_sd'], spec)} "
            f"({num(lo, spec)}-{num(hi, spec)})")


def pooled_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """:func:`pooled_table1`'s rows as a Markdown table (``wristsim table1-ci``)."""
    return markdown_table(rows, [
        Column("stage", lambda r: r["stage"]),
        Column("movements", lambda r: str(r["movements"])),
        Column("subjects x seeds", lambda r: str(r["units"])),
        Column("tau_rms [Nm] (95 % CI)", lambda r: _mean_sd_ci(r, "tau_rms", ".3f")),
        Column("T_total [s] (95 % CI)", lambda r: _mean_sd_ci(r, "T_total", ".2f")),
        Column("non-passive", lambda r: str(r["non_passive"])),
        Column("unstable", lambda r: str(r["unstable"]))])
