"""waypoint_rl.stats against values computed independently: published Wilson intervals,
scipy's and statsmodels' own interval functions, hand-computed cases; and the edge cases
(no values, one value, ``None`` values) the report and ``waypoint-rl eval`` rely on."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps

from waypoint_rl.stats import (
    mean_interval,
    mean_of,
    mean_se,
    standard_error,
    t_interval,
    wilson_interval,
)

#: Newcombe (1998), "Two-sided confidence intervals for the single proportion", Table I,
#: method 3 (Wilson score interval without continuity correction), and textbook n = 10 cases.
PUBLISHED_WILSON = [
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
    (5, 10, 0.2366, 0.7634),
    (10, 10, 0.7225, 1.0),
]


@pytest.mark.parametrize("k, n, lo, hi", PUBLISHED_WILSON)
def test_wilson_interval_matches_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


def test_wilson_interval_matches_statsmodels():
    proportion = pytest.importorskip("statsmodels.stats.proportion")
    for n in (1, 2, 7, 50, 100):
        for k in range(n + 1):
            expected = proportion.proportion_confint(k, n, alpha=0.05, method="wilson")
            assert wilson_interval(k, n) == pytest.approx(expected, abs=1e-7), (k, n)


def test_wilson_interval_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no episodes: nothing known
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and 0.0 < hi < 1.0  # clipped at 0, not a negative bound
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0, abs=1e-12) and hi <= 1.0 and 0.0 < lo < 1.0
    # A wider z gives a wider interval around the same centre.
    narrow, wide = wilson_interval(3, 10, z=1.0), wilson_interval(3, 10, z=3.0)
    assert wide[0] < narrow[0] and wide[1] > narrow[1]


def test_t_interval_hand_computed():
    # mean 2, sample sd 1, se 1/sqrt(3); t(0.975, 2 df) = 4.3027 (tables).
    m, lo, hi = t_interval([1.0, 2.0, 3.0])
    half = 4.302652729749462 / math.sqrt(3)
    assert m == 2.0
    assert (lo, hi) == pytest.approx((2.0 - half, 2.0 + half), rel=1e-12)
    assert hi - m == pytest.approx(4.3027 / math.sqrt(3), abs=1e-4)


@pytest.mark.parametrize("level", [0.5, 0.9, 0.95, 0.99])
@pytest.mark.parametrize("n", [2, 3, 5, 30])
def test_t_interval_matches_scipy(n, level):
    x = np.random.default_rng([n, int(level * 100)]).normal(10.0, 3.0, n)
    expected = sps.t.interval(level, n - 1, loc=x.mean(), scale=sps.sem(x))
    m, lo, hi = t_interval(list(x), level)
    assert m == pytest.approx(x.mean(), rel=1e-14)
    assert (lo, hi) == pytest.approx(expected, rel=1e-12)


def test_t_interval_edges():
    assert all(math.isnan(v) for v in t_interval([]))
    assert all(math.isnan(v) for v in t_interval([None, None]))
    m, lo, hi = t_interval([0.25])
    assert m == 0.25 and math.isnan(lo) and math.isnan(hi)
    assert t_interval([0.5, 0.5, 0.5]) == (0.5, 0.5, 0.5)  # no spread: zero width
    # None values are left out: the same as without them.
    assert t_interval([0.2, None, 0.4, 0.9, None]) == t_interval([0.2, 0.4, 0.9])
    m, lo, hi = t_interval([0.2, None])
    assert m == 0.2 and math.isnan(lo)


def test_mean_interval_is_the_t_interval_with_point_bounds_below_two_values():
    x = [12.5, 3.0, 7.25, 9.0]
    assert mean_interval(x) == t_interval(x)
    expected = sps.t.interval(0.95, 3, loc=np.mean(x), scale=sps.sem(x))
    assert mean_interval(x)[1:] == pytest.approx(expected, rel=1e-12)
    assert mean_interval([4.0]) == (4.0, 4.0, 4.0)
    assert mean_interval(np.array([4.0])) == (4.0, 4.0, 4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy: mean of an empty slice
        assert all(math.isnan(v) for v in mean_interval([]))


def test_mean_of_leaves_out_none():
    assert mean_of([1.0, None, 2.0, 6.0]) == 3.0
    assert mean_of(v for v in (None, 4)) == 4.0  # any iterable; ints become floats
    assert math.isnan(mean_of([]))
    assert math.isnan(mean_of([None, None]))


def test_standard_error_hand_computed_and_against_scipy():
    # [1, 2, 3, 4]: sample variance 5/3, se = sqrt(5/3) / 2.
    assert float(standard_error(np.array([1.0, 2.0, 3.0, 4.0]))) == pytest.approx(
        math.sqrt(5 / 3) / 2, rel=1e-14
    )
    rows = np.random.default_rng(7).random((5, 4))
    np.testing.assert_allclose(standard_error(rows, axis=0), sps.sem(rows, axis=0), rtol=1e-13)
    np.testing.assert_allclose(standard_error(rows, axis=1), sps.sem(rows, axis=1), rtol=1e-13)
    assert float(standard_error(rows)) == pytest.approx(sps.sem(rows.ravel()), rel=1e-13)


def test_mean_se_columns_and_single_row():
    mean, se = mean_se(np.array([[0.0, 1.0, 0.2], [1.0, 1.0, 0.6]]))
    np.testing.assert_allclose(mean, [0.5, 1.0, 0.4])
    np.testing.assert_allclose(se, [0.5, 0.0, 0.2])  # sd / sqrt(2) of each column
    mean, se = mean_se(np.array([[0.3, 0.9]]))
    np.testing.assert_array_equal(mean, [0.3, 0.9])
    np.testing.assert_array_equal(se, [0.0, 0.0])  # one seed: no band, not NaN


def test_callers_use_the_one_implementation():
    from waypoint_rl import cli, stats
    from waypoint_rl.bench import aggregate

    assert cli.wilson_interval is stats.wilson_interval
    assert cli.mean_interval is stats.mean_interval
    assert aggregate.t_interval is stats.t_interval
