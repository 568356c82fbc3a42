"""The multiscale acceptance map: a coarse grid whose uncertain cells are subdivided, level by level.

Level 0 is an ordinary error grid (`ErrorGrid`). A level-`l` cell that the refinement found
uncertain is replaced at level `l + 1` by a *block*: its `f` children along every axis that is
subdivided at that level (`f` the refinement factor). Children tile their parent exactly: a parent
of centre `c` and step `δ` on an axis has the children of step `δ / f` and centres
`c + (j - (f - 1) / 2) δ / f`, `j = 0 .. f - 1`, so they cover the parent's extent
`[c - δ / 2, c + δ / 2]` and nothing else. With an odd `f` the middle child's centre is the parent's.
Level `l` therefore lives on a regular lattice (`Lattice`) of step `δ0 / f^m` (`m` the times the
axis has been subdivided): its centres are `start - δ0 / 2 + (k + 1/2) δ0 / f^m`, its cell `k` is
the child `k mod f^m` of level-0 cell `k // f^m`, and the nearest cell is still per-axis rounding.

- Single-value axes (a limit of 0) are never subdivided: the grid says nothing about other values.
- Periodic axes (rx, rz with a limit of π) subdivide like the others and keep wrapping: the `K f^m`
  children of the `K` cells tile the circle, child 0 of cell 0 straddling nothing but its parent.
- ry: children of the ±π/2 edge cells whose centre lies beyond π/2 are reachable by no error
  (extrinsic 'xyz' angles keep `|ry| <= π/2`); they are never simulated and take their parent's
  code.
- An axis stops being subdivided once its step is at most its target step.

A sample takes the finest level that covers it: its level-0 cell, then, while that cell has a block
at the next level, the child nearest to it (per-axis rounding inside the parent), and so on.

Storage (`open_multiscale`): the level-0 map is the store's root, an ordinary acceptance map
(`acceptance_map.py`), so every reader of a map reads a refined one at level 0. The group `refine`
holds the refinement's attributes and one group per level, `refine/level_<l>`, with
`parent` (int64, one per block: the parent's cell key at level `l - 1`), `outcome` (uint8, blocks x
block shape), optional `success_rate` (float16, same shape) and `done` (one flag per chunk of
blocks). A cell key is the level-0 flat index at level 0 and `block * block_size + offset in the
block` (C order over the block shape) at deeper levels, so that level `l`'s cells are the rows of
its arrays.
"""

import dataclasses
import functools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jp
import numpy as np
import zarr
from jax.typing import ArrayLike
from zarr.storage import LocalStore

from taskpose_mjx.core import se3
from taskpose_mjx.core.grid import AXIS_NAMES, PERIODIC_TOLERANCE, RY_LIMIT, ErrorGrid
from taskpose_mjx.outcomes import Outcome

_RY = AXIS_NAMES.index("ry")


@dataclasses.dataclass(frozen=True)
class Lattice:
    """A regular lattice of cell centres, one axis at a time (hashable: a static jit argument).

    Attributes:
      starts: the first centre of each axis.
      steps: the step of each axis.
      shape: the number of cells along each axis.
      periodic: whether each axis wraps around (its cells then tile `2π`).
    """

    starts: tuple[float, ...]
    steps: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]

    @classmethod
    def of_grid(cls, grid: ErrorGrid) -> "Lattice":
        """The lattice of an error grid's cells."""
        return cls(tuple(grid.starts), tuple(grid.steps), tuple(grid.shape), tuple(grid.periodic))

    @property
    def size(self) -> int:
        """Number of cells."""
        return math.prod(self.shape)

    def subdivided(self, factors: Sequence[int]) -> "Lattice":
        """The lattice of the children when each axis is split into `factors[a]` children."""
        starts, steps, shape = [], [], []
        for v0, d, k, f in zip(self.starts, self.steps, self.shape, factors, strict=True):
            child = d / f
            starts.append(v0 - d / 2 + child / 2)
            steps.append(child)
            shape.append(k * f)
        return Lattice(tuple(starts), tuple(steps), tuple(shape), self.periodic)

    def centres(self, index: np.ndarray) -> np.ndarray:
        """Centres (..., 6) of cells given by per-axis integer indices (..., 6)."""
        index = np.asarray(index)
        return np.asarray(self.starts) + index * np.asarray(self.steps)

    def to_attrs(self) -> dict:
        """JSON-safe description."""
        return {
            "starts": list(self.starts),
            "steps": list(self.steps),
            "shape": list(self.shape),
            "periodic": list(self.periodic),
        }


@dataclasses.dataclass(frozen=True)
class RefineSpec:
    """How a grid is refined: what fixes the lattices of the levels (and their block shapes).

    Attributes:
      levels: the number of refined levels above level 0.
      factor: children per subdivided axis and level (2 halves the step; an odd factor keeps the
        parent's centre as the middle child's).
      t_target: translation step (m) at or below which an axis is no longer subdivided; 0 leaves
        only `levels` to decide.
      r_target: the same for rotations (rad).
      axes: the axes that may be subdivided (by name); the others keep their level-0 step.
    """

    levels: int = 2
    factor: int = 2
    t_target: float = 0.0
    r_target: float = 0.0
    axes: tuple[str, ...] = AXIS_NAMES

    def __post_init__(self):
        object.__setattr__(self, "axes", tuple(self.axes))
        unknown = [a for a in self.axes if a not in AXIS_NAMES]
        if unknown or not self.axes:
            raise ValueError(f"refine.axes must be some of {list(AXIS_NAMES)}, got {self.axes!r}")
        if not (isinstance(self.levels, int) and self.levels >= 0):
            raise ValueError(f"refine.levels must be a non-negative integer, got {self.levels!r}")
        if not (isinstance(self.factor, int) and self.factor >= 2):
            raise ValueError(f"refine.factor must be an integer >= 2, got {self.factor!r}")
        for name in ("t_target", "r_target"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"refine.{name} must be a non-negative number, got {value!r}")
            object.__setattr__(self, name, float(value))


def level_factors(grid: ErrorGrid, spec: RefineSpec) -> list[tuple[int, ...]]:
    """Per level `1 .. L`, the children per axis (1 where an axis is not subdivided).

    Levels past the point where no axis subdivides any more are dropped, so the list may be
    shorter than `spec.levels`.
    """
    targets = (spec.t_target,) * 3 + (spec.r_target,) * 3
    steps = list(grid.steps)
    out = []
    for _ in range(spec.levels):
        factors = tuple(
            spec.factor if k > 1 and name in spec.axes and step > target * (1 + 1e-9) else 1
            for name, k, step, target in zip(AXIS_NAMES, grid.shape, steps, targets, strict=True)
        )
        if factors == (1,) * 6:
            break
        steps = [s / f for s, f in zip(steps, factors, strict=True)]
        out.append(factors)
    return out


def level_lattices(grid: ErrorGrid, spec: RefineSpec) -> list[Lattice]:
    """The lattice of every level, level 0 (the grid's) first."""
    return lattices_of(grid, level_factors(grid, spec))


def lattices_of(grid: ErrorGrid, factors: Sequence[tuple[int, ...]]) -> list[Lattice]:
    """The lattice of level 0 (the grid's) and of each level refined by `factors` in turn."""
    out = [Lattice.of_grid(grid)]
    for f in factors:
        out.append(out[-1].subdivided(f))
    return out


def unreachable(lattice: Lattice, index: np.ndarray) -> np.ndarray:
    """Bool (...,): cells of per-axis indices (..., 6) whose ry centre lies beyond ±π/2."""
    ry = lattice.centres(index)[..., _RY]
    return np.abs(ry) > RY_LIMIT + PERIODIC_TOLERANCE


def reachable_ry(lattice: Lattice) -> np.ndarray:
    """Bool (K,) over the lattice's ry indices: whether cells of that ry can be reached."""
    index = np.zeros((lattice.shape[_RY], 6), np.int64)
    index[:, _RY] = np.arange(lattice.shape[_RY])
    return ~unreachable(lattice, index)


def finest_index(lattice: Lattice, errors, xp=jp):
    """Per-axis indices (..., 6) on `lattice` of error 6-vectors, and whether each lies inside.

    Per-axis rounding, wrapping on periodic axes; `inside` is False where a non-periodic index
    falls outside `[0, K)` (the indices are then clipped into range). `xp` is `jax.numpy` (traced)
    or `numpy`.
    """
    ks, inside = [], xp.ones(errors.shape[:-1], bool)
    for a in range(6):
        x = (errors[..., a] - lattice.starts[a]) / lattice.steps[a]
        k_max = lattice.shape[a]
        if lattice.periodic[a]:
            k = xp.mod(xp.round(x).astype(xp.int32), k_max)
        else:
            k = xp.round(xp.clip(x, -1.0, k_max)).astype(xp.int32)
            inside = inside & (k >= 0) & (k < k_max)
            k = xp.clip(k, 0, k_max - 1)
        ks.append(k)
    return xp.stack(ks, axis=-1), inside


def _ravel(index, shape, xp):
    flat = xp.zeros(index.shape[:-1], xp.int32)
    for a, k in enumerate(shape):
        flat = flat * k + index[..., a]
    return flat


def descend(
    level0_shape: tuple[int, ...],
    factors: Sequence[tuple[int, ...]],
    child_block: Sequence,
    index,
    depth: int,
    xp=jp,
):
    """The finest stored level covering cells of per-axis indices `index` at level `depth`.

    Args:
      level0_shape: the level-0 grid's shape.
      factors: children per axis of each level `1 .. L`.
      child_block: per level `1 .. L`, an int array over level `l - 1`'s cell keys: the block of
        level `l` that refines the cell, or -1.
      index: (..., 6) per-axis indices on level `depth`'s lattice.
      depth: the level of `index`.
      xp: `jax.numpy` or `numpy`.

    Returns:
      `(level, key)`: int arrays (...,), the finest level found (at most `depth`) and the cell key
      there.
    """
    scale = [math.prod(f[a] for f in factors[:depth]) for a in range(6)]
    k = [index[..., a] // scale[a] for a in range(6)]
    key = _ravel(xp.stack(k, axis=-1), level0_shape, xp)
    level = xp.zeros(key.shape, xp.int32)
    found = xp.ones(key.shape, bool)
    for m in range(1, depth + 1):
        f = factors[m - 1]
        scale = [s // fa for s, fa in zip(scale, f, strict=True)]
        finer = [index[..., a] // scale[a] for a in range(6)]
        local = xp.stack([finer[a] - k[a] * f[a] for a in range(6)], axis=-1)
        table = child_block[m - 1]
        block = table[xp.where(found, key, 0)] if table.shape[0] else xp.full(key.shape, -1)
        found = found & (block >= 0)
        child = block * math.prod(f) + _ravel(local, f, xp)
        key = xp.where(found, child, key)
        level = xp.where(found, m, level)
        k = finer
    return level, key


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class MultiscaleAcceptance:
    """A multiscale acceptance map on the device: what the scorers take in place of a dense array.

    Attributes:
      grid: the level-0 error grid (static).
      factors: children per axis of each level `1 .. L` (static).
      level0: the level-0 acceptance, an array of `grid.shape` (bool or float in [0, 1]).
      child_block: per level `1 .. L`, int32 over level `l - 1`'s cell keys: the refining block or
        -1.
      values: per level `1 .. L`, the acceptance of level `l`'s cells by key (blocks x block size).
    """

    grid: ErrorGrid
    factors: tuple[tuple[int, ...], ...]
    level0: jax.Array
    child_block: tuple[jax.Array, ...]
    values: tuple[jax.Array, ...]

    def tree_flatten(self):
        return (self.level0, self.child_block, self.values), (self.grid, self.factors)

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(aux[0], aux[1], *children)

    @functools.cached_property
    def lattices(self) -> tuple[Lattice, ...]:
        """The lattice of each level, level 0 first."""
        return tuple(lattices_of(self.grid, self.factors))

    @property
    def depth(self) -> int:
        """The number of refined levels."""
        return len(self.factors)

    def lookup(self, errors, xp=jp):
        """Acceptance (...,), leaf id (...,) and inside mask (...,) of error 6-vectors (..., 6).

        The leaf id numbers the cells of all levels (level 0 first, then each level's keys), so
        that a histogram over leaves is the estimated error space of the multiscale map.
        """
        index, inside = finest_index(self.lattices[-1], errors, xp)
        level, key = descend(self.grid.shape, self.factors, self.child_block, index, self.depth, xp)
        dtype = xp.result_type(xp.float32, *[v.dtype for v in (self.level0, *self.values)])
        value = self.level0.reshape(-1).astype(dtype)[xp.where(level == 0, key, 0)]
        leaf, offset = key, self.grid.size
        for m, values in enumerate(self.values, start=1):
            if values.shape[0]:
                here = level == m
                value = xp.where(here, values.astype(dtype)[xp.where(here, key, 0)], value)
                leaf = xp.where(here, key + offset, leaf)
            offset += values.shape[0]
        return value, leaf, inside

    @property
    def leaves(self) -> int:
        """Cells of all levels together (the range of leaf ids)."""
        return self.grid.size + sum(int(v.shape[0]) for v in self.values)


def success_probability_multiscale(
    acceptance: MultiscaleAcceptance,
    grid: ErrorGrid,
    estimate: ArrayLike,
    samples: ArrayLike,
    weights: ArrayLike | None = None,
    p_thres: float | ArrayLike = 0.0,
) -> jax.Array:
    """`success_probability` against a multiscale map: each sample takes its finest cell.

    `success_probability` calls this when its `acceptance` is a `MultiscaleAcceptance`; the
    arguments, validation and result are the same. With `p_thres`, the estimated error space is
    the histogram over the cells the samples take (the leaves), and leaves at or below `p_thres`
    are dropped.

    Raises:
      ValueError: as `success_probability`, and when `grid` is not the map's level-0 grid.
    """
    from taskpose_mjx.core import success_probability as dense

    check_multiscale(acceptance, grid)
    dense.check_pose_shapes(estimate, samples, weights)
    args = (estimate, samples, weights, p_thres)
    if not any(isinstance(a, jax.core.Tracer) for a in args):
        for values in (acceptance.level0, *acceptance.values):
            if np.size(values):
                dense.check_acceptance(values)
        dense.check_poses("estimate", np.asarray(estimate)[None])
        dense.check_poses("samples", np.asarray(samples))
        if weights is not None:
            dense.check_weights("weights", np.asarray(weights))
        dense.check_p_thres(p_thres)
    cut = isinstance(p_thres, jax.core.Tracer) or float(np.asarray(p_thres)) > 0.0
    return _kernel(acceptance, estimate, samples, weights, p_thres, cut)


def check_multiscale(acceptance: MultiscaleAcceptance, grid: ErrorGrid) -> None:
    """Raises ValueError unless the map's level 0 is `grid` and its arrays fit its levels."""
    if acceptance.grid != grid:
        raise ValueError(
            f"acceptance is a multiscale map on the grid {acceptance.grid.to_attrs()}, not on "
            f"grid {grid.to_attrs()}"
        )
    if jp.shape(acceptance.level0) != grid.shape:
        raise ValueError(
            f"acceptance's level 0 has shape {jp.shape(acceptance.level0)}, but grid.shape is "
            f"{grid.shape}"
        )
    cells = grid.size
    for m, (table, values, f) in enumerate(
        zip(acceptance.child_block, acceptance.values, acceptance.factors, strict=True), start=1
    ):
        if jp.shape(table) != (cells,) or jp.shape(values)[0] % math.prod(f):
            raise ValueError(
                f"acceptance's level {m} does not fit: {jp.shape(table)} blocks over {cells} cells "
                f"and {jp.shape(values)} values for blocks of {math.prod(f)}"
            )
        cells = jp.shape(values)[0]


@functools.partial(jax.jit, static_argnames=("cut",))
def _kernel(acceptance, estimate, samples, weights, p_thres, cut):
    errors = se3.relative_error(estimate, samples)
    value, leaf, inside = acceptance.lookup(errors)
    return _weighted_sum(acceptance, value, leaf, inside, weights, p_thres, cut, samples)


def _weighted_sum(acceptance, value, leaf, inside, weights, p_thres, cut, like):
    dtype = jp.promote_types(jp.result_type(like, *([] if weights is None else [weights])), float)
    w = jp.ones((), dtype) if weights is None else jp.asarray(weights, dtype)
    total = leaf.shape[0] if weights is None else jp.sum(w)
    value = value.astype(dtype)
    if not cut:
        return jp.sum(jp.where(inside, w * value, 0.0)) / total
    n = acceptance.leaves
    cell = jp.where(inside, leaf, n)  # outside the grid: out of range, dropped by the scatter
    w = jp.broadcast_to(w, leaf.shape)
    p = jax.ops.segment_sum(w, cell, num_segments=n) / total
    table = jp.concatenate(
        [v.reshape(-1).astype(dtype) for v in (acceptance.level0, *acceptance.values)]
    )
    return jp.sum(jp.where(p > p_thres, p * table, 0.0))


REFINE_GROUP = "refine"


def level_name(level: int) -> str:
    """The name of a refined level's group inside `refine/`."""
    return f"level_{level}"


def stored_chunks(array: zarr.Array) -> np.ndarray:
    """Sorted int64 indices of the chunks of `array` (chunked along axis 0 only) its store holds.

    A chunk never written reads as the fill value, so a reader may skip it; finding which chunks
    exist by reading them costs one store lookup per chunk (52,233 for the done flags of the
    default 6-D grid's level 2, about 10 s), listing a local store's directory a few ms. Any other
    array or store answers every chunk, so that its reader reads them all.
    """
    n = -(-array.shape[0] // array.chunks[0]) if array.shape[0] else 0
    every = np.arange(n, dtype=np.int64)
    store = array.store_path.store
    whole = tuple(array.chunks[1:]) == tuple(array.shape[1:]) and array.shards is None
    if not (isinstance(store, LocalStore) and whole):
        return every
    base = Path(store.root) / array.store_path.path
    present = {p.relative_to(base).as_posix() for p in base.rglob("*") if p.is_file()}
    tail = (0,) * (array.ndim - 1)
    keys = (array.metadata.encode_chunk_key((int(i), *tail)) for i in every)
    return every[np.fromiter((k in present for k in keys), bool, count=n)]


@dataclasses.dataclass(frozen=True)
class LevelCounts:
    """How many cells of a stored level there are, can be reached, and are computed.

    Attributes:
      cells: the level's cells.
      computed: cells in chunks flagged done.
      reachable: cells whose ry centre lies within ±π/2 (`unreachable`): those a sweep simulates.
      reachable_computed: reachable cells in chunks flagged done.
    """

    cells: int
    computed: int
    reachable: int
    reachable_computed: int


@dataclasses.dataclass
class MultiscaleMap:
    """An opened multiscale store: the level-0 acceptance map and its refined levels.

    Attributes:
      root: the level-0 map (the store's root, an ordinary acceptance map).
      attrs: the `refine` group's attributes (settings, factors, lattices, hashes, summary).
      factors: children per axis of each stored level `1 .. depth`.
    """

    root: Any
    attrs: dict
    factors: tuple[tuple[int, ...], ...]
    _cache: dict = dataclasses.field(default_factory=dict, repr=False)

    @property
    def grid(self) -> ErrorGrid:
        """The level-0 grid."""
        return self.root.grid

    @property
    def path(self):
        """The store directory."""
        return self.root.path

    @property
    def depth(self) -> int:
        """Refined levels stored (their blocks chosen; their cells possibly not all simulated)."""
        return len(self.factors)

    @functools.cached_property
    def lattices(self) -> tuple[Lattice, ...]:
        """The lattice of each stored level, level 0 first."""
        return tuple(lattices_of(self.grid, self.factors))

    def level_group(self, level: int) -> Any:
        """The Zarr group of a refined level (1 .. depth)."""
        return self.root.group[f"{REFINE_GROUP}/{level_name(level)}"]

    def blocks(self, level: int) -> int:
        """Blocks stored at a refined level."""
        return int(self.level_group(level)["parent"].shape[0])

    def parents(self, level: int) -> np.ndarray:
        """Cell keys at `level - 1` of the blocks of `level` (written once: read once)."""
        if ("parents", level) not in self._cache:
            self._cache["parents", level] = self.level_group(level)["parent"][...]
        return self._cache["parents", level]

    def codes(self, level: int) -> np.ndarray:
        """Outcome codes (cells,) of a level's cells by key (0 where not computed)."""
        if ("codes", level) not in self._cache:
            if level == 0:
                codes = self.root.outcome[...].reshape(-1)
            else:
                codes = self.level_group(level)["outcome"][...].reshape(-1)
            self._cache["codes", level] = codes
        return self._cache["codes", level]

    def cells(self, level: int) -> int:
        """Cells at a level (level 0: the grid's; a refined level: blocks x block size)."""
        if level == 0:
            return self.grid.size
        return self.blocks(level) * math.prod(self.factors[level - 1])

    def code_counts(self, level: int) -> np.ndarray:
        """Int64 (len(Outcome),): the level's cells per outcome code, not computed (0) included.

        The same as `np.bincount(codes(level))`; at a refined level whose codes are not loaded,
        only the chunks the store holds are read (the others hold the fill value, 0).
        """
        if level == 0 or ("codes", level) in self._cache:
            return np.bincount(self.codes(level), minlength=len(Outcome))
        outcome = self.level_group(level)["outcome"]
        per = outcome.chunks[0]
        rows = (stored_chunks(outcome)[:, None] * per + np.arange(per)).reshape(-1)
        rows = rows[rows < outcome.shape[0]]
        counts = np.zeros(len(Outcome), np.int64)
        if len(rows):
            counts += np.bincount(outcome.oindex[rows].reshape(-1), minlength=len(Outcome))
        counts[Outcome.NOT_COMPUTED] += self.cells(level) - rows.size * outcome.shape[1]
        return counts

    def rates(self, level: int) -> np.ndarray | None:
        """Success rates (cells,) of a level's cells by key; None without several draws."""
        group = self.root.group if level == 0 else self.level_group(level)
        if "success_rate" not in group:
            return None
        return group["success_rate"][...].reshape(-1).astype(np.float64)

    @property
    def has_success_rate(self) -> bool:
        """Whether the cells store success rates (sub-cell or physics draws)."""
        return self.rates(0) is not None

    def done_cells(self, level: int) -> np.ndarray:
        """Bool (cells,): the cells of a level whose chunk is flagged done."""
        if level == 0:
            done = np.zeros(self.grid.shape, bool)
            for chunk in zip(*np.nonzero(self.root.done_chunks()), strict=True):
                done[self.root.chunk_slices(chunk)] = True
            return done.reshape(-1)
        size = math.prod(self.factors[level - 1])
        per_chunk = self.level_group(level)["outcome"].chunks[0]
        return np.repeat(self.done_flags(level), per_chunk * size)[: self.blocks(level) * size]

    def done_flags(self, level: int) -> np.ndarray:
        """Bool (chunks,): the done flag of each chunk of blocks of a refined level (1 .. depth).

        Only the flags the store holds are read (`stored_chunks`); a flag never written is 0.
        """
        group = self.level_group(level)
        flags = np.zeros(group.attrs["chunks"], bool)
        stored = stored_chunks(group["done"])
        stored = stored[stored < len(flags)]
        if len(stored):
            flags[stored] = group["done"].oindex[stored].astype(bool)
        return flags

    def level_counts(self, level: int) -> LevelCounts:
        """Cells, reachable cells and computed ones of a level, from its done flags.

        The same counts as `done_cells` and `unreachable` over `cell_index` would give, without
        a value per cell of a refined level: a block's reachable cells follow from its parent's
        ry index alone, and its chunk's flag says whether it is computed.
        """
        if level == 0:
            done = self.done_cells(0)
            reach = ~unreachable(self.lattices[0], self.cell_index(0))
            return LevelCounts(len(done), int(done.sum()), int(reach.sum()), int(reach[done].sum()))
        f = self.factors[level - 1]
        size = math.prod(f)
        per_chunk = self.level_group(level)["outcome"].chunks[0]
        done = np.repeat(self.done_flags(level), per_chunk)[: self.blocks(level)]
        # A parent of ry index p has the ry children p f + j (j < f): count those reachable.
        reach_ry = reachable_ry(self.lattices[level]).reshape(-1, f[_RY]).sum(axis=1)
        parent_ry = self.cell_index(level - 1, self.parents(level))[:, _RY]
        reach = reach_ry[parent_ry] * (size // f[_RY])
        return LevelCounts(
            self.cells(level), int(done.sum()) * size, int(reach.sum()), int(reach[done].sum())
        )

    def child_tables(self, complete_only: bool = False) -> list[np.ndarray]:
        """Per level `1 .. depth`, int32 over level `l - 1`'s keys: the refining block or -1.

        Args:
          complete_only: leave out blocks not wholly simulated (a run stopped mid-level), so
            that their samples take the parent level.
        """
        key = ("tables", complete_only)
        if key not in self._cache:
            tables, cells = [], self.grid.size
            for level in range(1, self.depth + 1):
                table = np.full(cells, -1, np.int32)
                blocks = np.arange(self.blocks(level), dtype=np.int32)
                parents = self.parents(level)
                if complete_only:
                    size = math.prod(self.factors[level - 1])
                    whole = self.done_cells(level).reshape(-1, size).all(axis=1)
                    blocks, parents = blocks[whole], parents[whole]
                table[parents] = blocks
                tables.append(table)
                cells = self.blocks(level) * math.prod(self.factors[level - 1])
            self._cache[key] = tables
        return self._cache[key]

    def cell_index(self, level: int, keys: np.ndarray | None = None) -> np.ndarray:
        """Int64 per-axis indices (cells, 6) on the level's lattice of the level's cells by key.

        Args:
          level: the level.
          keys: the cells' keys; None takes every cell and keeps the result (2.6 GB at level 2
            of the default 6-D grid, where a batch of keys, each following its own parents,
            bounds the memory).
        """
        if keys is not None:
            keys = np.asarray(keys, np.int64)
            if level == 0:
                return np.stack(np.unravel_index(keys, self.grid.shape), -1).astype(np.int64)
            f = self.factors[level - 1]
            block, offset = np.divmod(keys, math.prod(f))
            local = np.stack(np.unravel_index(offset, f), -1)
            return self.cell_index(level - 1, self.parents(level)[block]) * np.asarray(f) + local
        if ("index", level) not in self._cache:
            if level == 0:
                index = np.stack(np.unravel_index(np.arange(self.grid.size), self.grid.shape), -1)
            else:
                f = self.factors[level - 1]
                local = np.stack(np.unravel_index(np.arange(math.prod(f)), f), -1)
                parent = self.cell_index(level - 1)[self.parents(level)]
                index = (parent[:, None, :] * np.asarray(f) + local[None]).reshape(-1, 6)
            self._cache["index", level] = index.astype(np.int64)
        return self._cache["index", level]

    def code_at(self, level: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Codes of cells given by (level, key) pairs (as `descend` returns them)."""
        return self.take(self.codes, level, key, np.uint8)

    def take(self, values, level: np.ndarray, key: np.ndarray, dtype) -> np.ndarray:
        """Per-cell values of (level, key) pairs, `values(m)` being level m's array by key.

        `values` is called only for the levels the pairs name.
        """
        out = np.zeros(np.shape(key), dtype)
        for m in range(self.depth + 1):
            here = level == m
            if here.any():
                out[here] = values(m)[key[here]]
        return out

    def codes_of_cells(self, index: np.ndarray, depth: int | None = None):
        """Codes of lattice cells, each read from the finest stored level covering it.

        What a brute force at a level's step is compared with: the map's label of each of its
        cells. Blocks are followed whether or not computed (such cells read 0).

        Args:
          index: (..., 6) per-axis indices on level `depth`'s lattice.
          depth: the lattice's level, 0 .. depth; None: the finest stored.

        Returns:
          `(level, codes)`: the level each cell was read from and its code there.
        """
        depth = self.depth if depth is None else depth
        if not 0 <= depth <= self.depth:
            raise ValueError(f"depth must be in 0..{self.depth}, got {depth}")
        index = np.asarray(index, np.int64)
        shape = self.lattices[depth].shape
        if index.shape[-1:] != (6,) or (index < 0).any() or (index >= np.asarray(shape)).any():
            raise ValueError(f"index must be (..., 6) cells of the lattice {shape}")
        tables = self.child_tables()[:depth]
        level, key = descend(self.grid.shape, self.factors[:depth], tables, index, depth, np)
        return level, self.code_at(level, key)

    @property
    def complete(self) -> float:
        """Fraction of the stored cells of all levels that are computed."""
        counts = [self.level_counts(m) for m in range(self.depth + 1)]
        return sum(c.computed for c in counts) / sum(c.cells for c in counts)

    def acceptance(self, count_unstable: bool = True, soft: bool = False) -> MultiscaleAcceptance:
        """The map on the device, for `success_probability` (and the factored scorer).

        Args:
          count_unstable: whether an unstable success (code 3) counts as accepted.
          soft: use each cell's success rate (sub-cell or physics draws) as a graded acceptance,
            the expected success; refused when the store has no rates.

        Returns:
          The multiscale acceptance; blocks not wholly computed are left out (their samples take
          the parent level), and cells not computed are not accepted.

        Raises:
          ValueError: when `soft` is asked of a store without success rates.
        """
        values = []
        for level in range(self.depth + 1):
            if soft:
                rates = self.rates(level)
                if rates is None:
                    raise ValueError(f"{self.path} has no success_rate at level {level}")
                values.append(rates.astype(np.float32))
            else:
                codes = self.codes(level)
                accepted = codes == 2
                if count_unstable:
                    accepted |= codes == 3
                values.append(accepted)
        level0 = jp.asarray(values[0].reshape(self.grid.shape))
        tables = tuple(jp.asarray(t) for t in self.child_tables(complete_only=True))
        return MultiscaleAcceptance(
            self.grid, self.factors, level0, tables, tuple(jp.asarray(v) for v in values[1:])
        )


def open_multiscale(path) -> MultiscaleMap:
    """Opens a multiscale store for reading (a store without refinement has depth 0).

    Args:
      path: the store directory.

    Returns:
      The map.

    Raises:
      acceptance_map.AcceptanceMapError: when the path does not hold an acceptance map.
    """
    from taskpose_mjx.core import acceptance_map

    root = acceptance_map.open_acceptance(path)
    if REFINE_GROUP not in root.group:
        return MultiscaleMap(root, {}, ())
    group = root.group[REFINE_GROUP]
    attrs = dict(group.attrs)
    factors = [tuple(f) for f in attrs.get("factors", [])]
    depth = 0
    while depth < len(factors) and level_name(depth + 1) in group:
        depth += 1
    return MultiscaleMap(root, attrs, tuple(factors[:depth]))


def success_probability_rotation_set_multiscale(
    acceptance: MultiscaleAcceptance,
    grid: ErrorGrid,
    estimate: ArrayLike,
    rotations: ArrayLike,
    rotation_probs: ArrayLike,
    translations: ArrayLike,
    translation_weights: ArrayLike | None = None,
    p_thres: float | ArrayLike = 0.0,
) -> jax.Array:
    """The factored scorer against a multiscale map (`success_probability_rotation_set` calls it).

    The pose arithmetic stays O(T + R): each rotation's Euler error and each translation's error
    are computed once; only the lookup of the finest cell runs over the T x R pairs, row by row.

    Raises:
      ValueError: as `success_probability_rotation_set`, and when `grid` is not the map's level 0.
    """
    from taskpose_mjx.core import rotation_set

    check_multiscale(acceptance, grid)
    args = (estimate, rotations, rotation_probs, translations, translation_weights)
    rotation_set._check_shapes(grid, acceptance.level0, *args)
    if not any(isinstance(a, jax.core.Tracer) for a in (*args, p_thres)):
        rotation_set._check_values(acceptance.level0, *args, p_thres)
        for values in acceptance.values:
            if np.size(values):
                rotation_set.check_acceptance(values)
    cut = isinstance(p_thres, jax.core.Tracer) or float(np.asarray(p_thres)) > 0.0
    return _factored_kernel(acceptance, *args, p_thres, cut)


@functools.partial(jax.jit, static_argnames=("cut",))
def _factored_kernel(acceptance, estimate, rotations, probs, translations, t_weights, p_thres, cut):
    from taskpose_mjx.core.rotation_set import ROW_BATCH

    estimate, probs = jp.asarray(estimate), jp.asarray(probs)
    arrays = [rotations, probs, translations] + ([] if t_weights is None else [t_weights])
    dtype = jp.promote_types(jp.result_type(*arrays), float)
    ra, ta = estimate[:3, :3], estimate[:3, 3]
    r_err = se3.relative_euler(ra, rotations).astype(dtype)  # (R, 3), once per rotation
    d = jp.asarray(translations) - ta
    t_err = jp.stack([sum(ra[k, i] * d[:, k] for k in range(3)) for i in range(3)], axis=-1)
    n_t, n_r = t_err.shape[0], r_err.shape[0]
    w = jp.ones((n_t,), dtype) if t_weights is None else jp.asarray(t_weights, dtype)
    probs = jp.broadcast_to(probs.astype(dtype), (n_t, n_r))
    scale = (w / jp.sum(w)) / jp.sum(probs, axis=-1)  # (T,): each row's weight over its sum
    batch = max(1, min(n_t, ROW_BATCH // n_r))

    def row(args):
        t, p_row, s = args
        errors = jp.concatenate([jp.broadcast_to(t, (n_r, 3)), r_err], axis=-1)
        value, leaf, inside = acceptance.lookup(errors)
        return value.astype(dtype), leaf, jp.where(inside, s * p_row, 0.0)

    if not cut:

        def row_sum(args):
            value, _, mass = row(args)
            return jp.sum(mass * value)

        return jp.sum(jax.lax.map(row_sum, (t_err, probs, scale), batch_size=batch))
    n = acceptance.leaves

    def add_row(hist, args):
        _, leaf, mass = row(args)
        return hist + jax.ops.segment_sum(mass, leaf, num_segments=n), None

    hist, _ = jax.lax.scan(add_row, jp.zeros(n, dtype), (t_err, probs, scale))
    table = jp.concatenate(
        [v.reshape(-1).astype(dtype) for v in (acceptance.level0, *acceptance.values)]
    )
    return jp.sum(jp.where(hist > p_thres, hist * table, 0.0))
