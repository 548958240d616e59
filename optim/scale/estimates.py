"""Objective estimates for ``wristsim methods``: the mean of fresh noisy movements at a gain pair.

A subject's movement is noisy (motor noise, movement-to-movement scatter), so one movement at a
gain pair is a noisy sample of what those gains give that subject. The comparison of the
optimizers scores every gain pair by the same estimate: the mean ``tau_rms`` [Nm] and
``T_total`` [s] of ``repeats`` fresh movements of that subject at those gains, whoever chose
the gains (the reference grid, the long reference run or a method). Repeat ``r`` of the pair
``(B, K)`` gets the noise seed ``(seed, ESTIMATE_SEED_TAG + r, bits(B), bits(K))`` (the IEEE
bits of the gains as integers): fresh, i.e. none of the optimizers' own movement seeds
``(seed, generation, individual)``, and the same whichever method asked, so identical gains
share one estimate. A pair is *admissible* when every repeat completed (a controller that
sometimes goes unstable is not one to deploy).

The repeats are committed to the ledger's ``estimates`` table as they arrive
(:meth:`optim.ledger.Ledger.add_estimates`); a killed comparison re-runs only the repeats the
ledger lacks.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TextIO

import numpy as np

from optim.ledger import Ledger
from optim.protocol import EvalRequest, scatter_seed
from optim.scale.executors import Executor
from wristsim.config import Config
from wristsim.sim.populations import sample_subjects

__all__ = ["ESTIMATE_SEED_TAG", "REPEATS", "Estimate", "estimates", "gain_bits", "run_estimates"]

#: Repeats per estimate (the issue's minimum: 5).
REPEATS: int = 5
#: Second entry of an estimate's noise seed, plus the repeat: above any generation number.
ESTIMATE_SEED_TAG: int = 1_000_000

#: An estimate: mean tau_rms [Nm], mean T_total [s], admissible (every repeat completed).
Estimate = tuple[float, float, bool]


def gain_bits(x: float) -> int:
    """The IEEE-754 bits of a float as a non-negative integer (a seed entry)."""
    return int(np.float64(x).view(np.uint64))


def _key(B: float, K: float) -> tuple[int, int]:
    return gain_bits(B), gain_bits(K)


def run_estimates(ledger: Ledger, cfg: Config, population: str, subject_seed: int,
                  n_subjects: int, wanted: Mapping[int, Iterable[tuple[float, float]]],
                  executor: Executor, repeats: int = REPEATS, label: str = "estimates",
                  progress: TextIO | None = None, first: int = 0) -> None:
    """Run the repeats ``first .. first + repeats - 1`` the ledger lacks for every subject's
    wanted gain pairs.

    ``wanted`` maps a subject index (of ``sample_subjects(default_rng(subject_seed),
    n_subjects, population)``) to its gain pairs ``(B [Nms/rad], K [Nm/rad])``. One task per
    subject on ``executor``; each task's outcomes are committed in one transaction.
    """
    subjects = sample_subjects(np.random.default_rng(subject_seed), n_subjects, population)
    seed = cfg.optim.seed
    in_flight: dict[int, int] = {}
    for s, pairs in wanted.items():
        have = {(_key(r["B"], r["K"]), r["repeat"])
                for r in ledger.estimate_rows(population, s)}
        one = subjects.take([s])
        reqs, seen = [], set()
        for B, K in pairs:
            k = _key(B, K)
            if k in seen:
                continue
            seen.add(k)
            for r in range(first, first + repeats):
                if (k, r) in have:
                    continue
                key = (int(seed), ESTIMATE_SEED_TAG + r, *k)
                reqs.append(EvalRequest(-1, 0, r, float(B), float(K), key, one,
                                        scatter_seed=scatter_seed(key, subject_seed, s)))
        if reqs:
            in_flight[executor.submit(cfg, reqs, False)] = s
    total = len(in_flight)
    while in_flight:
        for handle, outcomes, exc in executor.wait_any():
            s = in_flight.pop(handle)
            if exc is not None:
                raise exc
            ledger.add_estimates(
                {"population": population, "subject": s, "B": o.request.B, "K": o.request.K,
                 "repeat": o.request.individual, "tau_rms": o.tau_rms, "T_total": o.T_total,
                 "completed": o.completed} for o in outcomes)
            if progress is not None:
                print(f"{label}: {total - len(in_flight)}/{total} subjects ({len(outcomes)} "
                      "movements)", file=progress, flush=True)


def estimates(ledger: Ledger, population: str, subject: int, repeats: int = REPEATS,
              first: int = 0) -> dict[tuple[int, int], Estimate]:
    """Every estimated gain pair of one subject, keyed by :func:`gain_bits` of ``(B, K)``:
    the means over its repeats ``first .. first + repeats - 1`` (pairs with fewer are left
    out; ``first = repeats`` gives an independent second estimate)."""
    by: dict[tuple[int, int], list[dict]] = {}
    for r in ledger.estimate_rows(population, subject):
        if first <= r["repeat"] < first + repeats:
            by.setdefault(_key(r["B"], r["K"]), []).append(r)
    out = {}
    for k, rows in by.items():
        if len(rows) < repeats:
            continue
        ok = all(r["completed"] for r in rows)
        out[k] = (float(np.mean([r["tau_rms"] for r in rows])),
                  float(np.mean([r["T_total"] for r in rows])), ok)
    return out


def estimate_of(table: Mapping[tuple[int, int], Estimate], B: float, K: float
                ) -> Estimate | None:
    """The estimate of ``(B, K)`` in a table of :func:`estimates` (None if not estimated)."""
    return table.get(_key(B, K))
