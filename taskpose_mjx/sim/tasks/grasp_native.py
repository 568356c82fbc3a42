"""The grasp protocol in native MuJoCo (C, float64), one cell at a time, and its process pool.

The reference physics for the MJX rollout (`grasp_mjx.py`) and the fast path on machines without a
GPU. It uses the same scene, the same schedule, the same tool poses and the same `classify`; only
the stepping differs (`mujoco.mj_step` in a Python loop). `make_simulator` runs it on a process
pool (`boundary.PoolSimulator`), each worker building the scene once. Nothing here imports JAX.
"""

import dataclasses
from collections.abc import Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from taskpose_mjx.sim import backends, boundary, objects
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp
from taskpose_mjx.sim.tasks.grasp import GraspConfig, RolloutParams

StepCallback = Callable[[int, mujoco.MjData], None]


def native_params(cfg: GraspConfig, m: mujoco.MjModel, T_og: np.ndarray) -> RolloutParams:
    """`grasp.rollout_params` for the native rollout (float64 throughout)."""
    return grasp.rollout_params(cfg, m, T_og, "jax")


def tool_poses(errors: np.ndarray, params: RolloutParams) -> tuple[np.ndarray, ...]:
    """The perturbed grasp poses in the world, `T_wo @ inv(pose_from_error(error)) @ T_og`.

    The float64 counterpart of `grasp_mjx.tool_pose` (a test checks that they agree).

    Args:
        errors: (n, 6) errors (tx, ty, tz, rx, ry, rz).
        params: `native_params(...)`.

    Returns:
        Positions (n, 3), quaternions (n, 4) (w, x, y, z) and rotations (n, 3, 3).
    """
    errors = np.asarray(errors, np.float64).reshape(-1, 6)
    inv_e = Rotation.from_euler("xyz", errors[:, 3:]).inv()
    r_wo = Rotation.from_quat(params.object_qpos[3:], scalar_first=True)
    r_og = Rotation.from_quat(params.q_og, scalar_first=True)
    r = r_wo * inv_e * r_og
    # inv(E) @ T_og translates by R_E^T (p_og - t_E); T_wo then moves that into the world.
    p_o = inv_e.apply(params.T_og[:3, 3] - errors[:, :3])
    pos = p_o @ params.T_wo[:3, :3].T + params.T_wo[:3, 3]
    return pos, r.as_quat(scalar_first=True), r.as_matrix()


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


_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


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

    The same protocol as `grasp_mjx.measure`, step for step (protective stop included).

    Args:
        m: the scene (as for the MJX rollout).
        d: scratch data of `m`; reset here.
        pos: (3,) tool position of the perturbed grasp pose (see `tool_poses`).
        quat: (4,) its orientation (w, x, y, z).
        rot: (3, 3) the same orientation as a matrix.
        params: `native_params(...)` of the same scene.
        on_step: called as `on_step(k, d)` after each step k (e.g. to render frames).
    """
    idx, task, gripper = params.index, params.task, params.gripper
    mujoco.mj_resetData(m, d)
    start = grasp.wrist_target(pos, rot, task.pregrasp_offset, 0.0, np)
    h, o = idx.hand_qpos, idx.object_qpos
    d.qpos[h : h + 3], d.qpos[h + 3 : h + 7] = start, quat
    d.qpos[o : o + 7] = params.object_qpos
    d.mocap_pos[idx.wrist_mocap], d.mocap_quat[idx.wrist_mocap] = start, quat
    targets = grasp.wrist_target(pos, rot, params.back[:, None], params.lift[:, None], np)
    last = len(targets) - 1
    kc, load, stopped, peak, speed, finite = 0, np.zeros(2), False, 0.0, 0.0, True
    rel_closed = rel_hold = (np.zeros(3), np.eye(3))
    for k in range(last + 1):
        d.mocap_pos[idx.wrist_mocap] = targets[kc]
        d.ctrl[idx.grip_actuator] = params.grip[kc]
        mujoco.mj_step(m, d)
        load = grasp.filtered_load(
            np.stack(grasp.wrist_load(d.actuator_force, idx, np)), load, params.stop_gain
        )
        if k <= params.closed_step:
            stopped |= bool(load[0] > gripper.stop_force or load[1] > gripper.stop_torque)
            peak = max(peak, float(load[0]))
        speed = max(speed, float(np.max(np.abs(d.qvel))))
        finite &= bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
        if k == params.closed_step:
            rel_closed = _pose_in_tool(d, idx)
        if k == params.hold_step:
            rel_hold = _pose_in_tool(d, idx)
        if not stopped:
            kc = min(k + 1, last)
        if on_step is not None:
            on_step(k, d)
    rel_end = _pose_in_tool(d, idx)
    slip_t, slip_cos = grasp.slip(rel_closed, rel_end, np)
    creep, _ = grasp.slip(rel_hold, rel_end, np)
    # MuJoCo resets the data by itself when the accelerations blow up; count that as divergence.
    warned = any(d.warning[w].number > 0 for w in _DIVERGENCE_WARNINGS)
    r_obj = d.xmat[idx.object_body].reshape(3, 3)
    return grasp.Measures(
        in_table=grasp.pregrasp_in_table(
            pos, rot, params.corners, params.radii, task.pregrasp_offset, np
        ),
        finite=finite and not warned,
        speed=speed,
        stopped=stopped,
        peak_force=peak,
        rise=d.xipos[idx.object_body, 2] - params.com_z,
        clearance=grasp.lowest_point(params.vertices, d.xpos[idx.object_body], r_obj, np),
        touch=d.sensordata[list(idx.pad_sensors)].copy(),
        slip_t=slip_t,
        slip_cos=slip_cos,
        creep=creep,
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


def measure_cells(
    m: mujoco.MjModel, d: mujoco.MjData, errors: np.ndarray, params: RolloutParams
) -> list[grasp.Measures]:
    """The measures of each error (n, 6), simulated one after another in `d` (studies, tests)."""
    return [measure(m, d, *cell, params) for cell in zip(*tool_poses(errors, params), strict=True)]


def _start_worker(cfg: GraspConfig, obj: objects.ObjectModel) -> tuple:
    # No JAX in a worker (a test checks): on a GPU host, sixteen workers each opening a CUDA client
    # took the GPU's memory and ran the pool at 20 K env-steps/s on 16 cores.
    m = build_model(obj, cfg.gripper, cfg.sim)
    return m, mujoco.MjData(m), native_params(cfg, m, obj.T_og)


def _run_chunk(state: tuple, poses: tuple[np.ndarray, ...]) -> np.ndarray:
    m, d, params = state
    return run_cells(m, d, poses, params)


def make_simulator(cfg: GraspConfig, obj: objects.ObjectModel) -> boundary.PoolSimulator:
    """Native MuJoCo over a process pool of `cfg.sim.workers` (0: one per core).

    Args:
        cfg: the grasp config, `sim.backend` native; `sim.workers` and `sim.batch_size` 0 are
            chosen here (every core; `backends.native_batch_size`).
        obj: the loaded object.
    """
    workers = backends.workers(cfg.sim.workers)
    batch_size = cfg.sim.batch_size or backends.native_batch_size(workers)
    cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, workers=workers, batch_size=batch_size)
    )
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
