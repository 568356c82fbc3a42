"""The Henze-Zirkler test against published values, a loop transcription of the paper, and its size."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from taskpose_mjx.evaluation import normality

# Fisher's iris data, the first 50 rows (setosa), columns Sepal.Length and Sepal.Width, as in R's
# `iris[1:50, 1:2]`.
SETOSA_SEPAL_LENGTH = [
    5.1, 4.9, 4.7, 4.6, 5.0, 5.4, 4.6, 5.0, 4.4, 4.9, 5.4, 4.8, 4.8, 4.3, 5.8, 5.7, 5.4, 5.1, 5.7,
    5.1, 5.4, 5.1, 4.6, 5.1, 4.8, 5.0, 5.0, 5.2, 5.2, 4.7, 4.8, 5.4, 5.2, 5.5, 4.9, 5.0, 5.5, 4.9,
    4.4, 5.1, 5.0, 4.5, 4.4, 5.0, 5.1, 4.8, 5.1, 4.6, 5.3, 5.0,
]  # fmt: skip
SETOSA_SEPAL_WIDTH = [
    3.5, 3.0, 3.2, 3.1, 3.6, 3.9, 3.4, 3.4, 2.9, 3.1, 3.7, 3.4, 3.0, 3.0, 4.0, 4.4, 3.9, 3.5, 3.8,
    3.8, 3.4, 3.7, 3.6, 3.3, 3.4, 3.0, 3.4, 3.5, 3.4, 3.2, 3.1, 3.4, 4.1, 4.2, 3.1, 3.2, 3.5, 3.6,
    3.0, 3.4, 3.5, 2.3, 3.2, 3.5, 3.8, 3.0, 3.8, 3.2, 3.7, 3.3,
]  # fmt: skip


def loop_reference(x: np.ndarray) -> tuple[float, float]:
    """The statistic and p-value transcribed term by term from Henze and Zirkler (1990), with loops."""
    n, p = x.shape
    mean = x.sum(axis=0) / n
    s = sum(np.outer(r - mean, r - mean) for r in x) / n
    s_inv = np.linalg.inv(s)
    beta = (1 / math.sqrt(2)) * ((n * (2 * p + 1)) / 4) ** (1 / (p + 4))
    first = 0.0
    for j in range(n):
        for k in range(n):
            d = x[j] - x[k]
            first += math.exp(-(beta**2) / 2 * (d @ s_inv @ d))
    second = 0.0
    for j in range(n):
        d = x[j] - mean
        second += math.exp(-(beta**2) / (2 * (1 + beta**2)) * (d @ s_inv @ d))
    hz = first / n - 2 * (1 + beta**2) ** (-p / 2) * second + n * (1 + 2 * beta**2) ** (-p / 2)
    a = 1 + 2 * beta**2
    mu = 1 - a ** (-p / 2) * (1 + p * beta**2 / a + p * (p + 2) * beta**4 / (2 * a**2))
    w = (1 + beta**2) * (1 + 3 * beta**2)
    si2 = (
        2 * (1 + 4 * beta**2) ** (-p / 2)
        + 2 * a ** (-p) * (1 + 2 * p * beta**4 / a**2 + 3 * p * (p + 2) * beta**8 / (4 * a**4))
        - 4 * w ** (-p / 2) * (1 + 3 * p * beta**4 / (2 * w) + p * (p + 2) * beta**8 / (2 * w**2))
    )
    pmu = math.log(math.sqrt(mu**4 / (si2 + mu**2)))
    psi = math.sqrt(math.log((si2 + mu**2) / mu**2))
    return hz, 1 - stats.norm.cdf((math.log(hz) - pmu) / psi)


def test_published_value_of_r_mvn_on_iris_setosa():
    # MVN (R) tutorial, "Multivariate Normality Tests": mvn(iris[1:50, 1:2], mvn_test = "hz")
    # prints Statistic 0.286, p.value 0.915.
    x = np.stack([SETOSA_SEPAL_LENGTH, SETOSA_SEPAL_WIDTH], axis=1)
    result = normality.henze_zirkler(x)
    assert round(result.statistic, 3) == 0.286
    assert round(result.p_value, 3) == 0.915
    assert result.normal


@pytest.mark.parametrize("n, p, seed", [(30, 2, 0), (60, 6, 1), (45, 3, 2), (80, 6, 3)])
def test_vectorised_matches_loop_transcription(n, p, seed):
    rng = np.random.default_rng(seed)
    # Columns at different scales (metres against radians) and correlated.
    x = rng.standard_t(5, size=(n, p)) @ rng.normal(size=(p, p)) * np.logspace(-3, 0, p)
    hz, p_value = loop_reference(x)
    result = normality.henze_zirkler(x)
    np.testing.assert_allclose(result.statistic, hz, rtol=1e-9)
    np.testing.assert_allclose(result.p_value, p_value, rtol=1e-7, atol=1e-12)


def test_pingouin_on_its_documented_dataset():
    pg = pytest.importorskip("pingouin")
    data = pg.read_dataset("multivariate")[["Fever", "Pressure", "Aches"]].to_numpy()
    result = normality.henze_zirkler(data)
    # pingouin.multivariate_normality's docstring: hz=0.540086101851555, pval=0.7173686509622386.
    np.testing.assert_allclose(result.statistic, 0.540086101851555, rtol=1e-9)
    np.testing.assert_allclose(result.p_value, 0.7173686509622386, rtol=1e-7)
    rng = np.random.default_rng(7)
    x = rng.gamma(2.0, size=(120, 6))
    ref = pg.multivariate_normality(x)
    np.testing.assert_allclose(normality.henze_zirkler(x).statistic, ref.hz, rtol=1e-9)
    np.testing.assert_allclose(normality.henze_zirkler(x).p_value, ref.pval, rtol=1e-7)


def test_gaussian_samples_accepted_at_the_expected_rate():
    rng = np.random.default_rng(0)
    trials = 400
    cov = np.diag([0.01, 0.01, 0.005, 0.05, 0.05, 0.3]) ** 2
    rejected = 0
    for _ in range(trials):
        x = rng.multivariate_normal(np.zeros(6), cov, size=200)
        rejected += not normality.henze_zirkler(x, alpha=0.05).normal
    # The lognormal approximation holds the level closely at n = 200: a binomial(400, 0.05) count
    # lies in [9, 32] with probability > 0.999.
    assert 9 <= rejected <= 32, rejected


def test_bimodal_mixture_rejected():
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = rng.normal(size=(500, 6))
        x[:250, 5] += 6.0  # two equal modes six standard deviations apart along rz
        assert normality.henze_zirkler(x).p_value < 1e-3
    # An unequal mixture: a flipped mode of a fifth of the mass (a 180-degree ambiguity).
    x = rng.normal(size=(500, 6)) * 0.1
    x[:100, 5] += math.pi
    assert normality.henze_zirkler(x).p_value < 1e-6


def test_affine_invariance():
    rng = np.random.default_rng(3)
    x = rng.gamma(3.0, size=(100, 6))
    a = rng.normal(size=(6, 6))
    base = normality.henze_zirkler(x)
    moved = normality.henze_zirkler(x @ a + rng.normal(size=6) * 100)
    np.testing.assert_allclose(moved.statistic, base.statistic, rtol=1e-8)


def test_singular_covariance_rejects():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(100, 6))
    x[:, 2] = 0.0  # no spread in tz
    result = normality.henze_zirkler(x)
    assert result.statistic == 400.0 and not result.normal
    x[:, 2] = x[:, 0] + x[:, 1]  # spread, but on a 5-D subspace
    assert normality.henze_zirkler(x).statistic == 400.0


def test_a_covariance_that_fails_cholesky_at_full_rank_rejects():
    """500 Euler errors of a tracker posterior's raw rotation-grid points (GU[euler,500] on a
    cracker box trial): the standardised covariance has full numerical rank, yet is not positive
    definite to Cholesky; the sample is degenerate, so singular, not an exception."""
    x = np.load(Path(__file__).parent / "data" / "hz_cholesky_fails.npy")
    z = (x - x.mean(axis=0)) / x.std(axis=0)
    cov = z.T @ z / len(x)
    assert np.linalg.matrix_rank(cov) == 6
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(cov)
    result = normality.henze_zirkler(x)
    assert result.statistic == 4.0 * len(x) and not result.normal


def test_null_moments_match_monte_carlo():
    # Mean and variance of HZ under the null against a simulation (the formula, not the p-value).
    rng = np.random.default_rng(5)
    values = [normality.henze_zirkler(rng.normal(size=(50, 3))).statistic for _ in range(800)]
    mean, var = normality.null_moments(50, 3)
    assert abs(np.mean(values) - mean) < 0.05 * mean
    assert abs(np.var(values) - var) < 0.25 * var


def test_weighted_samples_drawn_by_weight():
    rng = np.random.default_rng(6)
    x = rng.normal(size=(1000, 6))
    x[500:, 5] += 6.0
    assert not normality.weighted_henze_zirkler(x, None, n=500, seed=0).normal
    # All weight on the first mode: the weighted distribution is one Gaussian.
    w = np.r_[np.ones(500), np.zeros(500)]
    first = normality.weighted_henze_zirkler(x, w, n=400, seed=0)
    assert first.normal
    assert first == normality.weighted_henze_zirkler(x, w * 3.0, n=400, seed=0)
    # Distinct samples: the draw from the 500 positive-weight rows equals the test of a subset.
    subset = rng.choice(500, 400, replace=False)
    assert normality.henze_zirkler(x[subset]).normal


def test_gaussian_particles_with_uneven_weights_accepted():
    rng = np.random.default_rng(9)
    rejected = 0
    for seed in range(100):
        x = rng.normal(size=(1000, 6))
        w = np.exp(rng.normal(size=1000) * 0.3)  # likelihood-like jitter, independent of x
        rejected += not normality.weighted_henze_zirkler(x, w, n=500, seed=seed).normal
    assert rejected <= 12, rejected  # level 0.05: binomial(100, 0.05) > 12 has p < 0.001


def test_uniform_weights_of_few_samples_use_them_all():
    rng = np.random.default_rng(10)
    x = rng.normal(size=(150, 6))
    assert normality.weighted_henze_zirkler(x, None, n=500) == normality.henze_zirkler(x)


def test_degenerate_weights_reject():
    rng = np.random.default_rng(8)
    x = rng.normal(size=(500, 6))
    w = np.zeros(500)
    w[:3] = 1.0  # three particles carry all the weight
    assert not normality.weighted_henze_zirkler(x, w, n=200, seed=0).normal
    assert normality.weighted_henze_zirkler(x, w, n=200, seed=0).statistic == 800.0


def test_bad_inputs():
    with pytest.raises(ValueError, match="n > p"):
        normality.henze_zirkler(np.zeros((5, 6)))
    with pytest.raises(ValueError, match="alpha"):
        normality.henze_zirkler(np.random.default_rng(0).normal(size=(20, 2)), alpha=1.5)
    with pytest.raises(ValueError, match="weights"):
        normality.weighted_henze_zirkler(np.zeros((10, 2)), -np.ones(10))
