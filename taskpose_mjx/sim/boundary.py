"""The one batch boundary: a vmapped simulator, a process-pool simulator and the batching helper.

Every task's simulator is one of two kinds, both following the `Simulator` protocol that the sweep
runner, the experiments and the benchmarks talk to:

- `VmapSimulator`: `jax.jit(jax.vmap(cell))` of a pure, unbatched `cell(model, error) -> code`
  over fixed batches, each batch split over every local JAX device along a 1-D mesh (the MJX
  grasp rollout, the IK task's kinematics). One device is the same code path with a mesh of one.
- `PoolSimulator`: a process pool whose workers build their state once (`init(*args)`) and then
  simulate chunks of cells (`run(state, chunk) -> codes`) (the native MuJoCo grasp).

Callers always hand `dispatch` exactly `batch_size` errors and get a thunk that blocks and returns
uint8 codes, so a batch can be in flight while the host prepares the next. `run_batches` pads any
number of errors to whole batches; the sweep runner batches chunk by chunk itself (it writes each
chunk as its last batch returns).

JAX is imported only where a `VmapSimulator` is made: pool workers import this module and must
not start JAX (on a GPU host each worker would open a CUDA client).
"""

import concurrent.futures
import functools
import math
import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

Thunk = Callable[[], np.ndarray]

# On the CPU, jaxlib 0.10.0 to 0.11.0 splits a batched LAPACK call whose estimated work reaches
# this many flops into chunks, schedules them on XLA:CPU's intra-op thread pool and blocks the
# calling thread until they are done (`ParallelBatchMap` in jaxlib/cpu/lapack_kernels.cc). The
# calling thread is a worker of that same pool, and each MJX step factorises the mass matrix, the
# Newton Hessian and the implicit integrator's matrix with batched Cholesky calls, which XLA runs
# concurrently: once every worker (two on a 2-core machine) waits in such a call, no thread is left
# to run the chunks and the batch never finishes, with no CPU in use. A call below the threshold
# runs inline and cannot wait. jaxlib estimates a Cholesky factorisation at n**3 / 3 flops; later
# jaxlib builds run every call inline (jax commit 859992407d), where the slicing below is harmless.
_LAPACK_INLINE_FLOPS = 200_000


def lapack_inline_batch(nv: int) -> int | None:
    """The largest vmapped batch whose (nv, nv) Cholesky factorisations jaxlib runs inline on the CPU.

    Args:
        nv: the size of the factorised matrices (a MuJoCo model's degrees of freedom).

    Returns:
        The batch size, or None when any batch runs inline (a matrix too small for jaxlib's cost
        estimate to count).
    """
    flops = nv**3 // 3
    return -(-_LAPACK_INLINE_FLOPS // flops) if flops else None


def slices(batch_size: int, limit: int | None) -> tuple[int, int]:
    """(count, size) of the equal slices, each at most `limit` (None: no limit), a batch runs as."""
    count = 1 if limit is None else -(-batch_size // limit)
    return count, -(-batch_size // count)


class Simulator(Protocol):
    """What the sweep runner and the experiments need of a simulator.

    Attributes:
        batch_size: the number of errors `dispatch` takes, always exactly (callers pad).
        steps_per_cell: physics steps (or solver iterations) one cell costs, for env-steps/s.
        config: the task config simulated, every run-time choice resolved (e.g. the MJX
            implementation); the store's config hash covers it.
        device: what it runs on, in words (e.g. "NVIDIA H100 80GB HBM3 (70.1 GiB free)",
            "16 CPU workers"), for the sweep's start line.
    """

    batch_size: int
    steps_per_cell: int
    config: Any
    device: str

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts simulating (batch_size, 6) float errors; the thunk blocks and gives uint8 codes."""
        ...

    def metadata(self) -> dict:
        """JSON-safe store attributes: task, object, gripper, `T_ot`, sim, and task extras."""
        ...

    def close(self) -> None:
        """Releases workers or devices; the simulator is not used afterwards."""
        ...


def check_batch(errors: np.ndarray, batch_size: int) -> np.ndarray:
    """`errors` as an array, refused unless it is (batch_size, 6).

    Raises:
        ValueError: on any other shape.
    """
    errors = np.asarray(errors)
    if errors.shape != (batch_size, 6):
        raise ValueError(f"errors must have shape ({batch_size}, 6), got {errors.shape}")
    return errors


def pad(errors: np.ndarray, batch_size: int) -> np.ndarray:
    """Errors padded to a whole number of batches (float64, C order).

    The padding repeats the first error rather than inventing one; its codes are dropped.
    """
    errors = np.asarray(errors, np.float64)
    extra = np.broadcast_to(errors[:1], (-len(errors) % batch_size, 6))
    return np.ascontiguousarray(np.concatenate([errors, extra]))


def run_batches(simulator: Simulator, errors: np.ndarray) -> np.ndarray:
    """Outcome codes (n,) uint8 of any number of errors (n, 6), dispatched in padded batches.

    Every batch is dispatched before the first result is awaited, so a pool or a device works
    through them back to back.

    Raises:
        ValueError: if `errors` is not (n, 6) with n > 0.
    """
    errors = np.asarray(errors, np.float64)
    if errors.ndim != 2 or errors.shape[1] != 6 or len(errors) == 0:
        raise ValueError(f"errors must have shape (n, 6) with n > 0, got {errors.shape}")
    b = simulator.batch_size
    padded = pad(errors, b)
    thunks = [simulator.dispatch(padded[i : i + b]) for i in range(0, len(padded), b)]
    return np.concatenate([np.asarray(t(), np.uint8) for t in thunks])[: len(errors)]


class _Batches:
    """What both simulators hold: the batch size, the cost of a cell, the config and the store
    attributes."""

    def __init__(self, batch_size: int, steps_per_cell: int, config: Any, metadata: dict):
        self.batch_size = int(batch_size)
        self.steps_per_cell = int(steps_per_cell)
        self.config = config
        self._metadata = metadata

    def metadata(self) -> dict:
        return self._metadata

    def close(self) -> None:
        pass


BATCH_AXIS = "batch"
PLACEMENTS = ("mesh", "per_device")


def local_mesh(devices: Sequence[Any] | None = None) -> Any:
    """A 1-D `jax.sharding.Mesh` over the batch axis of `devices` (default: every local device).

    `CUDA_VISIBLE_DEVICES` (or XLA's host device count on the CPU) decides which devices a process
    sees; a mesh of one device is the single-device case, not a separate path.
    """
    import jax

    devices = list(jax.local_devices() if devices is None else devices)
    return jax.sharding.Mesh(np.array(devices), (BATCH_AXIS,))


def device_batch(batch_size: int, devices: int) -> int:
    """The batch rounded up to a whole number of errors per device (padding costs a few cells)."""
    return math.ceil(int(batch_size) / devices) * devices


class VmapSimulator(_Batches):
    """`jax.jit(jax.vmap(cell, in_axes=(None, 0)))` over fixed batches on every local device.

    Each batch is split along a 1-D device mesh (`local_mesh`): the model is replicated, the
    errors are sharded, and every device runs the vmapped cell on its part. `placement` says
    how the parts reach the devices:

    - `mesh`: one `jax.shard_map` call over the mesh; XLA places the parts and runs the
      devices together. Inside `shard_map` every device runs its own local program, so a
      custom call that XLA cannot partition (MuJoCo Warp's kernels) needs no sharding rule.
    - `per_device`: one jitted call per device, fed round-robin with consecutive parts of
      the batch, each on its own copy of the model; the fallback for a cell that cannot run
      inside `shard_map`. JAX compiles it once per device (an executable is bound to its
      device): four CPU devices took four times the mesh's compile time.

    Both give the same codes as one device: each cell's computation does not depend on its
    neighbours in the batch.

    Args:
        cell: pure and unbatched, `cell(model, error) -> code` with a (6,) float32 error and a
            uint8 scalar code; `model` is a pytree of everything else it needs (traced arrays and
            static fields), passed as an argument so that it is not baked into the compiled code.
        model: that pytree.
        batch_size: errors per call.
        steps_per_cell: physics steps (or solver iterations) per cell.
        config: the task config, every choice resolved.
        metadata: JSON-safe store attributes.
        devices: the devices to split each batch over; by default every local device.
        placement: `mesh` or `per_device` (above).
        slice_limit: the most cells one vmapped call may hold on a device (None: no limit). A
            larger slice runs as equal slices under the limit, one after another inside the same
            jitted call (`lax.map` of the vmapped cell), padded by repeating its first error and
            cut back: MJX jax on the CPU passes `lapack_inline_batch(m.nv)` (see
            `_LAPACK_INLINE_FLOPS`).

    Attributes:
        batch_size: `batch_size` rounded up to a multiple of the device count.
        mesh: the device mesh.
        device: the devices in words, for the sweep's start line.
        slices: how many slices each device's part of a batch runs as (1: one vmapped call).
        slice_size: the cells of each slice.

    Raises:
        ValueError: on an unknown placement.
    """

    def __init__(
        self,
        cell: Callable[[Any, Any], Any],
        model: Any,
        *,
        batch_size: int,
        steps_per_cell: int,
        config: Any,
        metadata: dict,
        devices: Sequence[Any] | None = None,
        placement: str = "mesh",
        slice_limit: int | None = None,
    ):
        import jax  # here, not at the top: pool workers import this module
        from jax.sharding import NamedSharding, PartitionSpec

        if placement not in PLACEMENTS:
            raise ValueError(f"placement must be one of {PLACEMENTS}, got {placement!r}")
        self.mesh = local_mesh(devices)
        n = self.mesh.size
        super().__init__(device_batch(batch_size, n), steps_per_cell, config, metadata)
        self.placement = placement
        self.device = _device_name(self.mesh)
        local = self.batch_size // n
        self.slices, self.slice_size = slices(local, slice_limit)
        shape = (self.slices, self.slice_size, local)
        if placement == "mesh":
            self._sharding = NamedSharding(self.mesh, PartitionSpec(BATCH_AXIS))
            self._models = [jax.device_put(model, NamedSharding(self.mesh, PartitionSpec()))]
            self._cells = _sharded(cell, self.mesh, *shape)
        else:
            self._models = [jax.device_put(model, d) for d in self.mesh.devices.flat]
            self._cells = _batched(cell, *shape)

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts (batch_size, 6) errors on the devices; the thunk blocks and gives uint8 codes."""
        import jax

        errors = np.asarray(check_batch(errors, self.batch_size), np.float32)
        if self.placement == "mesh":
            codes = [self._cells(self._models[0], jax.device_put(errors, self._sharding))]
        else:
            # Every device's call is started before any result is awaited.
            parts = np.split(errors, len(self._models))
            codes = [
                self._cells(m, jax.device_put(part, m_device))
                for m, part, m_device in zip(
                    self._models, parts, self.mesh.devices.flat, strict=True
                )
            ]
        return lambda: np.concatenate([np.asarray(c, np.uint8) for c in codes])


def _device_name(mesh: Any) -> str:
    device = mesh.devices.flat[0]
    n = f"{mesh.size} x " if mesh.size > 1 else ""
    if device.platform == "cpu":
        return f"{n}the CPU ({os.cpu_count()} cores)"
    stats = device.memory_stats() or {}
    if "bytes_limit" in stats:
        free = (stats["bytes_limit"] - stats.get("bytes_in_use", 0)) / 2**30
        return f"{n}{device.device_kind} ({free:.1f} GiB free)"
    return f"{n}{device.device_kind}"


def _local(
    cell: Callable[[Any, Any], Any], count: int, size: int, batch_size: int
) -> Callable[[Any, Any], Any]:
    """The vmapped cell over one device's `batch_size` errors, as `count` slices of `size`."""
    import jax  # here, not at the top: pool workers import this module
    import jax.numpy as jp

    cells = jax.vmap(cell, in_axes=(None, 0))
    if count == 1:
        return cells

    def sliced(model: Any, errors: jax.Array) -> jax.Array:
        extra = count * size - batch_size  # fewer than `count`: repeats of the first error
        errors = jp.concatenate([errors, jp.broadcast_to(errors[:1], (extra, errors.shape[1]))])
        codes = jax.lax.map(lambda e: cells(model, e), errors.reshape(count, size, -1))
        return codes.reshape(-1)[:batch_size]

    return sliced


@functools.cache
def _batched(
    cell: Callable[[Any, Any], Any], count: int, size: int, batch_size: int
) -> Callable[[Any, Any], Any]:
    # One jitted function per cell function and slicing: simulators of the same task (other
    # objects, other draws) reuse its compilations wherever their models' static fields agree.
    import jax

    return jax.jit(_local(cell, count, size, batch_size))


@functools.cache
def _sharded(
    cell: Callable[[Any, Any], Any], mesh: Any, count: int, size: int, batch_size: int
) -> Callable[[Any, Any], Any]:
    # Each device runs the local function on its part of the batch; the model replicated. The
    # varying-axis check is off: MuJoCo Warp's FFI calls return values without varying-axis
    # types, which the check refuses inside the rollout's scan (google-deepmind/mujoco#3426), and
    # the cell never mixes cells of the batch, so there is nothing for it to find.
    import jax
    from jax.sharding import PartitionSpec

    spec = PartitionSpec(BATCH_AXIS)
    return jax.jit(
        jax.shard_map(
            _local(cell, count, size, batch_size),
            mesh=mesh,
            in_specs=(PartitionSpec(), spec),
            out_specs=spec,
            check_vma=False,
        )
    )


_WORKER_STATE: Any = None  # what `init` built in this pool process
_WORKER_BARRIER: Any = None  # the pool's start barrier, until every worker has started


def _start_worker(init: Callable[..., Any], args: tuple, starting: list) -> None:
    global _WORKER_STATE, _WORKER_BARRIER
    # Ctrl-C reaches the whole process group; the parent handles it (saves, reports, closes the
    # pool), a worker dying of it would only add a traceback per worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_BARRIER = starting[0]
    _WORKER_STATE = init(*args)


def _wait_for_all_workers() -> None:
    global _WORKER_BARRIER
    _WORKER_BARRIER.wait()
    _WORKER_BARRIER = None


def _run_chunk(run: Callable[[Any, tuple], np.ndarray], chunk: tuple) -> np.ndarray:
    return run(_WORKER_STATE, chunk)


class PoolSimulator(_Batches):
    """A process pool; each worker builds its state once, then simulates chunks of cells.

    Args:
        init: `init(*init_args) -> state`, run once in each worker (e.g. compile the scene).
        init_args: its arguments (pickled to each worker).
        run: `run(state, chunk) -> codes (k,)`, where `chunk` is a tuple of arrays of k rows.
        prepare: turns a batch of errors (batch_size, 6) into the tuple of per-cell arrays that
            `run` receives in chunks (e.g. tool poses); by default the errors themselves.
        workers: pool size; 0 means one per CPU core.
        batch_size: errors per dispatch.
        steps_per_cell: physics steps per cell.
        config: the task config, every choice resolved.
        metadata: JSON-safe store attributes.

    `init` and `run` must be module-level functions of a module the workers can import.
    """

    def __init__(
        self,
        init: Callable[..., Any],
        init_args: tuple,
        run: Callable[[Any, tuple], np.ndarray],
        *,
        prepare: Callable[[np.ndarray], tuple[np.ndarray, ...]] | None = None,
        workers: int = 0,
        batch_size: int,
        steps_per_cell: int,
        config: Any,
        metadata: dict,
    ):
        super().__init__(batch_size, steps_per_cell, config, metadata)
        self.workers = int(workers) or os.cpu_count() or 1
        plural = "s" if self.workers != 1 else ""
        self.device = f"{self.workers} CPU worker{plural} ({os.cpu_count()} cores)"
        self._run = run
        self._prepare = prepare if prepare is not None else (lambda errors: (errors,))
        # spawn, not fork: the parent may have JAX's threads running.
        context = multiprocessing.get_context("spawn")
        # The start barrier travels in a list that the pool keeps, so that it can be let go once
        # every worker has read it: its semaphores are unlinked then, not reported as leaked when
        # the process ends by os._exit (the CLI after Ctrl-C).
        starting = [context.Barrier(self.workers)]
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.workers,
            mp_context=context,
            initializer=_start_worker,
            initargs=(init, tuple(init_args), starting),
        )
        # The executor starts a worker only when a submit finds none idle, and each start blocks
        # until the child has read its init arguments (a mesh's hulls: 0.6 MB). Left to start on
        # demand, workers kept starting inside the first dispatches, stalling each by seconds (7-9 s
        # with 16 workers on a GPU host, BENCHMARKS.md). One task per worker that returns only
        # once every worker runs one leaves no submit an idle worker: all start here, now.
        try:
            for f in [self._pool.submit(_wait_for_all_workers) for _ in range(self.workers)]:
                f.result()
        except BaseException:
            starting[0].abort()
            self._pool.shutdown(cancel_futures=True)
            raise
        finally:
            starting.clear()

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts (batch_size, 6) errors on the pool; the thunk blocks and gives uint8 codes."""
        errors = check_batch(errors, self.batch_size)
        arrays = self._prepare(errors)
        # A few chunks per worker even out cells that end early or late.
        size = max(1, math.ceil(len(errors) / (4 * self.workers)))
        futures = [
            self._pool.submit(_run_chunk, self._run, tuple(a[i : i + size] for a in arrays))
            for i in range(0, len(errors), size)
        ]
        return lambda: np.concatenate([f.result() for f in futures]).astype(np.uint8)

    def submit(self, fn: Callable[..., Any], *args: Any) -> concurrent.futures.Future:
        """Runs `fn(*args)` in one of the workers (e.g. to inspect a worker's state)."""
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        self._pool.shutdown(cancel_futures=True)
