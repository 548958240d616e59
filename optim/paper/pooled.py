"""Table I predicted by simulation, with 95 % CIs, pooled over ``compare`` runs (seeds).

Each ``wristsim compare`` output folder holds one ledger with, per simulated subject, a fixed
benchmark, an unconstrained and a constrained run. :func:`pooled_table1` reads several of them
(one per optimizer seed), takes the movements of each stage (:data:`optim.paper.compare.STAGES`:
the benchmark, the first and last generation of each mode) and reports, per stage, the pooled
mean and sd over movements and a 95 % CI of the mean by bootstrap over (seed, subject) units
(movements of one subject in one run are not independent).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from optim.ledger import LEDGER_NAME, Ledger
from optim.paper.compare import STAGES

__all__ = ["pooled_table1"]


def pooled_table1(folders: Sequence[str | Path], *, n_boot: int = 4000,
                  rng: np.random.Generator | None = None) -> list[dict]:
    """Per stage: ``movements``, ``units``, ``tau_rms_mean/sd/ci``, ``T_total_mean/sd/ci``,
    ``non_passive``, ``unstable`` over every ledger of ``folders``."""
    rng = rng if rng is not None else np.random.default_rng(0)
    per_stage: dict[str, list[tuple[str, float, float, bool, bool]]] = {s.label: [] for s in STAGES}
    for folder in folders:
        with Ledger(Path(folder) / LEDGER_NAME) as ledger:
            ids = [r[0] for r in ledger.db.execute("SELECT id FROM runs ORDER BY id")]
            runs = []
            for run_id in ids:
                row = ledger.run(run_id)
                runs.append(SimpleNamespace(run_id=run_id, mode=row["mode"],
                                            generations=row["generations"],
                                            unit=f"{folder}:{row['seed']}:"
                                                 f"{sorted(row['subject'].items())}"))
            by_id = {r.run_id: r for r in runs}
            for stage in STAGES:
                for run_id, g in stage.pairs(runs):
                    for e in ledger.evaluations(run_id, g):
                        per_stage[stage.label].append((by_id[run_id].unit, e["tau_rms"],
                                                       e["T_total"], not e["passive"],
                                                       e["unstable"]))
    out = []
    for label, rows in per_stage.items():
        units = sorted({r[0] for r in rows})
        entry = {"stage": label, "movements": len(rows), "units": len(units),
                 "non_passive": sum(r[3] for r in rows), "unstable": sum(r[4] for r in rows)}
        for j, key in ((1, "tau_rms"), (2, "T_total")):
            x = np.array([r[j] for r in rows])
            by_unit = [np.array([r[j] for r in rows if r[0] == u]) for u in units]
            draws = rng.integers(0, len(units), size=(n_boot, len(units)))
            boot = np.array([np.concatenate([by_unit[i] for i in d]).mean() for d in draws])
            entry[f"{key}_mean"] = float(x.mean()) if x.size else None
            entry[f"{key}_sd"] = float(x.std(ddof=1)) if x.size > 1 else None
            entry[f"{key}_ci"] = ([float(v) for v in np.percentile(boot, [2.5, 97.5])]
                                  if units else None)
        out.append(entry)
    return out
