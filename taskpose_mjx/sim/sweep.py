"""The sweep runner: every cell of an error grid through a simulator, streamed into an acceptance map.

Cells are enumerated chunk by chunk in the store's chunk order and sent to the simulator in batches of
exactly `simulator.batch_size` errors (the last one padded, so a jitted rollout never recompiles). One
batch is always in flight while the host prepares the next and writes the chunks the previous batch
completed; a chunk is written, then flagged done, as soon as its last cell is known. Resuming skips
flagged chunks. The simulator's `dispatch` is the batch boundary (`boundary.py`): where
`jit(vmap(rollout))` (MJX) or the process pool (native) runs.

Robustness mode: given K simulators (the nominal physics and K - 1 seeded draws of friction, mass and
finger force, `physics_draws`), every batch goes to all K; the map's `outcome` gets the majority code
and `success_rate` the fraction of draws that succeeded.
"""

import collections
import dataclasses
import math
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from taskpose_mjx.core import acceptance_map
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim.boundary import Simulator, pad

# Settings (of `sim`) that change how fast a sweep runs, never which outcome a cell gets; a store
# may be resumed with different values of these.
EXECUTION_KEYS = frozenset({"batch_size", "workers"})


@dataclasses.dataclass(frozen=True)
class SweepSummary:
    """What a sweep did; stored as the map's `summary` attribute.

    Attributes:
      cells: cells in the grid.
      computed: cells simulated by this run (a resumed run skips finished chunks).
      success, unstable, failure, invalid, not_computed: cells of the whole map with each code.
      wall_s: wall time of this run, compilation included.
      cells_per_s: `computed / wall_s`.
      env_steps_per_s: physics steps per second (`computed * steps_per_cell / wall_s`, summed over
        the physics draws in robustness mode).
    """

    cells: int
    computed: int
    success: int
    unstable: int
    failure: int
    invalid: int
    not_computed: int
    wall_s: float
    cells_per_s: float
    env_steps_per_s: float

    def line(self) -> str:
        """The one-line summary printed at the end of a sweep."""
        return (
            f"cells {self.cells} (computed now {self.computed}): success {self.success}, "
            f"unstable {self.unstable}, failure {self.failure}, invalid {self.invalid}, "
            f"not computed {self.not_computed}; wall {self.wall_s:.1f} s, "
            f"{self.cells_per_s:.1f} cells/s, {self.env_steps_per_s:.3g} env-steps/s"
        )


@dataclasses.dataclass(frozen=True)
class RandomizeConfig:
    """Physics draws per cell (`sim.randomize` on the command line).

    Attributes:
      n: number of physics draws K per cell; 0 or 1 simulates the nominal physics only. Draw 0 is
        always the nominal physics, draws 1..K-1 are random.
      seed: seed of the draws.
      spread: each parameter of `fields` is scaled by a factor drawn uniformly in
        `[1 - spread, 1 + spread]`.
      fields: dotted paths of the numeric config fields to randomise.
    """

    n: int = 0
    seed: int = 0
    spread: float = 0.2
    fields: tuple[str, ...] = ("object.friction", "object.mass", "gripper.grip_force")

    def __post_init__(self):
        object.__setattr__(self, "fields", tuple(self.fields))
        if not (isinstance(self.n, int) and self.n >= 0):
            raise ValueError(f"randomize.n must be a non-negative integer, got {self.n!r}")
        if not 0.0 <= self.spread < 1.0:
            raise ValueError(f"randomize.spread must lie in [0, 1), got {self.spread!r}")

    @property
    def active(self) -> bool:
        """Whether cells are simulated under several draws."""
        return self.n > 1


def _scale_path(cfg: Any, path: str, factor: float) -> tuple[Any, float]:
    """`cfg` with the numeric field at the dotted `path` multiplied by `factor`, and its new value."""
    head, _, rest = path.partition(".")
    if not (dataclasses.is_dataclass(cfg) and head in {f.name for f in dataclasses.fields(cfg)}):
        raise ValueError(f"randomize.fields: {path!r} is not a field of {type(cfg).__name__}")
    if rest:
        inner, value = _scale_path(getattr(cfg, head), rest, factor)
        return dataclasses.replace(cfg, **{head: inner}), value
    current = getattr(cfg, head)
    if isinstance(current, bool) or not isinstance(current, int | float):
        raise ValueError(f"randomize.fields: {head!r} of {type(cfg).__name__} is not a number")
    value = float(current * factor)
    return dataclasses.replace(cfg, **{head: value}), value


def physics_draws(task_config: Any, randomize: RandomizeConfig) -> tuple[list[Any], list[dict]]:
    """The K task configs of a robustness sweep: the nominal one, then K - 1 seeded draws.

    Args:
      task_config: the nominal frozen task config.
      randomize: how many draws of which fields.

    Returns:
      `(configs, values)`: the K configs and, per draw, the JSON-safe values of the fields (one
      config and no values when the draws are not active).

    Raises:
      ValueError: when a field path does not name a numeric field of the config.
    """
    if not randomize.active:  # the nominal physics only: no field need exist
        return [task_config], [{}]
    nominal = {f: _scale_path(task_config, f, 1.0)[1] for f in randomize.fields}
    rng = np.random.default_rng(randomize.seed)
    configs, values = [task_config], [nominal]
    for _ in range(max(randomize.n, 1) - 1):
        cfg, drawn = task_config, {}
        for field in randomize.fields:
            factor = rng.uniform(1 - randomize.spread, 1 + randomize.spread)
            cfg, drawn[field] = _scale_path(cfg, field, factor)
        configs.append(cfg)
        values.append(drawn)
    return configs, values


def majority_code(codes: np.ndarray) -> np.ndarray:
    """The most frequent code along axis 0 of `(K, n)` codes; a tie goes to the lower code."""
    counts = np.stack([(codes == c).sum(0) for c in Outcome])
    return counts.argmax(0).astype(np.uint8)  # argmax returns the first, i.e. lowest, maximum


def _strip_execution(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _strip_execution(v) for k, v in value.items() if k not in EXECUTION_KEYS}
    if isinstance(value, list | tuple):
        return [_strip_execution(v) for v in value]
    return value


def outcome_config(
    grid: ErrorGrid, task_config: Any, randomize: RandomizeConfig | None = None
) -> dict:
    """The config a store's hash covers: the grid and the task config without execution settings.

    Args:
      grid: the error grid.
      task_config: the task's frozen config dataclass (or an equivalent JSON-safe mapping).
      randomize: the physics draws, when they are active.

    Returns:
      A JSON-safe dict `{"grid": ..., "task": ...}` (plus `"randomize"` when active).
    """
    task = (
        dataclasses.asdict(task_config)
        if dataclasses.is_dataclass(task_config)
        else dict(task_config)
    )
    out = {"grid": grid.to_attrs(), "task": _strip_execution(task)}
    if randomize is not None and randomize.active:
        out["randomize"] = dataclasses.asdict(randomize)
    return out


@dataclasses.dataclass
class _Batch:
    flat: np.ndarray  # flat cell indices, at most batch_size of them
    segments: list[tuple[tuple[int, ...], int, int]]  # (chunk index, offset in chunk, count)


def _chunk_cells(amap: acceptance_map.AcceptanceMap, chunk: tuple[int, ...]) -> np.ndarray:
    slices = amap.chunk_slices(chunk)
    index = np.indices(tuple(s.stop - s.start for s in slices)).reshape(len(slices), -1)
    index += np.array([s.start for s in slices])[:, None]
    return np.ravel_multi_index(tuple(index), amap.grid.shape)


def _batches(
    amap: acceptance_map.AcceptanceMap, chunks: list[tuple[int, ...]], batch_size: int
) -> Iterator[_Batch]:
    flat: list[np.ndarray] = []
    segments: list[tuple[tuple[int, ...], int, int]] = []
    filled = 0
    for chunk in chunks:
        cells = _chunk_cells(amap, chunk)
        offset = 0
        while offset < len(cells):
            take = min(batch_size - filled, len(cells) - offset)
            flat.append(cells[offset : offset + take])
            segments.append((chunk, offset, take))
            offset += take
            filled += take
            if filled == batch_size:
                yield _Batch(np.concatenate(flat), segments)
                flat, segments, filled = [], [], 0
    if filled:
        yield _Batch(np.concatenate(flat), segments)


def run_sweep(
    store: str | os.PathLike,
    grid: ErrorGrid,
    simulator: Simulator | Sequence[Simulator],
    *,
    randomize: RandomizeConfig | None = None,
    progress: bool = True,
) -> SweepSummary:
    """Simulates every cell of `grid` not yet in the store and writes the outcome codes.

    Args:
      store: the store directory; created, or resumed when its config hash matches.
      grid: the error grid.
      simulator: the batch simulator (`make_simulator(cfg)` of a task), or one per physics draw of
        `physics_draws` (nominal first) in robustness mode; not closed here. The store's hash
        covers the (first) simulator's `config` without execution settings.
      randomize: the physics draws the simulators were built from (robustness mode).
      progress: whether to show a tqdm bar (cells done, cells/s, env-steps/s) on stderr.

    Returns:
      The summary, also stored as the map's `summary` attribute when this run simulated cells.

    Raises:
      acceptance_map.AcceptanceMapError: when the store cannot be created or resumed.
      ValueError: when the simulators disagree on the batch size, do not match `randomize.n`, or
        return codes of a wrong shape or outside 1..4.
    """
    start = time.perf_counter()
    sims = list(simulator) if isinstance(simulator, Sequence) else [simulator]
    draws = max(randomize.n, 1) if randomize is not None else 1
    if len(sims) != draws:
        raise ValueError(f"{len(sims)} simulators for {draws} physics draws")
    batch_size = int(sims[0].batch_size)
    if any(int(s.batch_size) != batch_size for s in sims):
        raise ValueError(f"simulators disagree on the batch size: {[s.batch_size for s in sims]}")
    task_config = sims[0].config
    metadata = dict(sims[0].metadata())
    if draws > 1:
        metadata["randomize"] = {
            **dataclasses.asdict(randomize),
            "draws": physics_draws(task_config, randomize)[1],
        }
    amap = acceptance_map.create_or_resume(
        store,
        grid,
        outcome_config(grid, task_config, randomize),
        metadata,
        success_rate=draws > 1,
    )
    done = amap.done_chunks()
    todo = [c for c in acceptance_map.iter_chunks(amap) if not done[c]]
    remaining = sum(math.prod(s.stop - s.start for s in amap.chunk_slices(c)) for c in todo)
    steps_per_cell = sum(int(s.steps_per_cell) for s in sims)
    bar = tqdm(
        total=grid.size,
        initial=grid.size - remaining,
        unit="cell",
        disable=not progress,
        dynamic_ncols=True,
        desc=str(amap.path.name),
    )
    buffers: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
    filled: collections.Counter = collections.Counter()
    computed = 0

    def collect(batch: _Batch, thunks: list) -> None:
        nonlocal computed
        codes = np.stack([np.asarray(t()) for t in thunks])
        if codes.shape != (draws, batch_size):
            raise ValueError(
                f"simulators returned codes of shape {codes.shape[1:]}, not ({batch_size},)"
            )
        codes = codes[:, : len(batch.flat)]
        outcome = codes[0] if draws == 1 else majority_code(codes)
        rate = np.isin(codes, SUCCEEDED).mean(0)
        used = 0
        for chunk, offset, count in batch.segments:
            slices = amap.chunk_slices(chunk)
            shape = tuple(s.stop - s.start for s in slices)
            size = math.prod(shape)
            buf, rates = buffers.setdefault(chunk, (np.zeros(size, np.uint8), np.zeros(size)))
            buf[offset : offset + count] = outcome[used : used + count]
            rates[offset : offset + count] = rate[used : used + count]
            used += count
            filled[chunk] += count
            if filled[chunk] == size:
                amap.write_chunk(
                    chunk, buf.reshape(shape), rates.reshape(shape) if draws > 1 else None
                )
                del buffers[chunk], filled[chunk]
        computed += len(batch.flat)
        bar.update(len(batch.flat))
        steps_per_s = computed * steps_per_cell / max(time.perf_counter() - start, 1e-9)
        bar.set_postfix_str(f"env-steps/s={steps_per_s:.3g}", refresh=False)

    in_flight: collections.deque = collections.deque()
    try:
        for batch in _batches(amap, todo, batch_size):
            errors = pad(grid.errors(batch.flat), batch_size)
            in_flight.append((batch, [sim.dispatch(errors) for sim in sims]))
            if len(in_flight) > 1:
                collect(*in_flight.popleft())
        while in_flight:
            collect(*in_flight.popleft())
    finally:
        bar.close()
    wall = time.perf_counter() - start
    counts = amap.code_counts()
    summary = SweepSummary(
        cells=grid.size,
        computed=computed,
        **{k: counts[k] for k in ("success", "unstable", "failure", "invalid", "not_computed")},
        wall_s=wall,
        cells_per_s=computed / wall,
        env_steps_per_s=computed * steps_per_cell / wall,
    )
    if computed:  # a run that found the map complete keeps the summary of the run that finished it
        amap.update_attrs(summary=dataclasses.asdict(summary))
    return summary
