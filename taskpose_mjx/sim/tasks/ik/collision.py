"""Collision checks of the IK task: the base footprint against the table, the links against the
table and the base box."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jp

from taskpose_mjx.core import se3

if TYPE_CHECKING:
    from taskpose_mjx.sim.tasks.ik import IkParams


def footprint_collides(base: jax.Array, params: IkParams) -> jax.Array:
    """Whether the base box's footprint overlaps the table's (separating axis test in the plane).

    Args:
        base: (3,) planar base pose (x, y, yaw).
        params: the rollout params (table and base boxes).
    """
    c, s = jp.cos(base[2]), jp.sin(base[2])
    rot = jp.array([[c, -s], [s, c]])
    centre = base[:2] + rot @ params.base_offset[:2]
    delta = centre - params.table_pos[:2]
    hb, ht = params.base_half[:2], params.table_half[:2]
    # Table axes (world x, y): the base's extent along each is |R| @ hb.
    on_table = jp.all(jp.abs(delta) < ht + jp.abs(rot) @ hb)
    # Base axes (its columns): the table's extent along each is |R^T| @ ht.
    on_base = jp.all(jp.abs(rot.T @ delta) < hb + jp.abs(rot.T) @ ht)
    return on_table & on_base


def links_collide(base: jax.Array, frames: jax.Array, params: IkParams) -> jax.Array:
    """Whether a link capsule touches the table box or the base box (points along each axis).

    Args:
        base: (3,) planar base pose.
        frames: (6, 4, 4) arm body poses of `forward`.
        params: the rollout params.
    """
    geoms = se3.compose(frames[jp.asarray(params.geom_body)], params.geoms)
    centre, axis = geoms[:, :3, 3], geoms[:, :3, 2]
    t = jp.linspace(-1.0, 1.0, params.task.capsule_points)
    points = centre[:, None] + t[None, :, None] * (params.link_half[:, None, None] * axis[:, None])
    c, s = jp.cos(base[2]), jp.sin(base[2])
    base_centre = jp.concatenate([base[:2], jp.zeros(1, base.dtype)]) + jp.stack(
        [
            c * params.base_offset[0] - s * params.base_offset[1],
            s * params.base_offset[0] + c * params.base_offset[1],
            params.base_offset[2],
        ]
    )
    rel = points - base_centre
    to_base = jp.stack(
        [c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]],
        axis=-1,
    )  # in the (yawed) base box frame
    radius = params.link_radius[:, None]
    hits_table = _box_distance(points - params.table_pos, params.table_half) < radius
    hits_base = _box_distance(to_base, params.base_half) < radius
    return jp.any(hits_table | hits_base)


def _box_distance(p: jax.Array, half: jax.Array) -> jax.Array:
    """Distance of points (..., 3), in a box's frame, to the box (0 inside)."""
    return jp.linalg.norm(jp.maximum(jp.abs(p) - half, 0.0), axis=-1)
