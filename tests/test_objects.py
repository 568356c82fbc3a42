"""Tests of the objects module: stand-in geometry against YCB dimensions, hulls, configs, CoACD cache."""

import dataclasses
import hashlib
import importlib.resources
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import ConvexHull, Delaunay
from scipy.spatial.transform import Rotation

from taskpose_mjx.sim import objects

YCB = Path(__file__).resolve().parents[2] / "shared" / "ycb"
# Yaw that aligns each real google_16k mesh with its stand-in (the mustard bottle stands turned).
REAL_EULER = {"mustard_bottle": (0.0, 0.0, np.radians(20.75))}
# Axis-aligned YCB sizes (m): the cracker box, bowl and mug from the YCB object list, the bottles
# measured on the google_16k meshes once turned by REAL_EULER.
YCB_SIZE = {
    "cracker_box": (0.060, 0.158, 0.210),
    "mustard_bottle": (0.0963, 0.0582, 0.1913),
    "bleach_cleanser": (0.1024, 0.0677, 0.2506),
    "bowl": (0.1615, 0.1612, 0.0550),
    "mug": (0.1170, 0.0931, 0.0813),
}
YCB_MASS = {
    "cracker_box": 0.411,
    "mustard_bottle": 0.603,
    "bleach_cleanser": 1.131,
    "bowl": 0.147,
    "mug": 0.118,
}
MAX_HULLS = {"cracker_box": 1, "mustard_bottle": 4, "bleach_cleanser": 4, "bowl": 16, "mug": 16}
STROKE = 0.085
NAMES = objects.PROCEDURAL_OBJECTS
needs_ycb = pytest.mark.skipif(not YCB.is_dir(), reason=f"YCB meshes not found at {YCB}")


@pytest.fixture(scope="module")
def models():
    return {n: objects.load_object(objects.default_config(n)) for n in NAMES}


def _inside(points, hull_vertices, tol=1e-9):
    return Delaunay(hull_vertices).find_simplex(points, tol=tol) >= 0


def _plane_distance(points, hull_vertices):
    """Largest signed distance of each point to the hull's facet planes (<= 0 inside)."""
    eq = ConvexHull(hull_vertices).equations
    return np.max(points @ eq[:, :3].T + eq[:, 3], axis=1)


def _real_config(name, **kw):
    mesh = YCB / objects.YCB_IDS[name] / "textured.obj"
    euler = REAL_EULER.get(name, (0.0, 0.0, 0.0))
    return dataclasses.replace(objects.default_config(name), mesh=str(mesh), euler=euler, **kw)


def _l_prism(path: Path, size=0.03, height=0.02) -> Path:
    """A concave L-shaped prism as an OBJ file: small enough for CoACD to take about a second."""
    poly = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float) * size
    n = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, height)]])
    f = [[i, (i + 1) % n, n + (i + 1) % n] for i in range(n)]
    f += [[i, n + (i + 1) % n, n + i] for i in range(n)]
    f += [[0, k + 1, k] for k in range(1, n - 1)] + [[n, n + k, n + k + 1] for k in range(1, n - 1)]
    trimesh.Trimesh(v, np.array(f)).export(path)
    return path


def _l_config(path: Path, **coacd) -> objects.ObjectConfig:
    return objects.ObjectConfig(
        name="l_prism",
        mass=0.1,
        friction=0.5,
        grasp=objects.GraspPose((0.0, 0.0, 0.01), (np.pi, 0.0, 0.0)),
        mesh=str(path),
        coacd=objects.CoacdConfig(**{"max_hulls": 4, **coacd}),
    )


# --- procedural stand-ins ---------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_stand_in_matches_ycb_size_and_mass(models, name):
    m = models[name]
    np.testing.assert_allclose(m.extents, YCB_SIZE[name], atol=0.003)
    assert m.mass == YCB_MASS[name]


@pytest.mark.parametrize("name", NAMES)
def test_stand_in_frame_is_bottom_centre(models, name):
    v = models[name].visual_vertices
    lo, hi = v.min(0), v.max(0)
    np.testing.assert_allclose((lo + hi)[:2], 0.0, atol=1e-12)
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(hi - lo, models[name].extents)


@pytest.mark.parametrize("name", NAMES)
def test_stand_in_hulls_convex_few_and_inside_bounds(models, name):
    m = models[name]
    cap = objects.default_config(name).coacd.max_hull_vertices
    assert 1 <= len(m.hulls) <= MAX_HULLS[name]
    lo, hi = m.visual_vertices.min(0), m.visual_vertices.max(0)
    for h in m.hulls:
        assert h.dtype == np.float64 and h.shape[1] == 3 and 4 <= len(h) <= cap
        # Convex position: every vertex is a vertex of the hull of the set, and it has volume.
        hull = ConvexHull(h)
        assert len(hull.vertices) == len(h)
        assert hull.volume > 1e-8
        assert np.all(h >= lo - 1e-12) and np.all(h <= hi + 1e-12)


def test_box_hull_is_the_box(models):
    (h,) = models["cracker_box"].hulls
    assert ConvexHull(h).volume == pytest.approx(0.060 * 0.158 * 0.210, rel=1e-9)


@pytest.mark.parametrize("name", ["bowl", "mug"])
def test_vessel_is_open_with_floor(models, name):
    """A point just above the floor on the axis is in no hull; the floor centre is in one."""
    m = models[name]
    axis_x = -0.0123 if name == "mug" else 0.0  # the mug's bounds include its handle
    floor_top = min(h[:, 2].max() for h in m.hulls)
    empty = np.array([[axis_x, 0.0, floor_top + 0.005]])
    floor = np.array([[axis_x, 0.0, floor_top / 2]])
    assert not any(_inside(empty, h)[0] for h in m.hulls)
    assert any(_inside(floor, h)[0] for h in m.hulls)


def test_mug_handle_on_plus_x(models):
    m = models["mug"]
    v = m.visual_vertices
    # The far +x part of the mug is the handle: a narrow bar in y, away from the rim.
    far = v[v[:, 0] > v[:, 0].max() - 0.01]
    assert np.ptp(far[:, 1]) < 0.016
    assert far[:, 2].max() < m.extents[2] - 0.005


@pytest.mark.parametrize("name", NAMES)
def test_mesh_hash_deterministic_and_distinct(models, name):
    again = objects.load_object(objects.default_config(name))
    assert again.mesh_hash == models[name].mesh_hash
    assert len({models[n].mesh_hash for n in NAMES}) == len(NAMES)
    for a, b in zip(again.hulls, models[name].hulls, strict=True):
        np.testing.assert_array_equal(a, b)


def test_scale_and_euler_apply_to_stand_in():
    cfg = objects.default_config("cracker_box")
    big = objects.load_object(dataclasses.replace(cfg, scale=2.0))
    np.testing.assert_allclose(big.extents, 2 * np.array(YCB_SIZE["cracker_box"]), atol=1e-12)
    lying = objects.load_object(dataclasses.replace(cfg, euler=(np.pi / 2, 0.0, 0.0)))
    np.testing.assert_allclose(lying.extents, (0.060, 0.210, 0.158), atol=1e-12)
    assert lying.visual_vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)


def test_model_arrays_are_read_only(models):
    m = models["cracker_box"]
    for a in (m.hulls[0], m.visual_vertices, m.visual_faces, m.extents, m.T_og):
        assert not a.flags.writeable


# --- configs and default grasps ------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_default_config_round_trips_with_yaml(name):
    path = importlib.resources.files("taskpose_mjx.conf") / "object" / f"{name}.yaml"
    raw = yaml.safe_load(path.read_text())
    cfg = objects.default_config(name)
    assert objects.config_from_dict(raw) == cfg
    assert set(raw) == {f.name for f in dataclasses.fields(objects.ObjectConfig)}
    # asdict is JSON-safe and says exactly what the yaml says.
    assert json.loads(json.dumps(dataclasses.asdict(cfg))) == raw
    assert raw["mesh"] is None and raw["name"] == name


@pytest.mark.parametrize("name", NAMES)
def test_default_grasp_is_top_down_near_the_top(models, name):
    m = models[name]
    T = m.T_og
    np.testing.assert_allclose(T, objects.default_config(name).grasp.matrix())
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    # Tool z points down; the bowl's rim grasp leans 15 deg to lie flat on its sloping wall.
    tilt = {"bowl": 15.0}.get(name, 0.0)
    assert np.degrees(np.arccos(-T[2, 2])) == pytest.approx(tilt, abs=1e-9)
    depth = m.extents[2] - T[2, 3]
    assert 0.010 <= depth <= 0.040, "pads (about 38 mm long) hold the top part"


@pytest.mark.parametrize("name", ["cracker_box", "mustard_bottle", "bleach_cleanser"])
def test_solid_grasp_closes_across_thinnest_side(models, name):
    m = models[name]
    closing = m.T_og[:3, 1]
    thin = int(np.argmin(m.extents[:2]))
    assert abs(closing[thin]) == pytest.approx(1.0)
    # Widest hull section along the closing axis over the pads' length (38 mm).
    width = 0.0
    for z in m.T_og[2, 3] + np.linspace(-0.019, 0.019, 9):
        for h in m.hulls:
            sec = trimesh.convex.convex_hull(h).section([0.0, 0.0, 1.0], [0.0, 0.0, z])
            if sec is not None:
                width = max(width, np.ptp(sec.vertices @ closing))
    assert 0.04 < width < STROKE - 0.02
    assert any(_inside(m.T_og[None, :3, 3], h)[0] for h in m.hulls)


@pytest.mark.parametrize("name", ["bowl", "mug"])
def test_rim_grasp_straddles_the_wall(models, name):
    """The TCP lies inside a wall hull, and the closing axis is radial."""
    m = models[name]
    tcp = m.T_og[:3, 3]
    assert any(_inside(tcp[None], h)[0] for h in m.hulls[1:])
    axis_x = -0.0123 if name == "mug" else 0.0
    radial = (tcp - [axis_x, 0.0, tcp[2]]) / np.linalg.norm(tcp[:2] - [axis_x, 0.0])
    closing = m.T_og[:3, 1]
    # Radial in plan view (the bowl's grasp tilts it in the vertical plane through the axis).
    assert abs(closing[:2] @ radial[:2]) / np.linalg.norm(closing[:2]) == pytest.approx(1.0)


def test_grasp_pose_matrix_matches_scipy():
    g = objects.GraspPose((0.1, -0.2, 0.3), (0.3, -0.4, 1.2))
    T = g.matrix()
    R = Rotation.from_euler("xyz", [0.3, -0.4, 1.2]).as_matrix()
    Rz, Ry, Rx = (
        Rotation.from_euler(a, v).as_matrix() for a, v in zip("zyx", (1.2, -0.4, 0.3), strict=True)
    )
    np.testing.assert_allclose(T[:3, :3], R)
    np.testing.assert_allclose(R, Rz @ Ry @ Rx)  # extrinsic 'xyz' as DESIGN.md defines it
    np.testing.assert_allclose(T[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


# --- bad inputs ----------------------------------------------------------------------------------


def test_unknown_object_name_lists_known():
    with pytest.raises(ValueError, match="known objects are cracker_box, mustard_bottle"):
        objects.default_config("teapot")
    raw = dataclasses.asdict(objects.default_config("mug"))
    with pytest.raises(ValueError, match="teapot.*cracker_box"):
        objects.config_from_dict({**raw, "name": "teapot"})


def test_unknown_and_missing_keys_are_named():
    raw = dataclasses.asdict(objects.default_config("mug"))
    with pytest.raises(ValueError, match="unknown key.*colour"):
        objects.config_from_dict({**raw, "colour": "red"})
    with pytest.raises(ValueError, match="object.grasp.*quat"):
        objects.config_from_dict({**raw, "grasp": {**raw["grasp"], "quat": [1, 0, 0, 0]}})
    with pytest.raises(ValueError, match="object.coacd.*max_hull"):
        objects.config_from_dict({**raw, "coacd": {**raw["coacd"], "max_hull": 3}})
    with pytest.raises(ValueError, match="missing key.*mass"):
        objects.config_from_dict({k: v for k, v in raw.items() if k != "mass"})


@pytest.mark.parametrize(
    "change, match",
    [
        ({"mass": 0.0}, "mass must be positive"),
        ({"mass": -1.0}, "mass must be positive"),
        ({"scale": 0.0}, "scale must be positive"),
        ({"friction": 0.0}, "friction must be positive"),
        ({"euler": [0.0, 1.0]}, "euler must be 3"),
        ({"grasp": {"pos": [0, 0, "x"], "euler": [0, 0, 0]}}, "grasp.pos"),
        ({"coacd": {"max_hull_vertices": 3}}, "max_hull_vertices"),
        ({"coacd": {"max_hulls": 2.5}}, "max_hulls must be an integer"),
        ({"mass": "heavy"}, "mass must be a number"),
        ({"grasp": [0, 0, 0]}, "grasp must be a mapping"),
    ],
)
def test_bad_values_raise(change, match):
    raw = dataclasses.asdict(objects.default_config("cracker_box"))
    with pytest.raises(ValueError, match=match):
        objects.config_from_dict({**raw, **change})


def test_missing_mesh_file_raises(tmp_path):
    cfg = dataclasses.replace(objects.default_config("mug"), mesh=str(tmp_path / "nope.obj"))
    with pytest.raises(ValueError, match="mesh file not found.*nope.obj"):
        objects.load_object(cfg, cache_dir=tmp_path)


def test_unreadable_mesh_raises(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not a mesh\n")
    cfg = dataclasses.replace(objects.default_config("mug"), mesh=str(bad))
    with pytest.raises(ValueError, match="bad.obj"):
        objects.load_object(cfg, cache_dir=tmp_path)


# --- hull reduction and the CoACD cache ----------------------------------------------------------


def test_reduce_hull_caps_vertices_inside_original():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    out = objects.meshes.reduce_hull(pts, 16)
    assert len(out) <= 16
    assert all(np.any(np.all(pts == p, axis=1)) for p in out)  # a subset of the input
    assert np.all(_inside(out, pts, tol=1e-9))
    assert ConvexHull(out).volume > 0.5 * ConvexHull(pts).volume
    small = pts[:6]
    assert len(objects.meshes.reduce_hull(small, 48)) == len(ConvexHull(small).vertices)


def test_coacd_hulls_cached_and_reused(tmp_path, monkeypatch):
    import coacd

    mesh = _l_prism(tmp_path / "l.obj")
    cache = tmp_path / "cache"
    first = objects.load_object(_l_config(mesh), cache_dir=cache)
    assert 2 <= len(first.hulls) <= 4  # concave: needs more than one hull
    assert first.mesh_hash == hashlib.sha256(mesh.read_bytes()).hexdigest()
    np.testing.assert_allclose(first.extents, (0.06, 0.06, 0.02), atol=1e-12)
    lo, hi = first.visual_vertices.min(0), first.visual_vertices.max(0)
    for h in first.hulls:
        assert np.all(h >= lo - 1e-3) and np.all(h <= hi + 1e-3)
    assert [p.suffix for p in cache.iterdir()] == [".npz"]  # no temp file left behind

    def no_decomposition(*args, **kwargs):
        raise AssertionError("CoACD ran although the result was cached")

    monkeypatch.setattr(coacd, "run_coacd", no_decomposition)
    second = objects.load_object(_l_config(mesh), cache_dir=cache)
    for a, b in zip(first.hulls, second.hulls, strict=True):
        np.testing.assert_array_equal(a, b)
    # Another parameter set, scale or orientation is another cache entry.
    for cfg in (
        _l_config(mesh, threshold=0.1),
        dataclasses.replace(_l_config(mesh), scale=2.0),
        dataclasses.replace(_l_config(mesh), euler=(0.0, 0.0, 0.5)),
    ):
        with pytest.raises(AssertionError, match="CoACD ran"):
            objects.load_object(cfg, cache_dir=cache)


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("TASKPOSE_CACHE", str(tmp_path / "env"))
    assert objects.coacd.default_cache_dir() == tmp_path / "env"
    monkeypatch.delenv("TASKPOSE_CACHE")
    assert objects.coacd.default_cache_dir() == Path.home() / ".cache" / "taskpose_mjx" / "coacd"


def test_corrupt_cache_file_is_recomputed(tmp_path):
    mesh = _l_prism(tmp_path / "l.obj")
    cfg = _l_config(mesh)
    cache = tmp_path / "cache"
    cache.mkdir()
    key = objects.coacd.cache_key(hashlib.sha256(mesh.read_bytes()).hexdigest(), cfg)
    (cache / f"{key}.npz").write_bytes(b"garbage")
    model = objects.load_object(cfg, cache_dir=cache)
    assert len(model.hulls) >= 2
    with np.load(cache / f"{key}.npz") as z:
        assert z["offsets"][-1] == sum(len(h) for h in model.hulls)


# --- real YCB meshes -----------------------------------------------------------------------------


@needs_ycb
@pytest.mark.parametrize("name", NAMES)
def test_real_mesh_recentred_close_to_stand_in(models, name):
    cfg = _real_config(name)
    v, f, mesh_hash = objects.load_mesh(cfg)
    lo, hi = v.min(0), v.max(0)
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose((lo + hi)[:2], 0.0, atol=1e-12)
    assert mesh_hash == hashlib.sha256(Path(cfg.mesh).read_bytes()).hexdigest()
    assert len(f) > 10_000
    # The scanned cracker box bulges by 12 mm across its thin side; the rest agree within 4 mm.
    atol = np.array([0.013, 0.007, 0.004]) if name == "cracker_box" else 0.004
    diff = (hi - lo) - models[name].extents
    assert np.all(np.abs(diff) <= atol), f"real minus stand-in extents {diff}"


@needs_ycb
def test_real_mesh_euler_then_scale():
    cfg = _real_config("cracker_box")
    v0, _, _ = objects.load_mesh(cfg)
    v1, _, _ = objects.load_mesh(dataclasses.replace(cfg, euler=(np.pi / 2, 0, 0), scale=0.5))
    e0, e1 = np.ptp(v0, axis=0), np.ptp(v1, axis=0)
    np.testing.assert_allclose(e1, 0.5 * e0[[0, 2, 1]], atol=1e-9)


@pytest.mark.slow  # CoACD on five real meshes: 22 s to 11 min each at load 12
@needs_ycb
@pytest.mark.parametrize("name", NAMES)
def test_real_mesh_coacd_hulls(name, tmp_path):
    cfg = _real_config(name)
    m = objects.load_object(cfg, cache_dir=tmp_path)
    assert 1 <= len(m.hulls) <= cfg.coacd.max_hulls
    lo, hi = m.visual_vertices.min(0), m.visual_vertices.max(0)
    for h in m.hulls:
        assert 4 <= len(h) <= cfg.coacd.max_hull_vertices
        assert len(ConvexHull(h).vertices) == len(h)
        assert np.all(h >= lo - 0.002) and np.all(h <= hi + 0.002)
    # The hulls reach the mesh's base, so the object rests where its frame says (z = 0).
    all_vertices = np.concatenate(m.hulls)
    assert all_vertices[:, 2].min() == pytest.approx(0.0, abs=0.0015)
    np.testing.assert_allclose(all_vertices.max(0), hi, atol=0.003)
    np.testing.assert_allclose(all_vertices.min(0), lo, atol=0.003)
    # The hulls cover the mesh: most surface samples lie in some hull.
    pts = trimesh.Trimesh(m.visual_vertices, m.visual_faces).sample(2000, seed=0)
    outside = np.min([_plane_distance(pts, h) for h in m.hulls], axis=0)
    assert np.mean(outside < 0.003) > 0.9


@pytest.mark.parametrize("name", NAMES)
def test_stand_in_rests_upright_in_native_mujoco(models, name):
    """Dropped 1 mm onto a plane, each stand-in settles on z = 0 without tipping."""
    import mujoco

    m = models[name]
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.1])
    body = spec.worldbody.add_body(name="object", pos=[0.0, 0.0, 0.001])
    body.add_freejoint()
    volumes = [ConvexHull(h).volume for h in m.hulls]
    for i, h in enumerate(m.hulls):
        spec.add_mesh(name=f"hull_{i}", uservert=h.ravel().tolist())
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"hull_{i}",
            mass=m.mass * volumes[i] / sum(volumes),
            friction=[m.friction, 0.005, 0.0001],
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=500)
    assert data.qpos[2] == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(data.qpos[:2], 0.0, atol=1e-3)
    tilt = 2 * np.degrees(np.arccos(min(1.0, abs(data.qpos[3]))))
    assert tilt < 1.0
    assert model.body_mass[1] == pytest.approx(m.mass)
