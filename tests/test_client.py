"""The ``client`` criterion ``K_y <= c B_y^2`` and its identification from constrained gains.

The criterion (:func:`wristsim.passivity.client_margin`, eq. (P1)): margins at points computed
by hand, the verdict across the boundary, ``c`` fixed in SI whatever the loop, the benchmark
outside it, the config key and the command line. The identification
(:mod:`wristsim.riglogs.boundary`, eqs. (C1)-(C2)): synthetic summary rows and a synthetic rig
folder with a known ``c`` (no real logs).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wristsim import passivity as ps
from wristsim.cli.main import main
from wristsim.config import MODELS_DIR, Config, ConfigError, load_config
from wristsim.riglogs.boundary import identify_client_boundary, loglog_slope, read_summary_rows
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S
from wristsim.riglogs.stats import SummaryRow

CFG = load_config()
HALF = load_config(overrides={"passivity.client_c": 0.5})   # c = 1/2: exact binary arithmetic
EPS = float(np.finfo(float).eps)
T = RIG_GAIN_PERIOD_S


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """``wristsim ARGV`` in this process: (exit status, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# -- the criterion ---------------------------------------------------------------------------

def test_client_is_a_criterion_with_its_config_key():
    assert "client" in ps.CRITERIA
    assert load_config(overrides={"passivity.criterion": "client"}).passivity.criterion == \
        "client"
    shipped = tomllib.loads((MODELS_DIR / "params/passivity.toml").read_text())["passivity"]
    assert CFG.passivity.client_c == shipped["client_c"]
    # the shipped default criterion is the file's, whatever it is (not changed by this key)
    assert CFG.passivity.criterion == shipped["criterion"]
    # identified c is 0.439..0.44 rad/(Nm s^2) (models/README.md)
    assert 0.439 <= CFG.passivity.client_c < 0.44
    assert ps.MARGIN_UNITS["client"] == "Nm/rad" and set(ps.MARGIN_UNITS) == set(ps.CRITERIA)
    for bad in (0.0, -0.4, math.inf):
        with pytest.raises(ConfigError, match=r"passivity\.client_c"):
            load_config(overrides={"passivity.client_c": bad})


def test_snapshot_without_client_c_gets_the_shipped_value():
    """A ledger stored before ``client_c`` existed resumes with the shipped value."""
    raw = CFG.to_dict()
    del raw["passivity"]["client_c"]
    assert Config.from_dict(raw) == CFG
    raw["passivity"].pop("n_frequencies")
    with pytest.raises(ConfigError, match=r"passivity\.n_frequencies is missing"):
        Config.from_dict(raw)


@pytest.mark.parametrize(("B", "K", "expected"), [
    (2.0, 1.0, 1.0),              # 0.5 * 4 - 1
    (1.0, 0.5, 0.0),              # on the boundary: passive (>= 0)
    (0.5, 1.0, -0.875),           # the benchmark: 0.5 * 0.25 - 1
    (4.0, 0.25, 7.75),
    (0.125, 1.0e-3, 0.5 / 64 - 1.0e-3),
])
def test_margin_at_hand_computed_points(B, K, expected):
    m = ps.margin(HALF, B, K, "client")
    assert float(m) == pytest.approx(expected, rel=0, abs=4 * EPS * max(1.0, K))
    assert bool(ps.is_passive(HALF, B, K, "client")) is (expected >= 0)
    # with the shipped c, by hand
    c = CFG.passivity.client_c
    assert float(ps.margin(CFG, B, K, "client")) == pytest.approx(c * B * B - K, rel=1e-15,
                                                                 abs=4 * EPS)


@pytest.mark.parametrize("B", [1e-3, 0.05, 0.5, 1.0, 30.0])
def test_verdict_flips_across_the_boundary(B):
    """``K* = c B^2``: passive for ``K*(1 - eps)``, not for ``K*(1 + eps)``; and the same
    crossing in ``B`` at ``B* = sqrt(K / c)``."""
    for cfg in (CFG, HALF):
        c = cfg.passivity.client_c
        K_star = c * B**2
        assert ps.is_passive(cfg, B, K_star * (1 - 1e-9), "client")
        assert not ps.is_passive(cfg, B, K_star * (1 + 1e-9), "client")
        B_star = math.sqrt(K_star / c)
        assert ps.is_passive(cfg, B_star * (1 + 1e-9), K_star, "client")
        assert not ps.is_passive(cfg, B_star * (1 - 1e-9), K_star, "client")
        # the margin's slope across the boundary is -1 in K (units Nm/rad)
        dm = ps.margin(cfg, B, K_star * 1.001, "client") - ps.margin(cfg, B, K_star, "client")
        assert float(dm) == pytest.approx(-0.001 * K_star, rel=1e-6)


def test_c_is_fixed_in_si_whatever_the_loop():
    """Not re-derived from the rate, the inner loop or the plant."""
    B, K = np.meshgrid(np.logspace(-3, 0, 9), np.logspace(-3, 1, 7))
    ref = ps.margin(CFG, B, K, "client")
    for over in ({"control.rate_hz": 1000.0}, {"control.rate_hz": 37.0},
                 {"control.kp": 0.4, "control.kd": 0.0025, "control.delay_samples": 3},
                 {"rig.damping": 0.0, "rig.rotor_inertia": 1e-4}):
        other = CFG.with_overrides(over)
        assert other.passivity.client_c == CFG.passivity.client_c
        np.testing.assert_array_equal(ps.margin(other, B, K, "client"), ref)


def test_the_fixed_benchmark_fails_client():
    """``Z = [0.5, 1.0]``: ``c B^2 = 0.439 x 0.25 = 0.11 < 1.0`` Nm/rad."""
    o = CFG.optim
    assert (o.fixed_B, o.fixed_K) == (0.5, 1.0)
    c = CFG.passivity.client_c
    m = float(ps.margin(CFG, o.fixed_B, o.fixed_K, "client"))
    assert m == pytest.approx(c * 0.25 - 1.0, abs=4 * EPS) and m < -0.88
    assert not ps.is_passive(CFG, o.fixed_B, o.fixed_K, "client")


def test_zwidth_of_client_is_sqrt_k_over_c():
    """The lowest passive grid value is the first one at or above ``sqrt(K / c)``."""
    z = ps.zwidth(CFG, "client")
    c = CFG.passivity.client_c
    ratio = z.B_grid[1] / z.B_grid[0]
    B_star = np.sqrt(z.K / c)
    assert z.monotone.all() and np.isfinite(z.B_min).all()
    assert np.all(z.B_min >= B_star * (1 - 1e-12)) and np.all(z.B_min <= B_star * ratio)
    curves = ps.boundary_curves(CFG, n_B=200)
    assert list(curves) == list(ps.CRITERIA)
    K, B_min = curves["client"]
    np.testing.assert_array_equal(K, z.K)
    assert np.all(B_min >= B_star * (1 - 1e-12))


def test_passivity_command_client_json_rows(capsys):
    gains = [(0.5, 1.0), (1.0, 0.4), (2.0, 1.0), (0.05, 1e-3), (0.1, 0.01)]
    argv = ["passivity", "--criterion", "client", "--json"]
    for b, k in gains:
        argv += ["--gains", repr(b), repr(k)]
    code, out, err = run(capsys, *argv)
    assert code == 0 and err == ""
    rows = json.loads(out)
    c = CFG.passivity.client_c
    assert [(r["B"], r["K"]) for r in rows] == gains
    for r, (b, k) in zip(rows, gains, strict=True):
        assert set(r) == {"B", "K", "criterion", "passive", "margin"}
        assert r["criterion"] == "client"
        assert r["margin"] == pytest.approx(c * b * b - k, rel=0, abs=4 * EPS)
        assert r["passive"] is (c * b * b - k >= 0)
    assert [r["passive"] for r in rows] == [False, True, True, True, False]
    # the text table names the margin's unit; the config key selects it as well
    code, out, _ = run(capsys, "passivity", "--gains", "0.5", "1",
                       "--set", 'passivity.criterion="client"')
    assert code == 0 and out.splitlines()[0] == "criterion: client   margin unit: Nm/rad"
    assert out.splitlines()[2].split()[2] == "NO"


# -- the identification ------------------------------------------------------------------------

def _row(mode: str, K: float | None, B: float | None, *, copy_of: str | None = None,
         kind: str = "movement", i: int = 0) -> SummaryRow:
    return SummaryRow(path=f"{mode}/{i}.csv", subject="S0000", mode=mode, generation=0,
                      individual=i, K_rig=K, B_rig=B, tau_rms=0.05, T_total=5.0,
                      n_samples=100, session="run", kind=kind, copy_of=copy_of)


C_RIG = 0.004        # rig units: K_rig <= 0.004 B_rig^2, c = 0.4 rad/(Nm s^2) in SI


def _synthetic_rows() -> tuple[list[SummaryRow], np.ndarray, np.ndarray]:
    """Constrained rows below ``K = C_RIG B^2`` (six on the edge, one exactly on it), and
    rows that must not count."""
    B = np.array([20.0, 30.0, 45.0, 60.0, 80.0, 95.0, 25.0, 50.0, 70.0, 40.0])
    share = np.array([1.0, 0.99, 0.985, 0.97, 0.995, 0.96, 0.80, 0.60, 0.90, 0.50])
    K = share * C_RIG * B**2
    rows = [_row("constrained", float(k), float(b), i=i) for i, (b, k) in
            enumerate(zip(B, K, strict=True))]
    rows += [
        _row("constrained", float(K[3]), float(B[3]), i=20),                # same pair again
        _row("constrained", 2 * C_RIG * 50**2, 50.0, copy_of="x.csv", i=21),  # a copy
        _row("unconstrained", 5 * C_RIG * 30**2, 30.0, i=22),               # above: ignored
        _row("fixed", 100.0, 50.0, i=23),
        _row("constrained", None, None, i=24),
        _row("constrained", 0.0, 10.0, i=25),
        _row("constrained", 9 * C_RIG * 30**2, 30.0, kind="step", i=26),
    ]
    return rows, B, K


def test_identifies_the_known_constant():
    rows, B, K = _synthetic_rows()
    b = identify_client_boundary(rows)
    assert b.c == pytest.approx(C_RIG / T, rel=1e-12) and b.c == pytest.approx(0.4, rel=1e-12)
    assert b.c_rig == pytest.approx(C_RIG, rel=1e-12)
    assert (b.B_at_c, b.K_at_c) == pytest.approx((20.0 * T, C_RIG * 400.0 * T), rel=1e-12)
    assert (b.n_movements, b.n_pairs) == (11, 10)
    edge = np.array([1.0, 0.99, 0.985, 0.97, 0.995, 0.96])
    assert b.n_edge == 6 and b.edge_tolerance == 0.05
    assert b.edge_median == pytest.approx(0.4 * np.median(edge), rel=1e-12)
    assert b.edge_min == pytest.approx(0.4 * 0.96, rel=1e-12)
    share = np.array([1.0, 0.99, 0.985, 0.97, 0.995, 0.96, 0.80, 0.60, 0.90, 0.50])
    assert b.median_ratio == pytest.approx(0.4 * np.median(share), rel=1e-12)
    # (C2) against numpy's least squares with its covariance
    x, y = np.log10(B[:6] * T), np.log10(K[:6] * T)
    coef, cov = np.polyfit(x, y, 1, cov="unscaled")
    resid = y - np.polyval(coef, x)
    assert b.edge_slope == pytest.approx(coef[0], rel=1e-10)
    assert b.edge_slope_se == pytest.approx(math.sqrt(cov[0, 0] * (resid @ resid) / 4), rel=1e-8)
    assert abs(b.edge_slope - 2.0) < 0.05
    # a narrower edge: fewer pairs
    assert identify_client_boundary(rows, 0.02).n_edge == 4
    assert set(b.as_dict()) >= {"c", "n_pairs", "n_edge", "edge_median", "edge_slope",
                                "edge_slope_se"}


def test_pairs_exactly_on_the_curve_give_slope_two():
    B = np.array([0.1, 0.2, 0.4, 0.8])
    assert loglog_slope(B, 0.3 * B**2) == pytest.approx((2.0, 0.0), abs=1e-12)
    assert math.isnan(loglog_slope(B[:2], B[:2])[1])
    assert all(math.isnan(v) for v in loglog_slope(np.array([0.1, 0.1]), np.array([1.0, 2.0])))


def test_identification_refuses_no_constrained_pairs():
    rows = [_row("unconstrained", 1.0, 10.0), _row("fixed", 100.0, 50.0)]
    with pytest.raises(ValueError, match="no constrained"):
        identify_client_boundary(rows)
    with pytest.raises(ValueError, match="edge_tolerance"):
        identify_client_boundary(_synthetic_rows()[0], 0.0)


def _write_rig_file(path: Path, n: int = 12) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]"]
    lines += [f"{j},{0.01 * j},0.0,{0.001 * j},{10 * j},10.0" for j in range(n)]
    path.write_text("\n".join(lines) + "\n")


def test_logs_boundary_command_on_a_synthetic_rig_folder(tmp_path, capsys):
    """The rig's layout (``optLog/<name>_const/gNN_iNN_K<K>_B<B>.csv``), written here."""
    B = [20.0, 40.0, 60.0, 80.0]
    share = [1.0, 0.98, 0.99, 0.7]
    for i, (b, s) in enumerate(zip(B, share, strict=True)):
        _write_rig_file(tmp_path / "optLog" / "subj_const" /
                        f"g00_i{i:02d}_K{s * C_RIG * b * b:.4f}_B{b:.2f}.csv", n=12 + i)
    _write_rig_file(tmp_path / "optLog" / "subj_unconst" / "g00_i00_K150.00_B10.00.csv")
    code, out, err = run(capsys, "logs", "boundary", str(tmp_path), "--json")
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d["c"] == pytest.approx(0.4, rel=1e-6) and d["c_rig"] == pytest.approx(C_RIG, 1e-6)
    assert (d["n_pairs"], d["n_movements"], d["n_edge"]) == (4, 4, 3)
    assert d["edge_median"] == pytest.approx(0.4 * 0.99, rel=1e-4)
    code, out, _ = run(capsys, "logs", "boundary", str(tmp_path))
    assert code == 0 and "c = 0.4 rad/(Nm s^2)" in out and "3 pairs" in out
    # no constrained run: one error line, exit 2
    code, _, err = run(capsys, "logs", "boundary", str(tmp_path / "optLog" / "subj_unconst"))
    assert code == 2 and err.startswith("error:") and "no constrained" in err
    code, _, err = run(capsys, "logs", "boundary", str(tmp_path), "--edge-tolerance", "1.5")
    assert code == 2 and "--edge-tolerance" in err


def test_read_summary_rows_refuses_a_file_and_names_bad_files(tmp_path, capsys):
    f = tmp_path / "x.csv"
    _write_rig_file(f)
    with pytest.raises(ValueError, match="not a folder"):
        read_summary_rows(f)
    bad = tmp_path / "optLog" / "s_const" / "g00_i00_K1.60_B20.00.csv"
    bad.parent.mkdir(parents=True)
    bad.write_text(",q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]\n0,1,2\n")
    code, _, err = run(capsys, "logs", "boundary", str(tmp_path))
    assert code == 2 and "--skip-bad" in err
    _write_rig_file(tmp_path / "optLog" / "s_const" / "g00_i01_K1.20_B20.00.csv")
    code, out, err = run(capsys, "logs", "boundary", str(tmp_path), "--skip-bad", "--json")
    assert code == 0 and "skipped optLog/s_const/g00_i00_K1.60_B20.00.csv" in err
    assert json.loads(out)["c"] == pytest.approx(1.2 / 400 / T, rel=1e-12)
