"""The grasp protocol in MJX: the pure, unbatched rollout of one cell, and its vmapped simulator.

`rollout(mx, error, params)` simulates one grasp on the device; `make_simulator` wraps it in the
batch boundary (`boundary.VmapSimulator`, `jax.jit(jax.vmap(...))`). The schedule, the tool pose's
definition and the classification are the task's (`grasp.py`), shared with native MuJoCo.
"""

import dataclasses

import jax
import jax.numpy as jp
from jax.typing import ArrayLike

from taskpose_mjx.core import se3
from taskpose_mjx.sim import backends, boundary, linesearch, objects, quiet
from taskpose_mjx.sim.scenes.grasp import build_model
from taskpose_mjx.sim.tasks import grasp
from taskpose_mjx.sim.tasks.grasp import GraspConfig, Measures, RolloutParams

mjx = quiet.import_mjx()  # without the "Failed to import warp" lines of a machine without it

# Arrays traced, the fields marked static (model, index, task, ...) hashed into the compilation.
jax.tree_util.register_dataclass(RolloutParams)


def device_params(params: RolloutParams) -> RolloutParams:
    """The params with float32 device arrays, as the rollout traces them."""
    return jax.tree.map(lambda x: jp.asarray(x, jp.float32), params)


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


def rollout(mx: mjx.Model, error: jax.Array, params: RolloutParams) -> jax.Array:
    """Simulates one grasp and returns its outcome code (uint8 scalar).

    Pure and unbatched: `make_simulator` wraps it in `jax.jit(jax.vmap(...))`.

    Args:
        mx: the scene on the device (`mjx.put_model(m, impl=params.impl)`).
        error: (6,) error (tx, ty, tz, rx, ry, rz).
        params: `rollout_params(...)` of the same scene.
    """
    return grasp.classify(measure(mx, error, params), params.task, jp)


def measure(mx: mjx.Model, error: jax.Array, params: RolloutParams) -> Measures:
    """Simulates one grasp and returns the measures its outcome is decided from.

    The commands at step k are the schedule's at step k until the protective stop fires; from
    then on they stay where they were (the arm stops and holds, the gripper keeps its command).
    The data is made inside, as impl=warp requires under vmap. The steps are traced with MJX
    jax's line search as a `while_loop` (`linesearch.py`): the values of MJX's scan, without the
    iterations a vmapped scan runs after the search has converged. Arguments as for `rollout`.
    """
    idx, gripper = params.index, params.gripper
    m = params.model
    dx = mjx.make_data(m, impl=params.impl, naconmax=params.naconmax, njmax=params.njmax)
    pos, quat, rot = tool_pose(error, params)
    pos, quat, rot = pos.astype(jp.float32), quat.astype(jp.float32), rot.astype(jp.float32)
    start = grasp.wrist_target(pos, rot, params.task.pregrasp_offset, 0.0, jp)
    h, o = idx.hand_qpos, idx.object_qpos
    qpos = dx.qpos.at[h : h + 3].set(start).at[h + 3 : h + 7].set(quat)
    dx = dx.replace(
        qpos=qpos.at[o : o + 7].set(params.object_qpos),
        mocap_pos=dx.mocap_pos.at[idx.wrist_mocap].set(start),
        mocap_quat=dx.mocap_quat.at[idx.wrist_mocap].set(quat),
    )
    last = params.back.shape[0] - 1

    def pose_in_tool(dx):
        return grasp.object_in_tool(
            dx.site_xpos[idx.tcp_site],
            dx.site_xmat[idx.tcp_site].reshape(3, 3),
            dx.xpos[idx.object_body],
            dx.xmat[idx.object_body].reshape(3, 3),
        )

    def step(carry, k):
        dx, kc, load, stopped, peak, speed, finite, rel_closed, rel_hold = carry
        target = grasp.wrist_target(pos, rot, params.back[kc], params.lift[kc], jp)
        dx = dx.replace(
            mocap_pos=dx.mocap_pos.at[idx.wrist_mocap].set(target),
            ctrl=dx.ctrl.at[idx.grip_actuator].set(params.grip[kc]),
        )
        with linesearch.while_loop_line_search():
            dx = mjx.step(mx, dx)
        load = grasp.filtered_load(
            jp.stack(grasp.wrist_load(dx.actuator_force, idx, jp)), load, params.stop_gain
        )
        armed = k <= params.closed_step
        stopped = stopped | (
            armed & ((load[0] > gripper.stop_force) | (load[1] > gripper.stop_torque))
        )
        peak = jp.maximum(peak, jp.where(armed, load[0], 0.0))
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
        return (dx, kc, load, stopped, peak, speed, finite, rel_closed, rel_hold), None

    rel0 = (jp.zeros(3, jp.float32), jp.eye(3, dtype=jp.float32))
    zero = jp.zeros((), jp.float32)
    load0 = jp.zeros(2, jp.float32)
    carry = (dx, jp.zeros((), jp.int32), load0, jp.array(False), zero, zero, jp.array(True))
    carry = (*carry, rel0, rel0)
    (dx, _, _, stopped, peak, speed, finite, rel_closed, rel_hold), _ = jax.lax.scan(
        step, carry, jp.arange(last + 1)
    )
    rel_end = pose_in_tool(dx)
    slip_t, slip_cos = grasp.slip(rel_closed, rel_end, jp)
    creep, _ = grasp.slip(rel_hold, rel_end, jp)
    p_obj, r_obj = dx.xpos[idx.object_body], dx.xmat[idx.object_body].reshape(3, 3)
    return Measures(
        in_table=grasp.pregrasp_in_table(
            pos, rot, params.corners, params.radii, params.task.pregrasp_offset, jp
        ),
        finite=finite,
        speed=speed,
        stopped=stopped,
        peak_force=peak,
        rise=dx.xipos[idx.object_body, 2] - params.com_z,
        clearance=grasp.lowest_point(params.vertices, p_obj, r_obj, jp),
        touch=dx.sensordata[jp.asarray(idx.pad_sensors)],
        slip_t=slip_t,
        slip_cos=slip_cos,
        creep=creep,
    )


def _cell(model: tuple[mjx.Model, RolloutParams], error: jax.Array) -> jax.Array:
    mx, params = model
    return rollout(mx, error, params)


def make_simulator(cfg: GraspConfig, obj: objects.ObjectModel) -> boundary.VmapSimulator:
    """`jax.jit(jax.vmap(rollout))` over batches of `cfg.sim.batch_size`, split over the local devices.

    Args:
        cfg: the grasp config, `sim.backend` mjx and `sim.impl` resolved (`grasp.resolve_config`);
            `sim.batch_size` 0 is chosen here (`backends.mjx_batch_size`).
        obj: the loaded object.
    """
    m = build_model(obj, cfg.gripper, cfg.sim)
    impl = cfg.sim.impl
    devices = len(jax.local_devices())
    if not cfg.sim.batch_size:  # the free memory of one device, times the devices
        batch_size = backends.mjx_batch_size(impl, cfg.sim.njmax) * devices
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, batch_size=batch_size))
    # Each device simulates its slice of the batch: warp allocates contacts for that many worlds.
    per_device = boundary.device_batch(cfg.sim.batch_size, devices) // devices
    params = grasp.rollout_params(cfg, m, obj.T_og, impl, per_device)
    # On the CPU a batch larger than jaxlib's inline LAPACK limit deadlocks (see
    # boundary._LAPACK_INLINE_FLOPS; 219 cells for the grasp scenes' nv = 14): each device's
    # slice runs as equal slices under the limit inside the same jitted call. Measured on two
    # shared cores, it costs nothing: 50.3 ms of CPU per cell as 2 x 128, 50.5 ms in one vmap of 218.
    cpu = impl == "jax" and jax.default_backend() == "cpu"
    return boundary.VmapSimulator(
        _cell,
        (mjx.put_model(m, impl=impl), device_params(params)),
        batch_size=cfg.sim.batch_size,
        steps_per_cell=len(params.back),
        config=cfg,
        metadata=grasp.metadata(cfg, obj),
        slice_limit=boundary.lapack_inline_batch(m.nv) if cpu else None,
    )
