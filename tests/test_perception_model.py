"""The tracker's object model is a scan of the rendered mesh with errors, not the mesh itself.

References: the world's mesh itself (vertex by vertex) and exact point-to-mesh distances from
point-cloud-utils.
"""

import dataclasses

import numpy as np
import point_cloud_utils as pcu
import pytest

from taskpose_mjx.evaluation.perception.model import ModelConfig, scan_model, vertex_normals
from taskpose_mjx.sim import objects


def _mesh(name):
    v, f, _ = objects.load_mesh(objects.default_config(name))
    return np.asarray(v, float), np.asarray(f)


@pytest.mark.parametrize("name", ["mug", "bleach_cleanser"])
def test_the_scan_differs_from_the_world_by_millimetres_and_keeps_the_frame_convention(name):
    v, f = _mesh(name)
    cfg = ModelConfig()
    mv, mf = scan_model(v, f, cfg, name)
    np.testing.assert_array_equal(mf, f)
    # The world's surface seen from the model: off by about the distortion, never by centimetres.
    d, _, _ = pcu.closest_points_on_mesh(v.astype(np.float64), mv.astype(np.float64), mf)
    rms = float(np.sqrt(np.mean(d**2)))
    assert 0.5 * cfg.distortion < rms < 0.01, rms
    assert d.max() < 0.02
    # The model's own frame: bottom centre of its bounds.
    low, high = mv.min(0), mv.max(0)
    np.testing.assert_allclose(
        [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]], 0, atol=1e-6
    )
    # Each axis's size is the world's within the scale error (and the distortion at its ends).
    size, msize = v.max(0) - v.min(0), high - low
    assert np.all(np.abs(msize / size - 1) < cfg.scale + 6 * cfg.distortion / size)


def test_the_scan_is_seeded_by_object_and_seed_and_the_world_source_is_the_mesh():
    v, f = _mesh("mug")
    a, _ = scan_model(v, f, ModelConfig(), "mug")
    np.testing.assert_array_equal(a, scan_model(v, f, ModelConfig(), "mug")[0])
    assert np.abs(a - scan_model(v, f, ModelConfig(seed=1), "mug")[0]).max() > 1e-4
    assert np.abs(a - scan_model(v, f, ModelConfig(), "bowl")[0]).max() > 1e-4
    w, _ = scan_model(v, f, ModelConfig(source="world"), "mug")
    np.testing.assert_array_equal(w, v)
    exact = scan_model(v, f, ModelConfig(scale=0, distortion=0, noise=0), "mug")[0]
    low, high = v.min(0), v.max(0)
    shift = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    np.testing.assert_allclose(exact, v - shift, atol=1e-6)


def test_vertex_normals_point_out_of_a_box():
    v, f = _mesh("cracker_box")
    n = vertex_normals(v, f)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)
    centre = (v.max(0) + v.min(0)) / 2
    assert np.all(np.einsum("ij,ij->i", n, v - centre) > 0)


def test_bad_model_configs_are_refused():
    with pytest.raises(ValueError, match="model.source"):
        ModelConfig(source="cad")
    with pytest.raises(ValueError, match="model.scale"):
        dataclasses.replace(ModelConfig(), scale=0.7)
    with pytest.raises(ValueError, match="model.distortion"):
        ModelConfig(noise=-1.0)
