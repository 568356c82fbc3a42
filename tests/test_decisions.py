"""What the policies read from the tracker's output: GU's reductions, Ours's score, first views."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.core.error_space import sample_errors
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.evaluation.perception import decisions
from taskpose_mjx.evaluation.perception.tracker import Posterior, RotationGridConfig


def _posterior(twin_mass: float = 0.0, seed: int = 0) -> Posterior:
    """A tracker-like belief: yaw about 0.3 rad (5 deg spread), upright, translations 2 mm around
    (0.4, 0.1, 0); `twin_mass` of it half a turn away."""
    grid = RotationGridConfig()
    euler = grid.euler()
    rng = np.random.default_rng(seed)
    yaw0 = 0.3

    def bump(centre):
        d = np.angle(np.exp(1j * (euler[:, 2] - centre)))
        return np.exp(
            -0.5 * (d / math.radians(5)) ** 2 - 0.5 * (euler[:, :2] ** 2).sum(1) / 0.05**2
        )

    p = (1 - twin_mass) * bump(yaw0) / bump(yaw0).sum()
    if twin_mass:
        p = p + twin_mass * bump(yaw0 + math.pi) / bump(yaw0 + math.pi).sum()
    t = np.array([0.4, 0.1, 0.0]) + 0.002 * rng.normal(size=(32, 3))
    rotations = grid.matrices()
    est = np.eye(4)
    est[:3, :3] = rotations[np.argmax(p)]
    est[:3, 3] = t.mean(0)
    return Posterior(
        rotations=rotations,
        rotation_probs=np.broadcast_to(p / p.sum(), (32, len(p))).copy(),
        translations=t,
        translation_weights=np.full(32, 1 / 32),
        estimate=est,
        grid_shape=grid.shape,
        grid_steps=tuple(np.radians([grid.tilt_step, grid.tilt_step, grid.yaw_step])),
    )


def test_pose_errors_match_the_error_space_and_scipy():
    post = _posterior()
    poses = post.sample(50, np.random.default_rng(1), dequantize=True)
    euler = decisions.pose_errors(post.estimate, poses, "euler")
    np.testing.assert_allclose(euler, np.asarray(sample_errors(post.estimate, poses)), atol=1e-5)
    logmap = decisions.pose_errors(post.estimate, poses, "logmap")
    rel = np.linalg.inv(post.estimate) @ poses
    np.testing.assert_allclose(logmap[:, 3:], Rotation.from_matrix(rel[:, :3, :3]).as_rotvec())
    np.testing.assert_allclose(
        decisions.pose_errors(post.estimate, poses, "translation"), euler[:, :3]
    )


def test_the_reduction_decides_gu():
    """Drawn as grid points, even a unimodal belief fails the test; spread within its cells it
    passes at 100 samples, and a twin still fails; the translation alone passes the twin too."""

    def median_p(post, *reduction):
        r = decisions.GUReduction(*reduction)
        return np.median([decisions.gu_score(post, r, seed) for seed in range(5)])

    one, two = _posterior(0.0), _posterior(0.4)
    assert median_p(one, 100, "logmap", True) > 0.05
    assert median_p(one, 500, "logmap", False) < 1e-10
    assert median_p(two, 500, "logmap", True) < 1e-3
    assert median_p(two, 500, "translation", True) > 0.05


def test_gu_reduction_names_and_checks():
    assert decisions.GUReduction(100, "euler", False).name == "GU[euler,100]"
    assert decisions.GUReduction().name == "GU[logmap,100,dq]"
    with pytest.raises(ValueError, match="parametrisation"):
        decisions.GUReduction(parametrisation="quaternion")


def test_ours_scores_the_mass_the_map_accepts():
    """Against a map that accepts |rz| <= 15 deg (and any small translation), P is the posterior
    mass whose error lies there: about 1 - twin mass."""
    grid = ErrorGrid(
        (0.02, 0.02, 0.01), 0.01, (math.radians(10),) * 2 + (math.pi,), math.radians(10)
    )
    rz = grid.axes[5]
    acceptance = np.broadcast_to(np.abs(rz) <= math.radians(15), grid.shape).copy()
    post = _posterior(0.3)
    p = decisions.score_rotation_set(acceptance, grid, post)
    # Reference: the joint mass of hypotheses whose rz error rounds to an accepted cell.
    rel = np.einsum("ji,rjk->rik", post.estimate[:3, :3], post.rotations)
    rz_err = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
    cell = np.round((rz_err + math.pi) / grid.r_step).astype(int) % len(rz)
    accepted = np.abs(rz[cell]) <= math.radians(15)
    t_err = (post.translations - post.estimate[:3, 3]) @ post.estimate[:3, :3]
    t_in = np.all(np.abs(t_err) <= np.array([0.025, 0.025, 0.015]), axis=1)
    tilt = np.einsum("ji,rj->ri", post.estimate[:3, :3], post.rotations[:, :, 2])  # object z
    tilt_in = np.degrees(np.arccos(np.clip(tilt[:, 2], -1, 1))) < 15
    reference = (post.joint() * (t_in[:, None] & (accepted & tilt_in)[None])).sum()
    assert p == pytest.approx(reference, abs=0.02)
    assert p == pytest.approx(0.7, abs=0.05)


def test_first_execution():
    assert decisions.first_execution([0.1, 0.5, 0.9, 0.95], 0.6) == 3
    assert decisions.first_execution([0.1, 0.5], 0.6) == 0
    assert decisions.first_execution([1.0, 0.0], 0.0) == 1


@pytest.mark.parametrize("p_thres", [0.0, 1e-4])
def test_ours_scores_the_posterior_through_the_factored_path_as_the_dense_kernel_would(p_thres):
    """The factored scorer on the posterior equals the dense kernel on its T x R poses."""
    from taskpose_mjx.core.distributions import from_rotation_set
    from taskpose_mjx.core.success_probability import success_probability

    grid = ErrorGrid(
        (0.02, 0.02, 0.01), 0.01, (math.radians(10),) * 2 + (math.pi,), math.radians(10)
    )
    rng = np.random.default_rng(5)
    acceptance = rng.random(grid.shape) < 0.5
    post = _posterior(0.3, seed=2)
    samples, weights = from_rotation_set(
        post.rotations, post.rotation_probs, post.translations, post.translation_weights
    )
    full = float(success_probability(acceptance, grid, post.estimate, samples, weights, p_thres))
    assert 0.05 < full < 0.95  # neither all accepted nor all rejected
    score = decisions.score_rotation_set(acceptance, grid, post, p_thres)
    assert score == pytest.approx(full, abs=1e-5)
