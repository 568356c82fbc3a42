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

The pieces, one module each:

- `scenes/ik.py`: the robot and table scene and its addresses;
- `kinematics.py`: the compiled asset's own chain (`forward`: the bodies' fixed offsets read from the
  `MjModel`, one z hinge each, checked against `mj_kinematics` in the tests), written out in JAX: a
  DLS loop over `mjx.kinematics` had not finished compiling after ten minutes on the shared 2-core
  CPU, this one compiles in about 15 s;
- `solver.py`: damped least squares from fixed seeds with the geometric Jacobian;
- `collision.py`: the base footprint against the table, link capsules against the table and base
  boxes (points along each capsule's axis against the box distance);
- `closed_form.py`: the UR5e's analytic inverse kinematics, the solver's reference in the tests.

`rollout` is pure and unbatched; `make_simulator` wraps it in the batch boundary
(`boundary.VmapSimulator`, `jax.jit(jax.vmap(rollout))`).
"""

import dataclasses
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
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.tasks.ik import collision, kinematics, solver


@dataclass(frozen=True)
class TaskConfig:
    """The selected base pose, the IK solver and the acceptance tolerances.

    Attributes:
        name: the task's name, `ik`.
        base_pos: (x, y) of the base footprint's centre in the object frame (m): the planar part of
            `T_ob`; its height is the floor's.
        base_yaw: heading of the base in the object frame (rad); 0 faces the object along +x.
        restarts: DLS restarts per cell, from fixed seeds (the first is `solver.HOME`).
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
        backend: `jax`, the only one: the kinematics are JAX code on the default device (no MJX
            and no physics: `conf/sim/ik.yaml`, which `task=ik` selects).
        batch_size: cells per device call.
    """

    backend: str = "jax"
    batch_size: int = 1024

    def __post_init__(self):
        if self.backend != "jax":
            raise ValueError(
                "task=ik computes its kinematics in JAX: sim.backend must be 'jax' (sim=ik), "
                f"got {self.backend!r}"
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
    index: robot.IkIndex = dataclasses.field(metadata={"static": True})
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

    The `sim` node is the IK one (`conf/sim/ik.yaml`); a grasp physics node (`sim=mjx`,
    `sim=native`) is refused, naming the keys the IK task does not have.

    Args:
        d: keys `task`, `object`, `gripper`, `sim`; `object` is required, a missing other section
            takes its defaults.

    Returns:
        The frozen config.

    Raises:
        ValueError: on an unknown key (named in the message), a missing `object`, or a bad value.
    """
    check_task_sections(d, "ik")
    return IkConfig(
        task=from_dict(TaskConfig, d.get("task", {}), "task"),
        object=objects.config_from_dict(d["object"]),
        gripper=from_dict(grasp_scene.GripperConfig, d.get("gripper", {}), "gripper"),
        sim=from_dict(SimConfig, d.get("sim", {}), "sim"),
    )


def base_in_object(task: TaskConfig, table_top: float) -> np.ndarray:
    """`T_ob` (4, 4): the selected base pose in the object frame, its origin on the floor."""
    c, s = np.cos(task.base_yaw), np.sin(task.base_yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [task.base_pos[0], task.base_pos[1], -table_top]
    return T


def rollout_params(cfg: IkConfig, m: mujoco.MjModel) -> IkParams:
    """Gathers the rollout's constants from the config and the compiled asset.

    Raises:
        ValueError: if the table is not an axis-aligned box.
    """
    idx = robot.ik_index(m)
    table = m.geom("table")
    if table.type[0] != mujoco.mjtGeom.mjGEOM_BOX or not np.allclose(table.quat, [1, 0, 0, 0]):
        raise ValueError("the table must be an axis-aligned box")
    T_wo = robot.site_pose(m, "object")
    T_og = cfg.object.grasp.matrix()
    T_wg = T_wo @ T_og
    lower, upper = m.jnt_range[list(idx.arm_joints)].T
    base = m.geom("base")
    if not np.allclose(base.quat, [1, 0, 0, 0]):
        raise ValueError("the base box must be aligned with the base frame")
    chain = kinematics.chain_params(m, idx)
    f32 = np.float32

    def arr(x):
        return jp.asarray(np.asarray(x, f32))

    return IkParams(
        T_wo=arr(T_wo),
        T_ob=arr(base_in_object(cfg.task, T_wo[2, 3])),
        target_pos=arr(T_wg[:3, 3]),
        target_rot=arr(T_wg[:3, :3]),
        seeds=arr(solver.seeds(cfg.task, lower, upper)),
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


def rollout(params: IkParams, error: jax.Array) -> jax.Array:
    """The outcome code (uint8 scalar) of one error cell.

    Pure and unbatched: `make_simulator` wraps it in `jax.jit(jax.vmap(...))`.

    Args:
        params: `rollout_params(...)` of the same asset.
        error: (6,) error (tx, ty, tz, rx, ry, rz).
    """
    base = base_pose(error, params.T_wo, params.T_ob)
    ok = solver.reached(*solver.solve(base, params.target_pos, params.target_rot, params), params)
    code = jp.where(jp.any(ok), Outcome.SUCCESS, Outcome.FAILURE)
    collides = collision.footprint_collides(base, params)
    return jp.where(collides, Outcome.INVALID, code).astype(jp.uint8)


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
            "asset": robot.ASSET,
            "joints": list(robot.ARM_JOINTS),
            "joint_limits": m.jnt_range[list(params.index.arm_joints)].tolist(),
            "steps_per_cell": "DLS iterations x restarts",
        },
    )


def make_simulator(cfg: IkConfig) -> boundary.VmapSimulator:
    """`jax.jit(jax.vmap(rollout))` over batches of `cfg.sim.batch_size` on the default device.

    `steps_per_cell` counts DLS iterations times restarts (each a forward-kinematics pass).
    """
    m = robot.build_model()
    params = rollout_params(cfg, m)
    return boundary.VmapSimulator(
        rollout,
        params,
        batch_size=cfg.sim.batch_size,
        steps_per_cell=cfg.task.iterations * cfg.task.restarts,
        config=cfg,
        metadata=metadata(cfg, m, params),
    )


def render(cfg: IkConfig, error, out_dir, width: int, height: int):
    """The cell's base pose among its planar neighbours (`taskpose-render task=ik`)."""
    from taskpose_mjx.sim.render import render_base_poses

    return render_base_poses(cfg, error, out_dir, width=width, height=height)


TASK = tasks.Task(
    name="ik",
    config_type=IkConfig,
    default_config=default_config,
    config_from_dict=config_from_dict,
    make_simulator=make_simulator,
    experiment="taskpose_mjx.evaluation.experiments.ik",
    render=render,
)
