"""The sweep runner: every cell of an error grid through a simulator, streamed into an acceptance map.

Cells are enumerated chunk by chunk in the store's chunk order and sent to the simulator in batches of
exactly `simulator.batch_size` errors (the last one padded, so a jitted rollout never recompiles). One
batch is always in flight while the host prepares the next and writes the chunks the previous batch
completed; a chunk is written, then flagged done, as soon as its last cell is known. Resuming skips
flagged chunks. The simulator's `dispatch` is the batch boundary (`boundary.py`): where
`jit(vmap(rollout))` (MJX, split over the local devices) or the process pool (native) runs.

Work units: given `shards`, a run simulates only the chunks of those shards of a store that
already exists, so that several runs (the Ray launcher's tasks, `sim/launchers/ray.py`) fill one
store at once, each owning whole shard files.

Ctrl-C (SIGINT) stops dispatching: every chunk completed until then is already written and
flagged, the summary is stored, and `SweepInterrupted` says how many cells are saved; re-running
resumes. The progress bar counts saved cells, i.e. it moves when a chunk is written.

A watchdog bounds every collect: a simulator that gives no codes for a batch within
`collect_timeout_s` raises `SweepStalledError` naming the batch, its first cell and its chunk. The
chunks written until then stay written, so re-running resumes after them.

Sub-cell outcomes: given `cell_draws`, each cell is simulated at K errors drawn inside it
(`refine.SubcellDraws`), composing with the physics draws below.

Robustness mode: given K simulators (the nominal physics and K - 1 seeded draws of friction, mass and
finger force, `physics_draws`), every batch goes to all K; the map's `outcome` gets the majority code
and `success_rate` the fraction of draws that succeeded.
"""

import collections
import contextlib
import dataclasses
import math
import os
import signal
import threading
import time
from collections.abc import Collection, Iterator, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from taskpose_mjx.core import acceptance_map
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.outcomes import SUCCEEDED, Outcome
from taskpose_mjx.sim.boundary import Simulator, pad


class CellDraws(Protocol):
    """Errors inside each cell (sub-cell outcomes), simulated in place of the cell's centre.

    Attributes:
      n: errors per cell.
    """

    n: int

    def errors(self, flat: np.ndarray) -> np.ndarray:
        """The (n, cells, 6) errors of cells given by flat grid indices; a function of each cell."""
        ...

    def config(self) -> dict:
        """What the draws depend on (JSON-safe), part of the store's config hash."""
        ...


# Settings (of `sim`) that change how fast a sweep runs, never which outcome a cell gets; a store
# may be resumed with different values of these.
EXECUTION_KEYS = frozenset({"batch_size", "workers"})

# How long a collect waits for one simulator's codes of one batch before the sweep is declared
# stalled. Compilation happens in `dispatch`, so this bounds simulation alone: an MJX jax batch of
# 256 cells takes about 15 s on two CPU cores, a GPU batch seconds.
DEFAULT_COLLECT_TIMEOUT_S = 600.0
# After Ctrl-C, how long the runner still waits for the batches in flight to save what they
# complete.
INTERRUPT_GRACE_S = 5.0


class SweepInterrupted(Exception):
    """The sweep was interrupted (Ctrl-C); every chunk completed before is saved.

    Attributes:
      saved_cells: cells of the grid now in the store (this run's and earlier runs').
      cells: cells in the grid.
      store: the store's path.
    """

    def __init__(self, saved_cells: int, cells: int, store: os.PathLike):
        super().__init__(
            f"interrupted: {saved_cells} of {cells} cells are saved in {store}; re-running the "
            "same command resumes"
        )
        self.saved_cells, self.cells, self.store = saved_cells, cells, store


class SweepStalledError(RuntimeError):
    """A simulator gave no codes for a batch within the collect timeout.

    Attributes:
      batch: the batch's ordinal in this run (0 is the first one dispatched).
      first_cell: flat index of the batch's first cell.
      chunk: index of the chunk that cell belongs to.
      saved_chunks: chunks this run had written (and flagged done) before the stall.
    """

    def __init__(self, message: str, batch: int, first_cell: int, chunk: tuple, saved_chunks: int):
        super().__init__(message)
        self.batch, self.first_cell, self.chunk = batch, first_cell, chunk
        self.saved_chunks = saved_chunks


@dataclasses.dataclass(frozen=True)
class SweepSummary:
    """What a sweep did; stored as the map's `summary` attribute.

    Attributes:
      cells: cells in the grid.
      computed: cells simulated by this run (a resumed run skips finished chunks).
      batch_size: errors per simulator call in this run (an execution setting: chosen for the
        machine when the config leaves it, never changing an outcome).
      success, unstable, failure, invalid, not_computed: cells of the whole map with each code.
      wall_s: wall time of this run, compilation included.
      cells_per_s: `computed / wall_s`.
      env_steps_per_s: physics steps per second (`computed * steps_per_cell / wall_s`, summed over
        the physics draws in robustness mode).
    """

    cells: int
    computed: int
    batch_size: int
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

    @classmethod
    def of(
        cls, amap: Any, computed: int, batch_size: int, steps_per_cell: int, wall_s: float
    ) -> "SweepSummary":
        """The summary of a run that computed `computed` cells of `amap` in `wall_s`."""
        counts = amap.code_counts()
        return cls(
            cells=amap.grid.size,
            computed=computed,
            batch_size=batch_size,
            **{k: counts[k] for k in ("success", "unstable", "failure", "invalid", "not_computed")},
            wall_s=wall_s,
            cells_per_s=computed / wall_s,
            env_steps_per_s=computed * steps_per_cell / wall_s,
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
    fields: tuple[str, ...] = ("gripper.pad_friction", "object.mass", "gripper.grip_force")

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


def _without_folded(value: Any, d: Any) -> Any:
    """`d` (`dataclasses.asdict(value)`) without the fields marked `metadata={"outcome": False}`:
    settings that the config carries in another field, which the hash covers instead (an object's
    own timestep, taken as `sim.timestep`)."""
    if not (dataclasses.is_dataclass(value) and isinstance(d, dict)):
        return d
    return {
        f.name: _without_folded(getattr(value, f.name), d[f.name])
        for f in dataclasses.fields(value)
        if f.metadata.get("outcome", True)
    }


def outcome_config(
    grid: ErrorGrid,
    task_config: Any,
    randomize: RandomizeConfig | None = None,
    subcell: Mapping | None = None,
) -> dict:
    """The config a store's hash covers: the grid and the task config without execution settings.

    Args:
      grid: the error grid.
      task_config: the task's frozen config dataclass (or an equivalent JSON-safe mapping).
      randomize: the physics draws, when they are active.
      subcell: the sub-cell draws (`CellDraws.config()`), when each cell is simulated at several
        errors inside it.

    Returns:
      A JSON-safe dict `{"grid": ..., "task": ...}` (plus `"randomize"` and `"subcell"` when
      active).
    """
    if dataclasses.is_dataclass(task_config):
        task = _without_folded(task_config, dataclasses.asdict(task_config))
    else:
        task = dict(task_config)
    out = {"grid": grid.to_attrs(), "task": _strip_execution(task)}
    if randomize is not None and randomize.active:
        out["randomize"] = dataclasses.asdict(randomize)
    if subcell is not None:
        out["subcell"] = dict(subcell)
    return out


def create_store(
    store: str | os.PathLike,
    grid: ErrorGrid,
    sims: Sequence[Simulator],
    randomize: RandomizeConfig | None = None,
    cell_draws: CellDraws | None = None,
) -> acceptance_map.AcceptanceMap:
    """Creates the store a sweep of these simulators writes, or opens it for resuming.

    Args:
      store: the store directory or URL.
      grid: the error grid.
      sims: the simulators, one per physics draw (nominal first); their first's `config` and
        `metadata()` describe the store.
      randomize: the physics draws, when active.
      cell_draws: the sub-cell draws, when each cell is simulated at K errors inside it.

    Raises:
      acceptance_map.AcceptanceMapError: when the store cannot be created or resumed.
    """
    physics = len(sims)
    draws = physics * (cell_draws.n if cell_draws is not None else 1)
    task_config = sims[0].config
    metadata = dict(sims[0].metadata())
    if physics > 1:
        metadata["randomize"] = {
            **dataclasses.asdict(randomize),
            "draws": physics_draws(task_config, randomize)[1],
        }
    cell_config = cell_draws and cell_draws.config()
    config = outcome_config(grid, task_config, randomize, cell_config)
    return acceptance_map.create_or_resume(store, grid, config, metadata, success_rate=draws > 1)


@dataclasses.dataclass
class _Batch:
    index: int  # ordinal of the batch in this run
    flat: np.ndarray  # flat cell indices, at most batch_size of them
    segments: list[tuple[tuple[int, ...], int, int]]  # (chunk index, offset in chunk, count)


class _Stalled(Exception):
    """The thunk of draw `draw` did not return within the timeout."""

    def __init__(self, draw: int):
        self.draw = draw


def _wait_codes(thunks: list, timeout: float | None) -> np.ndarray:
    """`np.stack` of the thunks' codes, each thunk given `timeout` seconds (None: no limit).

    A thunk blocks in C (an MJX device array, a process pool's futures) and cannot be interrupted;
    it runs in a daemon thread so that the runner can give up on it, and the process can still
    exit, when it never returns. The wait also leaves Ctrl-C working in the main thread.
    """
    codes = []
    for draw, thunk in enumerate(thunks):
        box: list = []
        done = threading.Event()

        def run(thunk=thunk, box=box, done=done) -> None:
            try:
                box.append((True, np.asarray(thunk())))
            except BaseException as e:  # noqa: BLE001 - re-raised in the runner's thread
                box.append((False, e))
            finally:
                done.set()

        threading.Thread(target=run, name=f"taskpose-collect-{draw}", daemon=True).start()
        if not done.wait(timeout):
            raise _Stalled(draw)
        ok, value = box[0]
        if not ok:
            raise value
        codes.append(value)
    return np.stack(codes)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored inside (when called from the main thread, the only one that can)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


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
    filled = index = 0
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
                yield _Batch(index, np.concatenate(flat), segments)
                flat, segments, filled = [], [], 0
                index += 1
    if filled:
        yield _Batch(index, np.concatenate(flat), segments)


def run_sweep(
    store: str | os.PathLike,
    grid: ErrorGrid,
    simulator: Simulator | Sequence[Simulator],
    *,
    randomize: RandomizeConfig | None = None,
    cell_draws: CellDraws | None = None,
    progress: bool = True,
    collect_timeout_s: float | None = DEFAULT_COLLECT_TIMEOUT_S,
    shards: Collection[tuple[int, ...]] | None = None,
    desc: str | None = None,
) -> SweepSummary:
    """Simulates every cell of `grid` not yet in the store and writes the outcome codes.

    Args:
      store: the store directory; created, or resumed when its config hash matches.
      grid: the error grid.
      simulator: the batch simulator (`make_simulator(cfg)` of a task), or one per physics draw of
        `physics_draws` (nominal first) in robustness mode; not closed here. The store's hash
        covers the (first) simulator's `config` without execution settings.
      randomize: the physics draws the simulators were built from (robustness mode).
      cell_draws: K errors inside each cell in place of its centre (sub-cell outcomes); each
        goes to every simulator, and the cell gets the majority code and the success rate of
        all K x draws outcomes.
      progress: whether to show a tqdm bar (cells done, cells/s, env-steps/s) on stderr.
      collect_timeout_s: seconds to wait for one simulator's codes of one batch (after its
        dispatch returned, i.e. after any compilation); None waits forever.
      shards: simulate only these shards (indices on the translation shard grid,
        `AcceptanceMap.shard_of`) of an existing store, beside other writers of other shards;
        the summary is then not stored (the whole run's is the launcher's to write).
      desc: the bar's label (the store's name by default).

    Returns:
      The summary, also stored as the map's `summary` attribute when this run simulated cells
      (of the whole grid when `shards` is None).

    Raises:
      acceptance_map.AcceptanceMapError: when the store cannot be created or resumed.
      ValueError: when the simulators disagree on the batch size, do not match `randomize.n`, or
        return codes of a wrong shape or outside 1..4, or `collect_timeout_s` is not positive.
      SweepStalledError: when a batch's codes do not come within `collect_timeout_s`; the chunks
        completed before it are in the store.
      SweepInterrupted: on Ctrl-C (KeyboardInterrupt), after storing the summary; the chunks
        completed before it are in the store.
    """
    if collect_timeout_s is not None and not collect_timeout_s > 0:
        raise ValueError(f"collect_timeout_s must be positive or None, got {collect_timeout_s!r}")
    start = time.perf_counter()
    sims = list(simulator) if isinstance(simulator, Sequence) else [simulator]
    physics = max(randomize.n, 1) if randomize is not None else 1
    if len(sims) != physics:
        raise ValueError(f"{len(sims)} simulators for {physics} physics draws")
    draws = physics * (cell_draws.n if cell_draws is not None else 1)
    batch_size = int(sims[0].batch_size)
    if any(int(s.batch_size) != batch_size for s in sims):
        raise ValueError(f"simulators disagree on the batch size: {[s.batch_size for s in sims]}")
    cell_config = cell_draws and cell_draws.config()
    if shards is None:
        amap = create_store(store, grid, sims, randomize, cell_draws)
    else:
        config = outcome_config(grid, sims[0].config, randomize, cell_config)
        amap = acceptance_map.open_shared(store, config)
        shards = {tuple(int(i) for i in s) for s in shards}
    done = amap.done_chunks()
    todo = [
        c
        for c in acceptance_map.iter_chunks(amap)
        if not done[c] and (shards is None or amap.shard_of(c) in shards)
    ]
    remaining = sum(math.prod(s.stop - s.start for s in amap.chunk_slices(c)) for c in todo)
    steps_per_cell = sum(int(s.steps_per_cell) for s in sims) * (draws // physics)
    bar = tqdm(
        total=remaining if shards is not None else grid.size,
        initial=0 if shards is not None else grid.size - remaining,
        unit="cell",
        disable=not progress,
        dynamic_ncols=True,
        desc=desc or os.path.basename(str(amap.path)),
    )
    buffers: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
    filled: collections.Counter = collections.Counter()
    computed = saved = saved_cells = 0

    def stalled(batch: _Batch, draw: int) -> SweepStalledError:
        first = int(batch.flat[0])
        chunk = batch.segments[0][0]
        which = f" (physics draw {draw})" if draws > 1 else ""
        message = (
            f"batch {batch.index} of this run ({len(batch.flat)} cells from cell {first}, grid "
            f"index {tuple(int(i) for i in np.unravel_index(first, grid.shape))}, chunk "
            f"{chunk}) gave no result within collect_timeout_s={collect_timeout_s:g} s: the "
            f"simulator{which} stalled. {saved} chunks completed by this run are saved in "
            f"{amap.path} ({grid.size - remaining + saved_cells} of {grid.size} cells in all); "
            f"re-running the same command resumes. If a batch can take that long, raise "
            f"collect_timeout_s."
        )
        return SweepStalledError(message, batch.index, first, chunk, saved)

    writing = False  # whether a collect got past its wait (its batch must not be collected again)

    def collect(batch: _Batch, thunks: list, timeout: float | None = collect_timeout_s) -> None:
        nonlocal computed, saved, saved_cells, writing
        try:
            codes = _wait_codes(thunks, timeout)
        except _Stalled as e:
            raise stalled(batch, e.draw) from None
        writing = True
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
                saved += 1
                saved_cells += size
                bar.update(size)  # the bar counts saved cells
        computed += len(batch.flat)
        steps_per_s = computed * steps_per_cell / max(time.perf_counter() - start, 1e-9)
        bar.set_postfix_str(f"env-steps/s={steps_per_s:.3g}", refresh=False)
        writing = False

    def collect_next() -> None:
        collect(*in_flight[0])
        in_flight.popleft()  # only once collected: an interrupted collect stays in flight

    def summarise() -> SweepSummary:
        wall = time.perf_counter() - start
        summary = SweepSummary.of(amap, saved_cells, batch_size, steps_per_cell, wall)
        # A run that found the map complete keeps the summary that finished it; a run over some
        # shards leaves the whole run's summary to its launcher.
        if saved_cells and shards is None:
            amap.update_attrs(summary=dataclasses.asdict(summary))
        return summary

    in_flight: collections.deque = collections.deque()
    try:
        for batch in _batches(amap, todo, batch_size):
            if cell_draws is None:
                inside = [grid.errors(batch.flat)]
            else:
                inside = cell_draws.errors(batch.flat)
            thunks = [sim.dispatch(pad(e, batch_size)) for e in inside for sim in sims]
            in_flight.append((batch, thunks))
            if len(in_flight) > 1:
                collect_next()
        while in_flight:
            collect_next()
    except KeyboardInterrupt:
        # Every chunk completed before is written and flagged. The batches in flight are kept
        # if their codes come within INTERRUPT_GRACE_S (already simulated, or nearly), so that
        # the chunks they complete are written too; the others are recomputed on resume. A
        # second Ctrl-C (a user's, or `timeout`'s signal to the process group) changes nothing.
        with _sigint_ignored():
            if writing:  # interrupted while writing: that batch's chunks are partly counted
                in_flight.popleft()
            deadline = time.monotonic() + INTERRUPT_GRACE_S
            try:
                while in_flight:
                    collect(*in_flight[0], timeout=max(deadline - time.monotonic(), 1e-3))
                    in_flight.popleft()
            except SweepStalledError:
                pass  # not within the grace: left for the resume
            bar.close()
            summarise()
        raise SweepInterrupted(grid.size - remaining + saved_cells, grid.size, amap.path) from None
    finally:
        bar.close()
    return summarise()
