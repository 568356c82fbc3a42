"""Symmetric twins of an object pose: the same shape, turned about the object's vertical axis.

An object declares in `conf/object/<name>.yaml` which turns leave its shape and its grasp the same
(`SymmetryConfig`: none, half turns, any turn; the mug's any turn only while its handle is hidden).
A planner that knows this may replace an estimate by whichever of its twins suits it: `canonical`
turns each pose to the twin whose heading is nearest a reference pose's.
Plain float64 numpy; poses are (..., 4, 4).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from taskpose_mjx.sim.objects import SymmetryConfig


def about_axis(theta: ArrayLike, axis_xy: tuple[float, float]) -> np.ndarray:
    """Rotations (..., 4, 4) by `theta` about the vertical axis through `axis_xy` (object frame)."""
    theta = np.asarray(theta, np.float64)
    a = np.array([axis_xy[0], axis_xy[1], 0.0])
    c, s = np.cos(theta), np.sin(theta)
    t = np.zeros(theta.shape + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 1, 0], t[..., 1, 1] = c, -s, s, c
    t[..., 2, 2] = t[..., 3, 3] = 1.0
    t[..., :3, 3] = a - t[..., :3, :3] @ a
    return t


def heading(poses: ArrayLike) -> np.ndarray:
    """The heading (..., ) of each pose's x axis in the plane: the `rz` of extrinsic 'xyz' angles."""
    poses = np.asarray(poses, np.float64)
    return np.arctan2(poses[..., 1, 0], poses[..., 0, 0])


def wrap(angle: ArrayLike) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle, np.float64) + math.pi) % (2 * math.pi) - math.pi


def twin_angles(
    poses: ArrayLike, symmetry: SymmetryConfig, reference: ArrayLike, seen: bool = False
) -> np.ndarray:
    """The turn (..., ) about the symmetry axis that takes each pose to its twin nearest `reference`.

    "Nearest" is in heading: the twin whose rotation relative to the reference has the smallest
    `rz` (extrinsic 'xyz'), exactly 0 for any turn, so that an error to the twin has no yaw.

    Args:
        poses: (..., 4, 4) object poses.
        symmetry: the object's symmetry.
        reference: (..., 4, 4) reference poses (only their rotation counts), broadcast against
            `poses`; `heading_pose(h)` for a bare heading.
        seen: whether the feature that breaks the symmetry (`symmetry.until_seen`) has been seen;
            then the pose is its own only twin.

    Returns:
        Angles: 0 without a symmetry (or once it is broken), 0 or pi for half turns, any angle for
        any turn.
    """
    poses, reference = np.asarray(poses, np.float64), np.asarray(reference, np.float64)
    rel = np.swapaxes(reference[..., :3, :3], -1, -2) @ poses[..., :3, :3]
    if symmetry.yaw == "none" or (seen and symmetry.until_seen is not None):
        return np.zeros(rel.shape[:-2])
    if symmetry.yaw == "half_turn":
        return np.where(rel[..., 0, 0] < 0, math.pi, 0.0)
    # The turn b about the pose's own z that zeroes rel's (1, 0) entry with (0, 0) positive:
    # the first column of rel @ Rz(b) is rel @ (cos b, sin b, 0).
    b = np.arctan2(-rel[..., 1, 0], rel[..., 1, 1])
    c, s = np.cos(b), np.sin(b)
    return np.where(rel[..., 0, 0] * c + rel[..., 0, 1] * s < 0, wrap(b + math.pi), b)


def heading_pose(heading: float) -> np.ndarray:
    """The (4, 4) pose turned by `heading` about the vertical: a reference of `canonical`."""
    return about_axis(np.asarray(heading, np.float64), (0.0, 0.0))


def canonical(
    poses: ArrayLike, symmetry: SymmetryConfig, reference: ArrayLike, seen: bool = False
) -> np.ndarray:
    """Each pose's twin (..., 4, 4) nearest the reference (`twin_angles`)."""
    poses = np.asarray(poses, np.float64)
    return poses @ about_axis(twin_angles(poses, symmetry, reference, seen), symmetry.axis_xy)
