"""Each decision policy on hand-made distributions whose right decision is known."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid
from taskpose_mjx.evaluation import policies

GRID = ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.0, 0.0, math.pi), math.pi / 2)  # (5, 5, 1, 1, 1, 4)


def poses(errors: np.ndarray, estimate: np.ndarray) -> np.ndarray:
    """Samples `estimate @ E(error)` for (N, 6) errors."""
    e = np.tile(np.eye(4), (len(errors), 1, 1))
    e[:, :3, :3] = Rotation.from_euler("xyz", errors[:, 3:]).as_matrix()
    e[:, :3, 3] = errors[:, :3]
    return estimate @ e


def estimate_pose() -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("z", 0.7).as_matrix()
    t[:3, 3] = [0.5, -0.1, 0.0]
    return t


def gaussian(rng, n=1000, scale=(0.003, 0.003, 0.001, 0.01, 0.01, 0.05)) -> np.ndarray:
    return rng.normal(size=(n, 6)) * np.array(scale)


def flipped(rng, n=1000, flip_fraction=0.4) -> np.ndarray:
    e = gaussian(rng, n)
    e[: int(flip_fraction * n), 5] += math.pi  # a box's 180-degree ambiguity about z
    return e


def acceptance(rz_accepted=(0, 2)) -> np.ndarray:
    """Accepts |tx|, |ty| <= 1 cm at the listed rz cells (rz axis: -pi, -pi/2, 0, pi/2)."""
    acc = np.zeros(GRID.shape, bool)
    for k in rz_accepted:
        acc[1:4, 1:4, 0, 0, 0, k] = True
    return acc


def context(acc=None, visible=1.0) -> policies.Context:
    return policies.Context(
        visible_fraction=visible, acceptance=None if acc is None else acc, grid=GRID, seed=3
    )


def test_blind_execution_always_executes():
    rng = np.random.default_rng(0)
    est = estimate_pose()
    be = policies.BlindExecution()
    for errors in (gaussian(rng), flipped(rng), gaussian(rng) * 100):
        assert be.decide(est, poses(errors, est), None, context(visible=0.0))


@pytest.mark.parametrize(
    "visible, expected", [(1.0, True), (0.7, True), (0.69, False), (0.2, False)]
)
def test_visual_confidence_reads_the_visible_fraction(visible, expected):
    rng = np.random.default_rng(1)
    est = estimate_pose()
    vc = policies.VisualConfidence(threshold=0.7)
    # The distribution does not matter to VC: a confident view of an ambiguous object executes.
    assert vc.decide(est, poses(flipped(rng), est), None, context(visible=visible)) is expected


def test_gaussian_uncertainty_accepts_one_gaussian_and_rejects_a_flip():
    rng = np.random.default_rng(2)
    est = estimate_pose()
    gu = policies.GaussianUncertainty()
    w = np.exp(0.3 * rng.normal(size=1000))
    assert gu.decide(est, poses(gaussian(rng), est), w, context())
    assert not gu.decide(est, poses(flipped(rng), est), w, context())


def test_gaussian_uncertainty_uses_the_weights():
    rng = np.random.default_rng(3)
    est = estimate_pose()
    errors = flipped(rng, flip_fraction=0.5)
    samples = poses(errors, est)
    gu = policies.GaussianUncertainty(n=400)
    assert not gu.decide(est, samples, None, context())
    # Zero weight on the flipped half leaves one Gaussian mode.
    w = (np.abs(errors[:, 5]) < 1.0).astype(float)
    assert gu.decide(est, samples, w, context())


def test_ours_executes_on_a_harmless_symmetry_that_gu_declines():
    rng = np.random.default_rng(4)
    est = estimate_pose()
    samples = poses(flipped(rng), est)
    ctx = context(acceptance((0, 2)))  # the grasp works flipped by pi as well (a symmetric box)
    assert policies.SuccessProbability().decide(est, samples, None, ctx)
    assert not policies.GaussianUncertainty().decide(est, samples, None, ctx)


def test_ours_declines_a_harmful_ambiguity_and_wide_spread():
    rng = np.random.default_rng(5)
    est = estimate_pose()
    ours = policies.SuccessProbability()
    ctx = context(acceptance((2,)))  # only rz = 0 works (a mug with its handle)
    assert ours.decide(est, poses(gaussian(rng), est), None, ctx)
    assert not ours.decide(est, poses(flipped(rng, flip_fraction=0.45), est), None, ctx)
    wide = gaussian(rng, scale=(0.02, 0.02, 0.0, 0.0, 0.0, 0.05))
    assert not ours.decide(est, poses(wide, est), None, ctx)


@pytest.mark.parametrize("fraction, expected", [(0.35, True), (0.45, False)])
def test_ours_threshold_is_sixty_percent(fraction, expected):
    rng = np.random.default_rng(6)
    est = estimate_pose()
    ctx = context(acceptance((2,)))
    samples = poses(flipped(rng, flip_fraction=fraction), est)
    ours = policies.SuccessProbability()
    # Independent count: the unflipped samples all fall in accepted cells (|t| < 5 mm here).
    assert ours.score(est, samples, None, ctx) == pytest.approx(1 - fraction, abs=1e-6)
    assert ours.decide(est, samples, None, ctx) is expected


def test_ours_needs_the_map():
    est = estimate_pose()
    with pytest.raises(ValueError, match="acceptance"):
        policies.SuccessProbability().decide(est, est[None], None, policies.Context())


def test_registry_names():
    assert {name: cls().name for name, cls in policies.POLICIES.items()} == {
        "BE": "BE",
        "VC": "VC",
        "GU": "GU",
        "Ours": "Ours",
    }
