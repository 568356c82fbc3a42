"""SE(3) helpers in JAX: homogeneous poses, Euler angles (scipy extrinsic 'xyz'), error 6-vectors.

Every function broadcasts over leading axes and accepts numpy or JAX input. Euler angles follow
`scipy.spatial.transform.Rotation.from_euler('xyz', ...)`: extrinsic x, then y, then z, so
`R = Rz(rz) @ Ry(ry) @ Rx(rx)`, with the canonical branch `ry in [-pi/2, pi/2]`.
"""

import jax
import jax.numpy as jp
from jax.typing import ArrayLike


def compose(a: ArrayLike, b: ArrayLike) -> jax.Array:
    """Returns `a @ b` for (..., 4, 4) poses."""
    a, b = jp.asarray(a), jp.asarray(b)
    # Unrolled: XLA's CPU batched 4x4 dot is several times slower than these fused multiply-adds.
    rows = [sum(a[..., i, k, None] * b[..., k, :] for k in range(4)) for i in range(4)]
    return jp.stack(rows, axis=-2)


def inverse(t: ArrayLike) -> jax.Array:
    """Inverse of (..., 4, 4) rigid transforms, using the rotation's transpose."""
    t = jp.asarray(t)
    rot_t = jp.swapaxes(t[..., :3, :3], -1, -2)
    pos = -jp.einsum("...ij,...j->...i", rot_t, t[..., :3, 3])
    return make_pose(rot_t, pos)


def make_pose(rot: ArrayLike, pos: ArrayLike) -> jax.Array:
    """Builds (..., 4, 4) poses from (..., 3, 3) rotations and (..., 3) translations."""
    rot, pos = jp.asarray(rot), jp.asarray(pos)
    batch = jp.broadcast_shapes(rot.shape[:-2], pos.shape[:-1])
    top = jp.concatenate(
        [jp.broadcast_to(rot, batch + (3, 3)), jp.broadcast_to(pos, batch + (3,))[..., None]],
        axis=-1,
    )
    bottom = jp.broadcast_to(jp.array([0.0, 0.0, 0.0, 1.0], dtype=top.dtype), batch + (1, 4))
    return jp.concatenate([top, bottom], axis=-2)


def euler_to_matrix(euler: ArrayLike) -> jax.Array:
    """Rotation matrices (..., 3, 3) from (..., 3) extrinsic 'xyz' Euler angles (rx, ry, rz)."""
    e = jp.asarray(euler)
    cx, cy, cz = jp.cos(e[..., 0]), jp.cos(e[..., 1]), jp.cos(e[..., 2])
    sx, sy, sz = jp.sin(e[..., 0]), jp.sin(e[..., 1]), jp.sin(e[..., 2])
    rows = [
        [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
        [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
        [-sy, cy * sx, cy * cx],
    ]
    return jp.stack([jp.stack(r, axis=-1) for r in rows], axis=-2)


def atan2(y: ArrayLike, x: ArrayLike) -> jax.Array:
    """Four-quadrant arctangent, within 3e-7 rad of `jp.arctan2` and an order of magnitude faster.

    XLA's CPU `atan2` does not vectorise; this branch-free version (one octant reduction, then the
    Cephes `atanf` polynomial) does, and dominates the scorer's cost otherwise.
    """
    y, x = jp.asarray(y), jp.asarray(x)
    ax, ay = jp.abs(x), jp.abs(y)
    hi, lo = jp.maximum(ax, ay), jp.minimum(ax, ay)
    a = lo / jp.where(hi == 0, 1.0, hi)
    upper = a > 0.41421356  # tan(pi/8)
    a = jp.where(upper, (a - 1.0) / (a + 1.0), a)
    z = a * a
    poly = ((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1
    r = poly * z * a + a
    r = jp.where(upper, r + jp.pi / 4, r)
    r = jp.where(ay > ax, jp.pi / 2 - r, r)
    r = jp.where(x < 0, jp.pi - r, r)
    return jp.where(y < 0, -r, r)


def matrix_to_euler(rot: ArrayLike) -> jax.Array:
    """Extrinsic 'xyz' Euler angles (..., 3) of (..., 3, 3) rotations, scipy's canonical branch.

    At gimbal lock (|ry| = pi/2) only rx - rz (ry > 0) or rx + rz (ry < 0) is defined; like scipy,
    rz is set to 0 there and the whole in-plane angle goes to rx.
    """
    r = jp.asarray(rot)
    return jp.stack(_euler({(i, j): r[..., i, j] for i in range(3) for j in range(3)}), axis=-1)


def _euler(r: dict) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(rx, ry, rz) from the rotation entries r[(i, j)] that extrinsic 'xyz' needs."""
    cy = jp.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2)
    # atan2 keeps ry well conditioned near +-pi/2, where arcsin of -r20 is not.
    ry = atan2(-r[2, 0], cy)
    # Below this cos(ry) the free-branch arctangents see only round-off (float32 resolution).
    locked = cy < 1e-6
    # At ry = +pi/2, r01 = sin(rx - rz) and r11 = cos(rx - rz); at -pi/2, r01 = -sin(rx + rz).
    rx_locked = atan2(jp.where(ry > 0, r[0, 1], -r[0, 1]), r[1, 1])
    rx = jp.where(locked, rx_locked, atan2(r[2, 1], r[2, 2]))
    rz = jp.where(locked, 0.0, atan2(r[1, 0], r[0, 0]))
    return rx, ry, rz


def relative_error(a: ArrayLike, b: ArrayLike) -> jax.Array:
    """Error 6-vectors of `inv(a) @ b`, for (..., 4, 4) poses; equals `error_from_pose`.

    Computes only the entries the Euler angles need, straight from the inputs: with millions of
    samples, materialising the (N, 4, 4) product first costs XLA three times as long.
    """
    a, b = jp.asarray(a), jp.asarray(b)
    ra, ta = a[..., :3, :3], a[..., :3, 3]

    def rel(i, j):  # (ra^T rb)[i, j]
        return sum(ra[..., k, i] * b[..., k, j] for k in range(3))

    t = [sum(ra[..., k, i] * (b[..., k, 3] - ta[..., k]) for k in range(3)) for i in range(3)]
    entries = {ij: rel(*ij) for ij in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))}
    return jp.stack(t + list(_euler(entries)), axis=-1)


def pose_from_error(v: ArrayLike) -> jax.Array:
    """Pose (..., 4, 4) of error 6-vectors (tx, ty, tz, rx, ry, rz)."""
    v = jp.asarray(v)
    return make_pose(euler_to_matrix(v[..., 3:]), v[..., :3])


def error_from_pose(t: ArrayLike) -> jax.Array:
    """Error 6-vectors (tx, ty, tz, rx, ry, rz) of (..., 4, 4) poses."""
    t = jp.asarray(t)
    return jp.concatenate([t[..., :3, 3], matrix_to_euler(t[..., :3, :3])], axis=-1)


def geodesic_angle(ra: ArrayLike, rb: ArrayLike) -> jax.Array:
    """Angle (radians) of the relative rotation `ra^T rb` for (..., 3, 3) rotations."""
    ra, rb = jp.asarray(ra), jp.asarray(rb)
    trace = jp.einsum("...ij,...ij->...", ra, rb)
    return jp.arccos(jp.clip((trace - 1.0) / 2.0, -1.0, 1.0))
