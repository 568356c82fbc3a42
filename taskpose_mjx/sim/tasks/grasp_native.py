"""The grasp protocol in native MuJoCo (C, float64), one cell at a time, and its process pool.

The reference physics for the MJX rollout (`grasp_mjx.py`) and the fast path on machines without a
GPU. It uses the same scene, the same schedule, the same tool poses and the same `classify`; only
the stepping differs (`mujoco.mj_step` in a Python loop). `make_simulator` runs it on a process
pool (`boundary.PoolSimulator`), each worker building the scene once.
"""

import dataclasses
from collections.abc import Callable

import mujoco
import numpy as np

from taskpose_mjx.sim import boundary, objects
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp
from taskpose_mjx.sim.tasks.grasp import GraspConfig, RolloutParams

StepCallback = Callable[[int, mujoco.MjData], None]


def native_params(cfg: GraspConfig, m: mujoco.MjModel, T_og: np.ndarray) -> RolloutParams:
    """`grasp.rollout_params` for the native rollout.

    The arrays pass through float32, as the MJX rollout sees them.
    """
    params = grasp.rollout_params(cfg, m, T_og, "jax")
    arrays = ("T_og", "q_og", "back", "lift", "grip", "corners", "object_qpos", "T_wo")
    rounded = {
        f: np.asarray(np.asarray(getattr(params, f), np.float32), np.float64) for f in arrays
    }
    return dataclasses.replace(params, **rounded)


def tool_poses(errors: np.ndarray, params: RolloutParams) -> tuple[np.ndarray, ...]:
    """Batched tool poses as float64 numpy: positions (n, 3), quaternions (n, 4), rotations.

    Computed as the MJX rollout computes them, in float32 JAX on the CPU.
    """
    import jax

    from taskpose_mjx.sim.tasks import grasp_mjx

    with jax.default_device(jax.devices("cpu")[0]):
        out = grasp_mjx.tool_pose(np.asarray(errors, np.float32), grasp_mjx.device_params(params))
    return tuple(np.asarray(a, np.float64) for a in out)


def rollout(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    pos: np.ndarray,
    quat: np.ndarray,
    rot: np.ndarray,
    params: RolloutParams,
    on_step: StepCallback | None = None,
) -> int:
    """Simulates one grasp from its perturbed tool pose and returns the outcome code.

    Arguments as for `measure`.
    """
    return int(grasp.classify(measure(m, d, pos, quat, rot, params, on_step), params.task, np))


def measure(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    pos: np.ndarray,
    quat: np.ndarray,
    rot: np.ndarray,
    params: RolloutParams,
    on_step: StepCallback | None = None,
) -> grasp.Measures:
    """Simulates one grasp from its perturbed tool pose and returns the measures of its outcome.

    Args:
        m: the scene (as for the MJX rollout).
        d: scratch data of `m`; reset here.
        pos: (3,) tool position of the perturbed grasp pose (see `tool_poses`).
        quat: (4,) its orientation (w, x, y, z).
        rot: (3, 3) the same orientation as a matrix.
        params: `native_params(...)` of the same scene.
        on_step: called as `on_step(k, d)` after each step k (e.g. to render frames).
    """
    idx, task = params.index, params.task
    mujoco.mj_resetData(m, d)
    start = grasp.wrist_target(pos, rot, task.pregrasp_offset, 0.0, np)
    h, o = idx.hand_qpos, idx.object_qpos
    d.qpos[h : h + 3], d.qpos[h + 3 : h + 7] = start, quat
    d.qpos[o : o + 7] = params.object_qpos
    d.mocap_pos[idx.wrist_mocap], d.mocap_quat[idx.wrist_mocap] = start, quat
    targets = grasp.wrist_target(pos, rot, params.back[:, None], params.lift[:, None], np)
    fingers = list(idx.finger_actuators)
    rel_closed = (np.zeros(3), np.eye(3))
    for k in range(len(targets)):
        d.mocap_pos[idx.wrist_mocap] = targets[k]
        d.ctrl[fingers] = params.grip[k]
        mujoco.mj_step(m, d)
        if k == params.closed_step:
            rel_closed = _pose_in_tool(d, idx)
        if on_step is not None:
            on_step(k, d)
    slip_t, slip_cos = grasp.slip(rel_closed, _pose_in_tool(d, idx), np)
    # MuJoCo resets the data by itself when the accelerations blow up; count that as divergence.
    reset = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
    return grasp.Measures(
        in_table=grasp.pregrasp_in_table(pos, rot, params.corners, task.pregrasp_offset, np),
        finite=bool(np.all(np.isfinite(np.concatenate([d.qpos, d.qvel])))) and not reset,
        speed=np.max(np.abs(d.qvel)),
        rise=d.xpos[idx.object_body, 2] - params.object_qpos[2],
        touch=d.sensordata[list(idx.pad_sensors)].copy(),
        slip_t=slip_t,
        slip_cos=slip_cos,
    )


def _pose_in_tool(d: mujoco.MjData, idx) -> tuple[np.ndarray, np.ndarray]:
    return grasp.object_in_tool(
        d.site_xpos[idx.tcp_site],
        d.site_xmat[idx.tcp_site].reshape(3, 3),
        d.xpos[idx.object_body],
        d.xmat[idx.object_body].reshape(3, 3),
    )


def run_cells(
    m: mujoco.MjModel, d: mujoco.MjData, poses: tuple[np.ndarray, ...], params: RolloutParams
) -> np.ndarray:
    """Outcome codes (n,) uint8 of the cells whose tool poses `tool_poses(...)` gave."""
    return np.array(
        [rollout(m, d, p, q, r, params) for p, q, r in zip(*poses, strict=True)], np.uint8
    )


def _start_worker(cfg: GraspConfig, obj: objects.ObjectModel) -> tuple:
    # A worker needs JAX only to build its params: on a GPU host, sixteen workers each opening a
    # CUDA client took the GPU's memory and ran the pool at 20 K env-steps/s on 16 cores.
    import jax

    jax.config.update("jax_platforms", "cpu")
    m = build_model(obj, cfg.gripper, cfg.sim)
    return m, mujoco.MjData(m), native_params(cfg, m, obj.T_og)


def _run_chunk(state: tuple, poses: tuple[np.ndarray, ...]) -> np.ndarray:
    m, d, params = state
    return run_cells(m, d, poses, params)


def make_simulator(cfg: GraspConfig, obj: objects.ObjectModel) -> boundary.PoolSimulator:
    """Native MuJoCo over a process pool of `cfg.sim.workers` (0: one per core).

    Args:
        cfg: the grasp config, `sim.backend` native.
        obj: the loaded object.
    """
    params = native_params(cfg, build_model(obj, cfg.gripper, cfg.sim), obj.T_og)
    return boundary.PoolSimulator(
        _start_worker,
        (cfg, obj),
        _run_chunk,
        prepare=lambda errors: tool_poses(errors, params),
        workers=cfg.sim.workers,
        batch_size=cfg.sim.batch_size,
        steps_per_cell=len(params.back),
        config=cfg,
        metadata=grasp.metadata(cfg, obj),
    )
