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
    Cephes `atanf` polynomial) does, and dominates the scorer's cost otherwise. Its one division
    has one user: XLA's CPU fusion does not duplicate a division, so a quotient used twice would
    split the scorer into several passes over the samples.
    """
    y, x = jp.asarray(y), jp.asarray(x)
    ax, ay = jp.abs(x), jp.abs(y)
    hi, lo = jp.maximum(ax, ay), jp.minimum(ax, ay)
    upper = lo > 0.41421356 * hi  # lo / hi > tan(pi/8): reduce by pi/4
    num = jp.where(upper, lo - hi, lo)
    den = jp.where(upper, lo + hi, jp.where(hi == 0, 1.0, hi))
    a = num * (1.0 / den)
    z = a * a
    poly = ((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1
    r = poly * z * a + a
    r = jp.where(upper, r + jp.pi / 4, r)
    r = jp.where(ay > ax, jp.pi / 2 - r, r)
    r = jp.where(x < 0, jp.pi - r, r)
    return jp.where(y < 0, -r, r)


def matrix_to_euler(rot: ArrayLike) -> jax.Array:
    """Extrinsic 'xyz' Euler angles (..., 3) of (..., 3, 3) rotations, scipy's canonical branch.

    Near gimbal lock (|ry| -> pi/2) only rx - rz (ry > 0) or rx + rz (ry < 0) is well defined, and
    rz alone is decided by entries of size cos(ry); rx is taken from rz and the entries of size
    one, so that the angles always rebuild the rotation (within float32 round-off). At exact lock
    rz is 0 and the whole in-plane angle goes to rx, as in scipy.
    """
    r = jp.asarray(rot)
    return jp.stack(_euler({ij: r[..., ij[0], ij[1]] for ij in EULER_ENTRIES}), axis=-1)


# The rotation entries (i, j) that the extrinsic 'xyz' angles are computed from.
EULER_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2), (2, 0))


def _euler(r: dict) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(rx, ry, rz) from the rotation entries r[(i, j)], (i, j) in `EULER_ENTRIES`."""
    cy = jp.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2)
    # atan2 keeps ry well conditioned near +-pi/2, where arcsin of -r20 is not.
    ry = atan2(-r[2, 0], cy)
    # Below this the squares above underflow (float32); (r10, r00) no longer give a direction.
    locked = cy < 1e-12
    rz = jp.where(locked, 0.0, atan2(r[1, 0], r[0, 0]))
    # Row 1 of Rz(rz)^T R is row 1 of Ry Rx = (0, cos rx, -sin rx). (sz, cz) = (r10, r00) / cy,
    # the scale cy > 0 dropped (atan2 ignores it). Any error in rz is compensated here, because
    # the entries used are of size one even where cos(ry) is not.
    sz, cz = jp.where(locked, 0.0, r[1, 0]), jp.where(locked, 1.0, r[0, 0])
    rx = atan2(sz * r[0, 2] - cz * r[1, 2], cz * r[1, 1] - sz * r[0, 1])
    return rx, ry, rz


def relative_error(a: ArrayLike, b: ArrayLike) -> jax.Array:
    """Error 6-vectors of `inv(a) @ b`, for (..., 4, 4) poses; equals `error_from_pose`.

    Computes only the entries the Euler angles need, straight from the inputs: with millions of
    samples, materialising the (N, 4, 4) product first costs XLA three times as long.
    """
    a, b = jp.asarray(a), jp.asarray(b)
    ra, ta = a[..., :3, :3], a[..., :3, 3]
    t = [sum(ra[..., k, i] * (b[..., k, 3] - ta[..., k]) for k in range(3)) for i in range(3)]
    return jp.concatenate([jp.stack(t, axis=-1), relative_euler(ra, b[..., :3, :3])], axis=-1)


def relative_euler(ra: ArrayLike, rb: ArrayLike) -> jax.Array:
    """Euler angles (..., 3) of `ra^T @ rb`, for (..., 3, 3) rotations; equals `matrix_to_euler`.

    Only the seven entries of the product that the angles need are computed.
    """
    ra, rb = jp.asarray(ra), jp.asarray(rb)

    def rel(i, j):  # (ra^T rb)[i, j]
        return sum(ra[..., k, i] * rb[..., k, j] for k in range(3))

    return jp.stack(_euler({ij: rel(*ij) for ij in EULER_ENTRIES}), axis=-1)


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
