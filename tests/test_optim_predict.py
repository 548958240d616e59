"""Table I pooled over ``compare`` folders (``optim.paper.pooled``) against ``compare``'s own table.

One tiny protocol (2 subjects, 1 generation of 5) on the ``paper-2021`` preset and population:
pooling a single folder must give ``compare``'s own means and sds exactly (same movements, same
formula), and each stage's bootstrap CI of the mean must contain its mean; pooling the same
folder twice doubles the movements and keeps the mean.
"""

from __future__ import annotations

import pytest

from optim.paper.compare import compare
from optim.paper.pooled import pooled_table1
from wristsim.config import MODELS_DIR, load_config

PRESET = MODELS_DIR / "params" / "presets" / "paper-2021.toml"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    cfg = load_config(PRESET, overrides={"optim.generations": 1})
    out = tmp_path_factory.mktemp("cmp")
    result = compare(cfg, out, n_subjects=2, population="paper-2021", rrd=out / "r.rrd")
    return out, result


def test_pooled_table_matches_compare(folder):
    out, result = folder
    pooled = {r["stage"]: r for r in pooled_table1([out])}
    for row in result.rows:
        p = pooled[row["stage"]]
        assert p["movements"] == row["movements"]
        assert p["tau_rms_mean"] == pytest.approx(row["tau_rms_mean"], rel=1e-12)
        assert p["tau_rms_sd"] == pytest.approx(row["tau_rms_sd"], rel=1e-12)
        assert p["T_total_mean"] == pytest.approx(row["T_total_mean"], rel=1e-12)
        for key in ("tau_rms", "T_total"):
            lo, hi = p[f"{key}_ci"]
            assert lo <= p[f"{key}_mean"] <= hi
    twice = {r["stage"]: r for r in pooled_table1([out, out])}
    for stage, p in pooled.items():
        assert twice[stage]["movements"] == 2 * p["movements"]
        assert twice[stage]["tau_rms_mean"] == pytest.approx(p["tau_rms_mean"], rel=1e-12)
