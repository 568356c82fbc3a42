"""What each execute-or-wait policy reads from the tracker's output, as a score per view.

A policy executes at the first view whose score reaches its threshold (`first_execution`), so one
table of scores per (trial, view) serves every threshold: the threshold sweeps of the experiment's
success-failure curves cost no extra tracking.

- **BE** reads nothing: score 1.
- **VC** reads the tracker's confidence, its visibility ratio (`confidence.py`); never the true
  occlusion.
- **GU** reads the tracker's particles, reduced to a sample the Henze-Zirkler test can take
  (`GUReduction`): how many samples are drawn by probability, how the pose error with respect to
  the estimate is parametrised (`euler`: the project's (tx, ty, tz, rx, ry, rz); `logmap`: the
  translation and the rotation vector; `translation`: the translation alone), and whether each drawn
  hypothesis is spread within its grid cell first (`dequantize`). A rotation grid posterior drawn
  as is repeats grid points, and the test sees a lattice, not a density (p-values near 0 however
  Gaussian the belief); which reduction a user picks decides GU, so the experiment reports GU over
  several.
- **Ours** reads the tracker's distribution whole: the factored scorer
  `success_probability_rotation_set` of the rotation-set posterior against the object's acceptance
  map (`score_rotation_set`).
"""

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.rotation_set import success_probability_rotation_set
from taskpose_mjx.evaluation import normality
from taskpose_mjx.evaluation.perception.tracker import Posterior

PARAMETRISATIONS = ("euler", "logmap", "translation")


@dataclasses.dataclass(frozen=True)
class GUReduction:
    """How GU reduces the tracker's particles before the normality test.

    The default, 100 samples of the rotation log-map spread within their cells, is the reduction
    under which a unimodal tracker belief passes and a half-turn twin of 40 % does not
    (tests/test_decisions.py); more samples give the test the power to reject the block shape of a
    grid density itself.

    Attributes:
      samples: poses drawn from the posterior by probability (with replacement).
      parametrisation: `euler`, `logmap` or `translation` (module docstring).
      dequantize: spread each drawn rotation uniformly within its grid cell and its translation
        by the tracker's jitter before the test.
    """

    samples: int = 100
    parametrisation: str = "logmap"
    dequantize: bool = True

    def __post_init__(self):
        if self.parametrisation not in PARAMETRISATIONS:
            raise ValueError(
                f"GU parametrisation must be one of {PARAMETRISATIONS}, got {self.parametrisation!r}"
            )
        if self.samples < 10:
            raise ValueError(f"GU needs at least 10 samples, got {self.samples}")

    @property
    def name(self) -> str:
        """A label such as `GU[logmap,100,dq]`."""
        dq = ",dq" if self.dequantize else ""
        return f"GU[{self.parametrisation},{self.samples}{dq}]"


def pose_errors(estimate: np.ndarray, poses: np.ndarray, parametrisation: str) -> np.ndarray:
    """Errors (n, 3 or 6) of poses (n, 4, 4) with respect to the estimate, `inv(estimate) @ pose`.

    Args:
      estimate: (4, 4) the estimate.
      poses: (n, 4, 4) the poses.
      parametrisation: `euler` (extrinsic xyz, the project's), `logmap` (rotation vector) or
        `translation`.
    """
    rel = np.linalg.inv(estimate) @ poses
    t = rel[:, :3, 3]
    if parametrisation == "translation":
        return t
    rot = Rotation.from_matrix(rel[:, :3, :3])
    r = rot.as_euler("xyz") if parametrisation == "euler" else rot.as_rotvec()
    return np.concatenate([t, r], axis=1)


def gu_score(
    posterior: Posterior, reduction: GUReduction, seed: int, jitter: float = 0.003
) -> float:
    """The Henze-Zirkler p-value of the reduced posterior.

    Args:
      posterior: the tracker's output.
      reduction: how to reduce it.
      seed: seed of the draws.
      jitter: translation spread of `dequantize` (m), the tracker's own jitter.
    """
    rng = np.random.default_rng(seed)
    poses = posterior.sample(reduction.samples, rng, reduction.dequantize, jitter)
    errors = pose_errors(posterior.estimate, poses, reduction.parametrisation)
    return normality.henze_zirkler(errors).p_value


def score_rotation_set(
    acceptance, grid: ErrorGrid, posterior: Posterior, p_thres: float = 0.0
) -> float:
    """Ours's score: the success probability of the tracker's rotation-set posterior.

    The posterior goes in whole through the factored scorer (`success_probability_rotation_set`):
    each translation particle's distribution over the rotation grid, crossed with the particles,
    without forming its T x R poses.

    Args:
      acceptance: `1_acc` of `grid.shape`.
      grid: the map's grid.
      posterior: the tracker's output.
      p_thres: cells at or below this probability are dropped.
    """
    return float(
        success_probability_rotation_set(
            acceptance,
            grid,
            posterior.estimate,
            posterior.rotations,
            posterior.rotation_probs,
            posterior.translations,
            posterior.translation_weights,
            p_thres,
        )
    )


def first_execution(scores: np.ndarray, threshold: float) -> int:
    """The 1-based view at which a policy with these per-view scores executes; 0 to abandon."""
    hits = np.flatnonzero(np.asarray(scores) >= threshold)
    return int(hits[0]) + 1 if len(hits) else 0
