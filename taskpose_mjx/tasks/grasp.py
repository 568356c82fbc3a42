"""The top-down grasp task: configs, the phase schedule, the pure MJX rollout and its outcome codes.

One environment per error cell `eps`: the tool is placed at `inv(pose_from_error(eps)) @ T_og` in the
object frame (the object resting at the origin, where `scene.settle` finds it at rest), starts
`pregrasp_offset` back along its approach axis (tool -z), approaches, closes, lifts and holds. The
wrist and grip targets at step k are a function of k alone (`schedule`) until the arm's protective
stop fires, shared with the native implementation in `grasp_native.py`, and so is the
classification (`classify`), which takes the array module as an argument so that both backends run
the same lines. docs/physics.md describes the protocol and the source of every parameter.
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

from taskpose_mjx import objects, se3
from taskpose_mjx.config import check_task_sections, from_dict
from taskpose_mjx.scene import (
    GripperConfig,
    SceneIndex,
    SimConfig,
    gripper_corners,
    scene_index,
    settle,
)

FAILURE, SUCCESS, UNSTABLE, INVALID = 1, 2, 3, 4
_TRAVEL = 0.0425  # finger joint range (m): the pads meet at the end


@dataclass(frozen=True)
class TaskConfig:
    """Phases and outcome thresholds of the grasp (docs/physics.md gives the reason for each).

    Attributes:
        name: the task's name, `grasp`.
        pregrasp_offset: start this far (m) back along the approach axis from the grasp pose.
        approach_time: seconds to move from the pre-grasp to the grasp pose.
        close_time: seconds from the end of the approach to the lift; the pads close at
            `gripper.close_speed` within it, and the rest lets the grip force settle.
        lift_time: seconds to raise the wrist target by `lift_height`.
        hold_time: seconds holding still at the top.
        lift_height: how far the wrist target rises (m).
        max_accel: the arm's peak acceleration (m/s^2) that the approach and lift must respect
            (a smoothstep over distance d in time T peaks at 6 d / T^2).
        lifted_min: lifted needs the object's centre of mass to end at least this much higher (m).
        table_clearance: ... and its lowest point at least this far above the table (m).
        slip_translation: unstable when the grasp point moved more than this in the tool frame
            (m) between the end of closing and the end of the hold.
        slip_rotation: likewise for the object's rotation in the hand (rad).
        touch_min: a pad touches the object when its touch sensor reads more than this (N).
        max_speed: any joint speed above this (m/s or rad/s) at any step means the simulation
            diverged.
    """

    name: str = "grasp"
    pregrasp_offset: float = 0.10
    approach_time: float = 0.6
    close_time: float = 0.75
    lift_time: float = 0.6
    hold_time: float = 1.0
    lift_height: float = 0.10
    max_accel: float = 2.0
    lifted_min: float = 0.05
    table_clearance: float = 0.002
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
        if self.hold_time < 1.0:
            raise ValueError("task.hold_time must be at least 1 s (the protocol holds >= 1 s)")
        if self.lifted_min > self.lift_height:
            raise ValueError("task.lifted_min cannot exceed task.lift_height")
        for phase, dist in (("approach", self.pregrasp_offset), ("lift", self.lift_height)):
            peak = 6.0 * dist / getattr(self, f"{phase}_time") ** 2
            if peak > self.max_accel + 1e-9:
                raise ValueError(
                    f"task.{phase}_time is too short: its peak acceleration {peak:.2f} m/s^2 "
                    f"exceeds task.max_accel = {self.max_accel} m/s^2"
                )


@dataclass(frozen=True)
class GraspConfig:
    """Everything one grasp acceptance map depends on (and how to compute it)."""

    task: TaskConfig
    object: objects.ObjectConfig
    gripper: GripperConfig
    sim: SimConfig


@dataclass(frozen=True)
class Schedule:
    """Commands as a function of the step index (numpy arrays of length `steps`).

    Attributes:
        back: wrist target offset back along the approach axis (m).
        lift: wrist target rise in world z (m).
        grip: grip servo target, the pads' closure (m, 0 open).
        closed_step: the last step before the lift; the object's pose in the tool frame is
            recorded after it, and the protective stop is armed up to it.
        hold_step: the first step of the hold; the pose is recorded after it too (creep).
    """

    back: np.ndarray
    lift: np.ndarray
    grip: np.ndarray
    closed_step: int
    hold_step: int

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
    corners: jax.Array  # (n, 3) gripper collision box corners and sphere centres, tool frame, open
    radii: jax.Array  # (n,) their radii (0 for box corners)
    object_qpos: jax.Array  # (7,) the object's resting free-joint coordinates (`scene.settle`)
    T_wo: jax.Array  # (4, 4) the same resting pose: the object frame in the world
    com_z: jax.Array  # () height of the object's centre of mass at rest
    vertices: jax.Array  # (v, 3) the object's collision hull vertices, object frame
    model: mujoco.MjModel = dataclasses.field(metadata={"static": True})  # warp makes data from it
    index: SceneIndex = dataclasses.field(metadata={"static": True})
    task: TaskConfig = dataclasses.field(metadata={"static": True})
    gripper: GripperConfig = dataclasses.field(metadata={"static": True})
    closed_step: int = dataclasses.field(metadata={"static": True})
    hold_step: int = dataclasses.field(metadata={"static": True})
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


def schedule(task: TaskConfig, gripper: GripperConfig, timestep: float) -> Schedule:
    """The phase schedule: wrist offset, lift and grip targets per step.

    Smoothstep profiles start and end each arm motion at zero speed (peak acceleration
    6 d / T^2, checked against `task.max_accel`); the grip target closes at `gripper.close_speed`
    to past the end of travel by `grip_force / grip_kp`, so that the force limit sets the grip on
    any object, however thin its wall.

    Args:
        task: phase durations and heights.
        gripper: closing speed and grip servo.
        timestep: physics step (s).

    Raises:
        ValueError: if the closing does not fit into `task.close_time`.
    """
    n_app, n_close, n_lift, n_hold = (
        max(1, round(t / timestep))
        for t in (task.approach_time, task.close_time, task.lift_time, task.hold_time)
    )
    closed = 2 * _TRAVEL + gripper.grip_force / gripper.grip_kp
    if closed / gripper.close_speed > task.close_time:
        raise ValueError(
            f"task.close_time = {task.close_time} s is shorter than the closing itself "
            f"({closed / gripper.close_speed:.3f} s at gripper.close_speed)"
        )

    def ramp(k: int) -> np.ndarray:
        s = np.arange(1, k + 1) / k
        return s * s * (3.0 - 2.0 * s)

    back = np.concatenate([task.pregrasp_offset * (1.0 - ramp(n_app)), np.zeros(n_close)])
    back = np.concatenate([back, np.zeros(n_lift + n_hold)])
    lift = np.concatenate(
        [
            np.zeros(n_app + n_close),
            task.lift_height * ramp(n_lift),
            np.full(n_hold, task.lift_height),
        ]
    )
    closing = np.minimum(np.arange(1, n_close + 1) * timestep * gripper.close_speed, closed)
    grip = np.concatenate([np.zeros(n_app), closing, np.full(n_lift + n_hold, closed)])
    return Schedule(
        back=back,
        lift=lift,
        grip=grip,
        closed_step=n_app + n_close - 1,
        hold_step=n_app + n_close + n_lift,
    )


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
    sched = schedule(cfg.task, cfg.gripper, cfg.sim.timestep)
    idx = scene_index(m)
    corners, radii = gripper_corners(m)
    q_og = np.zeros(4)
    mujoco.mju_mat2Quat(q_og, np.asarray(T_og, np.float64)[:3, :3].ravel())
    rest = settle(m)
    t_wo = np.eye(4)
    r_wo = np.zeros(9)
    mujoco.mju_quat2Mat(r_wo, rest[3:])
    t_wo[:3, :3], t_wo[:3, 3] = r_wo.reshape(3, 3), rest[:3]
    com_z = (t_wo[:3, :3] @ m.body_ipos[idx.object_body] + t_wo[:3, 3])[2]
    geoms = np.flatnonzero(m.geom_bodyid == idx.object_body)
    vertices = np.concatenate(
        [_mesh_vertices_in_body(m, g) for g in geoms if m.geom_contype[g] or m.geom_conaffinity[g]]
    )
    f32 = np.float32
    return RolloutParams(
        T_og=jp.asarray(T_og, f32),
        q_og=jp.asarray(q_og, f32),
        back=jp.asarray(sched.back, f32),
        lift=jp.asarray(sched.lift, f32),
        grip=jp.asarray(sched.grip, f32),
        corners=jp.asarray(corners, f32),
        radii=jp.asarray(radii, f32),
        object_qpos=jp.asarray(rest, f32),
        T_wo=jp.asarray(t_wo, f32),
        com_z=jp.asarray(com_z, f32),
        vertices=jp.asarray(vertices, f32),
        model=m,
        index=idx,
        task=cfg.task,
        gripper=cfg.gripper,
        closed_step=sched.closed_step,
        hold_step=sched.hold_step,
        impl=impl,
        naconmax=cfg.sim.naconmax * batch_size,
        njmax=cfg.sim.njmax,
    )


def _mesh_vertices_in_body(m: mujoco.MjModel, g: int) -> np.ndarray:
    """A mesh geom's vertices in its body's frame (the compiler recentres meshes on the geom)."""
    mesh = m.geom_dataid[g]
    start, n = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    return m.mesh_vert[start : start + n] @ rot.reshape(3, 3).T + m.geom_pos[g]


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


def pregrasp_in_table(pos, rot, corners, radii, offset: float, xp: ModuleType = jp):
    """Whether the open gripper at the pre-grasp pose reaches below the table plane z = 0."""
    start = wrist_target(pos, rot, offset, 0.0, xp)
    return xp.min(start[2] + corners @ rot[2, :] - radii) < 0.0


class Measures(NamedTuple):
    """What the outcome is decided from, measured over a rollout (MJX or native).

    Attributes:
        in_table: the pre-grasp gripper penetrates the table.
        finite: every state coordinate stayed finite at every step (and native MuJoCo raised no
            warning: it resets a diverged simulation by itself).
        speed: largest joint speed at any step.
        stopped: the protective stop fired (wrist force or torque above its threshold before
            the fingers closed).
        peak_force: largest wrist force (N) before the fingers closed.
        rise: how far the object's centre of mass rose from its resting height.
        clearance: height of the object's lowest hull vertex above the table at the end (m).
        touch: (2,) touch sensor readings of the two pads at the end (N).
        slip_t: displacement of the grasp point in the tool frame from the end of closing to the
            end (m), see `slip`.
        slip_cos: cosine of the object's rotation in the tool frame over the same interval.
        creep: displacement of the grasp point in the tool frame over the hold alone (m).
    """

    in_table: Any
    finite: Any
    speed: Any
    stopped: Any
    peak_force: Any
    rise: Any
    clearance: Any
    touch: Any
    slip_t: Any
    slip_cos: Any
    creep: Any


def classify(ms: Measures, task: TaskConfig, xp: ModuleType = jp):
    """The outcome code of a rollout's measures (the same lines for MJX and native).

    Args:
        ms: the measures, unbatched.
        task: thresholds.
        xp: `numpy` or `jax.numpy`.

    Returns:
        INVALID if the pre-grasp is in the table or the simulation diverged at any step; else
        FAILURE unless the object was lifted: no protective stop, its centre of mass rose, both
        pads touch it and it is clear of the table at the end of the hold; then SUCCESS if it
        neither slipped nor turned in the hand beyond the thresholds, UNSTABLE if it did.
    """
    diverged = xp.logical_or(xp.logical_not(ms.finite), ms.speed > task.max_speed)
    invalid = xp.logical_or(ms.in_table, diverged)
    lifted = (
        xp.logical_not(ms.stopped)
        & (ms.rise >= task.lifted_min)
        & (ms.clearance >= task.table_clearance)
        & xp.all(ms.touch > task.touch_min)
    )
    steady = (ms.slip_t <= task.slip_translation) & (ms.slip_cos >= np.cos(task.slip_rotation))
    code = xp.where(lifted, xp.where(steady, SUCCESS, UNSTABLE), FAILURE)
    return xp.where(invalid, INVALID, code).astype(xp.uint8)


def object_in_tool(p_tool, r_tool, p_obj, r_obj):
    """The object's pose in the tool frame as (position (3,), rotation (3, 3))."""
    return r_tool.T @ (p_obj - p_tool), r_tool.T @ r_obj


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


def wrist_load(actuator_force, idx: SceneIndex, xp: ModuleType = jp):
    """The force (N) and torque (N m) the wrist servos exert: what the arm's sensor reads."""
    f = actuator_force[xp.asarray(idx.arm_actuators)]
    return xp.linalg.norm(f[:3]), xp.linalg.norm(f[3:])


def lowest_point(vertices, p_obj, r_obj, xp: ModuleType = jp):
    """Height of the object's lowest collision vertex at pose (p_obj, r_obj)."""
    return xp.min(vertices @ r_obj[2, :]) + p_obj[2]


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

    The commands at step k are the schedule's at step k until the protective stop fires; from
    then on they stay where they were (the arm stops and holds, the gripper keeps its command).
    The data is made inside, as impl=warp requires under vmap. Arguments as for `rollout`.
    """
    idx, gripper = params.index, params.gripper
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
    last = params.back.shape[0] - 1

    def pose_in_tool(dx):
        return object_in_tool(
            dx.site_xpos[idx.tcp_site],
            dx.site_xmat[idx.tcp_site].reshape(3, 3),
            dx.xpos[idx.object_body],
            dx.xmat[idx.object_body].reshape(3, 3),
        )

    def step(carry, k):
        dx, kc, stopped, peak, speed, finite, rel_closed, rel_hold = carry
        target = wrist_target(pos, rot, params.back[kc], params.lift[kc])
        dx = dx.replace(
            mocap_pos=dx.mocap_pos.at[idx.wrist_mocap].set(target),
            ctrl=dx.ctrl.at[idx.grip_actuator].set(params.grip[kc]),
        )
        dx = mjx.step(mx, dx)
        force, torque = wrist_load(dx.actuator_force, idx)
        armed = k <= params.closed_step
        stopped = stopped | (
            armed & ((force > gripper.stop_force) | (torque > gripper.stop_torque))
        )
        peak = jp.maximum(peak, jp.where(armed, force, 0.0))
        speed = jp.maximum(speed, jp.max(jp.abs(dx.qvel)))
        finite = finite & jp.all(jp.isfinite(dx.qpos)) & jp.all(jp.isfinite(dx.qvel))
        rel = pose_in_tool(dx)
        rel_closed = jax.tree.map(
            lambda new, old: jp.where(k == params.closed_step, new, old), rel, rel_closed
        )
        rel_hold = jax.tree.map(
            lambda new, old: jp.where(k == params.hold_step, new, old), rel, rel_hold
        )
        kc = jp.where(stopped, kc, jp.minimum(k + 1, last))
        return (dx, kc, stopped, peak, speed, finite, rel_closed, rel_hold), None

    rel0 = (jp.zeros(3, jp.float32), jp.eye(3, dtype=jp.float32))
    zero = jp.zeros((), jp.float32)
    carry = (dx, jp.zeros((), jp.int32), jp.array(False), zero, zero, jp.array(True), rel0, rel0)
    (dx, _, stopped, peak, speed, finite, rel_closed, rel_hold), _ = jax.lax.scan(
        step, carry, jp.arange(last + 1)
    )
    rel_end = pose_in_tool(dx)
    slip_t, slip_cos = slip(rel_closed, rel_end)
    creep, _ = slip(rel_hold, rel_end)
    p_obj, r_obj = dx.xpos[idx.object_body], dx.xmat[idx.object_body].reshape(3, 3)
    return Measures(
        in_table=pregrasp_in_table(
            pos, rot, params.corners, params.radii, params.task.pregrasp_offset
        ),
        finite=finite,
        speed=speed,
        stopped=stopped,
        peak_force=peak,
        rise=dx.xipos[idx.object_body, 2] - params.com_z,
        clearance=lowest_point(params.vertices, p_obj, r_obj),
        touch=dx.sensordata[jp.asarray(idx.pad_sensors)],
        slip_t=slip_t,
        slip_cos=slip_cos,
        creep=creep,
    )


def make_simulator(cfg: GraspConfig):
    """The batch simulator of `cfg.sim.backend` (`mjx` or `native`); see `simulate.py`."""
    from taskpose_mjx import simulate  # simulate imports this module for the rollout

    return simulate.make_simulator(cfg)
