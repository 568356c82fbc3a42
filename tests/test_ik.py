"""Tests of the IK task: FK against native MuJoCo, DLS against the closed-form UR5e IK, outcomes."""

import dataclasses
import importlib.resources
import subprocess
import sys

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from taskpose_mjx import open_acceptance
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import tasks
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.tasks import ik
from taskpose_mjx.sim.tasks.ik import closed_form, collision, kinematics, solver


@pytest.fixture(scope="module")
def model():
    return robot.build_model()


@pytest.fixture(scope="module")
def params(model):
    return ik.rollout_params(ik.default_config("mug"), model)


def test_closed_form_matches_mujoco_and_finds_the_configuration(model, params):
    d = mujoco.MjData(model)
    mount, flange = model.site("mount").id, model.site("flange").id
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        d.qpos[:] = 0.0
        d.qpos[params.index.arm_qpos : params.index.arm_qpos + 6] = q
        mujoco.mj_kinematics(model, d)
        T_wm, T_wf = np.eye(4), np.eye(4)
        T_wm[:3, :3], T_wm[:3, 3] = d.site_xmat[mount].reshape(3, 3), d.site_xpos[mount]
        T_wf[:3, :3], T_wf[:3, 3] = d.site_xmat[flange].reshape(3, 3), d.site_xpos[flange]
        T06 = np.linalg.inv(T_wm) @ T_wf
        np.testing.assert_allclose(closed_form.forward(q), T06, atol=1e-9)
        sols = closed_form.inverse(T06)
        assert 1 <= len(sols) <= 8
        assert min(np.abs(np.angle(np.exp(1j * (s - q)))).max() for s in sols) < 1e-6


def test_forward_matches_native_mujoco(model, params):
    d = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    fk = jax.jit(kinematics.forward)
    for _ in range(20):
        base, q = rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 6)
        d.qpos[:3], d.qpos[3:] = base, q
        mujoco.mj_kinematics(model, d)
        frames, tcp = fk(jp.asarray(base, jp.float32), jp.asarray(q, jp.float32), params)
        t = params.index.tcp_site
        np.testing.assert_allclose(tcp[:3, 3], d.site_xpos[t], atol=1e-5)
        np.testing.assert_allclose(tcp[:3, :3].ravel(), d.site_xmat[t], atol=1e-5)
        bodies = [model.jnt_bodyid[j] for j in params.index.arm_joints]
        np.testing.assert_allclose(frames[:, :3, 3], d.xpos[bodies], atol=1e-5)


def test_dls_agrees_with_closed_form_on_random_targets(model, params):
    """300 targets: 150 flange poses of random joint angles, 150 random poses (most unreachable)."""
    rng = np.random.default_rng(0)
    flanges = []
    for i in range(300):
        if i % 2 == 0:
            flanges.append(closed_form.forward(rng.uniform(-np.pi, np.pi, 6)))
        else:
            T = np.eye(4)
            T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            T[:3, 3] = rng.uniform([-1.0, -1.0, -0.6], [1.0, 1.0, 1.1])
            flanges.append(T)
    lower, upper = model.jnt_range[list(params.index.arm_joints)].T
    expected = np.array([closed_form.reachable(T, lower, upper) for T in flanges])
    # The target is the TCP: the flange pose in the world (base at the origin), then the tool.
    T_6t = np.linalg.inv(robot.site_pose(model, "flange")) @ robot.site_pose(model, "tcp")
    targets = np.asarray(params.offsets[0], float) @ np.array(flanges) @ T_6t
    task = params.task

    def reaches(pos, rot):
        q, pos_err, rot_err, _ = solver.solve(jp.zeros(3), pos, rot, params)
        inside = jp.all((q >= params.lower) & (q <= params.upper), axis=-1)
        return jp.any((pos_err <= task.pos_tol) & (rot_err <= task.rot_tol) & inside)

    found = np.asarray(
        jax.jit(jax.vmap(reaches))(
            jp.asarray(targets[:, :3, 3], jp.float32), jp.asarray(targets[:, :3, :3], jp.float32)
        )
    )
    assert expected.sum() >= 100 and (~expected).sum() >= 50  # both kinds well represented
    assert not np.any(found & ~expected), "DLS reached a target the closed form rejects"
    assert np.mean(found == expected) >= 0.99


@pytest.fixture(scope="module")
def codes():
    errors = np.zeros((5, 6))
    errors[1, 0] = 1.5  # the base ends 1.5 m further back: out of reach
    errors[2, 0] = -0.4  # the base ends 0.4 m closer: its front inside the table
    errors[3, 1] = 1.5  # 1.5 m sideways, beside the table: out of reach
    errors[4, 5] = np.pi / 8  # turned about the object: still facing it, 0.65 m away
    return tasks.simulate(ik.default_config("mug"), errors)


def test_zero_error_is_acceptable(codes):
    assert codes[0] == Outcome.SUCCESS


def test_large_translation_error_is_not(codes):
    assert codes[1] == Outcome.FAILURE and codes[3] == Outcome.FAILURE


def test_base_inside_the_table_is_invalid(codes):
    assert codes[2] == Outcome.INVALID


def test_small_rotation_about_the_object_stays_acceptable(codes):
    assert codes[4] == Outcome.SUCCESS


def test_base_pose_is_the_floor_projection(params):
    rng = np.random.default_rng(2)
    errors = np.concatenate([rng.uniform(-0.3, 0.3, (50, 3)), rng.uniform(-3, 3, (50, 3))], 1)
    got = np.asarray(ik.base_pose(errors, params.T_wo, params.T_ob))
    T_wo, T_ob = np.asarray(params.T_wo, float), np.asarray(params.T_ob, float)
    for e, (x, y, yaw) in zip(errors, got, strict=True):
        E = np.eye(4)
        E[:3, :3], E[:3, 3] = Rotation.from_euler("xyz", e[3:]).as_matrix(), e[:3]
        T = T_wo @ np.linalg.inv(E) @ T_ob
        np.testing.assert_allclose([x, y], T[:2, 3], atol=1e-5)
        rz = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")[2]
        assert abs(np.angle(np.exp(1j * (yaw - rz)))) < 1e-4


def test_footprint_collision_against_a_dense_point_check(params):
    """The separating-axis test against a dense point-in-rectangle check."""
    rng = np.random.default_rng(3)
    hb, ht = np.asarray(params.base_half[:2]), np.asarray(params.table_half[:2])
    tc = np.asarray(params.table_pos[:2])
    u, v = np.meshgrid(np.linspace(-1, 1, 60), np.linspace(-1, 1, 60))
    local = np.stack([u.ravel() * hb[0], v.ravel() * hb[1]], 1)
    collides = jax.jit(collision.footprint_collides)
    for _ in range(200):
        base = rng.uniform([-1.2, -1.2, -np.pi], [0.2, 1.2, np.pi])
        c, s = np.cos(base[2]), np.sin(base[2])
        pts = base[:2] + local @ np.array([[c, s], [-s, c]])
        inside = np.all(np.abs(pts - tc) < ht, axis=1).any()
        got = bool(collides(jp.asarray(base, jp.float32), params))
        if inside:
            assert got
        elif got:  # the grid is finite: a miss must be a thin overlap near the rectangle's edge
            margin = np.abs(pts - tc) - ht
            assert margin.max(axis=1).min() < 2.5 * hb.max() / 59


def test_links_collide_with_the_table_and_the_base(params):
    base = jp.asarray([-0.65, 0.0, 0.0])  # the selected base pose of the mug
    cases = [
        (solver.HOME, False),
        ((0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0), False),  # the arm straight up
        ((np.pi, 0.0, 0.0, 0.0, 0.0, 0.0), True),  # stretched forward below the table top
        ((0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0), True),  # the upper arm down through the base
    ]
    for q, expected in cases:
        frames, _ = kinematics.forward(base, jp.asarray(q, jp.float32), params)
        assert bool(collision.links_collide(base, frames, params)) == expected, q


def test_config_from_dict_takes_the_ik_sim_node_and_refuses_others():
    obj = dataclasses.asdict(ik.default_config("mug").object)
    ik_sim = yaml.safe_load(
        (importlib.resources.files("taskpose_mjx.conf") / "sim" / "ik.yaml").read_text()
    )
    cfg = ik.config_from_dict({"task": {}, "object": obj, "gripper": {}, "sim": ik_sim})
    assert cfg == ik.default_config("mug") and cfg.sim.backend == "jax"
    assert ik.config_from_dict({"object": obj, "sim": {"batch_size": 64}}).sim.batch_size == 64
    with pytest.raises(ValueError, match="restrats"):
        ik.config_from_dict({"task": {"restrats": 4}, "object": obj})
    grasp_sim = {"backend": "mjx", "impl": "auto", "batch_size": 64, "timestep": 0.004}
    with pytest.raises(ValueError, match=r"unknown sim config keys: \['impl', 'timestep'\]"):
        ik.config_from_dict({"object": obj, "sim": grasp_sim})
    with pytest.raises(ValueError, match="kinematics in JAX: sim.backend must be 'jax'"):
        ik.config_from_dict({"object": obj, "sim": {"backend": "native"}})


# Two compilations.
@pytest.mark.slow  # 22 s on two idle cores
def test_taskpose_sweep_task_ik_end_to_end(tmp_path):
    """`taskpose-sweep task=ik object=mug` on a small grid: tx, ty +-10 cm, rz periodic at pi/8."""
    command = [
        sys.executable,
        "-c",
        "from taskpose_mjx.cli import sweep_main; sweep_main()",
        "task=ik",
        "object=mug",
        "grid.t_limits=[0.1,0.1,0]",
        "grid.r_limits=[0,0,3.141592653589793]",
        "sim.batch_size=64",
        "store=ik.zarr",
        "progress=false",
    ]
    proc = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    amap = open_acceptance(tmp_path / "ik.zarr")
    assert amap.grid.shape == (3, 3, 1, 1, 1, 16) and amap.complete == 1.0
    outcome = np.asarray(amap.outcome[...])
    assert set(np.unique(outcome)) <= {Outcome.FAILURE, Outcome.SUCCESS, Outcome.INVALID}
    zero = amap.grid.nearest(np.zeros(6))[0]
    assert outcome.reshape(-1)[int(zero)] == Outcome.SUCCESS
    # The same cells through the simulator in-process give the same codes.
    errors = amap.grid.errors(np.arange(amap.grid.size))
    np.testing.assert_array_equal(tasks.simulate(ik.default_config("mug"), errors), outcome.ravel())
    assert (
        amap.attrs["T_ob"]
        == np.asarray(
            ik.rollout_params(ik.default_config("mug"), robot.build_model()).T_ob, float
        ).tolist()
    )
