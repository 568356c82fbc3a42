"""The acceptance map: a Zarr v3 group holding the simulated outcome of every cell of an error grid.

Layout (one group per task, object, gripper and grid):

- `outcome`: uint8 of `grid.shape`, `fill_value=0`, dimension names `tx .. rz`. Chunks span a few
  leading (translation) indices and keep the rotation axes whole; a shard holds every chunk of one
  `tx` chunk index, so a writer that owns a range of `tx` owns whole shard files.
- `done`: uint8 over the chunk grid of the three translation axes, one file per chunk. A chunk's flag is
  written only after the chunk's bytes are durably on disk, so a crash can leave a chunk computed but
  not flagged (it is recomputed), never flagged but half written.
- `success_rate` (optional): float16 like `outcome`, the fraction of K physics draws per cell that
  succeeded, when the sweep randomised the physics; `outcome` then holds the majority code.
- `tx .. rz`: the axis values, so that `xarray.open_zarr(path)` gives a labelled dataset.
- Group attributes: the grid, the Euler convention, the simulator's metadata (task, object, gripper,
  `T_ot`, sim), versions, the outcome-relevant config and its sha256 `config_hash`, `schema_version`,
  and after a sweep its `summary`.

Outcome codes: `taskpose_mjx.outcomes.Outcome` (0 not computed, 1 failure, 2 success, 3 unstable
success, 4 invalid).
"""

import contextlib
import dataclasses
import math
import os
import shutil
import sys
import uuid
import warnings
from collections.abc import Iterator, Mapping
from importlib import metadata as importlib_metadata
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np
import zarr
from zarr.core.buffer import Buffer
from zarr.storage import LocalStore

from taskpose_mjx.core.grid import AXIS_NAMES, ErrorGrid
from taskpose_mjx.core.store_config import config_diff, config_hash
from taskpose_mjx.outcomes import SIMULATED, Outcome

SCHEMA_VERSION = 1
EULER_CONVENTION = "scipy extrinsic xyz"


# Chunks grow along tz, then ty, until they hold at least this many cells, so that small rotation
# blocks do not turn into one file write per handful of cells.
MIN_CHUNK_CELLS = 1024
_LEADING = 3
_AXIS_UNITS = ("m", "m", "m", "rad", "rad", "rad")


class AcceptanceMapError(ValueError):
    """A store that cannot be created, resumed or read as asked."""


def chunk_shape(grid: ErrorGrid) -> tuple[int, ...]:
    """Chunk shape of `outcome`: the rotation axes whole, a few translation indices.

    Args:
      grid: the error grid.

    Returns:
      The six chunk lengths.
    """
    shape = grid.shape
    chunk = [1, 1, 1, *shape[_LEADING:]]
    for axis in (2, 1):
        cells = math.prod(chunk)
        if cells >= MIN_CHUNK_CELLS:
            break
        # Split the axis into equal parts of at least MIN_CHUNK_CELLS cells each.
        parts = max(1, shape[axis] * cells // MIN_CHUNK_CELLS)
        chunk[axis] = math.ceil(shape[axis] / parts)
    return tuple(chunk)


def shard_shape(grid: ErrorGrid) -> tuple[int, ...]:
    """Shard shape: one chunk along `tx`, all of `ty` and `tz` (rounded up to whole chunks)."""
    chunk = chunk_shape(grid)
    shard = [chunk[0]]
    for axis in (1, 2):
        shard.append(math.ceil(grid.shape[axis] / chunk[axis]) * chunk[axis])
    return (*shard, *grid.shape[_LEADING:])


def versions() -> dict:
    """Versions of the packages whose behaviour the outcomes depend on."""
    out = {"python": sys.version.split()[0]}
    for name in ("taskpose_mjx", "mujoco", "mujoco-mjx", "jax", "numpy", "zarr"):
        with contextlib.suppress(importlib_metadata.PackageNotFoundError):
            out[name] = importlib_metadata.version(name)
    return out


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _DurableLocalStore(LocalStore):
    """A `LocalStore` whose writes are atomic and durable: temp file, fsync, rename, fsync dir.

    zarr's own `LocalStore` already renames into place but never fsyncs, so after a power loss a
    chunk flagged done could still be lost; the done flags rely on this ordering.
    """

    def _put_durable(self, key: str, value: Buffer) -> None:
        self._check_writable()
        path = self.root / key
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex}.partial")
        try:
            with tmp.open("wb") as f:
                f.write(value.as_buffer_like())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        _fsync_dir(path.parent)

    def set_sync(self, key: str, value: Buffer) -> None:
        self._ensure_open_sync()
        self._put_durable(key, value)

    async def set(self, key: str, value: Buffer) -> None:
        if not self._is_open:
            await self._open()
        self._put_durable(key, value)


def _open_group(path: Path, *, writable: bool) -> zarr.Group:
    store = _DurableLocalStore(path) if writable else LocalStore(path, read_only=True)
    try:
        # The consolidated copy may lag behind attributes written since; read the source of truth.
        return zarr.open_group(store, mode="r+" if writable else "r", use_consolidated=False)
    except (FileNotFoundError, zarr.errors.GroupNotFoundError, ValueError) as e:
        raise AcceptanceMapError(f"{path} is not an acceptance map (no Zarr v3 group): {e}") from e


def _consolidate(path: Path) -> None:
    # Consolidated metadata lets xarray open the store without a fallback warning; zarr warns that
    # it is not yet part of the v3 spec, which is known and harmless here.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(_DurableLocalStore(path))


@dataclasses.dataclass
class AcceptanceMap:
    """An opened acceptance map.

    Attributes:
      path: the store directory.
      group: the Zarr group.
      grid: the error grid the map was simulated on.
    """

    path: Path
    group: zarr.Group
    grid: ErrorGrid

    @property
    def outcome(self) -> zarr.Array:
        """The outcome codes (lazy Zarr array of `grid.shape`, uint8)."""
        return self.group["outcome"]

    @property
    def done(self) -> zarr.Array:
        """Per-chunk completion flags over the translation chunk grid (uint8)."""
        return self.group["done"]

    @property
    def attrs(self) -> dict:
        """The group attributes, as a plain dict."""
        return dict(self.group.attrs)

    @property
    def chunks(self) -> tuple[int, ...]:
        """The chunk shape of `outcome`."""
        return tuple(self.outcome.chunks)

    def done_chunks(self) -> np.ndarray:
        """Bool array over the chunk grid: True where a chunk is written and flagged."""
        return self.done[...].astype(bool)

    @property
    def complete(self) -> float:
        """Fraction of the grid's cells that are computed (in flagged chunks)."""
        done = self.done_chunks()
        cells = sum(_slice_cells(self.chunk_slices(c)) for c in zip(*np.nonzero(done), strict=True))
        return cells / self.grid.size

    def chunk_slices(self, chunk_index: tuple[int, ...]) -> tuple[slice, ...]:
        """The `outcome` slices of one chunk, given its index on the translation chunk grid."""
        if len(chunk_index) != _LEADING or not all(
            0 <= i < n for i, n in zip(chunk_index, self.done.shape, strict=True)
        ):
            raise ValueError(f"chunk index {chunk_index} outside the chunk grid {self.done.shape}")
        out = []
        for axis, i in enumerate(chunk_index):
            n = self.chunks[axis]
            out.append(slice(i * n, min((i + 1) * n, self.grid.shape[axis])))
        return (*out, *(slice(0, k) for k in self.grid.shape[_LEADING:]))

    def acceptance(self, count_unstable: bool = True) -> jax.Array:
        """The indicator `1_acc` of the paper on the device: success (and unstable success).

        Args:
          count_unstable: whether an unstable success (code 3) counts as accepted.

        Returns:
          Bool array of `grid.shape`; cells not computed are not accepted.
        """
        codes = self.outcome[...]
        accepted = codes == Outcome.SUCCESS
        if count_unstable:
            accepted |= codes == Outcome.UNSTABLE
        return jp.asarray(accepted)

    def write_chunk(
        self,
        chunk_index: tuple[int, ...],
        codes: np.ndarray,
        success_rate: np.ndarray | None = None,
    ) -> None:
        """Writes one chunk's codes (and success rates), then flags it done.

        The flag comes last, which is what makes resume safe.

        Args:
          chunk_index: the chunk's index on the translation chunk grid.
          codes: uint8 codes of the chunk's shape, none of them 0.
          success_rate: rates in [0, 1] of the chunk's shape; required exactly when the map has a
            `success_rate` array.

        Raises:
          ValueError: on a wrong shape, a code outside 1..4, or a missing or unexpected rate.
        """
        slices = self.chunk_slices(chunk_index)
        expected = tuple(s.stop - s.start for s in slices)
        codes = np.asarray(codes)
        if codes.shape != expected:
            raise ValueError(
                f"chunk {chunk_index} needs codes of shape {expected}, got {codes.shape}"
            )
        if codes.size and not np.all(np.isin(codes, SIMULATED)):
            raise ValueError(f"chunk {chunk_index} has codes outside 1..4: {np.unique(codes)}")
        if (success_rate is None) == self.has_success_rate:
            raise ValueError(
                "success_rate is required exactly when the map has a success_rate array "
                f"(it {'has' if self.has_success_rate else 'has not'})"
            )
        if success_rate is not None:
            rate = np.asarray(success_rate)
            if rate.shape != expected or not np.all((rate >= 0) & (rate <= 1)):
                raise ValueError(f"chunk {chunk_index} needs rates in [0, 1] of shape {expected}")
            self.group["success_rate"][slices] = rate.astype(np.float16)
        self.outcome[slices] = codes.astype(np.uint8)
        self.done[tuple(chunk_index)] = 1

    @property
    def has_success_rate(self) -> bool:
        """Whether cells were simulated under several physics draws (a `success_rate` array)."""
        return "success_rate" in self.group

    @property
    def success_rate(self) -> zarr.Array | None:
        """Fraction of physics draws that succeeded (code 2 or 3) per cell, float16; None if absent.

        It is a graded acceptance: `success_probability` takes it (as float) in place of
        `acceptance()`.
        """
        return self.group["success_rate"] if self.has_success_rate else None

    def update_attrs(self, **values: object) -> None:
        """Sets group attributes (JSON-safe values) and refreshes the consolidated metadata."""
        self.group.attrs.update(values)
        _consolidate(self.path)

    def code_counts(self) -> dict[str, int]:
        """How many cells hold each outcome code, by name."""
        counts = np.bincount(self.outcome[...].reshape(-1), minlength=len(Outcome))
        return {code.key: int(counts[code]) for code in Outcome}


def _slice_cells(slices: tuple[slice, ...]) -> int:
    return math.prod(s.stop - s.start for s in slices)


def _check_schema(path: Path, attrs: Mapping) -> None:
    version = attrs.get("schema_version")
    if not isinstance(version, int):
        raise AcceptanceMapError(f"{path} has no integer schema_version; not an acceptance map")
    if version > SCHEMA_VERSION:
        raise AcceptanceMapError(
            f"{path} has schema_version {version}, newer than this taskpose_mjx supports "
            f"({SCHEMA_VERSION}); upgrade taskpose_mjx to read or resume it"
        )


def _check_writable(path: Path) -> None:
    # os.access also reports a read-only file system to root, who ignores permission bits.
    for p in (path, path / "outcome", path / "done", path / "zarr.json"):
        if p.exists() and not os.access(p, os.W_OK):
            raise AcceptanceMapError(f"{path} is read-only ({p} is not writable); cannot resume")


def _remove_partials(path: Path) -> None:
    # Temp files of writes a crash interrupted; their targets still hold the previous bytes.
    for p in path.rglob("*.partial"):
        p.unlink(missing_ok=True)


def _build(path: Path, grid: ErrorGrid, attrs: Mapping, success_rate: bool) -> None:
    group = zarr.open_group(_DurableLocalStore(path), mode="w-", zarr_format=3)
    chunks = chunk_shape(grid)
    layout = {"shape": grid.shape, "chunks": chunks, "shards": shard_shape(grid)}
    group.create_array(
        "outcome",
        **layout,
        dtype="uint8",
        fill_value=0,
        dimension_names=AXIS_NAMES,
        attributes={"codes": {str(int(code)): code.key for code in Outcome}},
    )
    if success_rate:
        group.create_array(
            "success_rate",
            **layout,
            dtype="float16",
            fill_value=0.0,
            dimension_names=AXIS_NAMES,
            attributes={"description": "fraction of physics draws with code 2 or 3"},
        )
    chunk_grid = tuple(math.ceil(k / c) for k, c in zip(grid.shape, chunks, strict=False))[
        :_LEADING
    ]
    group.create_array(
        "done",
        shape=chunk_grid,
        chunks=(1,) * _LEADING,
        dtype="uint8",
        fill_value=0,
        dimension_names=tuple(f"{n}_chunk" for n in AXIS_NAMES[:_LEADING]),
        attributes={"description": "1 once the outcome chunk with this index is durably written"},
    )
    for name, values, units in zip(AXIS_NAMES, grid.axes, _AXIS_UNITS, strict=True):
        coord = group.create_array(
            name, shape=values.shape, dtype="float64", dimension_names=(name,),
            attributes={"units": units},
        )  # fmt: skip
        coord[...] = values
    group.attrs.update(dict(attrs))


def create_or_resume(
    path: str | os.PathLike,
    grid: ErrorGrid,
    config: Mapping,
    metadata: Mapping,
    success_rate: bool = False,
) -> AcceptanceMap:
    """Creates a store, or opens an existing one for resuming when its config hash matches.

    Creation is atomic: the store is built in a sibling temp directory and renamed into place.

    Args:
      path: the store directory.
      grid: the error grid (part of the config that is hashed).
      config: the outcome-relevant, JSON-safe config; its hash identifies the store's contents.
      metadata: further JSON-safe attributes (task, object, gripper, `T_ot`, sim, ...).
      success_rate: whether a new store gets a `success_rate` array (several physics draws); part
        of what `config` must say, so a resumed store already has it or not.

    Returns:
      The writable map.

    Raises:
      AcceptanceMapError: when the path is a file or a directory that is not a store, the store is
        read-only, its schema is newer, or it was written with a different config hash.
    """
    path = Path(path)
    digest = config_hash(config)
    if check_resumable(path, config):
        _remove_partials(path)
        return _open(path, writable=True)
    attrs = {
        **dict(metadata),
        "schema_version": SCHEMA_VERSION,
        "euler_convention": EULER_CONVENTION,
        "grid": grid.to_attrs(),
        "config": dict(config),
        "config_hash": digest,
        "versions": versions(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.creating")
    try:
        _build(tmp, grid, attrs, success_rate)
        _consolidate(tmp)
        _fsync_dir(tmp)
        if path.is_dir():
            path.rmdir()  # empty, checked above; rename needs the name free
        os.rename(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _fsync_dir(path.parent)
    return _open(path, writable=True)


def check_resumable(path: str | os.PathLike, config: Mapping) -> bool:
    """Checks, without writing, that a sweep of `config` may create or resume the store at `path`.

    Args:
      path: the store directory.
      config: the outcome-relevant, JSON-safe config.

    Returns:
      True when a store exists there and may be resumed, False when it would be created.

    Raises:
      AcceptanceMapError: when the path is a file or a directory that is not a store, the store is
        read-only, its schema is newer, or it was written with a different config hash.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise AcceptanceMapError(f"store path {path} is a file, not a Zarr store directory")
    if not path.is_dir() or not any(path.iterdir()):
        return False
    if not (path / "zarr.json").exists():
        raise AcceptanceMapError(f"{path} exists and is not an acceptance map (no zarr.json)")
    _check_writable(path)
    attrs = open_acceptance(path).attrs
    old, digest = attrs.get("config_hash"), config_hash(config)
    if old != digest:
        diff = config_diff(attrs.get("config", {}), dict(config))
        raise AcceptanceMapError(
            f"{path} was written with config hash {old}, this run has {digest}; refusing to resume. "
            f"Differences (store -> run): {'; '.join(diff) or 'none recorded'}. "
            "Choose another store= path or delete the old store."
        )
    return True


def _open(path: Path, *, writable: bool) -> AcceptanceMap:
    if path.exists() and not path.is_dir():
        raise AcceptanceMapError(f"store path {path} is a file, not a Zarr store directory")
    if not path.exists():
        raise AcceptanceMapError(f"no acceptance map at {path}")
    group = _open_group(path, writable=writable)
    attrs = dict(group.attrs)
    _check_schema(path, attrs)
    for name in ("outcome", "done"):
        if name not in group:
            raise AcceptanceMapError(f"{path} lacks the {name!r} array; not an acceptance map")
    grid = ErrorGrid.from_attrs(attrs["grid"])
    if tuple(group["outcome"].shape) != grid.shape:
        # E.g. a map written when an ry limit of pi still made a periodic ry axis.
        raise AcceptanceMapError(
            f"{path} holds outcomes of shape {tuple(group['outcome'].shape)}, but its grid "
            f"{attrs['grid'].get('r_limits')!r} now has shape {grid.shape}; regenerate the map"
        )
    return AcceptanceMap(path=path, group=group, grid=grid)


def open_acceptance(path: str | os.PathLike) -> AcceptanceMap:
    """Opens an acceptance map for reading.

    Args:
      path: the store directory.

    Returns:
      The map; `.outcome` reads lazily from disk.

    Raises:
      AcceptanceMapError: when the path does not hold an acceptance map or its schema is newer.
    """
    return _open(Path(path), writable=False)


def iter_chunks(amap: AcceptanceMap) -> Iterator[tuple[int, ...]]:
    """Chunk indices of the translation chunk grid in C order (the order a sweep writes them)."""
    yield from np.ndindex(*amap.done.shape)
