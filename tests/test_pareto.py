"""The Pareto set: pareto_mask against the definition, pareto_set's meaning."""

from __future__ import annotations

import numpy as np
import pytest

from optim.pareto import pareto_front, pareto_mask, pareto_set


def _pareto_brute(F: np.ndarray) -> np.ndarray:
    out = np.zeros(len(F), dtype=bool)
    for i, fi in enumerate(F):
        if np.isnan(fi).any():
            continue
        others = F[~np.isnan(F).any(axis=1)]
        dominated = np.any(np.all(others <= fi, axis=1) & np.any(others < fi, axis=1))
        out[i] = not dominated
    return out


@pytest.mark.parametrize("seed", range(20))
def test_pareto_mask_matches_definition(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    F = rng.integers(0, 6, size=(n, 2)).astype(float)      # many ties and duplicates
    F[rng.random(n) < 0.1] = np.nan
    if seed % 4 == 0:
        F[rng.random(n) < 0.2, 1] = np.inf
    np.testing.assert_array_equal(pareto_mask(F), _pareto_brute(F))


def test_pareto_mask_edge_cases():
    assert pareto_mask(np.empty((0, 2))).shape == (0,)
    np.testing.assert_array_equal(pareto_mask([[1.0, 2.0], [1.0, 2.0], [2.0, 1.0], [2.0, 2.0]]),
                                  [True, True, True, False])
    with pytest.raises(ValueError):
        pareto_mask(np.zeros((3, 3)))


def _row(tau, T, completed=True, passive=True):
    return {"tau_rms": tau, "T_total": T, "completed": completed, "passive": passive}


def test_pareto_set_keeps_non_passive_and_drops_penalized():
    rows = [_row(0.3, 4.0), _row(0.1, 6.0, passive=False), _row(0.2, 5.0),
            _row(0.05, 3.0, completed=False),          # penalized: dominates all, left out
            _row(0.25, 5.5)]                           # dominated by (0.2, 5.0)
    got = pareto_set(rows)
    assert [(r["tau_rms"], r["T_total"]) for r in got] == [(0.1, 6.0), (0.2, 5.0), (0.3, 4.0)]
    assert not got[0]["passive"]
    np.testing.assert_array_equal(pareto_front(rows), [[0.1, 6.0], [0.2, 5.0], [0.3, 4.0]])
    assert pareto_front([]).shape == (0, 2)
