"""The model's SDF, the likelihood and the particle-filter tracker on rendered views.

References: exact point-to-mesh distances from point-cloud-utils; the true pose of the rendered
scene; the objects' symmetries (the stand-in box's half turn, the bowl's ring).
"""

import dataclasses
import inspect
import math

import jax.numpy as jp
import numpy as np
import point_cloud_utils as pcu
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.evaluation.perception import confidence, likelihood, loop, sdf, sensor, tracker
from taskpose_mjx.evaluation.perception import scene as sc
from taskpose_mjx.evaluation.perception.model import ModelConfig
from taskpose_mjx.sim import objects


def _mesh(name):
    v, f, _ = objects.load_mesh(objects.default_config(name))
    return v, f


@pytest.fixture(scope="module")
def sdf_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sdf")


@pytest.mark.parametrize("name, min_inside", [("cracker_box", 1000), ("bowl", 0)])
def test_sdf_lookup_agrees_with_exact_distances(sdf_cache, name, min_inside):
    v, f = _mesh(name)
    cfg = sdf.SdfConfig()
    field = sdf.load_or_compute(v, f, cfg, sdf_cache)
    rng = np.random.default_rng(0)
    lo, hi = v.min(0) - 0.02, v.max(0) + 0.02
    q = rng.uniform(lo, hi, (5000, 3))
    exact, _, _ = pcu.signed_distance_to_mesh(q, v.astype(np.float64), f)
    got = np.asarray(sdf.lookup(field, jp.asarray(q, jp.float32)))
    # The nearest voxel centre is at most half a diagonal away and distance is 1-Lipschitz.
    assert np.abs(got - exact).max() <= cfg.voxel * math.sqrt(3) / 2 + 1e-4
    # Inside (negative) wherever the exact distance says so by more than the lookup's error; the
    # bowl's 4 mm wall leaves hardly any such points.
    inside = exact < -cfg.voxel * math.sqrt(3) / 2
    assert inside.sum() >= min_inside and (got[inside] < 0).all()


def test_sdf_cache_is_read_back_without_recomputing(sdf_cache, monkeypatch):
    v, f = _mesh("bowl")
    first = sdf.load_or_compute(v, f, sdf.SdfConfig(), sdf_cache)

    def fail(*args, **kwargs):
        raise AssertionError("recomputed instead of reading the cache")

    monkeypatch.setattr(sdf, "compute", fail)
    again = sdf.load_or_compute(v, f, sdf.SdfConfig(), sdf_cache)
    np.testing.assert_array_equal(first.grid(), again.grid())
    assert again.shape == first.shape and again.voxel == first.voxel
    # Another resolution is another key: it must be computed.
    with pytest.raises(AssertionError, match="recomputed"):
        sdf.load_or_compute(v, f, sdf.SdfConfig(voxel=0.003), sdf_cache)


def _view(name, pose, level=None, seed=0):
    """A rendered noisy observation of an object at `pose`, and the scene's camera."""
    v, f = _mesh(name)
    cfg = sc.SceneConfig()
    rng = np.random.default_rng(seed)
    with sc.ObservationScene(v, f, cfg.camera) as scene:
        scene.set_object(pose)
        cam = sc.viewpoints(pose, v, cfg, rng)[0]
        if level is not None:
            sc.place_occluder(scene, pose, v, cam, level, cfg.occluder, rng)
        depth, labels = scene.render(cam)
    noisy, noisy_labels = sensor.add_noise(depth, labels, cam, sensor.SensorConfig(), rng)
    return sensor.Observation(noisy, noisy_labels == sc.OBJECT, cam), rng


def _pose(x, y, yaw):
    p = np.eye(4)
    p[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    p[:3, 3] = [x, y, 0.0]
    return p


def _ll(model, obs, cfg, poses, rng):
    view = tracker.view_data(obs, cfg, sensor.SensorConfig(), rng)
    t = jp.asarray(np.stack([p[:3, 3] for p in poses]), jp.float32)
    r = jp.asarray(np.stack([p[:3, :3] for p in poses]), jp.float32)
    return np.diag(np.asarray(likelihood.log_likelihood(model, view, cfg.likelihood, t, r)))


def test_likelihood_prefers_the_true_pose(sdf_cache):
    v, f = _mesh("mustard_bottle")
    cfg = tracker.TrackerConfig()
    model = tracker.object_model(v, f, cfg, sdf.load_or_compute(v, f, sdf.SdfConfig(), sdf_cache))
    truth = _pose(0.02, -0.01, 0.4)
    obs, rng = _view("mustard_bottle", truth)
    shifted = truth.copy()
    shifted[:3, 3] += [0.005, 0.0, 0.0]
    turned = truth @ _pose(0.0, 0.0, math.radians(15))
    ll = _ll(model, obs, cfg, [truth, shifted, turned], rng)
    assert ll[0] > ll[1] + 1.0 and ll[0] > ll[2] + 1.0


def test_free_space_penalises_a_visible_model_not_a_hidden_one(sdf_cache):
    """A hypothesis hidden behind the occluder costs nothing; the same one moved into space the
    camera saw through costs."""
    v, f = _mesh("mug")
    cfg = tracker.TrackerConfig()
    model = tracker.object_model(v, f, cfg, sdf.load_or_compute(v, f, sdf.SdfConfig(), sdf_cache))
    truth = _pose(0.0, 0.0, 0.0)
    obs, rng = _view("mug", truth, level=0.5, seed=3)
    view = tracker.view_data(obs, cfg, sensor.SensorConfig(), rng)
    cam = obs.camera
    # Move the model along the camera's line of sight: towards the camera it enters the seen
    # free space in front of the table.
    towards = cam.pose[:3, 2] * -0.15
    rot = jp.asarray(truth[None, :3, :3], jp.float32)
    mic = jp.einsum("ji,rjk,mk->rmi", view.camera_rotation, rot, model.surface)

    def free(t):
        return float(
            likelihood.free_space_term(view, cfg.likelihood, jp.asarray(t, jp.float32), mic)[0]
        )

    assert free(truth[:3, 3]) > -0.05
    assert free(truth[:3, 3] + towards) < -0.5
    # Far behind the table (seen from above, the table hides it): no free space was observed.
    assert free(truth[:3, 3] - np.array([0.0, 0.0, 0.3])) == 0.0


@pytest.fixture(scope="module")
def unoccluded(sdf_cache):
    """Eight views of each stand-in without an occluder, tracked with the default model: a scan
    of the rendered mesh with errors (`model.scan_model`), not the mesh itself."""
    out = {}
    for name in objects.PROCEDURAL_OBJECTS:
        with loop.PerceptionLoop(name, _mesh(name), sdf_cache=str(sdf_cache)) as perception:
            out[name] = perception.run(None, (7, len(name)))
    return out


def _mass(post, truth, turn=0.0, t_tol=0.01, r_tol=0.1745):
    """Posterior mass within `t_tol` (m) and `r_tol` (rad, 10 deg) of `truth` turned by `turn`
    about its z."""
    target = truth @ _pose(0.0, 0.0, turn)
    t_ok = np.linalg.norm(post.translations - target[:3, 3], axis=1) < t_tol
    rel = np.einsum("ji,rjk->rik", target[:3, :3], post.rotations)
    angle = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))
    return float(post.joint()[t_ok][:, angle < r_tol].sum())


@pytest.mark.parametrize("name", ["bleach_cleanser", "mug"])
def test_tracker_puts_its_mass_near_the_truth_of_an_unoccluded_object(unoccluded, name):
    trial = unoccluded[name]
    post = trial.views[-1].posterior
    assert _mass(post, trial.true_pose) > 0.8
    error = trial.true_error(len(trial.views) - 1)
    assert np.linalg.norm(error[:3]) < 0.01 and np.abs(error[3:]).max() < math.radians(10)


def test_tracker_finds_the_mustard_bottle_or_its_twin(unoccluded):
    """The stand-in bottle's elliptic sections are the same turned by half a turn: the mass is
    near the truth or near its twin."""
    trial = unoccluded["mustard_bottle"]
    post = trial.views[-1].posterior
    assert _mass(post, trial.true_pose) + _mass(post, trial.true_pose, math.pi) > 0.8


def test_tracker_keeps_both_halves_of_the_symmetric_box(unoccluded, sdf_cache):
    """The stand-in box is the same turned by half a turn: depth cannot tell. Given the rendered
    mesh itself, the tracker keeps its mass on both halves; given a scan of it, whose noise makes
    the halves differ by a fraction of a millimetre, it keeps the mass on the pair but may favour
    either half (the scan's artefacts, not the views, decide which)."""
    trial = unoccluded["cracker_box"]
    post = trial.views[-1].posterior
    assert _mass(post, trial.true_pose) + _mass(post, trial.true_pose, math.pi) > 0.9
    cfg = dataclasses.replace(loop.PerceptionConfig(), model=ModelConfig(source="world"))
    with loop.PerceptionLoop(
        "cracker_box", _mesh("cracker_box"), cfg=cfg, sdf_cache=str(sdf_cache)
    ) as perception:
        trial = perception.run(None, (7, len("cracker_box")))
    post = trial.views[-1].posterior
    near, twin = _mass(post, trial.true_pose), _mass(post, trial.true_pose, math.pi)
    assert near + twin > 0.9
    assert min(near, twin) > 0.15


def test_tracker_spreads_the_bowl_over_its_ring(unoccluded):
    trial = unoccluded["bowl"]
    post = trial.views[-1].posterior
    t_ok = np.linalg.norm(post.translations - trial.true_pose[:3, 3], axis=1) < 0.01
    assert post.translation_weights[t_ok].sum() > 0.9
    yaw = post.joint().sum(0).reshape(post.grid_shape).sum((0, 1))
    entropy = -(yaw * np.log(yaw + 1e-300)).sum()
    assert entropy > 0.8 * math.log(len(yaw))
    quarters = yaw.reshape(4, -1).sum(1)
    assert quarters.min() > 0.1


def test_posterior_has_the_rotation_set_form(unoccluded):
    post = unoccluded["mug"].views[0].posterior
    n_t, n_r = post.rotation_probs.shape
    assert post.rotations.shape == (n_r, 3, 3) and post.translations.shape == (n_t, 3)
    np.testing.assert_allclose(post.rotation_probs.sum(1), 1.0, atol=1e-9)
    assert post.translation_weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(
        np.einsum("rji,rjk->rik", post.rotations, post.rotations),
        np.broadcast_to(np.eye(3), (n_r, 3, 3)),
        atol=1e-9,
    )
    # The estimate's rotation is the grid rotation of highest marginal probability.
    best = post.rotations[np.argmax(post.joint().sum(0))]
    np.testing.assert_allclose(post.estimate[:3, :3], best, atol=1e-5)


def test_confidence_reads_rendered_data_only():
    """VC's input: the tracker's visibility ratio, computed from the observation and the estimate.
    No function on its path takes the true pose or the true occlusion."""
    for fn in (confidence.visibility_ratio, confidence.tracker_confidence, tracker.Tracker.step):
        names = set(inspect.signature(fn).parameters)
        assert not {n for n in names if "true" in n or "occlu" in n or "truth" in n}, fn
    assert [f.name for f in dataclasses.fields(sensor.Observation)] == ["depth", "mask", "camera"]
    fields = {f.name for f in dataclasses.fields(loop.ViewResult)}
    assert "true_occlusion" in fields  # recorded for the tables, beside the confidence


def test_confidence_falls_with_occlusion_and_is_fooled_by_a_twin():
    v, f = _mesh("cracker_box")
    truth = _pose(0.03, 0.02, 1.1)
    with sc.ObservationScene(v, f, sensor.CameraConfig()) as model_scene:
        clear, _ = _view("cracker_box", truth, level=0.0, seed=5)
        half, _ = _view("cracker_box", truth, level=0.5, seed=5)
        c_clear = confidence.tracker_confidence(model_scene, clear, truth, 0.01)
        c_half = confidence.tracker_confidence(model_scene, half, truth, 0.01)
        twin = truth @ _pose(0.0, 0.0, math.pi)
        c_twin = confidence.tracker_confidence(model_scene, clear, twin, 0.01)
        off = truth.copy()
        off[:3, 3] += [0.03, 0.0, 0.0]
        c_off = confidence.tracker_confidence(model_scene, clear, off, 0.01)
    assert c_clear > 0.85
    assert c_half == pytest.approx(0.5 * c_clear, abs=0.12)
    assert c_twin == pytest.approx(c_clear, abs=0.03)
    assert c_off < 0.7 * c_clear
