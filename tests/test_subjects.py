"""Subject populations: files, sampling determinism, truncation, documented directions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import HEALTHY_FIRST_READING
from scipy import stats

from wristsim.config import load_config
from wristsim.sim.populations import (
    POPULATIONS_DIR,
    known_populations,
    load_population,
    nominal_subjects,
    sample_subjects,
)
from wristsim.sim.subjects import PopulationError, Subjects, subjects_table


def test_known_populations():
    assert {"healthy", "impaired"} <= set(known_populations())
    for name in known_populations():
        pop = load_population(name)
        assert set(pop.parameters) == set(Subjects.field_names())


def test_unknown_population_lists_known():
    with pytest.raises(PopulationError, match="known populations: healthy, impaired"):
        load_population("athletes")


def test_same_seed_same_subjects():
    a = sample_subjects(np.random.default_rng(7), 50, "impaired")
    b = sample_subjects(np.random.default_rng(7), 50, "impaired")
    c = sample_subjects(np.random.default_rng(8), 50, "impaired")
    pop = load_population("impaired")
    for name in Subjects.field_names():
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        if pop.parameters[name].kind == "constant":  # no draw: the same for every seed
            np.testing.assert_array_equal(getattr(c, name), pop.parameters[name].loc)
        else:
            assert not np.array_equal(getattr(a, name), getattr(c, name))


def test_only_a_generator_is_accepted():
    with pytest.raises(TypeError):
        sample_subjects(np.random.RandomState(0), 5)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        sample_subjects(np.random.default_rng(0), 0)


def scipy_truncated(dist):
    """The truncated distribution as scipy.stats builds it, independent of the sampler.

    Returns ``(frozen, to_variable)``: a lognormal is a truncated normal of ``log x``, so the
    frozen distribution is over ``to_variable(x)``.
    """
    if dist.kind == "uniform":
        return stats.uniform(dist.lo, dist.hi - dist.lo), lambda x: x
    if dist.kind == "normal":
        return stats.truncnorm((dist.lo - dist.loc) / dist.scale, (dist.hi - dist.loc) / dist.scale,
                               loc=dist.loc, scale=dist.scale), lambda x: x
    m, s = math.log(dist.loc), math.log(dist.scale)
    return (stats.truncnorm((math.log(dist.lo) - m) / s, (math.log(dist.hi) - m) / s, loc=m,
                            scale=s), np.log)


@pytest.mark.parametrize("population", ["healthy", "impaired", "paper-2021"])
def test_samples_follow_the_truncated_distributions(population):
    """Draws against scipy.stats' truncated distributions: bounds, median, whole CDF (KS)."""
    n = 20000
    pop = load_population(population)
    s = sample_subjects(np.random.default_rng(11), n, population)
    assert len(s) == n
    # The fraction of draws below the true median is Binomial(n, 1/2)/n: its standard
    # deviation is 0.5/sqrt(n); 5 sigma gives a false-alarm rate below 1e-6 per parameter.
    tol = 5 * 0.5 / np.sqrt(n)
    for name, dist in pop.parameters.items():
        values = getattr(s, name)
        assert values.shape == (n,)
        assert np.all((values >= dist.lo) & (values <= dist.hi)), name
        if dist.kind == "constant":
            assert np.all(values == dist.loc), name
            continue
        ref, var = scipy_truncated(dist)
        assert abs(np.mean(var(values) < ref.median()) - 0.5) < tol, name
        # Kolmogorov-Smirnov against the scipy CDF: false-alarm rate 1e-6 per parameter
        assert stats.kstest(var(values), ref.cdf).pvalue > 1e-6, name


@pytest.mark.parametrize("population", ["healthy", "impaired", "paper-2021"])
def test_nominal_is_the_median_of_the_truncated_distribution(population):
    """``Distribution.nominal()`` against scipy.stats' median of the truncated distribution.

    Both evaluate ``Phi^-1((Phi(a) + Phi(b)) / 2)`` in float64 (relative error of the
    probability ~2 EPS); that moves the standardized median by ``2 EPS p / phi(z)`` and, for a
    lognormal, the median by ``log(gsd)`` times that, relatively; 8 EPS per step covers the
    few roundings of each side.
    """
    eps = np.finfo(float).eps
    for name, dist in load_population(population).parameters.items():
        if dist.kind == "constant":
            assert dist.nominal() == dist.loc, name
            continue
        ref, _ = scipy_truncated(dist)
        if dist.kind == "uniform":
            assert dist.nominal() == pytest.approx(ref.median(), rel=4 * eps), name
            continue
        loc, scale = ref.kwds["loc"], ref.kwds["scale"]
        z = (ref.median() - loc) / scale
        p = stats.norm.cdf(z)
        dz_per_eps = max(p, 1 - p) / stats.norm.pdf(z)       # d z / (relative d p)
        # relative change of the median per unit dz: scale / median (normal), log(gsd) (lognormal)
        cond = dz_per_eps * (scale / abs(ref.median()) if dist.kind == "normal" else scale)
        want = math.exp(ref.median()) if dist.kind == "lognormal" else ref.median()
        assert dist.nominal() == pytest.approx(want, rel=8 * eps * (1 + cond)), name


# Documented directions (models/README.md): impaired is stiffer, slower, weaker, noisier, with
# a softer (weaker) grip, and the same hand inertia.
HIGHER = ["wrist_stiffness", "wrist_damping", "cocontraction_stiffness", "reaction_time",
          "movement_duration", "visual_delay", "noise_coefficient"]
LOWER = ["max_torque", "grip_stiffness"]


def test_populations_differ_in_documented_direction():
    h, i = nominal_subjects("healthy"), nominal_subjects("impaired")
    hs = sample_subjects(np.random.default_rng(1), 4000, "healthy")
    is_ = sample_subjects(np.random.default_rng(1), 4000, "impaired")
    for name in HIGHER:
        assert getattr(i, name)[0] > getattr(h, name)[0], name
        assert getattr(is_, name).mean() > getattr(hs, name).mean(), name
    for name in LOWER:
        assert getattr(i, name)[0] < getattr(h, name)[0], name
        assert getattr(is_, name).mean() < getattr(hs, name).mean(), name
    assert i.hand_inertia[0] == h.hand_inertia[0]


def test_ranges_match_design():
    # the healthy population's ranges of models/README.md: the body's as in the table; the
    # timing the calibration's (paper-2021), the table's timing column the first-reading one
    p = load_population("healthy").parameters
    assert p == load_population("paper-2021").parameters
    first = load_population(HEALTHY_FIRST_READING).parameters
    assert (p["hand_inertia"].lo, p["hand_inertia"].hi) == (2e-3, 5e-3)
    assert (p["wrist_stiffness"].lo, p["wrist_stiffness"].hi) == (0.5, 3.0)
    assert (p["wrist_damping"].lo, p["wrist_damping"].hi) == (0.01, 0.1)
    assert (p["grip_stiffness"].lo, p["grip_stiffness"].hi) == (10.0, 100.0)
    assert (first["reaction_time"].lo, first["reaction_time"].hi) == (0.15, 0.3)
    assert (first["movement_duration"].lo, first["movement_duration"].hi) == (0.3, 0.8)
    for name in ("hand_inertia", "wrist_stiffness", "wrist_damping", "grip_stiffness"):
        assert p[name] == first[name], name
    assert load_population("impaired").parameters["cocontraction_stiffness"].hi == 20.0


def test_subjects_validation():
    good = nominal_subjects(n=2).to_dict()
    with pytest.raises(PopulationError, match="entries"):
        Subjects(**{**good, "hand_inertia": np.ones(3) * 3e-3})
    with pytest.raises(PopulationError, match="hand_inertia"):
        Subjects(**{**good, "hand_inertia": np.array([3e-3, -1.0])})
    s = Subjects(**good)
    with pytest.raises(ValueError):
        s.hand_inertia[0] = 1.0  # read-only
    assert len(s.take(1)) == 1 and len(s.take([0, 1])) == 2


def test_bad_population_files(tmp_path):
    text = (tmp_path / "p.toml")
    text.write_text('name = "x"\n[parameters.hand_inertia]\ndistribution = "gamma"\n')
    with pytest.raises(PopulationError, match="missing parameters"):
        load_population(text)
    healthy = HEALTHY_FIRST_READING.read_text()      # the formatting the edits below match
    text.write_text(healthy.replace('distribution = "uniform"\nbounds = [0.10, 0.20]',
                                    'distribution = "gamma"\nbounds = [0.10, 0.20]'))
    with pytest.raises(PopulationError, match=r"visual_delay.*allowed: lognormal"):
        load_population(text)
    text.write_text(healthy.replace("bounds = [2.0e-3, 5.0e-3]", "bounds = [2.0e-3, 5.0]"))
    with pytest.raises(PopulationError, match="admissible range"):
        load_population(text)
    text.write_text("not toml [")
    with pytest.raises(PopulationError, match="not valid TOML"):
        load_population(text)


def test_table_text():
    table = subjects_table(sample_subjects(np.random.default_rng(1), 10, "healthy"))
    lines = table.splitlines()
    assert len(lines) == 2 + 10            # names, units, one row per subject
    assert "[Nm/rad]" in lines[1]
    assert subjects_table(nominal_subjects()).count("\n") == 2
    with pytest.raises(PopulationError, match="known populations"):
        load_population("nobody")


def test_reachable_angle():
    s = nominal_subjects("healthy")
    assert s.reachable_angle()[0] == pytest.approx(s.max_torque[0] / s.wrist_stiffness[0])
    assert s.reachable_angle()[0] > load_config().task.target_flexion


def test_a_population_cannot_set_the_expected_stiffness(tmp_path):
    """``expected_stiffness`` is set by a session's adaptation, not drawn for a population."""
    text = (POPULATIONS_DIR / "healthy.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[parameters.expected_stiffness]\ndistribution = "constant"\n'
                   "value = 0.5\n")
    with pytest.raises(PopulationError, match="expected_stiffness is not a trait"):
        load_population(bad)
