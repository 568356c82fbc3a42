"""Forward kinematics of the mobile manipulator in JAX: the compiled asset's own chain.

`chain_params` reads the bodies' fixed transforms from the `MjModel` once; `forward` composes them
with one z hinge per joint (equal to MuJoCo's `mj_kinematics`, a test checks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from taskpose_mjx.core import se3
from taskpose_mjx.sim.scenes.ik import ARM_JOINTS, IkIndex

if TYPE_CHECKING:
    from taskpose_mjx.sim.tasks.ik import IkParams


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
