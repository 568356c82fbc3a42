"""The refinement sweep: a coarse acceptance map, then only its uncertain cells, level by level.

Level 0 is an ordinary sweep of the coarse grid (`sweep.run_sweep`) into the store's root. Then,
for each level `l = 1 .. L` (`multiscale.RefineSpec`), the cells of level `l - 1` whose outcome is
uncertain are subdivided into blocks of children (`multiscale.py` says how children relate to their
parent) and only those are simulated. A cell is uncertain when

- a face neighbour on the same level's lattice (wrapping on periodic axes) has another code, the
  neighbour's code being that of the finest stored cell covering it, failure and invalid counting
  as one (neither is accepted, and where they meet, the tool starting inside the support or not,
  geometry decides, not the grasp); or
- its success rate lies strictly between 0 and 1 (several errors inside the cell, or several
  physics draws, disagree); or
- with draws, a face neighbour (as above) has a successful draw and it has none, or the other way
  round. The majority code of a cell where a minority of draws succeed is a failure, so the code
  rule alone would not look beside it, where a centre's success would have (with one draw this
  adds nothing to the code rule).

Sub-cell outcomes (`SubcellDraws`): with `samples_per_cell = K > 1`, each cell of every level is
simulated at K errors drawn inside it, stratified (a Latin hypercube over the cell's non-single
axes: each axis's K strata hold one draw each) and seeded by `(seed, level, cell key)` alone, so the
draws do not depend on batching, chunking or resuming. The cell gets the majority code and the
success rate of its K (x physics draws) outcomes. With K = 1 the cell's centre is simulated.

Durability: the block index of a level (`parent`) is written once, atomically, before any of its
blocks; blocks are simulated in chunks, and a chunk's done flag is written after its codes, as in
the level-0 store. Since every choice (blocks, draws) is a function of what is stored, a run
killed at any point and resumed writes the same bytes as an uninterrupted one.
"""

import dataclasses
import functools
import math
import os
import shutil
import time
import uuid
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
import zarr
from tqdm import tqdm

from taskpose_mjx.core import acceptance_map, multiscale, store_config
from taskpose_mjx.core.grid import AXIS_NAMES, RY_LIMIT, ErrorGrid
from taskpose_mjx.core.multiscale import Lattice, RefineSpec
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim import sweep
from taskpose_mjx.sim.boundary import Simulator, pad

# Cells per chunk of blocks at a refined level; a function of the block shape only, so that a
# resumed run with another batch size writes the same chunks.
CHUNK_CELLS = 1024
# Cells examined at a time when looking for uncertain cells: bounds the memory of a level of
# 53 M cells (the default 6-D grid's level 2) to a few hundred MB.
UNCERTAIN_BATCH = 1 << 21
_RY = 4
# The classes whose meeting makes a cell uncertain, by code: invalid is failure's class.
_REFINED_CLASS = np.arange(len(Outcome), dtype=np.uint8)
_REFINED_CLASS[Outcome.INVALID] = Outcome.FAILURE


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """The refinement sweep (`refine.*` on the command line).

    Attributes:
      enabled: whether to refine (`refine=true`); `samples_per_cell` applies to a plain sweep too.
      levels: refined levels above the coarse grid.
      factor: children per subdivided axis and level.
      t_target: translation step (m) at which an axis stops being subdivided (0: `levels` only).
      r_target: rotation step (rad) at which an axis stops being subdivided (0: `levels` only).
      samples_per_cell: errors simulated inside each cell (1: its centre).
      seed: seed of the sub-cell draws.
      axes: the axes that may be subdivided (by name); the others keep their level-0 step.
    """

    enabled: bool = False
    levels: int = 2
    factor: int = 2
    t_target: float = 0.0
    r_target: float = 0.0
    samples_per_cell: int = 1
    seed: int = 0
    axes: tuple[str, ...] = AXIS_NAMES

    def __post_init__(self):
        object.__setattr__(self, "axes", tuple(self.axes))
        self.spec  # noqa: B018  (validates levels, factor, targets and axes)
        if not (isinstance(self.samples_per_cell, int) and self.samples_per_cell >= 1):
            raise ValueError(
                f"refine.samples_per_cell must be a positive integer, got {self.samples_per_cell!r}"
            )
        if not isinstance(self.seed, int):
            raise ValueError(f"refine.seed must be an integer, got {self.seed!r}")

    @property
    def spec(self) -> RefineSpec:
        """The lattices' part of the config."""
        return RefineSpec(self.levels, self.factor, self.t_target, self.r_target, self.axes)

    def subcell(self, lattice: Lattice, level: int) -> "SubcellDraws | None":
        """The sub-cell draws of one level, or None with one sample (the centre) per cell."""
        if self.samples_per_cell == 1:
            return None
        return SubcellDraws(lattice, level, self.samples_per_cell, self.seed)


def default_config() -> RefineConfig:
    """Refinement off; `dataclasses.replace(default_config(), enabled=True)` refines two levels."""
    return RefineConfig()


@functools.partial(jax.jit, static_argnames=("k", "d"))
def _strata(seed, level, keys, k, d):
    # Per cell, an independent stream from (seed, level, key): a Latin hypercube of k points in d
    # dimensions, as offsets in [-1/2, 1/2) of the cell's step.
    base = jax.random.fold_in(jax.random.key(seed), level)

    def one(key):
        a, b = jax.random.split(jax.random.fold_in(base, key))
        strata = jp.argsort(jax.random.uniform(a, (k, d)), axis=0)
        return (strata + jax.random.uniform(b, (k, d))) / k - 0.5

    return jax.vmap(one)(keys)


@dataclasses.dataclass(frozen=True)
class SubcellDraws:
    """K stratified, seeded errors inside each cell of one level's lattice.

    Attributes:
      lattice: the level's lattice.
      level: the level (part of the seed).
      n: errors per cell.
      seed: the seed.
    """

    lattice: Lattice
    level: int
    n: int
    seed: int

    def config(self) -> dict:
        """What the draws depend on besides the lattice (part of the store's hash)."""
        return {"samples_per_cell": self.n, "seed": self.seed, "design": "latin hypercube"}

    def errors(self, flat: np.ndarray) -> np.ndarray:
        """(n, cells, 6) errors of level-0 cells given by flat indices (`sweep.CellDraws`)."""
        index = np.stack(np.unravel_index(np.asarray(flat), self.lattice.shape), axis=-1)
        return self.at(np.asarray(flat), index)

    def at(self, keys: np.ndarray, index: np.ndarray) -> np.ndarray:
        """(n, cells, 6) errors of cells given by their keys and per-axis indices (cells, 6)."""
        axes = [a for a in range(6) if self.lattice.shape[a] > 1]
        cells = len(keys)
        size = max(CHUNK_CELLS, -(-cells // CHUNK_CELLS) * CHUNK_CELLS)  # few compiled sizes
        padded = np.zeros(size, np.uint32)
        padded[:cells] = keys
        offsets = np.asarray(_strata(self.seed, self.level, padded, self.n, len(axes)))[:cells]
        out = np.broadcast_to(self.lattice.centres(index), (self.n, cells, 6)).copy()
        steps = np.asarray(self.lattice.steps)[axes]
        out[..., axes] += np.moveaxis(offsets, 1, 0) * steps
        # No error has |ry| > pi/2 (the canonical Euler branch): draws of an edge cell stay inside.
        out[..., _RY] = np.clip(out[..., _RY], -RY_LIMIT, RY_LIMIT)
        return out


@dataclasses.dataclass(frozen=True)
class LevelSummary:
    """What one level holds.

    Attributes:
      level: the level.
      blocks: refined blocks (level 0: the grid as one block).
      cells: cells at the level.
      simulated: cells simulated (unreachable ry cells are not), each `samples x draws` times.
      simulations: single rollouts behind the level's cells.
      computed_now: cells this run simulated.
      uncertain: cells of this level found uncertain (the next level's blocks).
      complete: fraction of the level's cells computed.
    """

    level: int
    blocks: int
    cells: int
    simulated: int
    simulations: int
    computed_now: int
    uncertain: int
    complete: float


@dataclasses.dataclass(frozen=True)
class RefineSummary:
    """What a refinement sweep did; stored as the `refine` group's `summary` attribute.

    Attributes:
      levels: per level, its summary.
      simulations: rollouts behind the whole map.
      uniform_simulations: rollouts a uniform grid at the finest level's step would need.
      wall_s: wall time of this run.
    """

    levels: list[LevelSummary]
    simulations: int
    uniform_simulations: int
    wall_s: float

    def line(self) -> str:
        """The one-line summary printed at the end of a refinement sweep."""
        per_level = ", ".join(
            f"level {s.level}: {s.cells} cells"
            + ("" if s.complete == 1.0 else f" ({100 * s.complete:.0f} % computed)")
            for s in self.levels
        )
        return (
            f"{per_level}; {self.simulations} simulations against {self.uniform_simulations} "
            f"for the uniform finest grid ({self.uniform_simulations / max(self.simulations, 1):.1f}"
            f"x); wall {self.wall_s:.1f} s"
        )


def refine_config_hash(root_hash: str, refine: RefineConfig) -> str:
    """The hash of a refinement: the level-0 map's hash and the refinement's settings."""
    return store_config.config_hash({"root": root_hash, "refine": _settings(refine)})


def _refine_attrs(grid: ErrorGrid, root_hash: str, refine: RefineConfig) -> dict:
    lattices = multiscale.level_lattices(grid, refine.spec)
    return {
        "refine": _settings(refine),
        "factors": [list(f) for f in multiscale.level_factors(grid, refine.spec)],
        "lattices": [lat.to_attrs() for lat in lattices],
        "root_config_hash": root_hash,
        "config_hash": refine_config_hash(root_hash, refine),
    }


def check_refinable(path: str | os.PathLike, root_config: dict, refine: RefineConfig) -> None:
    """Refuses, without writing, a store refined with other settings (before any simulation).

    Args:
      path: the store directory.
      root_config: the level-0 map's outcome-relevant config (`sweep.outcome_config`).
      refine: the refinement this run asks for.

    Raises:
      acceptance_map.AcceptanceMapError: when the store holds a refinement of another hash.
    """
    group = Path(path) / multiscale.REFINE_GROUP
    if not group.is_dir():
        return
    stored = dict(multiscale.open_multiscale(path).attrs)
    digest = refine_config_hash(store_config.config_hash(root_config), refine)
    if stored.get("config_hash") != digest:
        diff = store_config.config_diff(stored.get("refine", {}), _settings(refine))
        raise acceptance_map.AcceptanceMapError(
            f"{path} was refined with config hash {stored.get('config_hash')}, this run has "
            f"{digest}; refusing to resume. Differences (store -> run): "
            f"{'; '.join(diff) or 'the level-0 map'}. Choose another store= path or delete the "
            "old store."
        )


def _settings(refine: RefineConfig) -> dict:
    settings = dataclasses.asdict(refine)
    del settings["enabled"]
    if tuple(settings["axes"]) == AXIS_NAMES:
        del settings["axes"]  # every axis: hashed as before the option existed
    if refine.samples_per_cell > 1:
        # Sub-cell draws' maps are refined by the neighbours' successful draws too (since this
        # key): a store refined before is refused rather than continued by another rule.
        settings["neighbour_draws"] = True
    return settings


def _atomic_group(parent: Path, name: str, build) -> None:
    # Built in a sibling temp directory and renamed into place: a crash leaves it whole or absent.
    tmp = parent / f".{name}.{uuid.uuid4().hex}.creating"
    try:
        group = zarr.open_group(acceptance_map._DurableLocalStore(tmp), mode="w-", zarr_format=3)
        build(group)
        acceptance_map._fsync_dir(tmp)
        os.rename(tmp, parent / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    acceptance_map._fsync_dir(parent)


def _open_refine(path: Path, grid: ErrorGrid, root_hash: str, refine: RefineConfig) -> zarr.Group:
    attrs = _refine_attrs(grid, root_hash, refine)
    if not (path / multiscale.REFINE_GROUP).exists():
        for stale in path.glob(f".{multiscale.REFINE_GROUP}.*.creating"):
            shutil.rmtree(stale, ignore_errors=True)
        _atomic_group(path, multiscale.REFINE_GROUP, lambda g: g.attrs.update(attrs))
    root = acceptance_map._open_group(path, writable=True)
    group = root[multiscale.REFINE_GROUP]
    old = group.attrs.get("config_hash")
    if old != attrs["config_hash"]:
        diff = store_config.config_diff(dict(group.attrs).get("refine", {}), _settings(refine))
        raise acceptance_map.AcceptanceMapError(
            f"{path} was refined with config hash {old}, this run has {attrs['config_hash']}; "
            f"refusing to resume. Differences (store -> run): {'; '.join(diff) or 'the level-0 map'}"
            ". Choose another store= path or delete the old store."
        )
    return group


def uncertain_cells(
    amap: multiscale.MultiscaleMap, level: int, factors: Sequence[int] | None = None
) -> np.ndarray:
    """Keys of the cells of `level` whose outcome is uncertain (sorted).

    A cell is uncertain when its success rate is strictly between 0 and 1, or a face neighbour
    on its level's lattice (wrapping on periodic axes, none beyond a non-periodic edge) along an
    axis the next level subdivides has another code; the neighbour's code is that of the finest
    stored cell covering its centre. A disagreement along an axis that is not subdivided is not
    one that children could resolve. Failure and invalid count as one code: refining where they
    meet changes no acceptance (on the default 6-D grid it was 46 % of level 1's blocks). With
    success rates (draws), a neighbour also disagrees when exactly one of the two has a
    successful draw: on the default 6-D grid with 4 draws, level 1's blocks then hold 99 % of a
    random sample's accepted fine cells instead of 73 % (BENCHMARKS.md).

    Args:
      amap: the map, complete up to `level`.
      level: the level whose cells are examined.
      factors: the next level's children per axis; None counts every axis with several values.

    Returns:
      int64 keys of the level's cells.
    """
    lattice = amap.lattices[level]
    codes = _REFINED_CLASS[amap.codes(level)]
    rates = amap.rates(level)
    tables = amap.child_tables()
    # Per level, whether each cell has a successful draw (rates: success or unstable), the
    # neighbours' side of the draws' rule; this level's from the rates already read.
    some = None
    if rates is not None:
        some = [(rates if m == level else amap.rates(m)) > 0 for m in range(amap.depth + 1)]
    found = []
    for start in range(0, len(codes), UNCERTAIN_BATCH):
        keys = np.arange(start, min(start + UNCERTAIN_BATCH, len(codes)), dtype=np.int64)
        index = amap.cell_index(level, keys)
        mine = codes[keys]
        uncertain = np.zeros(len(keys), bool)
        if rates is not None:
            uncertain |= (rates[keys] > 0) & (rates[keys] < 1)
            mine_some = some[level][keys]
        for axis in range(6):
            k = lattice.shape[axis]
            if k == 1 or (factors is not None and factors[axis] == 1):
                continue
            for step in (-1, 1):
                other = index.copy()
                other[:, axis] += step
                if lattice.periodic[axis]:
                    other[:, axis] %= k
                    valid = np.ones(len(other), bool)
                else:
                    valid = (other[:, axis] >= 0) & (other[:, axis] < k)
                    other[:, axis] = np.clip(other[:, axis], 0, k - 1)
                at, key = multiscale.descend(
                    amap.grid.shape, amap.factors, tables, other, level, np
                )
                other_codes = _REFINED_CLASS[amap.code_at(at, key)]
                uncertain |= valid & (other_codes != mine)
                if some is not None:
                    other_some = amap.take(some.__getitem__, at, key, bool)
                    uncertain |= valid & (other_some != mine_some)
        found.append(keys[uncertain])
    return np.concatenate(found) if found else np.zeros(0, np.int64)


def _write_level(path: Path, level: int, parents: np.ndarray, block, rate: bool) -> None:
    size = math.prod(block)
    per_chunk = max(1, CHUNK_CELLS // size)
    n = len(parents)
    chunks = -(-n // per_chunk)

    def build(g: zarr.Group) -> None:
        p = g.create_array("parent", shape=(n,), chunks=(max(n, 1),), dtype="int64", fill_value=-1)
        if n:
            p[...] = parents
        layout = {"shape": (n, size), "chunks": (per_chunk, size)}
        g.create_array("outcome", **layout, dtype="uint8", fill_value=0)
        if rate:
            g.create_array("success_rate", **layout, dtype="float16", fill_value=0.0)
        g.create_array("done", shape=(max(chunks, 1),), chunks=(1,), dtype="uint8", fill_value=0)
        g.attrs.update({"level": level, "block_shape": list(block), "chunks": chunks})

    name = multiscale.level_name(level)
    refine_dir = path / multiscale.REFINE_GROUP
    for stale in refine_dir.glob(f".{name}.*.creating"):
        shutil.rmtree(stale, ignore_errors=True)
    _atomic_group(refine_dir, name, build)


def run_refine(
    store: str | os.PathLike,
    grid: ErrorGrid,
    simulator: Simulator | Sequence[Simulator],
    refine: RefineConfig,
    *,
    randomize: sweep.RandomizeConfig | None = None,
    progress: bool = True,
    stop_after_s: float | None = None,
) -> RefineSummary:
    """The coarse map, then each level's uncertain cells, into one multiscale store.

    Args:
      store: the store directory; created, or resumed when its config hashes match.
      grid: the coarse (level-0) grid.
      simulator: the batch simulator, or one per physics draw (nominal first); not closed here.
      refine: levels, factor, target steps and sub-cell samples.
      randomize: the physics draws the simulators were built from (robustness mode).
      progress: whether to show a bar per level (its cells done, the cells left at it).
      stop_after_s: stop starting chunks of refined levels after this many seconds (the map is
        then resumable; the summary's `complete` says how far each level got).

    Returns:
      The summary, also stored as the `refine` group's `summary` attribute.

    Raises:
      acceptance_map.AcceptanceMapError: when the store cannot be created or resumed (another
        config hash at level 0 or for the refinement).
      ValueError: as `sweep.run_sweep`.
    """
    start = time.perf_counter()
    path = Path(store)
    sims = list(simulator) if isinstance(simulator, Sequence) else [simulator]
    lattices = multiscale.level_lattices(grid, refine.spec)
    factors = multiscale.level_factors(grid, refine.spec)
    level0 = sweep.run_sweep(
        path,
        grid,
        sims if len(sims) > 1 else sims[0],
        randomize=randomize,
        cell_draws=refine.subcell(lattices[0], 0),
        progress=progress,
        desc="level 0",
    )
    root_hash = acceptance_map.open_acceptance(path).attrs["config_hash"]
    _open_refine(path, grid, root_hash, refine)
    draws = len(sims) * refine.samples_per_cell
    computed = [level0.computed] + [0] * (len(lattices) - 1)
    deadline = None if stop_after_s is None else start + stop_after_s
    for level in range(1, len(lattices)):
        amap = multiscale.open_multiscale(path)
        if level > 1 and not amap.done_flags(level - 1).all():
            break  # stopped by the deadline: the next level's blocks are not known yet
        if amap.depth < level:  # the level's blocks are not chosen yet
            parents = uncertain_cells(amap, level - 1, factors[level - 1])
            _write_level(path, level, parents, factors[level - 1], draws > 1)
            amap = multiscale.open_multiscale(path)
        computed[level] = _simulate_level(
            amap, level, sims, refine.subcell(lattices[level], level), draws, progress, deadline
        )
    amap = multiscale.open_multiscale(path)
    summary = _summary(amap, computed, draws, time.perf_counter() - start, lattices[-1])
    if any(computed):
        group = acceptance_map._open_group(path, writable=True)
        group[multiscale.REFINE_GROUP].attrs.update(summary=dataclasses.asdict(summary))
        acceptance_map._consolidate(path)
    return summary


def _summary(amap, computed, draws, wall, finest: Lattice) -> RefineSummary:
    levels = []
    for level in range(amap.depth + 1):
        # Counts from the done flags: a partly computed level 2 of the 6-D grid has 53 M cells.
        counts = amap.level_counts(level)
        if level < amap.depth:
            uncertain = amap.blocks(level + 1)
        elif counts.computed == counts.cells:
            uncertain = len(uncertain_cells(amap, level))
        else:
            uncertain = 0
        levels.append(
            LevelSummary(
                level=level,
                blocks=1 if level == 0 else amap.blocks(level),
                cells=counts.cells,
                simulated=counts.reachable,
                simulations=counts.reachable_computed * draws,
                computed_now=computed[level] if level < len(computed) else 0,
                uncertain=int(uncertain),
                complete=counts.computed / counts.cells if counts.cells else 1.0,
            )
        )
    uniform = _reachable_cells(finest) * draws
    return RefineSummary(levels, sum(s.simulations for s in levels), uniform, wall)


def _reachable_cells(lattice: Lattice) -> int:
    # Only ry decides reachability: its reachable values times the cells of the other axes.
    reachable = int(multiscale.reachable_ry(lattice).sum())
    return reachable * (lattice.size // lattice.shape[_RY])


def _simulate_level(amap, level, sims, subcell, draws, progress, deadline=None) -> int:
    """Simulates the chunks of blocks of `level` that are not flagged done; returns cells done."""
    name = f"{multiscale.REFINE_GROUP}/{multiscale.level_name(level)}"
    group_arrays = acceptance_map._open_group(amap.path, writable=True)[name]
    done = amap.done_flags(level)
    n_blocks = amap.blocks(level)
    size = math.prod(amap.factors[level - 1])
    per_chunk = group_arrays["outcome"].chunks[0]
    lattice = amap.lattices[level]
    parents = amap.parents(level)  # a cell's parent: parents[key // size]
    parent_codes = amap.codes(level - 1)
    parent_rates = amap.rates(level - 1)
    todo = [c for c in range(len(done)) if not done[c]]
    cells_left = sum(min(per_chunk, n_blocks - c * per_chunk) * size for c in todo)
    batch_size = int(sims[0].batch_size)
    bar = tqdm(
        total=n_blocks * size,
        initial=n_blocks * size - cells_left,
        unit="cell",
        disable=not progress,
        dynamic_ncols=True,
        desc=f"level {level}",
    )
    computed = 0

    def bounds(chunk: int) -> tuple[int, int]:
        return chunk * per_chunk * size, min((chunk + 1) * per_chunk, n_blocks) * size

    def dispatch(group: list[int]):
        # Several chunks per device call when a batch holds more cells than a chunk (a GPU).
        keys = np.concatenate([np.arange(*bounds(c)) for c in group])
        index = amap.cell_index(level, keys)
        skip = multiscale.unreachable(lattice, index)
        run = keys[~skip]
        if subcell is None:
            inside = [lattice.centres(index[~skip])]
        else:
            inside = list(subcell.at(run, index[~skip]))
        thunks = []
        for errors in inside:
            padded = pad(errors, batch_size) if len(run) else np.zeros((0, 6))
            for i in range(0, len(padded), batch_size):
                thunks.append([s.dispatch(padded[i : i + batch_size]) for s in sims])
        return group, keys, skip, thunks

    def collect(group, keys, skip, thunks):
        nonlocal computed
        n_run = int((~skip).sum())
        codes = np.zeros((draws, n_run), np.uint8)
        if thunks:
            batches = -(-n_run // batch_size)
            for d in range(draws // len(sims)):
                for s in range(len(sims)):
                    row = d * len(sims) + s
                    got = [np.asarray(thunks[d * batches + b][s]()) for b in range(batches)]
                    codes[row] = np.concatenate(got)[:n_run]
        outcome = np.zeros(len(keys), np.uint8)
        rate = np.zeros(len(keys))
        outcome[~skip] = codes[0] if draws == 1 else sweep.majority_code(codes)
        rate[~skip] = np.isin(codes, SUCCEEDED).mean(0) if n_run else 0.0
        # Unreachable children (ry beyond pi/2) take their parent's outcome.
        parent = parents[keys[skip] // size]
        outcome[skip] = parent_codes[parent]
        if parent_rates is not None:
            rate[skip] = parent_rates[parent]
        offset = 0
        for chunk in group:  # each chunk's codes, then its flag
            lo, hi = bounds(chunk)
            part = slice(offset, offset + hi - lo)
            rows = slice(lo // size, hi // size)
            group_arrays["outcome"][rows] = outcome[part].reshape(-1, size)
            if "success_rate" in group_arrays:
                group_arrays["success_rate"][rows] = rate[part].reshape(-1, size).astype(np.float16)
            group_arrays["done"][chunk] = 1
            offset += hi - lo
            computed += hi - lo
            bar.set_postfix_str(f"left {n_blocks * size - bar.n - (hi - lo)}", refresh=False)
            bar.update(hi - lo)  # redraws the bar with the cells left at this level

    per_call = max(1, batch_size // (per_chunk * size))
    groups = [todo[i : i + per_call] for i in range(0, len(todo), per_call)]
    in_flight = []
    try:
        for group in groups:
            if deadline is not None and time.perf_counter() > deadline:
                break
            in_flight.append(dispatch(group))
            if len(in_flight) > 1:
                collect(*in_flight.pop(0))
        while in_flight:
            collect(*in_flight.pop(0))
    finally:
        bar.close()
    return computed
