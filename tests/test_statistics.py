"""Intervals and paired tests against closed forms and direct enumeration."""

import math

import numpy as np
import pytest
from scipy import stats

from taskpose_mjx.evaluation import statistics


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (50, 100), (97, 100), (500, 500)])
def test_wilson_interval_matches_its_formula(k, n):
    z = stats.norm.ppf(0.975)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low, high = statistics.proportion_interval(k, n)
    assert low == pytest.approx(max(0.0, centre - half), abs=1e-9)
    assert high == pytest.approx(min(1.0, centre + half), abs=1e-9)


def test_wilson_interval_refuses_bad_counts_and_is_nan_without_trials():
    with pytest.raises(ValueError, match="0 <= k <= n"):
        statistics.proportion_interval(5, 3)
    assert all(math.isnan(x) for x in statistics.proportion_interval(0, 0))


def _exact_mcnemar(b: int, c: int) -> float:
    n = b + c
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2**n
    return min(1.0, 2 * tail)


@pytest.mark.parametrize("seed", range(6))
def test_mcnemar_matches_direct_enumeration(seed):
    rng = np.random.default_rng(seed)
    a = rng.random(80) < 0.7
    b = np.where(rng.random(80) < 0.8, a, rng.random(80) < 0.4)
    a_only, b_only, p = statistics.mcnemar_exact(a, b)
    assert a_only == int((a & ~b).sum()) and b_only == int((~a & b).sum())
    assert p == pytest.approx(_exact_mcnemar(a_only, b_only), rel=1e-9)


def test_mcnemar_cross_checks_statsmodels():
    contingency = pytest.importorskip("statsmodels.stats.contingency_tables")
    rng = np.random.default_rng(9)
    a, b = rng.random(60) < 0.6, rng.random(60) < 0.45
    _, _, p = statistics.mcnemar_exact(a, b)
    table = [[(a & b).sum(), (a & ~b).sum()], [(~a & b).sum(), (~a & ~b).sum()]]
    assert p == pytest.approx(contingency.mcnemar(table, exact=True).pvalue, rel=1e-9)


def test_mcnemar_without_discordant_trials_is_one():
    a = np.array([True, False, True])
    assert statistics.mcnemar_exact(a, a) == (0, 0, 1.0)


def test_paired_bootstrap_covers_the_difference_and_is_tight_for_identical_methods():
    rng = np.random.default_rng(3)
    base = rng.random(400) < 0.6
    better = base | (rng.random(400) < 0.2)  # strictly more successes, on the same trials
    diff, low, high = statistics.paired_bootstrap(better, base, seed=1)
    assert diff == pytest.approx((better.sum() - base.sum()) / 400)
    assert 0 < low < diff < high
    # The paired interval is narrower than an unpaired one of the same counts would be.
    se_unpaired = math.sqrt(2 * 0.6 * 0.4 / 400)
    assert high - low < 2 * 1.96 * se_unpaired
    assert statistics.paired_bootstrap(base, base) == (0.0, 0.0, 0.0)


def test_compare_reports_both_tests_on_the_same_trials():
    a = np.array([1, 1, 1, 1, 0, 1, 1, 0, 1, 1], bool)
    b = np.array([1, 0, 0, 1, 0, 0, 1, 0, 0, 1], bool)
    c = statistics.compare("Ours", "BE", "success", a, b)
    assert (c.trials, c.method_only, c.baseline_only) == (10, 4, 0)
    assert c.p_value == pytest.approx(_exact_mcnemar(4, 0))
    assert c.difference == pytest.approx(0.4) and c.ci_low > 0
