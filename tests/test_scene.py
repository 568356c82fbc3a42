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
SIM = SimConfig(timestep=scene.DEFAULT_TIMESTEP)  # a scene needs a step; a task config names one


@pytest.fixture(scope="module")
def box_model():
    obj = objects.load_object(objects.default_config("cracker_box"))
    return obj, scene.build_model(obj, GripperConfig(), SIM)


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
    # Closing the joints fully brings the inner faces together; one servo drives both through the
    # grip tendon (the sum of the travels), and an equality couples them.
    idx = scene.scene_index(m, GRIPPER)
    assert m.actuator_trntype[idx.grip_actuator] == mujoco.mjtTrn.mjTRN_TENDON
    tendon = m.actuator_trnid[idx.grip_actuator, 0]
    joints = m.wrap_objid[m.tendon_adr[tendon] : m.tendon_adr[tendon] + m.tendon_num[tendon]]
    assert len(joints) == 2
    for jnt in joints:
        assert m.jnt_range[jnt, 1] == pytest.approx(GRIPPER.stroke / 2)
    assert m.eq_type.tolist() == [mujoco.mjtEq.mjEQ_JOINT]
    assert sorted([m.eq_obj1id[0], m.eq_obj2id[0]]) == sorted(joints.tolist())
    # The bumps (the pads' contact surface) lie in the pads' inner faces.
    for side, pad in (("left", gl), ("right", gr)):
        for i in range(4):
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_bump_{i}")
            inner = abs(d.geom_xpos[b][1]) - m.geom_size[b][0]
            assert inner == pytest.approx(abs(d.geom_xpos[pad][1]) - size_l[1], abs=1e-9)


def test_only_table_object_gripper_pairs_collide(box_model):
    """Automatic contacts: table-object, table-gripper, object-palm; the pads meet the object only
    through explicit pairs (never both, which would double the contact) with the rubber's
    friction."""
    obj_model, m = box_model
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GRIPPER.hand_body)
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, scene.OBJECT_BODY)

    def part(g):
        root = m.body_rootid[m.geom_bodyid[g]]
        return {0: "table", hand: "gripper", obj: "object"}[root]

    bumps = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in GRIPPER.pad_geoms}
    pairs = set()
    for a, b in itertools.combinations(range(m.ngeom), 2):
        if (m.geom_contype[a] & m.geom_conaffinity[b]) or (
            m.geom_contype[b] & m.geom_conaffinity[a]
        ):
            pairs.add(frozenset((part(a), part(b))))
            if {part(a), part(b)} == {"object", "gripper"}:
                assert not {a, b} & bumps
    assert pairs == {
        frozenset(("table", "object")),
        frozenset(("table", "gripper")),
        frozenset(("object", "gripper")),
    }
    assert m.npair == len(GRIPPER.pad_geoms) * len(obj_model.hulls)
    assert set(m.pair_geom1) == bumps
    np.testing.assert_allclose(m.pair_friction[:, 0], GripperConfig().pad_friction)
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert m.geom_priority[table] > m.geom_priority[m.pair_geom2].max()  # the table's friction


@pytest.mark.parametrize("name", OBJECTS)
def test_object_mass_and_rest(name):
    cfg = objects.default_config(name)
    obj = objects.load_object(cfg)
    m = scene.build_model(obj, GripperConfig(), SIM)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, scene.OBJECT_BODY)
    assert m.body_subtreemass[body] == pytest.approx(cfg.mass)
    assert m.ngeom - 15 == len(obj.hulls)  # table, 14 gripper geoms, one geom per hull
    # Left alone, the object stays where the rollout places it (settles by far less than a mm).
    assert scene.settle_drift(m, scene.scene_index(m, GRIPPER)) < 2e-4


def test_physics_options_come_from_the_sim_config(box_model):
    obj, _ = box_model
    sim = SimConfig(
        timestep=0.002, iterations=5, ls_iterations=3, solver="cg", cone="elliptic", impratio=7.0
    )
    gripper = GripperConfig(grip_force=30.0, arm_force=120.0, arm_torque=8.0, stop_torque=5.0)
    m = scene.build_model(obj, gripper, sim)
    assert m.opt.timestep == 0.002 and m.opt.iterations == 5 and m.opt.ls_iterations == 3
    assert m.opt.impratio == 7.0
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_CG
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    np.testing.assert_allclose(
        m.actuator_forcerange, [[-120, 120]] * 3 + [[-8, 8]] * 3 + [[-30, 30]]
    )
    np.testing.assert_allclose(m.pair_solref[:, 0], sim.contact_timeconst)


def test_gripper_corners_match_mujoco_penetration(box_model):
    """The analytic table check agrees with MuJoCo's own collision detection at random poses."""
    _, m = box_model
    idx = scene.scene_index(m, GRIPPER)
    corners, radii = scene.gripper_corners(m, scene.scene_index(m, GRIPPER))
    assert corners.shape == (16, 3) and radii.shape == (16,)  # palm corners and eight bumps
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
        analytic = bool(np.min(pos[2] + corners @ rot.reshape(3, 3)[2] - radii) < 0)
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


def test_a_scene_without_a_timestep_is_refused(box_model):
    """SimConfig's timestep None means the object's, which only a task config can take."""
    obj, _ = box_model
    with pytest.raises(ValueError, match="sim.timestep is None"):
        scene.build_model(obj, GripperConfig(), SimConfig())
    with pytest.raises(ValueError, match="twice sim.timestep"):
        SimConfig(timestep=0.006)  # contact_timeconst 10 ms < 2 steps


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"grip_force": 0.0}, "grip_force"),
        ({"grip_force": 300.0}, "20-235"),
        ({"close_speed": 0.3}, "close_speed"),
        ({"stop_force": 200.0}, "stop_force"),
    ],
)
def test_bad_gripper_values_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        GripperConfig(**kw)


def _free_hand(m, pos, quat):
    """Data with the hand and the wrist target at (pos, quat), the object far away."""
    d = mujoco.MjData(m)
    idx = scene.scene_index(m, GRIPPER)
    d.qpos[idx.hand_qpos : idx.hand_qpos + 7] = [*pos, *quat]
    d.mocap_pos[idx.wrist_mocap], d.mocap_quat[idx.wrist_mocap] = pos, quat
    d.qpos[idx.object_qpos : idx.object_qpos + 3] = [1.0, 1.0, 0.0]
    return d, idx


@pytest.mark.parametrize("axis", range(6))
def test_wrist_is_stiff_in_six_directions_up_to_the_arm_limits(box_model, axis):
    """A steady wrench on the hand moves it by wrench / stiffness along each of the six tool
    axes; past the arm's force (torque) limit the wrist gives way."""
    _, m = box_model
    g = GripperConfig()
    quat = np.array([0.0, 1.0, 0.0, 0.0])  # tool z down
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GRIPPER.hand_body)
    stiffness, limit = (g.arm_kp, g.arm_force) if axis < 3 else (g.arm_kp_rot, g.arm_torque)
    moved, speed = [], []
    for load in (0.5 * limit, 1.5 * limit):
        d, idx = _free_hand(m, np.array([0.2, 0.2, 0.4]), quat)
        wrench = np.zeros(6)
        wrench[axis % 3 + (0 if axis < 3 else 3)] = -load  # along -z: away from the table
        for _ in range(300):
            # A wrench at the tool origin, given in the tool frame.
            d.xfrc_applied[hand, :3] = rot @ wrench[:3]
            d.xfrc_applied[hand, 3:] = rot @ wrench[3:]
            # xfrc acts at the body's centre of mass: move the force from the tool origin there.
            lever = d.site_xpos[idx.tcp_site] - d.xipos[hand]
            d.xfrc_applied[hand, 3:] += np.cross(lever, d.xfrc_applied[hand, :3])
            mujoco.mj_step(m, d)
        if axis < 3:
            moved.append(-(rot.T @ (d.site_xpos[idx.tcp_site] - [0.2, 0.2, 0.4]))[axis])
        else:
            err = np.zeros(3)
            q = np.zeros(4)
            mujoco.mju_mat2Quat(q, d.site_xmat[idx.tcp_site])
            mujoco.mju_subQuat(err, q, quat)
            moved.append(-err[axis - 3])
        speed.append(np.abs(d.qvel[idx.hand_qpos : idx.hand_qpos + 6]).max())
    assert moved[0] == pytest.approx(0.5 * limit / stiffness, rel=0.05)
    assert speed[0] < 1e-3 and speed[1] > 0.5  # beyond the limit nothing holds it


def test_pads_close_at_the_2f85_speed_and_stay_coupled(box_model):
    """With nothing between them, the pads close no faster than the gripper's closing speed and
    move together."""
    _, m = box_model
    g = GripperConfig()
    d, idx = _free_hand(m, np.array([0.2, 0.2, 0.4]), np.array([0.0, 1.0, 0.0, 0.0]))
    from taskpose_mjx.sim.tasks import grasp

    sched = grasp.schedule(grasp.TaskConfig(), g, m.opt.timestep)
    tendon = m.actuator_trnid[idx.grip_actuator, 0]
    speeds, gaps = [], []
    for k in range(sched.steps):
        d.ctrl[idx.grip_actuator] = sched.grip[k]
        mujoco.mj_step(m, d)
        speeds.append(d.ten_velocity[tendon])
        gaps.append(abs(d.qpos[7] - d.qpos[8]))
    assert 0.9 * g.close_speed < max(speeds) <= g.close_speed * 1.02
    assert max(gaps) < 2e-4


def test_auto_impl_is_resolved_where_the_simulator_is_made(tmp_path, monkeypatch):
    """The config keeps `auto`; the simulator, its metadata and the store's hash name the MJX
    implementation that runs, so that jax and warp never resume each other's maps."""
    import dataclasses

    import jax

    from taskpose_mjx.core import acceptance_map
    from taskpose_mjx.sim import backends
    from taskpose_mjx.sim.sweep import outcome_config
    from taskpose_mjx.sim.tasks import grasp

    assert SimConfig(impl="auto").impl == "auto"
    default = grasp.default_config("cracker_box")
    assert default.sim.backend == "auto" and default.sim.impl == "auto"
    auto = dataclasses.replace(default, sim=dataclasses.replace(default.sim, backend="mjx"))

    def with_impl(impl):
        return dataclasses.replace(auto, sim=dataclasses.replace(auto.sim, impl=impl))

    here = "jax" if jax.default_backend() != "gpu" else backends.resolve("mjx", "auto")[1]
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
    monkeypatch.setattr(backends, "resolve", lambda backend, impl: ("mjx", "warp"))
    warp_config = outcome_config(grid, grasp.resolve_config(auto))
    assert warp_config["task"]["sim"]["impl"] == "warp"
    with pytest.raises(acceptance_map.AcceptanceMapError, match=r"sim\.impl: \"jax\" -> \"warp\""):
        acceptance_map.check_resumable(store, warp_config)
