"""The ``coupled`` criterion (wristsim.coupled): the one-period map against a direct
time-domain simulation of the same coupled loop with the project's controller, the search of
the human set, the set's role, the configuration and the command line.

Tolerances. The direct simulation integrates eq. (K1) by classical RK4 at ``h = T/50``; its
fastest mode is the grip's, ``w_g = sqrt(K_g (1/J + 1/J_x))``, at most 270 rad/s in the sets
used here, so the local error per step is about ``(w_g h)^5 / 120`` = 4e-9 relative, and over
the 300 periods x 50 steps compared at most 15000 x 4e-9 = 6e-5 of the trajectory's largest
value (errors of an unstable trajectory grow with it, so relative to its largest value they
do not compound beyond this). The map (matrix exponential, eigenvalues) is exact to rounding.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from wristsim.cli.main import main
from wristsim.config import CRITERIA, ConfigError, load_config
from wristsim.continuous import plant_parameters
from wristsim.control import AdmittanceController
from wristsim.coupled import HUMAN_KEYS, coupled_verdict, human_set, one_period_map
from wristsim.passivity import is_passive, margin

CFG = load_config(overrides={"sensor.noise_std": 0.0})
#: one human of the default set's corners and the population's median human (wrist at full
#: co-contraction: 1.2 + 4.0 Nm/rad, 0.03 + 0.06 Nms/rad)
CORNER = np.array([0.0023, 14.39, 0.0778, 9.73, 0.0488])
MEDIAN = np.array([0.0032, 30.0, 0.15, 5.2, 0.09])
RK4_BOUND = 6e-5
LINEAR_RANGE = 1e-3      # rad: below the current clamp by two orders of magnitude


def _direct(cfg, B: float, K: float, human: np.ndarray, n: int, x0: float = 1e-12,
            sub: int = 50) -> np.ndarray:
    """Handler angle at each tick [rad]: eq. (K1) by RK4 at T/sub, the sensor by eq. (K2)
    with the drive's previous held torque, the project's AdmittanceController in the loop."""
    Jm, Jh, b, kr, _, _ = plant_parameters(cfg)
    J = Jm + Jh
    Jx, Kg, Bg, Kw, Bw = human
    h = cfg.control.period / sub
    ctl = AdmittanceController(cfg, B, K)
    ctl.reset(0.0)
    s, v_prev, out = np.array([0.0, 0.0, x0, 0.0]), 0.0, []

    def f(s: np.ndarray, v: float) -> np.ndarray:
        q, qd, x, xd = s
        g = Kg * (x - q) + Bg * (xd - qd)
        return np.array([qd, (kr * v - b * qd + g) / J, xd, (-g - Kw * x - Bw * xd) / Jx])

    for _ in range(n):
        q, qd, x, xd = s
        out.append(q)
        grip = Kg * (x - q) + Bg * (xd - qd)
        tau = (Jm * grip - Jh * (kr * v_prev - b * qd)) / J
        v = float(ctl.step(np.array([q]), np.array([tau]))[0])
        for _ in range(sub):
            k1 = f(s, v)
            k2 = f(s + h / 2 * k1, v)
            k3 = f(s + h / 2 * k2, v)
            k4 = f(s + h * k3, v)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        v_prev = v
    return np.array(out)


def _mapped(cfg, B: float, K: float, human: np.ndarray, n: int, x0: float = 1e-12
            ) -> np.ndarray:
    M = one_period_map(cfg, B, K, human[None])[0, 0]
    z = np.zeros(M.shape[0])
    z[2] = x0                       # the hand displaced, everything else at rest
    out = []
    for _ in range(n):
        out.append(z[0])
        z = M @ z
    return np.array(out)


@pytest.mark.parametrize("form, derivative, delay", [
    ("spring_damper", "measurement", 3), ("spring_damper", "error", 3),
    ("paper", "measurement", 1), ("spring_damper", "measurement", 0)])
@pytest.mark.parametrize("human", [CORNER, MEDIAN], ids=["corner", "median"])
def test_one_period_map_is_the_controller_in_closed_loop(form, derivative, delay, human):
    """The map iterated = the direct simulation, tick by tick, for every form of the law."""
    cfg = CFG.with_overrides({"control.admittance_form": form,
                              "control.derivative_on": derivative,
                              "control.delay_samples": delay})
    for B, K in ((0.5, 1.0), (0.1, 0.05)):
        direct = _direct(cfg, B, K, human, 300)
        mapped = _mapped(cfg, B, K, human, 300)
        # the linear range: the drive's current clamp (5 A, 0.19 Nm motor side) is far above
        # P |q| = 0.4 mNm at |q| < 1e-3 rad, so a fast-growing loop is compared until then
        lin = np.abs(direct) < LINEAR_RANGE
        n = int(np.argmin(lin)) if not lin.all() else lin.size
        assert n >= 15, n          # at least 15 periods (a paper-form loop: 8 decades)
        d, m = direct[:n], mapped[:n]
        assert np.abs(m - d).max() <= RK4_BOUND * np.abs(d).max(), (B, K)


def test_the_spectral_radius_is_the_growth_of_the_direct_simulation():
    """Far from the boundary the verdict is the direct simulation's: an unstable loop grows
    at rho per period (the late envelope within 2 % of ``rho - 1``), a stable one decays."""
    for B, K, human in ((0.1, 0.05, CORNER), (0.5, 1.0, MEDIAN)):
        rho = 1.0 - float(coupled_verdict(CFG, B, K, human[None]).margin)
        assert abs(rho - 1.0) > 0.01                         # far from the boundary
        q = np.abs(_direct(CFG, B, K, human, 600, x0=1e-12))
        growth = (q[-100:].max() / q[-300:-200].max()) ** (1 / 200)
        assert (growth > 1.0) == (rho > 1.0)
        if rho > 1.0:                   # the unstable mode dominates the envelope
            assert growth - 1.0 == pytest.approx(rho - 1.0, rel=0.02)


def test_corners_miss_the_hand_resonance_by_less_than_the_validation_band():
    """The search's choice, tested. The worst human is not always a corner: an interior hand
    inertia or wrist stiffness (where the hand's resonance meets the loop's weakest frequency)
    can be worse; against a 9-level grid in those two (the other three at their ends, where
    their worst lies) the corners' margin is never more than 0.01 too high (the band
    within which the simulator's validation makes no claim) over the default box."""
    rng = np.random.default_rng(5)
    o = CFG.optim
    B, K = rng.uniform(o.B_min, o.B_max, 150), rng.uniform(o.K_min, o.K_max, 150)
    corners = coupled_verdict(CFG, B, K).margin
    p = CFG.passivity
    J = np.geomspace(*p.human_hand_inertia, 9)
    Kw = np.geomspace(*p.human_wrist_stiffness, 9)
    ends = [p.human_grip_stiffness, p.human_grip_damping, p.human_wrist_damping]
    dense = np.array([[j, kg, bg, kw, bw] for j in J for kw in Kw for kg in ends[0]
                      for bg in ends[1] for bw in ends[2]])
    fine = coupled_verdict(CFG, B, K, dense).margin
    excess = corners - fine
    assert excess.max() <= 0.01, excess.max()
    assert excess.max() > 0.0           # the corners are not the worst case: say so in docs
    # the other three: a 9-level grid finds nothing worse than their ends
    for i in (1, 2, 4):
        axes = [np.array(getattr(p, k)) for _, k, _ in HUMAN_KEYS]
        axes[i] = np.geomspace(*getattr(p, HUMAN_KEYS[i][1]), 9)
        grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(5, -1).T
        assert np.all(coupled_verdict(CFG, B, K, grid).margin >= corners - 1e-12), i


def test_the_set_matters():
    """The benchmark is coupled-stable for the default set, not for the population's full
    support (the wrist at rest co-contraction: damping down to 0.015 Nms/rad), and the worst
    human of the wider set does grow in the direct simulation."""
    wide = CFG.with_overrides({"passivity.human_wrist_damping": [0.015, 0.22],
                               "passivity.human_wrist_stiffness": [0.75, 13.0]})
    ok = coupled_verdict(CFG, 0.5, 1.0)
    bad = coupled_verdict(wide, 0.5, 1.0)
    assert ok.margin >= 0 > bad.margin
    q = np.abs(_direct(wide, 0.5, 1.0, bad.worst_human, 400))
    assert q[-50:].max() > 10 * q[:50].max()


def test_a_criterion_like_the_others():
    assert "coupled" in CRITERIA
    B, K = np.array([0.5, 0.1, 0.9]), np.array([1.0, 0.05, 0.2])
    m = margin(CFG, B, K, "coupled")
    assert np.array_equal(is_passive(CFG, B, K, "coupled"), m >= 0)
    assert np.array_equal(m, coupled_verdict(CFG, B, K).margin)
    assert human_set(CFG).shape == (32, 5)
    assert human_set(CFG, 3).shape == (3**5, 5)


def test_passivity_command_names_the_worst_human(capsys):
    assert main(["passivity", "--criterion", "coupled", "--gains", "0.5", "1",
                 "--gains", "0.1", "0.05", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["passive"] for r in rows] == [True, False]
    for r in rows:
        assert r["criterion"] == "coupled"
        assert list(r["worst_human"]) == [name for name, _, _ in HUMAN_KEYS]
        v = coupled_verdict(CFG, r["B"], r["K"])
        assert r["margin"] == pytest.approx(float(v.margin), rel=1e-12)
        assert list(r["worst_human"].values()) == pytest.approx(list(v.worst_human))


@pytest.mark.parametrize("value, message", [
    ("[0.2, 0.1]", "min must not exceed max"),
    ("0.1", "expected [min, max]"),
    ("[0.1, 0.2, 0.3]", "expected [min, max]"),
    ('["a", 0.2]', "expected [min, max]"),
    ("[-1.0, 0.2]", "allowed range"),
])
def test_a_bad_interval_is_one_error_line(capsys, value, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[")):
        load_config(overrides={"passivity.human_wrist_damping": json.loads(value)
                               if value.startswith("[") else float(value)})
    assert main(["passivity", "--criterion", "coupled", "--gains", "0.5", "1",
                 "--set", f"passivity.human_wrist_damping={value}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


def test_the_emulated_rig_refuses_what_coupled_rejects(tmp_path, capsys):
    """On the emulated rig (python-can's virtual bus) a gain pair the configured ``coupled``
    criterion rejects never moves it: one error line, exit 2, no log; an accepted one runs."""
    bad, good = (0.1, 0.05), (0.6, 0.15)
    assert coupled_verdict(CFG, *bad).margin < 0 <= coupled_verdict(CFG, *good).margin
    log = tmp_path / "refused.csv"
    assert main(["rig", "trial", "--interface", "virtual", "--auto", "--criterion", "coupled",
                 "--gains", *map(str, bad), "--log", str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'coupled'" in err[0] and "refused before any motion" in err[0]
    assert not log.exists()
    ok = tmp_path / "ran.csv"
    assert main(["rig", "trial", "--interface", "virtual", "--auto", "--criterion", "coupled",
                 "--gains", *map(str, good), "--log", str(ok)]) == 0
    assert ok.exists()
