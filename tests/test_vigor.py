"""Vigor (wristsim.sim.vigor): the effort integral against its closed form, the calibration at
the benchmark, and the mechanism's defining behaviour on the identified rig."""

from __future__ import annotations

import numpy as np
import pytest

from wristsim.config import load_config
from wristsim.continuous import impedance, impedance_at
from wristsim.sim.human import REFERENCE_AMPLITUDE, HumanOptions
from wristsim.sim.movements import run_movements
from wristsim.sim.populations import sample_subjects
from wristsim.sim.vigor import (
    DURATION_GRID,
    OMEGA_GRID,
    VigorPlanner,
    effort_per_amplitude,
    minimum_jerk_spectrum,
)


def test_impedance_at_is_eq_z1():
    """The vectorized Z(j w) is the TransferFunction of eq. (Z1) at s = j w."""
    cfg = load_config()
    w = np.geomspace(0.3, 300.0, 40)
    for B, K in ((0.5, 1.0), (0.05, 0.01), (1.0, 1.6)):
        Z, _ = impedance(cfg, B, K)
        np.testing.assert_allclose(impedance_at(cfg, B, K, w), Z(1j * w), rtol=1e-10)


@pytest.mark.parametrize("J, b, k", [(0.003, 0.2, 1.5), (0.005, 0.05, 0.3), (0.0, 0.5, 0.0)])
def test_effort_against_the_closed_form(J, b, k):
    """For ``Z = J s + b + k/s`` the torque change of ``x = A s(t/T)`` is
    ``k^2 c1 / T + (b^2 - 2 J k) c2 / T^3 + J^2 c3 / T^5`` per A^2 with ``c1 = 10/7``,
    ``c2 = 120/7``, ``c3 = 720`` (integrals of the squared 1st-3rd derivatives of
    ``10u^3 - 15u^4 + 6u^5``; the cross terms integrate by parts). Tolerance: the integral is
    cut at omega_max, nu_max = omega_max T; ``|S'(nu)| <= 120 / nu^3`` (the profile's second
    derivative is 60 at both ends), so the inertia's cut tail is at most
    ``J^2 14400 / (nu_max T^2) / (pi T^3)``; plus 1e-4 relative for the quadrature."""
    T = np.array([0.3, 0.8, 2.0])
    e = effort_per_amplitude(T, lambda w: J * 1j * w + b + k / (1j * w))
    ref = k**2 * (10 / 7) / T + (b**2 - 2 * J * k) * (120 / 7) / T**3 + J**2 * 720 / T**5
    tail = J**2 * 14400 / (OMEGA_GRID[-1] * T * T**2) / (np.pi * T**3)
    assert np.all(np.abs(e - ref) <= tail + 1e-4 * ref)


def test_the_spectrum_against_a_quadrature():
    """S'(nu): the closed form (nu >= 0.5) and the series (below) against a fine trapezoid
    (20001 points: its error, ~ (nu du)^2 / 12 of the integrand's scale, is below 1e-8 up to
    nu = 30), on both sides of the switch."""
    u = np.linspace(0.0, 1.0, 20001)
    p = 30 * u**2 * (1 - u) ** 2
    for nu in (1e-6, 0.1, 0.4999, 0.5, 1.0, 5.0, 30.0):
        ref = np.trapezoid(p * np.exp(-1j * nu * u), u)
        assert abs(minimum_jerk_spectrum(np.array([nu]))[0] - ref) < 1e-8


def _planner(cfg, B, K, nu=3.0, n=None):
    n = n or np.size(B)
    one = np.ones(n)
    return VigorPlanner(cfg, B, K, 0.0032 * one, 0.03 * one, 1.2 * one, 1.58 * one,
                        REFERENCE_AMPLITUDE, nu)


@pytest.mark.parametrize("nu", [1.0, 3.0, 6.0])
def test_the_benchmark_keeps_the_calibrated_duration(nu):
    """lambda is set so that at the benchmark gains and A_ref the chosen duration is the
    subject's movement_duration: within the grid's refinement (half a log step, 1.4 % in T,
    is the unrefined bound; the parabola does better)."""
    cfg = load_config()
    p = _planner(cfg, [cfg.optim.fixed_B], [cfg.optim.fixed_K], nu)
    T = p.duration([REFERENCE_AMPLITUDE], [0])[0]
    half_step = 0.5 * np.log(DURATION_GRID[1] / DURATION_GRID[0])
    assert abs(np.log(T / 1.58)) <= half_step / 4


def test_duration_grows_with_the_felt_damping_and_amplitude():
    """The defining behaviour: more felt impedance, a longer movement; and a larger movement,
    a longer one (the amplitude law emerges from the trade-off)."""
    cfg = load_config()
    B = np.array([0.05, 0.1, 0.2, 0.5, 1.0])
    p = _planner(cfg, B, np.full(B.size, 1.0))
    for A in (0.35, 0.53, 0.8):
        T = p.duration(np.full(B.size, A), np.arange(B.size))
        assert np.all(np.diff(T) > 0), (A, T)
    T_amp = [p.duration([A], [3])[0] for A in (0.1, 0.35, 0.8)]
    assert np.all(np.diff(T_amp) > 0)


def test_the_robots_stiffness_hardly_changes_what_a_movement_feels():
    """Why vigor does not make the duration follow K_y on the identified rig: at a movement's
    frequencies (3-10 rad/s) the port impedance is set by B_y with the position loop in series;
    over the search box's K_y (0.01-1.6 Nm/rad) |Z_r| moves by under 15 %, over its B_y
    (0.05-1 Nms/rad) by a factor of about 2 (at least 1.9)."""
    cfg = load_config()
    w = np.array([3.0, 6.0, 10.0])
    zk = np.abs(impedance_at(cfg, 0.5, np.array([0.01, 1.6])[:, None], w))
    zb = np.abs(impedance_at(cfg, np.array([0.05, 1.0])[:, None], 1.0, w))
    assert np.all(np.abs(zk[1] / zk[0] - 1) < 0.15)
    assert np.all(zb[1] / zb[0] > 1.9)


def test_simulated_movements_slow_down_with_the_felt_damping():
    """In MuJoCo, with vigor on: a damped handler takes longer (median T_total over the same
    10 subjects and seeds at B_y 1.0 against 0.1 Nms/rad, K_y 1), by more than two ticks per
    primary; with vigor off the two differ less."""
    cfg = load_config()
    subjects = sample_subjects(np.random.default_rng(3), 10, "healthy")
    seeds = list(range(10))
    on, off = HumanOptions(vigor=True), HumanOptions()
    T = {}
    for name, opts in (("on", on), ("off", off)):
        for B in (0.1, 1.0):
            r = run_movements(cfg, np.full(10, B), np.full(10, 1.0), subjects, seeds,
                              record=False, human_options=opts)
            assert r.metrics.completed.all()
            T[name, B] = np.median(r.metrics.T_total)
    slow_on = T["on", 1.0] - T["on", 0.1]
    slow_off = T["off", 1.0] - T["off", 0.1]
    assert slow_on > 4 * cfg.control.period
    assert slow_on > slow_off + 2 * cfg.control.period, T
