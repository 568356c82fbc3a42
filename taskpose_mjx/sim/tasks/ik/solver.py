"""Damped least squares IK from fixed seeds, with the base fixed (all restarts vmapped)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jp
import numpy as np

from taskpose_mjx.core import se3
from taskpose_mjx.sim.tasks.ik.collision import links_collide
from taskpose_mjx.sim.tasks.ik.kinematics import forward

if TYPE_CHECKING:
    from taskpose_mjx.sim.tasks.ik import IkParams, TaskConfig

# A ready pose (the first seed): elbow up, tool pointing down over the table in front of the base
# (shoulder_pan = pi turns the arm, which extends along -x at zero, forwards).
HOME = (np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)


def seeds(task: TaskConfig, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The restarts' initial joint angles (restarts, 6): `HOME`, then uniform in limits and (-pi, pi)."""
    rng = np.random.default_rng(task.seed)
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    rand = rng.uniform(lo, hi, size=(task.restarts - 1, 6))
    return np.concatenate([np.clip(np.asarray(HOME)[None], lower, upper), rand])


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


def reached(q, pos_err, rot_err, collides, params: IkParams) -> jax.Array:
    """Per restart: within tolerance, inside the joint limits and collision-free."""
    task = params.task
    inside = jp.all((q >= params.lower) & (q <= params.upper), axis=-1)
    return (pos_err <= task.pos_tol) & (rot_err <= task.rot_tol) & inside & ~collides
