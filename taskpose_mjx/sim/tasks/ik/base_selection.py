"""Where the base should stand for a grasp: an inverse-reachability map and the base it gives.

An inverse-reachability map of a grasp is the set of planar base poses from which the arm reaches
it: here base positions on a grid in the object frame, each heading towards the object (the base's
+x at the object's origin), classified by the IK task's own check (`ik.reach`: the footprint
against the table, then collision-free damped least squares to the grasp). The base a planner picks
is the centre of the acceptable region, the reachable position farthest from every unreachable or
in-table one (the maximum of the region's Euclidean distance transform, ties to the region's
centroid): the base that tolerates the largest error of the estimate in every direction, facing
the object. It gives the task's `T_ob` (`base_pos`, `base_yaw`), in place of one fixed offset.

`BasePlanner` plans from an estimate as a robot would: it turns the estimate to its symmetric twin
nearest the robot's approach (`symmetry.canonical`), puts the base at `T_ob` of that twin
(`planned_bases`) and checks it against the known table (`footprint_collides`) before anything
moves.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jp
import numpy as np
from scipy import ndimage

from taskpose_mjx.outcomes import Outcome
from taskpose_mjx.sim import boundary
from taskpose_mjx.sim.objects import SymmetryConfig, symmetry
from taskpose_mjx.sim.scenes import ik as robot
from taskpose_mjx.sim.tasks import ik
from taskpose_mjx.sim.tasks.ik import collision


@dataclasses.dataclass(frozen=True)
class ReachabilityConfig:
    """The planar grid of base positions of an inverse-reachability map (object frame, m).

    Attributes:
        x: (low, high) of the base centre's x.
        y: (low, high) of its y.
        step: grid spacing.
    """

    x: tuple[float, float] = (-1.3, 0.1)
    y: tuple[float, float] = (-1.0, 1.0)
    step: float = 0.05

    def __post_init__(self):
        for f in ("x", "y"):
            lo, hi = (float(v) for v in getattr(self, f))
            if not hi > lo:
                raise ValueError(f"reachability.{f} must be (low, high) with high > low")
            object.__setattr__(self, f, (lo, hi))
        if not self.step > 0:
            raise ValueError(f"reachability.step must be positive, got {self.step}")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's x and y values."""
        nx = int(round((self.x[1] - self.x[0]) / self.step)) + 1
        ny = int(round((self.y[1] - self.y[0]) / self.step)) + 1
        return self.x[0] + self.step * np.arange(nx), self.y[0] + self.step * np.arange(ny)


@dataclasses.dataclass(frozen=True, eq=False)
class ReachabilityMap:
    """Outcome codes of base positions facing the object.

    Attributes:
        xs, ys: the grid's axes (object frame, m).
        codes: (len(ys), len(xs)) uint8 codes of `ik.reach`: SUCCESS reachable, FAILURE not,
            INVALID the footprint overlaps the table.
    """

    xs: np.ndarray
    ys: np.ndarray
    codes: np.ndarray

    def centre(self) -> tuple[float, float]:
        """The centre of the acceptable region: the reachable position farthest from the rest.

        Raises:
            ValueError: when no base position of the grid reaches the grasp.
        """
        ok = self.codes == Outcome.SUCCESS
        if not ok.any():
            raise ValueError("no base position of the reachability grid reaches the grasp")
        # Padded with unacceptable cells: the edge of the sampled area bounds the region too.
        depth = ndimage.distance_transform_edt(np.pad(ok, 1))[1:-1, 1:-1]
        best = np.argwhere(depth == depth.max())
        iy, ix = np.nonzero(ok)
        centroid = np.array([iy.mean(), ix.mean()])
        iy, ix = best[np.argmin(np.linalg.norm(best - centroid, axis=1))]
        return float(self.xs[ix]), float(self.ys[iy])

    def margin(self) -> float:
        """Distance (m) from the centre to the nearest unacceptable grid position."""
        ok = self.codes == Outcome.SUCCESS
        return float(
            ndimage.distance_transform_edt(np.pad(ok, 1)).max() * (self.xs[1] - self.xs[0])
        )


def facing(x: float, y: float) -> float:
    """The heading of a base at (x, y) of the object frame whose +x points at the object's origin."""
    return math.atan2(-y, -x)


def _reach_cell(params: ik.IkParams, base: jax.Array) -> jax.Array:
    return ik.reach(params, base[:3])


def inverse_reachability(
    cfg: ik.IkConfig, grid: ReachabilityConfig = ReachabilityConfig()
) -> ReachabilityMap:
    """The inverse-reachability map of the config's grasp at the object's place by the table.

    Each base position of the grid faces the object (`facing`); its code comes from `ik.reach`,
    batched through the batch boundary.
    """
    m = robot.build_model()
    params = ik.rollout_params(cfg, m)
    xs, ys = grid.axes()
    gx, gy = np.meshgrid(xs, ys)
    yaw = np.arctan2(-gy, -gx)
    T_wo = np.asarray(params.T_wo, np.float64)
    # The object's frame is upright on the table: planar poses compose in the plane.
    c, s = T_wo[0, 0], T_wo[1, 0]
    world = np.stack(
        [
            T_wo[0, 3] + c * gx - s * gy,
            T_wo[1, 3] + s * gx + c * gy,
            yaw + math.atan2(s, c),
        ],
        axis=-1,
    ).reshape(-1, 3)
    simulator = boundary.VmapSimulator(
        _reach_cell,
        params,
        batch_size=cfg.sim.batch_size,
        steps_per_cell=cfg.task.iterations * cfg.task.restarts,
        config=cfg,
        metadata={},
    )
    errors = np.concatenate([world, np.zeros_like(world)], axis=1)
    codes = boundary.run_batches(simulator, errors).reshape(gx.shape)
    return ReachabilityMap(xs, ys, codes)


def select_base(
    cfg: ik.IkConfig, grid: ReachabilityConfig = ReachabilityConfig()
) -> tuple[ik.IkConfig, ReachabilityMap]:
    """The config with its base pose at the centre of the grasp's acceptable region, facing the
    object (`inverse_reachability`, `ReachabilityMap.centre`), and the map it came from.

    Raises:
        ValueError: when no base position of the grid reaches the grasp.
    """
    irm = inverse_reachability(cfg, grid)
    x, y = irm.centre()
    task = dataclasses.replace(cfg.task, base_pos=(x, y), base_yaw=facing(x, y))
    return dataclasses.replace(cfg, task=task), irm


def planned_bases(estimates: np.ndarray, T_wo: np.ndarray, T_ob: np.ndarray) -> np.ndarray:
    """Where the base goes (n, 3) (x, y, heading in the world) for estimates (n, 4, 4) of the object.

    The estimates are in the object's nominal frame `T_wo` (the table's known place for it); the
    base goes to `T_wo @ estimate @ T_ob`, onto the floor, as `ik.base_pose` does for a cell.
    """
    B = np.asarray(T_wo, np.float64) @ np.asarray(estimates, np.float64) @ np.asarray(T_ob)
    return np.stack([B[:, 0, 3], B[:, 1, 3], np.arctan2(B[:, 1, 0], B[:, 0, 0])], axis=-1)


@functools.cache
def _footprints():
    return jax.jit(jax.vmap(collision.footprint_collides, in_axes=(0, None)))


def footprint_collides(bases: np.ndarray, params: ik.IkParams) -> np.ndarray:
    """Whether each planned base (n, 3) would stand in the known table (`collision.footprint_collides`)."""
    bases = np.asarray(bases, np.float32)
    return np.asarray(_footprints()(jp.asarray(bases), params), bool)


@dataclasses.dataclass(frozen=True, eq=False)
class BasePlanner:
    """The base an estimate leads to, symmetry-aware, and whether it would stand in the table.

    Attributes:
        symmetry: the object's declared symmetry.
        params: the IK rollout's params (`ik.rollout_params`): `T_wo` (the object's known place),
            `T_ob` (the selected base) and the table.
        base_heading: the heading (rad, world) along which the base comes up to the table: the
            robot's approach direction, to whose twin an estimate is turned. None: the heading of
            the selected base at the object's known place (`T_wo @ T_ob`), so that the twin is
            the one nearest that place's orientation, the frame the task's maps are swept in.
    """

    symmetry: SymmetryConfig
    params: ik.IkParams
    base_heading: float | None = None

    @property
    def reference(self) -> np.ndarray:
        """(4, 4) the object pose (nominal frame) whose twin places the base along `base_heading`."""
        if self.base_heading is None:
            return np.eye(4)
        T_wo, T_ob = (np.asarray(a, np.float64) for a in (self.params.T_wo, self.params.T_ob))
        offset = symmetry.heading(T_wo) + symmetry.heading(T_ob)
        return symmetry.heading_pose(float(symmetry.wrap(self.base_heading - offset)))

    def canonical(self, estimates: np.ndarray, seen: bool = False) -> np.ndarray:
        """Estimates (..., 4, 4) in the object's nominal frame turned to the twin nearest the
        robot's approach; `seen`: the feature that breaks the symmetry has been seen."""
        return symmetry.canonical(estimates, self.symmetry, self.reference, seen)

    def plan(self, estimates: np.ndarray, seen: bool = False) -> np.ndarray:
        """Where the base goes (n, 3) (x, y, heading in the world) for estimates (n, 4, 4)."""
        T_wo, T_ob = (np.asarray(a, np.float64) for a in (self.params.T_wo, self.params.T_ob))
        return planned_bases(self.canonical(estimates, seen), T_wo, T_ob)

    def collides(self, bases: np.ndarray) -> np.ndarray:
        """Whether each base (n, 3) would stand in the known table."""
        return footprint_collides(bases, self.params)
