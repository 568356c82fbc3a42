"""The top-down grasp task: configs, the phase schedule, the pure MJX rollout and its outcome codes.

One environment per error cell `eps`: the tool is placed at `inv(pose_from_error(eps)) @ T_og` in the
object frame (the object resting at the origin, where `scene.settle` finds it at rest), starts
`pregrasp_offset` back along its approach axis (tool -z), approaches, closes, lifts and holds. The
wrist target and finger targets at step k are a function of k alone (`schedule`), shared with the
native implementation in `grasp_native.py`, and so is the classification (`classify`), which takes
the array module as an argument so that both backends run the same lines.
"""

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any, NamedTuple

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from jax.typing import ArrayLike
from mujoco import mjx

from taskpose_mjx.config import check_task_sections, from_dict
from taskpose_mjx.core import se3
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import grippers, objects
from taskpose_mjx.sim.scenes.grasp import (
    GripperConfig,
    SceneIndex,
    SimConfig,
    gripper_corners,
    scene_index,
    settle,
)


@dataclass(frozen=True)
class TaskConfig:
    """Phases and outcome thresholds of the grasp.

    Attributes:
        name: the task's name, `grasp`.
        pregrasp_offset: start this far (m) back along the approach axis from the grasp pose.
        approach_time: seconds to move from the pre-grasp to the grasp pose.
        close_time: seconds to close the fingers (the servo target ramps over the first 70 %).
        lift_time: seconds to raise the wrist target by `lift_height`.
        hold_time: seconds holding still at the top.
        lift_height: how far the wrist target rises (m).
        lifted_min: the object counts as lifted when its origin ended at least this high (m).
        slip_translation: unstable when the object moved more than this in the tool frame (m)
            between the end of closing and the end of the hold.
        slip_rotation: likewise for its rotation (rad).
        touch_min: a pad touches the object when its touch sensor reads more than this (N).
        max_speed: any joint speed above this (m/s or rad/s) counts as a diverged simulation.
    """

    name: str = "grasp"
    pregrasp_offset: float = 0.10
    approach_time: float = 0.3
    close_time: float = 0.25
    lift_time: float = 0.3
    hold_time: float = 0.15
    lift_height: float = 0.12
    lifted_min: float = 0.08
    slip_translation: float = 0.01
    slip_rotation: float = 0.1745
    touch_min: float = 0.5
    max_speed: float = 50.0

    def __post_init__(self):
        if self.name != "grasp":
            raise ValueError(f"task.name must be 'grasp', got {self.name!r}")
        for f in dataclasses.fields(self):
            if f.name != "name" and not getattr(self, f.name) > 0:
                raise ValueError(f"task.{f.name} must be positive, got {getattr(self, f.name)}")
        if self.lift_height < 0.1:
            raise ValueError(
                "task.lift_height must be at least 0.1 m (the protocol lifts >= 10 cm)"
            )
        if self.lifted_min > self.lift_height:
            raise ValueError("task.lifted_min cannot exceed task.lift_height")


@dataclass(frozen=True)
class GraspConfig:
    """Everything one grasp acceptance map depends on (and how to compute it)."""

    task: TaskConfig
    object: objects.ObjectConfig
    gripper: GripperConfig
    sim: SimConfig


@dataclass(frozen=True)
class Schedule:
    """Controls as a function of the step index (numpy arrays of length `steps`).

    Attributes:
        back: wrist target offset back along the approach axis (m).
        lift: wrist target rise in world z (m).
        grip: finger servo targets (m of travel each, 0 open).
        closed_step: the step after which the object's pose in the tool frame is recorded.
    """

    back: np.ndarray
    lift: np.ndarray
    grip: np.ndarray
    closed_step: int

    @property
    def steps(self) -> int:
        return len(self.back)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RolloutParams:
    """What the rollout needs besides the model and the error; built once by `rollout_params`."""

    T_og: jax.Array  # (4, 4) grasp pose in the object frame
    q_og: jax.Array  # (4,) its rotation as a quaternion (w, x, y, z)
    back: jax.Array  # (steps,)
    lift: jax.Array  # (steps,)
    grip: jax.Array  # (steps,)
    corners: jax.Array  # (n, 3) gripper collision box corners, tool frame, open
    object_qpos: jax.Array  # (7,) the object's resting free-joint coordinates (`scene.settle`)
    T_wo: jax.Array  # (4, 4) the same resting pose: the object frame in the world
    model: mujoco.MjModel = dataclasses.field(metadata={"static": True})  # warp makes data from it
    index: SceneIndex = dataclasses.field(metadata={"static": True})
    task: TaskConfig = dataclasses.field(metadata={"static": True})
    closed_step: int = dataclasses.field(metadata={"static": True})
    impl: str = dataclasses.field(metadata={"static": True})
    naconmax: int = dataclasses.field(metadata={"static": True})
    njmax: int = dataclasses.field(metadata={"static": True})


def default_config(object_name: str = "cracker_box") -> GraspConfig:
    """The default grasp of one of the package's objects."""
    return GraspConfig(
        task=TaskConfig(),
        object=objects.default_config(object_name),
        gripper=GripperConfig(),
        sim=SimConfig(),
    )


def config_from_dict(d: Mapping[str, Any]) -> GraspConfig:
    """Builds a `GraspConfig` from plain mappings (e.g. a resolved Hydra config).

    Args:
        d: keys `task`, `object`, `gripper`, `sim`; each a mapping of that section's fields. `object`
            is required; a missing other section takes its defaults.

    Returns:
        The frozen config.

    Raises:
        ValueError: on an unknown key (named in the message), a missing `object`, or a bad value.
    """
    check_task_sections(d, "grasp")
    return GraspConfig(
        task=from_dict(TaskConfig, d.get("task", {}), "task"),
        object=objects.config_from_dict(d["object"]),
        gripper=from_dict(GripperConfig, d.get("gripper", {}), "gripper"),
        sim=from_dict(SimConfig, d.get("sim", {}), "sim"),
    )


def schedule(task: TaskConfig, timestep: float, closed: float) -> Schedule:
    """The phase schedule: wrist offset, lift and finger targets per step.

    Smoothstep profiles start and end each motion at zero speed, so the hand (which follows the
    wrist through a soft weld) arrives at the grasp pose nearly at rest before the fingers close.

    Args:
        task: phase durations and heights.
        timestep: physics step (s).
        closed: the finger servo target once closed (m).
    """
    n = [max(1, round(t / timestep)) for t in (task.approach_time, task.close_time)]
    n += [max(1, round(t / timestep)) for t in (task.lift_time, task.hold_time)]
    n_app, n_close, n_lift, n_hold = n

    def ramp(k: int, ends_at: float = 1.0) -> np.ndarray:
        s = np.clip(np.arange(1, k + 1) / (ends_at * k), 0.0, 1.0)
        return s * s * (3.0 - 2.0 * s)

    back = np.concatenate([task.pregrasp_offset * (1.0 - ramp(n_app)), np.zeros(sum(n[1:]))])
    lift = np.concatenate(
        [
            np.zeros(n_app + n_close),
            task.lift_height * ramp(n_lift),
            np.full(n_hold, task.lift_height),
        ]
    )
    closing = np.clip(np.arange(1, n_close + 1) / (0.7 * n_close), 0.0, 1.0)
    grip = closed * np.concatenate([np.zeros(n_app), closing, np.ones(n_lift + n_hold)])
    return Schedule(back=back, lift=lift, grip=grip, closed_step=n_app + n_close - 1)


def rollout_params(
    cfg: GraspConfig, m: mujoco.MjModel, T_og: np.ndarray, impl: str, batch_size: int = 1
) -> RolloutParams:
    """Gathers the rollout's constants from the config and the compiled scene.

    Args:
        cfg: the grasp config.
        m: the scene of `build_model(object, cfg.gripper, cfg.sim)`.
        T_og: (4, 4) grasp pose of the object.
        impl: `jax` or `warp`; how the rollout makes its data.
        batch_size: environments per call, for warp's contact allocation across all worlds.

    Returns:
        The params pytree (arrays traced, the rest static).
    """
    # A closed target past the end of travel by force/kp saturates the grip force on any object,
    # however thin its wall (the joint limit stops the fingers, not the servo).
    closed = grippers.gripper(cfg.gripper.name).travel + cfg.gripper.grip_force / cfg.gripper.kp
    sched = schedule(cfg.task, cfg.sim.timestep, closed)
    idx = scene_index(m, grippers.gripper(cfg.gripper.name))
    q_og = np.zeros(4)
    mujoco.mju_mat2Quat(q_og, np.asarray(T_og, np.float64)[:3, :3].ravel())
    rest = settle(m, idx)
    t_wo = np.eye(4)
    r_wo = np.zeros(9)
    mujoco.mju_quat2Mat(r_wo, rest[3:])
    t_wo[:3, :3], t_wo[:3, 3] = r_wo.reshape(3, 3), rest[:3]
    f32 = np.float32
    return RolloutParams(
        T_og=jp.asarray(T_og, f32),
        q_og=jp.asarray(q_og, f32),
        back=jp.asarray(sched.back, f32),
        lift=jp.asarray(sched.lift, f32),
        grip=jp.asarray(sched.grip, f32),
        corners=jp.asarray(gripper_corners(m, idx), f32),
        object_qpos=jp.asarray(rest, f32),
        T_wo=jp.asarray(t_wo, f32),
        model=m,
        index=idx,
        task=cfg.task,
        closed_step=sched.closed_step,
        impl=impl,
        naconmax=cfg.sim.naconmax * batch_size,
        njmax=cfg.sim.njmax,
    )


def tool_pose(error: ArrayLike, params: RolloutParams) -> tuple[jax.Array, ...]:
    """The perturbed grasp pose in the world, `T_wo @ inv(pose_from_error(error)) @ T_og`.

    Batched over the error's leading axes.

    Returns:
        Position (..., 3), quaternion (..., 4) (w, x, y, z) and rotation (..., 3, 3).
    """
    error = jp.asarray(error)
    T = se3.compose(params.T_wo, se3.compose(se3.inverse(se3.pose_from_error(error)), params.T_og))
    # inv(E) rotates by R_E^T, so its quaternion is the conjugate of R_E's.
    q_e = _quat_conj(_quat_from_euler(error[..., 3:]))
    quat = _quat_mul(jp.asarray(params.object_qpos[3:]), _quat_mul(q_e, jp.asarray(params.q_og)))
    return T[..., :3, 3], quat, T[..., :3, :3]


def _quat_from_euler(e: jax.Array) -> jax.Array:
    """Quaternion of extrinsic 'xyz' Euler angles: q = qz * qy * qx."""
    h = e / 2.0
    zero = jp.zeros_like(h[..., 0])
    qx = jp.stack([jp.cos(h[..., 0]), jp.sin(h[..., 0]), zero, zero], axis=-1)
    qy = jp.stack([jp.cos(h[..., 1]), zero, jp.sin(h[..., 1]), zero], axis=-1)
    qz = jp.stack([jp.cos(h[..., 2]), zero, zero, jp.sin(h[..., 2])], axis=-1)
    return _quat_mul(qz, _quat_mul(qy, qx))


def _quat_conj(q: jax.Array) -> jax.Array:
    return q * jp.array([1.0, -1.0, -1.0, -1.0], q.dtype)


def _quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return jp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def wrist_target(pos, rot, back, lift, xp: ModuleType = jp):
    """Wrist target position: `back` behind the grasp pose along tool z, raised by `lift`."""
    return pos - rot[..., :, 2] * back + xp.asarray([0.0, 0.0, 1.0], dtype=pos.dtype) * lift


def pregrasp_in_table(pos, rot, corners, offset: float, xp: ModuleType = jp):
    """Whether the open gripper at the pre-grasp pose reaches below the table plane z = 0."""
    start = wrist_target(pos, rot, offset, 0.0, xp)
    return xp.min(start[2] + corners @ rot[2, :]) < 0.0


def object_in_tool(p_tool, r_tool, p_obj, r_obj):
    """The object's pose in the tool frame as (position (3,), rotation (3, 3))."""
    return r_tool.T @ (p_obj - p_tool), r_tool.T @ r_obj


class Measures(NamedTuple):
    """What the outcome is decided from, measured at the end of a rollout (MJX or native).

    Attributes:
        in_table: the pre-grasp gripper penetrates the table.
        finite: every state coordinate stayed finite (and native MuJoCo never reset itself).
        speed: largest joint speed at the end.
        rise: how far the object's origin rose from its resting height.
        touch: (2,) touch sensor readings of the two pads (N).
        slip_t: displacement of the grasp point in the tool frame from the end of closing to the
            end (m), see `slip`.
        slip_cos: cosine of the object's rotation in the tool frame over the same interval.
    """

    in_table: Any
    finite: Any
    speed: Any
    rise: Any
    touch: Any
    slip_t: Any
    slip_cos: Any


def classify(ms: Measures, task: TaskConfig, xp: ModuleType = jp):
    """The outcome code of a rollout's measures (the same lines for MJX and native).

    Args:
        ms: the measures, unbatched.
        task: thresholds.
        xp: `numpy` or `jax.numpy`.

    Returns:
        INVALID if the pre-grasp is in the table or the simulation diverged; FAILURE if the object
        was not lifted; SUCCESS if it was lifted between both pads without slipping or turning
        beyond the thresholds; UNSTABLE if lifted otherwise.
    """
    diverged = xp.logical_or(xp.logical_not(ms.finite), ms.speed > task.max_speed)
    invalid = xp.logical_or(ms.in_table, diverged)
    lifted = ms.rise >= task.lifted_min
    held = xp.all(ms.touch > task.touch_min)
    steady = (ms.slip_t <= task.slip_translation) & (ms.slip_cos >= np.cos(task.slip_rotation))
    code = xp.where(
        lifted, xp.where(held & steady, Outcome.SUCCESS, Outcome.UNSTABLE), Outcome.FAILURE
    )
    return xp.where(invalid, Outcome.INVALID, code).astype(xp.uint8)


def slip(rel_closed, rel_end, xp: ModuleType = jp):
    """How far the object moved in the hand between two of its poses in the tool frame.

    Returns:
        The displacement (m) of the object point that sat at the tool origin in `rel_closed` (the
        grasp point, so that a small turn of a tall object does not read as a large slide), and the
        cosine of the rotation between the two (cosine rather than angle: arccos loses float32
        precision near zero).
    """
    (pc, rc), (pe, re) = rel_closed, rel_end
    moved = xp.linalg.norm(pe - re @ (rc.T @ pc))
    return moved, xp.clip((xp.sum(rc * re) - 1.0) / 2.0, -1.0, 1.0)


def rollout(mx: mjx.Model, error: jax.Array, params: RolloutParams) -> jax.Array:
    """Simulates one grasp and returns its outcome code (uint8 scalar).

    Pure and unbatched: `simulate.py` wraps it in `jax.jit(jax.vmap(...))`.

    Args:
        mx: the scene on the device (`mjx.put_model(m, impl=params.impl)`).
        error: (6,) error (tx, ty, tz, rx, ry, rz).
        params: `rollout_params(...)` of the same scene.
    """
    return classify(measure(mx, error, params), params.task)


def measure(mx: mjx.Model, error: jax.Array, params: RolloutParams) -> Measures:
    """Simulates one grasp and returns the measures its outcome is decided from.

    The data is made inside, as impl=warp requires under vmap. Arguments as for `rollout`.
    """
    idx = params.index
    m = params.model
    dx = mjx.make_data(m, impl=params.impl, naconmax=params.naconmax, njmax=params.njmax)
    pos, quat, rot = tool_pose(error, params)
    pos, quat, rot = pos.astype(jp.float32), quat.astype(jp.float32), rot.astype(jp.float32)
    start = wrist_target(pos, rot, params.task.pregrasp_offset, 0.0)
    h, o = idx.hand_qpos, idx.object_qpos
    qpos = dx.qpos.at[h : h + 3].set(start).at[h + 3 : h + 7].set(quat)
    dx = dx.replace(
        qpos=qpos.at[o : o + 7].set(params.object_qpos),
        mocap_pos=dx.mocap_pos.at[idx.wrist_mocap].set(start),
        mocap_quat=dx.mocap_quat.at[idx.wrist_mocap].set(quat),
    )
    fingers = jp.asarray(idx.finger_actuators)

    def pose_in_tool(dx):
        return object_in_tool(
            dx.site_xpos[idx.tcp_site],
            dx.site_xmat[idx.tcp_site].reshape(3, 3),
            dx.xpos[idx.object_body],
            dx.xmat[idx.object_body].reshape(3, 3),
        )

    def step(carry, x):
        dx, rel = carry
        back, lift, grip, k = x
        dx = dx.replace(
            mocap_pos=dx.mocap_pos.at[idx.wrist_mocap].set(wrist_target(pos, rot, back, lift)),
            ctrl=dx.ctrl.at[fingers].set(grip),
        )
        dx = mjx.step(mx, dx)
        rel = jax.tree.map(
            lambda new, old: jp.where(k == params.closed_step, new, old), pose_in_tool(dx), rel
        )
        return (dx, rel), None

    rel0 = (jp.zeros(3, jp.float32), jp.eye(3, dtype=jp.float32))
    steps = jp.arange(params.back.shape[0])
    (dx, rel_closed), _ = jax.lax.scan(
        step, (dx, rel0), (params.back, params.lift, params.grip, steps)
    )
    slip_t, slip_cos = slip(rel_closed, pose_in_tool(dx))
    return Measures(
        in_table=pregrasp_in_table(pos, rot, params.corners, params.task.pregrasp_offset),
        finite=jp.all(jp.isfinite(jp.concatenate([dx.qpos, dx.qvel]))),
        speed=jp.max(jp.abs(dx.qvel)),
        rise=dx.xpos[idx.object_body, 2] - params.object_qpos[2],
        touch=dx.sensordata[jp.asarray(idx.pad_sensors)],
        slip_t=slip_t,
        slip_cos=slip_cos,
    )


def make_simulator(cfg: GraspConfig):
    """The batch simulator of `cfg.sim.backend` (`mjx` or `native`); see `simulate.py`."""
    from taskpose_mjx.sim import boundary as simulate  # it imports this module for the rollout

    return simulate.make_simulator(cfg)
