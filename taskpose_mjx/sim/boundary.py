"""The one batch boundary: a vmapped simulator, a process-pool simulator and the batching helper.

Every task's simulator is one of two kinds, both following the `Simulator` protocol that the sweep
runner, the experiments and the benchmarks talk to:

- `VmapSimulator`: `jax.jit(jax.vmap(cell))` of a pure, unbatched `cell(model, error) -> code`
  over fixed batches on JAX's default device (the MJX grasp rollout, the IK task's kinematics).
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
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

Thunk = Callable[[], np.ndarray]


class Simulator(Protocol):
    """What the sweep runner and the experiments need of a simulator.

    Attributes:
        batch_size: the number of errors `dispatch` takes, always exactly (callers pad).
        steps_per_cell: physics steps (or solver iterations) one cell costs, for env-steps/s.
        config: the task config simulated, every run-time choice resolved (e.g. the MJX
            implementation); the store's config hash covers it.
    """

    batch_size: int
    steps_per_cell: int
    config: Any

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


class VmapSimulator(_Batches):
    """`jax.jit(jax.vmap(cell, in_axes=(None, 0)))` over fixed batches on the default device.

    Args:
        cell: pure and unbatched, `cell(model, error) -> code` with a (6,) float32 error and a
            uint8 scalar code; `model` is a pytree of everything else it needs (traced arrays and
            static fields), passed as an argument so that it is not baked into the compiled code.
        model: that pytree.
        batch_size: errors per call.
        steps_per_cell: physics steps (or solver iterations) per cell.
        config: the task config, every choice resolved.
        metadata: JSON-safe store attributes.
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
    ):
        super().__init__(batch_size, steps_per_cell, config, metadata)
        self._model = model
        self._cells = _batched(cell)

    def dispatch(self, errors: np.ndarray) -> Thunk:
        """Starts (batch_size, 6) errors on the device; the thunk blocks and gives uint8 codes."""
        import jax.numpy as jp

        errors = check_batch(errors, self.batch_size)
        codes = self._cells(self._model, jp.asarray(errors, jp.float32))
        return lambda: np.asarray(codes, np.uint8)


@functools.cache
def _batched(cell: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    # One jitted function per cell function: simulators of the same task (other objects, other
    # draws) reuse its compilations wherever their models' static fields agree.
    import jax  # here, not at the top: pool workers import this module

    return jax.jit(jax.vmap(cell, in_axes=(None, 0)))


_WORKER_STATE: Any = None  # what `init` built in this pool process


def _start_worker(init: Callable[..., Any], args: tuple) -> None:
    global _WORKER_STATE
    _WORKER_STATE = init(*args)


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
        self._run = run
        self._prepare = prepare if prepare is not None else (lambda errors: (errors,))
        # spawn, not fork: the parent may have JAX's threads running.
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(init, tuple(init_args)),
        )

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
        self._pool.shutdown()
