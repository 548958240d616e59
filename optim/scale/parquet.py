"""A sweep's movements as one Parquet file (``evaluations.parquet``), from its ledger."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from optim.ledger import Ledger

__all__ = ["PARQUET_COLUMNS", "PARQUET_NAME", "export_parquet"]

PARQUET_NAME = "evaluations.parquet"

#: Columns of ``evaluations.parquet`` (gains in Nms/rad and Nm/rad, tau_rms in Nm, T_total
#: in s, margin in the criterion's units, null for an unstable imposed-motion loop).
PARQUET_COLUMNS = ("run", "population", "subject", "seed", "mode", "criterion", "optimizer",
                   "generation", "individual", "B", "K", "passive", "margin", "tau_rms",
                   "T_total", "unstable", "completed", "reason")


def _rows(ledger: Ledger) -> Iterator[dict[str, Any]]:
    keys = ledger.sweep_runs()
    for e in ledger.evaluations():
        k = keys.get(e["run_id"])
        if k is None:
            continue            # a run outside the sweep
        yield {"run": e["run_id"], "population": k["population"], "subject": k["subject"],
               "seed": k["seed"], "mode": k["mode"], "criterion": k["criterion"],
               "optimizer": k["optimizer"], "generation": e["generation"],
               "individual": e["individual"], "B": e["B"], "K": e["K"],
               "passive": e["passive"], "margin": e["margin"], "tau_rms": e["tau_rms"],
               "T_total": e["T_total"], "unstable": e["unstable"], "completed": e["completed"],
               "reason": e["reason"]}


def export_parquet(ledger: Ledger, path: Path) -> Path:
    """Every movement of the sweep's runs as one Parquet file (written whole, then renamed).

    Parameters
    ----------
    ledger : Ledger
        The sweep's ledger.
    path : Path
        The file to write (columns :data:`PARQUET_COLUMNS`); a ``.part`` file beside it is
        written first, so ``path`` is never half-written.

    Returns
    -------
    Path
        ``path``.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = list(_rows(ledger))
    types = {"run": pa.int64(), "population": pa.string(), "subject": pa.int64(),
             "seed": pa.int64(), "mode": pa.string(), "criterion": pa.string(),
             "optimizer": pa.string(), "generation": pa.int64(), "individual": pa.int64(),
             "B": pa.float64(), "K": pa.float64(), "passive": pa.bool_(),
             "margin": pa.float64(), "tau_rms": pa.float64(), "T_total": pa.float64(),
             "unstable": pa.bool_(), "completed": pa.bool_(), "reason": pa.string()}
    schema = pa.schema([(c, types[c]) for c in PARQUET_COLUMNS])
    table = pa.table({c: pa.array([r[c] for r in rows], type=types[c])
                      for c in PARQUET_COLUMNS}, schema=schema)
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path
