"""IK availability at an estimated base pose: configs, the pure batched IK rollout and its outcome codes.

The second task of the seed paper. A mobile manipulator (`assets/ur5e_base.xml`: a UR5e-class arm on
a box-shaped base, beside a table) is driven to the base pose chosen relative to the *estimated*
object, `T_ob`; the grasp `T_og` must then be reached at the *true* object. For an error cell `eps`
the base therefore stands at `inv(eps) @ T_ob` in the true object frame, projected onto the floor
(x, y and the yaw `rz` of the extrinsic 'xyz' Euler angles; the base cannot tilt). The cell is

- INVALID (4) when the base footprint overlaps the table's,
- SUCCESS (2) when damped least squares, from any of `restarts` fixed seeds and within `iterations`
  steps, reaches the grasp within `pos_tol` / `rot_tol`, inside the joint limits and with no link
  capsule touching the table or the base box,
- FAILURE (1) otherwise.

Kinematics are the compiled asset's own chain (`forward`: the bodies' fixed offsets read from the
`MjModel`, one z hinge each, checked against `mj_kinematics` in the tests), written out in JAX: a DLS
loop over `mjx.kinematics` had not finished compiling after ten minutes on the shared 2-core CPU,
this one compiles in about 15 s. The Jacobian is the geometric one from the joints' world axes and
anchors. Link capsules are checked analytically against the table and base boxes (points along each
capsule's axis against the box distance). `rollout` is pure and unbatched; `make_simulator` wraps
it in the batch boundary (`boundary.VmapSimulator`, `jax.jit(jax.vmap(rollout))`).
"""

import dataclasses
import importlib.resources
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.config import check_task_sections, from_dict
from taskpose_mjx.core import se3
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import boundary, objects, tasks
from taskpose_mjx.sim.scenes import grasp as grasp_scene

ASSET = "ur5e_base.xml"
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
# Links checked against the table and the base box; the shoulder sits on the base by design.
LINK_GEOMS = ("upper_arm", "forearm", "wrist_1", "wrist_2", "gripper")
# A ready pose (the first seed): elbow up, tool pointing down over the table in front of the base
# (shoulder_pan = pi turns the arm, which extends along -x at zero, forwards).
HOME = (np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)


@dataclass(frozen=True)
class TaskConfig:
    """The selected base pose, the IK solver and the acceptance tolerances.

    Attributes:
        name: the task's name, `ik`.
        base_pos: (x, y) of the base footprint's centre in the object frame (m): the planar part of
            `T_ob`; its height is the floor's.
        base_yaw: heading of the base in the object frame (rad); 0 faces the object along +x.
        restarts: DLS restarts per cell, from fixed seeds (the first is `HOME`).
        iterations: DLS iterations per restart (a fixed budget, no early exit).
        damping: DLS damping `lambda` of `J^T (J J^T + lambda^2 I)^-1`.
        rot_weight: metres per radian weighting the orientation error against the position error.
        max_step: largest joint step per iteration (rad, the norm over the six joints).
        pos_tol: a solution reaches the grasp within this position error (m) ...
        rot_tol: ... and this orientation error (rad).
        capsule_points: points sampled along each link capsule's axis for the collision check.
        seed: seed of the random restarts' joint angles.
    """

    name: str = "ik"
    base_pos: tuple[float, float] = (-0.65, 0.0)
    base_yaw: float = 0.0
    restarts: int = 8
    iterations: int = 40
    damping: float = 0.05
    rot_weight: float = 0.3
    max_step: float = 0.5
    pos_tol: float = 0.002
    rot_tol: float = 0.02
    capsule_points: int = 9
    seed: int = 0

    def __post_init__(self):
        if self.name != "ik":
            raise ValueError(f"task.name must be 'ik', got {self.name!r}")
        pos = tuple(float(v) for v in self.base_pos)
        if len(pos) != 2 or not all(np.isfinite(pos)):
            raise ValueError(f"task.base_pos must be two finite numbers, got {self.base_pos!r}")
        object.__setattr__(self, "base_pos", pos)
        if not np.isfinite(self.base_yaw):
            raise ValueError(f"task.base_yaw must be finite, got {self.base_yaw}")
        for f in ("restarts", "iterations", "capsule_points"):
            if int(getattr(self, f)) != getattr(self, f) or getattr(self, f) < 1:
                raise ValueError(f"task.{f} must be a positive integer, got {getattr(self, f)}")
        if self.capsule_points < 2:
            raise ValueError("task.capsule_points must be at least 2 (both ends)")
        for f in ("damping", "rot_weight", "max_step", "pos_tol", "rot_tol"):
            if not getattr(self, f) > 0:
                raise ValueError(f"task.{f} must be positive, got {getattr(self, f)}")


@dataclass(frozen=True)
class SimConfig:
    """How the IK runs.

    Attributes:
        backend: `mjx`, the only one (kinematics in JAX on the default device).
        impl: `auto` or `jax` (accepted so that the grasp's sim node parses); both run the same JAX
            kinematics.
        batch_size: cells per device call.
    """

    backend: str = "mjx"
    impl: str = "jax"
    batch_size: int = 1024

    def __post_init__(self):
        if self.backend != "mjx":
            raise ValueError(
                f"task=ik runs on MJX only: sim.backend must be 'mjx', got {self.backend!r}"
            )
        if self.impl not in ("auto", "jax"):
            raise ValueError(
                f"task=ik runs its kinematics in JAX (impl auto or jax), got sim.impl={self.impl!r}"
            )
        if int(self.batch_size) < 1:
            raise ValueError(f"sim.batch_size must be at least 1, got {self.batch_size}")


@dataclass(frozen=True)
class IkConfig:
    """Everything one IK acceptance map depends on; `gripper` is kept as metadata only."""

    task: TaskConfig
    object: objects.ObjectConfig
    gripper: grasp_scene.GripperConfig
    sim: SimConfig


@dataclass(frozen=True)
class IkIndex:
    """Addresses into the compiled asset."""

    base_qpos: int  # first of the 3 planar base coordinates
    arm_qpos: int  # first of the 6 arm joint coordinates
    arm_joints: tuple[int, ...]
    tcp_site: int
    link_geoms: tuple[int, ...]
    base_geom: int


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class IkParams:
    """What the rollout needs besides the model and the error; built once by `rollout_params`."""

    T_wo: jax.Array  # (4, 4) the true object pose in the world (floor) frame
    T_ob: jax.Array  # (4, 4) the selected base pose in the object frame
    target_pos: jax.Array  # (3,) grasp TCP position in the world
    target_rot: jax.Array  # (3, 3) grasp TCP rotation in the world
    seeds: jax.Array  # (restarts, 6) initial arm joint angles
    lower: jax.Array  # (6,) joint limits
    upper: jax.Array
    table_pos: jax.Array  # (3,) table box centre (world, axis-aligned)
    table_half: jax.Array  # (3,) its half sizes
    base_offset: jax.Array  # (3,) base box centre in the base frame
    base_half: jax.Array  # (3,) base box half sizes
    link_radius: jax.Array  # (n,) link capsule radii
    link_half: jax.Array  # (n,) link capsule half lengths
    offsets: jax.Array  # (6, 4, 4) arm bodies in their parents at zero angle, see `chain_params`
    tcp: jax.Array  # (4, 4) TCP in the last arm body
    geoms: jax.Array  # (n, 4, 4) link capsules in their bodies
    geom_body: tuple[int, ...] = dataclasses.field(metadata={"static": True})
    index: IkIndex = dataclasses.field(metadata={"static": True})
    task: TaskConfig = dataclasses.field(metadata={"static": True})


def default_config(object_name: str = "mug") -> IkConfig:
    """The default IK task for one of the package's objects (its grasp is the IK target)."""
    return IkConfig(
        task=TaskConfig(),
        object=objects.default_config(object_name),
        gripper=grasp_scene.GripperConfig(),
        sim=SimConfig(),
    )


def config_from_dict(d: Mapping[str, Any]) -> IkConfig:
    """Builds an `IkConfig` from plain mappings (e.g. a resolved Hydra config).

    The `sim` node may be the IK one (`conf/sim/ik.yaml`: backend, impl, batch_size) or a grasp
    physics node (`conf/sim/mjx.yaml`, what `taskpose-sweep task=ik` selects by default): its physics
    keys are validated as the grasp's and then dropped, since kinematics have no use for them.

    Args:
        d: keys `task`, `object`, `gripper`, `sim`; `object` is required, a missing other section
            takes its defaults.

    Returns:
        The frozen config.

    Raises:
        ValueError: on an unknown key (named in the message), a missing `object`, or a bad value.
    """
    check_task_sections(d, "ik")
    sim = dict(d.get("sim", {}))
    ik_keys = {f.name for f in dataclasses.fields(SimConfig)}
    if set(sim) - ik_keys:
        physics = grasp_scene.SimConfig  # validates the grasp node's keys and values
        from_dict(physics, {k: v for k, v in sim.items() if k != "impl"}, "sim")
        if sim.get("impl") == "auto":
            sim["impl"] = "jax"
        sim = {k: v for k, v in sim.items() if k in ik_keys}
    return IkConfig(
        task=from_dict(TaskConfig, d.get("task", {}), "task"),
        object=objects.config_from_dict(d["object"]),
        gripper=from_dict(grasp_scene.GripperConfig, d.get("gripper", {}), "gripper"),
        sim=from_dict(SimConfig, sim, "sim"),
    )


def robot_xml() -> str:
    """The mobile manipulator's MJCF text, read from the package's assets."""
    return importlib.resources.files("taskpose_mjx.assets").joinpath(ASSET).read_text()


def build_model() -> mujoco.MjModel:
    """Compiles the mobile manipulator and table scene."""
    return mujoco.MjModel.from_xml_string(robot_xml())


def ik_index(m: mujoco.MjModel) -> IkIndex:
    """Looks up the base and arm joints, the TCP site and the collision geoms.

    Raises:
        ValueError: if a named element is missing.
    """

    def id_(kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(m, kind, name)
        if i < 0:
            raise ValueError(f"robot has no {kind.name} named {name!r}")
        return i

    joints = tuple(id_(mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS)
    return IkIndex(
        base_qpos=int(m.jnt_qposadr[id_(mujoco.mjtObj.mjOBJ_JOINT, BASE_JOINTS[0])]),
        arm_qpos=int(m.jnt_qposadr[joints[0]]),
        arm_joints=joints,
        tcp_site=id_(mujoco.mjtObj.mjOBJ_SITE, "tcp"),
        link_geoms=tuple(id_(mujoco.mjtObj.mjOBJ_GEOM, g) for g in LINK_GEOMS),
        base_geom=id_(mujoco.mjtObj.mjOBJ_GEOM, "base"),
    )


def site_pose(m: mujoco.MjModel, name: str) -> np.ndarray:
    """World pose (4, 4) of a site at the model's reference configuration."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    i = m.site(name).id
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[i].reshape(3, 3)
    T[:3, 3] = d.site_xpos[i]
    return T


def base_in_object(task: TaskConfig, table_top: float) -> np.ndarray:
    """`T_ob` (4, 4): the selected base pose in the object frame, its origin on the floor."""
    c, s = np.cos(task.base_yaw), np.sin(task.base_yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [task.base_pos[0], task.base_pos[1], -table_top]
    return T


def seeds(task: TaskConfig, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The restarts' initial joint angles (restarts, 6): `HOME`, then uniform in limits and (-pi, pi)."""
    rng = np.random.default_rng(task.seed)
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    rand = rng.uniform(lo, hi, size=(task.restarts - 1, 6))
    return np.concatenate([np.clip(np.asarray(HOME)[None], lower, upper), rand])


def rollout_params(cfg: IkConfig, m: mujoco.MjModel) -> IkParams:
    """Gathers the rollout's constants from the config and the compiled asset.

    Raises:
        ValueError: if the table is not an axis-aligned box.
    """
    idx = ik_index(m)
    table = m.geom("table")
    if table.type[0] != mujoco.mjtGeom.mjGEOM_BOX or not np.allclose(table.quat, [1, 0, 0, 0]):
        raise ValueError("the table must be an axis-aligned box")
    T_wo = site_pose(m, "object")
    T_og = cfg.object.grasp.matrix()
    T_wg = T_wo @ T_og
    lower, upper = m.jnt_range[list(idx.arm_joints)].T
    base = m.geom("base")
    if not np.allclose(base.quat, [1, 0, 0, 0]):
        raise ValueError("the base box must be aligned with the base frame")
    chain = chain_params(m, idx)
    f32 = np.float32

    def arr(x):
        return jp.asarray(np.asarray(x, f32))

    return IkParams(
        T_wo=arr(T_wo),
        T_ob=arr(base_in_object(cfg.task, T_wo[2, 3])),
        target_pos=arr(T_wg[:3, 3]),
        target_rot=arr(T_wg[:3, :3]),
        seeds=arr(seeds(cfg.task, lower, upper)),
        lower=arr(lower),
        upper=arr(upper),
        table_pos=arr(table.pos),
        table_half=arr(table.size),
        base_offset=arr(base.pos),
        base_half=arr(base.size),
        link_radius=arr(m.geom_size[list(idx.link_geoms), 0]),
        link_half=arr(m.geom_size[list(idx.link_geoms), 1]),
        offsets=arr(chain["offsets"]),
        tcp=arr(chain["tcp"]),
        geoms=arr(chain["geoms"]),
        geom_body=tuple(int(b) for b in chain["geom_body"]),
        index=idx,
        task=cfg.task,
    )


def base_pose(error: ArrayLike, T_wo: ArrayLike, T_ob: ArrayLike) -> jax.Array:
    """The planar base pose (x, y, yaw) in the world that an error cell leads to.

    The base goes to `T_wo @ inv(pose_from_error(error)) @ T_ob`, then onto the floor: its x and y,
    and its heading as the `rz` of extrinsic 'xyz' Euler angles (the x axis's heading; at gimbal
    lock, where the x axis is vertical, scipy's convention rz = 0).

    Args:
        error: (..., 6) errors (tx, ty, tz, rx, ry, rz).
        T_wo: (4, 4) the true object pose.
        T_ob: (4, 4) the selected base pose in the object frame.

    Returns:
        (..., 3) base coordinates (x, y, yaw).
    """
    T = se3.compose(se3.compose(T_wo, se3.inverse(se3.pose_from_error(error))), T_ob)
    return jp.concatenate([T[..., :2, 3], se3.matrix_to_euler(T[..., :3, :3])[..., 2:]], axis=-1)


def footprint_collides(base: jax.Array, params: IkParams) -> jax.Array:
    """Whether the base box's footprint overlaps the table's (separating axis test in the plane).

    Args:
        base: (3,) planar base pose (x, y, yaw).
        params: the rollout params (table and base boxes).
    """
    c, s = jp.cos(base[2]), jp.sin(base[2])
    rot = jp.array([[c, -s], [s, c]])
    centre = base[:2] + rot @ params.base_offset[:2]
    delta = centre - params.table_pos[:2]
    hb, ht = params.base_half[:2], params.table_half[:2]
    # Table axes (world x, y): the base's extent along each is |R| @ hb.
    on_table = jp.all(jp.abs(delta) < ht + jp.abs(rot) @ hb)
    # Base axes (its columns): the table's extent along each is |R^T| @ ht.
    on_base = jp.all(jp.abs(rot.T @ delta) < hb + jp.abs(rot.T) @ ht)
    return on_table & on_base


def chain_params(m: mujoco.MjModel, idx: IkIndex) -> dict[str, np.ndarray]:
    """The arm's fixed transforms, read from the compiled model (float64 numpy).

    Returns:
        `offsets` (6, 4, 4): each arm body in its parent body at zero joint angle (the first in the
        base body); `tcp` (4, 4): the TCP site in the last arm body; `geoms` (n, 4, 4): each link
        capsule in its body; `geom_body` (n,): which arm body (0..5) carries it.

    Raises:
        ValueError: if the arm is not a chain of single hinges about their bodies' z axes at the
            body origins, or a link geom is not on an arm body.
    """
    bodies = [int(m.jnt_bodyid[j]) for j in idx.arm_joints]
    for k, (j, b) in enumerate(zip(idx.arm_joints, bodies, strict=True)):
        parent_ok = k == 0 or m.body_parentid[b] == bodies[k - 1]
        hinge = m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        if not (parent_ok and hinge and np.allclose(m.jnt_axis[j], [0, 0, 1])):
            raise ValueError(f"arm joint {ARM_JOINTS[k]} is not a z hinge of a serial chain")
        if not np.allclose(m.jnt_pos[j], 0):
            raise ValueError(f"arm joint {ARM_JOINTS[k]} is not at its body's origin")
    if m.body_parentid[bodies[0]] != m.geom_bodyid[idx.base_geom]:
        raise ValueError("the arm must be mounted on the base body")
    site = idx.tcp_site
    if m.site_bodyid[site] != bodies[-1]:
        raise ValueError("the tcp site must be on the last arm body")
    geom_body = [bodies.index(int(m.geom_bodyid[g])) for g in idx.link_geoms]
    return {
        "offsets": np.stack([_pose(m.body_pos[b], m.body_quat[b]) for b in bodies]),
        "tcp": _pose(m.site_pos[site], m.site_quat[site]),
        "geoms": np.stack([_pose(m.geom_pos[g], m.geom_quat[g]) for g in idx.link_geoms]),
        "geom_body": np.asarray(geom_body),
    }


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, float))
    T = np.eye(4)
    T[:3, :3] = rot.reshape(3, 3)
    T[:3, 3] = pos
    return T


def _planar(x: jax.Array, y: jax.Array, yaw: jax.Array) -> jax.Array:
    c, s = jp.cos(yaw), jp.sin(yaw)
    zero, one = jp.zeros_like(c), jp.ones_like(c)
    rows = [[c, -s, zero, x], [s, c, zero, y], [zero, zero, one, zero], [zero, zero, zero, one]]
    return jp.stack([jp.stack(r) for r in rows])


def forward(base: jax.Array, q: jax.Array, params: IkParams) -> tuple[jax.Array, jax.Array]:
    """World poses of the six arm bodies (6, 4, 4) and of the TCP (4, 4).

    The chain of `chain_params`: base `(x, y, yaw)`, then each body's fixed offset and its hinge
    `Rz(q_k)`. Equal to MuJoCo's `mj_kinematics` on the same model (a test checks).

    Args:
        base: (3,) planar base pose (x, y, yaw).
        q: (6,) arm joint angles.
        params: the rollout params.
    """
    T = _planar(base[0], base[1], base[2])
    zero = jp.zeros_like(q[0])
    frames = []
    for k in range(6):
        T = se3.compose(se3.compose(T, params.offsets[k]), _planar(zero, zero, q[k]))
        frames.append(T)
    return jp.stack(frames), se3.compose(T, params.tcp)


def _rotation_error(rot: jax.Array, target: jax.Array) -> jax.Array:
    """Rotation vector (world frame) turning `rot` onto `target`; its norm is the angle."""
    m = target @ rot.T
    v = 0.5 * jp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    sin = jp.linalg.norm(v)
    angle = jp.arctan2(sin, 0.5 * (jp.trace(m) - 1.0))
    # Near pi the axis is ill-defined and v small; restarts from other seeds cover that case.
    return v * (angle / jp.maximum(sin, 1e-6))


def solve(
    base: jax.Array, target_pos: jax.Array, target_rot: jax.Array, params: IkParams
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Damped least squares from every seed, with the base fixed.

    Each iteration steps `dq = J^T (J J^T + lambda^2 I)^-1 e` with the geometric Jacobian (joint
    axes and anchors of `forward`), the orientation rows weighted by `rot_weight` and the step's
    norm capped at `max_step`; the angles are then wrapped into [-pi, pi) (a whole turn leaves the
    arm unchanged) and clipped into the joint limits.

    Args:
        base: (3,) planar base pose (x, y, yaw).
        target_pos: (3,) TCP target position (world).
        target_rot: (3, 3) TCP target rotation (world).
        params: the rollout params.

    Returns:
        Per restart: joint angles (R, 6), position error (R,) in m, orientation error (R,) in rad,
        and whether a link capsule touches the table or the base box (R,).
    """
    task = params.task
    w = task.rot_weight

    def step(q, _):
        frames, tcp = forward(base, q, params)
        pos, rot = tcp[:3, 3], tcp[:3, :3]
        err = jp.concatenate([target_pos - pos, w * _rotation_error(rot, target_rot)])
        axes, anchors = frames[:, :3, 2], frames[:, :3, 3]
        jac = jp.concatenate([jp.cross(axes, pos - anchors).T, w * axes.T])
        jjt = jac @ jac.T + task.damping**2 * jp.eye(6, dtype=jac.dtype)
        dq = jac.T @ jp.linalg.solve(jjt, err)
        dq = dq * jp.minimum(1.0, task.max_step / jp.maximum(jp.linalg.norm(dq), 1e-9))
        q = jp.mod(q + dq + jp.pi, 2 * jp.pi) - jp.pi
        return jp.clip(q, params.lower, params.upper), None

    def one(seed):
        q, _ = jax.lax.scan(step, seed, None, length=task.iterations)
        frames, tcp = forward(base, q, params)
        return (
            q,
            jp.linalg.norm(target_pos - tcp[:3, 3]),
            se3.geodesic_angle(tcp[:3, :3], target_rot),
            links_collide(base, frames, params),
        )

    return jax.vmap(one)(params.seeds)


def links_collide(base: jax.Array, frames: jax.Array, params: IkParams) -> jax.Array:
    """Whether a link capsule touches the table box or the base box (points along each axis).

    Args:
        base: (3,) planar base pose.
        frames: (6, 4, 4) arm body poses of `forward`.
        params: the rollout params.
    """
    geoms = se3.compose(frames[jp.asarray(params.geom_body)], params.geoms)
    centre, axis = geoms[:, :3, 3], geoms[:, :3, 2]
    t = jp.linspace(-1.0, 1.0, params.task.capsule_points)
    points = centre[:, None] + t[None, :, None] * (params.link_half[:, None, None] * axis[:, None])
    c, s = jp.cos(base[2]), jp.sin(base[2])
    base_centre = jp.concatenate([base[:2], jp.zeros(1, base.dtype)]) + jp.stack(
        [
            c * params.base_offset[0] - s * params.base_offset[1],
            s * params.base_offset[0] + c * params.base_offset[1],
            params.base_offset[2],
        ]
    )
    rel = points - base_centre
    to_base = jp.stack(
        [c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]],
        axis=-1,
    )  # in the (yawed) base box frame
    radius = params.link_radius[:, None]
    hits_table = _box_distance(points - params.table_pos, params.table_half) < radius
    hits_base = _box_distance(to_base, params.base_half) < radius
    return jp.any(hits_table | hits_base)


def _box_distance(p: jax.Array, half: jax.Array) -> jax.Array:
    """Distance of points (..., 3), in a box's frame, to the box (0 inside)."""
    return jp.linalg.norm(jp.maximum(jp.abs(p) - half, 0.0), axis=-1)


def reached(q, pos_err, rot_err, collides, params: IkParams) -> jax.Array:
    """Per restart: within tolerance, inside the joint limits and collision-free."""
    task = params.task
    inside = jp.all((q >= params.lower) & (q <= params.upper), axis=-1)
    return (pos_err <= task.pos_tol) & (rot_err <= task.rot_tol) & inside & ~collides


def rollout(params: IkParams, error: jax.Array) -> jax.Array:
    """The outcome code (uint8 scalar) of one error cell.

    Pure and unbatched: `make_simulator` wraps it in `jax.jit(jax.vmap(...))`.

    Args:
        params: `rollout_params(...)` of the same asset.
        error: (6,) error (tx, ty, tz, rx, ry, rz).
    """
    base = base_pose(error, params.T_wo, params.T_ob)
    ok = reached(*solve(base, params.target_pos, params.target_rot, params), params)
    code = jp.where(jp.any(ok), Outcome.SUCCESS, Outcome.FAILURE)
    return jp.where(footprint_collides(base, params), Outcome.INVALID, code).astype(jp.uint8)


def metadata(cfg: IkConfig, m: mujoco.MjModel, params: IkParams) -> dict:
    """JSON-safe store attributes: task, object, gripper, `T_ot` (the grasp), sim, `T_ob`, robot."""
    _, _, mesh_hash = objects.load_mesh(cfg.object)
    return tasks.store_metadata(
        cfg,
        mesh_hash,
        cfg.object.grasp.matrix(),
        T_ob=np.asarray(params.T_ob, float).tolist(),
        T_wo=np.asarray(params.T_wo, float).tolist(),
        robot={
            "asset": ASSET,
            "joints": list(ARM_JOINTS),
            "joint_limits": m.jnt_range[list(params.index.arm_joints)].tolist(),
            "steps_per_cell": "DLS iterations x restarts",
        },
    )


def make_simulator(cfg: IkConfig) -> boundary.VmapSimulator:
    """`jax.jit(jax.vmap(rollout))` over batches of `cfg.sim.batch_size` on the default device.

    `steps_per_cell` counts DLS iterations times restarts (each a forward-kinematics pass).
    """
    m = build_model()
    params = rollout_params(cfg, m)
    return boundary.VmapSimulator(
        rollout,
        params,
        batch_size=cfg.sim.batch_size,
        steps_per_cell=cfg.task.iterations * cfg.task.restarts,
        config=cfg,
        metadata=metadata(cfg, m, params),
    )


TASK = tasks.Task(
    name="ik",
    config_type=IkConfig,
    default_config=default_config,
    config_from_dict=config_from_dict,
    make_simulator=make_simulator,
    experiment="taskpose_mjx.evaluation.experiments.ik",
)
