"""The top-down grasp task: configs, the phase schedule, the outcome rules and the task's simulators.

One environment per error cell `eps`: the tool is placed at `inv(pose_from_error(eps)) @ T_og` in the
object frame (the object resting at the origin, where `scene.settle` finds it at rest), starts
`pregrasp_offset` back along its approach axis (tool -z), approaches, closes, lifts and holds. The
wrist and grip targets at step k are a function of k alone (`schedule`) until the arm's protective
stop fires, shared by the two implementations of the protocol, and so is the classification
(`classify`), which takes the array module as an argument so that both run the same lines
(docs/physics.md describes the protocol and the source of every parameter):

- `grasp_mjx.py`: the pure MJX rollout, vmapped (`impl` jax or warp);
- `grasp_native.py`: native MuJoCo (C, float64) over a process pool, the reference physics.

This module imports no JAX: the native pool's workers import it.
"""

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any, NamedTuple

import mujoco
import numpy as np

from taskpose_mjx.config import check_task_sections, from_dict
from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import backends, grippers, objects, tasks
from taskpose_mjx.sim.scenes.grasp import (
    DEFAULT_TIMESTEP,
    GripperConfig,
    SceneIndex,
    SimConfig,
    gripper_corners,
    scene_index,
    settle,
)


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
    """Everything one grasp acceptance map depends on (and how to compute it).

    Made with `sim.timestep` None, the config takes the object's own step (`object.timestep`),
    else `DEFAULT_TIMESTEP`; a timestep named in `sim` wins over the object's. The step is fixed
    when the config is made: `dataclasses.replace(cfg, object=...)` keeps it, while replacing
    `sim` by one whose timestep is None takes the object's again.
    """

    task: TaskConfig
    object: objects.ObjectConfig
    gripper: GripperConfig
    sim: SimConfig

    def __post_init__(self):
        if self.sim.timestep is None:
            dt = self.object.timestep if self.object.timestep is not None else DEFAULT_TIMESTEP
            object.__setattr__(self, "sim", dataclasses.replace(self.sim, timestep=dt))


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


@dataclass(frozen=True)
class RolloutParams:
    """What the rollout needs besides the model and the error; built once by `rollout_params`.

    The arrays are float64 numpy here; `grasp_mjx` registers the class as a JAX pytree (arrays
    traced, the rest static) and moves them to the device as float32.
    """

    T_og: np.ndarray  # (4, 4) grasp pose in the object frame
    q_og: np.ndarray  # (4,) its rotation as a quaternion (w, x, y, z)
    back: np.ndarray  # (steps,)
    lift: np.ndarray  # (steps,)
    grip: np.ndarray  # (steps,)
    corners: np.ndarray  # (n, 3) gripper collision box corners and sphere centres, tool frame, open
    radii: np.ndarray  # (n,) their radii (0 for box corners)
    object_qpos: np.ndarray  # (7,) the object's resting free-joint coordinates (`scene.settle`)
    T_wo: np.ndarray  # (4, 4) the same resting pose: the object frame in the world
    com_z: np.ndarray  # () height of the object's centre of mass at rest
    vertices: np.ndarray  # (v, 3) the object's collision hull vertices, object frame
    stop_gain: np.ndarray  # () gain of the stop's load filter per step, see `filtered_load`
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
    closed = grippers.gripper(gripper.name).stroke + gripper.grip_force / gripper.grip_kp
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
        The params, float64 numpy arrays.
    """
    sched = schedule(cfg.task, cfg.gripper, cfg.sim.timestep)
    idx = scene_index(m, grippers.gripper(cfg.gripper.name))
    corners, radii = gripper_corners(m, idx)
    q_og = np.zeros(4)
    mujoco.mju_mat2Quat(q_og, np.asarray(T_og, np.float64)[:3, :3].ravel())
    rest = settle(m, idx)
    t_wo = np.eye(4)
    r_wo = np.zeros(9)
    mujoco.mju_quat2Mat(r_wo, rest[3:])
    t_wo[:3, :3], t_wo[:3, 3] = r_wo.reshape(3, 3), rest[:3]
    com_z = (t_wo[:3, :3] @ m.body_ipos[idx.object_body] + t_wo[:3, 3])[2]
    geoms = np.flatnonzero(m.geom_bodyid == idx.object_body)
    vertices = np.concatenate(
        [_mesh_vertices_in_body(m, g) for g in geoms if m.geom_contype[g] or m.geom_conaffinity[g]]
    )
    return RolloutParams(
        T_og=np.asarray(T_og, np.float64),
        q_og=q_og,
        back=sched.back,
        lift=sched.lift,
        grip=sched.grip,
        corners=corners,
        radii=radii,
        object_qpos=rest,
        T_wo=t_wo,
        com_z=np.asarray(com_z),
        vertices=vertices,
        stop_gain=np.asarray(cfg.sim.timestep / (cfg.gripper.stop_filter + cfg.sim.timestep)),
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


def wrist_target(pos, rot, back, lift, xp: ModuleType = np):
    """Wrist target position: `back` behind the grasp pose along tool z, raised by `lift`."""
    return pos - rot[..., :, 2] * back + xp.asarray([0.0, 0.0, 1.0], dtype=pos.dtype) * lift


def pregrasp_in_table(pos, rot, corners, radii, offset: float, xp: ModuleType = np):
    """Whether the open gripper at the pre-grasp pose reaches below the table plane z = 0."""
    start = wrist_target(pos, rot, offset, 0.0, xp)
    return xp.min(start[2] + corners @ rot[2, :] - radii) < 0.0


def object_in_tool(p_tool, r_tool, p_obj, r_obj):
    """The object's pose in the tool frame as (position (3,), rotation (3, 3))."""
    return r_tool.T @ (p_obj - p_tool), r_tool.T @ r_obj


class Measures(NamedTuple):
    """What the outcome is decided from, measured over a rollout (MJX or native).

    Attributes:
        in_table: the pre-grasp gripper penetrates the table.
        finite: every state coordinate stayed finite at every step (and native MuJoCo raised no
            warning: it resets a diverged simulation by itself).
        speed: largest joint speed at any step.
        stopped: the protective stop fired (filtered wrist force or torque above its threshold before
            the fingers closed).
        peak_force: largest filtered wrist force (N, what the stop reads) before the fingers closed.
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


def classify(ms: Measures, task: TaskConfig, xp: ModuleType = np):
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
    code = xp.where(lifted, xp.where(steady, Outcome.SUCCESS, Outcome.UNSTABLE), Outcome.FAILURE)
    return xp.where(invalid, Outcome.INVALID, code).astype(xp.uint8)


def slip(rel_closed, rel_end, xp: ModuleType = np):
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


def wrist_load(actuator_force, idx: SceneIndex, xp: ModuleType = np):
    """The force (N) and torque (N m) the wrist servos exert: what the arm's sensor reads."""
    f = actuator_force[xp.asarray(idx.arm_actuators)]
    return xp.linalg.norm(f[:3]), xp.linalg.norm(f[3:])


def filtered_load(load, previous, gain: float):
    """One step of the first-order low-pass filter on the wrist load that the protective stop reads.

    Args:
        load: this step's (force, torque) of `wrist_load`.
        previous: the filtered load after the previous step (zeros at the start).
        gain: `timestep / (gripper.stop_filter + timestep)`.
    """
    return previous + gain * (load - previous)


def lowest_point(vertices, p_obj, r_obj, xp: ModuleType = np):
    """Height of the object's lowest collision vertex at pose (p_obj, r_obj)."""
    return xp.min(vertices @ r_obj[2, :]) + p_obj[2]


def metadata(cfg: GraspConfig, obj: objects.ObjectModel) -> dict:
    """JSON-safe store attributes of a grasp map: task, object, gripper, `T_ot`, sim."""
    return tasks.store_metadata(cfg, obj.mesh_hash, obj.T_og)


def resolve_config(cfg: GraspConfig) -> GraspConfig:
    """The config with its backend decided (`backends.resolve`): `auto` becomes MJX warp or
    native MuJoCo, MJX's impl `auto` becomes `warp` or `jax`.

    This is what a simulator runs and what a store's hash covers, so that warp, jax and native
    (which do not agree on every cell) never resume each other's maps.
    """
    backend, impl = backends.resolve(cfg.sim.backend, cfg.sim.impl)
    if (backend, impl) == (cfg.sim.backend, cfg.sim.impl):
        return cfg
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, backend=backend, impl=impl))


def make_simulator(cfg: GraspConfig, obj: objects.ObjectModel | None = None):
    """The batch simulator of `cfg.sim.backend`: MJX (`grasp_mjx`) or native (`grasp_native`).

    Args:
        cfg: the grasp config; `resolve_config` decides its MJX implementation.
        obj: the loaded object; by default `objects.load_object(cfg.object)`.
    """
    cfg = resolve_config(cfg)
    obj = obj if obj is not None else objects.load_object(cfg.object)
    if cfg.sim.backend == "mjx":
        from taskpose_mjx.sim.tasks import grasp_mjx as backend
    else:
        from taskpose_mjx.sim.tasks import grasp_native as backend
    return backend.make_simulator(cfg, obj)


def render(cfg: GraspConfig, error, out_dir, width: int, height: int):
    """PNG frames of one cell's native rollout (`taskpose-render`); see `render.render_rollout`."""
    from taskpose_mjx.sim.render import render_rollout

    return render_rollout(cfg, error, out_dir, width=width, height=height)


TASK = tasks.Task(
    name="grasp",
    config_type=GraspConfig,
    default_config=default_config,
    config_from_dict=config_from_dict,
    make_simulator=make_simulator,
    resolve_config=resolve_config,
    experiment="taskpose_mjx.evaluation.experiments.grasp",
    render=render,
)
