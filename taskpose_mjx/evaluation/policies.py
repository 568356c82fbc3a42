"""Execute-or-wait policies: given a pose estimate and its distribution, grasp now or look again.

Each policy is a frozen dataclass with a threshold and `decide(estimate, samples, weights, context)
-> bool`; `score` gives the number compared with the threshold, so that an experiment can record it.
`context` carries what a policy may read besides the distribution:

- **BE**, blind execution: always executes.
- **VC**, visual confidence: executes when the estimator's confidence (here the visible fraction of
  the object in the view) is at least the threshold.
- **GU**, Gaussian uncertainty: executes when the 6-D error parameters of the samples with respect to
  the estimate (`error_space.sample_errors`) pass the Henze-Zirkler test of multivariate normality,
  i.e. its p-value is at least the level `alpha`.
- **Ours**: executes when the task success probability `success_probability` against the acceptance
  map is at least the threshold (0.6 in the seed paper).
"""

import dataclasses
from collections.abc import Sequence
from typing import Protocol

import jax
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.success_probability import success_probability
from taskpose_mjx.evaluation import normality


@dataclasses.dataclass(frozen=True)
class Context:
    """What a policy may know besides the pose distribution.

    Attributes:
      visible_fraction: the estimator's confidence, the fraction of the object visible in the view.
      acceptance: the acceptance map `1_acc` (bool or float array of `grid.shape`), for Ours.
      grid: the grid of the acceptance map, for Ours.
      seed: seed of any random draw a policy makes (GU's draw of samples by weight).
    """

    visible_fraction: float = 1.0
    acceptance: jax.Array | None = None
    grid: ErrorGrid | None = None
    seed: int = 0


class Policy(Protocol):
    """What the experiment needs of a policy."""

    name: str
    threshold: float

    def score(
        self, estimate: ArrayLike, samples: ArrayLike, weights: ArrayLike | None, context: Context
    ) -> float: ...

    def decide(
        self, estimate: ArrayLike, samples: ArrayLike, weights: ArrayLike | None, context: Context
    ) -> bool: ...


class _Thresholded:
    """`decide` as `score >= threshold`."""

    threshold: float

    def decide(
        self, estimate: ArrayLike, samples: ArrayLike, weights: ArrayLike | None, context: Context
    ) -> bool:
        """Whether to execute now.

        Args:
          estimate: (4, 4) pose estimate.
          samples: (N, 4, 4) samples of the pose distribution.
          weights: (N,) non-negative weights, or None for uniform.
          context: what else the policy may read.

        Returns:
          True to execute the task now, False to move to the next viewpoint.
        """
        return bool(self.score(estimate, samples, weights, context) >= self.threshold)


@dataclasses.dataclass(frozen=True)
class BlindExecution(_Thresholded):
    """BE: executes on the first estimate, whatever its distribution (score 1, threshold 0)."""

    name: str = "BE"
    threshold: float = 0.0

    def score(self, estimate, samples, weights, context) -> float:
        """Always 1."""
        return 1.0


@dataclasses.dataclass(frozen=True)
class VisualConfidence(_Thresholded):
    """VC: executes when the visible fraction of the object is at least `threshold`."""

    name: str = "VC"
    threshold: float = 0.7

    def score(self, estimate, samples, weights, context) -> float:
        """The context's visible fraction."""
        return float(context.visible_fraction)


@dataclasses.dataclass(frozen=True)
class GaussianUncertainty(_Thresholded):
    """GU: executes when the error parameters pass Henze-Zirkler at level `threshold`.

    Attributes:
      threshold: the test's level `alpha`; the score is the p-value.
      n: samples drawn by weight for the test (`normality.weighted_henze_zirkler`).
    """

    name: str = "GU"
    threshold: float = 0.05
    n: int = 500

    def score(self, estimate, samples, weights, context) -> float:
        """The Henze-Zirkler p-value of the samples' error parameters."""
        errors = np.asarray(sample_errors(estimate, samples), np.float64)
        w = None if weights is None else np.asarray(weights, np.float64)
        return normality.weighted_henze_zirkler(errors, w, n=self.n, seed=context.seed).p_value


@dataclasses.dataclass(frozen=True)
class SuccessProbability(_Thresholded):
    """Ours: executes when the task success probability is at least `threshold`.

    Attributes:
      threshold: 0.6, the seed paper's.
      p_thres: cells of the estimated error space at or below this probability are dropped.
    """

    name: str = "Ours"
    threshold: float = 0.6
    p_thres: float = 0.0

    def score(self, estimate, samples, weights, context) -> float:
        """`success_probability` against the context's acceptance map.

        Raises:
          ValueError: when the context has no acceptance map or grid.
        """
        if context.acceptance is None or context.grid is None:
            raise ValueError("the Ours policy needs context.acceptance and context.grid")
        return float(
            success_probability(
                context.acceptance, context.grid, estimate, samples, weights, self.p_thres
            )
        )


POLICIES = {
    "BE": BlindExecution,
    "VC": VisualConfidence,
    "GU": GaussianUncertainty,
    "Ours": SuccessProbability,
}
# The order of the seed paper's tables.
METHODS = ("Ours", "GU", "VC", "BE")


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
    """Thresholds of the four policies.

    Attributes:
      vc_threshold: VC executes when the visible fraction is at least this.
      gu_alpha: GU executes when the Henze-Zirkler p-value is at least this.
      gu_samples: samples GU draws by weight for the test.
      ours_threshold: Ours executes when the success probability is at least this.
      ours_p_thres: Ours drops error cells at or below this probability.
      count_unstable: whether Ours's acceptance map counts unstable successes as accepted.
    """

    vc_threshold: float = 0.7
    gu_alpha: float = 0.05
    gu_samples: int = 500
    ours_threshold: float = 0.6
    ours_p_thres: float = 0.0
    count_unstable: bool = True

    def build(self) -> dict[str, Policy]:
        """The four policies, keyed by method name, in the order of `METHODS`."""
        return {
            "Ours": SuccessProbability(threshold=self.ours_threshold, p_thres=self.ours_p_thres),
            "GU": GaussianUncertainty(threshold=self.gu_alpha, n=self.gu_samples),
            "VC": VisualConfidence(threshold=self.vc_threshold),
            "BE": BlindExecution(),
        }


def first_execution(scores: Sequence[float], threshold: float) -> int:
    """The 1-based view at which a policy with these per-view scores executes; 0 if it never does."""
    for v, s in enumerate(scores):
        if s >= threshold:
            return v + 1
    return 0
