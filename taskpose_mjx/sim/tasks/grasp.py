"""The top-down grasp task: configs, the phase schedule, the outcome rules and the task's simulators.

One environment per error cell `eps`: the tool is placed at `inv(pose_from_error(eps)) @ T_og` in the
object frame (the object resting at the origin, where `scene.settle` finds it at rest), starts
`pregrasp_offset` back along its approach axis (tool -z), approaches, closes, lifts and holds. The
wrist target and finger targets at step k are a function of k alone (`schedule`), shared by the
two implementations of the protocol, and so is the classification (`classify`), which takes the
array module as an argument so that both run the same lines:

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
from taskpose_mjx.sim import grippers, objects, tasks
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
    corners: np.ndarray  # (n, 3) gripper collision box corners, tool frame, open
    object_qpos: np.ndarray  # (7,) the object's resting free-joint coordinates (`scene.settle`)
    T_wo: np.ndarray  # (4, 4) the same resting pose: the object frame in the world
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
        The params, float64 numpy arrays.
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
    return RolloutParams(
        T_og=np.asarray(T_og, np.float64),
        q_og=q_og,
        back=sched.back,
        lift=sched.lift,
        grip=sched.grip,
        corners=gripper_corners(m, idx),
        object_qpos=rest,
        T_wo=t_wo,
        model=m,
        index=idx,
        task=cfg.task,
        closed_step=sched.closed_step,
        impl=impl,
        naconmax=cfg.sim.naconmax * batch_size,
        njmax=cfg.sim.njmax,
    )


def wrist_target(pos, rot, back, lift, xp: ModuleType = np):
    """Wrist target position: `back` behind the grasp pose along tool z, raised by `lift`."""
    return pos - rot[..., :, 2] * back + xp.asarray([0.0, 0.0, 1.0], dtype=pos.dtype) * lift


def pregrasp_in_table(pos, rot, corners, offset: float, xp: ModuleType = np):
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


def classify(ms: Measures, task: TaskConfig, xp: ModuleType = np):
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


def metadata(cfg: GraspConfig, obj: objects.ObjectModel) -> dict:
    """JSON-safe store attributes of a grasp map: task, object, gripper, `T_ot`, sim."""
    return tasks.store_metadata(cfg, obj.mesh_hash, obj.T_og)


def resolve_config(cfg: GraspConfig) -> GraspConfig:
    """The config with its MJX implementation decided: `auto` becomes `warp` or `jax`.

    This is what a simulator runs and what a store's hash covers, so that warp and jax (which do
    not agree on every cell) never resume each other's maps. Native configs are unchanged.
    """
    if cfg.sim.backend != "mjx" or cfg.sim.impl != "auto":
        return cfg
    from taskpose_mjx.sim.tasks.grasp_mjx import resolve_impl

    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, impl=resolve_impl("auto")))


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
