"""The observation scene and the sensor: rendered views, depth noise, back-projection, occluders.

References are independent of the code under test: exact point-to-mesh distances from
point-cloud-utils, the table plane z = 0, pixel centres, the noise model's own formula.
"""

import math

import numpy as np
import point_cloud_utils as pcu
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.evaluation.perception import scene as sc
from taskpose_mjx.evaluation.perception import sensor
from taskpose_mjx.sim import objects

CAMERA = sensor.CameraConfig()


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    pose[:3, 3] = [x, y, 0.0]
    return pose


@pytest.fixture(scope="module")
def mug():
    v, f, _ = objects.load_mesh(objects.default_config("mug"))
    with sc.ObservationScene(v, f, CAMERA) as scene:
        yield scene, v, f


def test_camera_projects_back_projected_pixels_to_their_centres():
    rng = np.random.default_rng(0)
    cam = sensor.Camera.look_at(CAMERA, [0.5, 0.2, 0.4], [0.0, 0.0, 0.05])
    depth = rng.uniform(0.3, 1.0, (CAMERA.height, CAMERA.width)).astype(np.float32)
    mask = rng.random(depth.shape) < 0.05
    points = sensor.back_project(depth, mask, cam)
    u, v, z = cam.project(points)
    rows, cols = np.nonzero(mask)
    np.testing.assert_allclose(u, cols + 0.5, atol=1e-6)
    np.testing.assert_allclose(v, rows + 0.5, atol=1e-6)
    np.testing.assert_allclose(z, depth[mask], rtol=1e-6)
    # The camera looks at its target: the target projects to the image centre.
    u, v, _ = cam.project(np.array([[0.0, 0.0, 0.05]]))
    np.testing.assert_allclose([u[0], v[0]], [CAMERA.width / 2, CAMERA.height / 2], atol=1e-6)


def test_rendered_object_pixels_back_project_onto_the_mesh(mug):
    scene, v, f = mug
    pose = _pose(0.03, -0.02, 0.8)
    scene.set_object(pose)
    scene.set_occluder(None)
    rng = np.random.default_rng(1)
    for cam in sc.viewpoints(pose, v, sc.SceneConfig(), rng)[:3]:
        depth, labels = scene.render(cam)
        points = sensor.back_project(depth, labels == sc.OBJECT, cam)
        assert len(points) > 500
        local = (points - pose[:3, 3]) @ pose[:3, :3]
        d, _, _ = pcu.signed_distance_to_mesh(local, v.astype(np.float64), f)
        assert np.median(np.abs(d)) < 5e-4
        assert np.quantile(np.abs(d), 0.95) < 2e-3
        table = sensor.back_project(depth, labels == sc.TABLE, cam)
        assert np.abs(table[:, 2]).max() < 2e-3


def test_axial_noise_follows_the_model_on_the_table(mug):
    scene, _, _ = mug
    scene.set_object(_pose(5.0, 5.0, 0.0))  # off the table: the view sees only the table
    cam = sensor.Camera.look_at(CAMERA, [0.0, -0.55, 0.7], [0.0, 0.0, 0.0])
    depth, labels = scene.render(cam)
    cfg = sensor.SensorConfig(lateral_base=0.0, lateral_angle=0.0, dropout=0.0, edge_dropout=0.0)
    rng = np.random.default_rng(2)
    noisy, _ = sensor.add_noise(depth, labels, cam, cfg, rng)
    valid = (noisy > 0) & (depth > 0)
    theta = sensor.incidence_angles(depth, cam)
    # The table's incidence angle from the geometry: the ray against the table's normal (z).
    rays = cam.rays() @ cam.pose[:3, :3].T
    expected = np.arccos(np.abs(rays[..., 2]) / np.linalg.norm(rays, axis=-1))
    inner = valid & (theta < math.radians(75))
    np.testing.assert_allclose(theta[inner], expected[inner], atol=0.02)
    z = (noisy - depth)[inner] / sensor.axial_sigma(depth[inner], expected[inner], cfg)
    assert inner.sum() > 10_000
    assert abs(z.mean()) < 0.05
    assert abs(z.std() - 1.0) < 0.05


def test_dropouts_fall_on_depth_edges_and_lateral_noise_only_moves_boundaries(mug):
    scene, v, _ = mug
    pose = _pose(0.0, 0.0, 0.3)
    scene.set_object(pose)
    scene.set_occluder(None)
    cam = sc.viewpoints(pose, v, sc.SceneConfig(), np.random.default_rng(3))[0]
    depth, labels = scene.render(cam)
    cfg = sensor.SensorConfig()
    rng = np.random.default_rng(4)
    noisy, noisy_labels = sensor.add_noise(depth, labels, cam, cfg, rng)
    from scipy import ndimage

    big = np.where(depth > 0, depth, 10.0)
    edge = ndimage.maximum_filter(big, 3) - ndimage.minimum_filter(big, 3) > cfg.edge_jump
    far_from_edge = ~ndimage.binary_dilation(edge, iterations=3) & (depth > 0)
    theta = sensor.incidence_angles(depth, cam)
    flat = far_from_edge & (theta < math.radians(60))
    assert (noisy[flat] == 0).mean() < 3 * cfg.dropout
    near_edge = ndimage.binary_dilation(edge, iterations=1) & (depth > 0)
    assert (noisy[near_edge] == 0).mean() > 0.3
    # Labels change only near a boundary of the clean labels (lateral noise is 0.8-1.6 px).
    changed = noisy_labels != labels
    boundary = ndimage.binary_dilation(
        ndimage.morphological_gradient(labels, size=3) > 0, iterations=8
    )
    assert changed.any() and not (changed & ~boundary).any()


@pytest.mark.parametrize("level", [0.0, 0.3, 0.5])
@pytest.mark.parametrize("name", ["cracker_box", "mug"])
def test_occluder_placement_reaches_the_level_measured_from_the_masks(name, level):
    v, f, _ = objects.load_mesh(objects.default_config(name))
    cfg = sc.SceneConfig()
    with sc.ObservationScene(v, f, cfg.camera) as scene:
        for seed in range(3):
            rng = np.random.default_rng(seed)
            pose = _pose(*rng.uniform(-0.1, 0.1, 2), rng.uniform(-math.pi, math.pi))
            scene.set_object(pose)
            cam = sc.viewpoints(pose, v, cfg, rng)[0]
            occluder, measured = sc.place_occluder(scene, pose, v, cam, level, cfg.occluder, rng)
            assert abs(measured - level) <= cfg.occluder.tolerance
            # Measured again, independently, from the two masks.
            seen = scene.object_pixels(cam, occluders=True).sum()
            whole = scene.object_pixels(cam, occluders=False).sum()
            assert measured == pytest.approx(1 - seen / whole, abs=1e-9)
            assert sc.occlusion(scene, cam) == pytest.approx(measured, abs=1e-9)
            # The box stands on the table beside the object, never through it.
            assert occluder.center[2] == pytest.approx(occluder.half_sizes[2])
            r, _ = sc.bounding_circle(v)
            gap = np.hypot(*(np.asarray(occluder.center[:2]) - pose[:2, 3]))
            assert gap > r + occluder.half_sizes[0]


def test_scene_rejects_a_camera_of_other_intrinsics(mug):
    scene, _, _ = mug
    other = sensor.Camera.look_at(
        sensor.CameraConfig(width=64, height=48), [0.5, 0, 0.3], [0, 0, 0]
    )
    with pytest.raises(ValueError, match="intrinsics"):
        scene.render(other)
