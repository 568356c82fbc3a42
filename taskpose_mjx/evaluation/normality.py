"""The Henze-Zirkler test of multivariate normality, from its definition (Henze and Zirkler, 1990).

For `n` observations `x_j` in `p` dimensions with mean `x̄` and the population covariance `S`
(normalised by `n`), let `D_jk = (x_j - x_k)ᵀ S⁻¹ (x_j - x_k)` and `D_j = (x_j - x̄)ᵀ S⁻¹ (x_j - x̄)`.
With the smoothing parameter `β = ((2p + 1) n / 4)^(1 / (p + 4)) / √2` the statistic is

    HZ = 1/n Σ_jk exp(-β²/2 D_jk) - 2 (1 + β²)^(-p/2) Σ_j exp(-β² / (2 (1 + β²)) D_j)
         + n (1 + 2β²)^(-p/2).

Under normality `HZ` is approximately lognormal with the mean `μ` and variance `σ²` of
`null_moments`; the p-value is its upper tail. A singular covariance (a column with no spread,
or samples on a lower-dimensional set) gives `HZ = 4n`, as in R's MVN, and a p-value near 0.

Pose distributions come as weighted samples; the test is defined for unweighted observations, so
`weighted_henze_zirkler` first draws a fixed number of distinct samples by weight (seeded).
"""

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats


@dataclasses.dataclass(frozen=True)
class HZResult:
    """The outcome of one Henze-Zirkler test.

    Attributes:
      statistic: the statistic `HZ`.
      p_value: its upper-tail probability under the lognormal null approximation.
      normal: whether normality is kept at the test's level (`p_value >= alpha`).
    """

    statistic: float
    p_value: float
    normal: bool


def smoothing_parameter(n: int, p: int) -> float:
    """The smoothing parameter `β` of Henze and Zirkler's optimal choice for `n` points in `p` dims."""
    return ((2 * p + 1) * n / 4) ** (1 / (p + 4)) / math.sqrt(2)


def null_moments(n: int, p: int) -> tuple[float, float]:
    """Mean and variance of `HZ` under multivariate normality (Henze and Zirkler, 1990, Thm. 2.1)."""
    b2 = smoothing_parameter(n, p) ** 2
    b4, b8 = b2**2, b2**4
    a = 1 + 2 * b2
    w = (1 + b2) * (1 + 3 * b2)
    mean = 1 - a ** (-p / 2) * (1 + p * b2 / a + p * (p + 2) * b4 / (2 * a**2))
    var = (
        2 * (1 + 4 * b2) ** (-p / 2)
        + 2 * a ** (-p) * (1 + 2 * p * b4 / a**2 + 3 * p * (p + 2) * b8 / (4 * a**4))
        - 4 * w ** (-p / 2) * (1 + 3 * p * b4 / (2 * w) + p * (p + 2) * b8 / (2 * w**2))
    )
    return mean, var


def henze_zirkler(x: ArrayLike, alpha: float = 0.05) -> HZResult:
    """The Henze-Zirkler test of the rows of `x`.

    Args:
      x: (n, p) observations, n > p.
      alpha: the test's level.

    Returns:
      The statistic, the p-value and the decision.

    Raises:
      ValueError: if `x` is not a finite 2-D array with more rows than columns, or `alpha` is not
        in (0, 1).
    """
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or x.shape[0] <= x.shape[1] or not np.all(np.isfinite(x)):
        raise ValueError(f"x must be a finite (n, p) array with n > p, got shape {x.shape}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    n, p = x.shape
    hz = _statistic(x)
    mean, var = null_moments(n, p)
    # The lognormal with this mean and variance: log-scale mean and standard deviation.
    log_mean = math.log(mean**2 / math.sqrt(var + mean**2))
    log_sd = math.sqrt(math.log1p(var / mean**2))
    p_value = float(stats.lognorm.sf(hz, log_sd, scale=math.exp(log_mean)))
    return HZResult(statistic=hz, p_value=p_value, normal=p_value >= alpha)


def weighted_henze_zirkler(
    x: ArrayLike, weights: ArrayLike | None, n: int = 500, seed: int = 0, alpha: float = 0.05
) -> HZResult:
    """The Henze-Zirkler test of a weighted sample set, on `n` samples drawn by weight.

    The draw is without replacement, each next sample picked with probability proportional to
    its weight among those left (numpy's `Generator.choice`, generator of `seed`). Drawing with
    replacement would repeat samples, and the statistic reads repeated points (zero distances)
    as strong evidence against normality even when the particles are Gaussian. When fewer than
    `n` samples have positive weight the draw is with replacement: the distribution then is a
    few points, and the test rejects it, as it should.

    Args:
      x: (N, p) weighted observations.
      weights: (N,) non-negative weights with a positive sum; uniform when None.
      n: samples to draw (all of them when N <= n and all weights are positive).
      seed: seed of the draw.
      alpha: the test's level.

    Returns:
      The test on the drawn samples.

    Raises:
      ValueError: on mismatched shapes, negative weights or a zero weight sum.
    """
    x = np.asarray(x, np.float64)
    if x.ndim != 2:
        raise ValueError(f"x must be (N, p), got shape {x.shape}")
    if weights is None:
        w = np.full(len(x), 1.0 / len(x))
    else:
        w = np.asarray(weights, np.float64)
        if w.shape != (len(x),) or not np.all(np.isfinite(w)) or w.min() < 0 or w.sum() <= 0:
            raise ValueError(
                f"weights must be ({len(x)},), finite, non-negative, with a positive sum"
            )
        w = w / w.sum()
    positive = int(np.count_nonzero(w))
    if positive == len(x) and len(x) <= n:
        return henze_zirkler(x, alpha)
    rng = np.random.default_rng(seed)
    rows = rng.choice(len(x), size=n, replace=positive < n, p=w)
    return henze_zirkler(x[rows], alpha)


def _statistic(x: np.ndarray) -> float:
    n, p = x.shape
    centred = x - x.mean(axis=0)
    # The test is affine invariant; scaling the columns first keeps the rank decision well posed
    # when columns differ by orders of magnitude (metres against radians).
    sd = centred.std(axis=0)
    if np.any(sd <= 1e-12 * max(1.0, float(np.abs(x).max()))):
        return 4.0 * n
    z = centred / sd
    cov = z.T @ z / n
    if np.linalg.matrix_rank(cov) < p:
        return 4.0 * n
    # Whitening by the Cholesky factor turns Mahalanobis distances into Euclidean ones. A
    # covariance of full numerical rank can still fail the factorisation (samples a rounding away
    # from a lower-dimensional set): singular too.
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        return 4.0 * n
    white = np.linalg.solve(chol, z.T).T
    d_j = np.sum(white**2, axis=1)
    d_jk = np.maximum(d_j[:, None] + d_j[None, :] - 2.0 * white @ white.T, 0.0)
    b2 = smoothing_parameter(n, p) ** 2
    return float(
        np.exp(-b2 / 2 * d_jk).sum() / n
        - 2 * (1 + b2) ** (-p / 2) * np.exp(-b2 / (2 * (1 + b2)) * d_j).sum()
        + n * (1 + 2 * b2) ** (-p / 2)
    )
