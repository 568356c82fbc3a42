"""The grasp scene: gripper geometry, collision filtering, object mass and rest, physics options."""

import itertools

import mujoco
import numpy as np
import pytest

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import grippers, objects
from taskpose_mjx.sim.scenes import grasp as scene
from taskpose_mjx.sim.scenes.grasp import GripperConfig, SimConfig

OBJECTS = ("cracker_box", "mustard_bottle", "bleach_cleanser", "bowl", "mug")
GRIPPER = grippers.gripper("2f85")


@pytest.fixture(scope="module")
def box_model():
    obj = objects.load_object(objects.default_config("cracker_box"))
    return obj, scene.build_model(obj, GripperConfig(), SimConfig())


def _geom_box(m, name):
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
    return g, m.geom_size[g]


def test_gripper_geometry_is_2f85_class(box_model):
    _, m = box_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    (gl, size_l), (gr, _) = _geom_box(m, "left_pad"), _geom_box(m, "right_pad")
    # Open: 85 mm between the pads' inner faces, pads 22 mm wide, the tool origin midway.
    inner = d.geom_xpos[gl][1] - size_l[1] - (d.geom_xpos[gr][1] + size_l[1])
    assert inner == pytest.approx(GRIPPER.stroke, abs=1e-9)
    assert 2 * size_l[0] == pytest.approx(GRIPPER.pad_width) == pytest.approx(0.022)
    tcp = d.site_xpos[scene.scene_index(m, GRIPPER).tcp_site]
    np.testing.assert_allclose((d.geom_xpos[gl] + d.geom_xpos[gr]) / 2, tcp, atol=1e-12)
    # Closing the joints fully brings the inner faces together.
    idx = scene.scene_index(m, GRIPPER)
    for a in idx.finger_actuators:
        jnt = m.actuator_trnid[a, 0]
        assert m.jnt_range[jnt, 1] == pytest.approx(GRIPPER.stroke / 2)


def test_only_table_object_gripper_pairs_collide(box_model):
    _, m = box_model
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GRIPPER.hand_body)
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, scene.OBJECT_BODY)

    def part(g):
        root = m.body_rootid[m.geom_bodyid[g]]
        return {0: "table", hand: "gripper", obj: "object"}[root]

    pairs = set()
    for a, b in itertools.combinations(range(m.ngeom), 2):
        if (m.geom_contype[a] & m.geom_conaffinity[b]) or (
            m.geom_contype[b] & m.geom_conaffinity[a]
        ):
            pairs.add(frozenset((part(a), part(b))))
    assert pairs == {
        frozenset(("table", "object")),
        frozenset(("table", "gripper")),
        frozenset(("object", "gripper")),
    }


@pytest.mark.parametrize("name", OBJECTS)
def test_object_mass_and_rest(name):
    cfg = objects.default_config(name)
    obj = objects.load_object(cfg)
    m = scene.build_model(obj, GripperConfig(), SimConfig())
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, scene.OBJECT_BODY)
    assert m.body_subtreemass[body] == pytest.approx(cfg.mass)
    assert m.ngeom - 7 == len(obj.hulls)  # table, 6 gripper geoms, one geom per hull
    # Left alone, the object stays where the rollout places it (settles by far less than a mm).
    assert scene.settle_drift(m, scene.scene_index(m, GRIPPER)) < 2e-4


def test_physics_options_come_from_the_sim_config(box_model):
    obj, _ = box_model
    sim = SimConfig(
        timestep=0.002, iterations=5, ls_iterations=3, solver="cg", cone="elliptic", impratio=7.0
    )
    m = scene.build_model(obj, GripperConfig(grip_force=30.0), sim)
    assert m.opt.timestep == 0.002 and m.opt.iterations == 5 and m.opt.ls_iterations == 3
    assert m.opt.impratio == 7.0
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_CG
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    np.testing.assert_allclose(m.actuator_forcerange, [[-30, 30], [-30, 30]])


def test_gripper_corners_match_mujoco_penetration(box_model):
    """The analytic table check agrees with MuJoCo's own collision detection at random poses."""
    _, m = box_model
    idx = scene.scene_index(m, GRIPPER)
    corners = scene.gripper_corners(m, idx)
    assert corners.shape == (24, 3)  # palm and two pads
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GRIPPER.hand_body)
    seen = set()
    for _ in range(200):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        pos = np.array([0.3, 0.3, rng.uniform(-0.03, 0.12)])  # away from the object
        d.qpos[idx.hand_qpos : idx.hand_qpos + 7] = [*pos, *quat]
        mujoco.mj_forward(m, d)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        analytic = bool(np.min(pos[2] + corners @ rot.reshape(3, 3)[2]) < 0)
        on_hand = m.body_rootid[m.geom_bodyid[d.contact.geom]] == hand
        with_table = (d.contact.geom == table).any(axis=1) & on_hand.any(axis=1)
        contacts = d.contact.dist[with_table]
        assert analytic == (len(contacts) > 0 and min(contacts) < 0)
        seen.add(analytic)
    assert seen == {True, False}


@pytest.mark.parametrize(
    "field,value",
    [
        ("timestep", -0.001),
        ("iterations", 0),
        ("solver", "pgs"),
        ("impl", "cuda"),
        ("workers", -1),
        ("impratio", 0.0),
    ],
)
def test_bad_sim_values_raise(field, value):
    with pytest.raises(ValueError, match=field):
        SimConfig(**{field: value})


def test_bad_gripper_values_raise():
    with pytest.raises(ValueError, match="grip_force"):
        GripperConfig(grip_force=0.0)


def test_auto_impl_is_resolved_where_the_simulator_is_made(tmp_path, monkeypatch):
    """The config keeps `auto`; the simulator, its metadata and the store's hash name the MJX
    implementation that runs, so that jax and warp never resume each other's maps."""
    import dataclasses

    import jax

    from taskpose_mjx.core import acceptance_map
    from taskpose_mjx.sim.sweep import outcome_config
    from taskpose_mjx.sim.tasks import grasp, grasp_mjx

    assert SimConfig(impl="auto").impl == "auto"
    auto = grasp.default_config("cracker_box")
    assert auto.sim.backend == "mjx" and auto.sim.impl == "auto"

    def with_impl(impl):
        return dataclasses.replace(auto, sim=dataclasses.replace(auto.sim, impl=impl))

    here = "jax" if jax.default_backend() != "gpu" else grasp_mjx.resolve_impl("auto")
    assert grasp.resolve_config(auto) == with_impl(here)
    sim = grasp.make_simulator(
        dataclasses.replace(auto, sim=dataclasses.replace(auto.sim, batch_size=2))
    )
    assert sim.config.sim.impl == here and sim.metadata()["sim"]["impl"] == here
    native = dataclasses.replace(auto, sim=dataclasses.replace(auto.sim, backend="native"))
    assert grasp.resolve_config(native) is native  # impl means nothing natively

    grid = ErrorGrid((0.0, 0.0, 0.0), 0.01, (0.0, 0.0, 0.0), 0.1)
    store = tmp_path / "m.zarr"
    jax_config = outcome_config(grid, grasp.resolve_config(with_impl("jax")))
    acceptance_map.create_or_resume(store, grid, jax_config, {})
    assert acceptance_map.check_resumable(store, outcome_config(grid, grasp.resolve_config(auto)))
    # On a machine where auto picks warp, the same config is refused by the jax store.
    monkeypatch.setattr(grasp_mjx, "resolve_impl", lambda impl: "warp")
    warp_config = outcome_config(grid, grasp.resolve_config(auto))
    assert warp_config["task"]["sim"]["impl"] == "warp"
    with pytest.raises(acceptance_map.AcceptanceMapError, match=r"sim\.impl: \"jax\" -> \"warp\""):
        acceptance_map.check_resumable(store, warp_config)
