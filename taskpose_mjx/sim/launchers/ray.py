"""The Ray launcher: one sweep over every GPU (or CPU core) of a Ray cluster, into one store.

The store's shards are the unit of ownership: a shard is one file that only one writer may write,
and every chunk in it has its own durable done flag (`core/acceptance_map.py`). The launcher
splits the shards that still hold unflagged chunks into work units of `shards_per_unit` shards
and runs one Ray task per unit; each task builds the task's simulator and runs the ordinary sweep
runner over its shards only (`sweep.run_sweep(..., shards=...)`). Ray does the scheduling, the
placement and the retries of a unit whose worker or node died; a unit that still failed is left
unflagged, and re-running the same command fills exactly what is missing.

Where the cluster has GPUs every unit asks for one (`num_gpus=1`) and runs the configured
simulator (MJX, warp on NVIDIA GPUs); without GPUs a unit takes `cpus_per_unit` cores, the size
of the native backend's process pool (`sim=native`). The task config's run-time choices (MJX's
`impl=auto`) are resolved in a task placed like the units, so that the store's hash names what
the workers run, not what the machine that launches them has.

Without a cluster address the launcher starts a local Ray instance on this machine's cores, so
the same command runs on a laptop. The store is a path on a filesystem every node mounts at the
same place, or an fsspec URL (`s3://...`, `gs://...`) that every node can reach.
"""

import dataclasses
import math
import os
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from taskpose_mjx.core import acceptance_map
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.sim import sweep, tasks
from taskpose_mjx.sim.sweep import RandomizeConfig, SweepSummary


class LauncherError(RuntimeError):
    """Work units that failed after Ray's retries; re-running the sweep fills them."""


@dataclasses.dataclass(frozen=True)
class RayConfig:
    """`launcher=ray` (`conf/launcher/ray.yaml`).

    Attributes:
      address: a running cluster (`auto` on one of its nodes, `HEAD:6379`, `ray://HEAD:10001`);
        None starts a local Ray instance on this machine.
      num_cpus: cores of that local instance; 0 means all of them.
      shards_per_unit: shards per work unit, i.e. per Ray task.
      cpus_per_unit: cores a unit takes where the cluster has no GPU: its native process pool.
      max_retries: Ray's retries of a unit whose worker process or node died.
    """

    address: str | None = None
    num_cpus: int = 0
    shards_per_unit: int = 1
    cpus_per_unit: int = 1
    max_retries: int = 3

    def __post_init__(self):
        for field, least in (
            ("num_cpus", 0),
            ("shards_per_unit", 1),
            ("cpus_per_unit", 1),
            ("max_retries", 0),
        ):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"launcher.{field} must be an integer >= {least}, got {value!r}")


def work_units(
    amap: acceptance_map.AcceptanceMap, shards_per_unit: int = 1
) -> list[list[tuple[int, ...]]]:
    """The shards that still hold unflagged chunks, in chunk order, grouped into work units.

    Args:
      amap: the store.
      shards_per_unit: shards per unit (the last unit may hold fewer).

    Returns:
      Units, each a list of shard indices on the translation shard grid.
    """
    done = amap.done_chunks()
    pending: list[tuple[int, ...]] = []
    for chunk in acceptance_map.iter_chunks(amap):
        shard = amap.shard_of(chunk)
        if not done[chunk] and shard not in pending:
            pending.append(shard)
    return [pending[i : i + shards_per_unit] for i in range(0, len(pending), shards_per_unit)]


def _cells(amap: acceptance_map.AcceptanceMap, unit: Sequence[tuple[int, ...]]) -> int:
    done = amap.done_chunks()
    return sum(
        math.prod(s.stop - s.start for s in amap.chunk_slices(c))
        for c in acceptance_map.iter_chunks(amap)
        if not done[c] and amap.shard_of(c) in unit
    )


def _simulators(task: tasks.Task, configs: Sequence[Any], cpus: int | None) -> list:
    if cpus is not None:  # a CPU unit: the native pool gets the unit's cores
        configs = [_with_workers(c, cpus) for c in configs]
    return [task.make_simulator(c) for c in configs]


def _with_workers(config: Any, workers: int) -> Any:
    # `workers` is an execution setting: it is not part of the store's hash.
    sim = getattr(config, "sim", None)
    if sim is None or not hasattr(sim, "workers"):
        return config
    return dataclasses.replace(config, sim=dataclasses.replace(sim, workers=workers))


def _prepare(
    store: str | Path,
    grid: ErrorGrid,
    task: tasks.Task,
    configs: Sequence[Any],
    randomize: RandomizeConfig | None,
    cpus: int | None,
) -> tuple[list[Any], int, int]:
    """Resolves the configs where units run and creates or resumes the store, alone.

    Returns:
      The resolved configs, the physics steps of a cell summed over the draws, the batch size.
    """
    configs = [task.resolve_config(c) for c in configs]
    sims = _simulators(task, configs, cpus)
    try:
        sweep.create_store(store, grid, sims, randomize)  # clears a crashed run's temp files
        return configs, sum(int(s.steps_per_cell) for s in sims), int(sims[0].batch_size)
    finally:
        for sim in sims:
            sim.close()


def _run_unit(
    store: str | Path,
    grid: ErrorGrid,
    task: tasks.Task,
    configs: Sequence[Any],
    randomize: RandomizeConfig | None,
    cpus: int | None,
    unit: Sequence[tuple[int, ...]],
) -> int:
    """One Ray task: the sweep runner over the unit's shards. Returns the cells it simulated."""
    sims = _cached_simulators(task, tuple(configs), cpus)
    summary = sweep.run_sweep(
        store,
        grid,
        sims if len(sims) > 1 else sims[0],
        randomize=randomize,
        progress=False,
        shards=unit,
    )
    return summary.computed


_SIMULATORS: dict = {}  # per worker process, for the units it runs after the first


def _cached_simulators(task: tasks.Task, configs: tuple, cpus: int | None) -> list:
    key = (task.name, configs, cpus)
    if key not in _SIMULATORS:
        for sims in _SIMULATORS.values():
            for sim in sims:
                sim.close()
        _SIMULATORS.clear()
        _SIMULATORS[key] = _simulators(task, configs, cpus)
    return _SIMULATORS[key]


def run(
    store: str | os.PathLike,
    grid: ErrorGrid,
    task: tasks.Task,
    configs: Sequence[Any],
    *,
    randomize: RandomizeConfig | None = None,
    launcher: RayConfig = RayConfig(),
    progress: bool = True,
) -> SweepSummary:
    """Sweeps every cell of `grid` not yet in the store, one Ray task per work unit.

    Args:
      store: a local path on a filesystem every node shares, or an fsspec URL; created or
        resumed as by `sweep.run_sweep`.
      grid: the error grid.
      task: the task (`tasks.get(name)`); its functions must be importable on every node.
      configs: the task config of each physics draw, the nominal one first (one when the
        physics is not randomised); run-time choices are resolved where the units run.
      randomize: the physics draws the configs came from.
      launcher: the cluster and the units.
      progress: whether to show a bar of the cells done on stderr.

    Returns:
      The whole store's summary (also stored as its `summary` attribute when cells were
      simulated); `computed` counts the cells of units that finished.

    Raises:
      acceptance_map.AcceptanceMapError: when the store cannot be created or resumed.
      LauncherError: when units failed after Ray's retries (their shards stay unflagged).
    """
    import ray

    start = time.perf_counter()
    if _is_local(store):
        store = Path(store).resolve()  # every worker must find the same directory
    started = not ray.is_initialized()
    if started:
        if launcher.address:
            ray.init(address=launcher.address, log_to_driver=False)
        else:
            ray.init(num_cpus=launcher.num_cpus or os.cpu_count(), log_to_driver=False)
    try:
        return _launch(ray, store, grid, task, list(configs), randomize, launcher, progress, start)
    finally:
        if started:
            ray.shutdown()


def _is_local(store: str | os.PathLike) -> bool:
    return "://" not in os.fspath(store)


def _launch(ray, store, grid, task, configs, randomize, launcher, progress, start) -> SweepSummary:
    gpus = ray.cluster_resources().get("GPU", 0) > 0
    # Ray ends a GPU task's worker after each task (its default), so that no worker keeps a CUDA
    # context on a GPU that Ray has since given to another task; a GPU unit therefore compiles
    # its simulator afresh (JAX_COMPILATION_CACHE_DIR on a shared path makes that a cache read).
    # A CPU worker lives on and keeps its simulator (the native pool) for the next unit.
    placement = {"num_gpus": 1} if gpus else {"num_cpus": launcher.cpus_per_unit}
    cpus = None if gpus else launcher.cpus_per_unit
    prepare = ray.remote(_prepare).options(**placement, max_retries=launcher.max_retries)
    try:
        configs, steps, batch_size = ray.get(
            prepare.remote(store, grid, task, configs, randomize, cpus)
        )
    except ray.exceptions.RayTaskError as e:
        if isinstance(e.cause, acceptance_map.AcceptanceMapError):
            raise e.cause from None  # e.g. a store written with another config: its own message
        raise
    if not gpus and getattr(getattr(configs[0], "sim", None), "backend", None) == "mjx":
        warnings.warn(
            "the Ray cluster has no GPU: MJX runs on CPU workers; sim=native is the fast path there",
            stacklevel=2,
        )
    amap = acceptance_map.open_acceptance(store)
    units = work_units(amap, launcher.shards_per_unit)
    cells = {i: _cells(amap, unit) for i, unit in enumerate(units)}
    remote = ray.remote(_run_unit).options(
        **placement, max_retries=launcher.max_retries, retry_exceptions=False
    )
    refs = {
        remote.remote(store, grid, task, configs, randomize, cpus, unit): i
        for i, unit in enumerate(units)
    }
    bar = tqdm(
        total=grid.size,
        initial=grid.size - sum(cells.values()),
        unit="cell",
        disable=not progress,
        dynamic_ncols=True,
        desc=f"{os.path.basename(str(store))} ({len(units)} units)",
    )
    computed, failed = 0, []
    try:
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            i = refs[ready[0]]
            try:
                computed += ray.get(ready[0])
            except ray.exceptions.RayError as e:
                failed.append((units[i], e))
            bar.update(cells[i])
    finally:
        bar.close()
    amap = acceptance_map.open_acceptance(store)
    summary = SweepSummary.of(amap, computed, batch_size, steps, time.perf_counter() - start)
    if computed:  # every unit has ended: the driver alone writes the group's attributes
        config = sweep.outcome_config(grid, configs[0], randomize)
        acceptance_map.open_shared(store, config).update_attrs(summary=dataclasses.asdict(summary))
    if failed:
        shards = [s for unit, _ in failed for s in unit]
        raise LauncherError(
            f"{len(failed)} of {len(units)} work units failed after {launcher.max_retries} "
            f"retries (shards {shards}; first error: {_first_line(failed[0][1])}); "
            "re-run the same command to fill them"
        )
    return summary


def _first_line(e: BaseException) -> str:
    lines = [line.strip() for line in str(e).splitlines() if line.strip()]
    return f"{type(e).__name__}: {lines[0] if lines else ''}"
