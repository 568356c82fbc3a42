"""Distribution adapters end in the same (samples, weights) pair the scorer takes."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.core import distributions


@pytest.fixture
def rng():
    return np.random.default_rng(3)


def test_particles_normalise_weights(rng):
    s = np.tile(np.eye(4), (5, 1, 1))
    samples, weights = distributions.from_particles(s, [1, 1, 2, 0, 0])
    assert samples.shape == (5, 4, 4) and samples.dtype == np.float32
    np.testing.assert_allclose(weights, [0.25, 0.25, 0.5, 0, 0])
    np.testing.assert_allclose(distributions.from_particles(s)[1], 0.2)


def test_positions_quaternions_are_wxyz(rng):
    rot = Rotation.random(10, random_state=rng)
    xyzw = rot.as_quat()
    wxyz = xyzw[:, [3, 0, 1, 2]]
    p = rng.normal(size=(10, 3))
    samples, weights = distributions.from_positions_quaternions(p, wxyz)
    np.testing.assert_allclose(samples[:, :3, :3], rot.as_matrix(), atol=1e-6)
    np.testing.assert_allclose(samples[:, :3, 3], p, atol=1e-6)
    np.testing.assert_allclose(samples[:, 3], np.tile([0, 0, 0, 1], (10, 1)))
    assert weights.sum() == pytest.approx(1.0)


def test_rotation_set_crossed_with_translations(rng):
    rot = Rotation.random(3, random_state=rng)
    t = rng.normal(size=(4, 3))
    samples, weights = distributions.from_rotation_set(rot.as_matrix(), [2, 1, 1], t, [1, 1, 1, 5])
    assert samples.shape == (12, 4, 4)
    # translation-major: sample (i, j) has translation i and rotation j
    np.testing.assert_allclose(samples[5, :3, 3], t[1], atol=1e-6)
    np.testing.assert_allclose(samples[5, :3, :3], rot.as_matrix()[2], atol=1e-6)
    assert weights[0] == pytest.approx(1 / 8 * 0.5)
    assert weights[-1] == pytest.approx(5 / 8 * 0.25)
    per_t = rng.random((4, 3))
    _, w2 = distributions.from_rotation_set(rot.as_quat()[:, [3, 0, 1, 2]], per_t, t)
    np.testing.assert_allclose(w2.reshape(4, 3), per_t / per_t.sum(1, keepdims=True) / 4, rtol=1e-5)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: distributions.from_particles(np.eye(4)), "samples"),
        (lambda: distributions.from_particles(np.tile(np.eye(4), (2, 1, 1)), [1, -1]), "weights"),
        (
            lambda: distributions.from_positions_quaternions(np.zeros((2, 3)), np.ones((2, 4))),
            "unit",
        ),
        (
            lambda: distributions.from_positions_quaternions(np.zeros((2, 3)), np.ones((3, 4))),
            "quaternions",
        ),
        (
            lambda: distributions.from_rotation_set(
                np.tile(np.eye(3), (2, 1, 1)), [1, 0, 0], np.zeros((1, 3))
            ),
            "rotation_probs",
        ),
        (
            lambda: distributions.from_rotation_set(
                np.tile(np.eye(3), (2, 1, 1)), [0, 0], np.zeros((1, 3))
            ),
            "rotation_probs",
        ),
        (
            lambda: distributions.from_rotation_set(np.eye(3)[None], [1], np.zeros((2, 2))),
            "translations",
        ),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
