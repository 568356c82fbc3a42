"""Intervals and paired tests for the decision experiments' tables.

- `proportion_interval`: the Wilson score interval of a binomial proportion (scipy's
  `binomtest(...).proportion_ci`), for every count of a table: successes or failures of a method
  out of its trials.
- `mcnemar_exact`: the exact McNemar test of two methods on the same trials: under the null the
  discordant trials (one method succeeded where the other did not) split evenly, so the p-value is
  the two-sided binomial test of the split (scipy's `binomtest`), which is what McNemar's exact
  test is.
- `paired_bootstrap`: a percentile bootstrap interval of the mean paired difference (scipy's
  `bootstrap` with `paired=True`), resampling trials.
"""

import dataclasses

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats


def proportion_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson interval `(low, high)` of `k` successes in `n` trials; NaNs when `n` is 0.

    Raises:
      ValueError: when not `0 <= k <= n`.
    """
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return float("nan"), float("nan")
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mcnemar_exact(a: ArrayLike, b: ArrayLike) -> tuple[int, int, float]:
    """The exact McNemar test of paired binary outcomes.

    Args:
      a: (n,) bool, method A's outcome per trial (e.g. succeeded).
      b: (n,) bool, method B's on the same trials.

    Returns:
      `(a_only, b_only, p_value)`: trials where only A, only B had the outcome, and the two-sided
      exact p-value (1 when no trial is discordant).

    Raises:
      ValueError: when the arrays differ in shape.
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired outcomes must be two (n,) arrays, got {a.shape} and {b.shape}")
    a_only, b_only = int((a & ~b).sum()), int((b & ~a).sum())
    if a_only + b_only == 0:
        return a_only, b_only, 1.0
    return a_only, b_only, float(stats.binomtest(a_only, a_only + b_only, 0.5).pvalue)


def paired_bootstrap(
    a: ArrayLike,
    b: ArrayLike,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """The mean paired difference `mean(a - b)` and its percentile bootstrap interval.

    Args:
      a: (n,) numbers (e.g. 1 where method A succeeded).
      b: (n,) the paired numbers of method B.
      confidence: the interval's level.
      n_resamples: bootstrap resamples.
      seed: their seed.

    Returns:
      `(difference, low, high)`; the interval is the point itself when every pair agrees.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1 or len(a) < 2:
        raise ValueError(
            f"paired samples must be two (n,) arrays, n >= 2, got {a.shape}, {b.shape}"
        )
    diff = float(np.mean(a - b))
    if np.all(a - b == a[0] - b[0]):
        return diff, diff, diff
    res = stats.bootstrap(
        (a, b),
        lambda x, y, axis: np.mean(x - y, axis=axis),
        paired=True,
        vectorized=True,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return diff, float(res.confidence_interval.low), float(res.confidence_interval.high)


@dataclasses.dataclass(frozen=True)
class PairedComparison:
    """One method against another on the same trials, for one outcome (success or failure).

    Attributes:
      method, baseline: the two methods.
      outcome: `success` or `failure`.
      trials: paired trials.
      method_only: trials where only `method` had the outcome.
      baseline_only: trials where only `baseline` had it.
      p_value: exact McNemar.
      difference: `(method's count - baseline's) / trials`.
      ci_low, ci_high: its 95 % paired bootstrap interval.
    """

    method: str
    baseline: str
    outcome: str
    trials: int
    method_only: int
    baseline_only: int
    p_value: float
    difference: float
    ci_low: float
    ci_high: float


def compare(
    method: str, baseline: str, outcome: str, a: ArrayLike, b: ArrayLike, seed: int = 0
) -> PairedComparison:
    """McNemar and the paired bootstrap of one outcome of two methods on the same trials."""
    a_only, b_only, p = mcnemar_exact(a, b)
    diff, low, high = paired_bootstrap(np.asarray(a, float), np.asarray(b, float), seed=seed)
    return PairedComparison(
        method, baseline, outcome, len(np.asarray(a)), a_only, b_only, p, diff, low, high
    )
