"""Eq. (V1): between- and within-subject sds by one-way random-effects variance components.

Checked against a case worked by hand and against synthetic subjects of known sds, where the
sd of the subject means (what the calibration used before) is far from the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wristsim.riglogs.spread import variance_components


def test_a_balanced_case_by_hand():
    # subjects A (0, 2) and B (4, 6): means 1 and 5, grand mean 3;
    # MSW = (1 + 1 + 1 + 1) / (4 - 2) = 2; MSB = 2 (4 + 4) / 1 = 16; n_0 = (4 - 8/4) / 1 = 2;
    # between^2 = (16 - 2) / 2 = 7
    v = variance_components([0.0, 2.0, 4.0, 6.0], ["A", "A", "B", "B"])
    assert v.between == pytest.approx(math.sqrt(7.0), rel=1e-12)
    assert v.within == pytest.approx(math.sqrt(2.0), rel=1e-12)
    assert v.sd_of_means == pytest.approx(math.sqrt(8.0), rel=1e-12)
    assert (v.subjects, v.movements_per_subject) == (2, 2.0)


def test_an_unbalanced_case_by_hand():
    # A (1, 2, 3), B (7): N = 4, a = 2; means 2 and 7, grand mean 13/4;
    # MSW = 2 / 2 = 1; MSB = 3 (2 - 3.25)^2 + 1 (7 - 3.25)^2 = 18.75; n_0 = (4 - 10/4) = 1.5
    v = variance_components([1.0, 2.0, 3.0, 7.0], ["A", "A", "A", "B"])
    assert v.between == pytest.approx(math.sqrt((18.75 - 1.0) / 1.5), rel=1e-12)
    assert v.within == pytest.approx(1.0, rel=1e-12)


def test_known_spreads_are_recovered_where_the_means_overstate_them():
    """400 subjects of 2 to 10 movements, sd between 0.3 and within 0.8 (the logged benchmark's
    T_total scale). The estimate of between^2 has a sampling sd of about
    sqrt(2 / (a - 1)) (sigma_b^2 + sigma_w^2 / n) (balanced approximation at the mean n of 6):
    0.014; within^2's is sigma_w^2 sqrt(2 / (N - a)): 0.020. Four of them each."""
    rng = np.random.default_rng(11)
    sb, sw, a = 0.3, 0.8, 400
    n = rng.integers(2, 11, a)
    who = np.repeat(np.arange(a), n)
    x = 5.0 + rng.normal(0.0, sb, a)[who] + rng.normal(0.0, sw, who.size)
    v = variance_components(x, who)
    tol_b = 4 * math.sqrt(2 / (a - 1)) * (sb**2 + sw**2 / n.mean())
    tol_w = 4 * sw**2 * math.sqrt(2 / (who.size - a))
    assert v.between**2 == pytest.approx(sb**2, abs=tol_b)
    assert v.within**2 == pytest.approx(sw**2, abs=tol_w)
    # the means' sd carries sigma_w / sqrt(n): about 0.44, outside the tolerance
    assert abs(v.sd_of_means**2 - sb**2) > tol_b


def test_subjects_that_do_not_differ_mostly_get_no_spread():
    """Three subjects of ten movements who are the same subject (the logged benchmark's shape):
    the means' sd is sigma_w / sqrt(10) on average (0.25 s at 0.8 s), while eq. (V1) gives 0
    whenever MSB <= MSW, and MSB / MSW is F(2, 27) distributed: in a share F_cdf(1; 2, 27) of
    the draws. Over 2000 draws, within 4 binomial standard errors."""
    from scipy.stats import f as f_dist

    rng = np.random.default_rng(12)
    who = np.repeat(np.arange(3), 10)
    zero, means_var = 0, []
    for _ in range(2000):
        v = variance_components(rng.normal(0.0, 0.8, who.size), who)
        zero += v.between == 0.0
        means_var.append(v.sd_of_means**2)
    p = f_dist.cdf(1.0, 2, 27)
    assert zero / 2000 == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / 2000))
    # the sd of the means (a variance with 2 degrees of freedom: relative sd 1)
    assert np.mean(means_var) == pytest.approx(0.8**2 / 10, rel=4 / math.sqrt(2000))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=">= 2 subjects"):
        variance_components([1.0, 2.0], ["A", "A"])
    with pytest.raises(ValueError, match=">= 2 movements"):
        variance_components([1.0, 2.0], ["A", "B"])
    with pytest.raises(ValueError, match="same length"):
        variance_components([1.0, 2.0, 3.0], ["A", "B"])
