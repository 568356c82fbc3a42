"""SE(3) helpers against scipy, including near gimbal lock."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.core import se3


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def random_poses(rng, n):
    t = np.tile(np.eye(4), (n, 1, 1))
    t[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    t[:, :3, 3] = rng.normal(size=(n, 3))
    return t


def test_euler_to_matrix_matches_scipy(rng):
    e = rng.uniform(-math.pi, math.pi, size=(500, 3))
    want = Rotation.from_euler("xyz", e).as_matrix()
    np.testing.assert_allclose(se3.euler_to_matrix(e), want, atol=1e-6)


def test_matrix_to_euler_matches_scipy(rng):
    r = Rotation.random(2000, random_state=rng)
    np.testing.assert_allclose(se3.matrix_to_euler(r.as_matrix()), r.as_euler("xyz"), atol=2e-5)


@pytest.mark.parametrize("ry", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, -math.pi / 2 + 1e-8])
def test_gimbal_lock_reconstructs_the_rotation(ry, rng):
    e = np.column_stack([rng.uniform(-3, 3, 50), np.full(50, ry), rng.uniform(-3, 3, 50)])
    m = Rotation.from_euler("xyz", e).as_matrix()
    got = np.asarray(se3.matrix_to_euler(m), dtype=np.float64)
    np.testing.assert_allclose(Rotation.from_euler("xyz", got).as_matrix(), m, atol=2e-6)
    assert np.all(np.abs(got[:, 1] - ry) < 1e-3)


def test_angles_stay_in_the_canonical_branch(rng):
    e = np.asarray(se3.matrix_to_euler(Rotation.random(1000, random_state=rng).as_matrix()))
    assert np.all(np.abs(e[:, 1]) <= math.pi / 2 + 1e-6)
    assert np.all(np.abs(e[:, [0, 2]]) <= math.pi + 1e-6)


def test_atan2_matches_numpy(rng):
    y, x = rng.normal(size=(2, 10000)).astype(np.float32)
    y[:4], x[:4] = [0, 1, -1, 0], [1, 0, 0, -1]
    np.testing.assert_allclose(se3.atan2(y, x), np.arctan2(y, x), atol=4e-7)


def test_compose_and_inverse(rng):
    a, b = random_poses(rng, 100), random_poses(rng, 100)
    np.testing.assert_allclose(se3.compose(a, b), a @ b, atol=1e-5)
    np.testing.assert_allclose(se3.inverse(a), np.linalg.inv(a), atol=1e-5)


def test_error_round_trip_and_relative_error(rng):
    e = np.column_stack(
        [rng.normal(size=(300, 3)), Rotation.random(300, random_state=rng).as_euler("xyz")]
    )
    t = se3.pose_from_error(e)
    np.testing.assert_allclose(se3.error_from_pose(t), e, atol=2e-5)
    a, b = random_poses(rng, 300), random_poses(rng, 300)
    rel = np.linalg.inv(a) @ b
    want = np.column_stack([rel[:, :3, 3], Rotation.from_matrix(rel[:, :3, :3]).as_euler("xyz")])
    np.testing.assert_allclose(se3.relative_error(a, b), want, atol=5e-5)


def test_geodesic_angle(rng):
    ra = Rotation.random(200, random_state=rng)
    delta = Rotation.from_rotvec(rng.normal(size=(200, 3)) * 0.5)
    got = se3.geodesic_angle(ra.as_matrix(), (ra * delta).as_matrix())
    np.testing.assert_allclose(got, delta.magnitude(), atol=1e-3)


@pytest.mark.parametrize("delta", [0.0, 1e-8, 1e-7, 1e-6, 3e-6, 1e-5, 1e-4])
def test_float32_relative_error_near_gimbal_lock_rebuilds_the_rotation(delta, rng):
    """In float32, with generic estimates, the angles of inv(a) @ b rebuild its rotation to 1e-6.

    The entries r00, r10, r21, r22 are of size cos(ry) and carry the products' round-off (1e-7),
    so separate arctangents of them lose up to 0.1 rad; rx taken from rz and the entries of size
    one does not.
    """
    n = 4000
    sign = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    e = np.column_stack(
        [rng.uniform(-3, 3, n), sign * (math.pi / 2 - delta), rng.uniform(-3, 3, n)]
    )
    a, b = random_poses(rng, n), random_poses(rng, n)
    b[:, :3, :3] = a[:, :3, :3] @ Rotation.from_euler("xyz", e).as_matrix()
    a32, b32 = a.astype(np.float32), b.astype(np.float32)
    got = np.asarray(se3.relative_error(a32, b32), np.float64)
    want = np.linalg.inv(a32.astype(np.float64)) @ b32.astype(np.float64)
    rebuilt = Rotation.from_euler("xyz", got[:, 3:]).as_matrix()
    angle = Rotation.from_matrix(np.swapaxes(rebuilt, 1, 2) @ want[:, :3, :3]).magnitude()
    assert angle.max() < 1e-6
    np.testing.assert_allclose(got[:, 4], e[:, 1], atol=1e-6)
    np.testing.assert_allclose(got[:, :3], want[:, :3, 3], atol=1e-5)
